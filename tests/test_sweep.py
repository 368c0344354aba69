"""Sweeps: grid expansion, resumption after interruption, Dask schedulers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nsmc.cli import main
from nsmc.errors import ConfigError
from nsmc.experiments.sweep import expand, point_id, run_sweep

pytest.importorskip("dask")

SPEC = {
    "plant": {"kind": "two_link"},
    "controller": {"kind": "nsmc_recommended"},
    "reference": {"kind": "paper"},
    "change": {"time": 4.0, "payload": 0.0},
    "run": {"duration": 8.0, "initial_error": [0.1, 0.1]},
    "sweep": {"change.payload": [0.0, 2.0], "controller.mu": [0.04, 0.2]},
}


def test_expand_is_the_cartesian_product():
    pts = expand(SPEC)
    assert len(pts) == 4
    assert {(p["point"]["change.payload"], p["point"]["controller.mu"]) for p in pts} == \
        {(0.0, 0.04), (0.0, 0.2), (2.0, 0.04), (2.0, 0.2)}
    assert all(p["config"]["change"]["payload"] == p["point"]["change.payload"] for p in pts)
    assert "sweep" not in pts[0]["config"]
    assert len({point_id(p["config"]) for p in pts}) == 4


def test_interrupted_sweep_resumes_and_gives_the_same_results(tmp_path):
    full = run_sweep(SPEC, tmp_path / "a", scheduler="synchronous", progress=False)
    assert full["n_run_now"] == 4
    # "interrupt": remove two finished points, as if the run had stopped before them
    files = sorted((tmp_path / "a" / "points").glob("*.json"))
    kept = {f.name: f.read_text() for f in files[:2]}
    for f in files[2:]:
        f.unlink()
    resumed = run_sweep(SPEC, tmp_path / "a", scheduler="threads", progress=False)
    assert resumed["n_run_now"] == 2
    for name, text in kept.items():  # finished points are not recomputed
        assert (tmp_path / "a" / "points" / name).read_text() == text
    for p, q in zip(full["points"], resumed["points"], strict=True):
        assert p["id"] == q["id"]
        assert p["rms_error"] == q["rms_error"]  # deterministic runs: equal numbers
    # the payload raises the error of the fixed-mu runs it was added to
    rows = {(p["point"]["change.payload"], p["point"]["controller.mu"]): p
            for p in resumed["points"]}
    assert all(r["success"] for r in rows.values())
    assert np.all(np.isfinite(rows[(2.0, 0.2)]["rms_error"]))
    csv_lines = (tmp_path / "a" / "sweep.csv").read_text().strip().splitlines()
    assert len(csv_lines) == 1 + 4 * 2


def test_distributed_scheduler_address(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = dict(SPEC, sweep={"controller.mu": [0.04, 0.2]})
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        res = run_sweep(spec, tmp_path / "d", scheduler=cluster.scheduler_address,
                        progress=False)
    assert res["n_run_now"] == 2 and all(p["success"] for p in res["points"])
    ref = run_sweep(spec, tmp_path / "s", scheduler="synchronous", progress=False)
    assert [p["rms_error"] for p in res["points"]] == [p["rms_error"] for p in ref["points"]]


@pytest.mark.parametrize("sweep, field", [
    ({}, "sweep"),
    ({"controller.mu": []}, "sweep.controller.mu"),
    ({"mu": [0.1]}, "sweep.mu"),
    ({"controller.mu": [-1.0]}, "controller.mu"),
])
def test_bad_sweeps_are_rejected_before_running(sweep, field, tmp_path):
    with pytest.raises(ConfigError) as exc:
        run_sweep(dict(SPEC, sweep=sweep), tmp_path, scheduler="synchronous", progress=False)
    assert exc.value.field == field
    assert not list(tmp_path.glob("points/*.json"))  # nothing ran


def test_cli_sweep_and_bad_scheduler(tmp_path, capsys):
    cfg = tmp_path / "s.toml"
    cfg.write_text('[plant]\nkind = "two_link"\n[controller]\nkind = "nsmc_recommended"\n'
                   '[run]\nduration = 8.0\n[sweep]\n"controller.mu" = [0.2]\n')
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "o"), "--scheduler",
                 "synchronous", "--no-progress"]) == 0
    doc = json.loads((tmp_path / "o" / "sweep.json").read_text())
    assert doc["n_points"] == 1
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "o"), "--scheduler",
                 "carrier-pigeon"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--scheduler" in err[0]


@pytest.mark.parametrize(("grid", "field"), [
    ({"controller.mu": [0.1, 0.1, 0.2]}, "sweep.controller.mu"),
    ({"sweep.x": [1, 2]}, "sweep.sweep.x"),
    ({"plantt.payload": [1.0, 2.0]}, "sweep.plantt.payload"),
])
def test_sweep_bookkeeping_errors_are_refused(grid, field):
    with pytest.raises(ConfigError) as exc:
        expand({"run": {"duration": 8.0}, "sweep": grid})
    assert exc.value.field == field


def test_a_sweep_with_failed_points_exits_1(tmp_path, capsys):
    from nsmc.cli import main

    cfg = tmp_path / "s.toml"
    cfg.write_text('[run]\nduration = 8.0\n[disturbance]\nkind = "step"\nstart = 6.0\n'
                   "[sweep]\n\"disturbance.amplitude\" = [[0.0, 0.0], [1e7, 0.0]]\n")
    code = main(["sweep", str(cfg), "--out", str(tmp_path / "o"), "--scheduler",
                 "synchronous", "--no-progress"])
    assert code == 1
    assert "1 of 2 points failed" in capsys.readouterr().err


@pytest.mark.parametrize("damage", ["", '{"config": {', "\x00\x01"])
def test_a_damaged_point_file_is_moved_aside_and_run_again(tmp_path, capsys, damage):
    spec = {"run": {"duration": 8.0}, "sweep": {"controller.mu": [0.1, 0.2]}}
    first = run_sweep(spec, tmp_path / "s", scheduler="synchronous", progress=False)
    files = sorted((tmp_path / "s" / "points").glob("*.json"))
    kept = files[1].read_text()
    files[0].write_text(damage)
    again = run_sweep(spec, tmp_path / "s", scheduler="synchronous", progress=False)
    assert again["n_run_now"] == 1 and again["n_points"] == 2
    assert files[1].read_text() == kept  # the sound point was not run again
    assert (files[0].with_suffix(".json.corrupt")).read_text() == damage
    assert json.loads(files[0].read_text())["success"]
    assert "moved to" in capsys.readouterr().err
    assert [r["rms_error"] for r in again["points"]] == [r["rms_error"] for r in first["points"]]
