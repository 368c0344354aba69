"""Pinocchio and MuJoCo plants against the analytic arm, each other and physics.

Three independent codes (closed-form two-link model, Pinocchio's RNEA/CRBA/ABA, MuJoCo)
built for the same parameters must give the same dynamics; the URDF arms (UR5, Panda)
must agree between Pinocchio's and MuJoCo's URDF parsers; and the usual physical
identities must hold.
"""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from nsmc.controllers import NSMC, ComputedTorque
from nsmc.errors import ConfigError
from nsmc.plants import Link, TwoLinkArm, TwoLinkArmParams
from nsmc.sim import SimOptions, simulate
from nsmc.trajectories import Sinusoid, paper_reference

pin = pytest.importorskip("pinocchio")
mujoco = pytest.importorskip("mujoco")

from nsmc.plants import robots  # noqa: E402
from nsmc.plants.mujoco_plant import MujocoPlant, two_link_arm_xml  # noqa: E402
from nsmc.plants.pinocchio_plant import PinocchioPlant  # noqa: E402

TOL_PIN = 1e-10  # Pinocchio vs closed form
TOL_MJ = 1e-6  # MuJoCo vs closed form / Pinocchio

# friction off except viscous (matched exactly by all three codes); a second arm with a
# payload and a smooth Coulomb term, which Pinocchio reproduces exactly too
ARMS = {
    "paper_viscous": TwoLinkArmParams(coulomb=(0.0, 0.0)),
    "payload_smooth": TwoLinkArmParams(friction_model="smooth", smooth_velocity=0.05,
                                       coulomb=(3.0, 1.0)).with_payload(2.0),
    "physical": TwoLinkArmParams.from_physical(
        Link(mass=8.0, length=0.5, com=0.2, inertia=0.3),
        Link(mass=3.0, length=0.4, com=0.15, inertia=0.05), viscous=(1.0, 0.4),
        coulomb=(0.0, 0.0)),
}


