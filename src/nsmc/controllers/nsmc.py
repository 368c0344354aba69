"""Neuro sliding mode control (Ertugrul & Kaynak, Mechatronics 10 (2000) 239-263).

U = U_eq_hat + U_c  (14): NN1 estimates the equivalent control, NN2 computes the
corrective control U_c = K h(G E) (17) with the SMC gains as its weights.

NN1 (22)-(30): inputs Z = [X_d; X] / Z_max (2n = 4m), 4n hidden neurons, m outputs
scaled by U_max, activation h(x) = 2/(1+e^-x) - 1. Trained online by backpropagation
with the corrective control as the output error (feedback-error learning, (27)).

NN2 (31)-(42): gradient descent on J = (S'S + U_c'U_c)/2 for K (37)/(38) and G
(41)/(42); the U_c-minimising terms act only inside the boundary layer |S_j| < S_b;
G and K are clamped to their limits; entries whose limits coincide stay fixed.

The paper leaves some points open. Each is a named hyperparameter here; ``paper()``
sets the faithful reading, ``recommended()`` the documented recommended preset
(docs/reproduction.md gives the measured evidence for both):

``nn2_increments``
    ``"per_sample"`` (faithful: (37), (41) are the increments applied every sample) or
    ``"rate"`` (they are rates, multiplied by Ts).
``integral``, ``integral_leak``, ``integral_reset``
    How Int h(S_i) dt in (37) is discretised (``"rectangle"``: I += Ts h(S_k);
    ``"trapezoid"``), an optional leak (1/s) and an optional reset whenever S_i enters
    the boundary layer. Faithful: rectangle, no leak, no reset.
``nn1_derivative``
    ``"printed"`` uses (28) with its 1/2 and (30) without it, as printed; ``"exact"``
    puts the 1/2 of h' in (30) too (the true gradient of (24)).
``nn1_bias``
    NN1 bias inputs (the paper prints none; faithful: False).
``boundary_layer``
    S_b of (38), (42) (not published).
``input_max``
    The maxima that normalise Z (not published): one value per component of
    [X_d; X] or a pair (position max rad, velocity max rad/s) used for every joint.
``adapt_stop_error``
    G and K stop adapting while every joint's position error is below this (rad);
    0 never stops. The paper says adaptation "should be stopped" but gives no level.

NN1 stabilisers, beside the printed backpropagation (all off in ``paper()``; the
measured study is ``nsmc study --stabilisers``, docs/any_manipulator.md):

``nn1_step``
    ``"plain"`` (faithful: step mu) or ``"normalised"`` (each layer's step is
    mu / (1 + |x|^2) with x that layer's input, Z for the hidden layer and the hidden
    outputs Y for the output layer: the normalised-gradient (NLMS) step, so the
    learning loop's gain does not grow as the hidden units open up).
    ``"sliding_rate"``: each output's error signal is scaled so that one update moves
    U_eq_hat,j by at most lam_j Ts U_c,j, with lam_j = ``nn1_rate_gain`` x the sliding
    loop's rate h'(0) G_v,jj K_jj b_j and lam_j Ts <= ``nn1_rate_cap`` (0.05: with noisy
    encoders a cap of 0.15 lets the learning loop run away, 0.1 and 0.05 do not;
    docs/any_manipulator.md). NN1's learning is a loop around the sliding loop;
    linearised, the two ring unless the learning gain stays below the sliding rate,
    which depends on the joint's inertia. b_j, about
    (M^-1)_jj, is estimated online without a model: the change of the acceleration
    measured over one sample, (q'_k - q'_k-1) / Ts, against the change of the torque
    commanded the sample before, by least squares over the whole run, regularised
    towards 0 (a joint learns once its own data show its inertia). It assumes the
    commanded torque is applied (no saturation) and a q' clean enough to difference.
``nn1_leak``, ``nn1_leak_rule``
    A leak on every NN1 weight, W += ... - mu sigma W (``"sigma"``-modification) or
    - mu sigma |U_c / U_max| W (``"e"``-modification, leak only while there is an
    error signal); 0 off. With the normalised step, mu in the leak is the hidden
    layer's step, mu / (1 + |Z|^2), for both layers.
``nn1_dead_zone``
    No learning from output j while |U_c,j| < nn1_dead_zone x U_max,j (a dead zone on
    the error signal); 0 off.
``nn1_weight_max``
    Every NN1 weight is projected onto [-w, w] after each update; inf off.
``nn1_hidden``
    ``"shared"`` (faithful: every output reads all 4n hidden units (23)) or
    ``"per_joint"``: the hidden units are split into m groups of 8, and output j reads
    only group j (and the bias unit), so a hidden unit learns from one joint's error
    signal. Every group still sees the whole Z. On a shared layer a heavy joint's
    learning moves the hidden units a light joint's output reads; its error signal is
    then the light joint's disturbance (UR5's wrist 3, docs/any_manipulator.md). A
    learned state with weights outside the groups (trained on a shared layer) does not
    load into per-joint groups (:meth:`NSMC.set_state` raises a ConfigError).
``nn1_inputs``
    ``"desired_and_state"`` (faithful: Z = [X_d; X] (22)) or ``"desired"`` (the X
    inputs held at zero, as in Kawato's feedback-error learning: NN1 is then a learned
    feedforward U_eq_hat(X_d) and cannot learn a state feedback of its own).

A sample-rate guard, beside the printed method (off in ``paper()``, on in ``recommended()``;
docs/any_manipulator.md, "Arms the rule was not designed on"):

``gain_backoff``, ``gain_backoff_floor``, ``gain_backoff_level``
    0 off. Otherwise a factor in (0, 1): whenever S_j jumps from beyond
    +-gain_backoff_level to beyond the opposite level in one sample (the signature of a
    sampled loop gain h'(0) G_v K_jj Ts / M_jj above 2, which K sized from tau_max
    reaches on a light distal joint), K_jj and NN1's output weights of joint j are
    multiplied by it, K_jj no lower than gain_backoff_floor x K_max,jj. The level (2:
    h(S) at 0.76 of its range) stands above the boundary layer so that sensor noise
    does not trip it. It acts with NN2 off too (the fixed-gain twin keeps it), before
    this sample's U_c.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..compiled import kernel
from ..errors import ConfigError
from .base import Capabilities, Controller, as_matrix
from .layout import StateLayout
from .paper_values import (
    PAPER_G_INIT,
    PAPER_G_MAX,
    PAPER_G_MIN,
    PAPER_GAMMAS,
    PAPER_K_INIT,
    PAPER_K_MAX,
    PAPER_K_MIN,
    PAPER_MU,
    PAPER_TS,
)
from .registry import register_controller, register_preset
from .switching import shifted_sigmoid

NN2_INCREMENTS = ("per_sample", "rate")
INTEGRALS = ("rectangle", "trapezoid")
NN1_DERIVATIVES = ("printed", "exact")
NN1_STEPS = ("plain", "normalised", "sliding_rate")
NN1_LEAK_RULES = ("sigma", "e")
NN1_INPUTS = ("desired_and_state", "desired")
NN1_HIDDEN = ("shared", "per_joint")


# --------------------------------------------------------------------------------------
# The compiled step (22)-(42): p holds the hyperparameters, s the learned state + scratch
# --------------------------------------------------------------------------------------
# scalar slots of p
NP_M = 0
NP_MU = 1
NP_G1, NP_G2, NP_G3, NP_G4 = 2, 3, 4, 5
NP_SB = 6
NP_NN2_SCALE = 7  # 1 (per-sample increments) or Ts (rates)
NP_HIDDEN_FACTOR = 8  # 1 as printed in (30), 0.5 exact derivative
NP_BIAS = 9  # 1: NN1 has bias inputs
NP_INT_MODE = 10  # 0 rectangle, 1 trapezoid
NP_INT_LEAK = 11  # 1/s
NP_INT_RESET = 12  # 1: reset Int h(S_i) when S_i enters the boundary layer
NP_STOP_ERR = 13  # rad; 0 never stop
NP_TS = 14
NP_LEARN_NN1 = 15
NP_USE_NN1 = 16
NP_ADAPT_NN2 = 17
NP_BL_RULE = 18  # 1: (38),(42) boundary layer; 0: (37),(41) everywhere
NP_NN1_OUT_FACTOR = 19  # 0.5 as printed in (28)
# NN1 stabilisers (all off in the faithful form; module docstring, "nn1_*")
NP_NN1_NORMALISED = 20  # 1: step mu / (1 + |Z|^2)
NP_NN1_LEAK = 21  # sigma of the sigma- or e-modification; 0 off
NP_NN1_EMOD = 22  # 1: e-modification (leak x |U_c / U_max|); 0: sigma-modification
NP_NN1_DEAD_ZONE = 23  # no learning from output j while |U_c,j| < this x U_max,j
NP_NN1_WEIGHT_MAX = 24  # weights projected onto [-w, w]; 0 off
NP_NN1_DESIRED_ONLY = 25  # 1: NN1 sees X_d only (the X inputs held at 0)
# the sample-rate guard (module docstring, "gain_backoff"); 0 off
NP_GUARD = 26  # factor on K_jj and NN1's output weights of joint j at each layer crossing
NP_GUARD_FLOOR = 27  # K_jj >= this x K_max,jj under the guard
NP_GUARD_LEVEL = 28  # |S_j| a jump must exceed on both sides
# the sliding-rate step (nn1_step = "sliding_rate"): per joint, NN1's learning gain is
# kappa x the sliding loop's rate h'(0) G_v,jj K_jj b_j, b_j ~ (M^-1)_jj estimated online
NP_NN1_RATE = 29  # kappa; 0 off
NP_NN1_RATE_CAP = 30  # the learning gain per sample is at most this
# nn1_hidden = "per_joint": output j reads only its own HIDDEN_PER_JOINT hidden units
NP_NN1_PER_JOINT = 31  # 1: per-joint hidden groups; 0 shared (as printed)
NP_HEADER = 40  # slots 32-39 spare, zero
#: hidden units per joint: NN1 has 4n = 8m hidden units (22), split evenly by joint. Fixed
#: by the printed layer size, not a tunable: the groups must tile the layer exactly.
HIDDEN_PER_JOINT = 8
assert HIDDEN_PER_JOINT == 4 * 2  # 4n / m with n = 2m


def _off_group(m: int) -> np.ndarray:
    """(m, 8m) mask of the output weights joint j does not own under per-joint groups."""
    owner = np.arange(HIDDEN_PER_JOINT * m) // HIDDEN_PER_JOINT
    return owner[None, :] != np.arange(m)[:, None]


@kernel(inline=True)
def nsmc_p_offsets(m):
    """Offsets in p: U_max, Z_max, G_min, G_max, K_min, K_max, G_mask, K_mask, end."""
    n = 2 * m
    o_umax = NP_HEADER
    o_zmax = o_umax + m
    o_gmin = o_zmax + 2 * n
    o_gmax = o_gmin + m * n
    o_kmin = o_gmax + m * n
    o_kmax = o_kmin + m * m
    o_gmask = o_kmax + m * m
    o_kmask = o_gmask + m * n
    end = o_kmask + m * m
    return o_umax, o_zmax, o_gmin, o_gmax, o_kmin, o_kmax, o_gmask, o_kmask, end


#: the learned state (first N_LEARNED blocks) and scratch of ``s``, in storage order:
#: the one declaration of NSMC's state layout (shapes by :func:`nsmc_state_shapes`)
STATE_BLOCKS = ("W_z", "W_y", "G", "K", "int_h", "h_prev", "S_prev", "count",
                "rate_est", "Z", "Y", "dy", "E")
N_LEARNED = 9
#: the estimator's columns per joint: the previous sample's measured q', acceleration
#: (q'_k - q'_k-1) / Ts, the two previous torques, the sums of d_acc d_tau and d_tau^2,
#: and the samples it has seen (its own count: a warm start from a state trained
#: without it, whose sample count is already large, must not feed it a jump from 0)
RATE_EST_COLS = 7
#: its regulariser: the sums start as if 100 samples of d_tau = 1e-3 K_max,jj had shown
#: b_j = 0, so a joint's learning gain stays ~0 until its own data outweigh that
RATE_EST_PRIOR = 1e-4
#: blocks that are vectors (stored with one column in nsmc_state_shapes)
VECTOR_BLOCKS = ("int_h", "h_prev", "S_prev", "count", "Z", "Y", "dy", "E")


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
    return (o_wz, o_wy, o_g, o_k, o_int, o_hprev, o_sprev, o_count, o_rate, o_z, o_y, o_dy,
            o_e, end)


@kernel
def nsmc_fast_step(p, s, q, dq, qd, dqd, tau, diag):
    m = int(p[NP_M])
    if len(q) != m or len(dq) != m or len(qd) != m or len(dqd) != m:
        raise ValueError("an input's length is not n_joints")  # Controller.step names it
    # A literal m = 2 (the paper's arm) gives LLVM constant trip counts and offsets to
    # unroll with; the floating-point operations and their order are the same.
    if m == 2:
        nsmc_core(p, s, q, dq, qd, dqd, tau, diag, 2)
    else:
        nsmc_core(p, s, q, dq, qd, dqd, tau, diag, m)


@kernel
def nsmc_core(p, s, q, dq, qd, dqd, tau, diag, m):
    n = 2 * m
    nz = 2 * n + 1
    nh = 4 * n + 1
    o_umax, o_zmax, o_gmin, o_gmax, o_kmin, o_kmax, o_gmask, o_kmask, _ = nsmc_p_offsets(m)
    (o_wz, o_wy, o_g, o_k, o_int, o_hprev, o_sprev, o_count, o_rate,
     o_z, o_y, o_dy, o_e, _) = nsmc_s_offsets(m)
    Ts = p[NP_TS]
    Sb = p[NP_SB]
    d_S = 0
    d_ueq = m
    d_uc = 2 * m
    d_g = 3 * m
    d_k = 3 * m + m * n

    # ---- state error E = X_d - X (5), sliding variables S = G E, U_c = K h(S) (17)
    for i in range(m):
        s[o_e + i] = qd[i] - q[i]
        s[o_e + m + i] = dqd[i] - dq[i]
    for j in range(m):
        S = 0.0
        for i in range(n):
            S += s[o_g + j * n + i] * s[o_e + i]
        diag[d_S + j] = S
    # ---- the sliding-rate step's estimator: the acceleration over the last sample is
    # the response to the torque of the sample before, so the change of one over the
    # change of the other is b_j ~ (M^-1)_jj (least squares over the whole run)
    if p[NP_NN1_RATE] != 0.0:
        for j in range(m):
            r = o_rate + j * RATE_EST_COLS
            acc = (dq[j] - s[r]) / Ts
            if s[r + 6] >= 3.0:  # an acceleration and two torques of its own before
                da = acc - s[r + 1]
                dt = s[r + 2] - s[r + 3]
                s[r + 4] += da * dt
                s[r + 5] += dt * dt
            s[r] = dq[j]
            s[r + 1] = acc
            s[r + 6] += 1.0
    # ---- sample-rate guard: S_j crossed the whole boundary layer in one sample, the
    # signature of a sampled loop gain above 2; joint j's K and NN1 output weights shrink
    if p[NP_GUARD] != 0.0:
        for i in range(m):
            Sp = s[o_sprev + i]
            Si = diag[d_S + i]
            L = p[NP_GUARD_LEVEL]
            if Si * Sp < 0.0 and abs(Sp) >= L and abs(Si) >= L:
                idx = i * m + i
                v = p[NP_GUARD] * s[o_k + idx]
                lo = p[NP_GUARD_FLOOR] * p[o_kmax + idx]
                s[o_k + idx] = lo if v < lo else v
                for ih in range(nh):
                    s[o_wy + i * nh + ih] *= p[NP_GUARD]
    # ---- NN2: integral of h(S_i) (discretisation, leak and reset are named options);
    # h(S_i) is computed once here and kept in the h_prev slot for U_c and adaptation
    for i in range(m):
        hS = shifted_sigmoid(diag[d_S + i])
        if p[NP_INT_RESET] != 0.0 and abs(s[o_sprev + i]) >= Sb and abs(diag[d_S + i]) < Sb:
            s[o_int + i] = 0.0
        if p[NP_INT_LEAK] != 0.0:
            s[o_int + i] *= 1.0 - p[NP_INT_LEAK] * Ts
        if p[NP_INT_MODE] == 1.0 and s[o_count] > 0.0:
            s[o_int + i] += 0.5 * Ts * (hS + s[o_hprev + i])
        else:
            s[o_int + i] += Ts * hS
        s[o_hprev + i] = hS
        s[o_sprev + i] = diag[d_S + i]
    s[o_count] += 1.0
    for j in range(m):
        uc = 0.0
        for i in range(m):
            uc += s[o_k + j * m + i] * s[o_hprev + i]
        diag[d_uc + j] = uc
    # diagnostics: the gains that produced this sample's output (before adaptation)
    for i in range(m * n):
        diag[d_g + i] = s[o_g + i]
    for i in range(m * m):
        diag[d_k + i] = s[o_k + i]

    # ---- NN1 forward (22)-(23); Z = [X_d; X] / Z_max (plus a bias input if enabled)
    use_nn1 = p[NP_USE_NN1] != 0.0
    if use_nn1:
        for i in range(m):
            s[o_z + i] = qd[i] / p[o_zmax + i]
            s[o_z + m + i] = dqd[i] / p[o_zmax + m + i]
            if p[NP_NN1_DESIRED_ONLY] != 0.0:
                s[o_z + n + i] = 0.0
                s[o_z + n + m + i] = 0.0
            else:
                s[o_z + n + i] = q[i] / p[o_zmax + n + i]
                s[o_z + n + m + i] = dq[i] / p[o_zmax + n + m + i]
        s[o_z + 2 * n] = p[NP_BIAS]
        for j in range(4 * n):
            a = 0.0
            for i in range(nz):
                a += s[o_wz + j * nz + i] * s[o_z + i]
            s[o_y + j] = shifted_sigmoid(a)
        s[o_y + 4 * n] = p[NP_BIAS]
    grouped = p[NP_NN1_PER_JOINT] != 0.0
    for j in range(m):
        if use_nn1:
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
            # dy_j = (U_c,j / U_max,j) g'(Unet_j),  g' = (1 - g^2)/2   (27)-(28)
            s[o_dy + j] = diag[d_uc + j] / p[o_umax + j] * p[NP_NN1_OUT_FACTOR] * (1.0 - g * g)
        else:
            diag[d_ueq + j] = 0.0
            s[o_dy + j] = 0.0
    for j in range(m):
        tau[j] = diag[d_ueq + j] + diag[d_uc + j]  # (14)
    if p[NP_NN1_RATE] != 0.0:
        for j in range(m):
            r = o_rate + j * RATE_EST_COLS
            s[r + 3] = s[r + 2]
            s[r + 2] = tau[j]

    # ---- NN1 update (25), (29)-(30): hidden deltas use W_y before its update
    if use_nn1 and p[NP_LEARN_NN1] != 0.0:
        mu = p[NP_MU]
        hf = p[NP_HIDDEN_FACTOR]
        if p[NP_NN1_DEAD_ZONE] != 0.0:
            for j in range(m):
                if abs(diag[d_uc + j]) < p[NP_NN1_DEAD_ZONE] * p[o_umax + j]:
                    s[o_dy + j] = 0.0
        zz = 0.0  # |Z|^2 and |Y|^2, for the normalised and the sliding-rate steps
        yy = 0.0
        if p[NP_NN1_NORMALISED] != 0.0 or p[NP_NN1_RATE] != 0.0:
            for i in range(nz):
                zz += s[o_z + i] * s[o_z + i]
            if not grouped:  # the groups use their own |Y_j|^2 instead
                for i in range(nh):
                    yy += s[o_y + i] * s[o_y + i]
        if p[NP_NN1_RATE] != 0.0 and mu > 0.0:
            # per joint, scale the error signal so that the update moves U_eq_hat,k by
            # at most lam_k Ts U_c,k (first order, g' <= 1/2): lam_k = kappa x the
            # estimated sliding rate, lam_k Ts capped; q2 is the squared norm of the
            # update direction of output k (docs/any_manipulator.md)
            for k in range(m):
                r = o_rate + k * RATE_EST_COLS
                kk = p[o_kmax + k * m + k]
                reg = RATE_EST_PRIOR * kk * kk
                b = s[r + 4] / (s[r + 5] + reg)
                if b < 0.0:
                    b = 0.0
                gain = p[NP_NN1_RATE] * 0.5 * s[o_g + k * n + m + k] * s[o_k + k * m + k] \
                    * b * Ts
                if gain > p[NP_NN1_RATE_CAP]:
                    gain = p[NP_NN1_RATE_CAP]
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
                q2 = yk + 0.5 * hf * zz * w2
                if q2 < 1e-12:  # no update direction (no bias, hidden outputs ~0)
                    q2 = 1e-12
                s[o_dy + k] *= gain / (mu * 0.25 * q2)
        mu_out = mu
        if p[NP_NN1_NORMALISED] != 0.0:  # each layer's step over 1 + |its input|^2
            mu = mu / (1.0 + zz)
            mu_out = mu_out / (1.0 + yy)
        leak = p[NP_NN1_LEAK]
        if leak != 0.0:
            if p[NP_NN1_EMOD] != 0.0:
                en = 0.0
                for j in range(m):
                    r = diag[d_uc + j] / p[o_umax + j]
                    en += r * r
                leak = leak * math.sqrt(en)
            leak = mu * leak
        for jh in range(4 * n):
            back = 0.0
            if grouped:  # a hidden unit answers to its own joint's output only
                k = jh // HIDDEN_PER_JOINT
                back = s[o_dy + k] * s[o_wy + k * nh + jh]
            else:
                for k in range(m):
                    back += s[o_dy + k] * s[o_wy + k * nh + jh]
            yj = s[o_y + jh]
            dz = back * (1.0 - yj * yj) * hf
            if leak != 0.0:
                for i in range(nz):
                    w = s[o_wz + jh * nz + i]
                    s[o_wz + jh * nz + i] = w + mu * dz * s[o_z + i] - leak * w
            else:
                for i in range(nz):
                    s[o_wz + jh * nz + i] += mu * dz * s[o_z + i]
        for j in range(m):
            if grouped:  # its own units and the bias unit; the others' weights stay 0
                mj = mu_out
                if p[NP_NN1_NORMALISED] != 0.0:  # over 1 + |its own input|^2
                    yj2 = s[o_y + 4 * n] * s[o_y + 4 * n]
                    for i in range(j * HIDDEN_PER_JOINT, (j + 1) * HIDDEN_PER_JOINT):
                        yj2 += s[o_y + i] * s[o_y + i]
                    mj = p[NP_MU] / (1.0 + yj2)
                for i in range(j * HIDDEN_PER_JOINT, (j + 1) * HIDDEN_PER_JOINT):
                    w = s[o_wy + j * nh + i]
                    s[o_wy + j * nh + i] = w + mj * s[o_dy + j] * s[o_y + i] - leak * w
                w = s[o_wy + j * nh + 4 * n]
                s[o_wy + j * nh + 4 * n] = w + mj * s[o_dy + j] * s[o_y + 4 * n] - leak * w
            elif leak != 0.0:
                for i in range(nh):
                    w = s[o_wy + j * nh + i]
                    s[o_wy + j * nh + i] = w + mu_out * s[o_dy + j] * s[o_y + i] - leak * w
            else:
                for i in range(nh):
                    s[o_wy + j * nh + i] += mu_out * s[o_dy + j] * s[o_y + i]
        wmax = p[NP_NN1_WEIGHT_MAX]
        if wmax > 0.0:
            for i in range(o_wz, o_g):  # W_z and W_y are contiguous, before G
                w = s[i]
                s[i] = -wmax if w < -wmax else (wmax if w > wmax else w)

    # ---- NN2 adaptation (37)/(38) for K and (41)/(42) for G, masked and clamped
    adapt = p[NP_ADAPT_NN2] != 0.0
    if adapt and p[NP_STOP_ERR] > 0.0:
        small = True
        for i in range(m):
            if abs(s[o_e + i]) >= p[NP_STOP_ERR]:
                small = False
        if small:
            adapt = False
    if adapt:
        sc = p[NP_NN2_SCALE]
        g1 = p[NP_G1]
        g2 = p[NP_G2]
        g3 = p[NP_G3]
        g4 = p[NP_G4]
        bl = p[NP_BL_RULE] != 0.0
        # G's update uses K before K's update; both use this sample's S and U_c
        for j in range(m):
            Sj = diag[d_S + j]
            inside = (not bl) or (-Sb < Sj and Sj < Sb)
            hj = s[o_hprev + j]  # h(S_j) of this sample
            back = 0.0
            for k in range(m):
                back += diag[d_uc + k] * s[o_k + k * m + j]
            for i in range(n):
                idx = j * n + i
                if p[o_gmask + idx] == 0.0:
                    continue
                Ei = s[o_e + i]
                dG = -g3 * Sj * Ei
                if inside:
                    dG -= g4 * (1.0 - hj * hj) * Ei * back
                v = s[o_g + idx] + sc * dG
                lo = p[o_gmin + idx]
                hi = p[o_gmax + idx]
                s[o_g + idx] = lo if v < lo else (hi if v > hi else v)
        for j in range(m):
            Sj = diag[d_S + j]
            inside = (not bl) or (-Sb < Sj and Sj < Sb)
            for i in range(m):
                idx = j * m + i
                if p[o_kmask + idx] == 0.0:
                    continue
                dK = g1 * Sj * s[o_int + i]
                if inside:
                    dK -= g2 * diag[d_uc + j] * s[o_hprev + i]
                v = s[o_k + idx] + sc * dK
                lo = p[o_kmin + idx]
                hi = p[o_kmax + idx]
                s[o_k + idx] = lo if v < lo else (hi if v > hi else v)


@kernel
def nsmc_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    """The uniform-signature entry of the compiled loops (t, q_d'' and the model unused):
    the body of nsmc_fast_step rather than a call of it, as each call level passes every
    array argument's full descriptor (measured: 13.5 -> 12.4 ms for a 20 s closed loop,
    ~0.1 us per sample)."""
    m = int(p[NP_M])
    if m == 2:
        nsmc_core(p, s, q, dq, qd, dqd, tau, diag, 2)
    else:
        nsmc_core(p, s, q, dq, qd, dqd, tau, diag, m)


# --------------------------------------------------------------------------------------
@register_controller("nsmc", kernel=nsmc_step, fast_step=nsmc_fast_step,
                     fast_step_checks=True, preset=False)
class NSMC(Controller):
    """Neuro sliding mode controller for m joints.

    Parameters
    ----------
    n_joints : int
        Number of joints m (n = 2m states).
    Ts : float
        Sample time, s (used by the h(S) integral and by ``nn2_increments="rate"``).
    mu : float
        NN1 learning rate (25), (29).
    gammas : 4 floats
        NN2 rates [g1, g2, g3, g4] of (37), (41).
    G_init, G_min, G_max : array (m, 2m)
        Sliding-surface slopes, initial value and limits; S = G E, E = X_d - X.
    K_init, K_min, K_max : array (m, m)
        Corrective gain, initial value and limits, N m.
    U_max : array (m,)
        NN1 output scale: maximum available torque per joint, N m (23).
    input_max : array (4m,) or pair
        Normalising maxima of Z = [q_d, q_d', q, q'] (rad, rad/s).
    boundary_layer : float
        S_b of (38), (42).
    nn2_increments, integral, integral_leak, integral_reset, nn1_derivative, nn1_bias,
    adapt_stop_error : see module docstring.
    boundary_layer_rule : bool
        True: (38), (42); False: (37), (41) everywhere (no boundary layer).
    use_nn1, learn_nn1, adapt_nn2 : bool
        Switch NN1's output, NN1's learning and NN2's adaptation on or off.
        ``use_nn1=False, adapt_nn2=False`` is the model-free fixed-gain SMC
        U = K h(G E).
    weight_init : float
        NN1 weights start uniform in [-weight_init, weight_init] from the seed.
    nn1_step, nn1_leak, nn1_leak_rule, nn1_dead_zone, nn1_weight_max, nn1_inputs,
    nn1_rate_gain, nn1_rate_cap, nn1_hidden : see module docstring (NN1 stabilisers; off
        by default).
    gain_backoff, gain_backoff_floor : see module docstring (the sample-rate guard; off
        by default).
    """

    name = "nsmc"
    # hyperparameters, stored as given by _store (array-likes are validated in _build)
    Ts: float
    mu: float
    gammas: Any
    G_init: Any
    G_min: Any
    G_max: Any
    K_init: Any
    K_min: Any
    K_max: Any
    U_max: Any
    input_max: Any
    boundary_layer: float
    nn2_increments: str
    integral: str
    integral_leak: float
    integral_reset: bool
    nn1_derivative: str
    nn1_bias: bool
    adapt_stop_error: float
    boundary_layer_rule: bool
    use_nn1: bool
    learn_nn1: bool
    adapt_nn2: bool
    weight_init: float
    nn1_step: str
    nn1_leak: float
    nn1_leak_rule: str
    nn1_dead_zone: float
    nn1_weight_max: float
    nn1_inputs: str
    gain_backoff: float
    gain_backoff_floor: float
    gain_backoff_level: float
    nn1_rate_gain: float
    nn1_rate_cap: float
    nn1_hidden: str

    def __init__(
        self, *, n_joints: int = 2, Ts: float = PAPER_TS, mu: float = PAPER_MU,
        gammas: Any = PAPER_GAMMAS, G_init: Any = PAPER_G_INIT, G_min: Any = PAPER_G_MIN,
        G_max: Any = PAPER_G_MAX, K_init: Any = PAPER_K_INIT, K_min: Any = PAPER_K_MIN,
        K_max: Any = PAPER_K_MAX, U_max: Any = (500.0, 200.0),
        input_max: Any = (np.pi, 5.0), boundary_layer: float = 0.5,
        nn2_increments: str = "per_sample", integral: str = "rectangle",
        integral_leak: float = 0.0, integral_reset: bool = False,
        nn1_derivative: str = "printed", nn1_bias: bool = False,
        adapt_stop_error: float = 1e-3, boundary_layer_rule: bool = True,
        use_nn1: bool = True, learn_nn1: bool = True, adapt_nn2: bool = True,
        weight_init: float = 0.01, nn1_step: str = "plain", nn1_leak: float = 0.0,
        nn1_leak_rule: str = "sigma", nn1_dead_zone: float = 0.0,
        nn1_weight_max: float = math.inf, nn1_inputs: str = "desired_and_state",
        gain_backoff: float = 0.0, gain_backoff_floor: float = 1e-3,
        gain_backoff_level: float = 2.0, nn1_rate_gain: float = 0.7,
        nn1_rate_cap: float = 0.05, nn1_hidden: str = "shared",
    ) -> None:
        self._store(
            n_joints=n_joints, Ts=Ts, mu=mu, gammas=gammas, G_init=G_init, G_min=G_min,
            G_max=G_max, K_init=K_init, K_min=K_min, K_max=K_max, U_max=U_max,
            input_max=input_max, boundary_layer=boundary_layer,
            nn2_increments=nn2_increments, integral=integral, integral_leak=integral_leak,
            integral_reset=integral_reset, nn1_derivative=nn1_derivative,
            nn1_bias=nn1_bias, adapt_stop_error=adapt_stop_error,
            boundary_layer_rule=boundary_layer_rule, use_nn1=use_nn1,
            learn_nn1=learn_nn1, adapt_nn2=adapt_nn2, weight_init=weight_init,
            nn1_step=nn1_step, nn1_leak=nn1_leak, nn1_leak_rule=nn1_leak_rule,
            nn1_dead_zone=nn1_dead_zone, nn1_weight_max=nn1_weight_max,
            nn1_inputs=nn1_inputs, gain_backoff=gain_backoff,
            gain_backoff_floor=gain_backoff_floor, gain_backoff_level=gain_backoff_level,
            nn1_rate_gain=nn1_rate_gain, nn1_rate_cap=nn1_rate_cap, nn1_hidden=nn1_hidden,
        )

    # --- presets ---------------------------------------------------------------------
    @classmethod
    def paper(cls, plant: Any = None, reference: Any = None, identification: Any = None,
              **overrides: Any) -> NSMC:
        """The faithful form with every published value (docs/equations.md).

        With a ``plant``, the published gains carry over as fractions of the published
        arm's torque limits (:func:`faithful_sizing`); on the paper arm that is the
        published values themselves. ``reference`` is accepted for a uniform signature
        (the faithful form's normalisation is the published-style (pi, 5)). With an
        ``identification`` K is held to the sampled loop gain of
        :func:`identified_gains` (a deviation beside the printed form).
        """
        if identification is not None:
            base = plant if plant is not None else _PaperArmLimits()
            kw = identified_gains(faithful_sizing(base, overrides), identification,
                                  overrides.get("Ts", PAPER_TS), scale_nn1=False)
        else:
            kw = faithful_sizing(plant, overrides) if plant is not None else {}
        kw.update(overrides)
        return cls(**kw)

    @classmethod
    def recommended(cls, plant: Any = None, reference: Any = None,
                    identification: Any = None, **overrides: Any) -> NSMC:
        """The recommended preset sized for ``plant`` and ``reference`` by
        :func:`recommended_sizing` (torque limits, the reference's maxima, the sample
        time; no model). Without a plant: the paper arm and the paper's reference.
        docs/reproduction.md and docs/any_manipulator.md give the evidence."""
        if plant is None:
            plant, reference = _paper_task(reference)
        kw = recommended_sizing(plant, reference, overrides, identification)
        kw.update(overrides)
        return cls(**kw)

    @classmethod
    def model_free(cls, plant: Any = None, reference: Any = None,
                   identification: Any = None, **overrides: Any) -> NSMC:
        """The exact model-free twin of ``recommended(plant, reference)``: the same G
        and K, both networks off (U = K h(G E), fixed gains). Without a plant, the
        twin of the paper-arm sizing (``recommended()``)."""
        if plant is None:
            plant, reference = _paper_task(reference)
        kw = recommended_sizing(plant, reference, overrides, identification)
        kw.update(overrides)
        kw.update(MODEL_FREE)
        return cls(**kw)

    @classmethod
    def for_joints(cls, n_joints: int, U_max: Any, *, K_fraction: float = 0.8,
                   **overrides: Any) -> NSMC:
        """Gains for an m-joint arm by the paper's 2-DOF rule.

        Each joint gets the base joint's slopes (lambda 20 in [1, 100], velocity
        coefficient 1 in [0.5, 5]); K is diagonal with K_ii = K_fraction * U_max,i
        (the paper's base joint has 400 / 500 = 0.8) in [0.04, 1] * U_max,i (the paper's
        20 / 500), off-diagonals in [-1, 1] N m starting at 0.
        """
        m = int(n_joints)
        U = np.broadcast_to(np.asarray(U_max, dtype=float), (m,)).copy()
        if not (np.all(np.isfinite(U)) and np.all(U > 0)):
            raise ConfigError("U_max", U.tolist(), "finite torque limits > 0 (N m) to size "
                              "K from; for a plant without limits give K_init, K_min, "
                              "K_max and U_max to NSMC(...) directly")
        kw: dict[str, Any] = dict(n_joints=m, U_max=U, **_gains_for(U, K_fraction))
        kw.update(overrides)
        return cls(**kw)

    # --- build -----------------------------------------------------------------------
    def _validated(self) -> dict[str, Any]:
        """Every hyperparameter checked (ConfigError naming ``nsmc.<name>``); the arrays
        and numbers as floats."""
        m = self.n_joints
        if not (isinstance(m, int | np.integer) and not isinstance(m, bool) and m >= 1):
            raise ConfigError("nsmc.n_joints", m, "an integer >= 1")
        m = int(m)
        n = 2 * m
        v: dict[str, Any] = {}
        for name, shp in (("G_init", (m, n)), ("G_min", (m, n)), ("G_max", (m, n)),
                          ("K_init", (m, m)), ("K_min", (m, m)), ("K_max", (m, m)),
                          ("U_max", (m,)), ("gammas", (4,))):
            v[name] = as_matrix(f"nsmc.{name}", getattr(self, name), shp)
        # input_max: a (position, velocity) pair for every joint, or all 2n = 4m maxima
        try:
            pos, vel = as_matrix("nsmc.input_max", self.input_max, (2,))
            v["input_max"] = np.concatenate([np.full(m, pos), np.full(m, vel)] * 2)
        except ConfigError:
            try:
                v["input_max"] = as_matrix("nsmc.input_max", self.input_max, (2 * n,))
            except ConfigError:
                raise ConfigError("nsmc.input_max", self.input_max,
                                  f"a pair (rad, rad/s) or {2 * n} finite numbers") from None
        if np.any(v["input_max"] <= 0):
            raise ConfigError("nsmc.input_max", self.input_max, "numbers > 0")
        if np.any(v["U_max"] <= 0):
            raise ConfigError("nsmc.U_max", self.U_max, "numbers > 0 (N m)")
        if np.any(v["gammas"] < 0):
            raise ConfigError("nsmc.gammas", self.gammas, "four numbers >= 0")
        for X in ("G", "K"):
            lo, hi, x0 = v[f"{X}_min"], v[f"{X}_max"], v[f"{X}_init"]
            if np.any(lo > hi):
                raise ConfigError(f"nsmc.{X}_min", lo.tolist(), f"<= {X}_max elementwise")
            if np.any(x0 < lo) or np.any(x0 > hi):
                raise ConfigError(f"nsmc.{X}_init", x0.tolist(),
                                  f"within [{X}_min, {X}_max] elementwise")
        Gv = v["G_init"][:, m:]
        if np.any(np.diag(Gv) <= 0) or np.any(np.diag(v["G_min"][:, m:]) <= 0):
            raise ConfigError("nsmc.G_min", v["G_min"].tolist(),
                              "velocity coefficients G[j, m+j] > 0 (S_j must contain e_j')")
        for name, allowed in (("nn2_increments", NN2_INCREMENTS), ("integral", INTEGRALS),
                              ("nn1_derivative", NN1_DERIVATIVES), ("nn1_step", NN1_STEPS),
                              ("nn1_leak_rule", NN1_LEAK_RULES), ("nn1_inputs", NN1_INPUTS),
                              ("nn1_hidden", NN1_HIDDEN)):
            x = getattr(self, name)
            if not (isinstance(x, str) and x in allowed):
                raise ConfigError(f"nsmc.{name}", x, f"one of {allowed}")
        for name in ("integral_reset", "nn1_bias", "boundary_layer_rule", "use_nn1",
                     "learn_nn1", "adapt_nn2"):
            x = getattr(self, name)
            if not isinstance(x, bool | np.bool_):
                raise ConfigError(f"nsmc.{name}", x, "true or false")
        for name in ("Ts", "boundary_layer"):
            v[name] = x = float(as_matrix(f"nsmc.{name}", getattr(self, name), ()))
            if not x > 0:
                raise ConfigError(f"nsmc.{name}", x, "a number > 0")
        for name in ("mu", "integral_leak", "adapt_stop_error", "weight_init", "nn1_leak"):
            v[name] = x = float(as_matrix(f"nsmc.{name}", getattr(self, name), ()))
            if not x >= 0:
                raise ConfigError(f"nsmc.{name}", x, "a number >= 0")
        x = self.nn1_dead_zone
        try:
            v["nn1_dead_zone"] = float(x)
        except (TypeError, ValueError):
            v["nn1_dead_zone"] = math.nan
        if isinstance(x, bool) or not 0.0 <= v["nn1_dead_zone"] < 1.0:
            raise ConfigError("nsmc.nn1_dead_zone", x, "a number in [0, 1) (fraction of U_max)")
        for key, ok, what in (
                ("gain_backoff", lambda x: x == 0.0 or 0.0 < x < 1.0,
                 "0 (off) or a factor in (0, 1)"),
                ("gain_backoff_floor", lambda x: 0.0 < x <= 1.0,
                 "a fraction of K_max in (0, 1]"),
                ("gain_backoff_level", lambda x: 0.0 < x < math.inf, "a level > 0 of S"),
                ("nn1_rate_gain", lambda x: 0.0 < x < math.inf,
                 "a factor > 0 on the estimated sliding rate"),
                ("nn1_rate_cap", lambda x: 0.0 < x <= 1.0,
                 "a learning gain per sample in (0, 1]")):
            x = getattr(self, key)
            try:
                v[key] = float(x)
            except (TypeError, ValueError):
                v[key] = math.nan
            if isinstance(x, bool) or not ok(v[key]):
                raise ConfigError(f"nsmc.{key}", x, what)
        if self.nn1_step == "sliding_rate" and np.any(np.diag(v["K_max"]) <= 0):
            raise ConfigError("nsmc.K_max", v["K_max"].tolist(), "a diagonal > 0 with "
                              "nn1_step = 'sliding_rate' (it scales the estimator's prior)")
        x = self.nn1_weight_max
        try:
            v["nn1_weight_max"] = float(x)
        except (TypeError, ValueError):
            v["nn1_weight_max"] = math.nan
        if isinstance(x, bool) or not v["nn1_weight_max"] > 0.0:
            raise ConfigError("nsmc.nn1_weight_max", x, "a number > 0 (inf: no projection)")
        return v

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        v = self._validated()
        m = int(self.n_joints)
        n = 2 * m
        o_umax, o_zmax, o_gmin, o_gmax, o_kmin, o_kmax, o_gmask, o_kmask, p_end = \
            nsmc_p_offsets(m)
        p = np.zeros(p_end)
        p[NP_M] = m
        p[NP_MU] = self.mu
        p[NP_G1:NP_G4 + 1] = v["gammas"]
        p[NP_SB] = self.boundary_layer
        p[NP_NN2_SCALE] = 1.0 if self.nn2_increments == "per_sample" else self.Ts
        p[NP_HIDDEN_FACTOR] = 1.0 if self.nn1_derivative == "printed" else 0.5
        p[NP_NN1_OUT_FACTOR] = 0.5
        p[NP_BIAS] = float(bool(self.nn1_bias))
        p[NP_INT_MODE] = INTEGRALS.index(self.integral)
        p[NP_INT_LEAK] = self.integral_leak
        p[NP_INT_RESET] = float(bool(self.integral_reset))
        p[NP_STOP_ERR] = self.adapt_stop_error
        p[NP_TS] = self.Ts
        p[NP_LEARN_NN1] = float(bool(self.learn_nn1))
        p[NP_USE_NN1] = float(bool(self.use_nn1))
        p[NP_ADAPT_NN2] = float(bool(self.adapt_nn2))
        p[NP_BL_RULE] = float(bool(self.boundary_layer_rule))
        p[NP_NN1_NORMALISED] = float(self.nn1_step == "normalised")
        p[NP_NN1_LEAK] = v["nn1_leak"]
        p[NP_NN1_EMOD] = float(self.nn1_leak_rule == "e")
        p[NP_NN1_DEAD_ZONE] = v["nn1_dead_zone"]
        w = v["nn1_weight_max"]
        p[NP_NN1_WEIGHT_MAX] = w if math.isfinite(w) else 0.0
        p[NP_NN1_DESIRED_ONLY] = float(self.nn1_inputs == "desired")
        p[NP_GUARD] = v["gain_backoff"]
        p[NP_GUARD_FLOOR] = v["gain_backoff_floor"] if v["gain_backoff"] else 0.0
        p[NP_GUARD_LEVEL] = v["gain_backoff_level"] if v["gain_backoff"] else 0.0
        rate = self.nn1_step == "sliding_rate"
        p[NP_NN1_RATE] = v["nn1_rate_gain"] if rate else 0.0
        p[NP_NN1_RATE_CAP] = v["nn1_rate_cap"] if rate else 0.0
        p[NP_NN1_PER_JOINT] = float(self.nn1_hidden == "per_joint")
        p[o_umax:o_umax + m] = v["U_max"]
        p[o_zmax:o_zmax + 2 * n] = v["input_max"]
        p[o_gmin:o_gmin + m * n] = v["G_min"].ravel()
        p[o_gmax:o_gmax + m * n] = v["G_max"].ravel()
        p[o_kmin:o_kmin + m * m] = v["K_min"].ravel()
        p[o_kmax:o_kmax + m * m] = v["K_max"].ravel()
        p[o_gmask:o_gmask + m * n] = (v["G_min"] != v["G_max"]).ravel()
        p[o_kmask:o_kmask + m * m] = (v["K_min"] != v["K_max"]).ravel()

        layout = self.state_layout()
        s = np.zeros(layout.size)
        rng = np.random.default_rng(seed)
        a = self.weight_init
        views = layout.views(s)
        # drawn in this order from the seed: W_z, then W_y
        views["W_z"][...] = rng.uniform(-a, a, views["W_z"].size).reshape(views["W_z"].shape)
        views["W_y"][...] = rng.uniform(-a, a, views["W_y"].size).reshape(views["W_y"].shape)
        if self.nn1_hidden == "per_joint":  # output j keeps its own units and the bias
            views["W_y"][:, :4 * n][_off_group(m)] = 0.0
        views["G"][...] = v["G_init"]
        views["K"][...] = v["K_init"]
        return p, s

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Load learned state blocks. With ``nn1_hidden = "per_joint"`` a W_y holding
        weights outside a joint's own hidden group (a state trained on the shared layer)
        is refused: those weights would be kept but never read or trained again, and the
        output would jump at the warm start."""
        m = int(self.n_joints)
        h = HIDDEN_PER_JOINT * m  # the hidden units; the bias unit is column h
        wy = state.get("W_y") if self.nn1_hidden == "per_joint" else None
        if wy is not None and np.shape(wy) == (m, h + 1) \
                and np.any(np.asarray(wy, float)[:, :h][_off_group(m)] != 0.0):
            raise ConfigError("state.W_y", "nonzero weights outside the joints' hidden "
                              "groups", "zero there under nn1_hidden = 'per_joint' (a "
                              "state trained with nn1_hidden = 'shared' does not load "
                              "into it)")
        super().set_state(state)

    def state_layout(self) -> StateLayout:
        """The blocks of ``state_`` (:data:`STATE_BLOCKS`, shapes :func:`nsmc_state_shapes`)."""
        shapes = nsmc_state_shapes(int(self.n_joints))
        return StateLayout([(name, (r,) if name in VECTOR_BLOCKS else (r, c))
                            for name, (r, c) in zip(STATE_BLOCKS, shapes, strict=True)],
                           n_learned=N_LEARNED)

    @property
    def capabilities(self) -> Capabilities:
        """A sliding variable always; an equivalent-control term only with NN1 on; it
        learns when NN1 learns or NN2 adapts. Never a model (C3)."""
        return Capabilities(needs_model=False, sliding_variable=True,
                            equivalent_control=bool(self.use_nn1),
                            learns=bool(self.use_nn1 and self.learn_nn1) or bool(self.adapt_nn2))


