"""The suite's conditions: named faults applied to any standard arm, in one registry.

A condition (what ``nsmc suite --scenarios`` names, and the ``scenario`` of each suite
run; not a :class:`nsmc.scenario.Scenario`, which is one whole run) is a name, a
sentence and a function ``apply(ctx) -> ConditionSetup`` of an
:class:`ArmContext` (the arm's plant, reference, sample time, run length and the
peak torque its reference needs). The setup says what differs from the nominal run:
simulator options (:class:`nsmc.sim.SimOptions` keywords: a disturbance, a mid-run
plant change, sensors, delay, sample time) and, for model-based controllers, the
error of their nominal model (``nominal_scale``). A condition that cannot apply to an
arm raises :class:`NotApplicable` with the reason (a friction change on an arm without
friction, a payload on a plant that cannot carry one). Magnitudes are scaled per arm
from the arm's own numbers, never tuned per arm by hand; :func:`describe` states them.

Add a condition in one place::

    @register_suite_condition("my_fault", "What it does, in one sentence.")
    def _my_fault(ctx):
        return ConditionSetup(options={"delay": True}, describe={"delay": "1 sample"})
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...errors import ConfigError
from ...plants.base import DynamicsModel, VariantPlant

#: position error at t = 0 drawn per seed, uniform in +-this per joint, rad
INITIAL_ERROR_MAX = 0.1
#: model error of the model-based controllers' nominal model (+-30 %)
MODEL_ERROR = 0.3
#: tip payloads tried, kg: the largest the arm's torque limits carry along the reference
PAYLOADS = (2.0, 1.0, 0.5, 0.25)
#: a payload is carried if the inverse dynamics stays within this share of the limits
PAYLOAD_MAX_RATIO = 0.9
#: step disturbance, share of the reference's peak torque per joint
STEP_SHARE = 0.2
#: multi-sine amplitude a, share of the peak torque (d peaks at 5 a)
MULTISINE_SHARE = 0.1
#: encoder resolution (counts per revolution) and position noise (rad) of the sensor
#: scenarios: a 16-bit encoder and noise of the order of one count
ENCODER_COUNTS = 2 ** 16
POSITION_NOISE = 1e-4
#: the realistic-sensor scenario: an 18-bit joint encoder (no further position noise),
#: velocity by backward difference, and the current sensor's noise as torque noise of
#: this share of each joint's torque limit (sd, white, held over each sample)
REALISTIC_ENCODER_COUNTS = 2 ** 18
CURRENT_NOISE_SHARE = 0.005
#: the slow-sampling scenario's sample time, s
SLOW_TS = 0.005
#: integration step the substeps aim at, s (substeps = ceil(Ts / step)): 0.5 ms on the
#: compiled arms (4 substeps at 2 ms, as ``nsmc reproduce``), 1 ms on the arms simulated
#: in Python, whose integration is most of a suite's time
PLANT_STEP = 0.0005
PLANT_STEP_PYTHON = 0.001


class NotApplicable(Exception):  # noqa: N818 - a verdict, not an error
    """A condition or controller that cannot run on an arm, with the reason."""


@dataclass(frozen=True)
class ArmContext:
    """What a condition may use of an arm.

    Attributes
    ----------
    name : str
        The arm's registered name.
    plant : Plant
        The simulated plant (before any change).
    reference : Reference
        The arm's scenario reference.
    Ts : float
        The arm's sample time, s.
    duration : float
        Length of each run, s.
    period : float
        The reference's period, s.
    peak_torque : array (m,)
        Peak |tau| of the inverse dynamics along one period of the reference, N m.
    ddq_max : float
        Largest |q_d''| over joints and time, rad/s^2.
    accel_max : array (m,)
        Per joint i the largest acceleration the torque limits can give at the
        reference's start, sum_j |M(q_d(0))^-1|_ij tau_max,j, rad/s^2 (a bound on
        |q_i''| of a closed loop that saturates, bias aside).
    compiled : bool
        The arm runs on the compiled engine (the analytic two-link arm).
    """

    name: str
    plant: Any
    reference: Any
    Ts: float
    duration: float
    period: float
    peak_torque: np.ndarray
    ddq_max: float
    accel_max: np.ndarray
    compiled: bool = True

    @property
    def mid(self) -> float:
        """Mid-run time of the changes, s (on the sample grid)."""
        return round(self.duration / 2.0 / self.Ts) * self.Ts


@dataclass(frozen=True)
class ConditionSetup:
    """What a condition changes for one arm.

    Attributes
    ----------
    options : dict
        Keywords of :class:`nsmc.sim.SimOptions` (``Ts``, ``disturbance``,
        ``change_time``, ``change_plant``, ``delay``, ``encoder_counts``, ...).
    nominal_scale : float or None
        Factor on the model-based controllers' nominal model (None: exact).
    describe : dict
        The magnitudes chosen for this arm, as JSON data (recorded with each run).
    """

    options: dict[str, Any] = field(default_factory=dict)
    nominal_scale: float | None = None
    describe: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SuiteCondition:
    """A registered condition: name, one-sentence description, ``apply`` and whether it
    concerns only model-based controllers (the others run it as their nominal run)."""

    name: str
    description: str
    apply: Callable[[ArmContext], ConditionSetup]
    model_only: bool = False


_CONDITIONS: dict[str, SuiteCondition] = {}


def register_suite_condition(name: str, description: str, apply: Callable[..., Any] | None = None,
                            *, model_only: bool = False) -> Any:
    """Register ``apply(ctx) -> ConditionSetup`` as condition ``name`` (also as a
    decorator: ``@register_suite_condition(name, description)``). ``model_only``: the
    condition changes only what model-based controllers see."""
    if not (isinstance(name, str) and name.isidentifier()):
        raise ValueError(f"scenario name {name!r} must be an identifier")

    def decorate(fn: Callable[[ArmContext], ConditionSetup]) -> Callable[..., Any]:
        _CONDITIONS[name] = SuiteCondition(name, description, fn, model_only)
        return fn

    return decorate(apply) if apply is not None else decorate


def unregister_suite_condition(name: str) -> None:
    """Remove condition ``name`` (a no-op if unknown): the undo of
    :func:`register_suite_condition`."""
    _CONDITIONS.pop(name, None)


def suite_conditions() -> dict[str, SuiteCondition]:
    """Every registered condition, in registration order."""
    return dict(_CONDITIONS)


def suite_condition(name: Any) -> SuiteCondition:
    """The condition ``name`` (ConfigError ``--scenarios`` if unknown)."""
    s = _CONDITIONS.get(name) if isinstance(name, str) else None
    if s is None:
        raise ConfigError("--scenarios", name, f"names from: {', '.join(_CONDITIONS)}")
    return s


def substeps_for(Ts: float, compiled: bool = True) -> int:
    """RK4 substeps per sample: the plant step at most :data:`PLANT_STEP` on the
    compiled arms, :data:`PLANT_STEP_PYTHON` on the others."""
    return max(1, math.ceil(Ts / (PLANT_STEP if compiled else PLANT_STEP_PYTHON) - 1e-9))


def initial_error(seed: int, n_joints: int) -> np.ndarray:
    """The initial position error of Monte Carlo run ``seed``: uniform in
    +-:data:`INITIAL_ERROR_MAX` rad per joint, from its own stream."""
    rng = np.random.default_rng([int(seed), 20000])
    return rng.uniform(-INITIAL_ERROR_MAX, INITIAL_ERROR_MAX, n_joints)


def acceleration_bound(plant: Any, q: Any) -> np.ndarray:
    """Per joint i, sum_j |M(q)^-1|_ij tau_max,j, rad/s^2 (inf without finite limits)."""
    limits = np.array(plant.tau_max, dtype=float)  # N m
    if not isinstance(plant, DynamicsModel):
        raise NotApplicable(f"{type(plant).__name__} has no mass matrix")
    Minv = np.linalg.inv(plant.mass_matrix(np.array(q, dtype=float)))
    return np.abs(Minv) @ limits


def inverse_dynamics_peak(plant: Any, reference: Any, period: float,
                          samples: int = 1000) -> np.ndarray:
    """Peak |M(q_d) q_d'' + bias(q_d, q_d')| per joint over one period, N m."""
    if not isinstance(plant, DynamicsModel):
        raise NotApplicable(f"{type(plant).__name__} has no mass matrix and bias")
    t = np.linspace(0.0, period, samples, endpoint=False)
    qd, dqd, ddqd = reference.evaluate(t)
    peak = np.zeros(int(plant.n_joints))
    for k in range(samples):
        tau = plant.mass_matrix(qd[k]) @ ddqd[k] + plant.bias(qd[k], dqd[k])
        np.maximum(peak, np.abs(tau), out=peak)
    return peak


# --- disturbances (picklable, printable: they travel to Dask workers and into records) ---
class StepDisturbance:
    """d(t) = amplitude for t >= start, else 0 (N m)."""

    def __init__(self, amplitude: Any, start: float) -> None:
        self.amplitude = np.asarray(amplitude, float)
        self.start = float(start)

    def __call__(self, t: float) -> np.ndarray:
        return self.amplitude if t >= self.start else 0.0 * self.amplitude

    def __repr__(self) -> str:
        return f"step(amplitude={self.amplitude.tolist()}, start={self.start})"


class MultiSineDisturbance:
    """d(t) = a (2 + 2 sin 3t + sin 5t), N m per joint (t in s, frequencies in rad/s)."""

    def __init__(self, a: Any) -> None:
        self.a = np.asarray(a, float)

    def __call__(self, t: float) -> np.ndarray:
        return self.a * (2.0 + 2.0 * math.sin(3.0 * t) + math.sin(5.0 * t))

    def __repr__(self) -> str:
        return f"multisine(a={self.a.tolist()}, d=a(2 + 2 sin 3t + sin 5t))"


class CurrentNoise:
    """Torque noise of a drive's current loop: d_k ~ N(0, sd_j^2) per joint, white,
    held over sample k = floor(t / Ts) (N m), from the stream of ``seed``.

    The suite gives each Monte Carlo run its own stream (:meth:`for_seed`); the draws
    of sample k do not depend on the order in which the times are asked for.
    """

    def __init__(self, sd: Any, Ts: float, seed: int = 0) -> None:
        self.sd = np.asarray(sd, float)
        self.Ts = float(Ts)
        self.seed = int(seed)
        self._draws = np.zeros((0, self.sd.size))

    def for_seed(self, seed: int) -> CurrentNoise:
        """The same noise level from the stream of ``seed``."""
        return CurrentNoise(self.sd, self.Ts, seed)

    def _extend(self, n: int) -> None:
        # whole blocks from one generator: sample k is the same however far it is drawn
        blocks = max(1, math.ceil(n / 4096))
        rng = np.random.default_rng([self.seed, 30000])
        self._draws = rng.standard_normal((blocks * 4096, self.sd.size))

    def __call__(self, t: float) -> np.ndarray:
        k = max(0, int(math.floor(t / self.Ts + 1e-9)))
        if k >= self._draws.shape[0]:
            self._extend(k + 1)
        return self.sd * self._draws[k]

    def __getstate__(self) -> dict[str, Any]:  # the draws are remade where needed
        return {"sd": self.sd, "Ts": self.Ts, "seed": self.seed}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["sd"], state["Ts"], state["seed"])  # type: ignore[misc]

    def __repr__(self) -> str:
        return f"current_noise(sd={self.sd.tolist()}, Ts={self.Ts}, seed={self.seed})"


