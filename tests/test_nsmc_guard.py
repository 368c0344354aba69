"""NSMC's sample-rate guard (gain_backoff): K_jj and NN1's output weights of joint j shrink
when S_j jumps from beyond +-gain_backoff_level to beyond the opposite level in one
sample."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nsmc.controllers import NSMC
from nsmc.controllers.nsmc_kernel import P
from nsmc.errors import ConfigError

Z2 = np.zeros(2)


def _frozen(**kw):
    """Only the guard changes the learned state: NN1 frozen, NN2 off."""
    c = NSMC.recommended(learn_nn1=False, adapt_nn2=False, **kw)
    return c.reset(0)


def _step(c, e1):
    """One sample with position error e1 on joint 1 (S_1 = 20 e1), none on joint 2."""
    return c.step(0.0, Z2, Z2, np.array([e1, 0.0]), Z2, Z2)


def test_a_crossing_halves_that_joints_gain_and_output_weights_only():
    c = _frozen()
    K0 = c.state_layout().views(c.state_)["K"].copy()
    Wy0 = c.state_layout().views(c.state_)["W_y"].copy()
    _step(c, 0.15)  # S_1 = 3 > the level 2
    v = c.state_layout().views(c.state_)
    np.testing.assert_array_equal(v["K"], K0)
    _step(c, -0.15)  # S_1 = -3: across both levels in one sample
    v = c.state_layout().views(c.state_)
    assert v["K"][0, 0] == 0.5 * K0[0, 0]
    np.testing.assert_array_equal(v["K"][1], K0[1])
    np.testing.assert_array_equal(v["K"][0, 1], K0[0, 1])
    np.testing.assert_array_equal(v["W_y"][0], 0.5 * Wy0[0])
    np.testing.assert_array_equal(v["W_y"][1], Wy0[1])
    # this sample's U_c already uses the reduced gain: K_11 h(S_1) + K_12 h(S_2 = 0)
    d = c.diagnostics
    h = 2.0 / (1.0 + np.exp(3.0)) - 1.0
    assert d["U_c"][0] == pytest.approx(0.5 * K0[0, 0] * h, rel=1e-12)
    # a jump between smaller |S| (as noise makes), or staying on one side: no change
    _step(c, 0.05)
    _step(c, -0.05)
    _step(c, -0.15)
    np.testing.assert_array_equal(c.state_layout().views(c.state_)["K"][0, 0],
                                  0.5 * K0[0, 0])


def test_repeated_crossings_stop_at_the_floor():
    c = _frozen(gain_backoff_floor=0.1)
    Kmax = np.asarray(c.K_max, float)[0, 0]
    for k in range(40):
        _step(c, 0.15 if k % 2 == 0 else -0.15)
    assert c.state_layout().views(c.state_)["K"][0, 0] == 0.1 * Kmax


def test_off_by_default_and_its_slots_zero():
    a, b = NSMC().reset(0), NSMC(gain_backoff=0.0).reset(0)
    np.testing.assert_array_equal(a.params_, b.params_)
    off = (P.gain_backoff, P.gain_backoff_floor, P.gain_backoff_level)
    assert all(a.params_[i] == 0.0 for i in off)
    assert NSMC.paper().reset(0).params_[P.gain_backoff] == 0.0  # the faithful form: off
    assert NSMC.recommended().reset(0).params_[P.gain_backoff] == 0.5


@pytest.mark.parametrize("key, value", [
    ("gain_backoff", 1.0), ("gain_backoff", -0.5), ("gain_backoff", True),
    ("gain_backoff", "half"), ("gain_backoff_floor", 0.0), ("gain_backoff_floor", 2.0),
    ("gain_backoff_level", 0.0), ("gain_backoff_level", float("inf"))])
def test_bad_values_are_refused(key, value):
    with pytest.raises(ConfigError, match=f"nsmc\\.{key}"):
        NSMC.recommended(**{"gain_backoff": 0.5, key: value}).reset(0)


def test_the_guard_steadies_the_ur10_wrist_the_rule_overdrives():
    """K = 0.8 tau_max on the UR10's wrist 3 (54 N m on ~5e-4 kg m^2) is a sampled loop
    gain ~80 at 2 ms: without the guard the fixed-gain twin spins the wrist; with it
    (the recommended rule's, which its twin keeps) it tracks."""
    pytest.importorskip("pinocchio")
    from nsmc.scenario.config import load_config
    from nsmc.sim import SimOptions, simulate

    sc = load_config(Path(__file__).resolve().parents[1] / "examples" / "ur10.toml")
    e0 = [0.1] * 6

    def wrist_rms(**kw):
        c = NSMC.model_free(sc.plant, sc.reference, Ts=0.002, **kw)
        r = simulate(sc.plant, c, sc.reference, 4.0, options=SimOptions(Ts=0.002),
                     initial_error=e0)
        e = r.q_d[r.t >= 2.0, 5] - r.q[r.t >= 2.0, 5]
        return float(np.sqrt(np.mean(e ** 2)))

    assert wrist_rms(gain_backoff=0.0) > 0.1  # rad: the wrist is not controlled
    assert wrist_rms() < 1e-3  # the rule's twin, which has the guard
