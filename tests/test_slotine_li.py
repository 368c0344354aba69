"""Slotine-Li adaptive control: the regressor identities, the Lyapunov property, configs."""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.controllers import build_controller, check_controller
from nsmc.controllers.slotine_li import (
    TWO_LINK_THETA,
    SlotineLi,
    SlotineLiModel,
    two_link_regressor,
)
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm
from nsmc.sim import SimOptions, simulate
from nsmc.trajectories import paper_reference

RNG = np.random.default_rng(7)
ARM = TwoLinkArm.paper()


def _kernel_Y(q, dq, v, a, cv=0.0):
    Y = np.zeros(14)
    two_link_regressor(q, dq, v, a, cv, Y, 0)
    return Y.reshape(2, 7)


@pytest.mark.parametrize("model", ["karnopp", "smooth"])
def test_two_link_regressor_is_the_dynamics(model):
    arm = ARM.with_params(friction_model=model)
    theta = arm.regressor_parameters()
    assert arm.regressor_parameter_names() == TWO_LINK_THETA
    cv = 0.0 if model == "karnopp" else arm.params.smooth_velocity
    for _ in range(50):
        q, dq, v, a = (RNG.uniform(-2, 2, 2) for _ in range(4))
        want = arm.mass_matrix(q) @ a + arm.coriolis(q, dq) @ v + arm.friction(dq)
        for Y in (arm.regressor(q, dq, v, a), _kernel_Y(q, dq, v, a, cv)):
            assert np.abs(Y @ theta - want).max() < 1e-12
        assert np.abs(arm.regressor(q, dq, dq, a) @ theta
                      - arm.inverse_dynamics(q, dq, a)).max() < 1e-12


def test_pinocchio_regressor_is_rnea_with_the_christoffel_coriolis_term():
    pin = pytest.importorskip("pinocchio")
    from nsmc.plants.robots import panda_plant, ur5_plant

    for plant in (ur5_plant(friction_viscous=0.7, friction_coulomb=1.5), panda_plant()):
        m = plant.n_joints
        theta = plant.regressor_parameters()
        assert len(plant.regressor_parameter_names()) == theta.size == 13 * m
        zero = np.zeros(m)

        def c(q, w, plant=plant, zero=zero):  # c(q, w) = C(q, w) w: RNEA at zero
            return pin.rnea(plant.model, plant.data, q, w, zero) - plant.gravity(q)  # accel.

        for _ in range(5):
            q, dq, v, a = (RNG.uniform(-1, 1, m) for _ in range(4))
            Cv = (c(q, dq + v) - c(q, dq - v)) / 4.0
            want = plant.mass_matrix(q) @ a + Cv + plant.gravity(q) + plant.friction(dq)
            assert np.abs(plant.regressor(q, dq, v, a) @ theta - want).max() < 1e-10
            # with q_r = q it is the inverse dynamics (RNEA + friction)
            assert np.abs(plant.regressor(q, dq, dq, a) @ theta
                          - plant.inverse_dynamics(q, dq, a)).max() < 1e-10
            # the polarised C is Christoffel's: M' - 2C skew-symmetric
            C = np.column_stack([(c(q, dq + e) - c(q, dq - e)) / 4.0 for e in np.eye(m)])
            h = 1e-6
            dM = (plant.mass_matrix(q + h * dq) - plant.mass_matrix(q - h * dq)) / (2 * h)
            N = dM - 2.0 * C
            assert np.abs(N + N.T).max() < 1e-6