def _rounded(a: np.ndarray) -> list[float]:
    return [float(f"{x:.4g}") for x in np.asarray(a, float)]


# --- the scenarios -------------------------------------------------------------------
@register_suite_condition("nominal", "The arm as modelled: exact sensors, no disturbance.")
def _nominal(ctx: ArmContext) -> ConditionSetup:
    return ConditionSetup()


def _variant(ctx: ArmContext) -> Any:
    if not isinstance(ctx.plant, VariantPlant):
        raise NotApplicable(f"{type(ctx.plant).__name__} supports no parameter change")
    return ctx.plant


@register_suite_condition(
    "payload", f"A tip payload added at mid-run: the largest of {PAYLOADS} kg whose inverse "
               f"dynamics along the reference stays within {PAYLOAD_MAX_RATIO:g} of the "
               f"torque limits.")
def _payload(ctx: ArmContext) -> ConditionSetup:
    plant = _variant(ctx)
    limit = np.asarray(plant.tau_max, float)
    for mass in PAYLOADS:
        try:
            after = plant.changed(payload=mass)
        except ConfigError as exc:
            raise NotApplicable(f"no payload on this arm ({exc.allowed})") from None
        peak = inverse_dynamics_peak(after, ctx.reference, ctx.period)
        if np.all(peak <= PAYLOAD_MAX_RATIO * limit):
            return ConditionSetup(
                options={"change_time": ctx.mid, "change_plant": after},
                describe={"payload_kg": mass, "time_s": ctx.mid,
                          "peak_torque_after": _rounded(peak)})
    raise NotApplicable(f"even {PAYLOADS[-1]} kg exceeds {PAYLOAD_MAX_RATIO:g} of the limits")


