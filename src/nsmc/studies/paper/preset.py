"""The paper's experiment (Ertugrul & Kaynak 2000, Sec. 5) as data, and its claims.

:class:`PaperScenario` names everything a run needs: the plant (the IMI-class two-link
direct-drive arm, :meth:`TwoLinkArm.paper`), the reference (:func:`paper_reference`,
period 4 s), the "deliberately introduced" initial error (0.1, 0.1) rad, the sampled-data
timing (Ts = 2 ms, torque held over 4 RK4 substeps) and the set of controllers compared,
built by name with :meth:`PaperScenario.controller`:

``pd_bandwidth``
    Independent-joint PD with poles at ``pd_bandwidth`` (default 20 rad/s, critically
    damped) for the joint inertias diag M(0): the same bandwidth as the sliding surfaces
    S_i = 20 e_i + e_i' of G_init and as the computed-torque outer loop.
``computed_torque``
    Computed torque with the nominal model.
``smc_sign``, ``smc_sat``, ``smc_sigmoid``
    Classical SMC (14)-(18) with the nominal model's U_eq (15), G = G_init, K = K_init:
    the presets of those names (``smc`` with that ``switching``; ``smc`` itself is
    ``smc_sigmoid``).
``smc_model_free``
    U = K h(G E) with the same fixed gains and no equivalent control (both networks
    frozen): the SMC the paper's NSMC improves on without a model.
``nsmc``
    The faithful NSMC, :meth:`NSMC.paper`.
``nsmc_recommended``
    :meth:`NSMC.recommended` sized for the paper arm and its reference by the rule every
    arm gets (:func:`nsmc.controllers.nsmc.recommended_sizing`).
``nsmc_recommended_model_free``
    Its exact model-free twin, :meth:`NSMC.model_free` (same G and K, networks off).

C2 and C6 compare each NSMC variant with its own twin (:data:`TWINS`).

The model-based controllers (computed torque, classical SMC) get their own nominal arm,
``TwoLinkArm.paper().scaled(nominal_scale)``: with the default ``nominal_scale = 1`` it
has the true parameters, as the paper's classical SMC knows the model.

Any other registered controller preset (``nsmc.controllers.presets()``) can be named
too: it is built for the paper arm by its own sizing rule.

The robustness scenario (claim C6) is the same run with a tip payload of
``payload_mass`` kg added at ``duration / 2``.

This module is a *preset* of the experiment pipeline (:mod:`.pipeline`):
:meth:`PaperScenario.scenarios` returns the named runs, :class:`PaperClaims` is the
claims plug-in (:func:`evaluate_claims` measures the paper's claims C1-C6 from the runs;
every verdict is computed from the numbers, never set by hand), and the paper's
figures (Figs. 7-18) are registered here with their captions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ... import __version__, plots
from ... import metrics as mt
from ...controllers import NSMC, ComputedTorque, Controller
from ...controllers.nsmc import MODEL_FREE
from ...controllers.registry import build_controller, presets
from ...errors import ConfigError
from ...figures import FigureContext, figure_group, register_figure
from ...io import to_jsonable
from ...plants import TwoLinkArm
from ...report import claim_numbers, claims_list, num
from ...scenario import Scenario, scenario_metrics
from ...scenario.document import Experiment, document
from ...sim import SimOptions, SimulationResult
from ...trajectories import final_cycle, paper_reference

# Simulated time of the full reproduction, s: 50 reference cycles, chosen so that NN1
# (trained online by feedback-error learning, mu = 0.04) has time to converge.
DEFAULT_DURATION = 200.0
# Simulated time of ``nsmc reproduce --quick``, s: two reference cycles.
QUICK_DURATION = 8.0

CONTROLLERS = ("pd_bandwidth", "computed_torque", "smc_sign", "smc_sat", "smc_sigmoid",
               "smc_model_free", "nsmc", "nsmc_recommended", "nsmc_recommended_model_free")
# the literature baselines NSMC is measured against (docs/baselines.md), each built for
# the paper arm by its own sizing rule
BASELINES = ("super_twisting", "adaptive_smc", "terminal_smc", "slotine_li", "rbf_smc",
             "fel")
# what `nsmc reproduce` runs by default
DEFAULT_CONTROLLERS = CONTROLLERS + BASELINES
# run a second time with the mid-run payload (C6)
ROBUSTNESS_CONTROLLERS = ("nsmc", "nsmc_recommended", "smc_model_free",
                          "nsmc_recommended_model_free") + BASELINES
NSMC_VARIANTS = ("nsmc", "nsmc_recommended")
#: each NSMC variant's model-free twin (same G and K, both networks off), which C2 and C6
#: compare it with
TWINS = {"nsmc": "smc_model_free", "nsmc_recommended": "nsmc_recommended_model_free"}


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
    identify : {"none", "model"}
        Size the recommended NSMC, its twin and the registered baselines from the paper
        arm's identification read off its model (docs/identification.md); "none": the
        rules without one. The faithful form and the paper's own comparison set keep
        their published values either way.
    """

    duration: float = DEFAULT_DURATION
    initial_error: tuple[float, float] = (0.1, 0.1)
    Ts: float = 0.002
    substeps: int = 4
    nominal_scale: float = 1.0
    payload_mass: float = 2.0
    pd_bandwidth: float = 20.0
    seed: int = 0
    identify: str = "none"

    def __post_init__(self) -> None:
        period = self.period
        if self.identify not in ("none", "model"):
            raise ConfigError("identify", self.identify, "one of ('none', 'model')")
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
        if name == "pd_bandwidth":  # the preset: poles at pd_bandwidth on diag M(0)
            return build_controller(name, self.plant(), self.Ts, bandwidth=self.pd_bandwidth)
        if name == "computed_torque":
            return ComputedTorque(nominal=self.nominal())
        if name in ("smc_sign", "smc_sat", "smc_sigmoid"):  # the presets: G_init, K_init
            return build_controller(name, self.plant(), self.Ts,
                                    nominal_scale=self.nominal_scale)
        if name == "smc_model_free":  # the faithful form's twin: the published gains
            return NSMC.paper(Ts=self.Ts, **MODEL_FREE)
        if name == "nsmc":
            return NSMC.paper(Ts=self.Ts)
        ident = self.identification()
        if name == "nsmc_recommended":
            return NSMC.recommended(self.plant(), self.reference(), Ts=self.Ts,
                                    identification=ident)
        if name == "nsmc_recommended_model_free":
            return NSMC.model_free(self.plant(), self.reference(), Ts=self.Ts,
                                   identification=ident)
        if name in presets():  # any other registered controller, by its own sizing rule
            return build_controller(name, self.plant(), self.Ts, reference=self.reference(),
                                    identification=ident)
        raise ConfigError("controller", name, f"one of {', '.join(controller_names())}")

    def identification(self) -> Any:
        """The paper arm's identification from its model, or None (``identify``)."""
        if self.identify == "none":
            return None
        from ...identify import from_model

        return from_model(self.plant(), self.reference(), self.Ts, options=self.options())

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
        if self.identify == "none":  # the records of runs without one stay as they were
            del d["identify"]
        d["initial_error"] = list(self.initial_error)
        d["period"] = self.period
        d["change_time"] = self.change_time
        d["plant"] = self.plant().params.to_dict()
        d["payload_plant"] = self.payload_plant().params.to_dict()
        d["nominal"] = self.nominal().params.to_dict()
        d["reference"] = self.reference().to_dict()
        d["options"] = self.options().to_dict()
        d["controllers"] = {n: {"class": type(c).__name__, "params": to_jsonable(
            {k: v for k, v in c.get_params().items() if k != "nominal"})}
            for n in CONTROLLERS for c in [self.controller(n)]}
        return d

    def scenario(self, name: str, payload: bool = False) -> Scenario:
        """The pipeline scenario of controller ``name`` (``<name>_payload``, a variant
        of ``name``, with the mid-run payload)."""
        return Scenario(
            name=f"{name}_payload" if payload else name, plant=self.plant(),
            controller=self.controller(name), reference=self.reference(),
            options=self.options(payload), duration=self.duration, seed=self.seed,
            initial_error=list(self.initial_error), window=self.final_window(),
            variant_of=name if payload else None, variant="payload" if payload else None)

    def scenarios(self, names: Sequence[str] = DEFAULT_CONTROLLERS) -> list[Scenario]:
        """Every run of a reproduction: each controller, then the payload runs of those in
        ROBUSTNESS_CONTROLLERS."""
        return ([self.scenario(n) for n in names]
                + [self.scenario(n, payload=True) for n in names
                   if n in ROBUSTNESS_CONTROLLERS])

    def experiment(self, names: Sequence[str] = DEFAULT_CONTROLLERS) -> Experiment:
        """How the pipeline reports a reproduction of ``names``."""
        shown = next((v for v in reversed(NSMC_VARIANTS) if v in names), None)
        note = (f"Figs. 8-18 show the `{shown}` run." if shown else
                "Figs. 8-18 need an NSMC run (`nsmc` or `nsmc_recommended`); none was run.")
        figures = (figure_group("paper") if shown else ["fig07_reference.png"]) + \
            figure_group("compare")
        return Experiment(
            title=f"Reproduction of Ertugrul & Kaynak (2000), nsmc {__version__}",
            describe=self.to_dict(), intro=intro_lines, figures=figures, primary=shown,
            claims=PaperClaims(self), figure_note=note)


