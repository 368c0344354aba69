"""NSMC's sizing rules (paper / recommended / model_free twin from a plant and a
reference), the config kinds that use them, and the NN1 stabiliser options."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from nsmc.controllers import NSMC
from nsmc.controllers.nsmc import (
    INPUT_MAX_FLOOR,
    K_FRACTION,
    NN1_SCALE_FRACTION,
    faithful_sizing,
)
from nsmc.controllers.nsmc_kernel import HIDDEN_PER_JOINT
from nsmc.controllers.paper_values import PAPER_K_INIT, PAPER_K_MAX, PAPER_K_MIN
from nsmc.controllers.registry import build_controller
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm
from nsmc.plants.arms import arm
from nsmc.sim import simulate
from nsmc.trajectories import Sinusoid, paper_reference, reference_bounds

ARM = TwoLinkArm.paper()
REF = paper_reference()
OTHER = ARM.with_params(tau_max=(120.0, 30.0))  # a two-joint arm that is not the paper's


def test_faithful_sizing_on_the_paper_arm_is_the_published_values():
    c = NSMC.paper(ARM, REF)
    p, d = c.get_params(), NSMC().get_params()
    for k in ("K_init", "K_min", "K_max", "U_max", "G_init", "G_min", "G_max"):
        np.testing.assert_array_equal(np.asarray(p[k], float), np.asarray(d[k], float), k)
    # and the two builds run bit-identically
    a = simulate(ARM, c, REF, 0.4, initial_error=[0.1, 0.1])
    b = simulate(ARM, NSMC.paper(), REF, 0.4, initial_error=[0.1, 0.1])
    np.testing.assert_array_equal(a.u, b.u)


def test_faithful_sizing_scales_the_published_fractions():
    kw = faithful_sizing(OTHER)
    r = np.array([120.0 / 500.0, 30.0 / 200.0])
    np.testing.assert_allclose(np.diag(kw["K_init"]), np.diag(PAPER_K_INIT) * r, rtol=1e-15)
    np.testing.assert_allclose(np.diag(kw["K_min"]), np.diag(PAPER_K_MIN) * r, rtol=1e-15)
    np.testing.assert_allclose(np.diag(kw["K_max"]), [120.0, 30.0], rtol=1e-15)
    assert kw["K_max"][0, 1] == PAPER_K_MAX[0][1]  # off-diagonals stay in N m
    np.testing.assert_allclose(kw["U_max"], [120.0, 30.0], rtol=1e-15)


def test_recommended_sizing_from_limits_and_reference():
    c = NSMC.recommended(OTHER, REF)
    p = c.get_params()
    np.testing.assert_allclose(np.diag(p["K_init"]), K_FRACTION * np.array([120.0, 30.0]))
    np.testing.assert_allclose(p["U_max"], NN1_SCALE_FRACTION * np.array([120.0, 30.0]))
    b = reference_bounds(REF)
    q, v = np.maximum(b.q, INPUT_MAX_FLOOR[0]), np.maximum(b.dq, INPUT_MAX_FLOOR[1])
    np.testing.assert_allclose(p["input_max"], np.concatenate([q, v, q, v]))
    assert (p["nn2_increments"], p["nn1_bias"], p["mu"]) == ("rate", True, 0.2)
    # without a plant: the same rule on the paper arm and its reference
    a, b2 = NSMC.recommended().get_params(), NSMC.recommended(ARM, REF).get_params()
    for k in a:
        np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b2[k]), err_msg=k)


def test_a_joint_at_rest_gets_the_floor():
    ref = Sinusoid(amplitude=(0.5, 0.0), frequency=(0.5, 0.5))
    p = NSMC.recommended(ARM, ref).get_params()
    assert p["input_max"][1] == INPUT_MAX_FLOOR[0] and p["input_max"][3] == INPUT_MAX_FLOOR[1]


def test_model_free_is_the_exact_twin():
    for plant in (ARM, OTHER):
        rec, twin = NSMC.recommended(plant, REF), NSMC.model_free(plant, REF)
        pr, pt = rec.get_params(), twin.get_params()
        for k in ("G_init", "G_min", "G_max", "K_init", "K_min", "K_max", "Ts"):
            np.testing.assert_array_equal(np.asarray(pr[k]), np.asarray(pt[k]), err_msg=k)
        assert not (pt["use_nn1"] or pt["learn_nn1"] or pt["adapt_nn2"])
        r = simulate(plant, twin, REF, 0.2, initial_error=[0.1, 0.1])
        assert np.all(r.diagnostics["U_eq"] == 0.0)  # no equivalent-control term
        np.testing.assert_array_equal(r.diagnostics["K"][-1], pt["K_init"])  # fixed gains


@pytest.mark.parametrize("kind", ["nsmc", "nsmc_recommended", "smc_model_free",
                                  "nsmc_recommended_model_free"])
def test_config_kinds_use_the_plants_limits(kind):
    """The issue's defect: a config kind on a two-joint plant that is not the paper arm
    carried the paper arm's K and NN1 scale."""
    c = build_controller(kind, OTHER, 0.002, reference=REF)
    assert np.diag(np.asarray(c.get_params()["K_max"]))[0] == pytest.approx(120.0)


