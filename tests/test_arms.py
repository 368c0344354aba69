"""The standard arms (nsmc.plants.arms) and the two-link arm's gravity and p4 terms.

Contract checked here:

* every registered arm's reference is feasible (peak inverse dynamics <= 0.8 of the
  torque limits), the measured ratios are those docs/arms.md states, and an
  infeasible preset is refused naming the arm;
* each two-link arm equals its source's own equations (Slotine & Li's H and h,
  Kelly et al.'s M, C, g for the Pelican, Lewis et al.'s point-mass arm);
* the vertical arm with gravity in its plane and off-axis centres of mass equals an
  independent Pinocchio model of the same chain (M, bias, forward dynamics, with and
  without a tip payload) to 1e-10;
* with no friction and no torque the vertical arm conserves kinetic + potential
  energy, to RK4's order;
* the regressor: Y(q, q', q_r', q_r'') theta == M q_r'' + C q_r' + g + f;
* the compiled closed loop carries gravity (compiled and Python engines agree; an
  exact computed-torque model tracks to round-off);
* configs: ``[plant] kind = "arm"`` and the new ``two_link`` fields, with refusals.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nsmc.errors import ConfigError
from nsmc.plants import Link, TwoLinkArm, TwoLinkArmParams, check_plant
from nsmc.plants.arms import (
    LEWIS_LINKS,
    PELICAN_LINKS,
    ArmPreset,
    arm,
    arms,
    check_feasible,
    feasibility,
    lewis_arm,
    pelican_arm,
    register_arm,
    slotine_li_arm,
)
from nsmc.plants.two_link import arm_rk4_step

SEED = 31000
BUILT_IN = ("paper", "slotine_li", "pelican", "lewis", "ur5", "panda")
#: max peak / tau_max of each built-in arm, measured by feasibility() (docs/arms.md)
MEASURED_RATIO = {"paper": 0.0533, "slotine_li": 0.4982, "pelican": 0.0623,
                  "lewis": 0.4935, "ur5": 0.2630, "panda": 0.2567}


def _states(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2),
               rng.uniform(-3, 3, 2), rng.uniform(-10, 10, 2))


def _needs_pinocchio(name: str) -> None:
    if name in ("ur5", "panda"):
        pytest.importorskip("pinocchio")
        pytest.importorskip("example_robot_data")


# --- registry ----------------------------------------------------------------------------
def test_registry_lists_the_built_in_arms_in_order():
    assert tuple(arms())[:len(BUILT_IN)] == BUILT_IN
    for name in BUILT_IN:
        p = arm(name)
        assert p.name == name and p.source and p.title
        assert p.Ts == (0.001 if name == "panda" else 0.002)
    assert arm("slotine_li").period == 1.0


def test_unknown_arm_is_refused_naming_the_registered_ones():
    with pytest.raises(ConfigError) as exc:
        arm("puma")
    assert exc.value.field == "arm" and exc.value.value == "puma"
    assert all(name in exc.value.allowed for name in BUILT_IN)


@pytest.mark.parametrize("field, changes", [
    ("arm.name", {"name": ""}), ("arm.Ts", {"Ts": 0.0}), ("arm.period", {"period": math.inf}),
])
def test_register_arm_refuses_bad_presets(field, changes):
    base = {"name": "x", "title": "x", "source": "x", "Ts": 0.002, "period": 1.0,
            "make_plant": slotine_li_arm, "make_reference": arm("slotine_li").make_reference}
    with pytest.raises(ConfigError) as exc:
        register_arm(ArmPreset(**{**base, **changes}))
    assert exc.value.field == field
    assert "x" not in arms() or field == "arm.name"


# --- feasibility -----------------------------------------------------------------------
@pytest.mark.parametrize("name", BUILT_IN)
def test_every_arm_is_feasible_with_the_documented_ratio(name):
    _needs_pinocchio(name)
    f = check_feasible(arm(name))
    assert f["max_ratio"] <= 0.8
    np.testing.assert_allclose(f["ratio"], np.array(f["peak_torque"]) / f["tau_max"],
                               rtol=1e-15)
    assert f["max_ratio"] == pytest.approx(MEASURED_RATIO[name], abs=5e-5)
    assert len(f["peak_torque"]) == len(f["joint_names"])


def test_feasibility_matches_the_books_equations_for_slotine_li():
    """Peak |H q_d'' + h-terms| along the raised-cosine reference, computed here from
    the book's equations on the same samples."""
    a1, a2, a3, a4 = 3.34, 0.97, 1.04, 0.60
    n = 2000
    t = np.arange(n) / n  # one period of 1 s
    A = np.radians([30.0, 45.0])
    w = 2 * np.pi
    q = A * (1 - np.cos(w * t[:, None]))
    dq = A * w * np.sin(w * t[:, None])
    ddq = A * w**2 * np.cos(w * t[:, None])
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    H11 = a1 + 2 * a3 * c2 + 2 * a4 * s2
    H12 = a2 + a3 * c2 + a4 * s2
    h = a3 * s2 - a4 * c2
    tau1 = H11 * ddq[:, 0] + H12 * ddq[:, 1] - h * dq[:, 1] * dq[:, 0] \
        - h * (dq[:, 0] + dq[:, 1]) * dq[:, 1]
    tau2 = H12 * ddq[:, 0] + a2 * ddq[:, 1] + h * dq[:, 0] ** 2
    f = feasibility(arm("slotine_li"), samples=n)
    np.testing.assert_allclose(f["peak_torque"], [abs(tau1).max(), abs(tau2).max()],
                               rtol=1e-12)
    # the chosen limits are about twice the peak (docs/arms.md)
    assert 1.8 < min(np.array(f["tau_max"]) / f["peak_torque"]) < 2.2


