"""The leaderboard's scoring without simulations: bootstrap intervals, shared ranks,
Pareto fronts, the effort budget, summaries over the same cells; the realistic-sensor
scenario's torque noise; the population arms' plumbing; the HTML page's parts."""

from __future__ import annotations

import math
import pickle
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from nsmc.errors import ConfigError
from nsmc.studies.suite import run as suite_mod
from nsmc.studies.suite.conditions import CurrentNoise
from nsmc.studies.suite.html_page import markdown_to_html, sort_value
from nsmc.studies.suite.report import (
    TRACKING_FACTOR,
    bootstrap_median_interval,
    common_cells,
    pareto_front,
    rank_cell,
    rank_summary,
    shared_ranks,
)


def _stats(median, lo=None, hi=None, chattering=1.0):
    return {"median_rms": median, "ci_lo": median if lo is None else lo,
            "ci_hi": median if hi is None else hi, "chattering": chattering,
            "iqr_rms": 0.0, "saturation": 0.0, "worst_cycle": math.nan, "diverged": 0,
            "n": 10}


# --- bootstrap -----------------------------------------------------------------------
def test_the_bootstrap_interval_holds_the_median_is_seeded_and_narrows_with_seeds():
    rng = np.random.default_rng(1)
    x = rng.lognormal(0.0, 0.5, 10)
    lo, hi = bootstrap_median_interval(x)
    assert lo <= np.median(x) <= hi and lo < hi
    assert (lo, hi) == bootstrap_median_interval(x)  # seeded: the same every time
    assert min(x) <= lo and hi <= max(x)
    big = rng.lognormal(0.0, 0.5, 400)
    lo2, hi2 = bootstrap_median_interval(big)
    assert hi2 - lo2 < hi - lo
    # the true median of the lognormal (1.0) is inside the interval of 400 draws
    assert lo2 < 1.0 < hi2


def test_the_bootstrap_interval_of_one_seed_or_diverged_runs():
    assert bootstrap_median_interval([0.3]) == (0.3, 0.3)
    lo, hi = bootstrap_median_interval([1.0, 2.0, math.inf, math.inf, math.inf])
    assert math.isinf(hi) and not math.isnan(lo)
    assert all(math.isnan(v) for v in bootstrap_median_interval([]))


# --- ranks ---------------------------------------------------------------------------
def test_overlapping_intervals_share_a_rank_and_the_next_group_counts_positions():
    cells = [_stats(1.0, 0.9, 1.2), _stats(1.1, 1.05, 1.3), _stats(2.0, 1.8, 2.2),
             _stats(2.3, 2.25, 2.4), _stats(math.inf, math.inf, math.inf),
             _stats(math.inf, math.inf, math.inf)]
    assert shared_ranks(cells) == [1, 1, 3, 4, 5, 5]
    assert shared_ranks(cells, first_rank=4) == [4, 4, 6, 7, 8, 8]
    # distinct intervals: positions
    assert shared_ranks([_stats(v) for v in (1.0, 2.0, 3.0)]) == [1, 2, 3]


def test_the_pareto_front_is_the_set_nothing_dominates():
    rng = np.random.default_rng(7)
    for _ in range(20):
        pts = [(f"c{i}", float(r), float(c)) for i, (r, c) in
               enumerate(rng.integers(1, 6, size=(12, 2)))]
        front = set(pareto_front(pts))
        for n, r, c in pts:
            dominated = any(r2 <= r and c2 <= c and (r2 < r or c2 < c)
                            for _, r2, c2 in pts)
            assert (n in front) == (not dominated)
    assert pareto_front([("a", math.inf, 1.0), ("b", 2.0, math.nan), ("c", 3.0, 3.0)]) == ["c"]


