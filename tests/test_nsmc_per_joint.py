"""NN1 with per-joint hidden groups (nn1_hidden = "per_joint"): output j reads, and trains,
only its own HIDDEN_PER_JOINT hidden units and the bias unit."""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.controllers import NSMC
from nsmc.controllers.nsmc_kernel import HIDDEN_PER_JOINT, P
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
    """On the paper arm the grouped network learns U_eq as the shared one does: the
    final-second RMS error falls below a quarter of its fixed-gain twin's (10 s;
    measured 0.085 / 0.125, the shared layer 0.078 / 0.119). What the groups change
    shows on many-joint arms (docs/any_manipulator.md, "NN1's hidden layer")."""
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
    assert p[P.nn1_per_joint] == 0.0
    p, _ = NSMC.paper()._build(0)
    assert p[P.nn1_per_joint] == 0.0
    p, _ = NSMC.recommended()._build(0)
    assert p[P.nn1_per_joint] == 1.0
    with pytest.raises(ConfigError, match=r"nsmc\.nn1_hidden = 'blocks' is not allowed: "
                                          r"one of \('shared', 'per_joint'\)"):
        NSMC(nn1_hidden="blocks").reset(0)


def test_a_shared_layers_state_does_not_load_into_per_joint_groups(tmp_path):
    """A warm start from a shared layer's W_y would keep weights no update reads again:
    refused, naming the block; a per-joint state loads and steps as the saved one, and
    a per-joint state loads into a shared layer (its zeros are a valid shared W_y)."""
    kw = dict(U_max=(50.0, 20.0), nn1_bias=True)
    shared = NSMC.for_joints(2, nn1_hidden="shared", **kw).reset(0)
    _samples(shared, 2, 50)
    grouped = NSMC.for_joints(2, nn1_hidden="per_joint", **kw).reset(0)
    before = grouped.get_state()
    with pytest.raises(ConfigError, match=r"state\.W_y = .*nonzero weights outside"):
        grouped.set_state(shared.get_state())
    for k, v in grouped.get_state().items():  # nothing was loaded
        np.testing.assert_array_equal(v, before[k])
    shared.save_state(tmp_path / "shared.npz")
    with pytest.raises(ConfigError, match=r"state\.W_y"):
        grouped.load_state(tmp_path / "shared.npz")

    _samples(grouped, 2, 50)
    grouped.save_state(tmp_path / "grouped.npz")
    again = NSMC.for_joints(2, nn1_hidden="per_joint", **kw).reset(1)
    again.load_state(tmp_path / "grouped.npz")
    np.testing.assert_array_equal(_samples(again, 2, 20, seed=5),
                                  _samples(grouped, 2, 20, seed=5))
    # into a shared layer: the same network until its first update (same first torque)
    as_shared = NSMC.for_joints(2, nn1_hidden="shared", **kw).reset(0)
    as_shared.set_state(grouped.get_state())
    np.testing.assert_array_equal(_samples(as_shared, 2, 1, seed=6),
                                  _samples(grouped, 2, 1, seed=6))