def test_infeasible_preset_is_refused_naming_the_arm():
    tight = ArmPreset(name="slotine_li_tight", title="t", source="test", Ts=0.002,
                      period=1.0,
                      make_plant=lambda: slotine_li_arm().with_params(tau_max=(150.0, 100.0)),
                      make_reference=arm("slotine_li").make_reference)
    f = feasibility(tight)
    assert f["worst_joint"] == 0 and f["max_ratio"] > 1.0  # 174 N m against 150
    with pytest.raises(ConfigError) as exc:
        check_feasible(tight)
    assert exc.value.field == "arm" and exc.value.value == "slotine_li_tight"
    assert "joint1" in exc.value.allowed and "150 N m" in exc.value.allowed
    # the same preset passes a looser bound only if every joint fits
    with pytest.raises(ConfigError):
        check_feasible(tight, max_ratio=1.0)


@pytest.mark.parametrize("kwargs, field", [
    ({"max_ratio": 0.0}, "max_ratio"), ({"max_ratio": 1.5}, "max_ratio"),
])
def test_check_feasible_refuses_bad_bounds(kwargs, field):
    with pytest.raises(ConfigError) as exc:
        check_feasible(arm("paper"), **kwargs)
    assert exc.value.field == field


def test_feasibility_refuses_bad_sample_counts():
    for bad in (1, 2.5, True):
        with pytest.raises(ConfigError) as exc:
            feasibility(arm("paper"), samples=bad)
        assert exc.value.field == "samples"


