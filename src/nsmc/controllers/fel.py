"""Feedback-error learning (Kawato, Furukawa & Suzuki, Biol. Cybern. 57 (1987) 169-185;
Gomi & Kawato, Neural Networks 6 (1993) 933-946).

A feedback controller plus a network trained online, with the feedback torque as its
error signal, to become the arm's inverse dynamics:

    e = q_d - q,   S = e' + Lambda e,   tau_pd = K_D S        (PD: Kp = K_D Lambda, Kd = K_D)
    tau = tau_nn(Z) + tau_pd,   Z = [q_d, q_d', q_d'' (, q, q')] / Z_max

The network is two-layer, like NSMC's NN1: hidden y = tanh(W_z [Z; 1]) (n_h units),
output tau_nn = U_max * tanh(W_y [y; 1]) (bounded by U_max, the torque limits). It
descends E = 1/2 |(tau_id - tau_nn) / U_max|^2 with the unknown tau_id - tau_nn
replaced by tau_pd (what the feedback still has to supply), by backpropagation:

    d_k = (tau_pd,k / U_max,k) (1 - tanh^2),   W_y += Ts lr d [y; 1]'
    h_j = (sum_k d_k W_y[k, j]) (1 - y_j^2),   W_z += Ts lr h [Z; 1]'

(rates per second, rectangle rule; hidden deltas use W_y before its update). This is
NSMC's NN1 idea without the sliding mode: no switching term, no adapted gains.
docs/baselines/fel.md gives the conditions, the sizing rule and the measurements.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..compiled import kernel
from ..errors import ConfigError
from .base import Capabilities, Controller, as_matrix, joint_count
from .layout import StateLayout
from .registry import register_controller
from .sizing import torque_limits

INPUTS = ("desired", "desired_and_measured")
#: K_D = K_D_FRACTION diag(tau_max): the slope at S = 0 of NSMC's K h(S), K = 0.8 U_max
K_D_FRACTION = 0.4
DEFAULT_LAMBDA = 20.0
#: the learning-rate rule's time constant, s: lr = 1 / (T_l (n_h + 1))
DEFAULT_LEARNING_TIME = 0.05
#: with an identification, the learning time is at least this (s). On the generated arms
#: (population seeds 1-4, 80 arms, 8 cycles) saturation after the 3rd cycle stays <= 5 %
#: on 54 / 73 / 76 / 77 / 77 of 80 at T_l = 0.05 (the rule without one) / 0.2 / 0.5 /
#: 1 / 2 s: at 0.05 s the network (whose hidden layer every joint's error trains) winds
#: up against the lowered K_D and swings at +-U_max
IDENTIFIED_LEARNING_TIME = 1.0
#: |q|, |q'|, |q''| maxima (rad, rad/s, rad/s^2) that normalise Z without a reference
DEFAULT_BOUNDS = (math.pi, 5.0, 25.0)

# p = [m, n_in, n_h, Ts, lr, measured, Lambda (m), K_D (m), U_max (m), Z_max (n_in)]
P_HEADER = 6


@kernel(inline=True)
def fel_offsets(m, n_in, n_h):
    """Offsets in p (Lambda, K_D, U_max, Z_max, end) and s (W_z, W_y, Z, y, d, end)."""
    o_lam = P_HEADER
    o_kd = o_lam + m
    o_u = o_kd + m
    o_z = o_u + m
    p_end = o_z + n_in
    o_wz = 0
    o_wy = o_wz + n_h * (n_in + 1)
    o_in = o_wy + m * (n_h + 1)
    o_y = o_in + n_in + 1
    o_d = o_y + n_h + 1
    s_end = o_d + m
    return o_lam, o_kd, o_u, o_z, p_end, o_wz, o_wy, o_in, o_y, o_d, s_end


@kernel
def fel_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    """tau = tau_nn + K_D (e' + Lambda e); then one backpropagation step on tau_pd."""
    m = int(p[0])
    n_in = int(p[1])
    n_h = int(p[2])
    rate = p[3] * p[4]
    o_lam, o_kd, o_u, o_zm, _, o_wz, o_wy, o_in, o_y, o_d, _ = fel_offsets(m, n_in, n_h)
    nz = n_in + 1
    ny = n_h + 1
    n = 2 * m
    # inputs
    for i in range(m):
        s[o_in + i] = qd[i] / p[o_zm + i]
        s[o_in + m + i] = dqd[i] / p[o_zm + m + i]
        s[o_in + 2 * m + i] = ddqd[i] / p[o_zm + 2 * m + i]
    if p[5] != 0.0:
        for i in range(m):
            s[o_in + 3 * m + i] = q[i] / p[o_zm + 3 * m + i]
            s[o_in + 4 * m + i] = dq[i] / p[o_zm + 4 * m + i]
    s[o_in + n_in] = 1.0
    # hidden layer
    for j in range(n_h):
        a = 0.0
        for i in range(nz):
            a += s[o_wz + j * nz + i] * s[o_in + i]
        s[o_y + j] = math.tanh(a)
    s[o_y + n_h] = 1.0
    # output, PD, diagnostics
    for k in range(m):
        a = 0.0
        for j in range(ny):
            a += s[o_wy + k * ny + j] * s[o_y + j]
        g = math.tanh(a)
        u_nn = p[o_u + k] * g
        S = (dqd[k] - dq[k]) + p[o_lam + k] * (qd[k] - q[k])
        u_pd = p[o_kd + k] * S
        tau[k] = u_nn + u_pd
        s[o_d + k] = u_pd / p[o_u + k] * (1.0 - g * g)
        diag[k] = S
        diag[m + k] = u_nn
        diag[2 * m + k] = u_pd
        for c in range(n):
            diag[3 * m + k * n + c] = 0.0
        diag[3 * m + k * n + k] = p[o_lam + k]
        diag[3 * m + k * n + m + k] = 1.0
    for c in range(3 * m + m * n, diag.size):
        diag[c] = 0.0
    # backpropagation of tau_pd (hidden deltas with W_y before its update)
    for j in range(n_h):
        back = 0.0
        for k in range(m):
            back += s[o_d + k] * s[o_wy + k * ny + j]
        yj = s[o_y + j]
        h = rate * back * (1.0 - yj * yj)
        for i in range(nz):
            s[o_wz + j * nz + i] += h * s[o_in + i]
    for k in range(m):
        d = rate * s[o_d + k]
        for j in range(ny):
            s[o_wy + k * ny + j] += d * s[o_y + j]


@register_controller("fel", kernel=fel_step)
class FEL(Controller):
    """Feedback-error learning: tau = tau_nn(q_d, q_d', q_d'' [, q, q']) + K_D (e' + Lambda e).

    Parameters
    ----------
    n_joints : int
        Number of joints m.
    Ts : float
        Sample time, s (the learning rate is per second).
    Lambda : float or array (m,)
        PD surface slopes, 1/s (Kp = K_D Lambda).
    K_D : float or array (m,)
        PD velocity gains (> 0), N m s/rad.
    U_max : float or array (m,)
        Network output scale (> 0), N m: |tau_nn| < U_max.
    input_max : array (3,) or (n_in,)
        Normalising maxima of Z: (q, q', q'') maxima used for every joint, or one per
        input (3m, or 5m with measured inputs), > 0.
    inputs : {"desired", "desired_and_measured"}
        Z from the reference only (Kawato's FEL, default) or also from q, q'.
    hidden : int
        Hidden units n_h.
    learning_rate : float, optional
        lr (1/s); None: 1 / (learning_time (n_h + 1)).
    learning_time : float
        T_l of that rule, s.
    weight_init : float
        W_z starts uniform in [-weight_init, weight_init] from the seed; W_y at 0.
    """

    name = "fel"
    Ts: float
    Lambda: Any
    K_D: Any
    U_max: Any
    input_max: Any
    inputs: str
    hidden: int
    learning_rate: Any
    learning_time: float
    weight_init: float

    def __init__(self, *, n_joints: int = 2, Ts: float = 0.002, Lambda: Any = DEFAULT_LAMBDA,
                 K_D: Any = (200.0, 80.0), U_max: Any = (500.0, 200.0),
                 input_max: Any = DEFAULT_BOUNDS, inputs: str = "desired", hidden: int = 16,
                 learning_rate: Any = None, learning_time: float = DEFAULT_LEARNING_TIME,
                 weight_init: float = 1.0) -> None:
        self._store(n_joints=n_joints, Ts=Ts, Lambda=Lambda, K_D=K_D, U_max=U_max,
                    input_max=input_max, inputs=inputs, hidden=hidden,
                    learning_rate=learning_rate, learning_time=learning_time,
                    weight_init=weight_init)

    @classmethod
    def build_for(cls, plant: Any, Ts: float, /, *, reference: Any = None,
                  nominal_scale: float = 1.0, **hyper: Any) -> FEL:
        """Lambda = 20 I, K_D = 0.4 diag(tau_max), U_max = tau_max (ConfigError for
        infinite limits unless K_D and U_max are given), Z_max = the reference's maxima
        of |q_d|, |q_d'|, |q_d''| per joint (1 where one is 0; the default bounds without
        a reference), n_h = 8 m, lr = 1 / (T_l (n_h + 1))."""
        m = int(plant.n_joints)
        kw: dict[str, Any] = {"n_joints": m, "Ts": Ts, "hidden": 8 * m}
        if "K_D" not in hyper or "U_max" not in hyper:
            tau_max = torque_limits(plant, "fel", ("K_D", "U_max"))
            kw["K_D"] = K_D_FRACTION * tau_max
            kw["U_max"] = tau_max
        if reference is not None:
            from ..trajectories import reference_bounds

            b = reference_bounds(reference)
            zmax = [np.where(x > 0, x, 1.0) for x in (b.q, b.dq, b.ddq)]
            if hyper.get("inputs", "desired") == "desired_and_measured":
                zmax += zmax[:2]
            kw["input_max"] = np.concatenate(zmax)
        kw.update(hyper)
        return cls(**kw)

    def _n_inputs(self, m: int) -> int:
        if not (isinstance(self.inputs, str) and self.inputs in INPUTS):
            raise ConfigError(f"{self.name}.inputs", self.inputs, f"one of {INPUTS}")
        return 3 * m if self.inputs == "desired" else 5 * m

    def _n_hidden(self) -> int:
        h = self.hidden
        if not (isinstance(h, int | np.integer) and not isinstance(h, bool) and h >= 1):
            raise ConfigError(f"{self.name}.hidden", h, "an integer >= 1")
        return int(h)

    def _positive(self, key: str, shape: tuple[int, ...]) -> np.ndarray:
        a = as_matrix(f"{self.name}.{key}", getattr(self, key), shape)
        if np.any(a <= 0):
            raise ConfigError(f"{self.name}.{key}", getattr(self, key), "numbers > 0")
        return a

    def sized_to(self, identification: Any, Ts: float) -> dict[str, Any]:
        """K_D held to the sampled loop gain K_D b_max Ts <= LOOP_GAIN of an
        identification (:func:`nsmc.controllers.sizing.slope_factor`), and the learning
        time at least IDENTIFIED_LEARNING_TIME."""
        from .sizing import slope_factor

        K_D = np.broadcast_to(np.asarray(self.K_D, float), (int(self.n_joints),))
        return {"K_D": K_D * slope_factor(K_D, identification, Ts),
                "learning_time": max(float(self.learning_time), IDENTIFIED_LEARNING_TIME)}

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        m = joint_count(self.name, self.n_joints)
        n_in = self._n_inputs(m)
        n_h = self._n_hidden()
        Ts = float(self._positive("Ts", ()))
        lam = self._positive("Lambda", (m,))
        K_D = self._positive("K_D", (m,))
        U = self._positive("U_max", (m,))
        try:
            triple = self._positive("input_max", (3,))
            zmax = np.repeat(triple, m)
            if n_in == 5 * m:
                zmax = np.concatenate([zmax, zmax[:2 * m]])
        except ConfigError:
            try:
                zmax = self._positive("input_max", (n_in,))
            except ConfigError:
                raise ConfigError(f"{self.name}.input_max", self.input_max,
                                  f"3 or {n_in} numbers > 0 (rad, rad/s, rad/s^2)") from None
        T_l = float(self._positive("learning_time", ()))
        if self.learning_rate is None:
            lr = 1.0 / (T_l * (n_h + 1))
        else:
            lr = float(as_matrix(f"{self.name}.learning_rate", self.learning_rate, ()))
            if not lr >= 0:
                raise ConfigError(f"{self.name}.learning_rate", self.learning_rate,
                                  "a number >= 0 (1/s)")
        a = float(as_matrix(f"{self.name}.weight_init", self.weight_init, ()))
        if not a >= 0:
            raise ConfigError(f"{self.name}.weight_init", self.weight_init, "a number >= 0")
        p = np.concatenate([[m, n_in, n_h, Ts, lr, float(n_in == 5 * m)], lam, K_D, U, zmax])
        layout = self.state_layout()
        s = np.zeros(layout.size)
        W_z = layout.views(s)["W_z"]
        W_z[...] = np.random.default_rng(seed).uniform(-a, a, W_z.size).reshape(W_z.shape)
        return p, s

    def state_layout(self) -> StateLayout:
        """W_z (n_h, n_in + 1), W_y (m, n_h + 1) learned; scratch Z, y, output deltas."""
        m = int(self.n_joints)
        n_in = self._n_inputs(m)
        n_h = self._n_hidden()
        return StateLayout([("W_z", (n_h, n_in + 1)), ("W_y", (m, n_h + 1)),
                            ("Z", (n_in + 1,)), ("y", (n_h + 1,)), ("d", (m,))], n_learned=2)

    @property
    def capabilities(self) -> Capabilities:
        """Model-free; S = e' + Lambda e (the PD's filtered error, the paper's sign);
        U_eq = tau_nn; learns its weights."""
        return Capabilities(needs_model=False, sliding_variable=True,
                            equivalent_control=True, learns=True)
