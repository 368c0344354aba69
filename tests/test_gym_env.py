"""The Gymnasium environment ``nsmc/Tracking-v0`` (nsmc.envs).

It passes Gymnasium's own ``check_env`` in each action mode without a warning; an
episode under the ``residual`` action with zero action is the controller's own
``simulate`` run bit for bit (the compiled engine on the paper arm, with sensor noise
and a delay too; the Python engine on a user's plant); equal seeds give bit-identical
episodes; a vector env runs a batch whose members equal single envs; ``gains`` sets
NSMC's K and G inside their bounds; divergence terminates, the episode's end
truncates; bad arguments raise ConfigError naming them.
"""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import nsmc.envs  # noqa: E402,F401  (registers nsmc/Tracking-v0)
from nsmc.envs import ENV_ID, TrackingEnv  # noqa: E402
from nsmc.errors import ConfigError  # noqa: E402
from nsmc.sim import simulate  # noqa: E402
from nsmc.studies.suite.run import suite_run  # noqa: E402

RECORDS = ("q", "dq", "u", "q_meas", "dq_meas")


def _episode(env, seed, policy):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards = []
    while True:
        obs, r, term, trunc, _ = env.step(policy(obs))
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            return np.array(out), np.array(rewards), term, trunc


@pytest.mark.parametrize("action", ["torque", "residual", "gains"])
def test_check_env_passes_without_warnings(action):
    env = gym.make(ENV_ID, arm="paper", action=action, episode_seconds=0.2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


@pytest.mark.parametrize("scenario", ["nominal", "noise_levant", "delay"])
def test_zero_residual_is_the_controllers_simulate_run_bit_for_bit(scenario):
    env = gym.make(ENV_ID, arm="paper", scenario=scenario, action="residual",
                   episode_seconds=2.0)
    _, rewards, term, trunc = _episode(env, 7, lambda o: np.zeros(2, np.float32))
    assert trunc and not term and rewards.size == 1000
    sc = suite_run("paper", scenario, "nsmc_recommended", 7)
    ref = simulate(sc.plant, sc.controller, sc.reference, 2.0, options=sc.options,
                   initial_error=sc.initial_error, seed=7)
    assert ref.params["engine"] == "compiled"
    loop = env.unwrapped._loop
    for k in RECORDS:
        assert np.array_equal(getattr(ref, k), getattr(loop, k)), k
    # and a nonzero residual changes the run
    _episode(env, 7, lambda o: np.full(2, 0.5, np.float32))
    assert not np.array_equal(ref.u, env.unwrapped._loop.u)


def test_zero_residual_on_a_users_plant_is_the_python_engines_run(tmp_path):
    examples = Path(__file__).parent.parent / "examples" / "own_plant"
    shutil.copy(examples / "vertical_arm.py", tmp_path)
    cfg = tmp_path / "vertical.toml"
    cfg.write_text('[plant]\npython = "vertical_arm.py:VerticalArm"\n[reference]\n'
                   'kind = "sinusoid"\namplitude = [0.5, 0.4]\nfrequency = [1.0, 1.0]\n'
                   'offset = [0.3, 0.2]\n')
    env = TrackingEnv(arm=str(cfg), action="residual", controller="pd", episode_seconds=0.5)
    _episode(env, 1, lambda o: np.zeros(2, np.float32))
    sc = suite_run(str(cfg), "nominal", "pd", 1)
    ref = simulate(sc.plant, sc.controller, sc.reference, 0.5, options=sc.options,
                   initial_error=sc.initial_error, seed=1)
    assert ref.params["engine"] == "python"
    for k in RECORDS:
        assert np.array_equal(getattr(ref, k), getattr(env._loop, k)), k


def test_equal_seeds_give_bit_identical_episodes():
    def run():
        env = gym.make(ENV_ID, arm="paper", scenario="noise_levant", action="torque",
                       episode_seconds=0.3)
        env.action_space.seed(11)
        a = _episode(env, 5, lambda o: env.action_space.sample())
        b = _episode(env, None, lambda o: env.action_space.sample())  # drawn from seed 5
        return a, b, env.unwrapped.run_seed
    (a1, b1, s1), (a2, b2, s2) = run(), run()
    assert s1 == s2
    for x, y in ((a1, a2), (b1, b2)):
        assert np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1])
    assert not np.array_equal(a1[0], b1[0])  # the second episode is another run


