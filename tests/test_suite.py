"""``nsmc suite``: the contract it keeps.

- the grid is arm x scenario x controller x seed; cells a scenario or a sizing rule
  cannot serve are reported as not applicable with the reason, never crash;
- suite.csv and suite.json hold one row per run and joint with the issue's fields and
  each run's exact config; the saved runs recompute every metric of the rows, and a
  recorded config re-simulated gives the saved run;
- a killed suite resumes: the runs missing are run, none twice, the others untouched;
- the leaderboard's ranking is the order of the median joint-RMS over the seeds,
  recomputed here from suite.csv alone;
- unknown arms, scenarios, controllers and bad counts: exit 2, one line.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from nsmc.cli import main
from nsmc.metrics import MetricContext, evaluate
from nsmc.sim import SimulationResult
from nsmc.studies.suite.conditions import (
    MultiSineDisturbance,
    StepDisturbance,
    initial_error,
    suite_condition,
)
from nsmc.studies.suite.run import (
    COLUMNS,
    Mode,
    arm_context,
    plan,
    run_done,
    run_suite,
)

pytest.importorskip("dask")
pytest.importorskip("pinocchio")

#: tiny runs, two seeds: one reference cycle of the Slotine-Li arm (1 s, compiled
#: engine, batches), a quarter of the UR5's (1 s, Pinocchio, Python engine)
TINY = Mode("test", seeds=2, cycles=1, min_duration=0.0, cycles_model_arms=0.25)
ARMS = ["slotine_li", "ur5"]
SCENARIOS = ["nominal", "step_disturbance"]
CONTROLLERS = ["pd", "nsmc_recommended"]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("suite") / "out"
    doc = run_suite(out, arms=ARMS, scenarios=SCENARIOS, controllers=CONTROLLERS, mode=TINY,
                    scheduler="synchronous", progress=False)
    return out, doc


def _csv(out):
    with open(out / "suite.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_csv_and_json_have_a_row_per_run_and_joint_with_the_config(small):
    out, doc = small
    n_runs = len(ARMS) * len(SCENARIOS) * len(CONTROLLERS) * TINY.seeds
    assert doc["n_runs"] == n_runs == doc["n_run_now"]
    rows = _csv(out)
    assert len(rows) == (2 + 6) * n_runs // 2  # joints of slotine_li, ur5
    need = {"arm", "scenario", "controller", "seed", "joint", "success", "rms_error",
            "worst_cycle_rms", "max_abs_error", "chattering_index", "saturation_fraction",
            "control_rms"}
    assert need <= set(rows[0])
    suite = json.loads((out / "suite.json").read_text())
    assert len(suite["rows"]) == len(rows)
    assert {(r["run_id"], r["joint"]) for r in suite["rows"]} == \
        {(r["run_id"], int(r["joint"])) for r in rows}
    for r in suite["runs"]:
        cfg = r["config"]
        assert cfg["arm"] == r["arm"] and cfg["controller"] == r["controller"]
        assert cfg["options"]["noise_seed"] == r["seed"] == cfg["seed"]
        assert len(cfg["initial_error"]) == len(r["joint_names"]) and cfg["controller_params"]
        assert r["executed_as"] == ("batch" if r["arm"] == "slotine_li" else "single")
    # the step scenario records its per-arm magnitude, scaled from the arm's peak torque
    step = next(r for r in suite["runs"] if r["scenario"] == "step_disturbance")
    peak = suite["arms"][step["arm"]]["peak_torque"]
    assert step["config"]["scenario_setup"]["amplitude_Nm"] == pytest.approx(
        [0.2 * p for p in peak], rel=1e-3)
    assert all(r["success"] for r in suite["runs"])
    assert all(math.isfinite(float(r["rms_error"])) for r in rows)


def test_saved_runs_recompute_the_rows(small):
    out, doc = small
    runs = doc["runs"]
    for r in runs[:: max(1, len(runs) // 5)]:  # a sample across arms and scenarios
        res = SimulationResult.load(out / "runs" / f"{r['id']}.npz")
        period = arm_context(r["arm"], TINY).period
        ctx = MetricContext(window=tuple(r["window"]), tau_max=np.asarray(r["tau_max"]),
                            period=period)
        values = evaluate(res, ctx, names=["rms_error", "max_abs_error", "chattering_index",
                                           "saturation_fraction", "control_rms"])
        point = json.loads((out / "points" / f"{r['id']}.json").read_text())
        for name, v in values.items():
            np.testing.assert_allclose(v, point["metrics"][name], rtol=1e-12, atol=0,
                                       err_msg=f"{r['id']} {name}")


def test_a_recorded_config_resimulated_gives_the_saved_run(small):
    """The batch of the compiled engine and a single run of the recorded config agree."""
    from nsmc.controllers.registry import build_controller
    from nsmc.plants.arms import arm
    from nsmc.sim import SimOptions, simulate

    out, doc = small
    r = next(x for x in doc["runs"] if x["controller"] == "nsmc_recommended"
             and x["scenario"] == "step_disturbance" and x["seed"] == 1
             and x["arm"] == "slotine_li")
    assert r["executed_as"] == "batch"
    cfg = r["config"]
    a = arm(cfg["arm"])
    plant, ref = a.make_plant(), a.make_reference()
    opts = {k: v for k, v in cfg["options"].items()
            if k not in ("disturbance", "change_time", "change_plant")}
    setup = suite_condition(cfg["scenario"]).apply(arm_context(cfg["arm"], TINY))
    c = build_controller(cfg["controller"], plant, opts["Ts"], reference=ref)
    again = simulate(plant, c, ref, cfg["duration"], initial_error=cfg["initial_error"],
                     seed=cfg["seed"], options=SimOptions(
                         **opts, disturbance=setup.options["disturbance"]))
    saved = SimulationResult.load(out / "runs" / f"{r['id']}.npz")
    np.testing.assert_allclose(again.q, saved.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(again.u, saved.u, rtol=0, atol=1e-9)


def test_the_leaderboard_order_is_the_budgeted_median_rms_from_the_csv(small):
    """Each cell's table, recomputed from suite.csv and the arms' limits alone: rows in
    budgeted order (within the effort budget by median RMS, then the others), the
    budget 10 x the chattering of the smoothest controller within 10 x the best RMS."""
    out, _ = small
    suite = json.loads((out / "suite.json").read_text())
    per_run: dict[tuple[str, str, str, str], list[tuple[float, float]]] = {}
    for row in _csv(out):
        tau = suite["arms"][row["arm"]]["tau_max"][int(row["joint"]) - 1]
        per_run.setdefault((row["arm"], row["scenario"], row["controller"], row["seed"]),
                           []).append((float(row["rms_error"]),
                                       float(row["chattering_index"]) / tau))
    cells: dict[tuple[str, str], dict[str, list[tuple[float, float]]]] = {}
    for (a, s, c, _), v in per_run.items():
        cells.setdefault((a, s), {}).setdefault(c, []).append(
            (math.sqrt(sum(x * x for x, _ in v) / len(v)), sum(y for _, y in v) / len(v)))
    text = (out / "leaderboard.md").read_text()
    assert suite["effort_budget"] == 10.0
    for (a, s), by in cells.items():
        med = {c: (float(np.median([x for x, _ in v])), float(np.median([y for _, y in v])))
               for c, v in by.items()}
        best = min(r for r, _ in med.values())
        budget = 10.0 * min(ch for r, ch in med.values() if r <= 10.0 * best)
        within = sorted((c for c in med if med[c][1] <= budget), key=lambda c: med[c])
        over = sorted((c for c in med if med[c][1] > budget), key=lambda c: med[c])
        section = text.split(f"### {a} / {s}\n")[1].split("###")[0]
        assert f"Effort budget {budget:.2g} 1/s" in section
        shown = [line.split("|")[3].strip().strip("*`").split("`")[0]
                 for line in section.splitlines()
                 if line.startswith("| ") and line.split("|")[1].strip().isdigit()]
        assert shown == within + over, (a, s)
        assert f"| {med[shown[0]][0]:.3g} |" in section
    assert "What NSMC (`nsmc_recommended`) wins and loses" in text
    assert "Summary of ranks over the standard arms" in text
    figures = {p.name for p in (out / "figures").glob("*.png")}
    kinds = ("box", "heatmap", "pareto", "learning")
    assert figures == {f"slotine_li_suite_{k}.png" for k in kinds} | {
        f"ur5_suite_{k}.png" for k in kinds[:3]}  # ur5's quarter cycle: no learning curve


def test_the_parquet_file_has_the_csv_rows_and_duckdb_reads_it(small):
    pq = pytest.importorskip("pyarrow.parquet")
    out, doc = small
    assert doc["parquet"] == "suite.parquet"
    table = pq.read_table(out / "suite.parquet")
    rows = _csv(out)
    assert table.column_names == list(rows[0])
    assert table.num_rows == len(rows)
    got = table.to_pylist()
    for want, have in zip(rows, got, strict=True):
        for k, v in want.items():
            h = have[k]
            if isinstance(h, float):
                assert h == float(v), k
            elif isinstance(h, bool):
                assert str(h) == v, k
            else:
                assert ("" if h is None else str(h)) == v, k
    duckdb = pytest.importorskip("duckdb")
    q = duckdb.sql(f"SELECT controller, median(rms_error) AS m FROM "
                   f"'{out / 'suite.parquet'}' WHERE arm = 'slotine_li' AND scenario = "
                   f"'nominal' GROUP BY controller ORDER BY controller").fetchall()
    want = {}
    for r in rows:
        if r["arm"] == "slotine_li" and r["scenario"] == "nominal":
            want.setdefault(r["controller"], []).append(float(r["rms_error"]))
    assert [(c, pytest.approx(float(np.median(v)))) for c, v in sorted(want.items())] == q


def test_the_html_leaderboard_is_self_contained_with_a_table_per_cell(small):
    import re

    out, _ = small
    page = (out / "leaderboard.html").read_text()
    assert page.startswith("<!doctype html>")
    # nothing fetched at view time: no external URL in any src or href
    refs = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert refs and all(r.startswith(("#", "data:")) for r in refs), refs
    assert "http://" not in page and "https://" not in page
    md = (out / "leaderboard.md").read_text()
    # every table of leaderboard.md is a sortable table of the page, a cell's among them
    assert page.count('<table class="sortable"') == md.count("\n|---")
    assert page.count("<th>budgeted rank</th>") == len(ARMS) * len(SCENARIOS)
    for a in ARMS:
        for s in SCENARIOS:
            assert f'id="{a.replace("_", "-")}-{s.replace("_", "-")}"' in page
    pngs = {p.name for p in (out / "figures").glob("*.png")}
    assert page.count('src="data:image/png;base64,') == len(pngs)


@pytest.mark.long
def test_a_killed_suite_resumes_exactly(tmp_path):
    """SIGKILL mid-run: the resumed suite runs only the runs without files, none twice;
    the finished runs' files are not rewritten."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "nsmc.cli", "suite", "--arms", "slotine_li",
           "--scenarios", "nominal,delay,ts_5ms,multisine_disturbance", "--controllers",
           "pd,smc_model_free,super_twisting,slotine_li", "--seeds", "2", "--quick",
           "--scheduler", "synchronous", "--no-progress", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    points = out / "points"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and len(list(points.glob("[!.]*.json"))) < 3:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {p.name: p.stat().st_mtime_ns for p in points.glob("[!.]*.json")}
    assert 3 <= len(before) < 32, "the kill came too late to test anything"
    doc = run_suite(out, arms=["slotine_li"],
                    scenarios=["nominal", "delay", "ts_5ms", "multisine_disturbance"],
                    controllers=["pd", "smc_model_free", "super_twisting", "slotine_li"],
                    mode=Mode("quick", seeds=2, cycles=2, min_duration=0.0, cycles_model_arms=0.5),
                    scheduler="synchronous", progress=False, figures=False)
    assert doc["n_runs"] == 32
    assert doc["n_run_now"] == 32 - len(before)
    assert len(list(points.glob("*.json"))) == 32
    assert len(list((out / "runs").glob("*.npz"))) == 32
    # what the killed writers left half-written is gone: no temp file stays behind
    assert not list(points.glob(".tmp-*")) and not list((out / "runs").glob(".tmp-*"))
    after = {p.name: p.stat().st_mtime_ns for p in points.glob("*.json")}
    assert all(after[n] == t for n, t in before.items())
    ids = [r["id"] for r in doc["runs"]]
    assert len(ids) == len(set(ids)) == 32
    assert all(run_done(out, i) for i in ids)


