"""Independent-joint PD: tau = Kp e + Kd e' (the simplest baseline)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..compiled import kernel
from ..errors import ConfigError
from .base import Controller, as_matrix, joint_count
from .registry import register_controller


# p = [m, Kp (m), Kd (m)]
@kernel
def pd_fast_step(p, s, q, dq, qd, dqd, tau, diag):
    m = int(p[0])
    for i in range(m):
        tau[i] = p[1 + i] * (qd[i] - q[i]) + p[1 + m + i] * (dqd[i] - dq[i])
    for i in range(diag.size):
        diag[i] = 0.0


@kernel
def pd_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    pd_fast_step(p, s, q, dq, qd, dqd, tau, diag)


def pd_gains(name: str, Kp: Any, Kd: Any, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Kp, Kd as (m,) arrays of finite numbers >= 0 (ConfigError naming the gain)."""
    out = []
    for key, value in (("Kp", Kp), ("Kd", Kd)):
        a = as_matrix(f"{name}.{key}", value, (m,))
        if np.any(a < 0):
            raise ConfigError(f"{name}.{key}", value, "gains >= 0")
        out.append(a)
    return out[0], out[1]


@register_controller("pd", kernel=pd_step, fast_step=pd_fast_step)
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

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        m = joint_count("pd", self.n_joints)
        Kp, Kd = pd_gains("pd", self.Kp, self.Kd, m)
        return np.concatenate([[m], Kp, Kd]), np.zeros(1)
