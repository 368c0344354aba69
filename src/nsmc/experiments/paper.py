"""The paper's experiment (Ertugrul & Kaynak 2000, Sec. 5) as data, and its claims.

:class:`PaperScenario` names everything a run needs: the plant (the IMI-class two-link
direct-drive arm, :meth:`TwoLinkArm.paper`), the reference (:func:`paper_reference`,
period 4 s), the "deliberately introduced" initial error (0.1, 0.1) rad, the sampled-data
timing (Ts = 2 ms, torque held over 4 RK4 substeps) and the set of controllers compared,
built by name with :meth:`PaperScenario.controller`:

``pd``
    Independent-joint PD with poles at ``pd_bandwidth`` (default 20 rad/s, critically
    damped) for the joint inertias diag M(0): the same bandwidth as the sliding surfaces
    S_i = 20 e_i + e_i' of G_init and as the computed-torque outer loop.
``computed_torque``
    Computed torque with the nominal model.
``smc_sign``, ``smc_sat``, ``smc_sigmoid``
    Classical SMC (14)-(18) with the nominal model's U_eq (15), G = G_init, K = K_init.
``smc_model_free``
    U = K h(G E) with the same fixed gains and no equivalent control (both networks
    frozen): the SMC the paper's NSMC improves on without a model.
``nsmc``
    The faithful NSMC, :meth:`NSMC.paper`.
``nsmc_recommended``
    :meth:`NSMC.recommended`.

The model-based controllers (computed torque, classical SMC) get their own nominal arm,
``TwoLinkArm.paper().scaled(nominal_scale)``: with the default ``nominal_scale = 1`` it
has the true parameters, as the paper's classical SMC knows the model.

The robustness scenario (claim C6) is the same run with a tip payload of
``payload_mass`` kg added at ``duration / 2``.

:func:`evaluate_claims` measures the paper's claims C1-C6 from the runs; every verdict
is computed from the numbers, never set by hand.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .. import __version__
from ..controllers import NSMC, PD, SMC, ComputedTorque, Controller
from ..controllers.paper_values import PAPER_G_INIT, PAPER_K_INIT
from ..errors import ConfigError
from ..io import to_jsonable as _jsonable
from ..plants import TwoLinkArm
from ..sim import SimOptions, SimulationResult, simulate
from ..trajectories import final_cycle, paper_reference

# Simulated time of the full reproduction, s: 50 reference cycles, chosen so that NN1
# (trained online by feedback-error learning, mu = 0.04) has time to converge.
DEFAULT_DURATION = 200.0
# Simulated time of ``nsmc reproduce --quick``, s: two reference cycles.
QUICK_DURATION = 8.0

CONTROLLERS = ("pd", "computed_torque", "smc_sign", "smc_sat", "smc_sigmoid",
               "smc_model_free", "nsmc", "nsmc_recommended")
# run a second time with the mid-run payload (C6)
ROBUSTNESS_CONTROLLERS = ("nsmc", "nsmc_recommended", "smc_model_free")
NSMC_VARIANTS = ("nsmc", "nsmc_recommended")
# controllers with a sliding variable S (reaching time is defined)
SLIDING_CONTROLLERS = ("smc_sign", "smc_sat", "smc_sigmoid", "smc_model_free", "nsmc",
                       "nsmc_recommended")
# controllers with an equivalent-control term U_eq (their model's, or NN1's estimate)
UEQ_CONTROLLERS = ("smc_sign", "smc_sat", "smc_sigmoid", "nsmc", "nsmc_recommended")



@dataclass(frozen=True)
class PaperScenario:
    """The paper's experiment, every parameter named.

    Parameters
    ----------
    duration : float
        Simulated time, s (at least two reference periods: the payload run needs a full
        cycle after its mid-run change).
    initial_error : pair of float
        e(0) = q_d(0) - q(0), rad.
    Ts : float
        Sample time, s (controller rate; the torque is held between samples).
    substeps : int
        RK4 steps per sample.
    nominal_scale : float
        The model-based controllers' nominal arm is the true arm with inertia and
        friction parameters multiplied by this factor (1: exact model).
    payload_mass : float
        Tip payload added at ``duration / 2`` in the robustness runs, kg.
    pd_bandwidth : float
        Natural frequency of the PD baseline's joint poles, rad/s.
    seed : int
        Seed of the controllers' initial learned state (NN1 weights).
    """

    duration: float = DEFAULT_DURATION
    initial_error: tuple[float, float] = (0.1, 0.1)
    Ts: float = 0.002
    substeps: int = 4
    nominal_scale: float = 1.0
    payload_mass: float = 2.0
    pd_bandwidth: float = 20.0
    seed: int = 0

    def __post_init__(self) -> None:
        period = self.period
        if not (math.isfinite(self.duration) and self.duration >= 2 * period):
            raise ConfigError("duration", self.duration,
                              f"a duration >= {2 * period:g} s (two reference periods)")
        if len(self.initial_error) != 2 or not all(map(math.isfinite, self.initial_error)):
            raise ConfigError("initial_error", self.initial_error, "two finite numbers (rad)")
        if not (math.isfinite(self.nominal_scale) and self.nominal_scale > 0):
            raise ConfigError("nominal_scale", self.nominal_scale, "a number > 0")
        if not (math.isfinite(self.payload_mass) and self.payload_mass >= 0):
            raise ConfigError("payload_mass", self.payload_mass, "a mass >= 0 (kg)")
        if not (math.isfinite(self.pd_bandwidth) and self.pd_bandwidth > 0):
            raise ConfigError("pd_bandwidth", self.pd_bandwidth, "a frequency > 0 (rad/s)")
        self.options()  # validates Ts and substeps

    # --- the pieces ------------------------------------------------------------------
    @property
    def period(self) -> float:
        """Reference period, s."""
        return float(paper_reference().period)

    @property
    def change_time(self) -> float:
        """When the payload is added in the robustness runs, s."""
        return self.duration / 2.0

    def plant(self) -> TwoLinkArm:
        """The simulated arm."""
        return TwoLinkArm.paper()

    def payload_plant(self) -> TwoLinkArm:
        """The arm after the mid-run change."""
        return self.plant().with_payload(self.payload_mass)

    def nominal(self) -> TwoLinkArm:
        """The model-based controllers' own model (a separate instance)."""
        return TwoLinkArm.paper().scaled(self.nominal_scale)

    def reference(self) -> Any:
        return paper_reference()

    def options(self, payload: bool = False) -> SimOptions:
        """Sampled-data options; with ``payload`` the plant changes at mid-run."""
        if payload:
            return SimOptions(Ts=self.Ts, substeps=self.substeps,
                              change_time=self.change_time, change_plant=self.payload_plant())
        return SimOptions(Ts=self.Ts, substeps=self.substeps)

    def controller(self, name: str) -> Controller:
        """A fresh controller of the comparison set, by name (see module docstring)."""
        if name == "pd":
            inertia = np.diag(self.plant().mass_matrix(np.zeros(2)))
            return PD.with_bandwidth(inertia, self.pd_bandwidth, zeta=1.0)
        if name == "computed_torque":
            return ComputedTorque(nominal=self.nominal())
        if name in ("smc_sign", "smc_sat", "smc_sigmoid"):
            return SMC(nominal=self.nominal(), switching=name[4:], G=PAPER_G_INIT,
                       K=PAPER_K_INIT)
        if name == "smc_model_free":
            return NSMC.model_free(Ts=self.Ts)
        if name == "nsmc":
            return NSMC.paper(Ts=self.Ts)
        if name == "nsmc_recommended":
            return NSMC.recommended(Ts=self.Ts)
        raise ConfigError("controller", name, f"one of {', '.join(CONTROLLERS)}")

    def final_window(self) -> tuple[float, float]:
        """The last full reference cycle [t0, t1), s (:func:`nsmc.trajectories.final_cycle`)."""
        return final_cycle(self.period, self.duration)

    def payload_window(self) -> tuple[float, float]:
        """Where C6 compares the payload run with the nominal one, s: the final cycle,
        or its part after the change if the change falls inside it (durations that are
        not a multiple of two periods)."""
        t0, t1 = self.final_window()
        return (max(t0, self.change_time), t1)

    def initial_window(self) -> tuple[float, float]:
        """The first reference cycle [0, period), s (the initial stage of Figs. 15-16)."""
        return (0.0, self.period)

    def to_dict(self) -> dict[str, Any]:
        """Every parameter, JSON-serialisable (including the controllers' hyperparameters)."""
        d: dict[str, Any] = asdict(self)
        d["initial_error"] = list(self.initial_error)
        d["period"] = self.period
        d["change_time"] = self.change_time
        d["plant"] = self.plant().params.to_dict()
        d["payload_plant"] = self.payload_plant().params.to_dict()
        d["nominal"] = self.nominal().params.to_dict()
        d["reference"] = self.reference().to_dict()
        d["options"] = self.options().to_dict()
        d["controllers"] = {n: {"class": type(c).__name__, "params": _jsonable(
            {k: v for k, v in c.get_params().items() if k != "nominal"})}
            for n in CONTROLLERS for c in [self.controller(n)]}
        return d