# --------------------------------------------------------------------------------------
# Sizing rules: from what a user knows (torque limits, the reference, the sample time)
# --------------------------------------------------------------------------------------
# The recommended preset's readings of the open points, the same on every arm. Each is a
# deviation from, or a choice beside, the faithful ``paper()`` form (docs/reproduction.md):
RECOMMENDED_READINGS: dict[str, Any] = {
    # (37), (41) read as rates (x Ts): per-sample increments drive K and G to their
    # lower limits within seconds and the error grows ~10x.
    "nn2_increments": "rate",
    # Bias inputs let NN1 represent offsets (friction, gravity) without saturating
    # hidden units.
    "nn1_bias": True,
    # A deviation from the published 0.04: with Z normalised by the reference's maxima,
    # mu = 0.04 leaves the paper arm's base-joint U_eq_hat at ~0.4 relative error after
    # 100 s; 0.2 reaches ~0.17.
    "mu": 0.2,
    # The sample-rate guard: K sized from tau_max alone overdrives a light distal joint
    # at the sample time (the UR10's wrist 3: a sampled loop gain ~80 at 2 ms, the wrist
    # spins). It never fires on the six standard arms (their any-arm figures are
    # unchanged), saves the UR10's wrist, and in nsmc suite changes only the 5 ms cells
    # (docs/any_manipulator.md, docs/suite.md).
    "gain_backoff": 0.5,
    # NN1's hidden layer split by joint (8 units each): on a shared layer the heavy
    # joints' learning moves the units a light joint's output reads (UR5's wrist 3 at
    # 0.67x its twin). With the scale below it is the first form that meets the any-arm
    # targets on the five arms #11 names (20 of 20; shared: 16); measured beside the
    # shared layer in docs/any_manipulator.md ("NN1's hidden layer").
    "nn1_hidden": "per_joint",
}
#: K_init = K_FRACTION x tau_max (the paper's base joint: 400 / 500 N m)
K_FRACTION = 0.8
#: NN1's output scale U_max = NN1_SCALE_FRACTION x tau_max. The scale must cover the
#: equivalent control with room to spare (on the Lewis vertical arm gravity needs ~0.5
#: tau_max: at a scale of 0.5 NN1's output sigmoid saturates and bursts) and stay small
#: enough that NN1 works in its sigmoid's linear range. With per-joint hidden groups,
#: 0.5 / 0.6 / 0.75 / 1 met 18 / 17 / 20 / 18 of the 20 targets on the five arms
#: (docs/any_manipulator.md).
NN1_SCALE_FRACTION = 0.75
#: floors of the normalising maxima, for a joint the reference holds still (rad, rad/s)
INPUT_MAX_FLOOR = (0.1, 0.1)
#: the published arm's torque limits, which the published gains are fractions of
PAPER_TAU_MAX = (500.0, 200.0)
#: the hyperparameters a sizing rule takes from the torque limits
TORQUE_SIZED = ("K_init", "K_min", "K_max", "U_max")