def test_slotine_li_lyapunov_function_does_not_increase():
    """No friction, fine sampling: V = 1/2 s'Ms + 1/2 theta~' Gamma^-1 theta~ falls."""
    arm = ARM.with_params(viscous=(0.0, 0.0), coulomb=(0.0, 0.0))
    Ts = 1e-4
    gamma = np.array([2.0, 0.5, 0.5, 1.0, 1.0, 1.0, 1.0])
    c = SlotineLi(Ts=Ts, K_D=(50.0, 10.0), Gamma=gamma)
    r = simulate(arm, c, paper_reference(), 4.0, options=SimOptions(Ts=Ts, substeps=4),
                 initial_error=[0.1, -0.1])
    assert r.success
    theta = arm.regressor_parameters()
    s = r.diagnostics["S"]  # Slotine-Li's s
    Mq = np.array([arm.mass_matrix(q) for q in r.q])
    # theta_hat at sample k is not recorded: rebuild it from the adaptation law
    Yk = np.array([_kernel_Y(q, dq, dqd - 20.0 * (q - qd), ddqd - 20.0 * (dq - dqd))
                   for q, dq, qd, dqd, ddqd in zip(r.q, r.dq, r.q_d, r.dq_d, r.ddq_d,
                                                   strict=True)])
    th = np.zeros_like(Yk[:, 0, :])
    for k in range(1, th.shape[0]):
        th[k] = th[k - 1] - Ts * gamma * (Yk[k - 1].T @ s[k - 1])
    assert np.allclose(th[-1] - Ts * gamma * (Yk[-1].T @ s[-1]), c.get_state()["theta_hat"],
                       atol=1e-9)
    tt = th - theta
    V = 0.5 * np.einsum("ki,kij,kj->k", s, Mq, s) + 0.5 * np.sum(tt * tt / gamma, axis=1)
    rises = np.diff(V)
    assert rises.max() <= 1e-6 * V[0], rises.max() / V[0]
    assert V[-1] < 0.5 * V[0]
    assert np.abs(th).max() < 10.0 * np.abs(theta).max()  # theta_hat stays bounded


def test_projection_keeps_theta_hat_within_its_bounds():
    lo, hi = np.zeros(7), np.array([4.0, 0.3, 0.3, 6.0, 2.0, 3.0, 1.0])
    c = build_controller("slotine_li", ARM, 0.002, theta_min=lo, theta_max=hi)
    r = simulate(ARM, c, paper_reference(), 4.0, initial_error=[0.1, 0.1])
    th = c.get_state()["theta_hat"]
    assert r.success and np.all(th >= lo) and np.all(th <= hi)


def test_default_preset_runs_compiled_and_matches_python():
    ref = paper_reference()
    runs = {e: simulate(ARM, build_controller("slotine_li", ARM, 0.002, reference=ref), ref,
                        2.0, initial_error=[0.1, 0.1], engine=e)
            for e in ("compiled", "python")}
    assert runs["compiled"].params["engine"] == "compiled"
    assert np.array_equal(runs["compiled"].u, runs["python"].u)
    assert np.abs(runs["compiled"].e[-100:]).max() < 0.01


def test_sizing_rule_and_its_refusals():
    c = build_controller("slotine_li", ARM, 0.002, reference=paper_reference())
    assert np.allclose(c.K_D, 0.4 * ARM.tau_max) and c.Lambda == 20.0
    assert type(c) is SlotineLi and c.model is None and np.all(np.asarray(c.Gamma) > 0)

    class Unlimited(TwoLinkArm):
        pass

    arm = Unlimited()
    arm.tau_max = np.array([np.inf, 200.0])
    with pytest.raises(ConfigError, match="controller.K_D"):
        build_controller("slotine_li", arm, 0.002)
    for key, bad in (("Lambda", -1.0), ("K_D", [1.0]), ("Gamma", "fast"),
                     ("theta_init", "guess"), ("Ts", 0.0)):
        with pytest.raises(ConfigError, match=f"slotine_li.{key}"):
            SlotineLi(**{key: bad}).reset(0)
    with pytest.raises(ConfigError, match="slotine_li.model"):
        SlotineLi(n_joints=3, K_D=1.0).reset(0)


def test_urdf_arm_uses_a_structure_model_and_python_step():
    pytest.importorskip("pinocchio")
    from nsmc.plants.robots import ur5_plant

    plant = ur5_plant()
    c = build_controller("slotine_li", plant, 0.002)
    assert isinstance(c, SlotineLiModel) and c.model is not plant
    check_controller(c)
    assert c.clone().model is c.model  # the structure model is shared, not copied
    c.reset(0)
    assert c.theta_names == plant.regressor_parameter_names()
    # theta_init="model": with the exact parameters the regressor is the inverse dynamics
    c2 = build_controller("slotine_li", plant, 0.002, theta_init="model", Gamma=0.0).reset(0)
    q, dq, ddq = (RNG.uniform(-1, 1, 6) for _ in range(3))
    tau = c2.step(0.0, q, dq, q, dq, ddq)
    assert np.abs(tau - plant.inverse_dynamics(q, dq, ddq)).max() < 1e-9