def test_a_controller_over_the_effort_budget_ranks_after_every_one_within_it():
    entries = [("chatty", _stats(1e-4, chattering=12.0), False),
               ("smooth", _stats(4e-4, chattering=0.07), False),
               ("smoothest_but_lost", _stats(4e-4 * 10 * TRACKING_FACTOR, chattering=0.01),
                False),
               ("mid", _stats(5e-4, chattering=0.5), False)]
    cr = rank_cell(entries, factor=10.0)
    # the budget is scaled from the smoothest controller that tracks (within 10x of the
    # best), not from one that does not
    assert cr.reference == "smooth" and cr.budget == pytest.approx(0.7)
    assert cr.within == {"chatty": False, "smooth": True, "smoothest_but_lost": True,
                         "mid": True}
    assert cr.rms_rank["chatty"] == 1
    assert cr.budget_rank == {"smooth": 1, "mid": 2, "smoothest_but_lost": 3, "chatty": 4}
    assert cr.budget_order == ["smooth", "mid", "smoothest_but_lost", "chatty"]
    assert cr.front == {"chatty", "smooth", "smoothest_but_lost"}
    assert cr.winners(budgeted=True) == ["smooth"] and cr.winners(budgeted=False) == [
        "chatty"]
    # a budget wide enough lets the accurate controller win again
    assert rank_cell(entries, factor=1000.0).budget_rank["chatty"] == 1


def test_the_summary_compares_every_controller_over_the_same_cells():
    plan = SimpleNamespace(arms={"a": {}, "b": {}}, controllers=["m", "f", "g"],
                           effort_budget=10.0)
    mk = [("m", _stats(1.0), False), ("f", _stats(2.0), True), ("g", _stats(3.0), False)]
    ranks = {("a", "nominal"): rank_cell(mk, 10.0),
             ("a", "model_plus30"): rank_cell(mk, 10.0),
             ("b", "nominal"): rank_cell(mk[:2], 10.0)}  # g missing: this cell is left out
    cells, ctrls = common_cells(plan, ranks, ["a", "b"])
    assert sorted(cells) == [("a", "model_plus30"), ("a", "nominal")]
    assert ctrls == ["m", "f", "g"]
    rows = {r["controller"]: r for r in rank_summary(plan, ranks)}
    assert {r["cells"] for r in rows.values()} == {2}
    assert rows["f"]["borrowed"] == 2 and rows["m"]["mean_budget_rank"] == 1.0
    assert rows["g"]["mean_rms_rank"] == 3.0


# --- the realistic-sensor scenario's torque noise ------------------------------------
def test_current_noise_is_held_per_sample_seeded_and_independent_of_call_order():
    n = CurrentNoise([2.0, 0.5], Ts=0.002, seed=3)
    k = 5000
    late = n(k * 0.002 + 0.0005)  # asked for first, beyond the first block
    fresh = CurrentNoise([2.0, 0.5], Ts=0.002, seed=3)
    samples = np.array([fresh(i * 0.002) for i in range(k + 1)])
    np.testing.assert_array_equal(samples[k], late)
    np.testing.assert_array_equal(fresh(0.0011), fresh(0.002 * 0 + 0.0001))  # held
    assert not np.array_equal(fresh(0.002), fresh(0.0))
    np.testing.assert_allclose(samples.std(axis=0), [2.0, 0.5], rtol=0.05)
    other = n.for_seed(4)
    assert other.seed == 4 and not np.array_equal(other(0.0), n(0.0))
    back = pickle.loads(pickle.dumps(n))
    np.testing.assert_array_equal(back(0.01), n(0.01))
    assert "seed=3" in repr(n)


def test_each_run_gets_its_own_torque_noise_stream():
    ctx = suite_mod.arm_context("slotine_li", suite_mod.QUICK)
    setup = suite_mod.suite_condition("noise_encoder_current").apply(ctx)
    a = suite_mod._options(ctx, setup, 1).disturbance
    b = suite_mod._options(ctx, setup, 2).disturbance
    assert (a.seed, b.seed) == (1, 2) and not np.array_equal(a(0.0), b(0.0))
    np.testing.assert_allclose(a.sd, 0.005 * np.asarray(ctx.plant.tau_max))


# --- population arms -----------------------------------------------------------------
def test_population_without_a_generator_is_a_clear_config_error(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "nsmc.plants.population", None)  # not importable
    suite_mod._population.cache_clear()
    with pytest.raises(ConfigError) as exc:
        suite_mod.expand_arms(["population:3"])
    assert exc.value.field == "--arms" and "population generator is unavailable" in \
        exc.value.allowed
    suite_mod._population.cache_clear()


@pytest.mark.parametrize("item", ["population", "population:0", "population:x",
                                  "population:3:-1", "population:2:1:5", "nope"])
def test_bad_arm_items_are_refused(item):
    with pytest.raises(ConfigError) as exc:
        suite_mod.expand_arms([item])
    assert exc.value.field == "--arms"