MODEL_FREE = {"use_nn1": False, "learn_nn1": False, "adapt_nn2": False}


def _gains_for(U: np.ndarray, K_fraction: float) -> dict[str, Any]:
    """The paper's 2-DOF rule for m joints with torque scale U (m,)."""
    m = U.size
    eye = np.eye(m)
    return dict(G_init=np.hstack([20.0 * eye, 1.0 * eye]),
                G_min=np.hstack([1.0 * eye, 0.5 * eye]),
                G_max=np.hstack([100.0 * eye, 5.0 * eye]),
                K_init=np.diag(K_fraction * U), K_min=np.diag(0.04 * U) - (1 - eye),
                K_max=np.diag(U) + (1 - eye))


def _torque_scale(plant: Any, given: dict[str, Any]) -> np.ndarray:
    """The plant's finite torque limits; infinite or missing limits are refused unless
    every torque-sized hyperparameter is given (then any placeholder will do)."""
    from .sizing import finite_limits, torque_limits

    tau = finite_limits(plant)
    if tau is None:
        if all(k in given for k in TORQUE_SIZED):
            return np.ones(int(plant.n_joints))
        return torque_limits(plant, "NSMC", TORQUE_SIZED)
    return tau


def faithful_sizing(plant: Any, given: dict[str, Any] | None = None) -> dict[str, Any]:
    """The faithful form's sizing for ``plant``: the published G, and K and NN1's U_max
    as the published fractions of the published arm's limits (500 / 200 N m), applied
    to the plant's torque limits. On a two-joint arm each joint keeps its published
    fraction (K_init 0.8 / 0.675, K_min 0.04 / 0.005, K_max and U_max 1); on m != 2
    joints, the paper's 2-DOF rule (:meth:`NSMC.for_joints`, the base joint's fractions).
    On the paper arm this is exactly the published values."""
    m = int(plant.n_joints)
    tau = _torque_scale(plant, given or {})
    kw: dict[str, Any] = {"n_joints": m}
    if m == 2:
        r = tau / np.asarray(PAPER_TAU_MAX)
        kw.update(K_init=np.asarray(PAPER_K_INIT) * np.diag(r) + 0.0,
                  K_min=_scaled_diag(PAPER_K_MIN, r), K_max=_scaled_diag(PAPER_K_MAX, r),
                  U_max=np.asarray(PAPER_TAU_MAX) * r)
    else:
        kw.update(U_max=tau, **_gains_for(tau, K_FRACTION))
    return kw


