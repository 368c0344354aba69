"""Adaptive-gain sliding mode control (Plestan, Shtessel, Brégeault & Poznyak, "New
methodologies for adaptive sliding mode control", Int. J. Control 83 (2010) 1907-1919).

On the paper's surface S = G E, E = X_d - X (a positive S calls for a positive torque),
each joint j applies U_c,j = K_j(t) sw(S_j) with sw = sign (the source's law) or
sat(S_j / eps_j) (a boundary-layer version), and adapts its gain without any known
bound of the uncertainty:

    K_j' = K_bar_j |S_j| sign(|S_j| - eps_j)   if K_j > mu_j,
    K_j' = mu_j                                 if K_j <= mu_j,

so K_j grows while |S_j| > eps_j, decreases inside the layer, and stays above a small
mu_j > 0. Discretised at the sample time Ts by forward Euler (the gain that produced
this sample's torque is then advanced); K is also clamped to K_max (no torque beyond the
actuator limit helps; inf: no clamp, the source's law). Without a model U = U_c; with
a nominal model U = U_eq + U_c, U_eq = M_hat (q_d'' + G_v^-1 G_p e') + h_hat as in
:mod:`.smc`.

Diagnostics: S, U_eq (zeros without a model), U_c, the G slot holds the surface and the K
slot diag(K), the gains used at that sample. The learned state is the adapted gains
(block ``"K"``). The default sizing rule (:meth:`AdaptiveSMC.build_for`) is in
docs/baselines/adaptive_smc.md.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..compiled import kernel
from ..errors import ConfigError
from .base import Capabilities, Controller, as_matrix, check_nominal, joint_count, nominal_model
from .layout import StateLayout
from .registry import register_controller, register_preset
from .sizing import (
    check_surface,
    default_surface,
    finite_limits,
    optional_limit,
    positive,
    reference_scales,
    torque_limits,
)
from .sliding import equivalent_control_into, surface_into
from .switching import sign0

SWITCH_SIGN = 0
SWITCH_SAT = 1
#: config names of the corrective term's function of S, as kernel codes
SWITCHINGS = {"sign": SWITCH_SIGN, "sat": SWITCH_SAT}
#: sizing rule: the layer eps = EPS_FRACTION x the reference's peak velocity (rad/s)
EPS_FRACTION = 0.1
#: sizing rule: initial gain and floor mu as fractions of tau_max
K_INIT_FRACTION = 0.05
MU_FRACTION = 0.01

# p = [m, Ts, has_model, switching, G (m x 2m), eps (m), K_bar (m), mu (m), K_max (m)]
# s = [K (m)]
P_HEADER = 4


@kernel
def adaptive_smc_fast_step(p, s, q, dq, qd, dqd, tau, diag):
    """The model-free law (U = U_c): no t, q_d'' or model needed."""
    m = int(p[0])
    surface_into(p, P_HEADER, m, q, dq, qd, dqd, diag)
    adaptive_smc_corrective(p, s, m, tau, diag)
    for j in range(m):
        diag[m + j] = 0.0


@kernel
def adaptive_smc_corrective(p, s, m, tau, diag):
    """U_c = K sw(S) from S (diag[0:m]) into tau and the U_c slot, K slot = diag(K);
    then K advanced by one sample of the adaptation law."""
    n = 2 * m
    Ts = p[1]
    sat = p[3] == 1.0
    o_eps = P_HEADER + m * n
    o_kbar = o_eps + m
    o_mu = o_kbar + m
    o_kmax = o_mu + m
    d_k = 3 * m + m * n
    for i in range(m * m):
        diag[d_k + i] = 0.0
    for j in range(m):
        S = diag[j]
        eps = p[o_eps + j]
        K = s[j]
        if sat:
            x = S / eps
            sw = 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)
        else:
            sw = sign0(S)
        uc = K * sw
        diag[2 * m + j] = uc
        tau[j] = uc
        diag[d_k + j * m + j] = K
        aS = abs(S)
        if K > p[o_mu + j]:
            K += Ts * p[o_kbar + j] * aS * sign0(aS - eps)
        else:
            K += Ts * p[o_mu + j]
        kmax = p[o_kmax + j]
        s[j] = kmax if K > kmax else K


@kernel
def adaptive_smc_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    """The uniform-signature step: U = U_c, or U_eq + U_c with a nominal model."""
    if p[2] == 0.0:
        adaptive_smc_fast_step(p, s, q, dq, qd, dqd, tau, diag)
        return
    m = int(p[0])
    equivalent_control_into(p, P_HEADER, m, dq, dqd, ddqd, M_hat, h_hat, diag)
    surface_into(p, P_HEADER, m, q, dq, qd, dqd, diag)
    adaptive_smc_corrective(p, s, m, tau, diag)
    for j in range(m):
        tau[j] = diag[m + j] + diag[2 * m + j]


@register_controller("adaptive_smc", kernel=adaptive_smc_step, fast_step=adaptive_smc_fast_step)
class AdaptiveSMC(Controller):
    """Adaptive-gain SMC (Plestan et al. 2010): U_c = K(t) sw(S),
    K' = K_bar |S| sign(|S| - eps) for K > mu, else K' = mu.

    Parameters
    ----------
    n_joints : int
        Number of joints m.
    Ts : float
        Sample time, s (integrates K).
    G : array (m, 2m) or None
        Sliding surface S = G E, velocity block diagonal positive; None: [20 I, I].
    K_init : array (m,)
        Initial gains, N m (> mu).
    K_bar : array (m,)
        Adaptation rate, N m / rad (K' = K_bar |S| ...).
    eps : array (m,)
        Layer half-width, rad/s: K grows while |S| > eps, decreases inside.
    mu : array (m,)
        Gain floor (and rate below it), > 0.
    K_max : array (m,) or None
        Gains are clamped to this, N m; None: no clamp (the source's law).
    switching : {"sign", "sat"}
        sign(S) (the source's law) or sat(S / eps).
    nominal : model or None
        A nominal model for U_eq (then ``needs_model``); None: model-free.
    """

    name = "adaptive_smc"
    Ts: float
    G: Any
    K_init: Any
    K_bar: Any
    eps: Any
    mu: Any
    K_max: Any
    switching: str
    nominal: Any

    def __init__(self, *, n_joints: int = 2, Ts: float = 0.002, G: Any = None,
                 K_init: Any = (25.0, 10.0), K_bar: Any = (820.0, 220.0),
                 eps: Any = (0.19, 0.28), mu: Any = (5.0, 2.0), K_max: Any = None,
                 switching: str = "sat", nominal: Any = None) -> None:
        self._store(n_joints=n_joints, Ts=Ts, G=G, K_init=K_init, K_bar=K_bar, eps=eps,
                    mu=mu, K_max=K_max, switching=switching, nominal=nominal)

    @property
    def needs_model(self) -> bool:  # type: ignore[override]  # True when given a model
        return getattr(self, "nominal", None) is not None

    @classmethod
    def build_for(cls, plant: Any, Ts: float, /, *, reference: Any = None,
                  nominal_scale: float = 1.0, **hyper: Any) -> AdaptiveSMC:
        """Model-free, sized for ``plant`` from its torque limits, the ``reference``'s
        maxima and ``Ts`` (:func:`adaptive_smc_gains`)."""
        return _sized(cls, plant, Ts, reference, None, hyper)

    @property
    def capabilities(self) -> Capabilities:
        model = self.needs_model
        return Capabilities(needs_model=model, sliding_variable=True,
                            equivalent_control=model, learns=True)

    def state_layout(self) -> StateLayout:
        return StateLayout([("K", (int(self.n_joints),))])

    def sized_to(self, identification: Any, Ts: float) -> dict[str, Any]:
        """With the boundary-layer switching, K_max held so that the slope at the largest
        gain, G_v K_max / eps, gives a sampled loop gain <= LOOP_GAIN_LIMIT of an
        identification, and K_init, mu no higher (the sign switching has no slope to
        hold: unchanged)."""
        from .sizing import LOOP_GAIN_LIMIT, slope_factor

        if self.switching != "sat":
            return {}
        m = int(self.n_joints)
        G = np.asarray(self.G if self.G is not None else
                       np.hstack([20.0 * np.eye(m), np.eye(m)]), float)
        Gv = np.diag(G[:, m:])
        eps = np.broadcast_to(np.asarray(self.eps, float), (m,))
        K_init = np.broadcast_to(np.asarray(self.K_init, float), (m,))
        mu = np.broadcast_to(np.asarray(self.mu, float), (m,))
        K_max = (np.broadcast_to(np.asarray(self.K_max, float), (m,)) if self.K_max is not None
                 else np.full(m, np.inf))
        top = np.where(np.isfinite(K_max), K_max, np.asarray(identification.tau_max, float))
        if not np.all(np.isfinite(top)):  # no limit to hold: nothing to scale
            return {}
        # (an unset K_max becomes tau_max: no torque beyond the limit helps)
        f = slope_factor(Gv * top / eps, identification, Ts, LOOP_GAIN_LIMIT)
        K_max = top * f
        return {"K_max": K_max, "K_init": np.minimum(K_init, K_max),
                "mu": np.minimum(mu, 0.5 * K_max)}

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        name = "adaptive_smc"
        m = joint_count(name, self.n_joints)
        Ts = float(as_matrix(f"{name}.Ts", self.Ts, ()))
        if not Ts > 0:
            raise ConfigError(f"{name}.Ts", self.Ts, "a number > 0 (s)")
        G = check_surface(name, self.G, m)
        K_init = positive(f"{name}.K_init", self.K_init, m)
        K_bar = positive(f"{name}.K_bar", self.K_bar, m, allow_zero=True)
        eps = positive(f"{name}.eps", self.eps, m)
        mu = positive(f"{name}.mu", self.mu, m)
        K_max = optional_limit(f"{name}.K_max", self.K_max, m)
        if np.any(mu >= K_max):
            raise ConfigError(f"{name}.mu", self.mu, "numbers > 0 below K_max")
        if np.any(K_init > K_max):
            raise ConfigError(f"{name}.K_init", self.K_init, "numbers > 0 within K_max")
        if not (isinstance(self.switching, str) and self.switching in SWITCHINGS):
            raise ConfigError(f"{name}.switching", self.switching, f"one of {tuple(SWITCHINGS)}")
        if self.nominal is not None:
            check_nominal(name, self.nominal, m)
        p = np.concatenate([[m, Ts, float(self.nominal is not None),
                             SWITCHINGS[self.switching]], G.ravel(), eps, K_bar, mu, K_max])
        s = np.zeros(self.state_layout().size)
        s[:m] = K_init
        return p, s


def adaptive_smc_gains(tau_max: Any, v: Any, omega: Any) -> dict[str, np.ndarray]:
    """The default sizing rule (docs/baselines/adaptive_smc.md): eps = 0.1 v and
    K_bar = tau_max omega / v (v, omega: the reference's peak velocity and time scale),
    K_init = 0.05 tau_max, mu = 0.01 tau_max, K_max = tau_max."""
    tau = np.asarray(tau_max, float)
    v = np.asarray(v, float)
    return {"eps": EPS_FRACTION * v, "K_bar": tau * np.asarray(omega, float) / v,
            "K_init": K_INIT_FRACTION * tau, "mu": MU_FRACTION * tau, "K_max": tau}


def _sized(cls: type[AdaptiveSMC], plant: Any, Ts: float, reference: Any, nominal: Any,
           hyper: dict[str, Any]) -> AdaptiveSMC:
    m = int(plant.n_joints)
    kw: dict[str, Any] = {"n_joints": m, "Ts": Ts, "G": default_surface(m)}
    v, omega = reference_scales(reference, m)
    if not all(k in hyper for k in ("K_init", "K_bar", "mu")):
        tau = torque_limits(plant, "adaptive_smc", ("K_init", "K_bar", "mu"))
        kw.update(adaptive_smc_gains(tau, v, omega))
    else:
        kw["eps"] = EPS_FRACTION * v
        kw["K_max"] = finite_limits(plant)
    kw.update(hyper)
    if nominal is not None:
        kw["nominal"] = nominal
    return cls(**kw)


def _with_model(plant: Any, Ts: float, /, reference: Any = None, nominal_scale: float = 1.0,
                **hyper: Any) -> AdaptiveSMC:
    return _sized(AdaptiveSMC, plant, Ts, reference, nominal_model(plant, nominal_scale),
                  hyper)


register_preset("adaptive_smc_model", AdaptiveSMC, _with_model,
                description="Adaptive-gain SMC plus the nominal model's U_eq",
                needs_model=True)
