"""NSMC's compiled step (docs/equations.md), and the layouts of what it reads and writes.

* :data:`PARAMS`: the parameter vector ``p``, its scalar slots (``p[P.mu]`` in the
  kernels, ``NP_MU`` in the C port) each packed from the validated hyperparameters of
  :data:`nsmc.controllers.nsmc.HYPERPARAMETERS`, then its blocks (:func:`nsmc_p_offsets`);
* :data:`STATE_BLOCKS`: the learned state and scratch ``s`` (:func:`nsmc_s_offsets`);
* the stages of one sample, each an inlined function named for what it computes, with
  its equation numbers; :func:`nsmc_core` calls them in the paper's order, every
  stabiliser beside the printed method a stage of its own (its docstring says what the
  option does and why).

The C port (``deploy/c/nsmc.c.in``) is a transcription of these stages; it reads the
slots and offsets declared here.
"""

from __future__ import annotations

import functools
import math
from collections import namedtuple
from typing import Any

import numpy as np

from ..compiled import kernel
from .layout import ParamLayout, Slot
from .switching import shifted_sigmoid


# --------------------------------------------------------------------------------------
# The layouts of p (hyperparameters) and s (learned state + scratch)
# --------------------------------------------------------------------------------------
def _when(flag: str, slot: str) -> Any:
    """A slot that holds its hyperparameter only while the option ``flag`` is on."""
    return lambda v: v[slot] if v[flag] else 0.0


def _sliding_rate(slot: str) -> Any:
    """A slot that holds its hyperparameter only with nn1_step = 'sliding_rate'."""
    return lambda v: v[slot] if v["nn1_step"] == "sliding_rate" else 0.0


#: The scalar slots of p in storage order, each packed from the validated
#: hyperparameters; the arrays follow from slot 40 (:func:`nsmc_param_shapes`).
PARAMS = ParamLayout([
    Slot("n_joints"),
    Slot("mu"),
    Slot("gammas", 4),
    Slot("boundary_layer"),
    Slot("nn2_step_scale", pack=lambda v: 1.0 if v["nn2_increments"] == "per_sample"
         else v["Ts"], doc="1 (per-sample increments) or Ts (rates)"),
    Slot("nn1_hidden_factor", pack=lambda v: 1.0 if v["nn1_derivative"] == "printed"
         else 0.5, doc="1 as printed in (30), 0.5 the exact derivative"),
    Slot("nn1_bias", pack=lambda v: float(v["nn1_bias"])),
    Slot("integral_trapezoid", pack=lambda v: float(v["integral"] == "trapezoid")),
    Slot("integral_leak"),
    Slot("integral_reset", pack=lambda v: float(v["integral_reset"])),
    Slot("adapt_stop_error"),
    Slot("Ts"),
    Slot("learn_nn1", pack=lambda v: float(v["learn_nn1"])),
    Slot("use_nn1", pack=lambda v: float(v["use_nn1"])),
    Slot("adapt_nn2", pack=lambda v: float(v["adapt_nn2"])),
    Slot("boundary_layer_rule", pack=lambda v: float(v["boundary_layer_rule"])),
    Slot("nn1_output_factor", pack=lambda v: 0.5, doc="h'(x) = (1 - h^2) / 2 in (28)"),
    Slot("nn1_normalised", pack=lambda v: float(v["nn1_step"] == "normalised")),
    Slot("nn1_leak"),
    Slot("nn1_e_modification", pack=lambda v: float(v["nn1_leak_rule"] == "e")),
    Slot("nn1_dead_zone"),
    Slot("nn1_weight_max", pack=lambda v: v["nn1_weight_max"]
         if math.isfinite(v["nn1_weight_max"]) else 0.0, doc="0: no projection"),
    Slot("nn1_desired_only", pack=lambda v: float(v["nn1_inputs"] == "desired")),
    Slot("gain_backoff"),
    Slot("gain_backoff_floor", pack=_when("gain_backoff", "gain_backoff_floor")),
    Slot("gain_backoff_level", pack=_when("gain_backoff", "gain_backoff_level")),
    Slot("nn1_rate_gain", pack=_sliding_rate("nn1_rate_gain"), doc="0: plain step"),
    Slot("nn1_rate_cap", pack=_sliding_rate("nn1_rate_cap")),
    Slot("nn1_per_joint", pack=lambda v: float(v["nn1_hidden"] == "per_joint")),
], header=40)
#: the slots as compile-time constants of the kernels: ``p[P.mu]``; the blocks start at
#: P_HEADER
P = PARAMS.index
P_HEADER = PARAMS.header
#: the blocks of p after the header, in storage order (shapes: nsmc_param_shapes); the
#: masks hold 1 where G or K adapts (its limits differ)
PARAM_BLOCKS = ("U_max", "input_max", "G_min", "G_max", "K_min", "K_max", "G_adapts",
                "K_adapts", "nn1_rate_b")
