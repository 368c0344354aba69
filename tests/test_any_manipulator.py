"""n-joint NSMC on URDF arms (Pinocchio), MuJoCo models, and `nsmc run` configs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from nsmc import metrics
from nsmc.cli import main
from nsmc.errors import ConfigError
from nsmc.scenario.config import load_config, scenario_from_dict
from nsmc.sim import SimulationResult, simulate

pytest.importorskip("pinocchio")
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def panda_runs():
    """The Panda example scenario under NSMC, PD of the same bandwidth and SMC h(S)."""
    from nsmc.controllers import PD, SMC

    sc = load_config(EXAMPLES / "panda.toml")
    plant, ref, opts = sc.plant, sc.reference, sc.options
    duration = 12.0
    window = (duration - ref.period, duration)
    q0 = np.asarray(ref.waypoints[0])
    # same bandwidth: the sliding surfaces S_j = 20 e_j + e_j' <-> PD poles at 20 rad/s
    pd = PD.with_bandwidth(np.diag(plant.mass_matrix(q0)), 20.0, zeta=1.0)
    eye = np.eye(7)
    smc = SMC(nominal=plant.nominal_copy(), n_joints=7, G=np.hstack([20 * eye, eye]),
              K=np.diag(0.8 * plant.tau_max))
    runs = {name: simulate(plant, c, ref, duration, options=opts, initial_error=0.05)
            for name, c in (("nsmc", sc.controller), ("pd", pd), ("smc_sigmoid", smc))}
    return runs, window


def test_panda_nsmc_beats_pd_without_chattering(panda_runs):
    runs, window = panda_runs
    for r in runs.values():
        assert r.success, r.message
    rms = {n: metrics.rms_error(r, window) for n, r in runs.items()}
    chat = {n: metrics.chattering_index(r, window) for n, r in runs.items()}
    # final-cycle tracking better than PD's on every joint
    assert np.all(rms["nsmc"] < rms["pd"]), (rms["nsmc"], rms["pd"])
    # no chattering: total variation of the torque within 2x of SMC with h(S)
    assert np.all(chat["nsmc"] <= 2.0 * chat["smc_sigmoid"]), (chat["nsmc"], chat["smc_sigmoid"])
    # and no switching content: almost no torque power above 50 Hz
    assert np.all(metrics.hf_power_ratio(runs["nsmc"], window) < 1e-3)


def test_panda_nsmc_learns_gravity(panda_runs):
    """NN1 carries the gravity load: its U_eq tracks the true equivalent control."""
    from nsmc.plants.robots import panda_plant

    runs, window = panda_runs
    plant = panda_plant()
    rel = metrics.ueq_relative_error(runs["nsmc"], plant, window)
    big = [1, 3]  # shoulder and elbow: their U_eq is mostly the gravity load
    gravity_share = np.sqrt(np.mean([plant.gravity(q) ** 2 for q in runs["nsmc"].q[-2000:]],
                                    axis=0))
    assert np.all(gravity_share[big] > 5.0), gravity_share  # N m: the load is real
    assert np.all(rel[big] < 0.15), rel


def test_mujoco_panda_end_to_end(tmp_path):
    pytest.importorskip("mujoco")
    sc = scenario_from_dict({
        "plant": {"kind": "panda_mujoco"},
        "controller": {"kind": "nsmc_recommended", "input_max": [2.5, 0.5], "mu": 0.04},
        "reference": {"kind": "quintic", "waypoints": [
            [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
            [0.3, -0.485, 0.3, -2.056, 0.3, 1.871, 1.085]], "move_time": 1.0, "dwell": 0.5},
        "sim": {"Ts": 0.001, "substeps": 2}, "run": {"duration": 3.0}}, base=tmp_path)
    r = simulate(sc.plant, sc.controller, sc.reference, sc.duration, options=sc.options)
    assert r.success, r.message
    assert r.q.shape == (3000, 7)
    # it tracks: after the first move the error is a small fraction of the 0.3 rad move
    assert np.max(np.abs(r.window(2.0, 3.0).e)) < 0.01


@pytest.mark.parametrize("name", ["dd_arm", "ur5", "panda"])
def test_example_configs_run_end_to_end(name, tmp_path):
    out = tmp_path / name
    assert main(["run", str(EXAMPLES / f"{name}.toml"), "--out", str(out),
                 "--no-progress"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc) >= {"nsmc_version", "scenario", "window", "controllers", "claims"}
    (entry,) = doc["controllers"].values()
    assert entry["success"] is True
    r = SimulationResult.load(out / "runs" / f"{name}.npz")
    m = r.n_joints
    assert len(entry["rms_error"]) == m and all(np.isfinite(entry["rms_error"]))
    # the final-window RMS error the file reports is the one of the saved run
    np.testing.assert_allclose(entry["rms_error"],
                               metrics.rms_error(r, tuple(doc["window"]["final"])), rtol=1e-12)
    for f in ("errors.png", "control.png", "report.md", "metrics.csv"):
        assert (out / f).stat().st_size > 0
    assert len((out / "metrics.csv").read_text().strip().splitlines()) == 1 + m


@pytest.mark.parametrize("text, field", [
    ('[plant]\nkind = "scara9000"\n', "plant.kind"),
    ('[controller]\nkind = "nsmc"\nmu = -1.0\n', "controller.mu"),
    ('[controller]\nkind = "nsmc"\nwrong_key = 1\n', "controller"),
    ('[sim]\nTs = 0.0\n', "sim.Ts"),
    ('[sim]\nframe_rate = 3\n', "sim.frame_rate"),
    ('[run]\nduration = -2.0\n', "run.duration"),
    ('[reference]\nkind = "spiral"\n', "reference.kind"),
    ('[disturbance]\nkind = "sine"\n', "disturbance.amplitude"),
    ('[oops]\nx = 1\n', "oops"),
    ('[plant]\nkind = "two_link"\np1 = "heavy"\n', "plant"),
    ('this is = not toml [', "CONFIG"),
])
def test_bad_config_exits_2_with_one_line_naming_the_field(text, field, tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_config(cfg)
    assert exc.value.field.startswith(field), exc.value.field
    assert main(["run", str(cfg), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0] and "Traceback" not in err[0]


@pytest.mark.parametrize("friction", [{}, {"friction_coulomb": 0.5},
                                      {"friction_coulomb": 0.5, "coulomb_smooth_velocity": 0.01},
                                      {"friction_viscous": 0.0}])
def test_pinocchio_fast_rk4_is_the_generic_rk4_bit_for_bit(friction):
    """PinocchioPlant.advance inlines its forward dynamics; it must still be exactly
    nsmc.plants.base.rk4_step on forward_dynamics."""
    from nsmc.plants.base import rk4_step
    from nsmc.plants.robots import panda_plant

    plant = panda_plant(**friction)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, dq, tau = rng.uniform(-1, 1, (3, 7))
        fast = plant.advance(q, dq, tau, 1e-3)
        ref = rk4_step(plant, q, dq, tau, 1e-3)
        assert np.array_equal(fast[0], ref[0]) and np.array_equal(fast[1], ref[1])
