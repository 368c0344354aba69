"""Feedback-error learning: the network learns the inverse dynamics; configs."""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.controllers import build_controller, check_controller
from nsmc.controllers.fel import FEL
from nsmc.errors import ConfigError
from nsmc.metrics import ueq_correlation
from nsmc.plants import TwoLinkArm
from nsmc.sim import simulate
from nsmc.studies.paper.preset import PaperScenario
from nsmc.trajectories import paper_reference

ARM = TwoLinkArm.paper()


def _learned_vs_true(duration: float) -> tuple[np.ndarray, np.ndarray, object]:
    sc = PaperScenario(duration=duration)
    r = simulate(sc.plant(), sc.controller("fel"), sc.reference(), duration,
                 options=sc.options(), initial_error=[0.1, 0.1])
    assert r.success
    t0, t1 = sc.final_window()
    k = (r.t >= t0) & (r.t < t1)
    true = np.array([ARM.inverse_dynamics(a, b, c)
                     for a, b, c in zip(r.q_d[k], r.dq_d[k], r.ddq_d[k], strict=True)])
    return r.diagnostics["U_eq"][k], true, r


def test_learned_feedforward_becomes_the_inverse_dynamics():
    """After 40 s on the paper arm, tau_nn correlates >= 0.95 with M(q_d) q_d'' +
    C(q_d, q_d') q_d' + f(q_d') on the final cycle and carries most of the torque."""
    learned, true, r = _learned_vs_true(40.0)
    for j in range(2):
        assert np.corrcoef(learned[:, j], true[:, j])[0, 1] >= 0.95
    rel = np.sqrt(((learned - true) ** 2).mean(0) / (true**2).mean(0))
    assert np.all(rel < 0.3), rel
    sc = PaperScenario(duration=40.0)
    assert np.all(ueq_correlation(r, ARM, sc.final_window()) >= 0.95)
    # the feedback's share shrinks: |tau_pd| << |tau_nn| on the final cycle
    k = r.t >= sc.final_window()[0]
    assert np.all(np.abs(r.diagnostics["U_c"][k]).std(0) < 0.3 * np.abs(learned).std(0))


@pytest.mark.slow
def test_longer_training_keeps_improving():
    learned, true, _ = _learned_vs_true(200.0)
    for j in range(2):
        assert np.corrcoef(learned[:, j], true[:, j])[0, 1] >= 0.98


def test_sizing_rule_and_state():
    ref = paper_reference()
    c = build_controller("fel", ARM, 0.002, reference=ref)
    assert np.allclose(c.K_D, 0.4 * ARM.tau_max) and np.allclose(c.U_max, ARM.tau_max)
    assert c.hidden == 16 and c.Lambda == 20.0
    assert np.allclose(c.input_max, [1.0, 1.5, 1.875, 2.8125, 5.7735, 8.6602], atol=1e-3)
    check_controller(c)
    c.reset(3)
    st = c.get_state()
    assert set(st) == {"W_z", "W_y"} and st["W_z"].shape == (16, 7)
    assert np.all(st["W_y"] == 0)  # tau_nn starts at 0: the PD alone
    m = FEL(inputs="desired_and_measured").reset(0)
    assert m.get_state()["W_z"].shape == (16, 11)


def test_refusals():
    class Unlimited(TwoLinkArm):
        pass

    arm = Unlimited()
    arm.tau_max = np.array([np.inf, np.inf])
    with pytest.raises(ConfigError, match="controller.K_D"):
        build_controller("fel", arm, 0.002)
    for key, bad in (("hidden", 0), ("inputs", "all"), ("U_max", [1.0, 0.0]),
                     ("input_max", [1.0, 2.0]), ("learning_rate", -1.0), ("Lambda", "x")):
        with pytest.raises(ConfigError, match=f"fel.{key}"):
            FEL(**{key: bad}).reset(0)
