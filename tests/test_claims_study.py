"""nsmc claims-study: the paper's claims measured per reading by the paper preset's own
evaluator, resumable point files, and its refusals."""

from __future__ import annotations

import json

import pytest

from nsmc.errors import ConfigError
from nsmc.studies.paper import claims_study as cs
from nsmc.studies.paper.preset import PaperScenario, controller_metrics, evaluate_claims

GRID = {"nn2_increments": ("rate", "per_sample"), "stabiliser": ("none",)}


def test_points_cross_the_grid_and_map_stabilisers():
    pts = cs.points({"mu": (0.2, 0.5), "stabiliser": ("none", "sigma")})
    assert len(pts) == 4
    assert {"mu": 0.5, "nn1_leak": 1e-4} in [p["overrides"] for p in pts]
    assert len({cs.point_id(p["point"], 40.0) for p in pts}) == 4


def test_point_files_are_keyed_by_duration_and_rule(monkeypatch):
    """A study resumed at another duration, or after the recommended rule changed, must
    not reuse the old figures."""
    from nsmc.controllers import nsmc as rule

    point = {"mu": 0.2}
    base = cs.point_id(point, 40.0)
    assert cs.point_id(point, 40.0) == base
    assert cs.point_id(point, 100.0) != base
    monkeypatch.setattr(rule, "NN1_SCALE_FRACTION", rule.NN1_SCALE_FRACTION + 0.25)
    assert cs.point_id(point, 40.0) != base
    monkeypatch.undo()
    monkeypatch.setitem(rule.RECOMMENDED_READINGS, "mu", 0.3)
    assert cs.point_id(point, 40.0) != base


def test_study_measures_the_claims_as_the_paper_preset_does(tmp_path):
    res = cs.run_study(tmp_path, duration=8.0, scheduler="synchronous", progress=False,
                       grid=GRID)
    assert res["n_points"] == 2 and res["n_run_now"] == 2
    by = {r["point"]["nn2_increments"]: r for r in res["points"]}
    # the rate reading is the recommended preset itself: its verdicts are reproduce's
    sc = PaperScenario(duration=8.0)
    names = (cs.NAME, cs.TWIN, "smc_sign")
    results = {n: sc.scenario(n).simulate() for n in names}
    payload = {n: sc.scenario(n, payload=True).simulate() for n in (cs.NAME, cs.TWIN)}
    metrics = {n: controller_metrics(results[n], sc, n) for n in names}
    want = {c["id"]: c["holds"] for c in evaluate_claims(sc, results, payload, metrics)
            if c["controller"] == cs.NAME}
    assert by["rate"]["holds"] == want
    # per-sample increments move K and G much further in the first cycle (C5's sums)
    inc = lambda r: abs(r["measured"]["C5"]["K11_increment_inside"])  # noqa: E731
    assert inc(by["per_sample"]) > 10 * inc(by["rate"])
    assert "2 readings" in (tmp_path / "claims_study.md").read_text()
    # resume: nothing runs again; a damaged point file is run again
    again = cs.run_study(tmp_path, duration=8.0, scheduler="synchronous", progress=False,
                         grid=GRID)
    assert again["n_run_now"] == 0
    f = next((tmp_path / "points").glob("*.json"))
    f.write_text("{")
    third = cs.run_study(tmp_path, duration=8.0, scheduler="synchronous", progress=False,
                         grid=GRID)
    assert third["n_run_now"] == 1
    assert json.loads(f.read_text())["holds"]


@pytest.mark.parametrize("kw, field", [
    (dict(duration=1.0), "--duration"), (dict(scheduler="fast"), "--scheduler"),
    (dict(grid={"mu": (-1.0,), "stabiliser": ("none",)}), "nsmc.mu")])
def test_refusals(tmp_path, kw, field):
    with pytest.raises(ConfigError, match=field.replace("-", r"\-")):
        cs.run_study(tmp_path / "o", progress=False, **kw)
    assert not (tmp_path / "o").exists()