def controller_names() -> list[str]:
    """The paper's comparison set, then every other registered preset."""
    return list(CONTROLLERS) + [n for n in presets() if n not in CONTROLLERS]


def run(scenario: PaperScenario, name: str, *, payload: bool = False) -> SimulationResult:
    """Simulate controller ``name`` in ``scenario`` (with the mid-run payload if asked)."""
    return scenario.scenario(name, payload).simulate()


# --- metrics ---------------------------------------------------------------------------
def _floats(a: Any) -> list[float | None]:
    """A per-joint array as a JSON list (NaN and inf -> None)."""
    return [float(x) if np.isfinite(x) else None for x in np.atleast_1d(np.asarray(a, float))]


def boundary_layer_of(scenario: PaperScenario, name: str) -> float:
    """S_b used for reaching time: the controller's own, else the paper NSMC's."""
    return float(scenario.scenario(name).metric_context().boundary_layer)


def controller_metrics(result: SimulationResult, scenario: PaperScenario, name: str
                       ) -> dict[str, Any]:
    """The metrics of one run over the final cycle, as the pipeline reports them."""
    return to_jsonable(scenario_metrics(scenario.scenario(name), result))


# --- claims ----------------------------------------------------------------------------
CLAIM_TEXT = {
    "C1": "Chattering is eliminated: the NSMC's chattering index over the final cycle is "
          "<= 1% of the sign-switching SMC's on both joints.",
    "C2": "The error performance of SMC is improved: the NSMC's final-cycle RMS error is "
          "below its model-free twin's (U = K h(G E), same initial gains) on both joints "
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
          "(payload / nominal) is below its model-free twin's, on both joints.",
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
        tw = TWINS[v]  # the model-free twin C2 and C6 compare with
        # C2
        if tw in metrics:
            e, e_ref = np.asarray(mv["rms_error"], float), np.asarray(
                metrics[tw]["rms_error"], float)
            ratio = e / e_ref
            ok = _all_finite(ratio)
            claims.append(_claim("C2", v, ok and bool(np.all(ratio < 1.0)), {
                "rms_error": _floats(e), "twin": tw, "twin_rms_error": _floats(e_ref),
                "ratio": _floats(ratio), "target_ratio": 0.2},
                meets_target=ok and bool(np.all(ratio <= 0.2))))
        else:
            claims.append(_missing("C2", v, [tw]))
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
        need = [n for n in (v, tw) if n not in payload_results]
        if need or tw not in results:
            claims.append(_missing("C6", v, [f"{n} (payload)" for n in need]
                                   + ([] if tw in results else [tw])))
            continue
        w = scenario.payload_window()
        after = np.asarray(mt.rms_error(payload_results[v], w), float)
        nominal = np.asarray(mt.rms_error(results[v], w), float)
        after_mf = np.asarray(mt.rms_error(payload_results[tw], w), float)
        nominal_mf = np.asarray(mt.rms_error(results[tw], w), float)
        ratio, ratio_mf = after / nominal, after_mf / nominal_mf
        ok = (_all_finite(ratio, ratio_mf) and payload_results[v].success
              and payload_results[tw].success)
        holds6 = ok and bool(np.all(ratio <= 2.0) and np.all(ratio < ratio_mf))
        claims.append(_claim("C6", v, holds6, {
            "payload_mass": scenario.payload_mass, "change_time": scenario.change_time,
            "window_after": list(w), "rms_error_after": _floats(after),
            "rms_error_nominal": _floats(nominal), "ratio": _floats(ratio),
            "twin": tw, "twin_rms_error_after": _floats(after_mf),
            "twin_rms_error_nominal": _floats(nominal_mf),
            "twin_ratio": _floats(ratio_mf), "max_ratio": 2.0}))
    return claims


def metrics_document(scenario: PaperScenario, results: dict[str, SimulationResult],
                     payload_results: dict[str, SimulationResult]) -> dict[str, Any]:
    """The ``metrics.json`` document of runs made elsewhere (by controller name), as
    :func:`nsmc.experiments.pipeline.run_experiment` writes it."""
    names = list(results)
    by_name = {**results, **{f"{n}_payload": r for n, r in payload_results.items()}}
    scenarios = [scenario.scenario(n) for n in names] + [
        scenario.scenario(n, payload=True) for n in payload_results]
    return document(scenarios, by_name, scenario.experiment(names))


class PaperClaims:
    """The claims plug-in of the paper preset: C1-C6 and their report section."""

    def __init__(self, scenario: PaperScenario) -> None:
        self.scenario = scenario

    def evaluate(self, doc: dict[str, Any], runs: dict[str, SimulationResult],
                 variants: dict[str, dict[str, SimulationResult]]) -> list[dict[str, Any]]:
        payload = {n: v["payload"] for n, v in variants.items() if "payload" in v}
        return evaluate_claims(self.scenario, runs, payload, doc["controllers"])

    def markdown(self, doc: dict[str, Any]) -> list[str]:
        L = ["## Claims", "", "Each verdict is computed from the measured numbers below.", "",
             *claims_list(doc["claims"]), ""]
        failing = [claim_failure_sentence(c) for c in doc["claims"] if c["holds"] is False]
        if failing:
            L += ["### Where the claims fail", "", *(f"- {x}" for x in failing), ""]
        cav = caveats(doc["claims"])
        if cav:
            L += ["### Caveats", "", *(f"- {x}" for x in cav), ""]
        return L


# --- the report's paper-specific text ----------------------------------------------------
def intro_lines(doc: dict[str, Any]) -> list[str]:
    """The scenario section of the reproduction's report."""
    sc = doc["scenario"]
    w = doc["window"]["final"]
    wall = doc.get("wall_time_s")
    return [
        "## Bottom line", "",
        *(f"- {x}" for x in bottom_line(doc.get("claims", []))), "",
        "## Scenario", "",
        f"- Plant: two-link direct-drive arm (IMI class), p1..p3 = "
        f"{num([sc['plant']['p1'], sc['plant']['p2'], sc['plant']['p3']])} kg m^2, "
        f"viscous friction {num(sc['plant']['viscous'])} N m s, Coulomb "
        f"{num(sc['plant']['coulomb'])} N m, torque limits {num(sc['plant']['tau_max'])}"
        f" N m.",
        f"- Reference: the paper-style point-to-point cycle (period {num(sc['period'])} s);"
        f" initial error {num(sc['initial_error'])} rad.",
        f"- Sampled data: Ts = {num(sc['Ts'])} s, torque held over {sc['substeps']} RK4 "
        f"substeps.",
        f"- {duration_sentence(sc)} Metrics over the final cycle "
        f"[{num(w[0])}, {num(w[1])}) s.",
        f"- Model-based controllers use the nominal arm scaled by "
        f"{num(sc['nominal_scale'])} (1 = exact model). Robustness runs add "
        f"{num(sc['payload_mass'])} kg at the tip at t = {num(sc['change_time'])} s.",
        f"- Seed {sc['seed']}." + (f" Wall time of the whole reproduction: {wall:.1f} s."
                                   if wall is not None else ""),
        *preset_difference(sc),
        "- Chattering index: total variation of the applied torque per second; HF power "
        "ratio: share of the torque's power above 50 Hz; reaching time: first time from "
        "which |S| stays within S_b for 0.1 s; U_eq corr. / rel. error: the controller's "
        "U_eq against the true equivalent control along its surface (15).",
    ]


def duration_sentence(sc: dict[str, Any]) -> str:
    d, cycles = sc["duration"], sc["duration"] / sc["period"]
    head = f"Duration {num(d)} s ({num(cycles)} reference cycles)"
    if d == DEFAULT_DURATION:
        return f"{head}, the default, chosen to let NN1 converge."
    if d < DEFAULT_DURATION:
        return (f"{head}: shorter than the default {num(DEFAULT_DURATION)} s, which is "
                f"chosen to let NN1 converge; the verdicts of this run describe an NN1 "
                f"that is still learning.")
    return f"{head} (the default {num(DEFAULT_DURATION)} s is chosen to let NN1 converge)."


def preset_difference(sc: dict[str, Any]) -> list[str]:
    """How ``nsmc_recommended`` differs from the faithful ``nsmc`` (hyperparameters)."""
    cs = sc.get("controllers", {})
    if "nsmc" not in cs or "nsmc_recommended" not in cs:
        return []
    a, b = cs["nsmc"]["params"], cs["nsmc_recommended"]["params"]
    diff = [f"{k} = {num(b[k])} (faithful: {num(a.get(k))})" for k in b
            if a.get(k) != b[k]]
    if not diff:
        return ["- `nsmc_recommended` has the same hyperparameters as the faithful `nsmc`."]
    return ["- `nsmc_recommended` differs from the faithful `nsmc` in: " + "; ".join(diff)
            + "."]


def claim_failure_sentence(c: dict[str, Any]) -> str:
    """A plain statement of what was measured where a claim fails."""
    m = c["measured"]
    who = f"`{c.get('controller', 'nsmc')}`"
    cid = c["id"]
    if cid == "C1":
        return (f"{who} does not eliminate chattering by this measure: its chattering index "
                f"is {num(m['ratio'])} of the sign SMC's (base, elbow), above the 1% "
                f"threshold.")
    if cid == "C2":
        return (f"{who} does not improve on the model-free SMC here: its final-cycle RMS "
                f"error is {num(m['ratio'])} times its model-free twin's ({m['twin']}).")
    if cid == "C3":
        return f"{who} uses a model: {claim_numbers(m)}."
    if cid == "C4":
        return (f"NN1 of {who} has not learned the equivalent control by the final cycle: "
                f"correlation {num(m['ueq_correlation'])}, relative error "
                f"{num(m['ueq_relative_error'])} (needed >= 0.9 and <= 0.3).")
    if cid == "C5":
        return (f"The adaptation of {who} over the first cycle does not follow Figs. 13-16: "
                f"K11 increments outside/inside the boundary layer "
                f"{num(m['K11_increment_outside'])} / {num(m['K11_increment_inside'])} N m "
                f"(expected + / -), slope1 increments "
                f"{num(m['slope1_increment_outside'])} / "
                f"{num(m['slope1_increment_inside'])} 1/s (expected - / +).")
    if cid == "C6":
        r, r_mf = m["ratio"], m["twin_ratio"]
        within = all(x is not None and x <= m["max_ratio"] for x in r)
        less = all(a is not None and b is not None and a < b for a, b in zip(r, r_mf,
                                                                             strict=True))
        why = []
        if not within:
            why.append(f"the error grows beyond {num(m['max_ratio'])}x")
        if not less:
            why.append(f"it does not degrade less than its model-free twin ({m['twin']}) "
                       "on every joint")
        reason = " and ".join(why) or "a run failed"
        return (f"{who} is not shown robust to the payload ({reason}): RMS error with "
                f"payload / nominal = {num(r)} against the twin's {num(r_mf)}.")
    return f"{who} fails {cid}: {claim_numbers(m)}."


#: what each NSMC variant is called in the bottom line
VARIANT_NAMES = {"nsmc": "the faithful form (`nsmc`, the paper as printed)",
                 "nsmc_recommended": "the recommended form (`nsmc_recommended`)"}
CLAIM_SHORT = {"C1": "chattering eliminated", "C2": "error below the model-free twin's",
               "C3": "no plant model", "C4": "NN1 learns U_eq",
               "C5": "adaptation as Figs. 13-16", "C6": "robust to a payload"}


def _short_why(c: dict[str, Any]) -> str:
    """The measured number behind a failed claim, in a few words."""
    m, cid = c["measured"], c["id"]
    if cid in ("C1", "C2"):
        return f"ratio {num(m['ratio'])}" + (" to the twin" if cid == "C2" else "")
    if cid == "C4":
        return f"corr. {num(m['ueq_correlation'])}, rel. error {num(m['ueq_relative_error'])}"
    if cid == "C5":
        return (f"slope1 increments outside/inside {num(m['slope1_increment_outside'])} / "
                f"{num(m['slope1_increment_inside'])}")
    if cid == "C6":
        return f"payload/nominal {num(m['ratio'])} vs the twin's {num(m['twin_ratio'])}"
    return claim_numbers(m)


def bottom_line(claims: Sequence[dict[str, Any]], report: str = "report.md") -> list[str]:
    """Three lines: which claims reproduced (per NSMC variant), which did not and the
    measured reason, and where the report is."""
    held: dict[str, list[str]] = {}
    failed: dict[str, list[dict[str, Any]]] = {}
    missing: dict[str, list[str]] = {}
    for c in claims:
        who = str(c.get("controller", "nsmc"))
        if c["holds"] is False:
            failed.setdefault(who, []).append(c)
        else:
            (held if c["holds"] else missing).setdefault(who, []).append(str(c["id"]))
    order = [v for v in NSMC_VARIANTS if v in held or v in failed or v in missing]
    if not order:
        return ["Reproduced: no claim was evaluated (no NSMC variant ran).",
                "Not reproduced: -.", f"Report: {report}."]

    def name(v: str) -> str:
        return VARIANT_NAMES.get(v, f"`{v}`")

    ok = "; ".join(f"{name(v)}: {', '.join(held.get(v, [])) or 'none'}" for v in order)
    bad = "; ".join(
        f"{name(v)}: " + (", ".join(f"{c['id']} {CLAIM_SHORT.get(c['id'], '')} "
                                    f"({_short_why(c)})" for c in failed[v]))
        for v in order if failed.get(v))
    not_run = sorted({i for v in order for i in missing.get(v, [])})
    tail = f"; not evaluated: {', '.join(not_run)} (their runs are missing)" if not_run else ""
    return [f"Reproduced: {ok}.",
            f"Not reproduced: {bad or 'none'}{tail}.",
            f"Report: {report} (every controller's metrics, each claim's numbers, the "
            f"figures); why each reading differs from the paper: docs/reproduction.md."]


def caveats(claims: Sequence[dict[str, Any]]) -> list[str]:
    """Claims that hold only in a weak sense, stated with their numbers."""
    by = {(c["id"], c.get("controller")): c for c in claims}
    out = []
    for (cid, who), c in by.items():
        c2 = by.get(("C2", who))
        if cid == "C6" and c["holds"] and c2 is not None and c2["holds"] is False:
            out.append(f"C6 holds for `{who}` only relative to its own nominal error, which "
                       f"is already {num(c2['measured']['ratio'])} times the model-free "
                       f"SMC's (C2).")
        if cid in ("C2", "C4") and c["holds"] and c.get("meets_target") is False:
            out.append(f"{cid} holds for `{who}` at its threshold but not at the paper's "
                       f"target (see the measured numbers above).")
    return out


# --- the paper's figures (Figs. 7-18), drawn from the shown NSMC run ----------------------
def _label(ctx: FigureContext) -> str:
    return f"NSMC ({ctx.primary})"


def _boundary_layer(r: SimulationResult) -> float:
    return float(r.params.get("controller", {}).get("params", {}).get(
        "boundary_layer", mt.DEFAULT_BOUNDARY_LAYER))


def _paper_figure(name: str, caption: str) -> Any:
    return register_figure(name, caption, groups=("paper",))


@_paper_figure("fig07_reference.png", "Fig. 7: reference joint positions and velocities.")
def _fig07(ctx: FigureContext) -> Any:
    r = ctx.main
    duration = float(r.t[-1] + r.Ts) if r is not None and r.t.size else ctx.final[1]
    Ts = r.Ts if r is not None else 0.002
    names = r.joint_names if r is not None else None
    return plots.fig_reference(ctx.reference, duration, Ts, names)


def _with_main(fn: Any) -> Any:
    def make(ctx: FigureContext) -> Any:
        r = ctx.main
        return None if r is None or not r.t.size else fn(ctx, r)
    return make


_paper_figure("fig08_errors.png", "Fig. 8: angular errors e = q_d - q; lower panel zoomed on "
              "the final cycle.")(_with_main(lambda c, r: plots.fig_errors(r, _label(c),
                                                                          c.final)))
_paper_figure("fig09_phase_base.png", "Fig. 9: phase plane (e1, e1') of the base joint; "
              "right panel the final cycle; dotted: the sliding line with the final G.")(
    _with_main(lambda c, r: plots.fig_phase(r, 0, _label(c), c.final,
                                            r.diagnostics["G"][-1])))
_paper_figure("fig10_phase_elbow.png", "Fig. 10: phase plane (e2, e2') of the elbow joint.")(
    _with_main(lambda c, r: plots.fig_phase(r, 1, _label(c), c.final,
                                            r.diagnostics["G"][-1])))
_paper_figure("fig11_G_lambda.png", "Fig. 11: adapted position slopes G11, G22; lower panel "
              "the first cycle.")(_with_main(lambda c, r: plots.fig_gains(
                  r, "G", [(0, 0), (1, 1)], 11, "position slopes G11, G22", "1/s",
                  _label(c), c.initial)))
_paper_figure("fig12_G_velocity.png", "Fig. 12: adapted velocity coefficients G13, G24.")(
    _with_main(lambda c, r: plots.fig_gains(r, "G", [(0, 2), (1, 3)], 12,
                                            "velocity coefficients G13, G24",
                                            "dimensionless", _label(c), c.initial)))
_paper_figure("fig13_K_diagonal.png", "Fig. 13: adapted diagonal gains K11, K22.")(
    _with_main(lambda c, r: plots.fig_gains(r, "K", [(0, 0), (1, 1)], 13,
                                            "diagonal gains K11, K22", "N m", _label(c),
                                            c.initial)))
_paper_figure("fig14_K_offdiagonal.png", "Fig. 14: adapted off-diagonal gains K12, K21.")(
    _with_main(lambda c, r: plots.fig_gains(r, "K", [(0, 1), (1, 0)], 14,
                                            "off-diagonal gains K12, K21", "N m",
                                            _label(c), c.initial)))
_paper_figure("fig15_slope_S_e.png", "Fig. 15: slope1 = G11/G13, S1 and e1 at the start, "
              "each shifted/scaled to [-1, 1] for clarity (scale factors in the legend); "
              "grey: |S1| < S_b.")(_with_main(lambda c, r: plots.fig_slope_S_e(
                  r, _label(c), c.initial, _boundary_layer(r))))
_paper_figure("fig16_K11_S1.png", "Fig. 16: K11 and S1 at the start; grey: |S1| < S_b.")(
    _with_main(lambda c, r: plots.fig_K11_S1(r, _label(c), c.initial, _boundary_layer(r))))
_paper_figure("fig17_control.png", "Fig. 17: applied control torques; lower panel the final "
              "cycle.")(_with_main(lambda c, r: plots.fig_control(r, _label(c), c.final)))
_paper_figure("fig18_equivalent_control.png", "Fig. 18: NN1's estimate U_eq_hat "
              "(solid/dashed) with the true equivalent control along the surface (light, "
              "dashed) for comparison.")(_with_main(lambda c, r: plots.fig_equivalent_control(
                  r, _label(c), c.final, mt.true_equivalent_control(r, c.plant))))