def _scaled_diag(published: Any, r: np.ndarray) -> np.ndarray:
    """A published 2 x 2 gain with its diagonal scaled by r (off-diagonals kept, N m)."""
    a = np.array(published, dtype=float)
    a[np.diag_indices(2)] = np.diag(a) * r
    return a


def recommended_sizing(plant: Any, reference: Any = None,
                       given: dict[str, Any] | None = None,
                       identification: Any = None) -> dict[str, Any]:
    """The recommended preset's hyperparameters for ``plant`` and ``reference``.

    The same rule on every arm, from what a user knows: the torque limits tau_max (K by
    the paper's 2-DOF rule with K_init = 0.8 tau_max; NN1's output scale U_max =
    0.75 tau_max), the reference's maxima per joint (Z normalised by max |q_d| and
    max |q_d'|, floored at 0.1; the published-style (pi, 5) without a reference) and
    the readings of :data:`RECOMMENDED_READINGS`. Infinite torque limits: a
    ConfigError naming the controller keys to give instead. With an
    ``identification`` (:class:`nsmc.identify.Identification`), K and NN1's scale are
    then held to what the arm shows (:func:`identified_gains`).
    """
    from ..trajectories import reference_bounds

    m = int(plant.n_joints)
    tau = _torque_scale(plant, given or {})
    kw: dict[str, Any] = dict(RECOMMENDED_READINGS)
    kw.update(n_joints=m, U_max=NN1_SCALE_FRACTION * tau, **_gains_for(tau, K_FRACTION))
    if reference is not None:
        b = reference_bounds(reference)
        qmax = np.maximum(np.broadcast_to(np.asarray(b.q, float), (m,)), INPUT_MAX_FLOOR[0])
        vmax = np.maximum(np.broadcast_to(np.asarray(b.dq, float), (m,)), INPUT_MAX_FLOOR[1])
        kw["input_max"] = np.concatenate([qmax, vmax, qmax, vmax])
    if identification is not None:
        from ..identify.result import as_identification

        ident = as_identification(identification, m)
        assert ident is not None
        Ts = float((given or {}).get("Ts", ident.Ts))
        kw.update(IDENTIFIED_READINGS)
        kw = identified_gains(kw, ident, Ts)
    return kw


