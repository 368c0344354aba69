"""nsmc any-arm-study (variants of the recommended rule on the standard arms) and the
arm characteristics beside the any-arm table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nsmc.controllers import NSMC
from nsmc.errors import ConfigError
from nsmc.plants.arms import arm
from nsmc.studies.any_arm import study
from nsmc.studies.any_arm.evaluate import arm_characteristics, evaluate_arm

GRID = {"nn1_scale": (0.5, 1.0), "state_input_scale": (1.0, 1.5)}


def test_study_runs_each_pair_resumes_and_ranks(tmp_path):
    out = tmp_path / "s"
    res = study.run_study(out, arm_names=["pelican"], cycles=4, scheduler="synchronous",
                          progress=False, grid=GRID)
    assert res["n_points"] == 4 and res["n_run_now"] == 4
    # each cell is evaluate_arm's figures for that point, recomputed here
    row = next(r for r in res["points"]
               if r["point"] == {"nn1_scale": 1.0, "state_input_scale": 1.5})
    p = arm("pelican")
    im = np.array(NSMC.recommended(p.make_plant(), p.make_reference()).input_max, float)
    im[4:] *= 1.5
    d = evaluate_arm(p, cycles=4, seeds=0, nn1_scale=1.0, input_max=im)
    run = row["runs"]["pelican"]
    for k in study.TARGET_KEYS:
        assert run["worst"][k] == pytest.approx(float(np.max(d[k])), rel=1e-12)
        assert run["meets"][k] == d["meets"][k]
    assert row["met"] == sum(run["meets"].values())
    # the input scale reached the controller: its runs differ from the rule's
    rule = next(r for r in res["points"]
                if r["point"] == {"nn1_scale": 1.0, "state_input_scale": 1.0})
    assert rule["runs"]["pelican"]["worst"] != run["worst"]
    md = (out / "any_arm_study.md").read_text()
    assert "4 variants of the recommended rule on 1 arms" in md
    # the markdown ranks the variants by targets met, highest first (the "met" column)
    met_col = [int(line.split("|")[3]) for line in md.splitlines()
               if line.startswith("| 0.5 |") or line.startswith("| 1.0 |")]
    assert sorted(met_col, reverse=True) == met_col
    assert sorted(met_col) == sorted(r["met"] for r in json.loads(
        (out / "any_arm_study.json").read_text())["points"])
    # resume: nothing to run; a damaged point file is run again
    files = sorted((out / "points").glob("*.json"))
    assert len(files) == 4
    files[0].write_text("{")
    again = study.run_study(out, arm_names=["pelican"], cycles=4, scheduler="synchronous",
                            progress=False, grid=GRID)
    assert again["n_run_now"] == 1
    assert [r["met"] for r in again["points"]] == [r["met"] for r in res["points"]]


def test_point_files_are_keyed_by_the_rule(monkeypatch):
    """A study resumed after the recommended rule changed runs its points again."""
    from nsmc.controllers import nsmc as rule

    point = {"nn1_scale": 0.5}
    base = study.point_id(point, "paper", 10)
    assert study.point_id(point, "paper", 10) == base
    assert study.point_id(point, "paper", 11) != base
    monkeypatch.setitem(rule.RECOMMENDED_READINGS, "nn1_hidden", "shared")
    assert study.point_id(point, "paper", 10) != base


@pytest.mark.parametrize("kw, field", [
    ({"arm_names": ["nope"]}, "arm"), ({"cycles": 3}, "--cycles"),
    ({"scheduler": "nope"}, "--scheduler"),
    ({"grid": {"mu": (-1.0,)}}, "nsmc.mu")])
def test_study_refuses_bad_input_before_running(tmp_path, kw, field):
    out = tmp_path / "s"
    args = {"arm_names": ["pelican"], "cycles": 4, "scheduler": "synchronous",
            "progress": False, "grid": GRID, **kw}
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        study.run_study(out, **args)
    assert not out.exists()


def test_study_cli_bad_arm_is_one_line_exit_2(tmp_path, capsys):
    from nsmc.cli import main

    out = tmp_path / "o"
    assert main(["any-arm-study", "--arms", "nope", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "arm" in err[0], err
    assert not out.exists()


def test_characteristics_match_the_lewis_arms_point_masses():
    """Lewis's links are point masses m1 = 0.8, m2 = 2.3 kg at 1 m: M_22 = m2 for every
    q, and M_11 = m1 + 2 m2 + 2 m2 cos q2 is largest at q2 = 0, which the reference
    q2 = cos t passes (the characteristics sample 50 instants a period: within 0.3 %)."""
    p = arm("lewis")
    c = NSMC.recommended(p.make_plant(), p.make_reference())
    ch = arm_characteristics(p, c)
    K = np.diag(np.asarray(c.K_init, float))
    assert ch["sliding_rate"][1] == pytest.approx(0.5 * 1.0 * K[1] / 2.3, rel=1e-9)
    m1, m2 = 0.8, 2.3
    M11_max = m1 + 2 * m2 + 2 * m2
    assert ch["sliding_rate"][0] == pytest.approx(0.5 * K[0] / M11_max, rel=3e-3)
    # the reference q_d = (sin t, cos t): max q_d'' / max q_d' = 1 rad/s on both joints
    np.testing.assert_allclose(ch["reference_rate"], [1.0, 1.0], rtol=1e-3)
    # the equivalent control's peak over NN1's scale is the feasibility peak over U_max
    from nsmc.plants.arms import feasibility

    peak = np.asarray(feasibility(p, samples=200)["peak_torque"])
    np.testing.assert_allclose(ch["ueq_vs_nn1_scale"], peak / np.asarray(c.U_max))


def test_any_arm_counts_every_cycle_of_a_period_off_the_sample_grid():
    """Lewis's period 2 pi s is no whole number of 2 ms samples: four cycles are four."""
    d = evaluate_arm(arm("lewis"), cycles=4, seeds=0)
    assert d["success"] and len(d["cycle_rms"]) == 4


