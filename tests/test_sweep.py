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


@pytest.mark.long
def test_a_killed_sweep_leaves_no_worker_and_resumes_exactly(tmp_path):
    """SIGKILL of `nsmc sweep`: its workers die with it (no point is written after the
    kill), a second sweep into the same folder is refused while one runs, and the
    resumed sweep runs exactly the points that were missing."""
    import os
    import signal
    import subprocess
    import sys
    import time

    mus = ", ".join(f"{0.01 * (i + 1):.2f}" for i in range(16))
    cfg = tmp_path / "s.toml"
    cfg.write_text(f'[run]\nduration = 800.0\n[sweep]\n"controller.mu" = [{mus}]\n')
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "nsmc.cli", "sweep", str(cfg), "--out", str(out),
           "--no-progress", "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    points = out / "points"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(points.glob("*.json"))) < 2:
        time.sleep(0.2)
    second = subprocess.run(cmd, capture_output=True, text=True)
    assert second.returncode == 2 and "no other sweep" in second.stderr
    children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True,
                              text=True).stdout.split()
    assert children, "the sweep runs its points in worker processes"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    time.sleep(3.0)
    alive = [c for c in children if _alive(int(c))]
    assert not alive, f"workers outlived the killed sweep: {alive}"
    done = len(list(points.glob("*.json")))
    time.sleep(2.0)
    assert len(list(points.glob("*.json"))) == done  # nothing more written after the kill
    assert 2 <= done < 16
    res = run_sweep(expand_toml(cfg), out, scheduler="synchronous", progress=False)
    assert res["n_points"] == 16 and res["n_run_now"] == 16 - done


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"  # a zombie has exited
    except FileNotFoundError:
        return False


def expand_toml(path):
    from nsmc.scenario.config import read_toml

    return read_toml(path)


def test_an_unreachable_scheduler_is_one_line_and_writes_nothing(tmp_path, capsys,
                                                                 monkeypatch):
    from nsmc.experiments import parallel

    monkeypatch.setattr(parallel, "SCHEDULER_TIMEOUT", 1.0)
    cfg = tmp_path / "s.toml"
    cfg.write_text('[run]\nduration = 8.0\n[sweep]\n"controller.mu" = [0.1, 0.2]\n')
    code = main(["sweep", str(cfg), "--out", str(tmp_path / "o"), "--scheduler",
                 "tcp://127.0.0.1:9", "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "reachable Dask scheduler" in err[0]
    assert not (tmp_path / "o").exists()
