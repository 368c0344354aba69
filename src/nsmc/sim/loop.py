"""Compiled sampled-data loop for the two-link arm (numba), single and batched.

The Python loop in :mod:`nsmc.sim.simulator` runs the same sequence for any plant; the
sensor and actuator helpers here are shared by both, so the two agree bit for bit on
the analytic arm (tested).

The loop runs any registered controller: it takes the controller's compiled step as a
:class:`~nsmc.compiled.KernelRef` (:func:`loop_ref`), whose numba type names the step
and a digest of every source file compiled into the loop with it (the controller's
kernels and the arm's). Each controller is a cached specialisation of this one loop,
and an edit of any of those files changes the key, so a cached loop can never run
stale kernels (numba's own cache checks only this file).

The loop's memories between samples (the sample index, the delayed command, the
previous measured position) are inputs and outputs, so a run continued from a result
is bit-identical to the uninterrupted run.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from ..compiled import KernelRef, kernel, source_files
from ..plants.two_link import arm_bias, arm_mass_matrix, arm_rk4_step

# the arm's kernels compiled into the loop beside the controller's
ARM_KERNEL_SOURCES = tuple(source_files(arm_rk4_step, arm_mass_matrix, arm_bias))
_REFS: dict[str, KernelRef] = {}


def loop_ref(spec) -> KernelRef:  # type: ignore[no-untyped-def]
    """The reference by which the compiled loop runs ``spec``'s step (a registered
    :class:`~nsmc.controllers.registry.ControllerSpec`). The loops' cache indexes hold
    its type, pickled as (dispatcher, key) (:class:`~nsmc.compiled.KernelRefType`)."""
    ref = _REFS.get(spec.kind)
    if ref is None or ref.fn is not spec.kernel:
        ref = _REFS[spec.kind] = KernelRef(spec.kind, spec.kernel, files=ARM_KERNEL_SOURCES)
    return ref


STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_BOUND = 2
STATUS_BAD_TORQUE = 3


VELOCITY_SENSED = 0  # the true velocity plus noise
VELOCITY_BACKWARD_DIFFERENCE = 1
VELOCITY_LEVANT = 2
# Levant's first-order robust exact differentiator, gains of Levant (1998):
# z0' = -LEVANT_L1 L^(1/2) |z0 - f|^(1/2) sign(z0 - f) + z1,  z1' = -LEVANT_L0 L sign(z0 - f)
LEVANT_L1 = 1.5
LEVANT_L0 = 1.1


@kernel
def sense(k, x, m, quant, vel_mode, Ts, noise_row, use_noise, qm_prev, qm, dqm, lev_L, est):
    """Measured q, q' at sample k from the true state x = [q, q'] (in place).

    Positions are quantised (quant > 0) and get noise. Velocities (``vel_mode``): the
    true velocity plus noise; the backward difference of measured positions; or
    Levant's robust exact differentiator of measured positions with Lipschitz bounds
    ``lev_L`` (m,) (rad/s^2, a bound on each joint's |q''|), its state est = [z0 (m),
    z1 (m)] advanced by one explicit Euler step of Ts per sample. At k = 0 no earlier
    sample exists: the sensed velocity is used (and starts the differentiator at z0 = q,
    z1 = it).
    ``qm_prev`` must hold the previous measured position and is updated.
    """
    for i in range(m):
        qi = x[i]
        if quant > 0.0:
            qi = quant * np.rint(qi / quant)
        if use_noise:
            qi += noise_row[i]
        qm[i] = qi
    for i in range(m):
        if vel_mode == VELOCITY_BACKWARD_DIFFERENCE and k > 0:
            dqm[i] = (qm[i] - qm_prev[i]) / Ts
        elif vel_mode == VELOCITY_LEVANT and k > 0:
            e = est[i] - qm[i]
            se = 1.0 if e > 0.0 else (-1.0 if e < 0.0 else 0.0)
            v0 = -LEVANT_L1 * math.sqrt(lev_L[i]) * math.sqrt(abs(e)) * se + est[m + i]
            est[i] += Ts * v0
            est[m + i] -= Ts * LEVANT_L0 * lev_L[i] * se
            dqm[i] = est[m + i]
        else:
            dqm[i] = x[m + i] + (noise_row[m + i] if use_noise else 0.0)
            if vel_mode == VELOCITY_LEVANT:
                est[i] = qm[i]
                est[m + i] = dqm[i]
        qm_prev[i] = qm[i]


@kernel
def actuate(tau_cmd, u_prev, delay, saturate, tau_max, applied):
    """Applied torque from the command: optional one-sample delay, then saturation."""
    m = tau_cmd.shape[0]
    for i in range(m):
        v = u_prev[i] if delay else tau_cmd[i]
        if saturate:
            lim = tau_max[i]
            v = -lim if v < -lim else (lim if v > lim else v)
        applied[i] = v
        u_prev[i] = tau_cmd[i]


@kernel
def state_status(x, max_q, max_dq):
    m = x.shape[0] // 2
    for i in range(2 * m):
        if not math.isfinite(x[i]):
            return STATUS_NONFINITE
    for i in range(m):
        if abs(x[i]) > max_q or abs(x[m + i]) > max_dq:
            return STATUS_BOUND
    return STATUS_OK


@kernel
def record_sample(k, x, applied, tau_cmd, qm, dqm, diag, out_q, out_dq, out_u, out_ucmd,
                  out_qm, out_dqm, out_diag):
    """Store sample k of the Python loop in one call; True if tau_cmd is not finite."""
    m = tau_cmd.shape[0]
    bad = False
    for i in range(m):
        out_q[k, i] = x[i]
        out_dq[k, i] = x[m + i]
        out_u[k, i] = applied[i]
        out_ucmd[k, i] = tau_cmd[i]
        out_qm[k, i] = qm[i]
        out_dqm[k, i] = dqm[i]
        if not math.isfinite(tau_cmd[i]):
            bad = True
    for i in range(diag.shape[0]):
        out_diag[k, i] = diag[i]
    return bad


@kernel
def arm_closed_loop(pp, pp2, tau_max1, tau_max2, k_change, ref, cp, cs, pn, needs_model, ts,
                    qd, dqd, ddqd, dist, use_dist, noise, use_noise, Ts, substeps, delay,
                    quant, vel_mode, lev_L, saturate, max_q, max_dq, x, k0, mem, record,
                    k_stat, out_q, out_dq, out_u, out_ucmd, out_qm, out_dqm, out_diag,
                    out_stat):
    """Run N = qd.shape[0] samples of the arm under the controller step ``ref`` with
    compiled hyperparameters cp and learned state cs.

    ts (N,) are the sample times (the same array the Python loop uses). x (4,) is the
    initial state and is advanced in place; pp, tau_max1 (pp2, tau_max2 from sample
    k_change on) the plant's parameters and torque limits. k0 is the index of the
    first sample since the run began and mem (4m,) = [delayed command, previous measured
    position, velocity estimator state (2m)] the loop's memories, updated in place (for
    exact continuation). With
    record = 1 sample k is written to row k of the out_* arrays; with record = 0 only
    row 0 is used (the last sample) and out_stat accumulates sum_k>=k_stat (q_d - q)^2
    per joint followed by the sample count. Returns (status, number of samples run).
    """
    m = 2
    N = qd.shape[0]
    tau_cmd = np.zeros(m)
    applied = np.zeros(m)
    u_prev = np.zeros(m)
    taus = np.zeros(m)
    qm = np.zeros(m)
    dqm = np.zeros(m)
    qm_prev = np.zeros(m)
    est = np.zeros(2 * m)
    for i in range(m):
        u_prev[i] = mem[i]
        qm_prev[i] = mem[m + i]
        est[i] = mem[2 * m + i]
        est[m + i] = mem[3 * m + i]
    M = np.zeros((m, m))
    h = np.zeros(m)
    diag = np.zeros(out_diag.shape[-1])
    h_sub = Ts / substeps
    p = pp
    tau_max = tau_max1
    status = STATUS_OK
    k_run = 0
    for k in range(N):
        if k == k_change:
            p = pp2
            tau_max = tau_max2
        sense(k0 + k, x, m, quant, vel_mode, Ts, noise[k if use_noise else 0], use_noise,
              qm_prev, qm, dqm, lev_L, est)
        if needs_model:
            arm_mass_matrix(pn, qm, M)
            arm_bias(pn, qm, dqm, h)
        ref(cp, cs, ts[k], qm, dqm, qd[k], dqd[k], ddqd[k], M, h, tau_cmd, diag)
        actuate(tau_cmd, u_prev, delay, saturate, tau_max, applied)
        bad = record_sample(k if record else 0, x, applied, tau_cmd, qm, dqm, diag, out_q,
                            out_dq, out_u, out_ucmd, out_qm, out_dqm, out_diag)
        if k >= k_stat:
            for i in range(m):
                e = qd[k, i] - x[i]
                out_stat[i] += e * e
            out_stat[m] += 1.0
        k_run = k + 1
        if bad:
            status = STATUS_BAD_TORQUE
            break
        for j in range(substeps):
            if use_dist:
                for i in range(m):
                    taus[i] = applied[i] + dist[k, j, i]
            else:
                for i in range(m):
                    taus[i] = applied[i]
            arm_rk4_step(p, x, taus, h_sub)
        status = state_status(x, max_q, max_dq)
        if status != STATUS_OK:
            break
    for i in range(m):
        mem[i] = u_prev[i]
        mem[m + i] = qm_prev[i]
        mem[2 * m + i] = est[i]
        mem[3 * m + i] = est[m + i]
    return status, k_run


@kernel(parallel=True)
def arm_closed_loop_batch(pp, pp2, tau_max1, tau_max2, k_change, ref, cp, cs, pn,
                          needs_model, ts, qd, dqd, ddqd, dist, use_dist, noise, use_noise,
                          Ts, substeps, delay, quant, vel_mode, lev_L, saturate, max_q,
                          max_dq, x, k0, mem, record, k_stat, out_q, out_dq, out_u, out_ucmd,
                          out_qm, out_dqm, out_diag, out_stat, out_status, out_nrun):
    """The single-run loop over a leading batch axis (prange over runs).

    Per-run arrays carry a leading axis B: pp, pp2, tau_max1, tau_max2, cp, cs, pn, x,
    mem, dist, noise and the outputs; the reference (qd, dqd, ddqd), timing and sensor
    options are shared.
    """
    B = x.shape[0]
    for b in prange(B):
        st, nr = arm_closed_loop(
            pp[b], pp2[b], tau_max1[b], tau_max2[b], k_change, ref, cp[b], cs[b], pn[b],
            needs_model, ts, qd, dqd, ddqd, dist[b], use_dist, noise[b], use_noise, Ts,
            substeps, delay, quant, vel_mode, lev_L, saturate, max_q, max_dq, x[b], k0, mem[b],
            record, k_stat, out_q[b], out_dq[b], out_u[b], out_ucmd[b], out_qm[b],
            out_dqm[b], out_diag[b], out_stat[b])
        out_status[b] = st
        out_nrun[b] = nr