#: With an identification the recommended form also changes two readings (chosen on the
#: population seeds 1 and 2, 40 arms, 8 cycles: all four any-arm targets on 6 of 40
#: arms with the readings above, 16 with these; docs/identification.md, "Choosing the
#: rule"). The sliding-rate step bounds NN1's move per sample by lam Ts U_c with lam =
#: nn1_rate_gain x the sliding loop's rate: the plain step's move grows with NN1's
#: weights, and on arms whose joints' b spans decades NN1's output then flips between
#: +-U_max from one sample to the next on the heavy joints (their K is not what flips).
#: gain 2 / cap 0.2 is the middle of a plateau (gain 2-3, cap 0.1-0.3: 14-17 of 40;
#: gain 0.7: 10; gain 5: 13). NN2 off: the same form with NN2 adapting met 8 of 40;
#: K and G stay at their identified sizes, which is what NN2 would otherwise move.
IDENTIFIED_READINGS: dict[str, Any] = {
    "nn1_step": "sliding_rate",
    "nn1_rate_gain": 2.0,
    "nn1_rate_cap": 0.2,
    "adapt_nn2": False,
}


#: with an identification, NN1's output scale U_max = NN1_UEQ_MARGIN x the identified
#: equivalent-control peak, between NN1_SCALE_FLOOR and NN1_SCALE_FRACTION of tau_max:
#: room for the equivalent control (the 0.75 tau_max of the rule without one covered
#: the Lewis arm's 0.49) without a scale that lets NN1's output run to most of the
#: torque limit on a joint that needs a tenth of it
NN1_UEQ_MARGIN = 3.0
#: with an identification, K's off-diagonal limits within this fraction of the row's
#: K_max,jj
OFFDIAG_FRACTION = 0.005
NN1_SCALE_FLOOR = 0.1


