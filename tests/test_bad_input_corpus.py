"""A corpus of bad inputs and faults: each refused or reported the one way it should be.

Bad input through the command line (``nsmc.cli.main`` in-process; a few in a real
process): exit status 2, exactly one line on stderr that names the field (or option or
path), no traceback, nothing written to the output folder. Bad input through the
library: a ConfigError (a ValueError) whose field is the one named, with a one-line
message. The cases are tables, most of them generated from the registries and schemas
(every hyperparameter of every controller preset, every simulator option and arm
parameter), so a new key is covered by the rule that already holds for the others.

Faults (a plant or controller raising, a non-finite sensor reading, divergence inside
the metric window) keep every sample up to the fault, bit for bit those of the same run
without the fault, and leave the final-window metrics empty. The SIGKILL of a sweep,
its workers and its resume are checked in ``tests/test_sweep.py``
(``test_a_killed_sweep_leaves_no_worker_and_resumes_exactly``), and the exceptions of
user code in ``tests/test_user_code_faults.py``; this file adds the cases those lack.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from nsmc.cli import main
from nsmc.controllers import NSMC, PD, ComputedTorque, presets
from nsmc.controllers.registry import build_controller
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm, TwoLinkArmParams
from nsmc.sim import SimOptions, simulate
from nsmc.trajectories import (
    QuinticPointToPoint,
    Sinusoid,
    TableReference,
    paper_reference,
    reference_from_dict,
)

RUN = "[run]\nduration = 0.2\n"  # a short run: an input accepted by mistake costs little
ARM = TwoLinkArm.paper()


# --------------------------------------------------------------------------------------
# the command line: (id, files, argv, field)
# files: {name: text or bytes} written into the test folder; "{d}" in argv is that
# folder, "{out}" the output folder that must not come to exist
# --------------------------------------------------------------------------------------
def _run(text: str, field: str, *extra: str) -> tuple[dict, list[str], str]:
    return {"c.toml": text}, ["run", "{d}/c.toml", "--out", "{out}", "--no-progress",
                              *extra], field


CLI: list[tuple[str, dict, list[str], str]] = []


def cli(case_id: str, files: dict, argv: list[str], field: str) -> None:
    CLI.append((case_id, files, argv, field))


# every hyperparameter of every controller preset: a string, and NaN where a number goes
for _kind in presets():
    _params = build_controller(_kind, ARM, 0.002).get_params()
    for _key, _value in _params.items():
        if _key == "n_joints":
            continue
        cli(f"{_kind}-{_key}-string", *_run(f'[controller]\nkind = "{_kind}"\n'
                                            f'{_key} = "x"\n' + RUN, f"controller.{_key}"))
        if not isinstance(_value, str):
            cli(f"{_kind}-{_key}-nan", *_run(f'[controller]\nkind = "{_kind}"\n'
                                             f"{_key} = nan\n" + RUN, f"controller.{_key}"))
    cli(f"{_kind}-unknown-key", *_run(f'[controller]\nkind = "{_kind}"\nmuu = 1.0\n' + RUN,
                                      "controller.muu"))
    cli(f"{_kind}-n-joints", *_run(f'[controller]\nkind = "{_kind}"\nn_joints = 3\n' + RUN,
                                   "controller.n_joints"))
cli("controller-kind", *_run('[controller]\nkind = "nope"\n' + RUN, "controller.kind"))
cli("controller-kind-number", *_run("[controller]\nkind = 3\n" + RUN, "controller.kind"))
cli("controller-ragged", *_run("[controller]\nG_init = [[1, 2], [3]]\n" + RUN,
                               "controller.G_init"))
cli("controller-Ts-other", *_run("[controller]\nTs = 0.001\n" + RUN, "controller.Ts"))
cli("nominal-scale-zero", *_run('[controller]\nkind = "computed_torque"\nnominal_scale = 0\n'
                                + RUN, "controller.nominal_scale"))
cli("nominal-scale-string", *_run('[controller]\nkind = "smc"\nnominal_scale = "x"\n' + RUN,
                                  "controller.nominal_scale"))
cli("nominal-scale-model-free", *_run('[controller]\nkind = "pd"\nnominal_scale = 0.9\n'
                                      + RUN, "controller.nominal_scale"))

# every simulator option: a string; and values out of range
for _f in fields(SimOptions):
    if _f.name in ("disturbance", "change_time", "change_plant"):
        continue
    cli(f"sim-{_f.name}-string", *_run(f'[sim]\n{_f.name} = "x"\n' + RUN, f"sim.{_f.name}"))
for _key, _bad in [("Ts", "0"), ("Ts", "-0.002"), ("Ts", "nan"), ("Ts", "inf"),
                   ("substeps", "0"), ("substeps", "1.5"), ("substeps", "-4"),
                   ("encoder_counts", "-5"), ("encoder_counts", "0.5"),
                   ("noise_q", "-1.0"), ("noise_dq", "nan"), ("noise_seed", "-1"),
                   ("noise_seed", "1.5"), ("max_position", "0"), ("max_velocity", "-1"),
                   ("levant_lipschitz", "-1"), ("velocity_estimator", '"nope"'),
                   ("delay", "1"), ("saturate", "0"), ("velocity_from_position", "[true]")]:
    cli(f"sim-{_key}-{_bad}", *_run(f"[sim]\n{_key} = {_bad}\n" + RUN, f"sim.{_key}"))
cli("sim-unknown", *_run("[sim]\nTss = 0.002\n" + RUN, "sim.Tss"))
cli("sim-callable-field", *_run("[sim]\nchange_time = 1.0\n" + RUN, "sim.change_time"))

# every parameter of the two-link arm: a string; and values out of range
for _f in fields(TwoLinkArmParams):
    cli(f"plant-{_f.name}-string", *_run(f'[plant]\n{_f.name} = "x"\n' + RUN,
                                         f"plant.{_f.name}"))
for _key, _bad in [("p1", "-1.0"), ("p2", "0"), ("p1", "nan"), ("l1", "-0.3"),
                   ("tau_max", "[0.0, 200.0]"), ("tau_max", "[500.0]"),
                   ("viscous", "[-1.0, 1.0]"), ("coulomb", "[1.0, 2.0, 3.0]"),
                   ("friction_model", '"nope"'), ("payload", "-2.0"), ("payload", "inf"),
                   ("stiction_velocity", "-1"), ("smooth_velocity", "0")]:
    cli(f"plant-{_key}-{_bad}", *_run(f"[plant]\n{_key} = {_bad}\n" + RUN, f"plant.{_key}"))
cli("plant-unknown", *_run("[plant]\nmass = 3.0\n" + RUN, "plant.mass"))
cli("plant-kind", *_run('[plant]\nkind = "nope"\n' + RUN, "plant.kind"))
cli("plant-kind-list", *_run('[plant]\nkind = ["two_link"]\n' + RUN, "plant.kind"))
cli("plant-ur5-extra", *_run('[plant]\nkind = "ur5"\np1 = 1.0\n' + RUN, "plant.p1"))
cli("urdf-missing", *_run('[plant]\nkind = "pinocchio"\nurdf = "none.urdf"\n' + RUN,
                          "plant.urdf"))
cli("urdf-not-a-string", *_run('[plant]\nkind = "pinocchio"\nurdf = 3\n' + RUN, "plant.urdf"))
cli("urdf-package-dirs", *_run('[plant]\nkind = "pinocchio"\nurdf = "c.toml"\n'
                               "package_dirs = 3\n" + RUN, "plant.package_dirs"))
cli("mjcf-missing", *_run('[plant]\nkind = "mujoco"\nxml = "none.xml"\n' + RUN, "plant.xml"))
cli("mjcf-extra", *_run('[plant]\nkind = "mujoco"\nxml = "c.toml"\nurdf = "x"\n' + RUN,
                        "plant.urdf"))

# references
for _text, _field in [
    ('kind = "nope"', "reference.kind"),
    ('kind = "paper"\namplitude = [1.0, 1.0]', "reference.amplitude"),
    ('kind = "sinusoid"\namplitude = ["a", "b"]\nfrequency = [1.0, 1.0]', "reference.amplitude"),
    ('kind = "sinusoid"\namplitude = [0.1, 0.2, 0.3]\nfrequency = [1.0, 1.0]',
     "reference.amplitude"),
    ('kind = "sinusoid"\namplitude = [0.1]\nfrequency = [1.0]', "reference.amplitude"),
    ('kind = "sinusoid"\namplitude = [0.1, 0.2]\nfrequency = [1.0]', "reference.frequency"),
    ('kind = "sinusoid"\namplitude = [0.1, 0.2]\nfrequency = [1.0, nan]',
     "reference.frequency"),
    ('kind = "sinusoid"\namplitude = [0.1, 0.2]\nfrequency = [1.0, 1.0]\nphase = [0.0]',
     "reference.phase"),
    ('kind = "sinusoid"\namplitude = [0.1, 0.2]\nfrequency = [1.0, 1.0]\noffset = "x"',
     "reference.offset"),
    ('kind = "sinusoid"\namplitude = 0.1\nfrequency = [1.0, 1.0]', "reference.amplitude"),
    ('kind = "quintic"', "reference.waypoints"),
    ('kind = "quintic"\nwaypoints = [[0, 0]]', "reference.waypoints"),
    ('kind = "quintic"\nwaypoints = [[0, 0, 0], [1, 1, 1]]', "reference.waypoints"),
    ('kind = "quintic"\nwaypoints = [[0, 0], [1]]', "reference.waypoints"),
    ('kind = "quintic"\nwaypoints = [[0, 0], [1, 1]]\nmove_time = 0', "reference.move_time"),
    ('kind = "quintic"\nwaypoints = [[0, 0], [1, 1]]\ndwell = -1', "reference.dwell"),
    ('kind = "quintic"\nwaypoints = [[0, 0], [1, 1]]\ndwel = 1', "reference.dwel"),
    ('kind = "table"\nt = [0.0, 1.0]\nq = [[0, 0], [0, 0]]\nperiodic = "no"',
     "reference.periodic"),
    ('kind = "table"\nt = [0.0]\nq = [[0, 0]]', "reference.table"),
    ('kind = "table"\nt = [1.0, 0.0]\nq = [[0, 0], [0, 0]]', "reference.table.t"),
    ('kind = "table"\nt = [0.0, 1.0]\nq = [[0, nan], [0, 0]]', "reference.table.q"),
    ('kind = "table"\nt = [0.0, 1.0]\nq = [[0, 0, 0], [0, 0, 0]]', "reference.q"),
    ('kind = "table"\nt = [0.0, 1.0]\nq = [[0, 0], [1, 1]]\nperiodic = true',
     "reference.table"),
    ('kind = "table"\ncsv = 3', "reference.csv"),
    ('kind = "table"\ncsv = "none.csv"', "reference.csv"),
]:
    cli(f"reference-{len(CLI)}", *_run(f"[reference]\n{_text}\n" + RUN, _field))
for _name, _body in [("binary", bytes(range(256)) * 4),
                     ("nul", b"t,q1,q2\n0,0\x00,0\n1,1,1\n"),
                     ("two-headers", b"t,q1,q2\ntime,a,b\n0,0,0\n1,1,1\n"),
                     ("text-after-numbers", b"0,0,0\n1,1,1\nend,of,file\n"),
                     ("one-row", b"t,q1,q2\n0,0,0\n"),
                     ("empty", b""),
                     ("ragged", b"0,0,0\n1,1\n"),
                     ("one-column", b"0\n1\n2\n"),
                     ("three-joints", b"0,0,0,0\n1,1,1,1\n"),
                     ("not-increasing", b"1,0,0\n0,1,1\n"),
                     ("latin1", "t,q1,q2 # caf\xe9\n0,0,0\n1,1,1\n".encode("latin-1"))]:
    cli(f"csv-{_name}", {"r.csv": _body, "c.toml": '[reference]\nkind = "table"\n'
                         'csv = "r.csv"\n' + RUN},
        ["run", "{d}/c.toml", "--out", "{out}", "--no-progress"], "reference.csv")

# disturbances and changes
for _text, _field in [
    ('kind = "nope"', "disturbance.kind"),
    ('kind = "sine"\namplitude = [1.0]\nfrequency = 1.0', "disturbance.amplitude"),
    ('kind = "sine"\namplitude = "x"\nfrequency = 1.0', "disturbance.amplitude"),
    ('kind = "sine"\namplitude = [1.0, 1.0]\nfrequency = "x"', "disturbance.frequency"),
    ('kind = "sine"\namplitude = [1.0, 1.0]\nfrequency = nan', "disturbance.frequency"),
    ('kind = "step"\namplitude = [1.0, 1.0]\nstart = nan', "disturbance.start"),
    ('kind = "constant"\namplitude = [inf, 1.0]', "disturbance.amplitude"),
    ('kind = "constant"\namplitude = [1.0, 1.0]\nphase = 1.0', "disturbance.phase"),
]:
    cli(f"disturbance-{len(CLI)}", *_run(f"[disturbance]\n{_text}\n" + RUN, _field))
for _text, _field in [
    ("payload = 1.0", "change.time"),
    ("time = nan\npayload = 1.0", "change.time"),
    ('time = "x"\npayload = 1.0', "change.time"),
    ("time = 0.1\npayload = -1.0", "change.payload"),
    ('time = 0.1\npayload = "x"', "change.payload"),
    ("time = 0.1\nfriction_scale = -1.0", "change.friction_scale"),
    ("time = 0.1\nmass = 1.0", "change.mass"),
    ("time = 5.0\npayload = 1.0", "change.time"),
    ("time = -1.0\npayload = 1.0", "change.time"),
]:
    cli(f"change-{len(CLI)}", *_run(f"[change]\n{_text}\n" + RUN, _field))

# [run] and the file as a whole
for _text, _field in [
    ("duration = 0", "run.duration"), ("duration = -1", "run.duration"),
    ('duration = "x"', "run.duration"), ("duration = nan", "run.duration"),
    ("duration = inf", "run.duration"), ("duration = 0.0001", "duration"),
    ("duration = 1e12", "duration"), ("seed = -1", "run.seed"), ("seed = 1.5", "run.seed"),
    ('seed = "x"', "run.seed"), ("seed = true", "run.seed"),
    ("initial_error = [0.1]", "run.initial_error"),
    ("initial_error = [0.1, 0.1, 0.1]", "run.initial_error"),
    ('initial_error = ["a", "b"]', "run.initial_error"),
    ("initial_error = [nan, 0.1]", "run.initial_error"),
    ("duraton = 1.0", "run.duraton"),
]:
    cli(f"run-{len(CLI)}", *_run(f"[run]\n{_text}\n", _field))
for _text, _field in [
    ("[nope]\nx = 1\n" + RUN, "nope"),
    ("controller = 5\n" + RUN, "controller"),
    ("[run\nduration = 1\n", "CONFIG"),
    ("[run]\nduration = 1\nduration = 2\n", "CONFIG"),
    ('[run]\nduration = 8.0\n[sweep]\n"controller.mu" = [0.1, 0.2]\n', "CONFIG"),
    ("[sim]\nTs = 1e-12\n" + RUN, "GiB"),
    ("[sim]\nsubsteps = 1000000000\n" + RUN, "integration steps"),
]:
    cli(f"file-{len(CLI)}", *_run(_text, _field))
cli("config-missing", {}, ["run", "{d}/missing.toml", "--out", "{out}"], "CONFIG")
cli("config-folder", {"sub/x": "x"}, ["run", "{d}/sub", "--out", "{out}"], "CONFIG")
cli("config-binary", {"c.toml": bytes(range(256))}, ["run", "{d}/c.toml", "--out", "{out}"],
    "CONFIG")
cli("config-latin1", {"c.toml": "[run]\n# caf\xe9\nduration = 0.2\n".encode("latin-1")},
    ["run", "{d}/c.toml", "--out", "{out}"], "CONFIG")
cli("out-below-a-file", {"c.toml": RUN, "afile": "x"},
    ["run", "{d}/c.toml", "--out", "{d}/afile/sub", "--no-progress"], "afile")
cli("out-is-a-file", {"c.toml": RUN, "afile": "x"},
    ["run", "{d}/c.toml", "--out", "{d}/afile", "--no-progress"], "--out")

# a place not even root can write (a path into /proc): one line naming it, before any run
if Path("/proc/self").is_dir():
    for _argv in (["run", "{d}/c.toml"], ["reproduce", "--quick"],
                  ["sweep", "{d}/c.toml", "--scheduler", "synchronous"],
                  ["study", "--duration", "8", "--variants", "faithful"]):
        cli(f"out-in-proc-{_argv[0]}", {"c.toml": RUN.replace("0.2", "8.0") +
                                        '[sweep]\n"controller.mu" = [0.1]\n'
                                        if _argv[0] == "sweep" else RUN},
            [*_argv, "--out", "/proc/nsmc-corpus/out", "--no-progress"], "/proc/nsmc-corpus")

# the options of every command
SWEEP_OK = '[run]\nduration = 0.2\n[sweep]\n"controller.mu" = [0.1]\n'
for _argv, _field in [
    (["reproduce", "--duration", "x"], "--duration"),
    (["reproduce", "--duration", "-1"], "--duration"),
    (["reproduce", "--duration", "nan"], "--duration"),
    (["reproduce", "--duration", "7.9"], "--duration"),
    (["reproduce", "--duration", "1e12"], "duration"),
    (["reproduce", "--seed", "-1"], "--seed"),
    (["reproduce", "--seed", "1.5"], "--seed"),
    (["reproduce", "--controllers", "nope"], "--controllers"),
    (["reproduce", "--controllers", ""], "--controllers"),
    (["reproduce", "--controllers", "nsmc,,pd"], "--controllers"),
    (["reproduce", "--nominal-scale", "0"], "--nominal-scale"),
    (["reproduce", "--nominal-scale", "nan"], "--nominal-scale"),
    (["reproduce", "--nominal-scale", "x"], "--nominal-scale"),
    (["reproduce", "--quick", "--bogus"], "--bogus"),
    (["study", "--duration", "x"], "--duration"),
    (["study", "--duration", "inf"], "--duration"),
    (["study", "--duration", "7.9"], "--duration"),
    (["study", "--seed", "-1"], "--seed"),
    (["study", "--variants", "nope"], "--variants"),
    (["study", "--variants", ""], "--variants"),
    (["nope"], "nope"),
]:
    cli(f"option-{len(CLI)}", {}, [*_argv, "--out", "{out}"], _field)
for _argv, _field in [
    (["--scheduler", "carrier-pigeon"], "--scheduler"),
    (["--scheduler", ""], "--scheduler"),
    (["--workers", "0"], "--workers"),
    (["--workers", "x"], "--workers"),
]:
    cli(f"sweep-option-{len(CLI)}", {"s.toml": SWEEP_OK},
        ["sweep", "{d}/s.toml", "--out", "{out}", "--no-progress", *_argv], _field)
for _grid, _field in [
    ('"controller.mu" = 0.1', "sweep.controller.mu"),
    ('"controller.mu" = []', "sweep.controller.mu"),
    ('"controller.mu" = [0.1, 0.1]', "sweep.controller.mu"),
    ('"controller.mu" = [0.1, "x"]', "controller.mu"),
    ('"sweep.x" = [1, 2]', "sweep.sweep.x"),
    ('"nope.x" = [1, 2]', "sweep.nope.x"),
    ('"mu" = [1, 2]', "sweep.mu"),
    ('"run.duration" = [0.2, -1.0]', "run.duration"),
    ('"plant.kind" = ["two_link", "nope"]', "plant.kind"),
    ('"controller.kind" = ["pd", "nope"]', "controller.kind"),
]:
    cli(f"sweep-grid-{len(CLI)}", {"s.toml": f"{RUN}[sweep]\n{_grid}\n"},
        ["sweep", "{d}/s.toml", "--out", "{out}", "--no-progress", "--scheduler",
         "synchronous"], _field)
cli("sweep-empty-table", {"s.toml": RUN + "[sweep]\n"},
    ["sweep", "{d}/s.toml", "--out", "{out}", "--no-progress"], "sweep")
cli("sweep-no-table", {"s.toml": RUN}, ["sweep", "{d}/s.toml", "--out", "{out}",
                                        "--no-progress"], "sweep")
cli("sweep-missing", {}, ["sweep", "{d}/none.toml", "--out", "{out}"], "CONFIG")
for _files, _argv, _field in [
    ({}, ["table", "{d}/none.json"], "METRICS_JSON"),
    ({"m.json": "{"}, ["table", "{d}/m.json"], "METRICS_JSON"),
    ({"m.json": "[1, 2]"}, ["table", "{d}/m.json"], "METRICS_JSON"),
    ({"m.json": b"\xff\xfe"}, ["table", "{d}/m.json"], "METRICS_JSON"),
    ({"m.json": json.dumps({"controllers": {}, "window": {"final": [0, 1]}})},
     ["table", "{d}/m.json", "--metrics", "nope"], "--metrics"),
    ({"m.json": json.dumps({"controllers": {}, "window": {"final": [0, 1]}})},
     ["table", "{d}/m.json", "--metrics", ""], "--metrics"),
]:
    cli(f"table-{len(CLI)}", _files, _argv, _field)


def _write(folder: Path, files: dict) -> None:
    for name, body in files.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(body, bytes):
            path.write_bytes(body)
        else:
            path.write_text(body)


@pytest.mark.parametrize(("files", "argv", "field"), [c[1:] for c in CLI],
                         ids=[c[0] for c in CLI])
def test_cli_refuses_bad_input(files, argv, field, tmp_path, capsys):
    _write(tmp_path, files)
    out = tmp_path / "out"
    args = [a.format(d=tmp_path, out=out) for a in argv]
    try:
        code = main(args)
    except SystemExit as exc:  # argparse's own refusals exit from parse_args
        code = exc.code
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert code == 2, (code, err)
    assert len(err) == 1, err
    assert re.match(r"nsmc( [a-z-]+)?: error: ", err[0]), err[0]
    assert field in err[0], err[0]
    assert "Traceback" not in captured.err + captured.out
    assert not out.exists()


# model files that do not parse: one line naming the config key and the file, and no
# parser output of the C++ libraries on the terminal (a real process: their output goes
# to file descriptor 2, which capsys does not see)
MODEL_FILES = [
    ("urdf-bad-xml", "pinocchio", "urdf", "plant.urdf", '<robot name="x"><link name="a"></robot'),
    ("urdf-not-a-robot", "pinocchio", "urdf", "plant.urdf", "<mujoco/>"),
    ("mjcf-bad-xml", "mujoco", "xml", "plant.xml", "<mujoco><worldbody><body></mujoco"),
    ("mjcf-not-a-model", "mujoco", "xml", "plant.xml", "hello"),
]


@pytest.mark.parametrize(("kind", "key", "field", "text"), [c[1:] for c in MODEL_FILES],
                         ids=[c[0] for c in MODEL_FILES])
def test_a_model_file_that_does_not_parse_is_one_line(kind, key, field, text, tmp_path):
    pytest.importorskip("pinocchio" if kind == "pinocchio" else "mujoco")
    model = tmp_path / f"model.{key}"
    model.write_text(text)
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[plant]\nkind = "{kind}"\n{key} = "{model.name}"\n' + RUN)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "nsmc.cli", "run", str(cfg), "--out",
                           str(out), "--no-progress"], capture_output=True, text=True,
                          timeout=120)
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1, err
    assert err[0].startswith(f"nsmc: error: {field} = ") and str(model) in err[0], err[0]
    assert not out.exists()


def test_a_model_without_torque_limits_is_blamed_on_the_plant(tmp_path, capsys):
    """The packaged MuJoCo arm has no actuator force ranges: the sizing rule's refusal
    names plant.tau_max (not controller.tau_max) and the keys that would do instead."""
    pytest.importorskip("mujoco")
    import nsmc.plants

    model = Path(nsmc.plants.__file__).parent / "models" / "two_link_arm.xml"
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[plant]\nkind = "mujoco"\nxml = "{model}"\n' + RUN)
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("nsmc: error: plant.tau_max = "), err
    assert "controller.K_init" in err[0] and not out.exists()


# --------------------------------------------------------------------------------------
# the library: (id, call, field)
# --------------------------------------------------------------------------------------
API: list[tuple[str, object, str]] = []
Z2 = np.zeros(2)


def api(case_id: str, call, field: str) -> None:
    API.append((case_id, call, field))


for _value in [-1, 1.5, "x", True]:
    api(f"seed-{_value}", lambda v=_value: simulate(ARM, PD(), paper_reference(), 0.1, seed=v),
        "seed")
for _kw, _field in [({"q0": [np.nan, 0.0]}, "q0"), ({"q0": [0.0, np.inf]}, "q0"),
                    ({"dq0": [np.nan, 0.0]}, "dq0"), ({"q0": [0.0]}, "q0"),
                    ({"t0": np.nan}, "t0"), ({"t0": np.inf}, "t0"), ({"t0": "x"}, "t0"),
                    ({"initial_error": [0.1]}, "initial_error"),
                    ({"initial_error": [np.nan, 0.0]}, "initial_error"),
                    ({"engine": "nope"}, "engine")]:
    api(f"simulate-{'-'.join(f'{k}={v}' for k, v in _kw.items())}",
        lambda kw=_kw: simulate(ARM, PD(), paper_reference(), 0.1, **kw), _field)
for _duration in [np.nan, np.inf, -1.0, 0.0, 1e12]:
    api(f"duration-{_duration}",
        lambda d=_duration: simulate(ARM, PD(), paper_reference(), d), "duration")
api("reference-joints", lambda: simulate(ARM, PD(), Sinusoid((0.1,), (1.0,)), 0.1),
    "reference")
api("controller-joints", lambda: simulate(ARM, PD(n_joints=3), paper_reference(), 0.1),
    "n_joints")
api("controller-Ts", lambda: simulate(ARM, NSMC.paper(Ts=0.001), paper_reference(), 0.1),
    "Ts")
for _key, _bad in [("Ts", 0.0), ("Ts", -1.0), ("Ts", np.nan), ("substeps", 0),
                   ("substeps", 2.5), ("noise_q", -1.0), ("noise_seed", -1),
                   ("max_position", 0.0), ("velocity_estimator", "nope"),
                   ("encoder_counts", -1)]:
    api(f"SimOptions-{_key}-{_bad}", lambda k=_key, b=_bad: SimOptions(**{k: b}), _key)
for _key, _bad in [("p1", -1.0), ("p1", np.nan), ("tau_max", (0.0, 1.0)),
                   ("viscous", (-1.0, 0.0)), ("friction_model", "nope")]:
    api(f"TwoLinkArmParams-{_key}-{_bad}",
        lambda k=_key, b=_bad: TwoLinkArm(TwoLinkArmParams(**{k: b})), _key)
api("TwoLinkArmParams-payload--1.0", lambda: TwoLinkArm(TwoLinkArmParams(payload=-1.0)),
    "payload")
for _kw, _field in [({"mu": -1.0}, "mu"), ({"mu": "x"}, "mu"), ({"Ts": 0.0}, "Ts"),
                    ({"U_max": (0.0, 1.0)}, "U_max"), ({"G_init": [[1.0], [2.0, 3.0]]},
                                                      "G_init"),
                    ({"nn2_increments": "nope"}, "nn2_increments"),
                    ({"n_joints": "x"}, "n_joints"), ({"n_joints": 0}, "n_joints")]:
    api(f"NSMC-{'-'.join(f'{k}={v}' for k, v in _kw.items())}",
        lambda kw=_kw: NSMC(**kw).reset(0), _field)
for _seed in [-1, -100]:
    api(f"reset-seed-{_seed}", lambda s=_seed: NSMC.paper().reset(s), "seed")
for _kw, _field in [({"Kp": -1.0}, "Kp"), ({"Kd": "x"}, "Kd"), ({"n_joints": 2.5}, "n_joints")]:
    api(f"PD-{_field}", lambda kw=_kw: PD(**kw).reset(0), _field)
for _call, _field in [
    (lambda: Sinusoid((0.1, 0.2), (1.0,)), "reference.frequency"),
    (lambda: Sinusoid((np.nan,), (1.0,)), "reference.amplitude"),
    (lambda: Sinusoid("ab", (1.0,)), "reference.amplitude"),
    (lambda: QuinticPointToPoint(waypoints=((0.0,),)), "reference.waypoints"),
    (lambda: QuinticPointToPoint(waypoints=((0.0,), (1.0,)), move_time=-1.0),
     "reference.move_time"),
    (lambda: TableReference([0.0, 0.0], [1.0, 2.0]), "reference.table.t"),
    (lambda: reference_from_dict({"kind": "sinusoid", "amplitude": [0.1, 0.2, 0.3],
                                  "frequency": [1.0, 1.0]}, n_joints=2),
     "reference.amplitude"),
    (lambda: reference_from_dict({"kind": "quintic", "waypoints": [[0, 0, 0], [1, 1, 1]]},
                                 n_joints=2), "reference.waypoints"),
    (lambda: reference_from_dict({"kind": "table"}), "reference.t"),
]:
    api(f"reference-{len(API)}", _call, _field)


def _npz_bytes(**arrays) -> bytes:
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


NPZ = [("garbage", b"not an archive"), ("empty", b""),
       ("object-array", _npz_bytes(__meta__=np.array("{}"), q=np.array([object()]))),
       ("no-meta", _npz_bytes(a=np.zeros(2))),
       ("meta-not-json", _npz_bytes(__meta__=np.array("{")))]


def _api_params():
    for c in API:
        if hasattr(c, "marks"):  # a pytest.param carrying marks
            case_id, call, field = c.values
            yield pytest.param(call, field, id=case_id, marks=c.marks)
        else:
            yield pytest.param(c[1], c[2], id=c[0])


@pytest.mark.parametrize(("call", "field"), list(_api_params()))
def test_library_refuses_bad_input(call, field):
    with pytest.raises(ConfigError) as exc:
        call()
    assert field in exc.value.field, (exc.value.field, str(exc.value))
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("loader", ["result", "state"])
@pytest.mark.parametrize(("body",), [(b,) for _, b in NPZ], ids=[n for n, _ in NPZ])
def test_a_file_that_is_not_an_nsmc_npz_is_refused_without_an_unsafe_hint(body, loader,
                                                                           tmp_path):
    path = tmp_path / "f.npz"
    path.write_bytes(body)
    from nsmc.sim import SimulationResult

    with pytest.raises(ConfigError) as exc:
        if loader == "result":
            SimulationResult.load(path)
        else:
            NSMC.paper().reset(0).load_state(path)
    message = str(exc.value)
    assert exc.value.field == "path" and str(path) in message and "\n" not in message
    assert "allow_pickle" not in message and "unsafe" not in message.lower()


STEP_ARGS = ("q", "dq", "qd", "dqd", "ddqd")


STEP_CASES = [(law, arg, bad) for arg in range(5) for law, bad in
              [("nsmc", "short"), ("nsmc", "long"), ("computed_torque", "short"),
               ("computed_torque", "long"), ("computed_torque", "text"),
               ("computed_torque", "2d")]]
STEP_LAWS = {"nsmc": NSMC.recommended, "computed_torque": lambda: ComputedTorque(nominal=ARM)}


@pytest.mark.parametrize(("law", "arg", "bad"), STEP_CASES,
                         ids=[f"{law}-{STEP_ARGS[a]}-{b}" for law, a, b in STEP_CASES])
def test_a_step_input_of_the_wrong_shape_is_refused_by_name(law, arg, bad):
    """A wrong length, through NSMC's reduced compiled entry and through a law that reads
    every input; text and 2-D arrays through the latter (the reduced entry refuses them
    too, after numba has tried to compile for their types: seconds per case, and q_d'',
    which it never reads, is checked for its length only)."""
    make = STEP_LAWS[law]
    c = make().reset(0)
    args = [Z2.copy() for _ in range(5)]
    args[arg] = {"short": np.zeros(1), "long": np.zeros(3), "text": ["a", "b"],
                 "2d": np.zeros((2, 2))}[bad]
    with pytest.raises(ValueError, match=f"{STEP_ARGS[arg]} must be 2 real numbers"):
        c.step(0.0, *args)


# --------------------------------------------------------------------------------------
# faults: every sample up to the fault, bit for bit those of the run without it
# --------------------------------------------------------------------------------------
REF = paper_reference()


def _same_prefix(faulty, healthy, fault_in_u: bool = False) -> None:
    """The faulty run's samples are the healthy run's first ones (all but the torque of
    the last sample, when the fault is in that torque)."""
    n = faulty.t.size
    assert 0 < n < healthy.t.size
    for name in ("t", "q", "dq", "q_meas", "dq_meas"):
        assert np.array_equal(getattr(faulty, name), getattr(healthy, name)[:n]), name
    k = n - 1 if fault_in_u else n
    assert np.array_equal(faulty.u[:k], healthy.u[:k])


class _RaisingArm(TwoLinkArm):
    """The arm, raising (or returning NaN) from the integration step ``at`` on."""

    def __init__(self, params, at: int, how: str) -> None:
        super().__init__(params)
        self.at, self.how, self.calls = at, how, 0

    def advance(self, q, dq, tau, h):
        self.calls += 1
        if self.calls > self.at:
            if self.how == "raise":
                raise RuntimeError("model blew up")
            if self.how == "nan":
                q, dq = super().advance(q, dq, tau, h)
                return q * np.nan, dq
        return super().advance(q, dq, tau, h)


class _PlainArm(TwoLinkArm):
    """The arm as a user subclass (so it runs on the Python engine, as the faulty ones)."""


@pytest.mark.parametrize(("how", "fragment"), [("raise", "RuntimeError: model blew up"),
                                               ("nan", "non-finite state")])
def test_a_plant_fault_keeps_every_sample_before_it(how, fragment):
    opts = SimOptions(substeps=1)
    healthy = simulate(_PlainArm(ARM.params), PD(), REF, 0.2, options=opts,
                       initial_error=[0.1, 0.1])
    faulty = simulate(_RaisingArm(ARM.params, 40, how), PD(), REF, 0.2, options=opts,
                      initial_error=[0.1, 0.1])
    assert healthy.success and not faulty.success and fragment in faulty.message
    _same_prefix(faulty, healthy)


class _NaNSensorPD(PD):
    """PD fed a NaN position from sample AT on (a sensor dropping out)."""

    AT = 30
    _k = 0

    def step(self, t, q, dq, qd, dqd, ddqd):
        self._k += 1
        if self._k > self.AT:
            q = np.array([np.nan, q[1]])
        return super().step(t, q, dq, qd, dqd, ddqd)


def test_a_nan_sensor_reading_stops_the_run_and_keeps_the_samples_before_it():
    healthy = simulate(ARM, PD(), REF, 0.2, initial_error=[0.1, 0.1], engine="python")
    faulty = simulate(ARM, _NaNSensorPD(), REF, 0.2, initial_error=[0.1, 0.1])
    assert not faulty.success and "non-finite torque" in faulty.message
    assert faulty.t.size == _NaNSensorPD.AT + 1 and np.isnan(faulty.u[-1, 0])
    _same_prefix(faulty, healthy, fault_in_u=True)


def test_divergence_inside_the_metric_window_leaves_the_metrics_empty(tmp_path, capsys):
    """A run that diverges at 6 s of 8 s (window 4-8 s): exit 1, metrics None, the run
    saved with every sample up to the divergence."""
    cfg = tmp_path / "d.toml"
    cfg.write_text('[disturbance]\nkind = "step"\namplitude = [1e7, 0.0]\nstart = 6.0\n'
                   "[run]\nduration = 8.0\ninitial_error = [0.1, 0.1]\n")
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--no-progress"]) == 1
    capsys.readouterr()
    doc = json.loads((out / "metrics.json").read_text())
    entry = doc["controllers"]["nsmc"]
    assert doc["window"]["final"] == [4.0, 8.0] and entry["success"] is False
    assert all(v is None for v in entry["rms_error"])
    from nsmc.sim import SimulationResult

    run = SimulationResult.load(out / "runs" / "d.npz")
    assert 6.0 <= run.t[-1] < 8.0
    healthy = simulate(ARM, NSMC.paper(), REF, 6.0, initial_error=[0.1, 0.1])
    n = healthy.t.size
    assert np.array_equal(run.q[:n], healthy.q) and np.array_equal(run.u[:n], healthy.u)
    assert "No metrics: the run stopped before the end of the final window" in (
        out / "report.md").read_text()


def test_the_corpus_is_large_enough():
    """The issue asks for >= 250 bad inputs across the command line and the library."""
    n = len(CLI) + len(MODEL_FILES) + len(API) + 2 * len(NPZ) + len(STEP_CASES)
    assert n >= 250, n
