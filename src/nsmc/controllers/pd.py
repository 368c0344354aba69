"""Independent-joint PD: tau = Kp e + Kd e' (the simplest baseline)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..compiled import kernel
from ..errors import ConfigError
from .base import Controller, as_matrix, joint_count
from .hyperparameters import above
from .registry import register_controller, register_preset


# p = [m, Kp (m), Kd (m)]
@kernel
def pd_fast_step(p, s, q, dq, qd, dqd, tau, diag):
    m = int(p[0])
    if len(q) != m or len(dq) != m or len(qd) != m or len(dqd) != m:
        raise ValueError("an input's length is not n_joints")  # Controller.step names it
    for i in range(m):
        tau[i] = p[1 + i] * (qd[i] - q[i]) + p[1 + m + i] * (dqd[i] - dq[i])
    for i in range(diag.size):
        diag[i] = 0.0


@kernel
def pd_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    # the body of pd_fast_step, not a call of it: each call level passes every array
    # argument's full descriptor, measurable in the closed loop
    m = int(p[0])
    for i in range(m):
        tau[i] = p[1 + i] * (qd[i] - q[i]) + p[1 + m + i] * (dqd[i] - dq[i])
    for i in range(diag.size):
        diag[i] = 0.0


def pd_gains(name: str, Kp: Any, Kd: Any, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Kp, Kd as (m,) arrays of finite numbers >= 0 (ConfigError naming the gain)."""
    out = []
    for key, value in (("Kp", Kp), ("Kd", Kd)):
        a = as_matrix(f"{name}.{key}", value, (m,))
        if np.any(a < 0):
            raise ConfigError(f"{name}.{key}", value, "gains >= 0")
        out.append(a)
    return out[0], out[1]


@register_controller("pd", kernel=pd_step, fast_step=pd_fast_step, fast_step_checks=True)
class PD(Controller):
    """Independent-joint PD: tau = Kp e + Kd e'.

    Parameters
    ----------
    n_joints : int
        Number of joints m.
    Kp : array (m,)
        Position gains, N m/rad.
    Kd : array (m,)
        Velocity gains, N m s/rad.
    """

    name = "pd"
    Kp: Any
    Kd: Any

    def __init__(self, *, n_joints: int = 2, Kp: Any = (2500.0, 250.0),
                 Kd: Any = (125.0, 12.5)) -> None:
        self._store(n_joints=n_joints, Kp=Kp, Kd=Kd)

    @classmethod
    def with_bandwidth(cls, inertia: Any, omega: float, zeta: float = 1.0) -> PD:
        """Gains placing each joint's poles at natural frequency omega (rad/s), damping
        zeta, for joint inertias ``inertia`` (kg m^2): Kp = I w^2, Kd = 2 zeta I w."""
        inertia = np.asarray(inertia, dtype=float)
        return cls(n_joints=inertia.size, Kp=inertia * omega**2,
                   Kd=2.0 * zeta * inertia * omega)

    @classmethod
    def build_for(cls, plant: Any, Ts: float, /, *, reference: Any = None,
                  nominal_scale: float = 1.0, **hyper: Any) -> PD:
        """The sizing rule: the linearisation at S = 0 of the model-free SMC that sizes
        NSMC (K h(S) with K = 0.8 tau_max, h'(0) = 1/2, S = 20 e + e'), so
        Kp = 8 tau_max N m/rad and Kd = 0.4 tau_max N m s/rad per joint."""
        tau = np.asarray(plant.tau_max, float)
        if not np.all(np.isfinite(tau)) and not {"Kp", "Kd"} <= set(hyper):
            raise ConfigError("controller.Kp", None, "Kp and Kd (the plant has no finite "
                                                     "torque limits to size them from)")
        kw: dict[str, Any] = {"n_joints": int(plant.n_joints), "Kp": 8.0 * tau,
                              "Kd": 0.4 * tau}
        kw.update(hyper)
        return cls(**kw)

    def sized_to(self, identification: Any, Ts: float) -> dict[str, Any]:
        """Kd (and Kp with it) held to the sampled loop gain Kd b_max Ts <= LOOP_GAIN
        of an identification (:func:`nsmc.controllers.sizing.slope_factor`)."""
        from .sizing import slope_factor

        m = int(self.n_joints)
        Kd = np.broadcast_to(np.asarray(self.Kd, float), (m,))
        f = slope_factor(Kd, identification, Ts)
        return {"Kd": Kd * f, "Kp": np.broadcast_to(np.asarray(self.Kp, float), (m,)) * f}

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        m = joint_count("pd", self.n_joints)
        Kp, Kd = pd_gains("pd", self.Kp, self.Kd, m)
        return np.concatenate([[m], Kp, Kd]), np.zeros(1)


def _bandwidth_build(plant: Any, Ts: float, /, *, reference: Any = None,
                     nominal_scale: float = 1.0, bandwidth: float = 20.0, zeta: float = 1.0,
                     **hyper: Any) -> PD:
    """PD with each joint's poles at ``bandwidth`` rad/s (damping ``zeta``) for the
    joint inertias diag M(0) of ``plant``: Kp = I w^2, Kd = 2 zeta I w (the paper
    comparison's PD, :meth:`PD.with_bandwidth`). Kp or Kd given in ``hyper`` replace
    the sized ones."""
    mass = getattr(plant, "mass_matrix", None)
    if not callable(mass):
        raise ConfigError("controller.kind", "pd_bandwidth",
                          "a plant with a mass matrix (diag M(0) sizes the gains)")
    m = int(plant.n_joints)
    omega = above(0.0, "a frequency > 0 (rad/s)").check("controller.bandwidth", bandwidth, m)
    damping = above(0.0, "a damping ratio > 0").check("controller.zeta", zeta, m)
    inertia = np.diag(np.asarray(mass(np.zeros(m)), float))
    pd = PD.with_bandwidth(inertia, omega, zeta=damping)
    if not hyper:
        return pd
    return PD(**{"n_joints": pd.n_joints, "Kp": pd.Kp, "Kd": pd.Kd, **hyper})


register_preset("pd_bandwidth", PD, _bandwidth_build, variant_of="pd",
                sizing_keys=("bandwidth", "zeta"),
                description="PD with poles at a bandwidth (default 20 rad/s, critically "
                            "damped) for the plant's joint inertias diag M(0)")