def test_infinite_torque_limits_are_refused_naming_what_to_give():
    plant = ARM.with_params()
    plant.tau_max = np.array([np.inf, 200.0])
    with pytest.raises(ConfigError, match="plant.tau_max") as e:
        NSMC.recommended(plant, REF)
    assert "controller.K_init" in str(e.value) and "controller.U_max" in str(e.value)
    with pytest.raises(ConfigError, match="plant.tau_max"):
        build_controller("nsmc_recommended", plant, 0.002, reference=REF)
    # every torque-sized value given: no limit is needed
    gains = dict(K_init=np.diag([300.0, 100.0]), K_min=np.diag([10.0, 5.0]),
                 K_max=np.diag([400.0, 150.0]), U_max=[200.0, 80.0])
    c = NSMC.recommended(plant, REF, **gains)
    np.testing.assert_array_equal(c.get_params()["U_max"], [200.0, 80.0])


@pytest.mark.parametrize("U", [np.inf, [100.0, np.inf], 0.0, -1.0])
def test_for_joints_refuses_limits_it_cannot_size_from(U):
    with pytest.raises(ConfigError, match="U_max") as e:
        NSMC.for_joints(2, U_max=U)
    assert "K_init" in str(e.value)  # says what to give instead


def test_for_joints_is_the_same_rule():
    c = NSMC.for_joints(3, U_max=[10.0, 20.0, 30.0])
    p = c.get_params()
    np.testing.assert_allclose(np.diag(p["K_init"]), [8.0, 16.0, 24.0])
    np.testing.assert_allclose(np.diag(p["K_min"]), [0.4, 0.8, 1.2])
    assert p["K_min"][0, 1] == -1.0 and p["K_max"][0, 1] == 1.0


# --- NN1 stabilisers ----------------------------------------------------------------
def _run(**kw):
    c = NSMC.recommended(ARM, REF, **kw)
    return c, simulate(ARM, c, REF, 1.0, initial_error=[0.1, 0.1])


def test_stabilisers_off_are_the_printed_rule():
    """Explicit 'off' values give the bit-identical run (each option is a branch)."""
    _, a = _run()
    _, b = _run(nn1_step="plain", nn1_leak=0.0, nn1_dead_zone=0.0,
                nn1_weight_max=math.inf)
    np.testing.assert_array_equal(a.u, b.u)


@pytest.mark.parametrize("kw", [dict(nn1_step="normalised"), dict(nn1_leak=0.05),
                                dict(nn1_leak=0.5, nn1_leak_rule="e"),
                                dict(nn1_dead_zone=0.05), dict(nn1_weight_max=0.015)])
def test_each_stabiliser_changes_the_learning(kw):
    _, a = _run()
    c, b = _run(**kw)
    assert b.success
    assert not np.array_equal(a.u, b.u)


def test_weight_projection_bounds_every_weight():
    free, r_free = _run()
    # weights start within +-0.01; free, W_y passes the bound below within 1 s (0.0126)
    assert np.abs(free.get_state()["W_y"]).max() > 0.011
    c, r = _run(nn1_weight_max=0.011)
    s = c.get_state()
    assert max(np.abs(s["W_z"]).max(), np.abs(s["W_y"]).max()) <= 0.011
    assert not np.array_equal(r.u, r_free.u)  # the projection acted on the way


def test_full_dead_zone_freezes_nn1():
    c = NSMC.recommended(ARM, REF, nn1_dead_zone=0.999).reset(0)
    w0 = {k: v.copy() for k, v in c.get_state().items() if k in ("W_z", "W_y")}
    simulate(ARM, c, REF, 0.5, initial_error=[0.01, 0.01], reset=False)
    w1 = c.get_state()
    for k, v in w0.items():
        np.testing.assert_array_equal(w1[k], v, err_msg=k)


