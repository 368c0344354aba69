"""The compiled closed loop against the independent numpy reference (nsmc.reference).

The reference re-implements the arm, NSMC, SMC, RK4 and the sample-and-hold loop in
plain numpy. On smooth runs (tanh Coulomb friction, smooth controllers) the two must
agree to round-off: 1e-9 rad on q and 1e-9 relative on u over the 20 s paper run.
"""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.controllers import NSMC, SMC
from nsmc.plants import TwoLinkArm
from nsmc.reference import ArmModel, simulate_reference
from nsmc.sim import simulate
from nsmc.trajectories import paper_reference

Q_ATOL = 1e-9  # rad
U_RTOL = 1e-9  # relative to the torque (pointwise, plus the same fraction of its peak)
E0 = [0.1, 0.1]  # rad


def smooth_arm() -> TwoLinkArm:
    return TwoLinkArm.paper().with_params(friction_model="smooth")


def assert_paths_agree(controller, duration: float, arm: TwoLinkArm | None = None) -> None:
    arm = arm if arm is not None else smooth_arm()
    ref = paper_reference()
    r = simulate(arm, controller, ref, duration, initial_error=E0, engine="compiled")
    rr = simulate_reference(arm, controller, ref, duration, initial_error=E0)
    assert r.success and rr.success, (r.message, rr.message)
    assert r.q.shape == rr.q.shape == (int(round(duration / 0.002)), 2)
    np.testing.assert_allclose(r.t, rr.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.q, rr.q, rtol=0, atol=Q_ATOL, err_msg="q (rad)")
    np.testing.assert_allclose(r.dq, rr.dq, rtol=0, atol=1e3 * Q_ATOL, err_msg="dq (rad/s)")
    np.testing.assert_allclose(r.x_final, rr.x_final, rtol=0, atol=1e3 * Q_ATOL)
    peak = np.abs(rr.u).max(axis=0)
    assert np.all(peak > 1.0), "the run should apply real torque"
    np.testing.assert_array_less(np.abs(r.u - rr.u).max(axis=0), U_RTOL * peak)
    np.testing.assert_allclose(r.u, rr.u, rtol=U_RTOL, atol=U_RTOL, err_msg="u (N m)")
    np.testing.assert_allclose(r.diagnostics["u_cmd"], rr.u_cmd, rtol=U_RTOL, atol=U_RTOL)
    for name in ("S", "U_eq", "U_c", "G", "K"):
        a, b = r.diagnostics[name], rr.diagnostics[name]
        assert a.shape == b.shape, name
        scale = max(1.0, float(np.abs(b).max()))
        np.testing.assert_allclose(a, b, rtol=0, atol=U_RTOL * scale, err_msg=name)


@pytest.mark.long
def test_nsmc_paper_rate_matches_reference_over_paper_run():
    assert_paths_agree(NSMC.paper(nn2_increments="rate"), 20.0)


@pytest.mark.parametrize("duration", [5.0, pytest.param(20.0, marks=pytest.mark.slow)])
def test_model_free_smc_matches_reference_over_paper_run(duration):
    """The first 5 s (the transient and the first cycle) by default; the whole paper
    run with --runslow (the NSMC test above runs it whole by default)."""
    assert_paths_agree(NSMC.model_free(), duration)


def test_sigmoid_smc_with_nominal_model_matches_reference():
    nominal = TwoLinkArm.paper().scaled(0.8).with_params(friction_model="smooth")
    assert_paths_agree(SMC(nominal=nominal, switching="sigmoid"), 4.0)


@pytest.mark.parametrize("overrides", [
    dict(nn2_increments="per_sample"),
    dict(nn2_increments="rate", nn1_bias=True, nn1_derivative="exact"),
    dict(nn2_increments="rate", integral="trapezoid", integral_leak=0.5,
         integral_reset=True, boundary_layer=0.05),
    dict(nn2_increments="rate", boundary_layer_rule=False, adapt_stop_error=0.0),
    dict(nn2_increments="rate", nn1_hidden="per_joint", nn1_bias=True),
    dict(nn2_increments="rate", nn1_dead_zone=0.01, nn1_weight_max=0.5,
         nn1_inputs="desired"),
], ids=["per_sample", "bias+exact", "trapezoid+leak+reset", "no_boundary_layer",
        "per_joint+bias", "dead_zone+weight_max+desired"])
def test_nsmc_options_match_reference(overrides):
    assert_paths_agree(NSMC.paper(**overrides), 2.0)


def test_recommended_nsmc_matches_reference():
    """The form users run: per-joint hidden groups, the sample-rate guard, its sizing."""
    assert_paths_agree(NSMC.recommended(), 4.0)


def test_the_sample_rate_guard_matches_reference_when_it_fires():
    # NN2 held, so K changes only when the guard scales it: a level of 0.005 makes it
    # fire (12 times in this run, measured)
    c = NSMC.recommended(adapt_nn2=False, gain_backoff_level=0.005)
    r = simulate(smooth_arm(), c, paper_reference(), 2.0, initial_error=E0)
    K = r.diagnostics["K"]
    assert np.any(np.diff(K, axis=0) != 0.0), "the guard should fire in this run"
    assert_paths_agree(NSMC.recommended(adapt_nn2=False, gain_backoff_level=0.005), 2.0)


@pytest.mark.parametrize(("overrides", "field"), [
    (dict(nn1_step="normalised"), "nn1_step"),
    (dict(nn1_step="sliding_rate"), "nn1_step"),
    (dict(nn1_leak=0.1), "nn1_leak"),
])
def test_the_reference_refuses_what_it_does_not_implement(overrides, field):
    from nsmc.errors import ConfigError

    with pytest.raises(ConfigError, match=f"reference.{field}"):
        simulate_reference(smooth_arm(), NSMC.paper(**overrides), paper_reference(), 0.1)


def test_comparison_detects_a_different_law():
    # the two readings of (37), (41) differ by far more than the tolerance
    arm, ref = smooth_arm(), paper_reference()
    r = simulate(arm, NSMC.paper(nn2_increments="per_sample"), ref, 2.0, initial_error=E0)
    rr = simulate_reference(arm, NSMC.paper(nn2_increments="rate"), ref, 2.0,
                            initial_error=E0)
    assert np.abs(r.q - rr.q).max() > 1e6 * Q_ATOL


@pytest.mark.parametrize("friction_model", ["smooth", "karnopp"])
def test_numpy_arm_matches_compiled_arm(friction_model):
    arm = TwoLinkArm.paper().with_params(friction_model=friction_model)
    model = ArmModel(arm.params)
    rng = np.random.default_rng(3)
    for _ in range(50):
        q, dq, tau = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2), rng.uniform(-50, 50, 2)
        if rng.random() < 0.3:
            dq[rng.integers(2)] = 0.0  # inside the stiction band
        np.testing.assert_allclose(model.mass_matrix(q), arm.mass_matrix(q), rtol=1e-14)
        np.testing.assert_allclose(model.bias(q, dq), arm.bias(q, dq), rtol=1e-13,
                                   atol=1e-13)
        np.testing.assert_allclose(model.forward_dynamics(q, dq, tau),
                                   arm.forward_dynamics(q, dq, tau), rtol=1e-12, atol=1e-12)
        x1 = model.rk4(np.concatenate([q, dq]), tau, 5e-4)
        q1, dq1 = arm.advance(q, dq, tau, 5e-4)
        np.testing.assert_allclose(x1, np.concatenate([q1, dq1]), rtol=1e-13, atol=1e-13)
