"""Sizing rules that read an identification: the sampled loop gain per sample, slope
b_max Ts, of every rule's feedback slope within LOOP_GAIN (and LOOP_GAIN_LIMIT at an
adaptation's upper limits); nothing lowered where the torque-sized gain already is;
configs and paths; the rules without an identification unchanged."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nsmc.controllers import NSMC, build_controller
from nsmc.controllers.sizing import LOOP_GAIN, LOOP_GAIN_LIMIT
from nsmc.identify import from_model
from nsmc.identify.result import H_SLOPE
from nsmc.plants.arms import arm

pytest.importorskip("pinocchio")

TOL = 1 + 1e-12
UR10 = Path(__file__).resolve().parents[1] / "examples" / "ur10.toml"


@pytest.fixture(scope="module")
def ur10():
    from nsmc.scenario.arm import preset_from_config

    p = preset_from_config(UR10)
    plant, ref = p.make_plant(), p.make_reference()
    return plant, ref, p.Ts, from_model(plant, ref, p.Ts)


def _nsmc_gains(c, m):
    p = c.get_params()
    d = np.diag_indices(m)
    return (np.asarray(p["K_init"])[d], np.asarray(p["K_max"])[d],
            np.diag(np.asarray(p["G_init"])[:, m:]), np.diag(np.asarray(p["G_max"])[:, m:]))


@pytest.mark.parametrize("kind", ["nsmc", "nsmc_recommended", "smc_model_free",
                                  "nsmc_recommended_model_free"])
def test_nsmc_loop_gain_held(ur10, kind):
    plant, ref, Ts, ident = ur10
    m = plant.n_joints
    before = build_controller(kind, plant, Ts, reference=ref)
    c = build_controller(kind, plant, Ts, reference=ref, identification=ident)
    K0, Kmax, Gv0, Gvmax = _nsmc_gains(c, m)
    assert np.all(ident.loop_gain(H_SLOPE * Gv0 * K0, Ts) <= LOOP_GAIN * TOL)
    assert np.all(ident.loop_gain(H_SLOPE * Gvmax * Kmax, Ts) <= LOOP_GAIN_LIMIT * TOL)
    # only lowered: the joints whose torque-sized gain was within the target keep it
    K0b = _nsmc_gains(before, m)[0]
    assert np.all(K0 <= K0b)
    keep = ident.loop_gain(H_SLOPE * Gv0 * K0b, Ts) <= LOOP_GAIN
    np.testing.assert_array_equal(K0[keep], K0b[keep])
    assert keep.any() and not keep.all()  # UR10: heavy base joints, light wrists
    # K's off-diagonal limits within 0.005 K_max,jj of their row
    Km = np.asarray(c.get_params()["K_max"])
    off = ~np.eye(m, dtype=bool)
    assert np.all(np.abs(Km[off]) <= (0.005 * np.repeat(np.diag(Km), m).reshape(m, m))[off]
                  * TOL)


def test_twin_shares_the_identified_gains(ur10):
    plant, ref, Ts, ident = ur10
    a = NSMC.recommended(plant, ref, Ts=Ts, identification=ident).get_params()
    b = NSMC.model_free(plant, ref, Ts=Ts, identification=ident).get_params()
    for k in ("G_init", "G_min", "G_max", "K_init", "K_min", "K_max"):
        np.testing.assert_array_equal(a[k], b[k])
    assert not b["use_nn1"] and not b["adapt_nn2"]


@pytest.mark.parametrize("kind, slope", [
    ("pd", lambda p, m: np.asarray(p["Kd"])),
    ("slotine_li", lambda p, m: np.asarray(p["K_D"])),
    ("fel", lambda p, m: np.asarray(p["K_D"])),
    ("rbf_smc", lambda p, m: np.diag(np.asarray(p["G"])[:, m:]) * (
        np.asarray(p["K_D"]) + np.asarray(p["K"]) / p["boundary_layer"])),
    ("smc", lambda p, m: np.diag(np.asarray(p["G"])[:, m:])
        * np.diag(np.asarray(p["K"], float).reshape(m, m)) * 0.5),  # sigmoid: h'(0) = 1/2
])
def test_baseline_slopes_held(ur10, kind, slope):
    plant, ref, Ts, ident = ur10
    m = plant.n_joints
    c = build_controller(kind, plant, Ts, reference=ref, identification=ident)
    g = ident.loop_gain(slope(c.get_params(), m), Ts)
    assert np.all(g <= LOOP_GAIN * TOL)
    g0 = ident.loop_gain(slope(build_controller(kind, plant, Ts, reference=ref).get_params(),
                               m), Ts)
    assert g0.max() > 2  # the torque-sized rule was unstable on the wrist
    c.reset(0)


def test_a_given_key_is_kept(ur10):
    plant, ref, Ts, ident = ur10
    c = build_controller("pd", plant, Ts, reference=ref, identification=ident, Kd=3.0)
    assert c.get_params()["Kd"] == 3.0
    # the key not given is still held: Kp scaled by the factor that holds the given Kd
    kp0 = build_controller("pd", plant, Ts, reference=ref).get_params()["Kp"]
    f = np.minimum(1.0, LOOP_GAIN / ident.loop_gain(np.full(plant.n_joints, 3.0), Ts))
    np.testing.assert_allclose(c.get_params()["Kp"], kp0 * f, rtol=1e-12)
    assert np.any(f < 1)


def test_adaptive_smc_held_at_its_largest_gain(ur10):
    plant, ref, Ts, ident = ur10
    m = plant.n_joints
    c = build_controller("adaptive_smc", plant, Ts, reference=ref, identification=ident)
    p = c.get_params()
    G = np.asarray(p["G"] if p["G"] is not None else np.hstack([20 * np.eye(m), np.eye(m)]))
    slope = np.diag(G[:, m:]) * np.asarray(p["K_max"]) / np.asarray(p["eps"])
    assert np.all(ident.loop_gain(slope, Ts) <= LOOP_GAIN_LIMIT * TOL)
    assert np.all(np.asarray(p["K_init"]) <= np.asarray(p["K_max"]))
    c.reset(0)


def test_identification_from_a_path_and_a_config(tmp_path, ur10):
    from nsmc.scenario.config import load_config

    plant, ref, Ts, ident = ur10
    f = tmp_path / "ident.json"
    ident.save(f)
    c = build_controller("nsmc_recommended", plant, Ts, reference=ref, identification=str(f))
    d = NSMC.recommended(plant, ref, Ts=Ts, identification=ident).get_params()
    np.testing.assert_array_equal(c.get_params()["K_init"], d["K_init"])
    cfg = tmp_path / "ur10.toml"
    text = UR10.read_text().replace(
        'kind = "nsmc_recommended"', 'kind = "nsmc_recommended"\nidentification = "ident.json"')
    cfg.write_text(text)
    sc = load_config(cfg)
    np.testing.assert_array_equal(sc.controller.get_params()["K_init"], d["K_init"])


def test_paper_arm_without_identification_unchanged():
    """No identification: the published gains, as before."""
    from nsmc.controllers.paper_values import PAPER_K_INIT, PAPER_K_MAX

    plant = arm("paper").make_plant()
    p = build_controller("nsmc", plant, 0.002, identification=None).get_params()
    np.testing.assert_array_equal(p["K_init"], PAPER_K_INIT)
    np.testing.assert_array_equal(p["K_max"], PAPER_K_MAX)


def test_paper_arm_with_identification():
    """The paper arm's base joint is inside the target (0.13 per sample) and keeps its
    published K; the elbow (1.08 per sample) is lowered to the target."""
    p = arm("paper")
    plant, ref = p.make_plant(), p.make_reference()
    ident = from_model(plant, ref, p.Ts)
    c = NSMC.paper(plant, identification=ident, Ts=p.Ts)
    K0 = np.diag(np.asarray(c.get_params()["K_init"]))
    assert K0[0] == 400.0
    np.testing.assert_allclose(ident.loop_gain(H_SLOPE * K0, p.Ts)[1], LOOP_GAIN, rtol=1e-12)


def test_the_slope_is_lowered_through_the_surface_where_k_would_fall_below_the_need():
    """A generated arm (tuning population, seed 3, arm 0) whose light base joints allow a
    slope of ~14 N m s/rad against a ~150 N m equivalent control: K_jj stays at
    K_EQUIVALENT_MARGIN x the equivalent-control peak (or its torque-sized value, if
    lower), row j of G carries the rest, its direction G_p / G_v unchanged, and the
    slope h'(0) G_v K_jj b_j Ts is held at LOOP_GAIN as before."""
    from nsmc.controllers.nsmc import K_EQUIVALENT_MARGIN
    from nsmc.plants.population import population_arm

    p = population_arm(3, 0)
    plant, ref = p.make_plant(), p.make_reference()
    ident = from_model(plant, ref, p.Ts)
    m = plant.n_joints
    before = NSMC.recommended(plant, ref, Ts=p.Ts)
    c = NSMC.recommended(plant, ref, Ts=p.Ts, identification=ident)
    K0b, _, Gv0b, _ = _nsmc_gains(before, m)
    K0, _, Gv0, _ = _nsmc_gains(c, m)
    need = K_EQUIVALENT_MARGIN * np.asarray(ident.ueq_peak)
    slope = ident.loop_gain(H_SLOPE * Gv0 * K0, p.Ts)
    assert np.all(slope <= LOOP_GAIN * TOL)
    assert np.all(K0 >= np.minimum(K0b, need) / TOL) and np.all(K0 <= K0b * TOL)
    through_g = Gv0 < Gv0b / TOL
    assert through_g.sum() >= 2, (K0, need, Gv0)  # the arm's base joints
    np.testing.assert_allclose(slope[through_g], LOOP_GAIN, rtol=1e-12)
    np.testing.assert_allclose(K0[through_g], np.minimum(K0b, need)[through_g], rtol=1e-12)
    G, Gb = np.asarray(c.get_params()["G_init"]), np.asarray(before.get_params()["G_init"])
    np.testing.assert_allclose(G[:, :m] / Gv0[:, None], Gb[:, :m] / Gv0b[:, None],
                               rtol=1e-12)
    # the sliding-rate step reads the identified b (not its online estimate)
    np.testing.assert_array_equal(c.get_params()["nn1_rate_b"], ident.b_max)


