"""Controller.step's fast path against the generic compiled kernel and the numpy reference.

``Controller.step`` calls a kind's own compiled entry (fewer arguments than the
registered uniform-signature kernel) for NSMC and PD. It must return exactly the torques,
diagnostics and learned state of that kernel, write them into the same
internal buffer every call, and accept the array forms the generic kernel accepts.
"""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.controllers import NSMC, PD
from nsmc.controllers.registry import spec_of
from nsmc.reference import NSMCReference

CONTROLLERS = {  # shared by the strided/integer-input tests (the full set: conftest.py)
    "nsmc_rate": NSMC.paper(nn2_increments="rate"),
    "pd": PD(),
}


def _inputs(m: int, n_steps: int, seed: int = 1) -> np.ndarray:
    """(n_steps, 5, m): q, dq, q_d, q_d', q_d'' with errors large enough to adapt."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.3, 0.3, (n_steps, 5, m))
    x[:, 2] += x[:, 0]  # q_d near q
    return x


def test_step_equals_generic_kernel_bit_for_bit(controller_case):
    ctrl = controller_case()
    m = int(ctrl.n_joints)
    ctrl.reset(7)
    p, s = ctrl.params_.copy(), ctrl.state_.copy()
    tau_k, diag_k = np.zeros(m), np.zeros_like(ctrl.diagnostics_buffer)
    M, h = np.zeros((m, m)), np.zeros(m)
    nominal = getattr(ctrl, "nominal", None)
    for k, (q, dq, qd, dqd, ddqd) in enumerate(_inputs(m, 300)):
        t = 0.002 * k
        tau = ctrl.step(t, q, dq, qd, dqd, ddqd)
        if ctrl.needs_model:
            M[...] = nominal.mass_matrix(q)
            h[...] = nominal.bias(q, dq)
        spec_of(type(ctrl)).kernel(p, s, t, q, dq, qd, dqd, ddqd, M, h, tau_k, diag_k)
        assert np.array_equal(tau, tau_k), f"torque differs at step {k}"
        assert np.array_equal(ctrl.diagnostics_buffer, diag_k), f"diagnostics differ at step {k}"
    assert np.array_equal(ctrl.state_, s), "learned state differs after the sequence"
    assert np.abs(tau_k).max() > 0.0


def test_step_returns_its_own_buffer_every_call(controller_case):
    ctrl = controller_case()
    m = int(ctrl.n_joints)
    ctrl.reset(0)
    buffer = ctrl._tau
    ids = set()
    previous = None
    for q, dq, qd, dqd, ddqd in _inputs(m, 50, seed=2):
        tau = ctrl.step(0.0, q, dq, qd, dqd, ddqd)
        ids.add(id(tau))
        assert tau is buffer, "step must return the controller's internal buffer"
        if previous is not None:
            assert tau is previous
        previous = tau
    assert len(ids) == 1, "step allocated a new output array per call"


@pytest.mark.parametrize("name", ["nsmc_rate", "pd"])
def test_fast_step_accepts_strided_inputs(name):
    """Views with strides (e.g. a column of a recorded array) give the contiguous result."""
    ctrl = CONTROLLERS[name]
    m = int(ctrl.n_joints)
    X = _inputs(m, 20, seed=3)
    ctrl.reset(0)
    ref = [ctrl.step(0.0, *x).copy() for x in X]
    ctrl.reset(0)
    wide = np.zeros((20, 5, m, 3))
    wide[..., 1] = X  # every input a strided view
    for k in range(20):
        got = ctrl.step(0.0, *(wide[k, i, :, 1] for i in range(5)))
        assert np.array_equal(got, ref[k])


def test_fast_step_accepts_integer_inputs():
    """Integer arrays are converted, not reinterpreted (each dtype compiles once: PD only)."""
    ctrl = CONTROLLERS["pd"]
    X = _inputs(2, 20, seed=3)
    Xi = np.round(X * 10)  # integer-valued, given as int64 arrays
    ctrl.reset(0)
    ref_i = [ctrl.step(0.0, *x).copy() for x in Xi]
    ctrl.reset(0)
    for k in range(20):
        got = ctrl.step(0.0, *(Xi[k, i].astype(np.int64) for i in range(5)))
        assert np.array_equal(got, ref_i[k])


def test_generic_joint_count_matches_numpy_reference():
    """m = 3 runs the kernel's general (non-specialised) branch; check it against numpy."""
    ctrl = NSMC.for_joints(3, U_max=[300.0, 150.0, 50.0], nn2_increments="rate",
                           nn1_bias=True, integral="trapezoid")
    ctrl.reset(5)
    ref = NSMCReference(ctrl.get_params(), ctrl.get_state())
    for q, dq, qd, dqd, ddqd in _inputs(3, 400, seed=4):
        tau = ctrl.step(0.0, q, dq, qd, dqd, ddqd)
        tau_ref, diag_ref = ref(q, dq, qd, dqd, ddqd)
        np.testing.assert_allclose(tau, tau_ref, rtol=1e-12, atol=1e-12)
        for key in ("S", "U_eq", "U_c", "G", "K"):
            np.testing.assert_allclose(ctrl.diagnostics[key], diag_ref[key], rtol=1e-12,
                                       atol=1e-12, err_msg=key)
    state = ctrl.get_state()
    np.testing.assert_allclose(state["G"], ref.G, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(state["K"], ref.K, rtol=1e-12, atol=1e-12)
    assert not np.allclose(state["G"], ctrl.get_params()["G_init"]), "G should have adapted"