def _states(m, n, seed, q_scale=np.pi, dq_scale=3.0, tau_scale=50.0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (rng.uniform(-q_scale, q_scale, m), rng.uniform(-dq_scale, dq_scale, m),
               rng.uniform(-tau_scale, tau_scale, m))


def _close(a, b, tol, what):
    np.testing.assert_allclose(a, b, rtol=tol, atol=tol, err_msg=what)


# --- the paper's arm in three codes --------------------------------------------------
def test_physical_realisation_reproduces_p1_p2_p3():
    for name, pr in ARMS.items():
        l1, l2 = robots.two_link_links(pr)
        assert min(l1.mass, l2.mass, l1.inertia, l2.inertia) > 0, name
        back = TwoLinkArmParams.from_physical(l1, l2)
        _close([back.p1, back.p2, back.p3], [pr.p1, pr.p2, pr.p3], 1e-14, name)
    # an arm whose mid-link centre of mass would give a negative inertia still maps
    pr = TwoLinkArmParams(p1=1.0, p2=0.02, p3=0.1, l1=0.3, l2=0.6)
    l1, l2 = robots.two_link_links(pr)
    assert l2.com != 0.3 and min(l1.inertia, l2.inertia) > 0
    back = TwoLinkArmParams.from_physical(l1, l2)
    _close([back.p1, back.p2, back.p3], [pr.p1, pr.p2, pr.p3], 1e-14, "fallback com")


@pytest.mark.parametrize("name", list(ARMS))
def test_pinocchio_two_link_equals_closed_form(name):
    pr = ARMS[name]
    arm, plant = TwoLinkArm(pr), robots.two_link_pinocchio_plant(pr)
    assert plant.n_joints == 2 and np.array_equal(plant.tau_max, arm.tau_max)
    for q, dq, tau in _states(2, 40, seed=1):
        _close(plant.mass_matrix(q), arm.mass_matrix(q), TOL_PIN, "M(q)")
        _close(plant.coriolis(q, dq), arm.coriolis(q, dq), TOL_PIN, "C(q, q')")
        _close(plant.coriolis_force(q, dq), arm.coriolis(q, dq) @ dq, TOL_PIN, "C q'")
        _close(plant.bias(q, dq), arm.bias(q, dq), TOL_PIN, "C q' + f")
        _close(plant.gravity(q), np.zeros(2), TOL_PIN, "g(q)")
        _close(plant.forward_dynamics(q, dq, tau), arm.forward_dynamics(q, dq, tau),
               TOL_PIN, "forward dynamics")
        ddq = arm.forward_dynamics(q, dq, tau)
        _close(plant.inverse_dynamics(q, dq, ddq), arm.inverse_dynamics(q, dq, ddq),
               TOL_PIN, "inverse dynamics")
        _close(plant.energy(q, dq), arm.energy(q, dq), TOL_PIN, "energy")


@pytest.mark.parametrize("name", ["paper_viscous", "physical"])
def test_mujoco_two_link_equals_closed_form(name):
    pr = ARMS[name]
    arm, plant = TwoLinkArm(pr), MujocoPlant.two_link_arm(pr)
    assert plant.n_joints == 2 and np.array_equal(plant.tau_max, arm.tau_max)
    np.testing.assert_array_equal(plant.model.dof_damping, pr.viscous)
    for q, dq, tau in _states(2, 40, seed=2):
        _close(plant.mass_matrix(q), arm.mass_matrix(q), TOL_MJ, "M(q)")
        _close(plant.coriolis_force(q, dq), arm.coriolis(q, dq) @ dq, TOL_MJ, "C q'")
        _close(plant.bias(q, dq), arm.bias(q, dq), TOL_MJ, "C q' + f")
        _close(plant.forward_dynamics(q, dq, tau), arm.forward_dynamics(q, dq, tau),
               TOL_MJ, "forward dynamics")
        _close(plant.energy(q, dq), arm.energy(q, dq), TOL_MJ, "energy")


def test_mujoco_file_alone_is_the_default_arm():
    """The packaged MJCF, loaded as it is, already holds the paper arm's p1..p3."""
    pr = TwoLinkArmParams.paper()
    arm = TwoLinkArm(pr)
    plant = MujocoPlant.from_xml(two_link_arm_xml())
    np.testing.assert_array_equal(plant.model.dof_damping, pr.viscous)
    np.testing.assert_array_equal(plant.model.dof_frictionloss, pr.coulomb)
    for q, _, _ in _states(2, 10, seed=3):
        _close(plant.mass_matrix(q), arm.mass_matrix(q), 1e-12, "M(q) from the file")


def test_mujoco_rk4_step_equals_closed_form_rk4():
    """MuJoCo's RK4 and the arm's RK4 are the same scheme: trajectories agree."""
    pr = ARMS["paper_viscous"]
    arm, plant = TwoLinkArm(pr), MujocoPlant.two_link_arm(pr)
    q_a = q_m = np.array([0.3, -0.4])
    dq_a = dq_m = np.array([1.5, -2.0])
    tau = np.array([20.0, -5.0])
    h = 5e-4
    for _ in range(1000):  # 0.5 s
        q_a, dq_a = arm.advance(q_a, dq_a, tau, h)
        q_m, dq_m = plant.advance(q_m, dq_m, tau, h)
    assert plant.model.opt.timestep == h
    _close(q_m, q_a, 1e-9, "q after 0.5 s")
    _close(dq_m, dq_a, 1e-9, "q' after 0.5 s")


def test_mujoco_frictionloss_is_coulomb_level_while_sliding():
    """With the drive along the motion, MuJoCo's dry friction sits at -F_c sgn(q')."""
    pr = TwoLinkArmParams.paper()
    plant = MujocoPlant.two_link_arm(pr)
    rng = np.random.default_rng(4)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 2)
        dq = rng.uniform(1.0, 3.0, 2) * rng.choice([-1.0, 1.0], 2)
        plant.forward_dynamics(q, dq, np.zeros(2))
        _close(plant.data.qfrc_constraint, -np.array(pr.coulomb) * np.sign(dq), 1e-9,
               "frictionloss force")
    # at rest, below the friction level, the joints are held: the accelerations are a
    # small fraction of the frictionless ones (MuJoCo's soft constraint lets them creep)
    tau = 0.5 * np.array(pr.coulomb)
    q0 = np.array([0.0, 0.7])
    ddq = plant.forward_dynamics(q0, np.zeros(2), tau)
    free = TwoLinkArm(pr).mass_matrix(q0)
    ddq_free = np.linalg.solve(free, tau)
    assert np.max(np.abs(ddq)) < 0.05 * np.max(np.abs(ddq_free)), (ddq, ddq_free)