_BLOCK_PACK: dict[str, Any] = {
    "G_adapts": lambda v: v["G_min"] != v["G_max"],
    "K_adapts": lambda v: v["K_min"] != v["K_max"]}
#: where each block of p starts (nsmc_p_offsets), by name, then its length
ParamOffsets = namedtuple("ParamOffsets", (*PARAM_BLOCKS, "end"))  # type: ignore[misc]

#: hidden units per joint: NN1 has 4n = 8m hidden units (22), split evenly by joint. Fixed
#: by the printed layer size, not a tunable: the groups must tile the layer exactly.
HIDDEN_PER_JOINT = 8
assert HIDDEN_PER_JOINT == 4 * 2  # 4n / m with n = 2m


def off_group_mask(m: int) -> np.ndarray:
    """(m, 8m) mask of the output weights joint j does not own under per-joint groups."""
    owner = np.arange(HIDDEN_PER_JOINT * m) // HIDDEN_PER_JOINT
    return owner[None, :] != np.arange(m)[:, None]


@kernel(inline=True)
def nsmc_param_shapes(m):
    """Sizes of the blocks of PARAM_BLOCKS for m joints (n = 2m): U_max (m), input_max
    (2n), G_min, G_max (m x n), K_min, K_max (m x m), the G and K masks, the sliding-rate
    step's given b (m)."""
    n = 2 * m
    return (m, 2 * n, m * n, m * n, m * m, m * m, m * n, m * m, m)


@kernel(inline=True)
def nsmc_p_offsets(m):
    """Offsets in p of the PARAM_BLOCKS (U_max, Z_max, G_min, G_max, K_min, K_max, G
    mask, K mask, given b), then the total length."""
    b = nsmc_param_shapes(m)
    o_umax = P_HEADER
    o_zmax = o_umax + b[0]
    o_gmin = o_zmax + b[1]
    o_gmax = o_gmin + b[2]
    o_kmin = o_gmax + b[3]
    o_kmax = o_kmin + b[4]
    o_gmask = o_kmax + b[5]
    o_kmask = o_gmask + b[6]
    o_rate_b = o_kmask + b[7]
    end = o_rate_b + b[8]
    return ParamOffsets(o_umax, o_zmax, o_gmin, o_gmax, o_kmin, o_kmax, o_gmask, o_kmask,
                        o_rate_b, end)


@functools.lru_cache(maxsize=64)
def param_layout(m: int) -> ParamLayout:
    """:data:`PARAMS` with its blocks for m joints (one per joint count: a layout is
    read, never changed, and building one is a third of a reset's time)."""
    shapes = nsmc_param_shapes.py_func(m)
    return PARAMS.with_blocks([(name, (size,), _BLOCK_PACK.get(name))
                               for name, size in zip(PARAM_BLOCKS, shapes, strict=True)])


#: the learned state (first N_LEARNED blocks) and scratch of ``s``, in storage order:
#: the one declaration of NSMC's state layout (shapes by :func:`nsmc_state_shapes`)
STATE_BLOCKS = ("W_z", "W_y", "G", "K", "int_h", "h_prev", "S_prev", "count",
                "rate_est", "Z", "Y", "dy", "E")
N_LEARNED = 9
#: the sliding-rate estimator's columns per joint (a row of ``rate_est``): the previous
#: sample's measured q', the acceleration (q'_k - q'_k-1) / Ts, the torques commanded
#: one and two samples before, the sums of d_acc d_tau and d_tau^2, and the samples it
#: has seen (its own count: a warm start from a state trained without it, whose sample
#: count is already large, must not feed it a jump from 0)
EST_DQ, EST_ACC, EST_TAU1, EST_TAU2, EST_SUM_DA_DTAU, EST_SUM_DTAU2, EST_SAMPLES = range(7)
RATE_EST_COLS = 7
#: its regulariser: the sums start as if 100 samples of d_tau = 1e-3 K_max,jj had shown
#: b_j = 0, so a joint's learning gain stays ~0 until its own data outweigh that
RATE_EST_PRIOR = 1e-4
#: blocks that are vectors (stored with one column in nsmc_state_shapes)
VECTOR_BLOCKS = ("int_h", "h_prev", "S_prev", "count", "Z", "Y", "dy", "E")
#: where each block of s starts (nsmc_s_offsets), by name, then its length
StateOffsets = namedtuple("StateOffsets", (*STATE_BLOCKS, "end"))  # type: ignore[misc]
#: where each diagnostic starts in diag (the layout of controllers/base.py)
DiagOffsets = namedtuple("DiagOffsets", ("S", "U_eq", "U_c", "G", "K"))


