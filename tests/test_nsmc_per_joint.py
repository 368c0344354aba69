"""NN1 with per-joint hidden groups (nn1_hidden = "per_joint"): output j reads, and trains,
only its own HIDDEN_PER_JOINT hidden units and the bias unit."""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.controllers import NSMC
from nsmc.controllers.nsmc import HIDDEN_PER_JOINT, NP_NN1_PER_JOINT
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm
from nsmc.sim import SimOptions, simulate
from nsmc.trajectories import Sinusoid


def _off_group(m):
    """Mask of W_y's entries that join output j to another joint's hidden unit."""
    owner = np.arange(8 * m) // HIDDEN_PER_JOINT
    mask = owner[None, :] != np.arange(m)[:, None]
    return np.hstack([mask, np.zeros((m, 1), bool)])  # the bias unit is every joint's


def _samples(c, m, n, seed=3):
    rng = np.random.default_rng(seed)
    taus = []
    for _ in range(n):
        q, dq, qd, dqd = (rng.uniform(-1.0, 1.0, m) for _ in range(4))
        taus.append(c.step(0.0, q, dq, qd, dqd, np.zeros(m)).copy())
    return np.array(taus)


@pytest.mark.parametrize("step", ["plain", "normalised", "sliding_rate"])
def test_other_joints_weights_stay_zero(step):
    """Built with the other groups' output weights at 0, and they stay 0 while learning
    (three joints, random inputs, every step rule; a leak on, which must not revive
    them)."""
    c = NSMC.for_joints(3, U_max=(50.0, 20.0, 5.0), nn1_hidden="per_joint", nn1_step=step,
                        nn1_bias=True, nn1_leak=0.01).reset(0)
    W = c.state_layout().views(c.state_)["W_y"]
    off = _off_group(3)
    assert np.all(W[off] == 0.0) and np.all(W[~off] != 0.0)
    W0 = W.copy()
    _samples(c, 3, 300)
    assert np.all(W[off] == 0.0)
    assert np.max(np.abs(W[~off] - W0[~off])) > 1e-4  # and the own weights did learn


def test_a_joints_error_signal_trains_only_its_own_group():
    """With U_c nonzero on joint 1 only (joint 0's slope rows and K at 0 make its U_c 0),
    one update changes joint 1's hidden units and output weights and nothing of joint
    0's; on a shared layer the same sample changes every hidden unit."""
    def run(hidden):
        c = NSMC.for_joints(2, U_max=(50.0, 20.0), nn1_hidden=hidden, nn1_bias=True,
                            adapt_nn2=False,
                            K_init=np.diag([0.0, 10.0]), K_min=np.diag([0.0, 1.0]) - 1,
                            K_max=np.diag([50.0, 20.0]) + 1).reset(0)
        v = c.state_layout().views(c.state_)
        Wz0, Wy0 = v["W_z"].copy(), v["W_y"].copy()
        c.step(0.0, np.zeros(2), np.zeros(2), np.array([0.02, 0.03]), np.zeros(2),
               np.zeros(2))
        return np.abs(v["W_z"] - Wz0).sum(axis=1), np.abs(v["W_y"] - Wy0).sum(axis=1)

    dz, dy = run("per_joint")
    assert np.all(dz[:HIDDEN_PER_JOINT] == 0.0) and np.all(dz[HIDDEN_PER_JOINT:] > 0.0)
    assert dy[0] == 0.0 and dy[1] > 0.0
    dz_shared, _ = run("shared")
    assert np.all(dz_shared > 0.0)


def test_one_joint_per_joint_is_the_shared_network():
    """With one joint its group is the whole hidden layer: the same network, sample for
    sample (plain step: the same operations in the same order)."""
    taus = [_samples(NSMC.for_joints(1, U_max=(30.0,), nn1_bias=True, nn1_hidden=h,
                                     adapt_nn2=True).reset(4), 1, 500)
            for h in ("shared", "per_joint")]
    np.testing.assert_array_equal(taus[0], taus[1])
    assert np.ptp(taus[0]) > 1.0


def test_per_joint_learns_the_paper_arm():
    """On the paper arm the grouped network also learns U_eq: the final-second RMS
    error falls below a quarter of its fixed-gain twin's (10 s; measured 0.077 / 0.12)."""
    arm = TwoLinkArm.paper()
    ref = Sinusoid(amplitude=(1.0, 1.0), frequency=(0.5, 0.5))
    rms = []
    for c in (NSMC.recommended(arm, ref, nn1_hidden="per_joint"),
              NSMC.model_free(arm, ref)):
        r = simulate(arm, c, ref, 10.0, options=SimOptions(Ts=0.002),
                     initial_error=[0.1, 0.1])
        last = r.t >= 9.0
        rms.append(np.sqrt(np.mean(r.e[last] ** 2, axis=0)))
    assert np.all(rms[0] < 0.25 * rms[1]), rms


def test_shared_as_printed_per_joint_recommended_and_bad_values_are_refused():
    p, _ = NSMC()._build(0)
    assert p[NP_NN1_PER_JOINT] == 0.0
    p, _ = NSMC.paper()._build(0)
    assert p[NP_NN1_PER_JOINT] == 0.0
    p, _ = NSMC.recommended()._build(0)
    assert p[NP_NN1_PER_JOINT] == 1.0
    with pytest.raises(ConfigError, match="nsmc.nn1_hidden"):
        NSMC(nn1_hidden="blocks").reset(0)