# --- nsmc any-arm --config: a user's own arm -------------------------------------------
CONFIG = """
[plant]
kind = "arm"
name = "pelican"

[reference]
kind = "quintic"
waypoints = [[0.0, 0.0], [0.5, 0.3]]
move_time = 0.5
dwell = 0.25

[sim]
Ts = 0.002
substeps = 2
"""


def test_any_arm_config_runs_the_configs_plant_reference_and_timing(tmp_path):
    from nsmc.cli import main
    from nsmc.plants.arms import ArmPreset
    from nsmc.scenario.arm import preset_from_config
    from nsmc.trajectories import QuinticPointToPoint

    cfg = tmp_path / "mine.toml"
    cfg.write_text(CONFIG)
    ref = QuinticPointToPoint(waypoints=((0.0, 0.0), (0.5, 0.3)), move_time=0.5, dwell=0.25)
    p = preset_from_config(cfg)
    assert (p.name, p.Ts, p.substeps, p.period) == ("mine", 0.002, 2, ref.period)
    out = tmp_path / "out"
    assert main(["any-arm", "--config", str(cfg), "--cycles", "4", "--seeds", "0",
                 "--out", str(out), "--quiet"]) == 0
    (row,) = json.loads((out / "any_arm.json").read_text())["rows"]
    direct = evaluate_arm(ArmPreset(name="mine", title="", source="", Ts=0.002,
                                    period=ref.period, make_plant=arm("pelican").make_plant,
                                    make_reference=lambda: ref, substeps=2),
                          cycles=4, seeds=0)
    assert row["arm"] == "mine" and row["cycle_rms"] == direct["cycle_rms"]
    assert row["cycle_rms"] != evaluate_arm(
        ArmPreset(name="mine", title="", source="", Ts=0.002, period=ref.period,
                  make_plant=arm("pelican").make_plant, make_reference=lambda: ref,
                  substeps=1), cycles=4, seeds=0)["cycle_rms"]  # substeps reach the run


def test_any_arm_config_needs_a_periodic_reference(tmp_path, capsys):
    from nsmc.cli import main

    cfg = tmp_path / "once.toml"
    cfg.write_text(CONFIG.replace('kind = "quintic"\nwaypoints = [[0.0, 0.0], [0.5, 0.3]]\n'
                                  'move_time = 0.5\ndwell = 0.25',
                                  'kind = "table"\nt = [0.0, 1.0]\nq = [[0.0, 0.0], '
                                  '[0.1, 0.1]]'))
    out = tmp_path / "o"
    assert main(["any-arm", "--config", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "reference" in err[0] and "periodic" in err[0], err
    assert not out.exists()


def test_doc_marker_selects_the_block(tmp_path):
    from nsmc.studies.any_arm.evaluate import write_doc

    doc = tmp_path / "d.md"
    doc.write_text("<!-- any-arm:begin -->\nA\n<!-- any-arm:end -->\n"
                   "<!-- mine:begin -->\nB\n<!-- mine:end -->\n")
    write_doc(doc, "new\n", "mine")
    assert doc.read_text() == ("<!-- any-arm:begin -->\nA\n<!-- any-arm:end -->\n"
                               "<!-- mine:begin -->\nnew\n<!-- mine:end -->\n")
    with pytest.raises(ConfigError, match="--doc"):
        write_doc(doc, "x", "other")


def test_held_out_robots_build_from_configs():
    """The UR10 and xArm7 plant kinds: the URDFs' joint counts and effort limits."""
    pytest.importorskip("pinocchio")
    from pathlib import Path

    from nsmc.scenario.config import load_config

    root = Path(__file__).resolve().parents[1] / "examples"
    ur10 = load_config(root / "ur10.toml").plant
    xarm = load_config(root / "xarm7.toml").plant
    np.testing.assert_array_equal(ur10.tau_max, [330, 330, 150, 54, 54, 54])
    np.testing.assert_array_equal(xarm.tau_max, [50, 50, 30, 30, 30, 20, 20])