@pytest.mark.parametrize("hidden", ["shared", "per_joint"])
def test_normalised_step_size_of_the_output_layer(hidden):
    """One step by hand: the output layer's update is mu / (1 + |Y|^2) dy Y; with
    per-joint groups, output j's is mu / (1 + |Y_j|^2) dy_j Y_j over its own units and
    the bias unit (Y_j), and 0 on the others'."""
    c = NSMC.recommended(ARM, REF, nn1_step="normalised", adapt_nn2=False,
                         nn1_hidden=hidden).reset(0)
    q = np.array([0.05, -0.02])
    dq = np.array([0.1, 0.0])
    qd, dqd = np.zeros(2), np.zeros(2)
    before = c.get_state()["W_y"].copy()
    c.step(0.0, q, dq, qd, dqd, np.zeros(2))
    s, o = {}, 0  # every block, scratch included
    for name, shp in c.state_layout().blocks:
        s[name] = c.state_[o:o + int(np.prod(shp))].reshape(shp).copy()
        o += int(np.prod(shp))
    Y, dy = s["Y"], s["dy"]
    if hidden == "shared":
        expected = c.get_params()["mu"] / (1.0 + Y @ Y) * np.outer(dy, Y)
    else:
        own = np.arange(Y.size - 1) // HIDDEN_PER_JOINT
        expected = np.zeros((2, Y.size))
        for j in range(2):
            Yj = np.where(np.append(own == j, True), Y, 0.0)  # its units and the bias
            expected[j] = c.get_params()["mu"] / (1.0 + Yj @ Yj) * dy[j] * Yj
    assert np.all(dy != 0.0)
    np.testing.assert_allclose(s["W_y"] - before, expected, rtol=1e-12, atol=1e-18)


@pytest.mark.parametrize("key, value, field", [
    ("nn1_step", "fast", "nsmc.nn1_step"), ("nn1_leak", -1.0, "nsmc.nn1_leak"),
    ("nn1_leak_rule", "x", "nsmc.nn1_leak_rule"), ("nn1_dead_zone", 1.0, "nsmc.nn1_dead_zone"),
    ("nn1_dead_zone", "a", "nsmc.nn1_dead_zone"), ("nn1_weight_max", 0.0, "nsmc.nn1_weight_max"),
    ("nn1_weight_max", True, "nsmc.nn1_weight_max")])
