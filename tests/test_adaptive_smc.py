"""Adaptive-gain SMC (Plestan et al. 2010): the gain grows while |S| > eps, decreases
inside the layer, stays bounded and above mu; the discretised law; the sizing rule; the
learned gains saved and loaded; runs from configs on the two-link arm, UR5 and Panda."""

from __future__ import annotations

import math

import numpy as np
import pytest
from toy_plants import DoubleIntegrator

from nsmc.controllers import build_controller
from nsmc.controllers.adaptive_smc import AdaptiveSMC
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm
from nsmc.sim import SimOptions, simulate
from nsmc.trajectories import Sinusoid, paper_reference, reference_bounds

ARM = TwoLinkArm.paper()


@pytest.mark.parametrize("switching", ["sign", "sat"])
def test_gain_grows_outside_the_layer_then_decreases_inside_and_stays_bounded(switching):
    """J q'' = tau + d(t), |d| <= 2, S = 10 e + e', no clamp (K_max None). The gain grows
    while |S| > eps (the reaching phase), S enters the layer in finite time and stays
    in it, and from then on the gain only decreases (it stays bounded by its value at
    entry) and never falls below mu."""
    Ts, eps, mu, K_bar = 1e-3, 0.05, 0.01, 5.0
    ctrl = AdaptiveSMC(n_joints=1, Ts=Ts, G=[[10.0, 1.0]], K_init=0.1, K_bar=K_bar,
                       eps=eps, mu=mu, K_max=None, switching=switching)
    opts = SimOptions(Ts=Ts, substeps=2, disturbance=lambda t: 2.0 * math.sin(t))
    r = simulate(DoubleIntegrator(), ctrl, Sinusoid(amplitude=(0.0,), frequency=(0.0,)),
                 30.0, options=opts, q0=[0.5], dq0=[0.0], engine="python")
    assert r.success, r.message
    S = r.diagnostics["S"][:, 0]
    K = r.diagnostics["K"][:, 0, 0]
    dK = np.diff(K)
    aS = np.abs(S[:-1])
    # the law, sample by sample (K above mu): it grows outside, decreases inside
    above = K[:-1] > mu
    assert np.all(dK[above & (aS > eps)] > 0)
    assert np.all(dK[above & (aS < eps)] < 0)
    np.testing.assert_allclose(dK[above], Ts * K_bar * aS[above] * np.sign(aS[above] - eps),
                               rtol=1e-9, atol=1e-13)  # K_{k+1} - K_k rounds
    assert K.min() >= mu - 1e-12
    # S enters the layer for good in finite time; from then on the gain only decreases
    k_in = int(np.flatnonzero(np.abs(S) >= eps)[-1]) + 1
    assert r.t[k_in] < 2.0
    assert np.abs(S[k_in:]).max() < eps
    assert np.all(dK[k_in:] <= 0.0) and np.all(dK[k_in:][K[k_in:-1] > mu] < 0.0)
    assert K[k_in:].max() == K[k_in] and K[-1] < K[k_in]
    # bounded: at most K(0) + K_bar int |S| dt over the reaching phase, and small
    assert K.max() <= 0.1 + K_bar * Ts * np.abs(S[:k_in]).sum() + 1e-9
    assert K.max() < 10.0


