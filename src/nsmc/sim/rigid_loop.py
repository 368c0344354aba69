"""Compiled sampled-data loop for rigid-body trees (URDF / Pinocchio arms), single and
batched.

The same sequence as :func:`nsmc.sim.loop.arm_closed_loop` (and the Python engine):
the shared sensor, actuator and recording kernels of :mod:`nsmc.sim.loop`, the
controller's registered step through a :class:`~nsmc.compiled.KernelRef`, and the
plant's dynamics from its :class:`~nsmc.plants.rigid_body.RigidBodyModel` arrays
(:func:`~nsmc.plants.rigid_body.rb_rk4_step`, :func:`~nsmc.plants.rigid_body.rb_crba` and
:func:`~nsmc.plants.rigid_body.rb_bias` for a nominal model), so a whole run, controller
included, is one compiled call. The KernelRef's key covers this file's callees in
:mod:`nsmc.sim.loop` and :mod:`nsmc.plants.rigid_body` (an edit of either gives a new
cache key).
"""

from __future__ import annotations

import numpy as np
from numba import prange

from ..compiled import KernelRef, kernel, source_files
from ..plants.rigid_body import rb_bias, rb_crba, rb_rk4_step, rb_workspace
from .loop import (
    STATUS_BAD_TORQUE,
    STATUS_OK,
    actuate,
    record_sample,
    sense,
    state_status,
)

RIGID_KERNEL_SOURCES = tuple(source_files(rb_rk4_step, rb_crba, rb_bias, rb_workspace,
                                          sense, actuate, record_sample, state_status))
_REFS: dict[str, KernelRef] = {}


def rigid_loop_ref(spec) -> KernelRef:  # type: ignore[no-untyped-def]
    """The reference by which :func:`rigid_closed_loop` runs ``spec``'s step (a
    registered :class:`~nsmc.controllers.registry.ControllerSpec`)."""
    ref = _REFS.get(spec.kind)
    if ref is None or ref.fn is not spec.kernel:
        ref = _REFS[spec.kind] = KernelRef(spec.kind, spec.kernel, files=RIGID_KERNEL_SOURCES)
    return ref


@kernel
def rigid_closed_loop(ref, plant, control, signals, options, memory, records):
    """Run N = signals.qd.shape[0] samples of the tree under the controller step
    ``ref``; the groups are those of :func:`nsmc.sim.loop.arm_closed_loop` with
    m joints, a tree's (topo, body, glob) for the plant's models and the nominal model
    (the step gets the nominal's M and h at the measured state when
    ``needs_model``). Returns (status, number of samples run)."""
    model_now, model_after, tau_max_now, tau_max_after, k_change = plant
    cp, cs, nominal, needs_model = control
    ntopo, nbody, nglob = nominal
    ts, qd, dqd, ddqd, dist, use_dist, noise, use_noise = signals
    Ts, substeps, delay, quant, vel_mode, lev_L, saturate, max_q, max_dq = options
    x, k0, mem = memory
    (record, k_stat, out_q, out_dq, out_u, out_ucmd, out_qm, out_dqm, out_diag,
     out_stat) = records
    m = qd.shape[1]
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
    ws = rb_workspace(m)
    rk = np.zeros((11, m))
    h_sub = Ts / substeps
    tp, bd, gl = model_now
    tau_max = tau_max_now
    status = STATUS_OK
    k_run = 0
    for k in range(N):
        if k == k_change:
            tp, bd, gl = model_after
            tau_max = tau_max_after
        sense(k0 + k, x, m, quant, vel_mode, Ts, noise[k if use_noise else 0], use_noise,
              qm_prev, qm, dqm, lev_L, est)
        if needs_model:
            rb_crba(ntopo, nbody, nglob, qm, M, ws)
            rb_bias(ntopo, nbody, nglob, qm, dqm, h, ws)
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
            rb_rk4_step(tp, bd, gl, x, taus, h_sub, rk, ws)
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
def rigid_closed_loop_batch(ref, plant, control, signals, options, memory, records,
                            out_status, out_nrun):
    """:func:`rigid_closed_loop` over a leading batch axis B (prange over runs): every
    array of the groups but the sample times, the reference and ``options.lev_L``
    carries it (each tree array of the plant and nominal models too)."""
    (topo, body, glob), (topo2, body2, glob2), tau1, tau2, k_change = plant
    cp, cs, (ntopo, nbody, nglob), needs_model = control
    ts, qd, dqd, ddqd, dist, use_dist, noise, use_noise = signals
    x, k0, mem = memory
    record, k_stat, oq, odq, ou, oucmd, oqm, odqm, odiag, ostat = records
    for b in prange(x.shape[0]):
        st, nr = rigid_closed_loop(
            ref, ((topo[b], body[b], glob[b]), (topo2[b], body2[b], glob2[b]), tau1[b], tau2[b],
             k_change), (cp[b], cs[b], (ntopo[b], nbody[b], nglob[b]), needs_model),
            (ts, qd, dqd, ddqd, dist[b], use_dist, noise[b], use_noise), options,
            (x[b], k0, mem[b]),
            (record, k_stat, oq[b], odq[b], ou[b], oucmd[b], oqm[b], odqm[b], odiag[b],
             ostat[b]))
        out_status[b] = st
        out_nrun[b] = nr