def test_closed_loop_same_on_all_three_plants():
    """NSMC on the analytic arm (its compiled loop), Pinocchio (the compiled rigid-body
    loop) and MuJoCo (the Python loop)."""
    pr = ARMS["paper_viscous"]
    ref = paper_reference()
    opts = SimOptions(Ts=0.002, substeps=4)
    runs = {}
    for name, plant in (("arm", TwoLinkArm(pr)),
                        ("pinocchio", robots.two_link_pinocchio_plant(pr)),
                        ("mujoco", MujocoPlant.two_link_arm(pr))):
        runs[name] = simulate(plant, NSMC.paper(nn2_increments="rate"), ref, 1.0,
                              options=opts, initial_error=[0.1, 0.1], seed=3)
        assert runs[name].success, runs[name].message
    assert runs["arm"].params["engine"] == "compiled"
    assert runs["pinocchio"].params["engine"] == "compiled"
    assert runs["mujoco"].params["engine"] == "python"
    scale = np.max(np.abs(runs["arm"].u))
    for name in ("pinocchio", "mujoco"):
        np.testing.assert_allclose(runs[name].q, runs["arm"].q, rtol=0, atol=1e-8,
                                   err_msg=name)
        np.testing.assert_allclose(runs[name].u, runs["arm"].u, rtol=0, atol=1e-6 * scale,
                                   err_msg=name)
    json.dumps(runs["mujoco"].params, allow_nan=False)


def test_pinocchio_nominal_model_in_computed_torque():
    """A PinocchioPlant serves as a controller's nominal model (mass_matrix, bias)."""
    plant = robots.ur5_plant()
    ctrl = ComputedTorque(nominal=robots.ur5_plant(), n_joints=6, Kp=100.0, Kd=20.0)
    ref = Sinusoid(amplitude=(0.3,) * 6, frequency=(0.5,) * 6,
                   offset=(0.0, -1.2, 1.0, 0.0, 0.5, 0.0))
    r = simulate(plant, ctrl, ref, 0.5, options=SimOptions(saturate=False),
                 initial_error=[0.05] * 6)
    assert r.success, r.message
    # exact model: the error obeys e'' + Kd e' + Kp e = 0 (ZOH aside) and decays
    assert np.max(np.abs(r.e[-50:])) < 0.2 * 0.05


# --- physical identities -------------------------------------------------------------
def test_energy_conserved_pinocchio_two_link():
    """No friction, no torque, no gravity: energy constant over 2 s to RK4's accuracy."""
    pr = TwoLinkArmParams(viscous=(0.0, 0.0), coulomb=(0.0, 0.0))
    plant = robots.two_link_pinocchio_plant(pr)
    drift = {}
    for h in (2e-3, 1e-3):
        q, dq = np.array([0.3, -0.5]), np.array([2.0, -3.0])
        E0 = plant.energy(q, dq)
        worst = 0.0
        for _ in range(int(round(2.0 / h))):
            q, dq = plant.advance(q, dq, np.zeros(2), h)
            worst = max(worst, abs(plant.energy(q, dq) - E0) / E0)
        drift[h] = worst
    assert drift[1e-3] < 1e-11, drift  # measured 1.0e-13
    assert drift[2e-3] / drift[1e-3] > 8.0, drift  # fourth order: ~16


def test_energy_conserved_ur5_with_gravity_fourth_order():
    """Kinetic + potential energy of the UR5 (gravity on, friction off) over 1 s."""
    plant = robots.ur5_plant()
    assert not np.any(plant.friction_viscous) and not np.any(plant.friction_coulomb)
    drift = {}
    for h in (2e-3, 1e-3):
        q, dq = np.linspace(0.3, -0.5, 6), np.linspace(2.0, -3.0, 6)
        E0 = plant.energy(q, dq)
        worst = 0.0
        for _ in range(int(round(1.0 / h))):
            q, dq = plant.advance(q, dq, np.zeros(6), h)
            worst = max(worst, abs(plant.energy(q, dq) - E0) / abs(E0))
        drift[h] = worst
    assert drift[1e-3] < 1e-7, drift
    assert 10.0 < drift[2e-3] / drift[1e-3] < 24.0, drift  # RK4: 2^4 = 16


