"""NSMC's sliding-rate step (nn1_step = "sliding_rate"): each joint's NN1 learning gain is
nn1_rate_gain x the sliding loop's rate h'(0) G_v,jj K_jj b_j, with b_j ~ (M^-1)_jj
estimated online from the controller's own torque and the measured velocity."""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.controllers import NSMC
from nsmc.controllers.nsmc_kernel import RATE_EST_PRIOR, P
from nsmc.errors import ConfigError
from nsmc.plants import PlantBase
from nsmc.sim import SimOptions, simulate
from nsmc.trajectories import Sinusoid


class _Inertias(PlantBase):
    """Two decoupled rigid joints, J q'' = tau: over a sample with tau held, RK4 gives
    q'_k+1 - q'_k = Ts tau_k / J exactly."""

    n_joints = 2

    def __init__(self, J=(0.8, 0.05), tau_max=(50.0, 10.0)):
        self.J = np.asarray(J, float)
        self.tau_max = np.asarray(tau_max, float)

    def forward_dynamics(self, q, dq, tau):
        return np.asarray(tau, float) / self.J


def _rate_nsmc(plant, ref, **kw):
    return NSMC.recommended(plant, ref, Ts=0.002, nn1_step="sliding_rate", **kw)


def _estimate(c):
    """b_j as the kernel computes it from the estimator's sums."""
    v = c.state_layout().views(c.state_)
    Kmax = np.diag(np.asarray(c.get_params()["K_max"], float))
    est = v["rate_est"]
    return est[:, 4] / (est[:, 5] + RATE_EST_PRIOR * Kmax ** 2)


def test_the_estimate_is_each_joints_inverse_inertia():
    """On J q'' = tau the measured acceleration over a sample is tau / J of the sample
    before, so the least-squares estimate is 1/J up to its regulariser."""
    plant = _Inertias()
    ref = Sinusoid(amplitude=(0.5, 0.8), frequency=(0.5, 0.7))
    c = _rate_nsmc(plant, ref)
    r = simulate(plant, c, ref, 2.0, options=SimOptions(Ts=0.002), initial_error=[0.1, 0.1])
    assert r.success
    est = c.state_layout().views(c.state_)["rate_est"]
    # the sums' ratio is the identity; the regulariser pulls the estimate towards 0 by
    # reg / (sum d_tau^2 + reg), here a few tenths of a percent after 2 s
    np.testing.assert_allclose(est[:, 4] / est[:, 5], 1.0 / plant.J, rtol=1e-9)
    np.testing.assert_allclose(_estimate(c), 1.0 / plant.J, rtol=1e-2)
    assert np.all(_estimate(c) < 1.0 / plant.J)


def _one_update(kappa, cap, b):
    """U_eq_hat's change over one learning update at a held input, NN2 off, with the
    estimator's sums set so that b_j is ``b``; and this sample's U_c."""
    c = NSMC.recommended(nn1_step="sliding_rate", adapt_nn2=False, nn1_rate_gain=kappa,
                         nn1_rate_cap=cap).reset(0)
    v = c.state_layout().views(c.state_)
    Kmax = np.diag(np.asarray(c.get_params()["K_max"], float))
    big = 1e12  # sums that swamp the regulariser
    v["rate_est"][:, 5] = big
    v["rate_est"][:, 4] = np.asarray(b) * (big + RATE_EST_PRIOR * Kmax ** 2)
    v["count"][...] = 10.0  # past the estimator's start-up
    q, dq = np.zeros(2), np.zeros(2)
    qd, dqd = np.array([0.01, -0.005]), np.zeros(2)
    est0 = v["rate_est"].copy()

    def step():
        v["rate_est"][...] = est0  # the same estimate for both samples
        c.step(0.0, q, dq, qd, dqd, np.zeros(2))
        return {k: np.array(x) for k, x in c.diagnostics.items()}

    d0, d1 = step(), step()
    return np.asarray(d1["U_eq"]) - np.asarray(d0["U_eq"]), np.asarray(d0["U_c"]), c


