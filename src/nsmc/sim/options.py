"""Options of the sampled-data loop: sensors, actuator, disturbances, plant changes."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError

#: velocity estimators, in the order of the loop's codes (nsmc.sim.loop.VELOCITY_*)
VELOCITY_ESTIMATORS = ("sensed", "backward_difference", "levant")


def _is_int(x: Any) -> bool:
    return isinstance(x, int | np.integer) and not isinstance(x, bool | np.bool_)


def _is_real(x: Any) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(
        x, bool | np.bool_)


@dataclass(frozen=True)
class SimOptions:
    """What lies between the controller and the plant.

    Parameters
    ----------
    Ts : float
        Sample time, s (the paper: 2 ms).
    substeps : int
        RK4 steps per sample while the torque is held (plant step Ts / substeps).
    delay : bool
        One-sample computation delay: u_k is applied over [t_k+1, t_k+2); zero torque
        over the first sample.
    encoder_counts : int or None
        Position quantisation, counts per revolution (None: exact positions).
    velocity_from_position : bool
        Measured velocity = backward difference of the measured position / Ts (the first
        sample uses the true velocity, as no earlier sample exists). The same as
        ``velocity_estimator = "backward_difference"``.
    velocity_estimator : {"sensed", "backward_difference", "levant"} or None
        How the controller's velocity is obtained: the true velocity plus ``noise_dq``
        (a tachometer); the backward difference of measured positions; or Levant's
        robust exact differentiator of measured positions (Levant, Automatica 34
        (1998)), which is far less sensitive to encoder quantisation. None: from
        ``velocity_from_position``.
    levant_lipschitz : float or sequence of floats (m,)
        L of the Levant differentiator: a bound on |q''| of the motion, rad/s^2, for
        every joint or one per joint (its convergence time scales as 1/L, its error
        under quantisation eps as sqrt(eps L); one L for all joints sized for the
        fastest makes the others' velocities noisier:
        :meth:`nsmc.identify.Identification.levant_lipschitz` gives one per joint).
    noise_q, noise_dq : float
        Standard deviation of Gaussian noise added to measured positions (rad) and
        velocities (rad/s).
    noise_seed : int
        Seed of the sensor-noise generator.
    saturate : bool
        Clip the applied torque to the plant's ``tau_max``.
    disturbance : callable or None
        ``d(t) -> (m,)`` torque (N m) added to the applied torque; it is evaluated at the
        start of every RK4 substep and held over that substep.
    change_time : float or None
        At the first sample with t >= change_time the plant is replaced by
        ``change_plant`` (payload on/off, friction change).
    change_plant : plant or None
        The plant after the change.
    max_position, max_velocity : float
        Divergence bounds on |q| (rad) and |q'| (rad/s); beyond them (or on a
        non-finite state) the run stops with ``success=False``.
    """

    Ts: float = 0.002
    substeps: int = 4
    delay: bool = False
    encoder_counts: int | None = None
    velocity_from_position: bool = False
    velocity_estimator: str | None = None
    levant_lipschitz: float | tuple[float, ...] = 100.0
    noise_q: float = 0.0
    noise_dq: float = 0.0
    noise_seed: int = 0
    saturate: bool = True
    disturbance: Callable[[float], Any] | None = None
    change_time: float | None = None
    change_plant: Any = None
    max_position: float = 100.0
    max_velocity: float = 1000.0

    def __post_init__(self) -> None:
        if not (_is_real(self.Ts) and np.isfinite(self.Ts) and self.Ts > 0):
            raise ConfigError("sim.Ts", self.Ts, "a sample time > 0 (s)")
        if not (_is_int(self.substeps) and self.substeps >= 1):
            raise ConfigError("sim.substeps", self.substeps, "an integer >= 1")
        if self.encoder_counts is not None and not (
                _is_int(self.encoder_counts) and self.encoder_counts >= 2):
            raise ConfigError("sim.encoder_counts", self.encoder_counts,
                              "None or an integer >= 2 (counts per revolution)")
        for name in ("delay", "velocity_from_position", "saturate"):
            v = getattr(self, name)
            if not isinstance(v, bool | np.bool_):
                raise ConfigError(f"sim.{name}", v, "true or false")
        if self.velocity_estimator is not None:
            if self.velocity_estimator not in VELOCITY_ESTIMATORS:
                raise ConfigError("sim.velocity_estimator", self.velocity_estimator,
                                  f"one of {VELOCITY_ESTIMATORS}")
            if self.velocity_from_position and self.velocity_estimator == "sensed":
                raise ConfigError("sim.velocity_estimator", self.velocity_estimator,
                                  "an estimator from positions, as velocity_from_position "
                                  "is true (or leave one of them out)")
        L = self.levant_lipschitz
        if isinstance(L, list | tuple | np.ndarray):
            # stored as a tuple: the options stay hashable and compare by value
            object.__setattr__(self, "levant_lipschitz", tuple(L))
            good = len(L) >= 1 and all(_is_real(v) and np.isfinite(v) and v > 0 for v in L)
        else:
            good = _is_real(L) and np.isfinite(L) and L > 0
        if not good:
            raise ConfigError("sim.levant_lipschitz", L,
                              "a bound on |q''| > 0 (rad/s^2), or one per joint")
        for name in ("noise_q", "noise_dq"):
            v = getattr(self, name)
            if not (_is_real(v) and np.isfinite(v) and v >= 0):
                raise ConfigError(f"sim.{name}", v, "a standard deviation >= 0")
        # numpy's generators take only non-negative integer seeds
        if not (_is_int(self.noise_seed) and self.noise_seed >= 0):
            raise ConfigError("sim.noise_seed", self.noise_seed, "an integer >= 0")
        if self.disturbance is not None and not callable(self.disturbance):
            raise ConfigError("sim.disturbance", self.disturbance,
                              "None or a function d(t) -> torques (N m)")
        if self.change_time is not None and not (
                _is_real(self.change_time) and np.isfinite(self.change_time)):
            raise ConfigError("sim.change_time", self.change_time, "None or a time in s")
        if (self.change_time is None) != (self.change_plant is None):
            raise ConfigError("sim.change_plant", self.change_plant,
                              "given together with change_time")
        for name in ("max_position", "max_velocity"):
            v = getattr(self, name)
            if not (_is_real(v) and v > 0):  # inf allowed: no bound
                raise ConfigError(f"sim.{name}", v, "a bound > 0")

    @property
    def velocity_mode(self) -> int:
        """The loop's velocity estimator code (index in VELOCITY_ESTIMATORS)."""
        name = self.velocity_estimator
        if name is None:
            name = "backward_difference" if self.velocity_from_position else "sensed"
        return VELOCITY_ESTIMATORS.index(name)

    def levant_bounds(self, m: int) -> np.ndarray:
        """``levant_lipschitz`` as one bound per joint (m,), rad/s^2; ConfigError when
        a per-joint sequence does not have m entries."""
        L = self.levant_lipschitz
        if isinstance(L, tuple):
            if len(L) != m:
                raise ConfigError("sim.levant_lipschitz", list(L),
                                  f"one bound or {m} (one per joint of this plant)")
            return np.array(L, dtype=float)
        return np.full(m, float(L))

    @property
    def quant_step(self) -> float:
        """Position quantum, rad (0 for exact positions)."""
        return 0.0 if self.encoder_counts is None else 2.0 * np.pi / self.encoder_counts

    def to_dict(self) -> dict[str, Any]:
        return {
            "Ts": self.Ts, "substeps": self.substeps, "delay": self.delay,
            "encoder_counts": self.encoder_counts,
            "velocity_from_position": self.velocity_from_position,
            "velocity_estimator": self.velocity_estimator,
            "levant_lipschitz": (list(self.levant_lipschitz)
                                 if isinstance(self.levant_lipschitz, tuple)
                                 else self.levant_lipschitz),
            "noise_q": self.noise_q, "noise_dq": self.noise_dq, "noise_seed": self.noise_seed,
            "saturate": self.saturate,
            "disturbance": None if self.disturbance is None else stable_repr(self.disturbance),
            "change_time": self.change_time,
            "change_plant": None if self.change_plant is None else stable_repr(
                self.change_plant),
            "max_position": self.max_position, "max_velocity": self.max_velocity,
        }


def stable_repr(obj: Any) -> str:
    """``repr(obj)``, or, for an object with the default repr (its address: another in
    every process, which would make a recorded config differ between two runs of the
    same thing; a user's plant), its class name and attributes."""
    text = repr(obj)
    if " at 0x" not in text or not hasattr(obj, "__dict__"):
        return text
    fields = ", ".join(f"{k}={v!r}" for k, v in sorted(vars(obj).items())
                       if not k.startswith("_"))
    return f"{type(obj).__name__}({fields})"
