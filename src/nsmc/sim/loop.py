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
from typing import Any, NamedTuple

import numpy as np
from numba import prange

from ..compiled import KernelRef, kernel, source_files
from ..plants.two_link import arm_bias, arm_mass_matrix, arm_rk4_step

# the arm's kernels compiled into the loop beside the controller's
ARM_KERNEL_SOURCES = tuple(source_files(arm_rk4_step, arm_mass_matrix, arm_bias))
_REFS: dict[str, KernelRef] = {}


def loop_ref(spec) -> KernelRef:  # type: ignore[no-untyped-def]
    """The reference by which the compiled loop runs ``spec``'s step (a registered
    :class:`~nsmc.controllers.registry.ControllerSpec`; its two-joint kernel if it has
    one, as the arm has two joints). The loops' cache indexes hold
    its type, pickled as (dispatcher, key) (:class:`~nsmc.compiled.KernelRefType`)."""
    fn = spec.two_joint_kernel if spec.two_joint_kernel is not None else spec.kernel
    ref = _REFS.get(spec.kind)
    if ref is None or ref.fn is not fn:
        ref = _REFS[spec.kind] = KernelRef(spec.kind, fn, files=ARM_KERNEL_SOURCES)
    return ref


class LoopPlant(NamedTuple):
    """The plant's arrays for a compiled loop: its dynamics (the analytic arm's
    parameter vector, or a rigid-body tree's (topo, body, glob)) before and from sample
    ``k_change`` on, with the torque limits (N m) of each."""
    model: Any
    model_after: Any
    tau_max: Any
    tau_max_after: Any
    k_change: int


class LoopControl(NamedTuple):
    """The controller: its compiled hyperparameters and learned state, and the nominal
    model's arrays (read when ``needs_model``)."""
    params: Any
    state: Any
    nominal: Any
    needs_model: bool


class LoopSignals(NamedTuple):
    """What the run is driven by: sample times t (N,), the reference q_d, q_d', q_d''
    (N, m), the disturbance at every substep (N or 1, substeps or 1, m) and the sensor
    noise (N or 1, 2m), each with whether it is present."""
    t: Any
    qd: Any
    dqd: Any
    ddqd: Any
    dist: Any
    use_dist: bool
    noise: Any
    use_noise: bool


class LoopOptions(NamedTuple):
    """The loop's settings from :class:`~nsmc.sim.SimOptions`, as the kernels read
    them."""
    Ts: float
    substeps: int
    delay: bool
    quant: float
    vel_mode: int
    lev_L: Any
    saturate: bool
    max_q: float
    max_dq: float


class LoopMemory(NamedTuple):
    """The state x = [q, q'] (2m,), the index k0 of the first sample since the run
    began and the loop's memories mem (4m,) = [delayed command, previous measured
    position, velocity estimator state (2m)], all advanced in place (so a continued
    run is bit-identical to an uninterrupted one)."""
    x: Any
    k0: int
    mem: Any


class LoopRecords(NamedTuple):
    """Where the run is written: with ``record`` sample k goes to row k of q, dq, u,
    u_cmd, q_meas, dq_meas (N, m) and diag (N, n_diag); without, only row 0 is used
    (the last sample) and stat (m + 1,) accumulates sum over k >= k_stat of (q_d - q)^2
    per joint, then the sample count."""
    record: bool
    k_stat: int
    q: Any
    dq: Any
    u: Any
    u_cmd: Any
    q_meas: Any
    dq_meas: Any
    diag: Any
    stat: Any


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
def arm_closed_loop(ref, plant, control, signals, options, memory, records):
    """Run N = signals.qd.shape[0] samples of the analytic arm under the controller step
    ``ref`` (a :class:`~nsmc.compiled.KernelRef`, passed on its own: inside a tuple
    numba would call it through a function pointer). The other arguments are the
    groups :class:`LoopPlant` (here the arm's parameter vectors), :class:`LoopControl`,
    :class:`LoopSignals`, :class:`LoopOptions`, :class:`LoopMemory` and
    :class:`LoopRecords`, as plain tuples in that order. The state and the memories are
    advanced in place. Returns (status, number of samples run)."""
    m = 2
    p_now, p_after, tau_max_now, tau_max_after, k_change = plant
    cp, cs, p_nominal, needs_model = control
    ts, qd, dqd, ddqd, dist, use_dist, noise, use_noise = signals
    Ts, substeps, delay, quant, vel_mode, lev_L, saturate, max_q, max_dq = options
    x, k0, mem = memory
    (record, k_stat, out_q, out_dq, out_u, out_ucmd, out_qm, out_dqm, out_diag,
     out_stat) = records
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
    # sample k's rows of the reference and the noise, copied into these buffers: a row
    # view (qd[k]) would be a new array per sample, its reference count taken and
    # dropped around each call it is passed to (about 12 % of the loop, measured)
    qd_k = np.zeros(m)
    dqd_k = np.zeros(m)
    ddqd_k = np.zeros(m)
    noise_k = np.zeros(noise.shape[-1])
    h_sub = Ts / substeps
    p = p_now
    tau_max = tau_max_now
    status = STATUS_OK
    k_run = 0
    for k in range(N):
        if k == k_change:
            p = p_after
            tau_max = tau_max_after
        if use_noise or k == 0:
            for i in range(noise_k.shape[0]):
                noise_k[i] = noise[k if use_noise else 0, i]
        sense(k0 + k, x, m, quant, vel_mode, Ts, noise_k, use_noise, qm_prev, qm, dqm,
              lev_L, est)
        if needs_model:
            arm_mass_matrix(p_nominal, qm, M)
            arm_bias(p_nominal, qm, dqm, h)
        for i in range(m):
            qd_k[i] = qd[k, i]
            dqd_k[i] = dqd[k, i]
            ddqd_k[i] = ddqd[k, i]
        ref(cp, cs, ts[k], qm, dqm, qd_k, dqd_k, ddqd_k, M, h, tau_cmd, diag)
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
def arm_closed_loop_batch(ref, plant, control, signals, options, memory, records,
                          out_status, out_nrun):
    """:func:`arm_closed_loop` over a leading batch axis B (prange over runs): every
    array of the groups but the sample times, the reference and ``options.lev_L``
    carries it."""
    pp, pp2, tau1, tau2, k_change = plant
    cp, cs, pn, needs_model = control
    ts, qd, dqd, ddqd, dist, use_dist, noise, use_noise = signals
    x, k0, mem = memory
    record, k_stat, oq, odq, ou, oucmd, oqm, odqm, odiag, ostat = records
    for b in prange(x.shape[0]):
        st, nr = arm_closed_loop(
            ref, (pp[b], pp2[b], tau1[b], tau2[b], k_change), (cp[b], cs[b], pn[b], needs_model),
            (ts, qd, dqd, ddqd, dist[b], use_dist, noise[b], use_noise), options,
            (x[b], k0, mem[b]),
            (record, k_stat, oq[b], odq[b], ou[b], oucmd[b], oqm[b], odqm[b], odiag[b],
             ostat[b]))
        out_status[b] = st
        out_nrun[b] = nr