@pytest.mark.parametrize("kappa, cap", [(0.7, 0.2), (0.3, 0.2), (0.7, 0.01)])
def test_one_update_moves_the_output_by_the_gain_times_the_error_signal(kappa, cap):
    """With small initial weights (g' ~ 1/2, the other output's cross term ~0) one
    update moves U_eq_hat,j by lam_j Ts U_c,j, lam_j Ts = min(kappa h'(0) G_v K_jj b_j Ts,
    cap)."""
    b = np.array([0.2, 1.0])  # uncapped gains 0.056 / 0.112 (kappa 0.7), 0.024 / 0.048
    dU, Uc, c = _one_update(kappa, cap, b)
    p = c.get_params()
    Gv = np.diag(np.asarray(p["G_init"], float)[:, 2:])
    K = np.diag(np.asarray(p["K_init"], float))
    free = kappa * 0.5 * Gv * K * b * 0.002
    assert np.all(free < 0.2) and np.all(free > 0.01)  # the cases test formula and cap
    gain = np.minimum(free, cap)
    assert np.all(np.abs(Uc) > 1.0)
    np.testing.assert_allclose(dU, gain * Uc, rtol=0.02)


def test_a_given_b_is_read_instead_of_the_estimate():
    """nn1_rate_b > 0 (an identification's b_j): one update moves U_eq_hat,j by
    min(kappa h'(0) G_v K_jj b_j Ts, cap) U_c,j with that b_j, whatever the estimator's
    sums say (set here to b = 0, which would stop learning); a 0 entry still reads the
    estimate."""
    c0 = NSMC.recommended(nn1_step="sliding_rate", adapt_nn2=False)
    p = c0.get_params()
    Gv = np.diag(np.asarray(p["G_init"], float)[:, 2:])
    K = np.diag(np.asarray(p["K_init"], float))
    given = np.array([0.2, 1.0])
    c = NSMC.recommended(nn1_step="sliding_rate", adapt_nn2=False, nn1_rate_b=given)
    c.reset(0)
    v = c.state_layout().views(c.state_)
    v["rate_est"][:, 5] = 1e12  # an estimate of 0 that swamps the regulariser
    v["count"][...] = 10.0
    q, dq, qd, dqd = np.zeros(2), np.zeros(2), np.array([0.01, -0.005]), np.zeros(2)
    est0 = v["rate_est"].copy()
    out = []
    for _ in range(2):
        v["rate_est"][...] = est0
        c.step(0.0, q, dq, qd, dqd, np.zeros(2))
        out.append({k: np.array(x) for k, x in c.diagnostics.items()})
    dU = out[1]["U_eq"] - out[0]["U_eq"]
    gain = np.minimum(0.7 * 0.5 * Gv * K * given * 0.002, 0.05)
    np.testing.assert_allclose(dU, gain * out[0]["U_c"], rtol=0.02)
    # the same with the joint's b left at 0: the estimate (0) is read, no learning
    c2 = NSMC.recommended(nn1_step="sliding_rate", adapt_nn2=False,
                          nn1_rate_b=(0.0, 1.0)).reset(0)
    v2 = c2.state_layout().views(c2.state_)
    v2["rate_est"][:, 5] = 1e12
    v2["count"][...] = 10.0
    u = []
    for _ in range(2):
        v2["rate_est"][...] = est0
        c2.step(0.0, q, dq, qd, dqd, np.zeros(2))
        u.append(np.array(c2.diagnostics["U_eq"]))
    assert abs(u[1][0] - u[0][0]) < 1e-3 * abs(gain[0] * out[0]["U_c"][0])
    assert abs(u[1][1] - u[0][1]) > 0.5 * abs(gain[1] * out[0]["U_c"][1])