def _model_error(scale: float) -> Callable[[ArmContext], ConditionSetup]:
    def apply(ctx: ArmContext) -> ConditionSetup:
        return ConditionSetup(nominal_scale=scale, describe={"nominal_scale": scale})
    return apply


register_suite_condition(
    "model_minus30", f"Model-based controllers get a nominal model with every mass, inertia "
                     f"and friction coefficient at {1 - MODEL_ERROR:g} x the true one.",
    _model_error(1.0 - MODEL_ERROR), model_only=True)
register_suite_condition(
    "model_plus30", f"Model-based controllers get a nominal model with every mass, inertia "
                    f"and friction coefficient at {1 + MODEL_ERROR:g} x the true one.",
    _model_error(1.0 + MODEL_ERROR), model_only=True)


@register_suite_condition("friction_x2", "Viscous and Coulomb friction doubled at mid-run.")
def _friction(ctx: ArmContext) -> ConditionSetup:
    plant = _variant(ctx)
    after = plant.changed(friction_scale=2.0)
    m = int(plant.n_joints)
    q, dq, tau = np.full(m, 0.3), np.full(m, 0.5), np.zeros(m)
    if np.array_equal(plant.forward_dynamics(q, dq, tau), after.forward_dynamics(q, dq, tau)):
        raise NotApplicable("the arm has no friction to double")
    return ConditionSetup(options={"change_time": ctx.mid, "change_plant": after},
                         describe={"friction_scale": 2.0, "time_s": ctx.mid})