@kernel(inline=True)
def nsmc_state_shapes(m):
    """(rows, cols) of each block of STATE_BLOCKS for m joints (n = 2m states):
    W_z (4n, 2n + 1) hidden weights with bias column, W_y (m, 4n + 1) output weights,
    G (m, n), K (m, m), Int h(S), h(S) and S of the previous sample (m), the sample
    count, the sliding-rate step's estimator per joint (m, RATE_EST_COLS); scratch: Z
    (2n + 1), hidden outputs Y (4n + 1), output deltas (m), E (n)."""
    n = 2 * m
    nz = 2 * n + 1  # inputs + bias input
    nh = 4 * n + 1  # hidden + bias unit
    return ((4 * n, nz), (m, nh), (m, n), (m, m), (m, 1), (m, 1), (m, 1), (1, 1),
            (m, RATE_EST_COLS), (nz, 1), (nh, 1), (m, 1), (n, 1))


@kernel(inline=True)
def nsmc_s_offsets(m):
    """Offsets in s of the STATE_BLOCKS, then the total length."""
    b = nsmc_state_shapes(m)
    o_wz = 0
    o_wy = o_wz + b[0][0] * b[0][1]
    o_g = o_wy + b[1][0] * b[1][1]
    o_k = o_g + b[2][0] * b[2][1]
    o_int = o_k + b[3][0] * b[3][1]
    o_hprev = o_int + b[4][0] * b[4][1]
    o_sprev = o_hprev + b[5][0] * b[5][1]
    o_count = o_sprev + b[6][0] * b[6][1]
    o_rate = o_count + b[7][0] * b[7][1]
    o_z = o_rate + b[8][0] * b[8][1]
    o_y = o_z + b[9][0] * b[9][1]
    o_dy = o_y + b[10][0] * b[10][1]
    o_e = o_dy + b[11][0] * b[11][1]
    end = o_e + b[12][0] * b[12][1]
    return StateOffsets(o_wz, o_wy, o_g, o_k, o_int, o_hprev, o_sprev, o_count, o_rate, o_z,
                        o_y, o_dy, o_e, end)


@kernel(inline=True)
def nsmc_diag_offsets(m):
    """Offsets in diag (controllers/base.py): S, U_eq_hat, U_c (m each), G, K."""
    return DiagOffsets(0, m, 2 * m, 3 * m, 3 * m + 2 * m * m)


# --------------------------------------------------------------------------------------
# The compiled step, stage by stage (docs/equations.md). Every stage is inlined into
# nsmc_core; p's slots are P.<name>, s's blocks at the offsets of nsmc_s_offsets.
# --------------------------------------------------------------------------------------
@kernel(inline=True)
def state_error(s, q, dq, qd, dqd, so, m):
    """E = X_d - X (5): the position errors, then the velocity errors."""
    o_e = so.E
    for i in range(m):
        s[o_e + i] = qd[i] - q[i]
        s[o_e + m + i] = dqd[i] - dq[i]


@kernel(inline=True)
def sliding_surface(s, diag, so, do, m):
    """S = G E (6), into diag's S."""
    n = 2 * m
    o_g, o_e = so.G, so.E
    d_S = do.S
    for j in range(m):
        S = 0.0
        for i in range(n):
            S += s[o_g + j * n + i] * s[o_e + i]
        diag[d_S + j] = S


@kernel(inline=True)
def rate_estimator_observe(p, s, dq, so, m):
    """Stabiliser (nn1_step = 'sliding_rate'): b_j ~ (M^-1)_jj by least squares. The
    acceleration measured over the last sample answers the torque commanded the sample
    before, so the change of one over the change of the other estimates b_j over the
    whole run, without a model (it assumes that torque was applied unsaturated and a q'
    clean enough to difference)."""
    Ts = p[P.Ts]
    o_rate = so.rate_est
    for j in range(m):
        est = o_rate + j * RATE_EST_COLS  # joint j's row of the estimator
        acc = (dq[j] - s[est + EST_DQ]) / Ts
        if s[est + EST_SAMPLES] >= 3.0:  # an acceleration and two torques of its own
            d_acc = acc - s[est + EST_ACC]
            d_tau = s[est + EST_TAU1] - s[est + EST_TAU2]
            s[est + EST_SUM_DA_DTAU] += d_acc * d_tau
            s[est + EST_SUM_DTAU2] += d_tau * d_tau
        s[est + EST_DQ] = dq[j]
        s[est + EST_ACC] = acc
        s[est + EST_SAMPLES] += 1.0


