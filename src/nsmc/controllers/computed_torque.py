"""Computed torque with a nominal model: tau = M_hat (q_d'' + Kd e' + Kp e) + h_hat."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..compiled import kernel
from .base import Capabilities, Controller, check_nominal, joint_count
from .pd import pd_gains
from .registry import register_controller


# p = [m, Kp (m), Kd (m)]
@kernel
def computed_torque_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    """tau = M_hat (q_d'' + Kd e' + Kp e) + h_hat; the model term is logged as U_eq."""
    m = int(p[0])
    for i in range(m):
        tau[i] = h_hat[i]
    for j in range(m):
        v = ddqd[j] + p[1 + m + j] * (dqd[j] - dq[j]) + p[1 + j] * (qd[j] - q[j])
        for i in range(m):
            tau[i] += M_hat[i, j] * v
    for i in range(diag.size):
        diag[i] = 0.0
    # expose the model term as U_eq for logging
    for i in range(m):
        diag[m + i] = tau[i]


@register_controller("computed_torque", kernel=computed_torque_step)
class ComputedTorque(Controller):
    """Computed torque with a nominal model: tau = M_hat (q_d'' + Kd e' + Kp e) + h_hat.

    Parameters
    ----------
    nominal : model
        The controller's own model of the arm (``mass_matrix``, ``bias``).
    n_joints : int
        Number of joints m.
    Kp, Kd : array (m,)
        Outer-loop gains, 1/s^2 and 1/s (default: poles at 20 rad/s, critically damped).
    """

    needs_model = True
    name = "computed_torque"
    nominal: Any
    Kp: Any
    Kd: Any

    def __init__(self, *, nominal: Any, n_joints: int = 2, Kp: Any = 400.0,
                 Kd: Any = 40.0) -> None:
        self._store(nominal=nominal, n_joints=n_joints, Kp=Kp, Kd=Kd)

    @property
    def capabilities(self) -> Capabilities:
        # its model term is logged as U_eq, but it is not an equivalent control along a
        # sliding surface: no U_eq metrics
        return Capabilities(needs_model=True)

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        m = joint_count("computed_torque", self.n_joints)
        check_nominal("computed_torque", self.nominal, m)
        Kp, Kd = pd_gains("computed_torque", self.Kp, self.Kd, m)
        return np.concatenate([[m], Kp, Kd]), np.zeros(1)
