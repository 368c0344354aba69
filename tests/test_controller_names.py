"""One name, one controller: every controller name a command prints builds, as a config's
``[controller] kind`` (``build_controller``), the same controller the command runs.

The names: the keys of ``nsmc reproduce``'s metrics.json ``controllers`` (the runs of
``PaperScenario.scenarios()`` that are not variants; the payload runs are nested under
their controller's name), the controllers of a default ``nsmc suite``, and the reference
rows and preset-equivalent variants of ``nsmc study``. "The same" is the same torque,
bit for bit, over the first 200 samples of identical inputs (the paper reference and a
measured state off it), from the same seed.
"""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.controllers import NSMC, build_controller, presets
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm
from nsmc.studies.paper import open_points
from nsmc.studies.paper.preset import QUICK_DURATION, PaperScenario
from nsmc.studies.suite import run as suite
from nsmc.trajectories import paper_reference

PAPER = PaperScenario(duration=QUICK_DURATION)
REPRODUCE = [s.name for s in PAPER.scenarios() if s.variant_of is None]


def torques(controller, n: int = 200, seed: int = 0) -> np.ndarray:
    """The controller's torques for n samples of fixed inputs: the paper reference at
    Ts = 2 ms, and q, q' off it by a smooth error and a seeded random walk."""
    controller.reset(seed)
    ref = paper_reference()
    rng = np.random.default_rng(7)
    walk = np.zeros(2)
    out = []
    for k in range(n):
        t = 0.002 * k
        qd, dqd, ddqd = (np.asarray(x, float).reshape(2) for x in ref.evaluate(t))
        walk += 1e-3 * rng.standard_normal(2)
        e = np.array([0.1, -0.05]) * np.cos(3.0 * t) + walk
        q, dq = qd - e, dqd + 3.0 * np.array([0.1, -0.05]) * np.sin(3.0 * t)
        out.append(np.array(controller.step(t, q, dq, qd, dqd, ddqd), copy=True))
    return np.array(out)


def as_config_builds(name: str):
    """``[controller] kind = name`` on the paper arm, its reference and Ts = 2 ms."""
    return build_controller(name, TwoLinkArm.paper(), 0.002, reference=paper_reference())


def test_reproduce_names_are_the_comparison_set():
    """The names this file checks are what reproduce writes (its default set)."""
    assert {"smc_sign", "smc_sat", "smc_sigmoid", "nsmc", "nsmc_recommended",
            "smc_model_free", "nsmc_recommended_model_free"} <= set(REPRODUCE)
    assert len(REPRODUCE) == len(set(REPRODUCE))


@pytest.mark.parametrize("name", REPRODUCE)
def test_every_reproduce_name_builds_the_controller_reproduce_runs(name):
    assert name in presets(), f"reproduce prints {name!r}, which no config can name"
    ours, theirs = PAPER.controller(name), as_config_builds(name)
    assert type(ours) is type(theirs)
    assert np.array_equal(torques(ours), torques(theirs))


@pytest.mark.parametrize("name", suite.default_controllers())
def test_every_suite_controller_on_the_paper_arm_is_what_a_config_and_reproduce_build(name):
    run = suite.suite_run("paper", "nominal", name)
    tau = torques(run.controller)
    assert np.array_equal(tau, torques(as_config_builds(name)))
    if name in REPRODUCE:  # the same name in both commands
        assert np.array_equal(tau, torques(PAPER.controller(name)))


def test_the_suite_leaves_out_only_the_variants_and_runs_them_when_named():
    variants = {n for n, p in presets().items() if p.variant_of is not None}
    assert {"smc_sign", "smc_sat", "smc_sigmoid"} <= variants
    assert set(suite.default_controllers()) == set(presets()) - variants
    named = suite.suite_run("paper", "nominal", "smc_sat").controller
    assert named.get_params()["switching"] == "sat"


def test_reproduces_pd_is_the_bandwidth_preset_and_not_the_preset_pd():
    """reproduce's PD places the poles at 20 rad/s on diag M(0) (Kp = (1583, 78.4)) and
    is named for it; the preset pd is the torque-limit rule (Kp = 8 tau_max)."""
    assert "pd" not in REPRODUCE and "pd_bandwidth" in REPRODUCE
    ours, theirs = (PAPER.controller("pd_bandwidth").get_params(),
                    as_config_builds("pd").get_params())
    assert np.allclose(ours["Kp"], [1582.8, 78.4]) and np.allclose(theirs["Kp"], [4000, 1600])


@pytest.mark.parametrize("name", open_points.REFERENCES)
def test_the_study_reference_rows_are_presets(name):
    assert name in presets()


@pytest.mark.parametrize(("variant", "name"), [("faithful", "nsmc"),
                                               ("recommended", "nsmc_recommended")])
def test_the_study_faithful_and_recommended_rows_are_those_presets(variant, name):
    """docs/reproduction.md says so of the study's table."""
    ours = NSMC.paper(**open_points.VARIANTS[variant][1])
    assert np.array_equal(torques(ours), torques(as_config_builds(name)))


@pytest.mark.parametrize("switching", ["sign", "sat", "sigmoid"])
def test_smc_presets_are_smc_with_that_switching(switching):
    """smc_<switching> is the preset smc with that switching and nothing else changed,
    and smc itself switches with h (docs/configuration.md)."""
    c = as_config_builds(f"smc_{switching}")
    base = build_controller("smc", TwoLinkArm.paper(), 0.002, reference=paper_reference(),
                            switching=switching)
    assert c.get_params()["switching"] == switching
    assert np.array_equal(torques(c), torques(base))
    assert as_config_builds("smc").get_params()["switching"] == "sigmoid"


def test_an_smc_preset_refuses_another_switching_by_name():
    with pytest.raises(ConfigError) as exc:
        build_controller("smc_sign", TwoLinkArm.paper(), 0.002, switching="sat")
    assert exc.value.field == "controller.switching" and exc.value.value == "sat"
    assert "'sign'" in exc.value.allowed