def run(scenario: PaperScenario, name: str, *, payload: bool = False) -> SimulationResult:
    """Simulate controller ``name`` in ``scenario`` (with the mid-run payload if asked)."""
    return simulate(scenario.plant(), scenario.controller(name), scenario.reference(),
                    scenario.duration, options=scenario.options(payload),
                    initial_error=list(scenario.initial_error), seed=scenario.seed)


# --- metrics ---------------------------------------------------------------------------
def _floats(a: Any) -> list[float | None]:
    """A per-joint array as a JSON list (NaN and inf -> None)."""
    return [float(x) if np.isfinite(x) else None for x in np.atleast_1d(np.asarray(a, float))]


def boundary_layer_of(scenario: PaperScenario, name: str) -> float:
    """S_b used for reaching time: the controller's own, else the paper NSMC's."""
    default = NSMC.paper().get_params()["boundary_layer"]
    return float(scenario.controller(name).get_params().get("boundary_layer", default))


def controller_metrics(result: SimulationResult, scenario: PaperScenario, name: str,
                       window: tuple[float, float] | None = None) -> dict[str, Any]:
    """The per-joint metrics of one run over ``window`` (default: the final cycle).

    Reaching time is reported only for controllers with a sliding variable and the
    U_eq metrics only for controllers with an equivalent-control term (None otherwise).
    """
    from .. import metrics as mt

    w = scenario.final_window() if window is None else window
    plant = scenario.plant()
    m = result.n_joints
    none = [None] * m
    out: dict[str, Any] = {"success": bool(result.success), "message": result.message}
    out["rms_error"] = _floats(mt.rms_error(result, w))
    out["max_abs_error"] = _floats(mt.max_abs_error(result, w))
    out["rms_velocity_error"] = _floats(mt.rms_velocity_error(result, w))
    out["chattering_index"] = _floats(mt.chattering_index(result, w))
    out["hf_power_ratio"] = _floats(mt.hf_power_ratio(result, w))
    out["control_rms"] = _floats(mt.control_rms(result, w))
    out["control_energy"] = _floats(mt.control_energy(result, w))
    out["saturation_fraction"] = _floats(mt.saturation_fraction(result, plant.tau_max, w))
    if name in SLIDING_CONTROLLERS:
        out["reaching_time"] = _floats(mt.reaching_time(result,
                                                        boundary_layer_of(scenario, name)))
    else:
        out["reaching_time"] = none
    if name in UEQ_CONTROLLERS:
        out["ueq_relative_error"] = _floats(mt.ueq_relative_error(result, plant, w))
        out["ueq_correlation"] = _floats(mt.ueq_correlation(result, plant, w))
    else:
        out["ueq_relative_error"] = none
        out["ueq_correlation"] = none
    return out


