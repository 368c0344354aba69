"""The ``nsmc`` command: ``nsmc reproduce --quick`` end to end, help, and bad options.

A single ``--quick`` run (in a temp folder) is shared by the end-to-end tests.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from nsmc import metrics as mt
from nsmc.cli import main
from nsmc.sim import SimulationResult
from nsmc.studies.paper.preset import (
    DEFAULT_CONTROLLERS,
    NSMC_VARIANTS,
    QUICK_DURATION,
    ROBUSTNESS_CONTROLLERS,
    PaperScenario,
)

FIGURES = ("fig07_reference.png", "fig08_errors.png", "fig09_phase_base.png",
           "fig10_phase_elbow.png", "fig11_G_lambda.png", "fig12_G_velocity.png",
           "fig13_K_diagonal.png", "fig14_K_offdiagonal.png", "fig15_slope_S_e.png",
           "fig16_K11_S1.png", "fig17_control.png", "fig18_equivalent_control.png",
           "compare_errors.png", "compare_control.png")
CONTROLLER_KEYS = ("success", "message", "rms_error", "max_abs_error", "chattering_index",
                   "hf_power_ratio", "control_rms", "saturation_fraction", "reaching_time",
                   "ueq_relative_error", "ueq_correlation")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _run_cli(argv, capsys):
    """Call nsmc.cli.main; return (exit status, stdout, stderr)."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse errors and --help exit through SystemExit
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    code = main(["reproduce", "--quick", "--out", str(out), "--no-progress"])
    return code, out


def test_quick_run_succeeds(quick):
    code, out = quick
    assert code == 0
    assert (out / "report.md").is_file()


def test_metrics_json_shape(quick):
    _, out = quick
    doc = json.loads((out / "metrics.json").read_text(),
                     parse_constant=lambda s: pytest.fail(f"non-JSON constant {s}"))
    assert set(doc) == {"nsmc_version", "scenario", "window", "controllers", "claims"}
    assert isinstance(doc["nsmc_version"], str) and doc["nsmc_version"]
    assert doc["scenario"]["duration"] == QUICK_DURATION
    assert doc["window"] == {"final": [4.0, 8.0]}
    assert list(doc["controllers"]) == list(DEFAULT_CONTROLLERS)
    for name, c in doc["controllers"].items():
        for k in CONTROLLER_KEYS:
            assert k in c, (name, k)
        assert c["success"] is True and c["message"] == ""
        for k in CONTROLLER_KEYS[2:]:
            assert isinstance(c[k], list) and len(c[k]) == 2, (name, k)
            assert all(x is None or isinstance(x, float | int) for x in c[k])
    assert doc["controllers"]["pd_bandwidth"]["ueq_correlation"] == [None, None]
    ids = {(c["id"], c.get("controller")) for c in doc["claims"]}
    for v in NSMC_VARIANTS:
        assert {(f"C{i}", v) for i in range(1, 7)} <= ids
    for c in doc["claims"]:
        assert {"id", "text", "holds", "measured"} <= set(c)
        assert isinstance(c["holds"], bool)
    for c in doc["claims"]:
        if c["id"] == "C3":
            assert c["measured"] == {"needs_model": False, "model_hyperparameters": []}


def test_metrics_json_agrees_with_the_saved_runs(quick):
    _, out = quick
    doc = json.loads((out / "metrics.json").read_text())
    w = tuple(doc["window"]["final"])
    for name in DEFAULT_CONTROLLERS:
        r = SimulationResult.load(out / "runs" / f"{name}.npz")
        c = doc["controllers"][name]
        np.testing.assert_allclose(c["rms_error"], mt.rms_error(r, w), rtol=1e-12)
        np.testing.assert_allclose(c["control_rms"], mt.control_rms(r, w), rtol=1e-12)


def test_every_figure_written(quick):
    _, out = quick
    for f in FIGURES:
        p = out / f
        assert p.is_file(), f
        data = p.read_bytes()
        assert len(data) > 10_000 and data[:8] == PNG_MAGIC, f
    assert not list(out.glob(".tmp-*")), "temp files left behind"


