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
def rigid_closed_loop(topo, body, glob, topo2, body2, glob2, tau_max1, tau_max2, k_change,
                      ref, cp, cs, ntopo, nbody, nglob, needs_model, ts, qd, dqd, ddqd, dist,
                      use_dist, noise, use_noise, Ts, substeps, delay, quant, vel_mode, lev_L,
                      saturate, max_q, max_dq, x, k0, mem, record, k_stat, out_q, out_dq,
                      out_u, out_ucmd, out_qm, out_dqm, out_diag, out_stat):
    """Run N = qd.shape[0] samples of the tree (topo, body, glob; from sample k_change
    on topo2, body2, glob2 and tau_max2) under the controller step ``ref`` (compiled
    hyperparameters cp, learned state cs); with needs_model the step gets M and h of
    the nominal tree (ntopo, nbody, nglob) at the measured state. The other arguments
    and the outputs are those of :func:`nsmc.sim.loop.arm_closed_loop`, with m joints.
    Returns (status, number of samples run).
    """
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
    tp = topo
    bd = body
    gl = glob
    tau_max = tau_max1
    status = STATUS_OK
    k_run = 0
    for k in range(N):
        if k == k_change:
            tp = topo2
            bd = body2
            gl = glob2
            tau_max = tau_max2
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
def rigid_closed_loop_batch(topo, body, glob, topo2, body2, glob2, tau_max1, tau_max2,
                            k_change, ref, cp, cs, ntopo, nbody, nglob, needs_model, ts, qd,
                            dqd, ddqd, dist, use_dist, noise, use_noise, Ts, substeps, delay,
                            quant, vel_mode, lev_L, saturate, max_q, max_dq, x, k0, mem,
                            record, k_stat, out_q, out_dq, out_u, out_ucmd, out_qm, out_dqm,
                            out_diag, out_stat, out_status, out_nrun):
    """The single-run loop over a leading batch axis (prange over runs): every plant,
    post-change plant and nominal array, the controllers' cp and cs, x, mem, dist,
    noise and the outputs carry a leading axis B; the reference and options are
    shared."""
    B = x.shape[0]
    for b in prange(B):
        st, nr = rigid_closed_loop(
            topo[b], body[b], glob[b], topo2[b], body2[b], glob2[b], tau_max1[b],
            tau_max2[b], k_change, ref, cp[b], cs[b], ntopo[b], nbody[b], nglob[b],
            needs_model, ts, qd, dqd, ddqd, dist[b], use_dist, noise[b], use_noise, Ts,
            substeps, delay, quant, vel_mode, lev_L, saturate, max_q, max_dq, x[b], k0,
            mem[b], record, k_stat, out_q[b], out_dq[b], out_u[b], out_ucmd[b], out_qm[b],
            out_dqm[b], out_diag[b], out_stat[b])
        out_status[b] = st
        out_nrun[b] = nr