@kernel(inline=True)
def sample_rate_guard(p, s, diag, so, po, do, m):
    """Stabiliser (gain_backoff): S_j jumped from beyond +-gain_backoff_level to beyond
    the opposite level in one sample, the signature of a sampled loop gain h'(0) G_v K_jj
    Ts / M_jj above 2 (K sized from tau_max reaches it on a light distal joint): K_jj and
    NN1's output weights of joint j shrink by the factor, K_jj no lower than
    gain_backoff_floor x K_max,jj. The level stands above the boundary layer so that
    sensor noise does not trip it; it acts with NN2 off too, before this sample's U_c."""
    nh = 8 * m + 1
    o_wy, o_k, o_sprev = so.W_y, so.K, so.S_prev
    o_kmax = po.K_max
    d_S = do.S
    for i in range(m):
        S_before = s[o_sprev + i]
        S_now = diag[d_S + i]
        level = p[P.gain_backoff_level]
        if S_now * S_before < 0.0 and abs(S_before) >= level and abs(S_now) >= level:
            jj = i * m + i
            backed_off = p[P.gain_backoff] * s[o_k + jj]
            floor = p[P.gain_backoff_floor] * p[o_kmax + jj]
            s[o_k + jj] = floor if backed_off < floor else backed_off
            for ih in range(nh):
                s[o_wy + i * nh + ih] *= p[P.gain_backoff]


@kernel(inline=True)
def sigmoid_integral(p, s, diag, so, do, m):
    """h(S_i) (18), kept in h_prev for U_c and NN2, and Int h(S_i) dt of (37): rectangle
    or trapezoid (``integral``), with an optional leak and an optional reset on entering
    the boundary layer; S_i kept in S_prev."""
    Ts = p[P.Ts]
    Sb = p[P.boundary_layer]
    o_int, o_hprev, o_sprev, o_count = so.int_h, so.h_prev, so.S_prev, so.count
    d_S = do.S
    for i in range(m):
        hS = shifted_sigmoid(diag[d_S + i])
        if p[P.integral_reset] != 0.0 and abs(s[o_sprev + i]) >= Sb \
                and abs(diag[d_S + i]) < Sb:
            s[o_int + i] = 0.0
        if p[P.integral_leak] != 0.0:
            s[o_int + i] *= 1.0 - p[P.integral_leak] * Ts
        if p[P.integral_trapezoid] == 1.0 and s[o_count] > 0.0:
            s[o_int + i] += 0.5 * Ts * (hS + s[o_hprev + i])
        else:
            s[o_int + i] += Ts * hS
        s[o_hprev + i] = hS
        s[o_sprev + i] = diag[d_S + i]
    s[o_count] += 1.0


@kernel(inline=True)
def corrective_control(s, diag, so, do, m):
    """U_c = K h(S) (17), into diag's U_c; then the G and K that produced this sample's
    output (before adaptation) into diag."""
    n = 2 * m
    o_g, o_k, o_hprev = so.G, so.K, so.h_prev
    d_uc, d_g, d_k = do.U_c, do.G, do.K
    for j in range(m):
        uc = 0.0
        for i in range(m):
            uc += s[o_k + j * m + i] * s[o_hprev + i]
        diag[d_uc + j] = uc
    for i in range(m * n):
        diag[d_g + i] = s[o_g + i]
    for i in range(m * m):
        diag[d_k + i] = s[o_k + i]


@kernel(inline=True)
def nn1_input_vector(p, s, q, dq, qd, dqd, so, po, m):
    """Z = [X_d; X] / Z_max (22), then the bias input (1 with nn1_bias, else 0). With
    nn1_inputs = 'desired' the X inputs are held at 0 (Kawato's feedback-error learning:
    a learned feedforward U_eq_hat(X_d), no state feedback of its own)."""
    n = 2 * m
    o_z = so.Z
    o_zmax = po.input_max
    for i in range(m):
        s[o_z + i] = qd[i] / p[o_zmax + i]
        s[o_z + m + i] = dqd[i] / p[o_zmax + m + i]
        if p[P.nn1_desired_only] != 0.0:
            s[o_z + n + i] = 0.0
            s[o_z + n + m + i] = 0.0
        else:
            s[o_z + n + i] = q[i] / p[o_zmax + n + i]
            s[o_z + n + m + i] = dq[i] / p[o_zmax + n + m + i]
    s[o_z + 2 * n] = p[P.nn1_bias]


@kernel(inline=True)
def nn1_hidden_layer(p, s, so, m):
    """Y = h(W_z Z) (22), then the bias unit."""
    n = 2 * m
    nz = 2 * n + 1
    o_wz, o_z, o_y = so.W_z, so.Z, so.Y
    for j in range(4 * n):
        a = 0.0
        for i in range(nz):
            a += s[o_wz + j * nz + i] * s[o_z + i]
        s[o_y + j] = shifted_sigmoid(a)
    s[o_y + 4 * n] = p[P.nn1_bias]