def test_fel_learning_time_lengthened(ur10):
    from nsmc.controllers.fel import DEFAULT_LEARNING_TIME, IDENTIFIED_LEARNING_TIME

    plant, ref, Ts, ident = ur10
    c = build_controller("fel", plant, Ts, reference=ref, identification=ident)
    assert c.get_params()["learning_time"] == IDENTIFIED_LEARNING_TIME > DEFAULT_LEARNING_TIME
    assert build_controller("fel", plant, Ts, reference=ref).get_params()[
        "learning_time"] == DEFAULT_LEARNING_TIME
    given = build_controller("fel", plant, Ts, reference=ref, identification=ident,
                             learning_time=0.02)
    assert given.get_params()["learning_time"] == 0.02


def test_rbf_smc_rate_and_output_bound(ur10):
    """gamma lowered with K_D (Gamma ||Phi||^2 = RULE_RATE K_D still), and the
    e-modification's bound ||Phi||^2 / sigma at IDENTIFIED_OUTPUT_BOUND x the identified
    equivalent-control peak, within [RULE_OUTPUT_FLOOR, RULE_OUTPUT_BOUND] tau_max."""
    from nsmc.controllers import rbf_smc as r

    plant, ref, Ts, ident = ur10
    m = plant.n_joints
    before = build_controller("rbf_smc", plant, Ts, reference=ref).get_params()
    p = build_controller("rbf_smc", plant, Ts, reference=ref, identification=ident).get_params()
    np.testing.assert_allclose(np.asarray(p["gamma"]) / np.asarray(p["K_D"]),
                               np.asarray(before["gamma"]) / np.asarray(before["K_D"]),
                               rtol=1e-12)
    assert np.any(np.asarray(p["gamma"]) < np.asarray(before["gamma"]))
    phi_sq = m * r._PHI_SQ_PER_DIM ** r.N_INPUTS
    bound = phi_sq / np.asarray(p["sigma"])
    tau, ueq = np.asarray(ident.tau_max), np.asarray(ident.ueq_peak)
    np.testing.assert_allclose(
        bound, np.clip(r.IDENTIFIED_OUTPUT_BOUND * ueq, r.RULE_OUTPUT_FLOOR * tau,
                       r.RULE_OUTPUT_BOUND * tau), rtol=1e-12)
    inside = r.IDENTIFIED_OUTPUT_BOUND * ueq > r.RULE_OUTPUT_FLOOR * tau
    assert inside.any()
    # the range the reference needs is kept: >= 2 x the peak where the floor does not bind
    assert np.all(bound[inside] >= 2 * ueq[inside] * (1 - 1e-12))
    assert np.all(bound <= phi_sq / np.asarray(before["sigma"]) * TOL)
    c = build_controller("rbf_smc", plant, Ts, reference=ref, identification=ident,
                         modification="sigma", sigma=[1e-3] * m)
    np.testing.assert_array_equal(c.get_params()["sigma"], [1e-3] * m)