def test_metrics_csv_rows(quick):
    _, out = quick
    with open(out / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(DEFAULT_CONTROLLERS) * 2
    assert {(r["controller"], r["joint"]) for r in rows} == {
        (n, j) for n in DEFAULT_CONTROLLERS for j in ("base", "elbow")}
    doc = json.loads((out / "metrics.json").read_text())
    for r in rows:
        j = 0 if r["joint"] == "base" else 1
        assert float(r["rms_error"]) == doc["controllers"][r["controller"]]["rms_error"][j]


def test_runs_load_back(quick):
    _, out = quick
    names = [f"{n}.npz" for n in DEFAULT_CONTROLLERS]
    names += [f"{n}_payload.npz" for n in ROBUSTNESS_CONTROLLERS]
    assert sorted(p.name for p in (out / "runs").glob("*.npz")) == sorted(names)
    sc = PaperScenario(duration=QUICK_DURATION)
    for n in names:
        r = SimulationResult.load(out / "runs" / n)
        assert r.success and r.t.size == round(QUICK_DURATION / sc.Ts)
        assert r.q.shape == (r.t.size, 2) and r.diagnostics["K"].shape == (r.t.size, 2, 2)
        if n.endswith("_payload.npz"):
            assert r.params["options"]["change_time"] == sc.change_time


def test_report_md(quick):
    _, out = quick
    md = (out / "report.md").read_text()
    doc = json.loads((out / "metrics.json").read_text())
    for c in doc["claims"]:
        verdict = "PASS" if c["holds"] else "FAIL"
        assert f"**{c['id']} (`{c['controller']}`): {verdict}.**" in md
    for f in FIGURES:
        assert f"]({f})" in md
    assert "Wall time of the whole reproduction:" in md
    assert "`nsmc_recommended` run" in md


def test_top_level_help(capsys):
    code, out, _ = _run_cli(["--help"], capsys)
    assert code == 0 and "reproduce" in out


def test_reproduce_help_explains_every_option(capsys):
    code, out, _ = _run_cli(["reproduce", "--help"], capsys)
    assert code == 0
    for opt in ("--out", "--duration", "--seed", "--controllers", "--quick"):
        assert opt in out
    for name in DEFAULT_CONTROLLERS:
        assert name in out


@pytest.mark.parametrize("argv, words", [
    (["--controllers", "nsmc,fuzzy"], ["--controllers", "'nsmc,fuzzy'", "nsmc_recommended",
                                        "smc_model_free"]),
    (["--controllers", ""], ["--controllers"]),
    (["--duration", "-5"], ["--duration", "-5"]),
    (["--duration", "3"], ["--duration", ">= 8"]),
    (["--duration", "nan"], ["--duration"]),
    (["--duration", "abc"], ["--duration", "abc"]),
    (["--seed", "-1"], ["--seed"]),
    (["--nominal-scale", "0"], ["--nominal-scale"]),
    (["--bogus"], ["--bogus"]),
])
def test_bad_options_exit_2_with_one_line(argv, words, capsys, tmp_path):
    code, out, err = _run_cli(["reproduce", "--out", str(tmp_path / "o"), *argv], capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)
    assert not (tmp_path / "o").exists()  # nothing was run or written


def test_out_is_a_file(capsys, tmp_path):
    f = tmp_path / "taken"
    f.write_text("x")
    code, _, err = _run_cli(["reproduce", "--quick", "--out", str(f)], capsys)
    assert code == 2 and "--out" in err and err.count("\n") == 1


def test_installed_command(tmp_path):
    """The real entry point: help exits 0, a bad option exits 2 with one line."""
    cmd = [sys.executable, "-m", "nsmc.cli"]
    ok = subprocess.run([*cmd, "reproduce", "--help"], capture_output=True, text=True,
                        timeout=120)
    assert ok.returncode == 0 and "--controllers" in ok.stdout
    bad = subprocess.run([*cmd, "reproduce", "--controllers", "nope", "--out",
                          str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr
    assert "--controllers" in bad.stderr