def identified_gains(kw: dict[str, Any], identification: Any, Ts: float, *,
                     scale_nn1: bool = True) -> dict[str, Any]:
    """A sizing's K held to the sampled loop gain the arm shows.

    Per joint j, with b_j the identification's largest (M^-1)_jj over the reference
    and h'(0) = 1/2: K_init,jj is scaled so that h'(0) G_v,init,jj K_init,jj b_j Ts <=
    :data:`~nsmc.controllers.sizing.LOOP_GAIN` (it is only ever lowered), K_min,jj and
    row j's off-diagonal limits by the same factor, and K_max,jj further so that the
    same figure at G_v,max and K_max stays <= LOOP_GAIN_LIMIT (not below K_init,jj),
    G_v's upper limit too where K_max alone cannot; row j's off-diagonal limits within
    OFFDIAG_FRACTION x K_max,jj; (37)'s g1 scaled by the smallest factor. With
    ``scale_nn1``, NN1's U_max = NN1_UEQ_MARGIN x the identified equivalent
    control's peak, within [NN1_SCALE_FLOOR, NN1_SCALE_FRACTION] x tau_max."""
    from ..identify.result import H_SLOPE, as_identification
    from .sizing import LOOP_GAIN, LOOP_GAIN_LIMIT, slope_factor

    out = dict(kw)
    m = int(out["n_joints"])
    ident = as_identification(identification, m)
    assert ident is not None
    K0 = np.array(out["K_init"], dtype=float)
    Kmin = np.array(out["K_min"], dtype=float)
    Kmax = np.array(out["K_max"], dtype=float)
    Gv0 = np.diag(np.asarray(out.get("G_init", PAPER_G_INIT), float)[:, m:])
    Gvmax = np.diag(np.asarray(out.get("G_max", PAPER_G_MAX), float)[:, m:])
    d = np.diag_indices(m)
    f = slope_factor(H_SLOPE * Gv0 * K0[d], ident, Ts, LOOP_GAIN)
    off = ~np.eye(m, dtype=bool)
    K0[d] *= f
    Kmin[d] = np.minimum(Kmin[d] * f, K0[d])
    Kmax[d] *= f
    f2 = slope_factor(H_SLOPE * Gvmax * Kmax[d], ident, Ts, LOOP_GAIN_LIMIT)
    Kmax[d] = np.maximum(Kmax[d] * f2, K0[d])
    # the off-diagonal limits (the paper's +-1 N m) no more than OFFDIAG_FRACTION of
    # their row's K_max: +-1 N m beside a light joint's K_jj of 0.02 N m would let the
    # other joints' S drive it (on the paper arm, 0.005 x 200 N m = 1 N m: unchanged)
    row = np.repeat(OFFDIAG_FRACTION * Kmax[d], m).reshape(m, m)
    Kmax[off] = np.minimum(Kmax[off], row[off])
    Kmin[off] = np.maximum(Kmin[off], -row[off])
    # where K_max alone cannot hold it (K_max = K_init), G_v's upper limit does
    Gmax = np.array(out.get("G_max", PAPER_G_MAX), dtype=float)
    f3 = slope_factor(H_SLOPE * Gvmax * Kmax[d], ident, Ts, LOOP_GAIN_LIMIT)
    Gmax[d[0], m + d[1]] = np.maximum(Gvmax * f3, Gv0)
    out.update(K_init=K0, K_min=Kmin, K_max=Kmax, G_max=Gmax)
    # (37)'s first term moves K by g1 S Int h dt, N m whatever K's scale: on a joint
    # whose K was lowered by f its relative rate grows by 1/f. g1 scales with the
    # smallest f (gammas are one set for all joints), so no joint's K runs away.
    g = np.array(out.get("gammas", PAPER_GAMMAS), dtype=float)
    g[0] *= float(np.min(f))
    out["gammas"] = g
    if scale_nn1:
        tau = np.asarray(ident.tau_max, float)
        U = np.clip(NN1_UEQ_MARGIN * np.asarray(ident.ueq_peak, float),
                    NN1_SCALE_FLOOR * tau, NN1_SCALE_FRACTION * tau)
        out["U_max"] = U
    return out