@pytest.mark.parametrize("loader", [robots.ur5_plant, robots.panda_plant])
def test_mass_matrix_spd_and_skew_symmetry(loader):
    plant = loader()
    m = plant.n_joints
    eps = 1e-6
    for q, dq, _ in _states(m, 10, seed=5, q_scale=2.0):
        M = plant.mass_matrix(q)
        assert np.array_equal(M, M.T)
        assert np.min(np.linalg.eigvalsh(M)) > 0
        dM = (plant.mass_matrix(q + eps * dq) - plant.mass_matrix(q - eps * dq)) / (2 * eps)
        N = dM - 2.0 * plant.coriolis(q, dq)
        assert np.max(np.abs(N + N.T)) < 1e-7 * max(1.0, np.max(np.abs(dM)))


@pytest.mark.parametrize("loader", [robots.ur5_plant, robots.panda_plant])
def test_aba_inverts_rnea_with_friction(loader):
    plant = loader(friction_viscous=0.8, friction_coulomb=1.5, coulomb_smooth_velocity=0.02)
    m = plant.n_joints
    for q, dq, tau in _states(m, 10, seed=6, q_scale=2.0, tau_scale=10.0):
        ddq = plant.forward_dynamics(q, dq, tau)
        _close(plant.inverse_dynamics(q, dq, ddq), tau, 1e-9, "rnea(aba(tau)) = tau")
        _close(plant.mass_matrix(q) @ ddq + plant.bias(q, dq), tau, 1e-9, "M q'' + h = tau")
        _close(plant.bias(q, dq), plant.coriolis_force(q, dq) + plant.gravity(q)
               + plant.friction(dq), 1e-9, "bias = C q' + g + f")


def test_pinocchio_friction_forms():
    plant = robots.two_link_pinocchio_plant(TwoLinkArmParams.paper())
    assert plant.friction_model == "sign"
    dq = np.array([0.2, -1e-9])
    _close(plant.friction(dq), np.array([5.3, 1.1]) * dq + np.array([2.5, -0.5]), 1e-15,
           "exact sign")
    assert np.array_equal(plant.friction(np.zeros(2)), np.zeros(2))
    smooth = robots.two_link_pinocchio_plant(TwoLinkArmParams.paper(),
                                             coulomb_smooth_velocity=0.1)
    assert smooth.friction_model == "smooth"
    _close(smooth.friction(dq), np.array([5.3, 1.1]) * dq
           + np.array([2.5, 0.5]) * np.tanh(dq / 0.1), 1e-15, "tanh")


# --- URDF arms: Pinocchio against MuJoCo ----------------------------------------------
def _urdf_joint_values(path, names, tag, attr):
    root = ET.parse(path).getroot()
    out = {}
    for j in root.iter("joint"):
        e = j.find(tag)
        if j.get("name") in names and e is not None:
            out[j.get("name")] = float(e.get(attr, 0.0))
    return np.array([out[n] for n in names])


@pytest.mark.parametrize("name, m, joints", [("ur5", 6, robots.UR5_JOINTS),
                                             ("panda", 7, robots.PANDA_ARM_JOINTS)])
def test_ready_arms_load_with_urdf_limits_and_finite_dynamics(name, m, joints):
    urdf = robots.ur5_urdf() if name == "ur5" else robots.panda_urdf()
    for plant in (getattr(robots, f"{name}_plant")(),
                  getattr(robots, f"{name}_mujoco_plant")()):
        assert plant.n_joints == m
        assert tuple(plant.joint_names) == joints
        np.testing.assert_array_equal(plant.tau_max,
                                      _urdf_joint_values(urdf, joints, "limit", "effort"))
        damping = _urdf_joint_values(urdf, joints, "dynamics", "damping")
        viscous = (plant.friction_viscous if isinstance(plant, PinocchioPlant)
                   else plant.model.dof_damping)
        np.testing.assert_array_equal(viscous, damping)
        for q, dq, tau in _states(m, 5, seed=7, q_scale=2.0, tau_scale=10.0):
            for v in (plant.forward_dynamics(q, dq, tau), plant.bias(q, dq),
                      plant.mass_matrix(q)):
                assert np.all(np.isfinite(v))
            assert np.linalg.norm(plant.gravity(q)) > 1.0  # gravity is on
        d = plant.describe()
        assert json.loads(json.dumps(d, allow_nan=False))["n_joints"] == m


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_urdf_arm_pinocchio_equals_mujoco(name):
    a = getattr(robots, f"{name}_plant")()
    b = getattr(robots, f"{name}_mujoco_plant")()
    m = a.n_joints
    for q, dq, tau in _states(m, 20, seed=8, q_scale=2.0, tau_scale=10.0):
        _close(b.mass_matrix(q), a.mass_matrix(q), TOL_MJ, "M(q)")
        _close(b.gravity(q), a.gravity(q), TOL_MJ, "g(q)")
        _close(b.coriolis_force(q, dq), a.coriolis_force(q, dq), TOL_MJ, "C q'")
        _close(b.bias(q, dq), a.bias(q, dq), TOL_MJ, "bias")
        _close(b.forward_dynamics(q, dq, tau), a.forward_dynamics(q, dq, tau), TOL_MJ,
               "forward dynamics")