def test_vector_env_runs_a_batch_equal_to_single_envs():
    n = 3
    venv = gym.vector.SyncVectorEnv(
        [lambda: TrackingEnv(arm="paper", action="residual", episode_seconds=0.1)] * n)
    obs, _ = venv.reset(seed=[0, 1, 2])
    assert obs.shape == (n, 12)
    actions = np.zeros((n, 2), np.float32)
    batch = [obs]
    for _ in range(49):
        obs, rewards, term, trunc, _ = venv.step(actions)
        batch.append(obs)
        assert rewards.shape == (n,) and not term.any()
    single = TrackingEnv(arm="paper", action="residual", episode_seconds=0.1)
    for i in range(n):
        obs_i, _, _, _ = _episode(single, i, lambda o: np.zeros(2, np.float32))
        assert np.array_equal(np.array(batch)[:, i], obs_i[:50])
    venv.close()


def test_gains_action_sets_K_and_G_within_their_bounds():
    env = TrackingEnv(arm="paper", action="gains", episode_seconds=0.1)
    env.reset(seed=0)
    c = env._loop.controller
    p = c.get_params()
    env.step(np.array([1.0, 1.0, -1.0, -1.0], np.float32))
    views = c.state_layout().views(c.state_)
    j = np.arange(2)
    assert np.array_equal(views["K"][j, j], np.asarray(p["K_max"], float)[j, j])
    assert np.array_equal(views["G"][j, j], np.asarray(p["G_min"], float)[j, j])
    env.step(np.array([0.0, 0.0, 5.0, 5.0], np.float32))  # clipped to 1
    mid = 0.5 * (np.asarray(p["K_min"], float) + np.asarray(p["K_max"], float))[j, j]
    np.testing.assert_allclose(views["K"][j, j], mid, rtol=1e-15)
    assert np.array_equal(views["G"][j, j], np.asarray(p["G_max"], float)[j, j])
    assert p["adapt_nn2"] is False


def test_full_torque_saturates_and_diverges_and_the_end_truncates():
    env = TrackingEnv(arm="paper", action="torque", episode_seconds=4.0)
    obs, rewards, term, trunc = _episode(env, 0, lambda o: np.ones(2, np.float32))
    assert term and not trunc and rewards[-1] == -100.0
    assert np.all(env.observation_space.contains(o) for o in obs)
    assert np.array_equal(env._loop.u[0], env.tau_max)
    short = TrackingEnv(arm="paper", action="torque", episode_seconds=0.05)
    _, r, term, trunc = _episode(short, 0, lambda o: np.zeros(2, np.float32))
    assert trunc and not term and r.size == 25 and np.all(r <= 0)


@pytest.mark.parametrize(("kw", "field"), [
    ({"action": "velocity"}, "action"),
    ({"error_scale": 0.0}, "error_scale"),
    ({"episode_seconds": -1.0}, "episode_seconds"),
    ({"arm": "no_such_arm"}, "arm"),
    ({"scenario": "no_such_scenario"}, "scenario"),
    ({"action": "gains", "controller": "pd"}, "controller"),
])
def test_bad_arguments_name_the_field(kw, field):
    with pytest.raises(ConfigError) as exc:
        TrackingEnv(**kw)
    assert exc.value.field == field


def test_a_wrong_action_shape_names_the_action():
    env = TrackingEnv(arm="paper", action="torque", episode_seconds=0.1)
    env.reset(seed=0)
    with pytest.raises(ConfigError, match=r"^action = .*2 values in \[-1, 1\]"):
        env.step(np.zeros(3))
