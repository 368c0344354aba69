"""A user's own controller, written outside nsmc: a PD whose torque saturates smoothly,
tau = tau_max tanh((Kp e + Kd e') / tau_max).

Configs use it with ``[controller] python = "soft_pd.py:SoftPD"``; its keys ``Kp``,
``Kd`` override the sizing rule's gains.
"""

from __future__ import annotations

import math

import numpy as np

from nsmc.compiled import kernel
from nsmc.controllers import Controller
from nsmc.controllers.registry import register_controller
from nsmc.errors import ConfigError


# p = [m, Kp (m), Kd (m), tau_max (m)]
@kernel
def soft_pd_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    m = int(p[0])
    for i in range(m):
        v = p[1 + i] * (qd[i] - q[i]) + p[1 + m + i] * (dqd[i] - dq[i])
        tau[i] = p[1 + 2 * m + i] * math.tanh(v / p[1 + 2 * m + i])
    for i in range(diag.size):
        diag[i] = 0.0


@register_controller("soft_pd", kernel=soft_pd_step)
class SoftPD(Controller):
    """PD through a tanh saturation at the torque limits.

    Parameters
    ----------
    n_joints : int
        Number of joints m.
    Kp, Kd : array (m,)
        Position (N m/rad) and velocity (N m s/rad) gains.
    tau_max : array (m,)
        Saturation level, N m.
    """

    name = "soft_pd"

    def __init__(self, *, n_joints=2, Kp=(100.0, 50.0), Kd=(10.0, 5.0), tau_max=(10.0, 10.0)):
        self._store(n_joints=n_joints, Kp=Kp, Kd=Kd, tau_max=tau_max)

    @classmethod
    def build_for(cls, plant, Ts, /, *, reference=None, **hyper):
        """Sized from the torque limits: Kp = 8 tau_max, Kd = 0.4 tau_max per joint."""
        tau = np.asarray(plant.tau_max, float)
        kw = {"n_joints": int(plant.n_joints), "Kp": 8.0 * tau, "Kd": 0.4 * tau,
              "tau_max": tau}
        kw.update(hyper)
        return cls(**kw)

    def _build(self, seed):
        m = int(self.n_joints)
        arrays = []
        for key in ("Kp", "Kd", "tau_max"):
            a = np.broadcast_to(np.asarray(getattr(self, key), float), (m,))
            if not np.all(np.isfinite(a)) or np.any(a <= 0):
                raise ConfigError(f"soft_pd.{key}", getattr(self, key), f"{m} numbers > 0")
            arrays.append(a)
        return np.concatenate([[m], *arrays]), np.zeros(1)