@pytest.mark.parametrize("value", [-0.1, (1.0, -1.0), (1.0, 2.0, 3.0), float("nan"), "x"])
def test_a_bad_given_b_is_refused(value):
    with pytest.raises(ConfigError, match="nsmc.nn1_rate_b"):
        NSMC.recommended(nn1_step="sliding_rate", nn1_rate_b=value).reset(0)


def test_a_warm_start_from_a_state_without_it_restarts_the_estimator():
    """A state trained with the option off has a large sample count and an empty
    estimator; loaded into a controller with the option on, the estimator starts from
    its own count (no jump from 0 in its sums): its ratio is still 1/J exactly."""
    plant = _Inertias()
    ref = Sinusoid(amplitude=(0.5, 0.8), frequency=(0.5, 0.7))
    off = NSMC.recommended(plant, ref, Ts=0.002)
    simulate(plant, off, ref, 1.0, options=SimOptions(Ts=0.002), initial_error=[0.1, 0.1])
    on = _rate_nsmc(plant, ref).reset(0)
    on.state_layout().load(on.state_, off.get_state())
    assert on.get_state()["count"][0] > 400 and not np.any(on.get_state()["rate_est"])
    r = simulate(plant, on, ref, 1.0, options=SimOptions(Ts=0.002), reset=False)
    assert r.success
    est = on.state_layout().views(on.state_)["rate_est"]
    np.testing.assert_allclose(est[:, 4] / est[:, 5], 1.0 / plant.J, rtol=1e-9)


def test_a_zero_gain_limit_is_refused_with_it():
    with pytest.raises(ConfigError, match="nsmc.K_max"):
        NSMC.recommended(nn1_step="sliding_rate", K_init=np.diag([400.0, 0.0]),
                         K_min=np.diag([20.0, 0.0]), K_max=np.diag([500.0, 0.0])).reset(0)


def test_off_by_default_its_slots_and_estimator_stay_zero():
    plant = _Inertias()
    ref = Sinusoid(amplitude=(0.5, 0.8), frequency=(0.5, 0.7))
    for c in (NSMC.paper(), NSMC.recommended(), NSMC.recommended(plant, ref, Ts=0.002)):
        c.reset(0)
        assert c.params_[P.nn1_rate_gain] == 0.0 and c.params_[P.nn1_rate_cap] == 0.0
    c = NSMC.recommended(plant, ref, Ts=0.002)
    simulate(plant, c, ref, 0.2, options=SimOptions(Ts=0.002), initial_error=[0.1, 0.1])
    assert not np.any(c.state_layout().views(c.state_)["rate_est"])


@pytest.mark.parametrize("key, value", [
    ("nn1_rate_gain", 0.0), ("nn1_rate_gain", -1.0), ("nn1_rate_gain", float("inf")),
    ("nn1_rate_gain", True), ("nn1_rate_cap", 0.0), ("nn1_rate_cap", 1.5),
    ("nn1_rate_cap", "x")])
def test_bad_values_are_refused(key, value):
    with pytest.raises(ConfigError, match=f"nsmc.{key}"):
        NSMC.recommended(nn1_step="sliding_rate", **{key: value}).reset(0)


def test_the_c_parity_case_meets_the_cap_on_the_elbow_only():
    """tests/test_export_c.py's "sliding_rate" case (2 s of the paper scenario): by its
    end the estimated elbow gain per sample is above that case's cap 0.1 (so the cap
    acts) and the base joint's below it."""
    from nsmc.plants import TwoLinkArm
    from nsmc.trajectories import paper_reference

    c = NSMC.recommended(nn1_step="sliding_rate", nn1_rate_cap=0.1)
    simulate(TwoLinkArm.paper(), c, paper_reference(), 2.0,
             options=SimOptions(Ts=0.002, substeps=4), initial_error=(0.1, 0.1))
    v = c.state_layout().views(c.state_)
    gain = 0.7 * 0.5 * np.diag(v["G"][:, 2:]) * np.diag(v["K"]) * _estimate(c) * 0.002
    assert gain[0] < 0.1 < gain[1], gain