def test_not_applicable_cells_name_their_reason(tmp_path):
    """The Slotine-Li arm has no friction: friction_x2 is not applicable to it; a
    model-only scenario is run by model-based controllers only."""
    p = plan(["slotine_li"], ["friction_x2", "model_plus30"], ["pd", "computed_torque"],
             TINY)
    reasons = {(n["scenario"], n["controller"]): n["reason"] for n in p.not_applicable}
    assert "no friction" in reasons[("friction_x2", "pd")]
    assert "nominal run stands" in reasons[("model_plus30", "pd")]
    assert [(c["scenario"], c["controller"]) for c in p.cells] == \
        [("model_plus30", "computed_torque")]


def test_disturbances_and_initial_errors():
    d = MultiSineDisturbance([1.0, 0.5])
    for t in (0.0, 0.3, 2.0):
        np.testing.assert_allclose(d(t), np.array([1.0, 0.5]) * (
            2 + 2 * math.sin(3 * t) + math.sin(5 * t)), rtol=1e-15)
    s = StepDisturbance([2.0, 1.0], start=1.5)
    assert np.all(s(1.49) == 0) and np.all(s(1.5) == [2.0, 1.0])
    e = np.stack([initial_error(sd, 7) for sd in range(50)])
    assert np.all(np.abs(e) <= 0.1) and len({tuple(x) for x in e}) == 50
    np.testing.assert_array_equal(initial_error(3, 7), initial_error(3, 7))