class _PaperArmLimits:
    """What a sizing rule reads of the paper arm (its joint count and torque limits),
    without importing a plant into the controllers."""

    n_joints = 2
    tau_max = PAPER_TAU_MAX


def _paper_task(reference: Any) -> tuple[Any, Any]:
    """The paper arm's limits and (unless given) the paper's reference."""
    from ..trajectories import paper_reference

    return _PaperArmLimits(), (reference if reference is not None else paper_reference())


# --------------------------------------------------------------------------------------
# Presets (config kinds): each the same rule on every plant
# --------------------------------------------------------------------------------------
def _kind(make: Any, forced: dict[str, Any] | None = None) -> Any:
    def build(plant: Any, Ts: float, /, reference: Any = None, identification: Any = None,
              **hyper: Any) -> NSMC:
        kw: dict[str, Any] = {"Ts": Ts}
        kw.update(hyper)
        kw.update(forced or {})
        return make(plant, reference, identification=identification, **kw)
    return build


register_preset("nsmc", NSMC, _kind(NSMC.paper),
                description="NSMC, the faithful form (NSMC.paper(plant)): the published "
                            "gains as fractions of the torque limits")
register_preset("nsmc_recommended", NSMC, _kind(NSMC.recommended),
                description="NSMC, the recommended preset (NSMC.recommended(plant, "
                            "reference)), sized from the torque limits and the reference")
register_preset("smc_model_free", NSMC, _kind(NSMC.paper, MODEL_FREE),
                description="U = K h(G E), fixed gains, no model: the faithful form's "
                            "twin (the paper's published gains on the paper arm)")
register_preset("nsmc_recommended_model_free", NSMC, _kind(NSMC.recommended, MODEL_FREE),
                description="U = K h(G E), fixed gains, no model: the recommended "
                            "preset's exact twin (NSMC.model_free(plant, reference))")
