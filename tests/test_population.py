"""The population of generated arms: deterministic per (seed, index), inside its stated
ranges, every task feasible within its torque limits."""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.errors import ConfigError
from nsmc.plants.arms import feasibility
from nsmc.plants.population import (
    JOINTS,
    TORQUE_MARGIN,
    describe,
    population,
    population_arm,
)

pytest.importorskip("pinocchio")


@pytest.fixture(scope="module")
def arms():
    return population(12, seed=7)


def test_arm_i_depends_only_on_seed_and_index(arms):
    again = population_arm(7, 3)
    a, b = arms[3].make_plant(), again.make_plant()
    q = np.linspace(-1, 1, a.n_joints)
    np.testing.assert_array_equal(a.mass_matrix(q), b.mass_matrix(q))
    np.testing.assert_array_equal(a.tau_max, b.tau_max)
    assert arms[3].name == again.name == "pop7_03"
    other = population_arm(8, 3).make_plant()
    assert other.n_joints != a.n_joints or not np.array_equal(other.tau_max, a.tau_max)


def test_ranges_and_feasibility(arms):
    joints = [p.make_plant().n_joints for p in arms]
    assert all(JOINTS[0] <= m <= JOINTS[1] for m in joints)
    assert len(set(joints)) > 2  # the draw spans joint counts
    for p in arms:
        f = feasibility(p, samples=200)
        ratio = np.asarray(f["ratio"])
        # limits 1.5-5x the need (the need on 200 samples, the limits on 400)
        assert np.all(ratio <= 1.0 / TORQUE_MARGIN[0] + 0.02), (p.name, ratio)
        assert np.all(ratio >= 1.0 / TORQUE_MARGIN[1] - 0.02), (p.name, ratio)
        assert p.Ts in (0.001, 0.002) and p.period > 0
        q = p.make_reference().evaluate(np.linspace(0, p.period, 50))[0]
        assert np.all(np.abs(q) <= np.pi)  # inside the joint limits


def test_the_population_spans_decades_of_b(arms):
    b = np.concatenate([describe(p)["b_max"] for p in arms])
    assert b.max() / b.min() > 1e3


def test_bad_arguments():
    with pytest.raises(ConfigError) as e:
        population(0, 1)
    assert e.value.field == "population.n"
    with pytest.raises(ConfigError) as e:
        population(2, -1)
    assert e.value.field == "population.seed"


def test_a_population_run_resumes_and_keeps_a_variant_apart(tmp_path, monkeypatch):
    """One arm, 4 cycles: its row is written, read back on a second call without being
    run again, and a --set variant gets files of its own."""
    from nsmc.studies.any_arm import population as pop

    rule = pop.run_population(1, 1, tmp_path, identify="model", cycles=4, seeds=0,
                              quiet=True)
    variant = pop.run_population(1, 1, tmp_path, identify="model", cycles=4, seeds=0,
                                 quiet=True, settings={"nn1_rate_gain": 1.0})
    files = sorted(p.name for p in (tmp_path / "arms").iterdir())
    assert len(files) == 2 and files[0].startswith("pop1_00-model-c4-s0")
    assert rule[0]["success"] and variant[0]["success"]
    assert rule[0]["final_rms"] != variant[0]["final_rms"]  # the variant ran as such

    def not_again(*a, **k):
        raise AssertionError("a finished arm ran again")

    monkeypatch.setattr(pop, "evaluate_population_arm", not_again)
    again = pop.run_population(1, 1, tmp_path, identify="model", cycles=4, seeds=0,
                               quiet=True)
    assert again[0]["final_rms"] == rule[0]["final_rms"]