# --- claims ----------------------------------------------------------------------------
CLAIM_TEXT = {
    "C1": "Chattering is eliminated: the NSMC's chattering index over the final cycle is "
          "<= 1% of the sign-switching SMC's on both joints.",
    "C2": "The error performance of SMC is improved: the NSMC's final-cycle RMS error is "
          "below the model-free SMC's (U = K h(G E), same initial gains) on both joints "
          "(target: ratio <= 0.2).",
    "C3": "Almost model-free: the NSMC is constructed and run without any plant model "
          "(needs_model is False and no hyperparameter holds a model object).",
    "C4": "NN1 learns the equivalent control: over the final cycle the correlation of "
          "U_eq_hat with the true U_eq is >= 0.9 and its relative error <= 0.3 on both "
          "joints (targets 0.99 and 0.1).",
    "C5": "Adaptation as in Figs. 13-16: over the first reference cycle, the sum of the "
          "per-sample increments of K11 is > 0 over the samples with |S1| > S_b and < 0 "
          "over those with |S1| < S_b, and the sum of the increments of slope1 = G11/G13 "
          "is < 0 outside and > 0 inside the boundary layer.",
    "C6": "Robust to parameter change: with a tip payload added at mid-run, the NSMC's "
          "RMS error over the last cycle (after the change) is within 2x its nominal "
          "value (the run without payload, same cycle), and its degradation ratio "
          "(payload / nominal) is below the model-free SMC's, on both joints.",
}


