"""Non-singular terminal sliding mode control (Feng, Yu & Man, Automatica 38 (2002)).

Per joint i, with e = q_d - q (the package's sign, E = X_d - X) and the signed power
sig(x)^a = |x|^a sign(x), the non-singular terminal sliding variable is

    S_i = e_i + (1 / beta_i) sig(e_i')^(p/q),      p, q odd, 1 < p/q < 2,

and the control is the source's nominal-model law with a boundary layer on the
switching term:

    U = U_eq + U_c,
    U_eq = M_hat (q_d'' + beta (q/p) sig(e')^(2 - p/q)) + h_hat,
    U_c  = K sat(S / phi).

The exponent 2 - p/q lies in (0, 1): U stays finite at e' = 0 (the singularity of the
earlier terminal surface e' + beta sig(e)^(q/p), whose equivalent control carries
|e|^(q/p - 1), is absent). On S = 0 the error reaches zero in finite time,
t_s = p / (p - q) beta^(-q/p) |e(t_r)|^(1 - q/p). docs/baselines/terminal_smc.md gives
the equations, the source's conditions, the sizing rule and the measurements.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..compiled import kernel
from ..errors import ConfigError
from ..trajectories import reference_bounds
from .base import Capabilities, Controller, as_matrix, check_nominal, joint_count, nominal_model
from .registry import register_controller

#: the sizing rule's structural constants (docs/baselines/terminal_smc.md)
RULE_P, RULE_Q = 7, 5
RULE_LAMBDA = 20.0  # 1/s: slope the surface shares with S = 20 e + e' at |e'| = v_ref
RULE_K_FRACTION = 0.2  # K = 0.2 tau_max
RULE_STIFFNESS = 8.0  # K / phi = 8 tau_max per rad (the paper SMC's stiffness at S = 0)


# p = [m, p/q, 2 - p/q, q/p, phi, beta (m), K (m)]
@kernel
def terminal_smc_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    """U = M_hat (q_d'' + beta (q/p) sig(e')^(2-p/q)) + h_hat + K sat(S/phi)."""
    m = int(p[0])
    a_s = p[1]
    a_eq = p[2]
    c = p[3]
    phi = p[4]
    b0 = 5
    k0 = 5 + m
    d_ueq = m
    d_uc = 2 * m
    for j in range(m):
        e = qd[j] - q[j]
        de = dqd[j] - dq[j]
        ade = abs(de)
        sgn = 1.0 if de > 0.0 else (-1.0 if de < 0.0 else 0.0)
        beta = p[b0 + j]
        S = e + sgn * ade ** a_s / beta
        diag[j] = S
        # the acceleration along the surface, kept in the U_c slot until U_eq is formed
        diag[d_uc + j] = ddqd[j] + beta * c * sgn * ade ** a_eq
    for i in range(m):
        u = h_hat[i]
        for j in range(m):
            u += M_hat[i, j] * diag[d_uc + j]
        diag[d_ueq + i] = u
    for j in range(m):
        v = diag[j] / phi
        sat = 1.0 if v > 1.0 else (-1.0 if v < -1.0 else v)
        uc = p[k0 + j] * sat
        diag[d_uc + j] = uc
        tau[j] = diag[d_ueq + j] + uc
    off = 3 * m
    for i in range(3 * m * m):
        diag[off + i] = 0.0
    # K slot: diag(K)
    kd = 3 * m + 2 * m * m
    for j in range(m):
        diag[kd + j * m + j] = p[k0 + j]


def _odd(name: str, v: Any) -> int:
    if not (isinstance(v, int | np.integer) and not isinstance(v, bool) and v > 0
            and v % 2 == 1):
        raise ConfigError(name, v, "an odd positive integer")
    return int(v)


@register_controller("terminal_smc", kernel=terminal_smc_step)
class TerminalSMC(Controller):
    """Non-singular terminal SMC (Feng, Yu & Man 2002) with a nominal model and a
    boundary layer: U = M_hat (q_d'' + beta (q/p) sig(e')^(2-p/q)) + h_hat + K sat(S/phi),
    S = e + sig(e')^(p/q) / beta.

    Parameters
    ----------
    nominal : model
        The controller's own model of the arm (``mass_matrix``, ``bias``).
    n_joints : int
        Number of joints m.
    beta : array (m,)
        Surface coefficients beta_i > 0, (rad/s)^(p/q) / rad.
    p, q : int
        Odd positive integers with 1 < p/q < 2.
    K : array (m,)
        Switching gains, N m (>= 0).
    boundary_layer : float
        Width phi of the saturation, in units of S (rad).
    """

    needs_model = True
    name = "terminal_smc"
    nominal: Any
    beta: Any
    p: Any
    q: Any
    K: Any
    boundary_layer: Any

    def __init__(self, *, nominal: Any, n_joints: int = 2, beta: Any = 20.0, p: int = RULE_P,
                 q: int = RULE_Q, K: Any = (100.0, 40.0), boundary_layer: float = 0.025
                 ) -> None:
        self._store(nominal=nominal, n_joints=n_joints, beta=beta, p=p, q=q, K=K,
                    boundary_layer=boundary_layer)

    @classmethod
    def build_for(cls, plant: Any, Ts: float, /, *, reference: Any = None,
                  nominal_scale: float = 1.0, **hyper: Any) -> TerminalSMC:
        """The sizing rule (docs/baselines/terminal_smc.md), from the torque limits, the
        reference's maximum speeds and a nominal model; keys in ``hyper`` win:

        * p/q = 7/5;
        * beta_i = 20 v_i^(p/q - 1), v_i = max |q_d,i'| (1 rad/s without a reference,
          at least 0.1 rad/s): the surface has the slope e'/e = -20 1/s of the linear
          S = 20 e + e' where |e'| = v_i;
        * K_i = 0.2 tau_max,i and phi = K_i / (8 tau_max,i) = 0.025 rad: inside the layer
          the switching term's stiffness is 8 tau_max,i N m/rad, that of the paper's
          K h(S) (K = 0.8 tau_max, S = 20 e + e') at S = 0.
        """
        m = int(plant.n_joints)
        kw: dict[str, Any] = dict(hyper)
        tau_max = np.asarray(getattr(plant, "tau_max", np.full(m, np.inf)), dtype=float)
        if "K" not in kw and not (tau_max.shape == (m,) and np.all(np.isfinite(tau_max))
                                  and np.all(tau_max > 0)):
            raise ConfigError("controller.K", "sized from plant.tau_max",
                              f"finite torque limits on the plant ({tau_max.tolist()}), or "
                              "give K (N m, one per joint) and boundary_layer (rad)")
        p = kw.setdefault("p", RULE_P)
        q = kw.setdefault("q", RULE_Q)
        if "beta" not in kw:
            v = np.ones(m)
            if reference is not None:
                v = np.maximum(reference_bounds(reference).dq, 0.1)
            ratio = p / q if isinstance(p, int) and isinstance(q, int) else RULE_P / RULE_Q
            kw["beta"] = RULE_LAMBDA * v ** (ratio - 1.0)
        kw.setdefault("K", RULE_K_FRACTION * tau_max)
        kw.setdefault("boundary_layer", RULE_K_FRACTION / RULE_STIFFNESS)
        return cls(nominal=nominal_model(plant, nominal_scale), n_joints=m, **kw)

    @property
    def capabilities(self) -> Capabilities:
        # U_eq is logged, but it is the equivalent control of the terminal surface, not of
        # a linear S = G E, which the equivalent-control metrics assume: no U_eq metrics
        return Capabilities(needs_model=True, sliding_variable=True)

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        name = "terminal_smc"
        m = joint_count(name, self.n_joints)
        check_nominal(name, self.nominal, m)
        pp = _odd(f"{name}.p", self.p)
        qq = _odd(f"{name}.q", self.q)
        if not qq < pp < 2 * qq:
            raise ConfigError(f"{name}.p", pp, f"odd with 1 < p/q < 2 (q = {qq})")
        beta = as_matrix(f"{name}.beta", self.beta, (m,))
        if np.any(beta <= 0):
            raise ConfigError(f"{name}.beta", self.beta, "numbers > 0")
        K = as_matrix(f"{name}.K", self.K, (m,))
        if np.any(K < 0):
            raise ConfigError(f"{name}.K", self.K, "gains >= 0 (N m)")
        phi = float(as_matrix(f"{name}.boundary_layer", self.boundary_layer, ()))
        if not phi > 0:
            raise ConfigError(f"{name}.boundary_layer", self.boundary_layer, "a number > 0 (rad)")
        r = pp / qq
        p = np.concatenate([[m, r, 2.0 - r, qq / pp, phi], beta, K])
        return p, np.zeros(1)


def finite_time_bound(e0: float, beta: float, p: int, q: int) -> float:
    """Time to reach e = 0 from e0 on S = 0: p / (p - q) beta^(-q/p) |e0|^(1 - q/p), s."""
    return p / (p - q) * beta ** (-q / p) * math.fabs(e0) ** (1.0 - q / p)
