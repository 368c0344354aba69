"""nsmc identify, nsmc check and any-arm --population from the command line: what they
write, their exit status, one-line errors for bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nsmc.cli import main
from nsmc.identify import load_identification

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
PAPER = """\
[plant]
kind = "two_link"
[reference]
kind = "paper"
[sim]
Ts = 0.002
"""


def test_identify_from_model_writes_the_json(tmp_path, capsys):
    pytest.importorskip("pinocchio")
    out = tmp_path / "ident.json"
    assert main(["identify", str(EXAMPLES / "ur10.toml"), "--from-model", "--out",
                 str(out)]) == 0
    ident = load_identification(out)
    assert ident.source == "model" and ident.n_joints == 6
    printed = capsys.readouterr().out
    assert "wrist_3_joint" in printed
    # the per-joint Levant bounds a config can take as they are printed
    line = next(x for x in printed.splitlines() if "sim.levant_lipschitz = [" in x)
    shown = [float(v) for v in line.split("[")[1].split("]")[0].split(",")]
    np.testing.assert_allclose(shown, ident.levant_lipschitz(), rtol=1e-3)


def test_identify_experiment_on_the_paper_arm(tmp_path):
    cfg = tmp_path / "paper.toml"
    cfg.write_text(PAPER)
    out = tmp_path / "ident.json"
    assert main(["identify", str(cfg), "--out", str(out), "--poses", "2", "--quiet"]) == 0
    d = json.loads(out.read_text())
    assert d["source"] == "experiment" and len(d["poses"]) == 2


def test_check_names_the_overdriven_joints(capsys):
    pytest.importorskip("pinocchio")
    assert main(["check", str(EXAMPLES / "ur10.toml")]) == 0
    text = capsys.readouterr().out
    assert "wrist_3_joint's loop gain per sample" in text and ">= 2" in text


def test_check_a_sound_task_says_so(tmp_path, capsys):
    cfg = tmp_path / "paper.toml"
    cfg.write_text(PAPER)
    assert main(["check", str(cfg)]) == 0
    assert "nsmc check:" in capsys.readouterr().out


def test_check_refuses_an_identification_of_another_arm(tmp_path, capsys):
    pytest.importorskip("pinocchio")
    out = tmp_path / "ur10.json"
    assert main(["identify", str(EXAMPLES / "ur10.toml"), "--from-model", "--out",
                 str(out), "--quiet"]) == 0
    cfg = tmp_path / "paper.toml"
    cfg.write_text(PAPER)
    assert main(["check", str(cfg), "--identification", str(out)]) == 2
    assert "--identification" in capsys.readouterr().err


@pytest.mark.parametrize("argv, field", [
    (["any-arm", "--population", "2", "--nn1-scale", "0.5"], "--nn1-scale"),
    (["any-arm", "--population", "2", "--set", "nope=1"], "--set"),
    (["any-arm", "--population", "0"], "--population"),
    (["any-arm", "--seed", "3"], "--seed"),
    (["any-arm", "--identify", "guess"], None),
])
def test_any_arm_population_bad_input(argv, field, capsys, tmp_path):
    with pytest.raises(SystemExit) if field is None else _nothing():
        code = main([*argv, "--out", str(tmp_path)])
        assert code == 2
        err = capsys.readouterr().err
        assert field in err and "Traceback" not in err


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_identify_envelope_breach_is_one_line(tmp_path, capsys):
    cfg = tmp_path / "lewis.toml"
    cfg.write_text('[plant]\nkind = "arm"\nname = "lewis"\n[reference]\nkind = "sinusoid"\n'
                   'amplitude = [0.5, 0.5]\nfrequency = [0.25, 0.25]\n[sim]\nTs = 0.002\n')
    from nsmc.identify import ExperimentSettings  # noqa: F401  (the settings it runs)

    code = main(["identify", str(cfg), "--out", str(tmp_path / "x.json"), "--poses", "1"])
    # the Lewis arm identifies within the default envelope; the breach itself is tested in
    # test_identify.py: here only that a run ends with 0 or a one-line 1
    err = capsys.readouterr().err
    assert code in (0, 1) and "Traceback" not in err
