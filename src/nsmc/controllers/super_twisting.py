"""Super-twisting sliding mode control (Levant, Int. J. Control 58 (1993) 1247-1263;
gain conditions and reaching-time bound: Moreno & Osorio, IEEE TAC 57 (2012) 1035-1040).

On the paper's surface S = G E, E = X_d - X = [e; e'] (a positive S calls for a positive
torque, as U_c = K h(S) does), each joint j applies

    U_c,j = k1_j |S_j|^(1/2) sign(S_j) + v_j,      v_j' = k2_j sign(S_j),

a continuous torque whose integral part v_j follows the perturbation. Discretised at the
sample time Ts by forward Euler: U_c,k = k1 |S_k|^(1/2) sign(S_k) + v_k, then
v_{k+1} = v_k + Ts k2 sign(S_k), optionally clamped to |v| <= v_limit (anti-windup; no
clamp in Levant's law). Without a model U = U_c; with a nominal model U = U_eq + U_c,
U_eq = M_hat (q_d'' + G_v^-1 G_p e') + h_hat as in :mod:`.smc`.

Diagnostics: S, U_eq (zeros without a model), U_c, the G slot holds the surface, the K
slot diag(k1). The learned state is v (block ``"v"``). The default sizing rule
(:meth:`SuperTwisting.build_for`) and the conditions are in docs/baselines/super_twisting.md.
"""

from __future__ import annotations

import math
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

#: time constant of the sizing rule's k1 (s): k1 = tau_max sqrt(Ts / K1_TIME)
K1_TIME = 0.1
#: sizing rule: the torque to compensate sweeps this fraction of tau_max at the
#: reference's rate, L = L_FRACTION tau_max omega
L_FRACTION = 0.1
#: with an identification, k1 is this multiple of the rule's (too weak on the heavy
#: joints: S up to 50 rad/s and 1 rad errors on the arms that saturate) ...
IDENTIFIED_K1_RAISE = 3.0
#: ... capped so that the sampled limit cycle's torque b_max Ts G_v k1^2 / 2 stays
#: within this fraction of tau_max. On the generated arms (population seeds 1-4, 80
#: arms, 8 cycles) saturation after the 3rd cycle stays <= 5 % on 59 of 80 with the rule's
#: k1; with raise / cap 2 / 0.05: 66, 3 / 0.05: 70, 5 / 0.05: 71, 3 / 0.02: 68,
#: 3 / 0.1: 77, 3 / 0.2: 76, 2 / 0.1: 71, 5 / 0.1: 77, 3 / no cap: 61 (the light
#: joints chatter into the limits)
IDENTIFIED_CHATTER = 0.1

# p = [m, Ts, has_model, G (m x 2m), k1 (m), k2 (m), v_limit (m)];  s = [v (m)]
P_HEADER = 3


@kernel
def super_twisting_fast_step(p, s, q, dq, qd, dqd, tau, diag):
    """The model-free law (U = U_c): no t, q_d'' or model needed."""
    m = int(p[0])
    surface_into(p, P_HEADER, m, q, dq, qd, dqd, diag)
    super_twisting_corrective(p, s, m, tau, diag)
    for j in range(m):
        diag[m + j] = 0.0


@kernel
def super_twisting_corrective(p, s, m, tau, diag):
    """U_c from S (diag[0:m]) and v, into tau and the U_c slot; K slot = diag(k1); v
    advanced by one sample."""
    n = 2 * m
    Ts = p[1]
    o_k1 = P_HEADER + m * n
    o_k2 = o_k1 + m
    o_vl = o_k2 + m
    d_k = 3 * m + m * n
    for j in range(m):
        S = diag[j]
        sg = sign0(S)
        uc = p[o_k1 + j] * math.sqrt(abs(S)) * sg + s[j]
        diag[2 * m + j] = uc
        tau[j] = uc
        v = s[j] + Ts * p[o_k2 + j] * sg
        lim = p[o_vl + j]
        s[j] = lim if v > lim else (-lim if v < -lim else v)
    for i in range(m * m):
        diag[d_k + i] = 0.0
    for j in range(m):
        diag[d_k + j * m + j] = p[o_k1 + j]


@kernel
def super_twisting_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    """The uniform-signature step: U = U_c, or U_eq + U_c with a nominal model."""
    if p[2] == 0.0:
        super_twisting_fast_step(p, s, q, dq, qd, dqd, tau, diag)
        return
    m = int(p[0])
    equivalent_control_into(p, P_HEADER, m, dq, dqd, ddqd, M_hat, h_hat, diag)
    surface_into(p, P_HEADER, m, q, dq, qd, dqd, diag)
    super_twisting_corrective(p, s, m, tau, diag)
    for j in range(m):
        tau[j] = diag[m + j] + diag[2 * m + j]


def super_twisting_gains(tau_max: Any, Ts: float, omega: Any) -> tuple[np.ndarray, np.ndarray]:
    """The default sizing rule (docs/baselines/super_twisting.md): L = 0.1 tau_max omega
    (the assumed bound of the rate of the torque to be compensated, N m/s), k2 = 1.1 L,
    k1 = tau_max sqrt(Ts / 0.1 s)."""
    tau = np.asarray(tau_max, float)
    L = L_FRACTION * tau * np.asarray(omega, float)
    return tau * math.sqrt(Ts / K1_TIME), 1.1 * L