def test_one_sample_of_the_discretised_law():
    """U_c = K_k sw(S_k); K_{k+1} = K_k + Ts K_bar |S| sign(|S| - eps) (K_k > mu), or
    K_k + Ts mu (K_k <= mu); clamped to K_max; diagnostics K = diag(K_k)."""
    G = np.array([[20.0, 0.0, 1.0, 0.0], [0.0, 20.0, 0.0, 1.0]])
    c = AdaptiveSMC(Ts=0.01, G=G, K_init=[10.0, 0.5], K_bar=[100.0, 100.0], eps=[0.5, 0.5],
                    mu=[1.0, 1.0], K_max=[10.5, 50.0], switching="sign")
    c.reset(0)
    q = np.array([0.1, -0.01])
    z = np.zeros(2)
    S = G @ np.concatenate([-q, z])  # [-2, 0.2]
    tau = c.step(0.0, q, z, z, z, z).copy()
    np.testing.assert_array_equal(tau, [10.0 * np.sign(S[0]), 0.5 * np.sign(S[1])])
    np.testing.assert_array_equal(c.diagnostics["K"], np.diag([10.0, 0.5]))
    K = c.get_state()["K"]
    # joint 0: 10 + 0.01 * 100 * 2 = 12 clamped to 10.5; joint 1 below mu: + Ts mu
    np.testing.assert_allclose(K, [10.5, 0.5 + 0.01 * 1.0])
    sat = AdaptiveSMC(Ts=0.01, G=G, K_init=[10.0, 10.0], eps=[0.5, 0.5], switching="sat")
    tau = sat.reset(0).step(0.0, q, z, z, z, z)
    np.testing.assert_allclose(tau, [-10.0, 10.0 * 0.2 / 0.5])


def test_learned_gains_are_saved_and_loaded(tmp_path):
    c = build_controller("adaptive_smc", ARM, 0.002, reference=paper_reference())
    r = simulate(ARM, c, paper_reference(), 1.0, initial_error=[0.1, 0.1])
    assert r.success
    K = c.get_state()["K"]
    assert not np.allclose(K, 0.05 * ARM.tau_max)  # it adapted
    c.save_state(tmp_path / "k.npz")
    fresh = build_controller("adaptive_smc", ARM, 0.002, reference=paper_reference()).reset(0)
    fresh.load_state(tmp_path / "k.npz")
    assert np.array_equal(fresh.get_state()["K"], K)


def test_nominal_model_variant():
    c = build_controller("adaptive_smc_model", ARM, 0.002, reference=paper_reference())
    assert c.needs_model and c.capabilities.equivalent_control
    assert not build_controller("adaptive_smc", ARM, 0.002).needs_model
    c.reset(0)
    x = [np.array([0.1, -0.2]), np.array([0.3, 0.1]), np.zeros(2), np.zeros(2),
         np.array([1.0, 2.0])]
    tau = c.step(0.0, *x)
    assert np.array_equal(tau, c.diagnostics["U_eq"] + c.diagnostics["U_c"])
    assert np.abs(c.diagnostics["U_eq"]).max() > 0


def test_sizing_rule_uses_torque_limits_and_reference():
    ref = paper_reference()
    c = build_controller("adaptive_smc", ARM, 0.002, reference=ref)
    b = reference_bounds(ref)
    np.testing.assert_allclose(c.eps, 0.1 * b.dq)
    np.testing.assert_allclose(c.K_bar, ARM.tau_max * (b.ddq / b.dq) / b.dq)
    np.testing.assert_allclose(c.K_init, 0.05 * ARM.tau_max)
    np.testing.assert_allclose(c.mu, 0.01 * ARM.tau_max)
    np.testing.assert_array_equal(c.K_max, ARM.tau_max)
    np.testing.assert_array_equal(c.G, np.hstack([20.0 * np.eye(2), np.eye(2)]))
    assert c.switching == "sat"
    plant = DoubleIntegrator()
    plant.tau_max = np.array([np.inf])
    with pytest.raises(ConfigError) as info:
        AdaptiveSMC.build_for(plant, 0.001)
    assert info.value.field == "plant.tau_max"
    assert "controller.K_init, controller.K_bar, controller.mu" in str(info.value)
    AdaptiveSMC.build_for(plant, 0.001, K_init=[1.0], K_bar=[10.0], mu=[0.1]).reset(0)


def test_tracks_the_paper_reference_with_bounded_gains():
    c = build_controller("adaptive_smc", ARM, 0.002, reference=paper_reference())
    r = simulate(ARM, c, paper_reference(), 8.0, initial_error=[0.1, 0.1])
    assert r.success and r.params["engine"] == "compiled"
    K = np.diagonal(r.diagnostics["K"], axis1=1, axis2=2)
    assert np.all(K.max(axis=0) < 0.5 * ARM.tau_max)  # far from the clamp
    assert np.abs(r.e[r.t >= 4.0]).max() < 0.05
