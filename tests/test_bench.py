"""The benchmark harness in benchmarks/ (not part of the package): its command line,
helpers and worker protocol. No wall-clock limits are asserted."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from nsmc.cli import main as nsmc_main

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks" / "bench.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("nsmc_bench_harness", BENCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # puts benchmarks/ on sys.path for its siblings
    return module


@pytest.fixture(scope="module")
def bm(bench):
    import bench_measure

    return bench_measure


def test_the_package_no_longer_ships_the_harness(capsys):
    assert importlib.util.find_spec("nsmc.bench") is None
    with pytest.raises(SystemExit) as exc:
        nsmc_main(["bench"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "invalid choice: 'bench'" in err[0]


@pytest.mark.parametrize(("argv", "field"), [
    (["--repeats", "0"], "--repeats"),
    (["--compare-with", "{tmp}"], "--compare-with"),
    (["--compare-with", "{src}", "--src", "{tmp}/nope"], "--src"),
    (["--compare-with", "{src}", "--cold-repeats", "-1"], "--cold-repeats"),
    (["--src", "{src}"], "--src"),
    (["--json", "{tmp}"], "--json"),
])
def test_bad_options_are_one_line_and_exit_2(bench, bm, argv, field, tmp_path, capsys):
    src = Path(bm.nsmc_info()["nsmc_file"]).parents[1]
    args = [a.format(tmp=tmp_path, src=src) for a in argv]
    with pytest.raises(SystemExit) as exc:
        bench.main(args)
    assert exc.value.code == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"bench: error: {field}"), err[0]
    assert "Traceback" not in captured.err + captured.out


def test_batch_fields_from_a_dict_or_an_object(bm):
    status = np.zeros(3, dtype=np.int64)
    assert bm.field({"status": status}, "status") is status
    assert bm.field(SimpleNamespace(status=status), "status") is status


def test_opensmc_link_parameters_give_the_paper_arms_inertia(bm):
    from nsmc.plants import TwoLinkArm

    arm = TwoLinkArm.paper()
    p = bm.opensmc_arm_parameters(arm.params)
    for q2 in np.linspace(-np.pi, np.pi, 5):
        c = np.cos(q2)
        m12 = p["m2"] * (p["lc2"] ** 2 + p["l1"] * p["lc2"] * c) + p["I2"]
        M = np.array([[p["m1"] * p["lc1"] ** 2 + p["I1"] + p["I2"] + p["m2"] * (
            p["l1"] ** 2 + p["lc2"] ** 2 + 2 * p["l1"] * p["lc2"] * c), m12],
            [m12, p["m2"] * p["lc2"] ** 2 + p["I2"]]])
        np.testing.assert_allclose(M, arm.mass_matrix(np.array([0.0, q2])), rtol=1e-12)
    assert p["g"] == 0.0 and p["b1"] == float(arm.params.viscous[0])


def test_subprocess_paths_are_absolute(bm, tmp_path, monkeypatch):
    """The nsmc subprocesses run in a scratch folder: relative paths must not leak."""
    monkeypatch.chdir(tmp_path)
    env = bm.cli_env("src", "cache")
    assert env["PYTHONPATH"] == str(tmp_path / "src")
    assert env["NUMBA_CACHE_DIR"] == str(tmp_path / "cache")
    assert "NUMBA_CACHE_DIR" not in bm.cli_env("src", None) or \
        bm.cli_env("src", None)["NUMBA_CACHE_DIR"] == os.environ["NUMBA_CACHE_DIR"]


def test_json_is_written_atomically(bench, tmp_path):
    out = tmp_path / "deeper" / "bench.json"
    bench.write_json(out, {"a": 1})
    bench.write_json(out, {"a": [1.5, None]})
    assert json.loads(out.read_text()) == {"a": [1.5, None]}
    assert [p.name for p in out.parent.iterdir()] == ["bench.json"]  # no temp left


def test_worker_imports_nsmc_from_its_tree_and_reports_errors(bench, bm, tmp_path):
    import bench_compare

    src = Path(bm.nsmc_info()["nsmc_file"]).parents[1]
    w = bench_compare.Worker("new", src, tmp_path / "cache", tmp_path / "worker.log")
    try:
        hello = w.call("hello")
        assert Path(hello["nsmc_file"]).is_relative_to(src)
        assert hello["numba_cache_dir"] == str(tmp_path / "cache")
        with pytest.raises(RuntimeError, match="KeyError"):
            w.call("no_such_op")
        assert w.call("hello")["pid"] == hello["pid"]  # still serving
        if hasattr(os, "sched_getaffinity"):  # a call pinned to one CPU
            assert w.call("hello", cpu=min(os.sched_getaffinity(0)))["pid"] == hello["pid"]
    finally:
        w.close()
    assert w.proc.returncode == 0


def test_comparison_table_names_both_trees_and_every_figure(bench):
    import bench_compare

    fig = bench_compare._summary({"old": [2.0, 4.0, 3.0], "new": [3.0, 4.0, 3.3]}, False, "s")
    assert fig["ratio_new_over_old"] == pytest.approx(3.3 / 3.0)
    assert fig["pair_ratios"] == pytest.approx([1.5, 1.0, 1.1])
    assert (fig["pair_ratio_min"], fig["pair_ratio_max"]) == (1.0, 1.5)
    doc = {"trees": {k: {"src": f"/x/{k}/src", "commit": "0123456789abc",
                         "src_modified": k == "new"} for k in ("old", "new")},
           "figures": {"closed_loop_s": fig}, "details": {"repeats": 3, "cold_repeats": 0}}
    table = bench_compare.format_table(doc)
    assert "/x/old/src (0123456789)" in table and "+modified" in table
    assert "closed_loop_s" in table and "1.100" in table


@pytest.mark.slow
def test_self_comparison_runs_end_to_end(bm, tmp_path):
    src = Path(bm.nsmc_info()["nsmc_file"]).parents[1]
    out = tmp_path / "compare.json"
    proc = subprocess.run(
        [sys.executable, str(BENCH), "--compare-with", str(src), "--src", str(src),
         "--quick", "--repeats", "1", "--cold-repeats", "1", "--json", str(out)],
        capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads(out.read_text())
    assert set(doc["figures"]) == {"closed_loop_s", "step_us.paper_rate",
                                   "step_us.recommended", "batch_runs_per_s",
                                   "cold_start_s.empty", "cold_start_s.warm"}
    for fig in doc["figures"].values():
        assert fig["ratio_new_over_old"] > 0
    assert "new/old" in proc.stdout
    assert not list(tmp_path.glob(".bench-*"))  # scratch removed
