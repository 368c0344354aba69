"""Adaptive RBF-network SMC: bounded weights under a persistent disturbance (and drift
without the modification), learning, its sizing rule, validation and configs."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from nsmc.controllers import build_controller
from nsmc.controllers.rbf_smc import RBFSMC, reference_range
from nsmc.errors import ConfigError
from nsmc.plants import PlantBase, TwoLinkArm
from nsmc.sim import SimOptions, simulate
from nsmc.trajectories import paper_reference

ARM = TwoLinkArm.paper()
REF = paper_reference()


def _disturbance(t: float) -> np.ndarray:
    """Persistent, biased, at frequencies unrelated to the reference's (N m)."""
    return np.array([30.0 * np.sin(2 * np.pi * 1.7 * t) + 15.0,
                     9.0 * np.sin(2 * np.pi * 2.21 * t)])


def _weight_norms(ctrl: RBFSMC, segments: int, length: float) -> list[float]:
    opts = SimOptions(Ts=0.002, substeps=2, disturbance=_disturbance)
    r = None
    norms = []
    for _ in range(segments):
        if r is None:
            r = simulate(ARM, ctrl, REF, length, options=opts, initial_error=[0.1, 0.1])
        else:
            r = simulate(ARM, ctrl, REF, length, options=opts, continue_from=r)
        assert r.success
        norms.append(float(np.linalg.norm(ctrl.get_state()["W"])))
    return norms


@pytest.mark.long
def test_weights_stay_bounded_under_a_persistent_disturbance_and_drift_without_modification():
    # 100 s segments: the disturbance and the reference (period 4 s) realign every 100 s
    with_mod = _weight_norms(build_controller("rbf_smc", ARM, 0.002, reference=REF), 4, 100.0)
    without = _weight_norms(build_controller("rbf_smc", ARM, 0.002, reference=REF,
                                             sigma=[0.0, 0.0]), 4, 100.0)
    # e-modification: the norm has levelled off (the same to 0.1 % at each realignment)
    assert max(with_mod[1:]) - min(with_mod[1:]) < 1e-3 * with_mod[-1], with_mod
    # no modification: it keeps growing, by more than 5 % over the last 300 s
    assert all(b > a for a, b in zip(without, without[1:], strict=False)), without
    assert without[-1] > 1.05 * without[0], without
    assert without[-1] > with_mod[-1]


def test_the_network_learns_the_equivalent_control():
    ctrl = build_controller("rbf_smc", ARM, 0.002, reference=REF)
    frozen = build_controller("rbf_smc", ARM, 0.002, reference=REF, gamma=[0.0, 0.0])
    opts = SimOptions(Ts=0.002, substeps=2)
    r = simulate(ARM, ctrl, REF, 40.0, options=opts, initial_error=[0.1, 0.1])
    r0 = simulate(ARM, frozen, REF, 40.0, options=opts, initial_error=[0.1, 0.1])
    last = (30.0, 40.0)
    e = np.sqrt(np.mean(r.window(*last).e ** 2, axis=0))
    e0 = np.sqrt(np.mean(r0.window(*last).e ** 2, axis=0))
    assert np.all(e < 0.25 * e0), (e, e0)  # the same robust terms without the network
    # the network's output carries most of the torque
    w = r.window(*last)
    u_net = w.diagnostics["U_eq"]
    assert np.all(np.sqrt(np.mean((w.u - u_net) ** 2, axis=0))
                  < 0.3 * np.sqrt(np.mean(w.u ** 2, axis=0)))


def test_state_save_and_load_round_trip(tmp_path):
    ctrl = build_controller("rbf_smc", ARM, 0.002, reference=REF)
    simulate(ARM, ctrl, REF, 2.0, options=SimOptions(Ts=0.002), initial_error=[0.1, 0.1])
    W = ctrl.get_state()["W"]
    assert W.shape == (2, 2 * 5 ** 3) and np.abs(W).max() > 0
    ctrl.save_state(tmp_path / "w.npz")
    twin = build_controller("rbf_smc", ARM, 0.002, reference=REF).reset(0)
    twin.load_state(tmp_path / "w.npz")
    assert np.array_equal(twin.get_state()["W"], W)


def test_sizing_rule():
    c = build_controller("rbf_smc", ARM, 0.002, reference=REF)
    tau = ARM.tau_max
    np.testing.assert_allclose(c.K_D, 0.2 * tau)
    np.testing.assert_allclose(c.K, 0.2 * tau)
    phi_sq = 2 * np.pi ** 1.5
    np.testing.assert_allclose(c.gamma, 20.0 * 0.2 * tau / phi_sq)
    np.testing.assert_allclose(c.sigma, phi_sq / (10.0 * tau))
    lo, hi = reference_range(REF, 2)
    assert np.array_equal(c.input_low, lo) and np.array_equal(c.input_high, hi)
    qd, dqd, ddqd = REF.evaluate(np.arange(0.0, 10.0, 0.001))
    for d, x in enumerate((qd, dqd, ddqd)):
        assert np.all(x.min(axis=0) >= lo[:, d] - 1e-6) and np.all(x.max(axis=0) <= hi[:, d] + 1e-6)
    assert c.Ts == 0.002 and c.modification == "e"


class _Unlimited(PlantBase):
    n_joints = 1
    tau_max = np.array([np.inf])

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return np.asarray(tau, float)


def test_infinite_torque_limits_are_refused_naming_the_gains_to_give():
    with pytest.raises(ConfigError) as exc:
        build_controller("rbf_smc", _Unlimited(), 0.001)
    assert exc.value.field == "controller.K_D"
    assert "K_D, K, gamma, sigma" in exc.value.allowed
    build_controller("rbf_smc", _Unlimited(), 0.001, K_D=[1.0], K=[1.0], gamma=[1.0],
                     sigma=[0.1]).reset(0)


@pytest.mark.parametrize(("key", "value"), [
    ("levels", 1), ("levels", 2.5), ("gamma", -1.0), ("sigma", [1.0, 2.0, 3.0]),
    ("modification", "lasso"), ("boundary_layer", 0.0), ("Ts", 0.0),
    ("input_high", [[-9.0, -9.0, -9.0]] * 2), ("input_low", "wide"),
    ("G", [[20.0, 0.0, 1.0, 0.5], [0.0, 20.0, 0.0, 1.0]])])
def test_bad_hyperparameters_are_config_errors(key, value):
    kw: dict[str, Any] = {key: value}
    with pytest.raises(ConfigError) as exc:
        RBFSMC(**kw).reset(0)
    assert exc.value.field == f"rbf_smc.{key}"