@kernel(inline=True)
def nn1_output_layer(p, s, diag, so, po, do, m):
    """U_eq_hat = U_max g(W_y Y) (23), into diag's U_eq, and each output's error signal
    dy_j = (U_c,j / U_max,j) g'(Unet_j) (26)-(28), U_c standing for the unknown error of
    U_eq_hat (27). With nn1_hidden = 'per_joint' output j reads only its own group of
    HIDDEN_PER_JOINT hidden units and the bias unit: on a shared layer a heavy joint's
    learning moves the units a light joint's output reads."""
    n = 2 * m
    nh = 4 * n + 1
    o_wy, o_y, o_dy = so.W_y, so.Y, so.dy
    o_umax = po.U_max
    d_ueq, d_uc = do.U_eq, do.U_c
    grouped = p[P.nn1_per_joint] != 0.0
    for j in range(m):
        a = 0.0
        if grouped:  # its own hidden units, then the bias unit
            for i in range(j * HIDDEN_PER_JOINT, (j + 1) * HIDDEN_PER_JOINT):
                a += s[o_wy + j * nh + i] * s[o_y + i]
            a += s[o_wy + j * nh + 4 * n] * s[o_y + 4 * n]
        else:
            for i in range(nh):
                a += s[o_wy + j * nh + i] * s[o_y + i]
        g = shifted_sigmoid(a)
        diag[d_ueq + j] = p[o_umax + j] * g
        s[o_dy + j] = diag[d_uc + j] / p[o_umax + j] * p[P.nn1_output_factor] * (1.0 - g * g)


@kernel(inline=True)
def nn1_off(s, diag, so, do, m):
    """NN1 switched off (use_nn1 false): no U_eq_hat, no error signal."""
    o_dy = so.dy
    d_ueq = do.U_eq
    for j in range(m):
        diag[d_ueq + j] = 0.0
        s[o_dy + j] = 0.0


@kernel(inline=True)
def control_law(s, tau, diag, do, m):
    """U = U_eq_hat + U_c (14)."""
    d_ueq, d_uc = do.U_eq, do.U_c
    for j in range(m):
        tau[j] = diag[d_ueq + j] + diag[d_uc + j]


@kernel(inline=True)
def rate_estimator_record_torque(s, tau, so, m):
    """Stabiliser (nn1_step = 'sliding_rate'): the estimator keeps the last two torques."""
    o_rate = so.rate_est
    for j in range(m):
        est = o_rate + j * RATE_EST_COLS
        s[est + EST_TAU2] = s[est + EST_TAU1]
        s[est + EST_TAU1] = tau[j]


@kernel(inline=True)
def nn1_dead_zone(p, s, diag, so, po, do, m):
    """Stabiliser (nn1_dead_zone): no learning from output j while |U_c,j| < nn1_dead_zone
    x U_max,j (a dead zone on the error signal)."""
    o_dy = so.dy
    o_umax = po.U_max
    d_uc = do.U_c
    for j in range(m):
        if abs(diag[d_uc + j]) < p[P.nn1_dead_zone] * p[o_umax + j]:
            s[o_dy + j] = 0.0


@kernel(inline=True)
def nn1_input_norms(p, s, so, m):
    """|Z|^2 and |Y|^2, for the normalised and the sliding-rate steps (0 otherwise; |Y|^2
    also 0 with per-joint groups, which use each group's own)."""
    n = 2 * m
    nz = 2 * n + 1
    nh = 4 * n + 1
    o_z, o_y = so.Z, so.Y
    zz = 0.0
    yy = 0.0
    if p[P.nn1_normalised] != 0.0 or p[P.nn1_rate_gain] != 0.0:
        for i in range(nz):
            zz += s[o_z + i] * s[o_z + i]
        if p[P.nn1_per_joint] == 0.0:
            for i in range(nh):
                yy += s[o_y + i] * s[o_y + i]
    return zz, yy


@kernel(inline=True)
def nn1_sliding_rate_step(p, s, zz, yy, so, po, m):
    """Stabiliser (nn1_step = 'sliding_rate'): output k's error signal is scaled so that
    one update moves U_eq_hat,k by at most lam_k Ts U_c,k (first order, g' <= 1/2), with
    lam_k = nn1_rate_gain x the sliding loop's rate h'(0) G_v,kk K_kk b_k and lam_k Ts <=
    nn1_rate_cap. NN1's learning is a loop around the sliding loop; linearised, the two
    ring unless the learning gain stays below the sliding rate, which depends on the
    joint's inertia (docs/any_manipulator.md)."""
    n = 2 * m
    nh = 4 * n + 1
    Ts = p[P.Ts]
    mu = p[P.mu]
    o_wy, o_g, o_k, o_rate, o_y, o_dy = so.W_y, so.G, so.K, so.rate_est, so.Y, so.dy
    o_kmax = po.K_max
    grouped = p[P.nn1_per_joint] != 0.0
    for k in range(m):
        b = p[po.nn1_rate_b + k]
        if b <= 0.0:  # not given: the estimate
            est = o_rate + k * RATE_EST_COLS
            K_max_kk = p[o_kmax + k * m + k]
            prior = RATE_EST_PRIOR * K_max_kk * K_max_kk
            b = s[est + EST_SUM_DA_DTAU] / (s[est + EST_SUM_DTAU2] + prior)
            if b < 0.0:
                b = 0.0
        gain = p[P.nn1_rate_gain] * 0.5 * s[o_g + k * n + m + k] * s[o_k + k * m + k] \
            * b * Ts
        if gain > p[P.nn1_rate_cap]:
            gain = p[P.nn1_rate_cap]
        w2 = 0.0
        yk = yy
        h0, h1 = 0, 4 * n
        if grouped:  # output k's update direction spans its own units only
            h0, h1 = k * HIDDEN_PER_JOINT, (k + 1) * HIDDEN_PER_JOINT
            yk = s[o_y + 4 * n] * s[o_y + 4 * n]
            for jh in range(h0, h1):
                yk += s[o_y + jh] * s[o_y + jh]
        for jh in range(h0, h1):
            yj = s[o_y + jh]
            w = s[o_wy + k * nh + jh] * (1.0 - yj * yj)
            w2 += w * w
        direction2 = yk + 0.5 * p[P.nn1_hidden_factor] * zz * w2  # |d U_eq_hat,k|^2
        if direction2 < 1e-12:  # no update direction (no bias, hidden outputs ~0)
            direction2 = 1e-12
        s[o_dy + k] *= gain / (mu * 0.25 * direction2)