def test_panda_reduction_locks_fingers():
    full = PinocchioPlant.from_urdf(robots.panda_urdf())
    assert full.n_joints == 9  # 7 arm + 2 finger joints
    arm = robots.panda_plant()
    # the fingers' mass rides on the hand: total mass unchanged
    assert arm.describe()["total_mass"] == pytest.approx(full.describe()["total_mass"],
                                                         rel=1e-12)
    # with the finger joints at their locked value 0, the arm block of the full model's
    # inertia matrix is the reduced model's
    for q, _, _ in _states(7, 5, seed=9, q_scale=2.0):
        _close(arm.mass_matrix(q), full.mass_matrix(np.r_[q, 0.0, 0.0])[:7, :7], 1e-12,
               "M arm block")
        _close(arm.gravity(q), full.gravity(np.r_[q, 0.0, 0.0])[:7], 1e-12, "g arm block")


def test_mujoco_from_urdf_with_collision_meshes():
    plant = robots.ur5_mujoco_plant(meshes="collision")
    meshes = ET.parse(robots.ur5_urdf()).getroot().findall("link/collision/geometry/mesh")
    assert len(meshes) > 0
    assert plant.model.nmesh == len(meshes) and not plant.describe()["contacts"]
    bare = robots.ur5_mujoco_plant()
    assert bare.model.nmesh == 0 and bare.model.ngeom == 0
    q = np.linspace(-1, 1, 6)
    _close(plant.mass_matrix(q), bare.mass_matrix(q), 1e-12, "meshes do not change M")
    with pytest.raises(ConfigError, match="package_dirs"):
        MujocoPlant.from_urdf(robots.ur5_urdf(), [], meshes="collision")


def test_mujoco_divergence_is_not_reset_silently(tmp_path, monkeypatch):
    """A non-finite state propagates (MuJoCo's auto-reset to qpos0 is off)."""
    monkeypatch.chdir(tmp_path)  # where MuJoCo would write MUJOCO_LOG.TXT
    plant = MujocoPlant.two_link_arm()
    q, dq = plant.advance(np.zeros(2), np.array([np.nan, 0.0]), np.zeros(2), 1e-3)
    assert not np.all(np.isfinite(np.r_[q, dq]))
    # a torque so large that the step itself diverges inside MuJoCo: its warning arrives
    # as a Python warning and no MUJOCO_LOG.TXT is written into the working directory
    with pytest.warns(RuntimeWarning, match="MuJoCo"):
        q, dq = plant.advance(np.zeros(2), np.zeros(2), np.array([1e150, 0.0]), 1e-3)
    # not reset to qpos0 = 0: non-finite (MuJoCo 4.0) or far beyond any physical state
    # (4.1 returns ~1e288 for this step)
    x = np.r_[q, dq]
    assert not np.all(np.isfinite(x)) or np.max(np.abs(x)) > 1e100, x
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    r = simulate(plant, NSMC.paper(), paper_reference(), 0.2, initial_error=[0.1, 0.1],
                 options=SimOptions(saturate=False, disturbance=lambda t: np.array(
                     [1e200 if t > 0.1 else 0.0, 0.0])))
    assert not r.success and "diverged" in r.message