@register_controller("super_twisting", kernel=super_twisting_step,
                     fast_step=super_twisting_fast_step)
class SuperTwisting(Controller):
    """Super-twisting SMC (Levant 1993): U_c = k1 |S|^(1/2) sign(S) + v, v' = k2 sign(S).

    Parameters
    ----------
    n_joints : int
        Number of joints m.
    Ts : float
        Sample time, s (integrates v).
    G : array (m, 2m) or None
        Sliding surface S = G E, velocity block diagonal positive; None: [20 I, I].
    k1 : array (m,)
        Gain of |S|^(1/2) sign(S), N m / (rad/s)^(1/2).
    k2 : array (m,)
        Rate of the integral term v, N m/s.
    v_limit : array (m,) or None
        |v| is clamped to this (N m; anti-windup); None: no clamp (Levant's law).
    nominal : model or None
        A nominal model for U_eq (then ``needs_model``); None: model-free.
    """

    name = "super_twisting"
    Ts: float
    G: Any
    k1: Any
    k2: Any
    v_limit: Any
    nominal: Any

    def __init__(self, *, n_joints: int = 2, Ts: float = 0.002, G: Any = None,
                 k1: Any = (70.0, 28.0), k2: Any = (170.0, 68.0), v_limit: Any = None,
                 nominal: Any = None) -> None:
        self._store(n_joints=n_joints, Ts=Ts, G=G, k1=k1, k2=k2, v_limit=v_limit,
                    nominal=nominal)

    @property
    def needs_model(self) -> bool:  # type: ignore[override]  # True when given a model
        return getattr(self, "nominal", None) is not None

    @classmethod
    def build_for(cls, plant: Any, Ts: float, /, *, reference: Any = None,
                  nominal_scale: float = 1.0, **hyper: Any) -> SuperTwisting:
        """Model-free, sized for ``plant`` from its torque limits, the ``reference``'s
        maxima and ``Ts`` (:func:`super_twisting_gains`; v_limit = tau_max)."""
        return _sized(cls, plant, Ts, reference, None, hyper)

    def sized_to(self, identification: Any, Ts: float) -> dict[str, Any]:
        """Model-free form only: k1 raised IDENTIFIED_K1_RAISE-fold, but capped so that
        the sampled limit cycle's torque b_max Ts G_v k1^2 / 2 (the k1 term's one-sample
        overshoot) stays <= IDENTIFIED_CHATTER tau_max (docs/identification.md)."""
        if self.nominal is not None:
            return {}
        m = int(self.n_joints)
        tau = np.asarray(identification.tau_max, float)
        if not np.all(np.isfinite(tau)):
            return {}
        k1 = np.broadcast_to(np.asarray(self.k1, float), (m,))
        G = default_surface(m) if self.G is None else np.asarray(self.G, float)
        Gv = np.diag(G[:, m:])
        cap = np.sqrt(2.0 * IDENTIFIED_CHATTER * tau / (identification.b_max * Ts * Gv))
        return {"k1": np.minimum(IDENTIFIED_K1_RAISE * k1, cap)}

    @property
    def capabilities(self) -> Capabilities:
        model = self.needs_model
        return Capabilities(needs_model=model, sliding_variable=True,
                            equivalent_control=model, learns=True)

    def state_layout(self) -> StateLayout:
        return StateLayout([("v", (int(self.n_joints),))])

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        m = joint_count("super_twisting", self.n_joints)
        Ts = float(as_matrix("super_twisting.Ts", self.Ts, ()))
        if not Ts > 0:
            raise ConfigError("super_twisting.Ts", self.Ts, "a number > 0 (s)")
        G = check_surface("super_twisting", self.G, m)
        k1 = positive("super_twisting.k1", self.k1, m, allow_zero=True)
        k2 = positive("super_twisting.k2", self.k2, m, allow_zero=True)
        vl = optional_limit("super_twisting.v_limit", self.v_limit, m)
        if self.nominal is not None:
            check_nominal("super_twisting", self.nominal, m)
        p = np.concatenate([[m, Ts, float(self.nominal is not None)], G.ravel(), k1, k2, vl])
        return p, np.zeros(self.state_layout().size)


def _sized(cls: type[SuperTwisting], plant: Any, Ts: float, reference: Any, nominal: Any,
           hyper: dict[str, Any]) -> SuperTwisting:
    m = int(plant.n_joints)
    kw: dict[str, Any] = {"n_joints": m, "Ts": Ts, "G": default_surface(m)}
    if not ("k1" in hyper and "k2" in hyper):
        tau = torque_limits(plant, "super_twisting", ("k1", "k2"))
        _, omega = reference_scales(reference, m)
        kw["k1"], kw["k2"] = super_twisting_gains(tau, float(hyper.get("Ts", Ts)), omega)
        kw["v_limit"] = tau
    else:
        kw["v_limit"] = finite_limits(plant)
    kw.update(hyper)
    if nominal is not None:
        kw["nominal"] = nominal
    return cls(**kw)


def _with_model(plant: Any, Ts: float, /, reference: Any = None, nominal_scale: float = 1.0,
                **hyper: Any) -> SuperTwisting:
    return _sized(SuperTwisting, plant, Ts, reference, nominal_model(plant, nominal_scale),
                  hyper)


register_preset("super_twisting_model", SuperTwisting, _with_model,
                description="Super-twisting SMC plus the nominal model's U_eq",
                needs_model=True)