@kernel(inline=True)
def nn1_leak_rate(p, diag, mu_hidden, po, do, m):
    """Stabiliser (nn1_leak): the leak on every NN1 weight per update, mu sigma
    (sigma-modification) or mu sigma |U_c / U_max| (e-modification: a leak only while
    there is an error signal); mu is the hidden layer's step. 0 off."""
    o_umax = po.U_max
    d_uc = do.U_c
    leak = p[P.nn1_leak]
    if leak != 0.0:
        if p[P.nn1_e_modification] != 0.0:
            en = 0.0
            for j in range(m):
                ratio = diag[d_uc + j] / p[o_umax + j]
                en += ratio * ratio
            leak = leak * math.sqrt(en)
        leak = mu_hidden * leak
    return leak


@kernel(inline=True)
def nn1_update_hidden(p, s, mu_hidden, leak, so, m):
    """Backpropagation to the hidden weights (29)-(30), W_y before its update: dz_j =
    (sum_k dy_k W_y[k, j]) (1 - Y_j^2) x nn1_hidden_factor, W_z[j, i] += mu dz_j Z_i
    (less the leak). With per-joint groups a hidden unit answers to its own joint."""
    n = 2 * m
    nz = 2 * n + 1
    nh = 4 * n + 1
    o_wz, o_wy, o_z, o_y, o_dy = so.W_z, so.W_y, so.Z, so.Y, so.dy
    grouped = p[P.nn1_per_joint] != 0.0
    hidden_factor = p[P.nn1_hidden_factor]
    for jh in range(4 * n):
        back = 0.0
        if grouped:
            k = jh // HIDDEN_PER_JOINT
            back = s[o_dy + k] * s[o_wy + k * nh + jh]
        else:
            for k in range(m):
                back += s[o_dy + k] * s[o_wy + k * nh + jh]
        yj = s[o_y + jh]
        dz = back * (1.0 - yj * yj) * hidden_factor
        if leak != 0.0:
            for i in range(nz):
                w = s[o_wz + jh * nz + i]
                s[o_wz + jh * nz + i] = w + mu_hidden * dz * s[o_z + i] - leak * w
        else:
            for i in range(nz):
                s[o_wz + jh * nz + i] += mu_hidden * dz * s[o_z + i]


@kernel(inline=True)
def nn1_update_output(p, s, mu_out, leak, so, m):
    """The output weights (25): W_y[j, i] += mu dy_j Y_i (less the leak). With per-joint
    groups output j updates its own units and the bias unit (the others' stay 0), its
    normalised step over 1 + |its own input|^2."""
    n = 2 * m
    nh = 4 * n + 1
    o_wy, o_y, o_dy = so.W_y, so.Y, so.dy
    grouped = p[P.nn1_per_joint] != 0.0
    for j in range(m):
        if grouped:
            mu_j = mu_out
            if p[P.nn1_normalised] != 0.0:
                yj2 = s[o_y + 4 * n] * s[o_y + 4 * n]
                for i in range(j * HIDDEN_PER_JOINT, (j + 1) * HIDDEN_PER_JOINT):
                    yj2 += s[o_y + i] * s[o_y + i]
                mu_j = p[P.mu] / (1.0 + yj2)
            for i in range(j * HIDDEN_PER_JOINT, (j + 1) * HIDDEN_PER_JOINT):
                w = s[o_wy + j * nh + i]
                s[o_wy + j * nh + i] = w + mu_j * s[o_dy + j] * s[o_y + i] - leak * w
            w = s[o_wy + j * nh + 4 * n]
            s[o_wy + j * nh + 4 * n] = w + mu_j * s[o_dy + j] * s[o_y + 4 * n] - leak * w
        elif leak != 0.0:
            for i in range(nh):
                w = s[o_wy + j * nh + i]
                s[o_wy + j * nh + i] = w + mu_out * s[o_dy + j] * s[o_y + i] - leak * w
        else:
            for i in range(nh):
                s[o_wy + j * nh + i] += mu_out * s[o_dy + j] * s[o_y + i]