def test_slotine_li_gamma_lowered_with_kd(ur10):
    """Gamma x the smallest K_D factor: the averaged parameter-error dynamics' fastest
    mode stays no faster than 1 / T_a after K_D is lowered."""
    from nsmc.controllers.slotine_li import IDENTIFIED_GAMMA_FACTOR, excitation

    plant, ref, Ts, ident = ur10
    m = plant.n_joints
    before = build_controller("slotine_li", plant, Ts, reference=ref)
    c = build_controller("slotine_li", plant, Ts, reference=ref, identification=ident)
    f = np.asarray(c.get_params()["K_D"]) / np.asarray(before.get_params()["K_D"])
    assert f.min() < 1
    g = np.asarray(c.get_params()["Gamma"])
    np.testing.assert_allclose(g, np.asarray(before.get_params()["Gamma"]) * f.min()
                               * IDENTIFIED_GAMMA_FACTOR, rtol=1e-12)
    # lambda_max(Gamma A) along the reference, A = mean Y' K_D^-1 Y at the lowered K_D
    reg = c._regressor_fn(m)
    q, dq, ddq = excitation(ref, m)
    w = 1.0 / np.sqrt(np.asarray(c.get_params()["K_D"])).reshape(m, 1)
    A = sum((reg(q[k], dq[k], dq[k], ddq[k]) * w).T @ (reg(q[k], dq[k], dq[k], ddq[k]) * w)
            for k in range(q.shape[0])) / q.shape[0]
    sq = np.sqrt(g)
    rate = np.linalg.eigvalsh(sq[:, None] * A * sq[None, :])[-1]
    assert rate <= (1.0 / c.adaptation_time) * (1 + 1e-9)
    # at the torque-sized Gamma it would be faster: the check can fail
    g0 = np.sqrt(np.asarray(before.get_params()["Gamma"]))
    assert np.linalg.eigvalsh(g0[:, None] * A * g0[None, :])[-1] > 1.0 / c.adaptation_time


