"""Bad input from the command line: one line naming the field, exit status 2, nothing
written; a simulation that fails is reported (exit 1) with its files still written; the
final-cycle window is one rule for every command."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from nsmc import metrics
from nsmc.cli import main
from nsmc.controllers import NSMC
from nsmc.experiments.run_config import final_window
from nsmc.plants import TwoLinkArm
from nsmc.scenario.config import scenario_from_dict
from nsmc.sim import SimOptions, SimulationResult, simulate
from nsmc.studies.paper.open_points import run_study
from nsmc.studies.paper.preset import PaperScenario
from nsmc.trajectories import final_cycle, paper_reference

SHORT = "[run]\nduration = 8.0\n"

# (id, config text or None, arguments after the subcommand's CONFIG, field named)
# "{cfg}" stands for the config file, "{out}" for an output folder that must not appear.
CASES = [
    # controller values: non-numeric scalars, ragged lists, strings for numbers
    ("nsmc-mu-string", '[controller]\nmu = "abc"\n' + SHORT, ["run", "{cfg}", "--out", "{out}"],
     "controller.mu"),
    ("nsmc-G-ragged", "[controller]\nG_init = [[1, 2], [3]]\n" + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "controller.G_init"),
    ("nsmc-Ts-quoted", '[controller]\nTs = "0.002"\n' + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "controller.Ts"),
    ("nsmc-flag-string", '[controller]\nnn1_bias = "yes"\n' + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "controller.nn1_bias"),
    ("nsmc-input-max", '[controller]\ninput_max = "x"\n' + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "controller.input_max"),
    ("controller-unknown-key", "[controller]\nmuu = 0.1\n" + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "controller.muu"),
    ("controller-n-joints", "[controller]\nn_joints = 3\n" + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "controller.n_joints"),
    ("pd-Kp-string", '[controller]\nkind = "pd"\nKp = "x"\n' + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "controller.Kp"),
    ("pd-Kd-mixed", '[controller]\nkind = "pd"\nKd = [1.0, "x"]\n' + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "controller.Kd"),
    ("ct-Kp-string", '[controller]\nkind = "computed_torque"\nKp = "x"\n' + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "controller.Kp"),
    ("ct-Kp-negative", '[controller]\nkind = "computed_torque"\nKp = -1.0\n' + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "controller.Kp"),
    ("smc-phi-string", '[controller]\nkind = "smc"\nphi = "x"\n' + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "controller.phi"),
    ("smc-switching-list", '[controller]\nkind = "smc"\nswitching = ["sign"]\n' + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "controller.switching"),
    ("smc-G-ragged", '[controller]\nkind = "smc"\nG = [[20, 0, 1], [0, 20, 0, 1]]\n' + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "controller.G"),
    ("nominal-scale", '[controller]\nkind = "smc"\nnominal_scale = -1.0\n' + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "controller.nominal_scale"),
    # references
    ("sinusoid-amplitude", '[reference]\nkind = "sinusoid"\namplitude = ["a", "b"]\n'
     "frequency = [1.0, 1.0]\n" + SHORT, ["run", "{cfg}", "--out", "{out}"],
     "reference.amplitude"),
    ("quintic-move-time", '[reference]\nkind = "quintic"\nwaypoints = [[0, 0], [1, 1]]\n'
     'move_time = "x"\n' + SHORT, ["run", "{cfg}", "--out", "{out}"], "reference.move_time"),
    ("quintic-typo", '[reference]\nkind = "quintic"\nwaypoints = [[0, 0], [1, 1]]\n'
     "dwel = 1.0\n" + SHORT, ["run", "{cfg}", "--out", "{out}"], "reference.dwel"),
    ("table-periodic", '[reference]\nkind = "table"\nt = [0.0, 1.0]\nq = [[0, 0], [0, 0]]\n'
     'periodic = "no"\n' + SHORT, ["run", "{cfg}", "--out", "{out}"], "reference.periodic"),
    # plant, change, sim, run
    ("plant-viscous", "[plant]\nviscous = 5.0\n" + SHORT, ["run", "{cfg}", "--out", "{out}"],
     "plant.viscous"),
    ("plant-p1-string", '[plant]\np1 = "heavy"\n' + SHORT, ["run", "{cfg}", "--out", "{out}"],
     "plant.p1"),
    ("change-payload", "[change]\ntime = 1.0\npayload = -5.0\n" + SHORT,
     ["run", "{cfg}", "--out", "{out}"], "change.payload"),
    ("sim-noise-seed", "[sim]\nnoise_seed = -1\n" + SHORT, ["run", "{cfg}", "--out", "{out}"],
     "sim.noise_seed"),
    ("sim-flag-string", '[sim]\ndelay = "no"\n' + SHORT, ["run", "{cfg}", "--out", "{out}"],
     "sim.delay"),
    ("run-seed", "[run]\nseed = -3\n", ["run", "{cfg}", "--out", "{out}"], "run.seed"),
    ("run-duration-inf", "[run]\nduration = inf\n", ["run", "{cfg}", "--out", "{out}"],
     "run.duration"),
    ("section-not-table", "controller = 5\n" + SHORT, ["run", "{cfg}", "--out", "{out}"],
     "controller"),
    ("run-missing-config", None, ["run", "{tmp}/missing.toml", "--out", "{out}"], "CONFIG"),
    # sweeps: every point validated before any folder is made
    ("sweep-bad-point", '[run]\nduration = 8.0\n[sweep]\n"controller.mu" = [0.1, "x"]\n',
     ["sweep", "{cfg}", "--out", "{out}", "--scheduler", "synchronous", "--no-progress"],
     "controller.mu"),
    ("sweep-not-a-list", '[run]\nduration = 8.0\n[sweep]\n"controller.mu" = 0.1\n',
     ["sweep", "{cfg}", "--out", "{out}", "--scheduler", "synchronous", "--no-progress"],
     "sweep.controller.mu"),
    ("sweep-scheduler", '[run]\nduration = 8.0\n[sweep]\n"controller.mu" = [0.1]\n',
     ["sweep", "{cfg}", "--out", "{out}", "--scheduler", "carrier-pigeon"], "--scheduler"),
    # study and reproduce options
    ("study-seed", None, ["study", "--seed", "-1", "--duration", "8", "--out", "{out}"],
     "--seed"),
    ("study-duration-nan", None, ["study", "--duration", "nan", "--out", "{out}"],
     "--duration"),
    ("study-duration-inf", None, ["study", "--duration", "inf", "--out", "{out}"],
     "--duration"),
    ("study-duration-short", None, ["study", "--duration", "7.9", "--out", "{out}"],
     "--duration"),
    ("study-variant", None, ["study", "--variants", "faithful,nope", "--out", "{out}"],
     "--variants"),
    ("reproduce-seed", None, ["reproduce", "--seed", "-1", "--out", "{out}"], "--seed"),
    ("reproduce-duration", None, ["reproduce", "--duration", "-1", "--out", "{out}"],
     "--duration"),
    ("reproduce-controllers", None, ["reproduce", "--controllers", "nope", "--out", "{out}"],
     "--controllers"),
]


@pytest.mark.parametrize(("text", "args", "field"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_naming_the_field_and_exit_2(text, args, field, tmp_path,
                                                            capsys):
    cfg, out = tmp_path / "bad.toml", tmp_path / "out"
    if text is not None:
        cfg.write_text(text)
    argv = [a.format(cfg=cfg, out=out, tmp=tmp_path) for a in args]
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"nsmc: error: {field} = "), err[0]
    assert "Traceback" not in captured.err + captured.out
    assert not out.exists()  # validated before anything is written


def test_failed_run_reports_the_failure_and_still_writes_its_files(tmp_path, capsys):
    """A run that diverges before the final window: exit 1, the reason on stderr, no
    traceback, metrics.json / report.md / the run written, RMS left empty."""
    cfg = tmp_path / "diverges.toml"
    cfg.write_text("[sim]\nmax_position = 0.01\n[run]\nduration = 8.0\n"
                   "initial_error = [0.1, 0.1]\n")
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--no-progress"]) == 1
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err + captured.out
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("nsmc run: simulation failed: "), err
    assert "FAILED" in captured.out and "RMS" not in captured.out
    doc = json.loads((out / "metrics.json").read_text())
    entry = doc["controllers"]["nsmc"]
    run = SimulationResult.load(out / "runs" / "diverges.npz")
    # the saved run, the metrics file and the message on stderr tell the same story
    assert not run.success and entry["success"] is False
    assert entry["message"] == run.message and run.message in err[0]
    assert run.t[-1] < doc["window"]["final"][0]  # stopped before the final window
    assert entry["rms_error"] == [None, None]
    report = (out / "report.md").read_text()
    assert "FAILED: " + run.message in report
    assert "No metrics" in report
    assert (out / "metrics.csv").stat().st_size > 0


def test_study_end_to_end_writes_the_requested_rows(tmp_path, capsys):
    out = tmp_path / "study"
    assert main(["study", "--duration", "8", "--variants", "faithful,recommended",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    study = json.loads((out / "study.json").read_text())
    # the two comparison references, then the requested variants in order
    assert list(study["rows"]) == ["nsmc_recommended_model_free", "smc_sign", "faithful",
                                   "recommended"]
    assert study["window"] == [4.0, 8.0] and study["duration"] == 8.0
    mf = np.asarray(study["rows"]["nsmc_recommended_model_free"]["rms_error"])
    for name, row in study["rows"].items():
        assert row["success"], (name, row["message"])
        rms = np.asarray(row["rms_error"])
        assert rms.shape == (2,) and np.all(np.isfinite(rms)) and np.all(rms > 0)
        np.testing.assert_allclose(row["rms_ratio_vs_model_free"], rms / mf, rtol=1e-12)
    md = (out / "study.md").read_text()
    for name, row in study["rows"].items():
        line = next(x for x in md.splitlines() if x.startswith(f"| {name} |"))
        # the table shows the JSON's RMS in mrad to three decimals
        assert f"{1e3 * row['rms_error'][0]:.3f} / {1e3 * row['rms_error'][1]:.3f}" in line


def test_study_measures_the_last_full_cycle_when_duration_is_not_a_multiple():
    """At 9 s (period 4 s) the final cycle is [4, 8), not [5, 9); the study's RMS is the
    one of an independent run over that window."""
    study = run_study(9.0, ["faithful"], seed=0, progress=False)
    assert study["window"] == [4.0, 8.0]
    r = simulate(TwoLinkArm.paper(), NSMC.paper(), paper_reference(), 9.0,
                 options=SimOptions(), initial_error=(0.1, 0.1), seed=0)
    np.testing.assert_allclose(study["rows"]["faithful"]["rms_error"],
                               metrics.rms_error(r, (4.0, 8.0)), rtol=1e-12)


@pytest.mark.parametrize(("period", "t_end", "window"), [
    (4.0, 8.0, (4.0, 8.0)),
    (4.0, 9.0, (4.0, 8.0)),
    (4.0, 11.999, (4.0, 8.0)),
    (4.0, 4.0, (0.0, 4.0)),
    (0.1, 0.3, (0.2, 0.3)),  # 0.3 / 0.1 = 2.9999999999999996: still three cycles
    (4.0, 3.0, (2.4, 3.0)),  # no full cycle: the last 20 %
    (math.inf, 10.0, (8.0, 10.0)),  # a reference that does not repeat
])
def test_final_cycle(period, t_end, window):
    np.testing.assert_allclose(final_cycle(period, t_end), window, rtol=0, atol=1e-12)


@pytest.mark.parametrize("duration", [8.0, 10.0, 13.0, 20.0])
def test_one_final_window_rule_for_run_reproduce_and_study(duration):
    sc = scenario_from_dict({"run": {"duration": duration}})
    paper = PaperScenario(duration=duration)
    assert final_window(sc, duration) == paper.final_window() == final_cycle(4.0, duration)
    t0, t1 = paper.final_window()
    assert t1 - t0 == paper.period and t1 <= duration < t1 + paper.period


@pytest.mark.parametrize("cls, n_joints", [("NSMC", "x"), ("PD", 2.5)])
def test_library_reset_validates_n_joints_first(cls, n_joints):
    """Through the library API too, a bad joint count is a ConfigError naming the field."""
    import nsmc.controllers
    from nsmc.errors import ConfigError

    with pytest.raises(ConfigError) as exc:
        getattr(nsmc.controllers, cls)(n_joints=n_joints).reset(0)
    assert exc.value.field.endswith(".n_joints")


# --- filesystem errors: one line naming the path, exit 2 -------------------------------------
def _one_line_exit_2(argv, capsys, fragment):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("nsmc: error: ") and fragment in err[0], err


def test_output_below_a_file_is_one_line(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[run]\nduration = 8.0\n")
    (tmp_path / "afile").write_text("x")
    _one_line_exit_2(["run", str(cfg), "--out", str(tmp_path / "afile" / "sub"),
                      "--no-progress"], capsys, "afile")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_unwritable_output_folder_is_one_line(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[run]\nduration = 8.0\n")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        _one_line_exit_2(["run", str(cfg), "--out", str(locked / "o"), "--no-progress"],
                         capsys, "locked")
    finally:
        locked.chmod(0o700)


def test_config_not_utf8_is_one_line(tmp_path, capsys):
    cfg = tmp_path / "latin1.toml"
    cfg.write_bytes("[run]\n# caf\xe9\nduration = 8.0\n".encode("latin-1"))
    _one_line_exit_2(["run", str(cfg), "--out", str(tmp_path / "o")], capsys, "UTF-8")


def test_config_that_is_a_folder_is_one_line(tmp_path, capsys):
    _one_line_exit_2(["run", str(tmp_path), "--out", str(tmp_path / "o")], capsys, "CONFIG")


# --- resource limits: refused before anything is allocated ------------------------------------
@pytest.mark.parametrize(("text", "fragment"), [
    ("[run]\nduration = 1e12\n", "GiB"),
    ("[sim]\nTs = 1e-12\n[run]\nduration = 8.0\n", "GiB"),
    ("[sim]\nsubsteps = 1000000000\n[run]\nduration = 8.0\n", "integration steps"),
    ("[run]\nduration = nan\n", "duration"),
])
def test_runs_beyond_the_limits_are_refused_with_the_estimate(tmp_path, capsys, text,
                                                              fragment):
    cfg = tmp_path / "big.toml"
    cfg.write_text(text)
    _one_line_exit_2(["run", str(cfg), "--out", str(tmp_path / "o"), "--no-progress"],
                     capsys, fragment)
    assert not (tmp_path / "o").exists()


def test_reproduce_beyond_the_limits_is_refused(tmp_path, capsys):
    _one_line_exit_2(["reproduce", "--duration", "1e12", "--out", str(tmp_path / "o"),
                      "--no-progress"], capsys, "duration")


# --- input that used to be accepted silently ---------------------------------------------------
@pytest.mark.parametrize(("text", "field"), [
    ("[run]\nduration = 8.0\ninitial_error = [0.1]\n", "run.initial_error"),
    ("[run]\nduration = 8.0\ninitial_error = [0.1, 0.1, 0.1]\n", "run.initial_error"),
    ("[change]\ntime = 9.0\npayload = 1.0\n[run]\nduration = 8.0\n", "change.time"),
    ("[change]\ntime = -1.0\npayload = 1.0\n[run]\nduration = 8.0\n", "change.time"),
    ('[controller]\nkind = "nsmc"\nnominal_scale = 0.9\n[run]\nduration = 8.0\n',
     "controller.nominal_scale"),
    ('[run]\nduration = 8.0\n[sweep]\n"controller.mu" = [0.1, 0.2]\n', "CONFIG"),
])
def test_input_once_accepted_silently_is_refused(tmp_path, capsys, text, field):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    assert main(["run", str(cfg), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"nsmc: error: {field} = "), err
    assert not (tmp_path / "o").exists()