@pytest.mark.parametrize("argv, field", [
    (["--arms", "nope"], "--arms"),
    (["--scenarios", "nominal,earthquake"], "--scenarios"),
    (["--controllers", "pd,magic"], "--controllers"),
    (["--seeds", "0"], "--seeds"),
    (["--workers", "0"], "--workers"),
    (["--scheduler", "nowhere"], "--scheduler"),
    (["--effort-budget", "0.5"], "--effort-budget"),
    (["--effort-budget", "nan"], "--effort-budget"),
    (["--arms", "paper,population:0"], "--arms"),
    (["--arms", "population:two"], "--arms"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, field):
    out = tmp_path / "o"
    code = main(["suite", "--out", str(out), "--no-progress", *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and field in err[0], err
    assert not out.exists()


def test_columns_are_registered_metrics():
    from nsmc.metrics import METRICS

    assert set(COLUMNS.values()) <= set(METRICS)


def test_the_docs_block_takes_the_leaderboard_verbatim(small):
    from nsmc.studies.suite.report import BEGIN, END, insert_leaderboard

    out, _ = small
    board = (out / "leaderboard.md").read_text()
    doc = f"# Title\n\nintro\n\n{BEGIN}\nold text\n{END}\n\nafter\n"
    new = insert_leaderboard(board, doc)
    assert "old text" not in new and new.startswith("# Title") and new.endswith("after\n")
    block = new.split(BEGIN)[1].split(END)[0]
    assert "## nsmc suite leaderboard" in block and "\n# " not in block
    assert "### Summary of ranks" in block and "figures/" not in block
    with pytest.raises(ValueError):
        insert_leaderboard(board, "no markers")


def test_a_distributed_scheduler_gives_the_same_rows(small, tmp_path):
    distributed = pytest.importorskip("distributed")
    out, doc = small
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        res = run_suite(tmp_path / "d", arms=["slotine_li"], scenarios=SCENARIOS,
                        controllers=CONTROLLERS, mode=TINY,
                        scheduler=cluster.scheduler_address, progress=True, figures=False)
    assert res["n_runs"] == res["n_run_now"] == 8
    mine = {r["id"]: r for r in res["runs"]}
    for r in doc["runs"]:
        if r["id"] in mine:
            assert json.loads((tmp_path / "d" / "points" / f"{r['id']}.json").read_text()
                              )["metrics"] == json.loads(
                (out / "points" / f"{r['id']}.json").read_text())["metrics"]
    assert len(mine) == 8 and all(i in {r["id"] for r in doc["runs"]} for i in mine)


def test_a_damaged_point_file_is_run_again(tmp_path):
    kw = dict(arms=["slotine_li"], scenarios=["nominal"], controllers=["pd"], mode=TINY,
              scheduler="synchronous", progress=False, figures=False)
    first = run_suite(tmp_path / "s", **kw)
    files = sorted((tmp_path / "s" / "points").glob("*.json"))
    sound = files[1].read_text()
    files[0].write_text('{"id": ')
    again = run_suite(tmp_path / "s", **kw)
    assert again["n_run_now"] == 1 and again["n_runs"] == 2
    assert files[1].read_text() == sound
    assert again["rows"] == first["rows"]


def test_temp_files_a_killed_suite_left_are_removed_on_resume(tmp_path):
    kw = dict(arms=["slotine_li"], scenarios=["nominal"], controllers=["pd"], mode=TINY,
              scheduler="synchronous", progress=False, figures=False)
    run_suite(tmp_path / "s", **kw)
    left = [tmp_path / "s" / "points" / ".tmp-abc.json", tmp_path / "s" / "runs" / ".tmp-x.npz"]
    for f in left:
        f.write_bytes(b"half")
    finished = {f: f.read_bytes() for f in (tmp_path / "s" / "runs").glob("[!.]*.npz")}
    again = run_suite(tmp_path / "s", **kw)
    assert again["n_run_now"] == 0
    assert not any(f.exists() for f in left)
    assert finished and all(f.read_bytes() == b for f, b in finished.items())


def test_a_second_suite_into_a_running_ones_folder_is_refused(tmp_path):
    from nsmc.errors import ConfigError
    from nsmc.experiments.parallel import folder_lock

    out = tmp_path / "o"
    out.mkdir()
    with folder_lock(out, "suite"), pytest.raises(ConfigError) as exc:
        run_suite(out, arms=["slotine_li"], scenarios=["nominal"], controllers=["pd"],
                  mode=TINY, scheduler="synchronous", progress=False)
    assert exc.value.field == "--out" and "no other suite" in exc.value.allowed
    assert not list(out.glob("points/*.json"))


def test_an_unreachable_scheduler_is_one_line_and_writes_nothing(tmp_path, capsys,
                                                                 monkeypatch):
    from nsmc.experiments import parallel

    monkeypatch.setattr(parallel, "SCHEDULER_TIMEOUT", 1.0)
    out = tmp_path / "o"
    code = main(["suite", "--arms", "slotine_li", "--scenarios", "nominal", "--controllers",
                 "pd", "--scheduler", "tcp://127.0.0.1:9", "--no-progress", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "reachable Dask scheduler" in err[0]
    assert not out.exists()


def test_noise_levant_sizes_one_bound_per_joint_and_a_suite_without_nominal_draws(tmp_path):
    ctx = arm_context("slotine_li", TINY)
    L = suite_condition("noise_levant").apply(ctx).options["levant_lipschitz"]
    q0 = ctx.reference.evaluate(np.zeros(1))[0][0]
    rows = np.abs(np.linalg.inv(ctx.plant.mass_matrix(q0))) @ np.asarray(ctx.plant.tau_max)
    np.testing.assert_allclose(L, rows, rtol=1e-3)  # 4 significant digits are recorded
    assert max(L) > 1.5 * min(L)  # one bound for both would be the larger one for each
    out = tmp_path / "out"
    run_suite(out, arms=["slotine_li"], scenarios=["noise_levant"], controllers=["pd"],
              mode=TINY, scheduler="synchronous", progress=False)
    assert list((out / "figures").glob("*pareto*.png"))
    rec = json.loads(next((out / "points").glob("*.json")).read_text())
    assert rec["config"]["options"]["levant_lipschitz"] == L