def test_super_twisting_k1_capped_by_its_limit_cycle(ur10):
    from nsmc.controllers.super_twisting import IDENTIFIED_CHATTER, IDENTIFIED_K1_RAISE

    plant, ref, Ts, ident = ur10
    k1_0 = np.asarray(build_controller("super_twisting", plant, Ts, reference=ref)
                      .get_params()["k1"])
    c = build_controller("super_twisting", plant, Ts, reference=ref, identification=ident)
    k1 = np.asarray(c.get_params()["k1"])
    torque = ident.b_max * Ts * k1 ** 2 / 2  # G_v = 1 on the default surface
    assert np.all(torque <= IDENTIFIED_CHATTER * np.asarray(ident.tau_max) * TOL)
    assert np.all(k1 <= IDENTIFIED_K1_RAISE * k1_0 * TOL)
    raised, capped = k1 > k1_0, k1 < IDENTIFIED_K1_RAISE * k1_0 * (1 - 1e-12)
    assert raised.any() and capped.any()  # UR10: heavy base joints raised, wrists capped
    # the model-based form is unchanged
    a = build_controller("super_twisting_model", plant, Ts, reference=ref).get_params()
    b = build_controller("super_twisting_model", plant, Ts, reference=ref,
                         identification=ident).get_params()
    np.testing.assert_array_equal(a["k1"], b["k1"])