def _fake_population(n, seed):
    from nsmc.plants.arms import arm

    base = arm("slotine_li")
    return [replace(base, name=f"gen{seed}_{i}", title=f"generated {i} (seed {seed})")
            for i in range(n)]


def test_population_arms_come_beside_the_registered_ones(monkeypatch):
    import nsmc.plants.population as population_module

    monkeypatch.setattr(population_module, "population", _fake_population)
    suite_mod._population.cache_clear()
    try:
        alone = suite_mod.expand_arms(["population:2:7"])
        registered = list(suite_mod._arm_registry())
        assert list(alone)[:len(registered)] == registered
        assert {k: v for k, v in alone.items() if v} == {
            "gen7_0": "population:2:7", "gen7_1": "population:2:7"}
        named = suite_mod.expand_arms(["paper", "population:1"])
        assert named == {"paper": None, "gen0_0": "population:1:0"}
        assert suite_mod.arm_preset("gen7_1", "population:2:7").title.startswith(
            "generated 1")
        with pytest.raises(ConfigError):
            suite_mod.expand_arms(["population:1", "population:1:0"])  # names repeat
    finally:
        suite_mod._population.cache_clear()


# --- the HTML page's parts -----------------------------------------------------------
@pytest.mark.parametrize("text, value", [
    ("0.000259", 0.000259), ("[1e-05, 2e-05]", 1e-05), ("3/10", 3.0), ("4.5 %", 4.5),
    ("**2**", 2.0), ("diverged", math.inf), ("-", math.nan), ("`pd`", None),
    ("yes", None), ("1 / 3 of 15", 1.0)])
def test_table_cells_sort_by_their_first_number(text, value):
    v = sort_value(text)
    if value is None:
        assert v is None
    elif math.isnan(value):
        assert v is not None and math.isnan(v)
    else:
        assert v == value


def test_markdown_tables_become_sortable_html_tables_escaped():
    md = ("# T\n\nA **bold** `x<y` line\nwrapped.\n\n| a | b |\n|---|---:|\n"
          "| `pd` | 2 |\n| **`nsmc_recommended`** | 1 |\n\n- item `i`\n")
    out = markdown_to_html(md)
    assert out.count('<table class="sortable"') == 1
    assert '<td class="num" data-v="2.0">2</td>' in out
    assert '<tr class="nsmc">' in out and "<code>x&lt;y</code>" in out
    assert "<strong>bold</strong>" in out and "A <strong>bold</strong>" in out
    assert "<li>item <code>i</code></li>" in out


def test_a_suite_with_population_arms_runs_them_and_summarises_them_apart(monkeypatch,
                                                                           tmp_path):
    import json

    import nsmc.plants.population as population_module

    monkeypatch.setattr(population_module, "population", _fake_population)
    suite_mod._population.cache_clear()
    try:
        tiny = suite_mod.Mode("test", seeds=1, cycles=1, min_duration=0.0,
                              cycles_model_arms=0.25)
        doc = suite_mod.run_suite(tmp_path / "s", arms=["slotine_li", "population:1:5"],
                                  scenarios=["nominal"], controllers=["pd"], mode=tiny,
                                  scheduler="synchronous", progress=False, figures=False)
    finally:
        suite_mod._population.cache_clear()
    runs = {r["arm"]: r for r in doc["runs"]}
    assert set(runs) == {"slotine_li", "gen5_0"}
    assert runs["gen5_0"]["config"]["arm_source"] == "population:1:5"
    assert "arm_source" not in runs["slotine_li"]["config"]
    # the same plant under another name and source is another run, with the same result
    assert runs["gen5_0"]["id"] != runs["slotine_li"]["id"]
    rms = {r["arm"]: r["rms_error"] for r in doc["rows"] if r["joint"] == 1}
    assert rms["gen5_0"] == rms["slotine_li"] > 0
    suite = json.loads((tmp_path / "s" / "suite.json").read_text())
    assert suite["arms"]["gen5_0"]["group"] == "population"
    board = (tmp_path / "s" / "leaderboard.md").read_text()
    assert "## Summary of ranks over the standard arms" in board
    assert "## Summary of ranks over the generated arms" in board
    assert "same 1 arm x scenario cells of gen5_0" in board