def test_bad_stabiliser_values_are_refused(key, value, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        NSMC.recommended(**{key: value}).reset(0)


# --- the any-arm table ----------------------------------------------------------------
def test_any_arm_command_measures_and_writes_the_table(tmp_path):
    from nsmc.cli import main

    doc = tmp_path / "doc.md"
    doc.write_text("intro\n<!-- any-arm:begin -->\nold\n<!-- any-arm:end -->\nrest\n")
    rc = main(["any-arm", "--arms", "pelican", "--cycles", "4", "--seeds", "1", "--out",
               str(tmp_path / "out"), "--doc", str(doc), "--quiet"])
    assert rc == 0
    rows = json.loads((tmp_path / "out" / "any_arm.json").read_text())["rows"]
    (row,) = rows
    assert row["arm"] == "pelican" and row["success"]
    # the ratios are the stored per-cycle values' ratios
    np.testing.assert_allclose(row["final_vs_twin"],
                               np.array(row["cycle_rms"][-1]) / row["twin_cycle_rms"][-1])
    # from the 2nd cycle on: one chattering ratio per cycle, the worst joint's
    assert len(row["chattering_vs_twin_cycles"]) == 3
    assert max(row["chattering_vs_twin_cycles"]) == pytest.approx(
        max(row["chattering_vs_twin_from_2nd"]))
    assert np.max(row["worst_from_2nd"]) >= np.max(row["worst_vs_final"])
    text = doc.read_text()
    assert "old" not in text and "`pelican`" in text and text.endswith("rest\n")
    assert "From the 2nd cycle on" in text


@pytest.mark.parametrize("argv, field", [
    (["--arms", "nope"], "arm"), (["--set", "nope=1"], "--set"), (["--set", "mu"], "--set"),
    (["--set", "mu=-1.0"], "nsmc.mu"), (["--nn1-scale", "0"], "--nn1-scale"),
    (["--cycles", "2"], "--cycles"), (["--perturb", "nope=1"], "--perturb"),
    (["--perturb", "mu=0"], "--perturb"), (["--perturb", "mu=1,x"], "--perturb"),
    (["--perturb", "nn1_step=1"], "--perturb"), (["--perturb", "mu"], "--perturb"),
    (["--perturb", "Ts=1.1"], "--perturb"), (["--perturb", "nn1_leak=2"], "--perturb"),
    (["--perturb", "K_init=1.5"], "nsmc.K_init")])
def test_any_arm_refuses_bad_options(tmp_path, capsys, argv, field):
    from nsmc.cli import main

    out = tmp_path / "o"
    assert main(["any-arm", "--arms", "pelican", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0], err
    assert not out.exists()


def test_any_arm_settings_reach_the_controller_not_the_twin():
    """--set changes the NSMC (and would change a twin's gains too); --nn1-scale sets
    NN1's scale only: the twin's run is the rule's twin either way."""
    from nsmc.studies.any_arm.evaluate import evaluate_arm, parse_settings

    p = arm("pelican")
    over = parse_settings(['nn1_step="normalised"'])
    assert over == {"nn1_step": "normalised"}
    base = evaluate_arm(p, cycles=4, seeds=0)
    var = evaluate_arm(p, cycles=4, seeds=0, nn1_scale=0.3, **over)
    assert var["twin_cycle_rms"] == base["twin_cycle_rms"]
    assert var["cycle_rms"] != base["cycle_rms"]


def test_a_perturbation_by_one_is_the_variant_and_others_reach_the_controller(tmp_path):
    """--perturb KEY=1 measures exactly the unperturbed variant's targets; another factor
    changes KEY in the controller (mu: the twin, whose networks are off, is unchanged),
    and the table gets one column per factor."""
    from nsmc.cli import main
    from nsmc.studies.any_arm.evaluate import TARGETS

    rc = main(["any-arm", "--arms", "pelican", "--cycles", "4", "--seeds", "0",
               "--perturb", "mu=1,0.5", "--out", str(tmp_path), "--quiet"])
    assert rc == 0
    (row,) = json.loads((tmp_path / "any_arm.json").read_text())["rows"]
    same, half = row["perturbed"]
    assert (same["key"], same["factor"], half["factor"]) == ("mu", 1.0, 0.5)
    assert half["value"] == pytest.approx(0.5 * same["value"])
    for k in TARGETS:
        assert same[k] == row[k], k
        assert same["meets"][k] == row["meets"][k], k
    assert half["final_vs_twin"] != row["final_vs_twin"]
    assert "| `mu` x 1 | `mu` x 0.5 |" in (tmp_path / "any_arm.md").read_text()


@pytest.mark.parametrize("name", ["paper", "slotine_li", "pelican", "lewis"])
def test_a_config_kind_is_the_api_rule_on_every_arm(name):
    """nsmc_recommended (and its twin) from a config is NSMC.recommended(plant, reference)
    (NSMC.model_free(...)) with the same values, on each standard two-link arm."""
    p = arm(name)
    plant, ref = p.make_plant(), p.make_reference()
    for kind, api in (("nsmc_recommended", NSMC.recommended),
                      ("nsmc_recommended_model_free", NSMC.model_free)):
        a = build_controller(kind, plant, p.Ts, reference=ref).get_params()
        b = api(plant, ref, Ts=p.Ts).get_params()
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)
        np.testing.assert_allclose(a["U_max"], NN1_SCALE_FRACTION * np.asarray(plant.tau_max))


def test_a_config_arm_runs_under_its_sim_section_without_its_disturbance():
    """nsmc any-arm --config takes the config's sensors (they change the run) but not its
    disturbance or plant change; a sample time other than the arm's is refused."""
    from nsmc.scenario.arm import config_arm
    from nsmc.sim import SimOptions
    from nsmc.studies.any_arm.evaluate import evaluate_arm

    root = Path(__file__).resolve().parents[1] / "examples"
    _, dd = config_arm(root / "dd_arm.toml")
    assert dd.disturbance is None and dd.change_time is None and dd.change_plant is None
    assert (dd.Ts, dd.substeps) == (0.002, 4)
    p, sens = config_arm(root / "paper_arm_sensors.toml")
    assert (sens.noise_q, sens.encoder_counts, sens.velocity_estimator) == (
        1e-4, 65536, "backward_difference")
    clean = evaluate_arm(p, cycles=4, seeds=0)
    noisy = evaluate_arm(p, cycles=4, seeds=0, options=sens)
    assert clean["success"] and noisy["success"]
    assert noisy["twin_cycle_rms"] != clean["twin_cycle_rms"]
    with pytest.raises(ConfigError, match="sim.Ts"):
        evaluate_arm(p, cycles=4, seeds=0, options=SimOptions(Ts=0.001))