# --- options and errors --------------------------------------------------------------
def test_gravity_off_and_overrides():
    plant = robots.panda_plant(gravity=False, tau_max=50.0, friction_viscous=[1.0] * 7)
    assert np.array_equal(plant.gravity(np.ones(7)), np.zeros(7))
    assert np.array_equal(plant.tau_max, np.full(7, 50.0))
    assert np.array_equal(plant.friction_viscous, np.ones(7))
    mj = robots.panda_mujoco_plant(gravity=False)
    assert np.array_equal(mj.gravity(np.ones(7)), np.zeros(7))
    # the plant copies the model: the caller's model keeps its gravity
    model = pin.buildModelFromUrdf(str(robots.ur5_urdf()))
    PinocchioPlant(model, gravity=False)
    assert model.gravity.linear[2] == pytest.approx(-9.81)


def test_no_effort_limit_gives_infinite_tau_max():
    model = robots.two_link_pinocchio_model()
    assert np.array_equal(PinocchioPlant(model).tau_max, TwoLinkArmParams.paper().tau_max)
    model.effortLimit = np.array([np.finfo(float).max, 0.0])
    plant = PinocchioPlant(model)
    assert np.all(np.isinf(plant.tau_max))
    assert plant.describe()["tau_max"] == [None, None]


def test_bad_configurations_raise_config_error():
    model = robots.two_link_pinocchio_model()
    with pytest.raises(ConfigError, match="friction_viscous"):
        PinocchioPlant(model, friction_viscous=[1.0, -1.0])
    with pytest.raises(ConfigError, match="friction_coulomb"):
        PinocchioPlant(model, friction_coulomb=[1.0, 2.0, 3.0])
    with pytest.raises(ConfigError, match="coulomb_smooth_velocity"):
        PinocchioPlant(model, coulomb_smooth_velocity=0.0)
    with pytest.raises(ConfigError, match="tau_max"):
        PinocchioPlant(model, tau_max=0.0)
    with pytest.raises(ConfigError, match="joint_names"):
        PinocchioPlant(model, joint_names=["elbow"])
    with pytest.raises(ConfigError, match="pinocchio.Model"):
        PinocchioPlant("arm.urdf")
    with pytest.raises(ConfigError, match="urdf"):
        PinocchioPlant.from_urdf("/nonexistent/arm.urdf")
    # a free-flyer base is refused by name (a continuous joint is accepted:
    # tests/test_continuous_joint.py)
    ff = pin.buildModelFromUrdf(str(robots.ur5_urdf()), pin.JointModelFreeFlyer())
    with pytest.raises(ConfigError, match="free-flyer"):
        PinocchioPlant(ff)
    ball = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint type="ball"/><geom size="0.1"/></body>'
        '</worldbody></mujoco>')
    with pytest.raises(ConfigError, match="hinge or slide"):
        MujocoPlant(ball)
    with pytest.raises(ConfigError, match="integrator"):
        MujocoPlant.two_link_arm(integrator="leapfrog")
    with pytest.raises(ConfigError, match="meshes"):
        MujocoPlant.from_urdf(robots.ur5_urdf(), meshes="visual")
    with pytest.raises(ConfigError, match="locked_joints"):
        MujocoPlant.from_urdf(robots.panda_urdf(), locked_joints=["gripper"])
    with pytest.raises(ConfigError, match="mjcf"):
        MujocoPlant.from_xml("/nonexistent/arm.xml")


def test_describe_is_strict_json():
    for plant in (robots.two_link_pinocchio_plant(), MujocoPlant.two_link_arm(),
                  robots.panda_plant()):
        d = json.loads(json.dumps(plant.describe(), allow_nan=False))
        assert d["class"] == type(plant).__name__
        assert d["n_joints"] == plant.n_joints


def test_import_without_optional_backends():
    """``import nsmc.plants`` works without Pinocchio/MuJoCo; building one says why."""
    code = (
        "import sys\n"
        "sys.modules['pinocchio'] = None\n"
        "sys.modules['mujoco'] = None\n"
        "import nsmc.plants as p\n"
        "from nsmc.errors import ConfigError\n"
        "p.TwoLinkArm.paper()\n"
        "for build in (lambda: p.PinocchioPlant(None), lambda: p.MujocoPlant.two_link_arm()):\n"
        "    try:\n"
        "        build()\n"
        "    except ConfigError as e:\n"
        "        assert 'pip install' in str(e), e\n"
        "    else:\n"
        "        raise SystemExit('no error')\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