# --- each arm against its source's equations -----------------------------------------
def test_slotine_li_arm_is_the_books():
    a1, a2, a3, a4 = 3.34, 0.97, 1.04, 0.60
    plant = slotine_li_arm()
    assert not plant.params.has_gravity
    for q, dq, ddq, _ in _states(50, SEED):
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        H = np.array([[a1 + 2 * a3 * c2 + 2 * a4 * s2, a2 + a3 * c2 + a4 * s2],
                      [a2 + a3 * c2 + a4 * s2, a2]])
        h = a3 * s2 - a4 * c2
        Cdq = np.array([-h * dq[1] * dq[0] - h * (dq[0] + dq[1]) * dq[1], h * dq[0] ** 2])
        np.testing.assert_allclose(plant.mass_matrix(q), H, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(plant.bias(q, dq), Cdq, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(plant.inverse_dynamics(q, dq, ddq), H @ ddq + Cdq,
                                   rtol=1e-13, atol=1e-12)


def test_pelican_arm_is_kelly_santibanez_lorias():
    (m1, l1, lc1, I1, _), (m2, _, lc2, I2, _) = (
        (k.mass, k.length, k.com, k.inertia, k.com_angle) for k in PELICAN_LINKS)
    g = 9.81
    plant = pelican_arm()
    for q, dq, _, _ in _states(50, SEED + 1):
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        M = np.array([
            [m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + I1 + I2,
             m2 * (lc2**2 + l1 * lc2 * c2) + I2],
            [m2 * (lc2**2 + l1 * lc2 * c2) + I2, m2 * lc2**2 + I2]])
        k = m2 * l1 * lc2 * s2
        C = np.array([[-k * dq[1], -k * (dq[0] + dq[1])], [k * dq[0], 0.0]])
        G = np.array([(m1 * lc1 + m2 * l1) * g * math.sin(q[0])
                      + m2 * lc2 * g * math.sin(q[0] + q[1]),
                      m2 * lc2 * g * math.sin(q[0] + q[1])])
        np.testing.assert_allclose(plant.mass_matrix(q), M, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(plant.coriolis(q, dq), C, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(plant.gravity(q), G, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(plant.bias(q, dq), C @ dq + G, rtol=1e-13, atol=1e-13)
    assert tuple(plant.tau_max) == (150.0, 15.0)


def test_lewis_arm_is_the_point_mass_arm():
    m1, m2 = (k.mass for k in LEWIS_LINKS)
    a1 = a2 = 1.0
    g = 9.8
    plant = lewis_arm()
    for q, dq, _, _ in _states(50, SEED + 2):
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        M = np.array([[(m1 + m2) * a1**2 + m2 * a2**2 + 2 * m2 * a1 * a2 * c2,
                       m2 * a2**2 + m2 * a1 * a2 * c2],
                      [m2 * a2**2 + m2 * a1 * a2 * c2, m2 * a2**2]])
        V = np.array([-m2 * a1 * a2 * (2 * dq[0] * dq[1] + dq[1] ** 2) * s2,
                      m2 * a1 * a2 * dq[0] ** 2 * s2])
        G = np.array([(m1 + m2) * g * a1 * math.cos(q[0]) + m2 * g * a2 * math.cos(q[0] + q[1]),
                      m2 * g * a2 * math.cos(q[0] + q[1])])
        np.testing.assert_allclose(plant.mass_matrix(q), M, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(plant.bias(q, dq), V + G, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("name", ["paper", "slotine_li", "pelican", "lewis"])
def test_two_link_arms_pass_the_plant_checks(name):
    check_plant(arm(name).make_plant())


# --- an independent rigid-body model of the vertical arm ---------------------------------
GRAVITY = (3.0, -9.0)  # in the plane, neither along x nor y: every coefficient acts


def _vertical_arm(**kw) -> TwoLinkArm:
    links = (Link(1.7, 0.4, 0.15, 0.03, com_angle=0.2), Link(0.9, 0.3, 0.12, 0.01, com_angle=-0.5))
    return TwoLinkArm(TwoLinkArmParams.from_physical(
        *links, gravity=GRAVITY, viscous=(0.0, 0.0), coulomb=(0.0, 0.0), **kw)), links


def _pinocchio_model(links, payload: float = 0.0):
    pin = pytest.importorskip("pinocchio")
    model = pin.Model()
    parent, placement = 0, pin.SE3.Identity()
    for i, link in enumerate(links, start=1):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i}")
        com = link.com * np.array([math.cos(link.com_angle), math.sin(link.com_angle), 0.0])
        model.appendBodyToJoint(jid, pin.Inertia(link.mass, com, np.eye(3) * link.inertia),
                                pin.SE3.Identity())
        parent = jid
        placement = pin.SE3(np.eye(3), np.array([link.length, 0.0, 0.0]))
    if payload:
        tip = pin.Inertia(payload, np.array([links[1].length, 0.0, 0.0]), np.zeros((3, 3)))
        model.appendBodyToJoint(2, tip, pin.SE3.Identity())
    model.gravity = pin.Motion(np.array([*GRAVITY, 0.0]), np.zeros(3))
    return pin, model, model.createData()


@pytest.mark.parametrize("payload", [0.0, 0.8])
def test_vertical_arm_matches_pinocchio(payload):
    plant, links = _vertical_arm()
    plant = plant.changed(payload=payload)
    pin, model, data = _pinocchio_model(links, payload)
    assert plant.params.p4 != 0.0 and plant.params.has_gravity
    for q, dq, _, tau in _states(40, SEED + 3):
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(plant.mass_matrix(q), M, rtol=0, atol=1e-10)
        np.testing.assert_allclose(plant.bias(q, dq), pin.rnea(model, data, q, dq, 0 * dq),
                                   rtol=0, atol=1e-10)
        np.testing.assert_allclose(plant.gravity(q), pin.computeGeneralizedGravity(model, data, q),
                                   rtol=0, atol=1e-10)
        np.testing.assert_allclose(plant.forward_dynamics(q, dq, tau),
                                   pin.aba(model, data, q, dq, tau), rtol=0, atol=1e-10)


def test_payload_adds_its_weight_at_the_tip():
    plant = pelican_arm()
    m = 1.5
    heavy = plant.changed(payload=m)
    l1, l2, g = 0.26, 0.26, 9.81
    for q, _, _, _ in _states(20, SEED + 4):
        dg = heavy.gravity(q) - plant.gravity(q)
        tip = [m * g * (l1 * math.sin(q[0]) + l2 * math.sin(q[0] + q[1])),
               m * g * l2 * math.sin(q[0] + q[1])]
        np.testing.assert_allclose(dg, tip, rtol=1e-12, atol=1e-13)


def test_nominal_copy_scales_gravity_and_p4():
    plant, _ = _vertical_arm()
    nominal = plant.nominal_copy(1.3)
    assert nominal.params.p4 == pytest.approx(1.3 * plant.params.p4, rel=1e-15)
    for q, dq, _, _ in _states(10, SEED + 5):
        np.testing.assert_allclose(nominal.gravity(q), 1.3 * plant.gravity(q), rtol=1e-13)
        np.testing.assert_allclose(nominal.mass_matrix(q), 1.3 * plant.mass_matrix(q),
                                   rtol=1e-13)
        np.testing.assert_allclose(nominal.bias(q, dq), 1.3 * plant.bias(q, dq), rtol=1e-12,
                                   atol=1e-13)


def test_gravity_params_round_trip_through_dict():
    plant, _ = _vertical_arm(tau_max=(40.0, 10.0))
    p = plant.changed(payload=0.3).params
    assert TwoLinkArmParams.from_dict(p.to_dict()) == p


# --- energy -------------------------------------------------------------------------------
def _energy_run(plant: TwoLinkArm, h: float, T: float):
    """Largest |E(t) - E(0)| (J) over T s of free motion, and the swing of the kinetic
    energy (J): on a horizontal arm the kinetic energy alone is conserved, so a swing
    shows potential energy being exchanged."""
    x = np.array([0.3, -0.7, 2.0, -3.0])
    E0 = plant.energy(x[:2], x[2:])
    worst, kinetic = 0.0, []
    for _ in range(int(round(T / h))):
        arm_rk4_step(plant.p, x, np.zeros(2), h)
        E = plant.energy(x[:2], x[2:])
        worst = max(worst, abs(E - E0))
        kinetic.append(E - plant.energy(x[:2], np.zeros(2)))
    return worst, float(np.ptp(kinetic)), kinetic[0]


@pytest.mark.parametrize("make", [pelican_arm, lewis_arm, lambda: _vertical_arm()[0]],
                         ids=["pelican", "lewis", "vertical"])
def test_vertical_arm_conserves_energy(make):
    plant = make()
    assert plant.params.has_gravity
    drift, kinetic_swing, kinetic0 = _energy_run(plant, 5e-4, 5.0)
    assert kinetic_swing > 0.2 * kinetic0, (kinetic_swing, kinetic0)
    assert drift < 1e-8 * (kinetic0 + kinetic_swing), (drift, kinetic0, kinetic_swing)


def test_vertical_arm_energy_drift_is_fourth_order():
    plant = lewis_arm()
    drift = [_energy_run(plant, h, 2.0)[0] for h in (4e-3, 2e-3, 1e-3)]
    orders = [math.log2(drift[i] / drift[i + 1]) for i in range(2)]
    assert all(3.6 <= p <= 4.4 for p in orders), (drift, orders)


# --- regressor ----------------------------------------------------------------------------
def _regressor_arms():
    vertical, _ = _vertical_arm()
    rough = vertical.with_params(viscous=(0.7, 0.2), coulomb=(1.1, 0.4))
    return [TwoLinkArm.paper(), slotine_li_arm(), pelican_arm(), lewis_arm(), rough,
            rough.with_params(friction_model="smooth", smooth_velocity=0.3)]


@pytest.mark.parametrize("plant", _regressor_arms(), ids=["paper", "slotine_li", "pelican",
                                                          "lewis", "vertical", "smooth"])
def test_regressor_times_theta_is_the_dynamics(plant):
    names = plant.regressor_parameter_names()
    theta = plant.regressor_parameters()
    assert len(names) == len(theta)
    assert ("p4" in names) == (plant.params.p4 != 0.0)
    assert ("g1c" in names) == plant.params.has_gravity
    for q, dq, v, a in _states(30, SEED + 6):
        want = (plant.mass_matrix(q) @ a + plant.coriolis(q, dq) @ v + plant.gravity(q)
                + plant.friction(dq))
        Y = plant.regressor(q, dq, v, a)
        assert Y.shape == (2, len(names))
        np.testing.assert_allclose(Y @ theta, want, rtol=1e-12, atol=1e-11)
        np.testing.assert_allclose(Y @ theta, plant.regressor(q, dq, v, a) @ theta, rtol=0)
        np.testing.assert_allclose(plant.regressor(q, dq, dq, a) @ theta,
                                   plant.inverse_dynamics(q, dq, a), rtol=1e-12, atol=1e-11)


def test_paper_arm_keeps_its_seven_regressor_parameters():
    assert TwoLinkArm.paper().regressor_parameter_names() == (
        "p1", "p2", "p3", "fv1", "fv2", "fc1", "fc2")


# --- the compiled loop carries gravity --------------------------------------------------
def test_compiled_and_python_engines_agree_on_a_vertical_arm():
    """Computed torque on the Pelican: the compiled loop (plant and nominal model from
    the flat parameter vector) equals the Python loop, and its gravity term matters:
    a nominal model without gravity tracks far worse."""
    from nsmc.controllers.computed_torque import ComputedTorque
    from nsmc.sim import SimOptions, simulate

    p = arm("pelican")
    plant, ref = p.make_plant(), p.make_reference()
    no_gravity = plant.with_params(gravity=(0.0, 0.0))
    runs = {}
    for key, nominal, engine in (("compiled", plant, "compiled"), ("python", plant, "python"),
                                 ("no_gravity", no_gravity, "compiled")):
        c = ComputedTorque(nominal=nominal.nominal_copy(1.0), Kp=400.0, Kd=40.0)
        runs[key] = simulate(plant, c, ref, 2.0, options=SimOptions(Ts=p.Ts),
                             initial_error=[0.05, -0.05], engine=engine)
        assert runs[key].success
    assert runs["compiled"].params["engine"] == "compiled"
    np.testing.assert_allclose(runs["compiled"].q, runs["python"].q, rtol=0, atol=1e-9)
    half = len(runs["compiled"].t) // 2
    err = {k: np.abs(r.q - r.q_d)[half:].max() for k, r in runs.items()}
    assert err["compiled"] < 1e-3 and err["no_gravity"] > 10 * err["compiled"], err


# --- configs --------------------------------------------------------------------------------
def _scenario(plant: dict):
    from nsmc.scenario.config import scenario_from_dict

    return scenario_from_dict({"plant": plant, "controller": {"kind": "pd"},
                               "reference": {"kind": "sinusoid", "amplitude": [0.3, 0.4],
                                             "frequency": [0.5, 0.5]}})


def test_config_arm_kind_builds_the_preset():
    s = _scenario({"kind": "arm", "name": "pelican"})
    q = np.array([0.4, -0.3])
    np.testing.assert_allclose(s.plant.gravity(q), pelican_arm().gravity(q), rtol=0)
    heavy = _scenario({"kind": "arm", "name": "pelican", "payload": 0.5}).plant
    assert heavy.params.payload == 0.5
    np.testing.assert_allclose(heavy.gravity(q), pelican_arm().changed(payload=0.5).gravity(q),
                               rtol=0)


@pytest.mark.parametrize("plant, field", [
    ({"kind": "arm"}, "plant.name"),
    ({"kind": "arm", "name": "puma"}, "plant.name"),
    ({"kind": "arm", "name": 3}, "plant.name"),
    ({"kind": "arm", "name": "lewis", "payload": -1.0}, "plant.payload"),
    ({"kind": "arm", "name": "lewis", "gravity": [0, 9.8]}, "plant.gravity"),
    ({"kind": "two_link", "gravity": [0.0, -9.8, 0.0]}, "plant.gravity"),
    ({"kind": "two_link", "p4": "big"}, "plant.p4"),
    ({"kind": "two_link", "p4": 0.8}, "plant.p1..p4"),
    ({"kind": "two_link", "mass_moment2": [float("nan"), 0.0]}, "plant.mass_moment2"),
])
def test_config_refusals(plant, field):
    with pytest.raises(ConfigError) as exc:
        _scenario(plant)
    assert exc.value.field == field


def test_config_two_link_takes_gravity_fields():
    s = _scenario({"kind": "two_link", "gravity": [0.0, -9.8], "mass_moment1": [3.1, 0.0],
                   "mass_moment2": [2.3, 0.0], "p1": 5.4, "p2": 2.3, "p3": 2.3})
    q = np.array([0.2, 0.5])
    np.testing.assert_allclose(s.plant.gravity(q), lewis_arm().gravity(q), rtol=1e-14)