@register_suite_condition(
    "step_disturbance", f"A torque step of {STEP_SHARE:g} x the reference's peak torque per "
                        f"joint, from mid-run on.")
def _step(ctx: ArmContext) -> ConditionSetup:
    amp = STEP_SHARE * ctx.peak_torque
    return ConditionSetup(options={"disturbance": StepDisturbance(amp, ctx.mid)},
                         describe={"amplitude_Nm": _rounded(amp), "start_s": ctx.mid})


@register_suite_condition(
    "multisine_disturbance", f"d = a (2 + 2 sin 3t + sin 5t) N m from t = 0, a = "
                             f"{MULTISINE_SHARE:g} x the reference's peak torque per joint.")
def _multisine(ctx: ArmContext) -> ConditionSetup:
    a = MULTISINE_SHARE * ctx.peak_torque
    return ConditionSetup(options={"disturbance": MultiSineDisturbance(a)},
                         describe={"a_Nm": _rounded(a)})


def _sensors(estimator: str) -> Callable[[ArmContext], ConditionSetup]:
    def apply(ctx: ArmContext) -> ConditionSetup:
        opts: dict[str, Any] = {"encoder_counts": ENCODER_COUNTS, "noise_q": POSITION_NOISE,
                                "velocity_estimator": estimator}
        describe: dict[str, Any] = dict(opts)
        if estimator == "levant":
            # L bounds |q''| of the motion, transients and noise-driven motion included:
            # the reference's q_d'' is far too small (measured: L = 10 or 100 rad/s^2
            # loses the paper, Pelican and Slotine-Li arms under PD and NSMC)
            # (the same bound for every joint, the largest, made the other joints'
            # velocities noisier: one per joint)
            if not np.all(np.isfinite(ctx.accel_max)):
                raise NotApplicable("no finite torque limits to bound the acceleration")
            opts["levant_lipschitz"] = describe["levant_lipschitz"] = [
                float(f"{v:.4g}") for v in ctx.accel_max]
        return ConditionSetup(options=opts, describe=describe)
    return apply


register_suite_condition(
    "noise_backward_difference",
    f"{ENCODER_COUNTS}-count encoders plus Gaussian position noise (sd {POSITION_NOISE:g} "
    f"rad); velocity by backward difference of the measured positions.",
    _sensors("backward_difference"))
register_suite_condition(
    "noise_levant",
    "The same sensors; velocity by Levant's robust exact differentiator, L per joint = the "
    "largest acceleration of that joint the torque limits give at the reference's start.",
    _sensors("levant"))


@register_suite_condition(
    "noise_encoder_current",
    f"Realistic sensors: {REALISTIC_ENCODER_COUNTS}-count joint encoders, velocity by "
    f"backward difference, and current-sensor noise as white torque noise of sd "
    f"{100 * CURRENT_NOISE_SHARE:g} % of each joint's torque limit, held per sample.")
def _encoder_current(ctx: ArmContext) -> ConditionSetup:
    limits = np.asarray(ctx.plant.tau_max, float)
    if not np.all(np.isfinite(limits)):
        raise NotApplicable("no finite torque limits to scale the current noise")
    sd = CURRENT_NOISE_SHARE * limits
    return ConditionSetup(
        options={"encoder_counts": REALISTIC_ENCODER_COUNTS,
                 "velocity_estimator": "backward_difference",
                 "disturbance": CurrentNoise(sd, ctx.Ts)},
        describe={"encoder_counts": REALISTIC_ENCODER_COUNTS,
                  "velocity_estimator": "backward_difference",
                  "current_noise_sd_Nm": _rounded(sd)})


@register_suite_condition("delay", "A one-sample computation delay: u_k applied over "
                                  "[t_k+1, t_k+2).")
def _delay(ctx: ArmContext) -> ConditionSetup:
    return ConditionSetup(options={"delay": True}, describe={"delay_samples": 1})


@register_suite_condition(
    "ts_5ms", f"Sample time {SLOW_TS * 1e3:g} ms instead of the arm's own (controllers sized "
              f"for it by their rules).")
def _slow(ctx: ArmContext) -> ConditionSetup:
    return ConditionSetup(options={"Ts": SLOW_TS, "substeps": substeps_for(SLOW_TS,
                                                                           ctx.compiled)},
                         describe={"Ts": SLOW_TS})