@kernel(inline=True)
def nn1_weight_projection(p, s, so, m):
    """Stabiliser (nn1_weight_max): every NN1 weight projected onto [-w, w]."""
    o_wz, o_g = so.W_z, so.G
    wmax = p[P.nn1_weight_max]
    for i in range(o_wz, o_g):  # W_z and W_y are contiguous, before G
        w = s[i]
        s[i] = -wmax if w < -wmax else (wmax if w > wmax else w)


@kernel(inline=True)
def nn1_learning(p, s, diag, so, po, do, m):
    """NN1's update (25), (29)-(30) with its stabilisers, each a stage: the dead zone on
    the error signal, the sliding-rate bound, the normalised (NLMS) step mu / (1 +
    |x|^2) with x each layer's input (Z for the hidden layer, Y for the output layer),
    the leak, the weight projection."""
    if p[P.nn1_dead_zone] != 0.0:
        nn1_dead_zone(p, s, diag, so, po, do, m)
    zz, yy = nn1_input_norms(p, s, so, m)
    mu = p[P.mu]
    if p[P.nn1_rate_gain] != 0.0 and mu > 0.0:
        nn1_sliding_rate_step(p, s, zz, yy, so, po, m)
    mu_hidden = mu
    mu_out = mu
    if p[P.nn1_normalised] != 0.0:
        mu_hidden = mu / (1.0 + zz)
        mu_out = mu / (1.0 + yy)
    leak = nn1_leak_rate(p, diag, mu_hidden, po, do, m)
    nn1_update_hidden(p, s, mu_hidden, leak, so, m)
    nn1_update_output(p, s, mu_out, leak, so, m)
    if p[P.nn1_weight_max] > 0.0:
        nn1_weight_projection(p, s, so, m)


@kernel(inline=True)
def adaptation_stopped(p, s, so, m):
    """The paper's "should be stopped": every position error below adapt_stop_error
    (0: never)."""
    o_e = so.E
    small = p[P.adapt_stop_error] > 0.0
    if small:
        for i in range(m):
            if abs(s[o_e + i]) >= p[P.adapt_stop_error]:
                small = False
    return small


@kernel(inline=True)
def nn2_adapt_G(p, s, diag, so, po, do, m):
    """dG[j, i] = -g3 S_j E_i - g4 (1 - h(S_j)^2) E_i sum_k U_c,k K[k, j] (41), the g4
    term inside the boundary layer only (42); x nn2_step_scale, masked, clamped. Reads
    K before its update."""
    n = 2 * m
    o_g, o_k, o_hprev, o_e = so.G, so.K, so.h_prev, so.E
    o_gmin, o_gmax, o_gmask = po.G_min, po.G_max, po.G_adapts
    d_S, d_uc = do.S, do.U_c
    Sb = p[P.boundary_layer]
    scale = p[P.nn2_step_scale]
    g3 = p[P.gammas + 2]
    g4 = p[P.gammas + 3]
    layer = p[P.boundary_layer_rule] != 0.0
    for j in range(m):
        Sj = diag[d_S + j]
        inside = (not layer) or (-Sb < Sj and Sj < Sb)
        hj = s[o_hprev + j]  # h(S_j) of this sample
        back = 0.0
        for k in range(m):
            back += diag[d_uc + k] * s[o_k + k * m + j]
        for i in range(n):
            ji = j * n + i
            if p[o_gmask + ji] == 0.0:
                continue
            Ei = s[o_e + i]
            dG = -g3 * Sj * Ei
            if inside:
                dG -= g4 * (1.0 - hj * hj) * Ei * back
            v = s[o_g + ji] + scale * dG
            lo = p[o_gmin + ji]
            hi = p[o_gmax + ji]
            s[o_g + ji] = lo if v < lo else (hi if v > hi else v)


@kernel(inline=True)
def nn2_adapt_K(p, s, diag, so, po, do, m):
    """dK[j, i] = g1 S_j Int h(S_i) dt - g2 U_c,j h(S_i) (37), the g2 term inside the
    boundary layer only (38); x nn2_step_scale, masked, clamped."""
    o_k, o_int, o_hprev = so.K, so.int_h, so.h_prev
    o_kmin, o_kmax, o_kmask = po.K_min, po.K_max, po.K_adapts
    d_S, d_uc = do.S, do.U_c
    Sb = p[P.boundary_layer]
    scale = p[P.nn2_step_scale]
    g1 = p[P.gammas + 0]
    g2 = p[P.gammas + 1]
    layer = p[P.boundary_layer_rule] != 0.0
    for j in range(m):
        Sj = diag[d_S + j]
        inside = (not layer) or (-Sb < Sj and Sj < Sb)
        for i in range(m):
            ji = j * m + i
            if p[o_kmask + ji] == 0.0:
                continue
            dK = g1 * Sj * s[o_int + i]
            if inside:
                dK -= g2 * diag[d_uc + j] * s[o_hprev + i]
            v = s[o_k + ji] + scale * dK
            lo = p[o_kmin + ji]
            hi = p[o_kmax + ji]
            s[o_k + ji] = lo if v < lo else (hi if v > hi else v)