def _claim(cid: str, controller: str | None, holds: bool | None, measured: dict[str, Any],
           **extra: Any) -> dict[str, Any]:
    c: dict[str, Any] = {"id": cid, "text": CLAIM_TEXT[cid], "holds": holds,
                         "measured": measured}
    if controller is not None:
        c["controller"] = controller
    c.update(extra)
    return c


def _missing(cid: str, controller: str, needed: list[str]) -> dict[str, Any]:
    return _claim(cid, controller, None, {"not_evaluated": f"needs runs of {needed}"})


def _all_finite(*arrays: Any) -> bool:
    return all(np.all(np.isfinite(np.asarray(a, float))) for a in arrays)


def model_hyperparameters(controller: Controller) -> list[str]:
    """Names of hyperparameters that hold a model object (anything with dynamics)."""
    return sorted(k for k, v in controller.get_params().items()
                  if any(hasattr(v, a) for a in ("mass_matrix", "bias", "forward_dynamics")))


def adaptation_increments(result: SimulationResult, window: tuple[float, float],
                          boundary_layer: float) -> dict[str, Any]:
    """Sums of the per-sample increments of K11 and slope1 = G11/G13 (C5).

    Sample k's increment is X[k+1] - X[k]: the adaptation made at sample k from S[k]
    (the logged gains are those that produced sample k's output). It is counted as
    outside the boundary layer if |S1[k]| > S_b, inside if |S1[k]| < S_b.
    """
    k = np.flatnonzero((result.t >= window[0] - 1e-12) & (result.t < window[1] - 1e-12))
    k = k[k + 1 < result.t.size]
    d = result.diagnostics
    S1 = d["S"][:, 0]
    K11 = d["K"][:, 0, 0]
    slope = d["G"][:, 0, 0] / d["G"][:, 0, 2]
    out_k = np.abs(S1[k]) > boundary_layer
    in_k = np.abs(S1[k]) < boundary_layer
    dK = K11[k + 1] - K11[k]
    ds = slope[k + 1] - slope[k]
    return {"window": list(window), "boundary_layer": boundary_layer,
            "samples_outside": int(out_k.sum()), "samples_inside": int(in_k.sum()),
            "K11_increment_outside": float(dK[out_k].sum()),
            "K11_increment_inside": float(dK[in_k].sum()),
            "slope1_increment_outside": float(ds[out_k].sum()),
            "slope1_increment_inside": float(ds[in_k].sum())}


