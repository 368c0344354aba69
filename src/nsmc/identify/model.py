"""An :class:`~nsmc.identify.result.Identification` read off a plant's model, exactly.

For a plant with a :class:`~nsmc.plants.base.DynamicsModel` (URDF/Pinocchio, MuJoCo,
the analytic arms): M(q)^-1 and the gravity torque at the reference poses, the
friction law's viscous slope and Coulomb level, the equivalent control's peak by
inverse dynamics along one period, and the noise a :class:`~nsmc.sim.SimOptions`
sensor model adds. The experiment's estimates are tested against it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ConfigError
from .result import Identification

#: poses of the reference an identification visits (evenly over one period)
DEFAULT_POSES = 5
#: span of a reference that does not repeat, over which poses and peaks are taken, s
HORIZON = 10.0


def reference_span(reference: Any) -> float:
    """One period of ``reference`` (s), or HORIZON if it does not repeat."""
    period = float(getattr(reference, "period", math.inf))
    return period if math.isfinite(period) and period > 0 else HORIZON


def reference_poses(reference: Any, n: int = DEFAULT_POSES) -> np.ndarray:
    """n poses of the reference, (n, m): q_d at t = i T / n over one span T (the first
    is the start pose)."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError("identify.poses", n, "an integer >= 1")
    t = np.arange(n) * (reference_span(reference) / n)
    return np.atleast_2d(np.asarray(reference.evaluate(t)[0], dtype=float))


def reference_samples(reference: Any, samples: int = 400
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q_d, q_d', q_d'' at ``samples`` instants over one span."""
    t = np.arange(samples) * (reference_span(reference) / samples)
    q, dq, ddq = (np.atleast_2d(np.asarray(a, dtype=float)) for a in reference.evaluate(t))
    return q, dq, ddq


def inverse_dynamics(plant: Any, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray
                     ) -> np.ndarray:
    """M q'' + C q' + f + g (kinetic friction) by the plant's model."""
    inv = getattr(plant, "inverse_dynamics", None)
    if inv is not None:
        return np.asarray(inv(q, dq, ddq), dtype=float)
    return np.asarray(plant.mass_matrix(q) @ ddq + plant.bias(q, dq), dtype=float)


def _friction_law(plant: Any, m: int) -> tuple[np.ndarray, np.ndarray]:
    """(F_v, F_c) from the plant's friction(dq): the slope between 1 and 2 rad/s and
    the level left at 1 rad/s (exact for F_v q' + F_c sgn q')."""
    fric = getattr(plant, "friction", None)
    if not callable(fric):  # none, or a user's plant calling a coefficient "friction"
        return np.zeros(m), np.zeros(m)
    f1 = np.asarray(fric(np.ones(m)), dtype=float)
    f2 = np.asarray(fric(2.0 * np.ones(m)), dtype=float)
    fv = f2 - f1
    return fv, f1 - fv


def sensor_noise(options: Any, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Standard deviations of the measured q (rad) and q' (rad/s) that a SimOptions
    sensor model adds: Gaussian noise and encoder quantisation (uniform, step^2 / 12);
    a velocity from positions carries the position noise differenced (sqrt 2 / Ts)."""
    if options is None:
        return np.zeros(m), np.zeros(m)
    var_q = options.noise_q ** 2
    if options.encoder_counts:
        step = 2 * math.pi / options.encoder_counts
        var_q += step * step / 12.0
    sq = math.sqrt(var_q)
    if options.velocity_mode == 0:  # sensed
        sdq = options.noise_dq
    else:  # differenced positions (Levant smooths this; the difference is the bound)
        sdq = math.sqrt(2.0) * sq / options.Ts
    return np.full(m, sq), np.full(m, sdq)


def from_model(plant: Any, reference: Any, Ts: float, *, poses: int = DEFAULT_POSES,
               options: Any = None) -> Identification:
    """The identification's quantities read off ``plant``'s model at ``poses`` poses of
    ``reference`` (sample time ``Ts`` s; ``options``: a SimOptions whose sensor model
    gives the noise figures). ConfigError if the plant has no mass matrix."""
    if getattr(plant, "mass_matrix", None) is None or getattr(plant, "bias", None) is None:
        raise ConfigError("plant", type(plant).__name__,
                          "a plant with a model (mass_matrix, bias) for from_model; "
                          "run the identification experiment instead (nsmc identify)")
    m = int(plant.n_joints)
    P = reference_poses(reference, poses)
    zero = np.zeros(m)
    A = [np.linalg.inv(np.asarray(plant.mass_matrix(q), dtype=float)) for q in P]
    grav = getattr(plant, "gravity", None)
    g = [np.asarray(grav(q) if grav is not None else plant.bias(q, zero), float) for q in P]
    fv, fc = _friction_law(plant, m)
    qd, dqd, ddqd = reference_samples(reference)
    tau = np.array([inverse_dynamics(plant, qd[k], dqd[k], ddqd[k])
                    for k in range(qd.shape[0])])
    nq, ndq = sensor_noise(options, m)
    tau_max = np.broadcast_to(np.asarray(getattr(plant, "tau_max", np.inf), float), (m,))
    return Identification(
        source="model", n_joints=m, Ts=float(Ts), tau_max=tau_max.tolist(),
        poses=P.tolist(), inverse_mass=[a.tolist() for a in A],
        static_torque=[x.tolist() for x in g], friction_viscous=fv.tolist(),
        friction_coulomb=fc.tolist(), noise_q=nq.tolist(), noise_dq=ndq.tolist(),
        ueq_peak=np.abs(tau).max(axis=0).tolist(),
        joint_names=[str(n) for n in getattr(plant, "joint_names", ())],
        details={"plant": type(plant).__name__})