@kernel
def nsmc_core(p, s, q, dq, qd, dqd, tau, diag, m):
    """One sample of NSMC: steps 2-6 of the algorithm (Sec. 4.1), stage by stage. U_c
    (step 3) comes before NN1's output (step 2) because NN1's error signal (27) is U_c.
"""
    so = nsmc_s_offsets(m)
    po = nsmc_p_offsets(m)
    do = nsmc_diag_offsets(m)
    use_nn1 = p[P.use_nn1] != 0.0
    sliding_rate = p[P.nn1_rate_gain] != 0.0
    state_error(s, q, dq, qd, dqd, so, m)                 # (5)
    sliding_surface(s, diag, so, do, m)                   # (6)
    if sliding_rate:
        rate_estimator_observe(p, s, dq, so, m)           # stabiliser
    if p[P.gain_backoff] != 0.0:
        sample_rate_guard(p, s, diag, so, po, do, m)      # stabiliser
    sigmoid_integral(p, s, diag, so, do, m)               # (18), Int h dt of (37)
    corrective_control(s, diag, so, do, m)                # step 3: (17)
    if use_nn1:                                           # step 2: (22)-(23), (26)-(28)
        nn1_input_vector(p, s, q, dq, qd, dqd, so, po, m)
        nn1_hidden_layer(p, s, so, m)
        nn1_output_layer(p, s, diag, so, po, do, m)
    else:
        nn1_off(s, diag, so, do, m)
    control_law(s, tau, diag, do, m)                      # step 4: (14)
    if sliding_rate:
        rate_estimator_record_torque(s, tau, so, m)       # stabiliser
    if use_nn1 and p[P.learn_nn1] != 0.0:
        nn1_learning(p, s, diag, so, po, do, m)           # step 5: (25), (29)-(30)
    if p[P.adapt_nn2] != 0.0 and not adaptation_stopped(p, s, so, m):
        nn2_adapt_G(p, s, diag, so, po, do, m)            # step 6: (41)/(42), then
        nn2_adapt_K(p, s, diag, so, po, do, m)            # (37)/(38)


#: nsmc_core inlined into its caller (numba IR), for the two-joint bodies of the analytic
#: arm's loop and of the step called from Python: as a call, LLVM left it out of line
#: and the loop paid a call with eight array descriptors per sample
#: (``benchmarks/bench.py --compare-with``, quick, 7 quiet pairs: the closed loop 0.962x,
#: the batch 1.046x runs/s of the called form). The general bodies call it: inlining it
#: into every entry cost a cold ``make test`` 45 s of compiling.
nsmc_core_inlined = kernel(inline=True)(nsmc_core.py_func)


@kernel
def nsmc_fast_step(p, s, q, dq, qd, dqd, tau, diag):
    m = int(p[P.n_joints])
    if len(q) != m or len(dq) != m or len(qd) != m or len(dqd) != m:
        raise ValueError("an input's length is not n_joints")  # Controller.step names it
    # A literal m = 2 (the paper's arm) gives LLVM constant trip counts and offsets to
    # unroll with; the floating-point operations and their order are the same.
    if m == 2:
        nsmc_core_inlined(p, s, q, dq, qd, dqd, tau, diag, 2)
    else:
        nsmc_core(p, s, q, dq, qd, dqd, tau, diag, m)


@kernel
def nsmc_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    """The uniform-signature entry of the compiled loops (t, q_d'' and the model unused):
    the body of nsmc_fast_step rather than a call of it, as each call level passes every
    array argument's full descriptor (measured: 13.5 -> 12.4 ms for a 20 s closed loop,
    ~0.1 us per sample)."""
    m = int(p[P.n_joints])
    if m == 2:
        nsmc_core(p, s, q, dq, qd, dqd, tau, diag, 2)
    else:
        nsmc_core(p, s, q, dq, qd, dqd, tau, diag, m)


@kernel
def nsmc_step_two_joints(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    """nsmc_step for the analytic arm's loop, whose plant always has two joints (the
    simulator checks the controller's n_joints against it): only the literal m = 2 body
    is compiled, not also the general one nsmc_step carries for other arms, inlined."""
    nsmc_core_inlined(p, s, q, dq, qd, dqd, tau, diag, 2)