def evaluate_claims(scenario: PaperScenario, results: dict[str, SimulationResult],
                    payload_results: dict[str, SimulationResult],
                    metrics: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """Measure C1-C6 for each NSMC variant that was run (see :data:`CLAIM_TEXT`).

    ``metrics`` is ``{name: controller_metrics(...)}`` over the final cycle. A claim whose
    runs are missing gets ``holds = None`` and says which runs it needs.
    """
    from .. import metrics as mt

    claims: list[dict[str, Any]] = []
    variants = [v for v in NSMC_VARIANTS if v in results]
    for v in variants:
        mv = metrics[v]
        # C1
        if "smc_sign" in metrics:
            ci, ci_ref = np.asarray(mv["chattering_index"], float), np.asarray(
                metrics["smc_sign"]["chattering_index"], float)
            ratio = ci / ci_ref
            holds = _all_finite(ratio) and bool(np.all(ci <= 0.01 * ci_ref))
            claims.append(_claim("C1", v, holds, {
                "chattering_index": _floats(ci), "smc_sign_chattering_index": _floats(ci_ref),
                "ratio": _floats(ratio), "threshold": 0.01}))
        else:
            claims.append(_missing("C1", v, ["smc_sign"]))
        # C2
        if "smc_model_free" in metrics:
            e, e_ref = np.asarray(mv["rms_error"], float), np.asarray(
                metrics["smc_model_free"]["rms_error"], float)
            ratio = e / e_ref
            ok = _all_finite(ratio)
            claims.append(_claim("C2", v, ok and bool(np.all(ratio < 1.0)), {
                "rms_error": _floats(e), "smc_model_free_rms_error": _floats(e_ref),
                "ratio": _floats(ratio), "target_ratio": 0.2},
                meets_target=ok and bool(np.all(ratio <= 0.2))))
        else:
            claims.append(_missing("C2", v, ["smc_model_free"]))
        # C3: by construction
        c = scenario.controller(v)
        hyper = model_hyperparameters(c)
        claims.append(_claim("C3", v, (not c.needs_model) and not hyper,
                             {"needs_model": bool(c.needs_model),
                              "model_hyperparameters": hyper}))
        # C4
        corr = np.asarray(mv["ueq_correlation"], float)
        rel = np.asarray(mv["ueq_relative_error"], float)
        ok = _all_finite(corr, rel)
        claims.append(_claim("C4", v, ok and bool(np.all(corr >= 0.9) and np.all(rel <= 0.3)),
                             {"ueq_correlation": _floats(corr),
                              "ueq_relative_error": _floats(rel),
                              "thresholds": {"correlation": 0.9, "relative_error": 0.3},
                              "targets": {"correlation": 0.99, "relative_error": 0.1}},
                             meets_target=ok and bool(np.all(corr >= 0.99)
                                                      and np.all(rel <= 0.1))))
        # C5
        inc = adaptation_increments(results[v], scenario.initial_window(),
                                    boundary_layer_of(scenario, v))
        holds5 = (inc["K11_increment_outside"] > 0 and inc["K11_increment_inside"] < 0
                  and inc["slope1_increment_outside"] < 0
                  and inc["slope1_increment_inside"] > 0)
        claims.append(_claim("C5", v, bool(holds5), inc))
        # C6
        need = [n for n in (v, "smc_model_free") if n not in payload_results]
        if need or "smc_model_free" not in results:
            claims.append(_missing("C6", v, [f"{n} (payload)" for n in need]
                                   + ([] if "smc_model_free" in results
                                      else ["smc_model_free"])))
            continue
        w = scenario.payload_window()
        after = np.asarray(mt.rms_error(payload_results[v], w), float)
        nominal = np.asarray(mt.rms_error(results[v], w), float)
        after_mf = np.asarray(mt.rms_error(payload_results["smc_model_free"], w), float)
        nominal_mf = np.asarray(mt.rms_error(results["smc_model_free"], w), float)
        ratio, ratio_mf = after / nominal, after_mf / nominal_mf
        ok = (_all_finite(ratio, ratio_mf) and payload_results[v].success
              and payload_results["smc_model_free"].success)
        holds6 = ok and bool(np.all(ratio <= 2.0) and np.all(ratio < ratio_mf))
        claims.append(_claim("C6", v, holds6, {
            "payload_mass": scenario.payload_mass, "change_time": scenario.change_time,
            "window_after": list(w), "rms_error_after": _floats(after),
            "rms_error_nominal": _floats(nominal), "ratio": _floats(ratio),
            "smc_model_free_rms_error_after": _floats(after_mf),
            "smc_model_free_rms_error_nominal": _floats(nominal_mf),
            "smc_model_free_ratio": _floats(ratio_mf), "max_ratio": 2.0}))
    return claims


def metrics_document(scenario: PaperScenario, results: dict[str, SimulationResult],
                     payload_results: dict[str, SimulationResult],
                     wall_times: dict[str, float] | None = None) -> dict[str, Any]:
    """The ``metrics.json`` document: version, scenario, window, controllers, claims."""
    per: dict[str, dict[str, Any]] = {}
    for name, r in results.items():
        per[name] = controller_metrics(r, scenario, name)
        if wall_times and name in wall_times:
            per[name]["wall_time_s"] = wall_times[name]
        if name in payload_results:
            pm = controller_metrics(payload_results[name], scenario, name)
            pm = {k: pm[k] for k in ("success", "message", "rms_error", "max_abs_error",
                                     "chattering_index", "control_rms",
                                     "saturation_fraction")}
            per[name]["payload"] = pm
    return {"nsmc_version": __version__, "scenario": scenario.to_dict(),
            "window": {"final": list(scenario.final_window())}, "controllers": per,
            "claims": evaluate_claims(scenario, results, payload_results, per)}
