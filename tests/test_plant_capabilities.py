"""The capability protocols of the plants, and the module boundaries of ``nsmc.plants``.

Contract checked here:

* What each plant declares: every shipped plant is a ``Plant`` with ``NamedJoints``;
  the analytic arm, Pinocchio and MuJoCo plants are ``DynamicsModel`` and
  ``VariantPlant`` (the arm and Pinocchio also ``InPlaceDynamics``); a user's
  ``PlantBase`` plant gets generic joint names and claims nothing more.
* ``TwoLinkArm.nominal_copy`` / ``changed`` build exactly (same parameters, same kernel
  vector, so bit-identical runs) the plants the scenario configs built by hand.
* The same change gives the same dynamics in three codes: MuJoCo's and Pinocchio's
  changed two-link arms against the analytic changed arm, a MuJoCo payload against a
  MuJoCo model compiled with the payload as a body of its own, and the changed UR5 in
  Pinocchio against MuJoCo.
* Joint names: generic by default, the paper's for ``TwoLinkArm.paper()``, kept by
  every variant, read from the Pinocchio and MuJoCo models.
* Bad values raise ConfigError naming the field.
* No module of ``nsmc`` imports a private name from a module of ``nsmc.plants``, and
  the modules of ``nsmc.plants`` import one another without a cycle (static, ``ast``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import nsmc
from nsmc.errors import ConfigError
from nsmc.plants import (
    DynamicsModel,
    InPlaceDynamics,
    NamedJoints,
    Plant,
    PlantBase,
    TwoLinkArm,
    TwoLinkArmParams,
    VariantPlant,
    plant_checks,
)
from nsmc.plants.base import joint_names_or_default

SRC = Path(nsmc.__file__).resolve().parent

# Relative tolerances, as fractions of max |M| (or |bias|). The changed two-link arms
# agree with the closed form to within a few ulp (measured max 8e-16 for MuJoCo,
# 4e-16 for Pinocchio over 200 configurations and payloads up to 10 kg); 1e-12 leaves
# room for other BLAS/CPU rounding while still catching any modelling error (a wrong
# payload point or a missed parallel-axis term is a relative error >= 1e-3).
TOL_EXACT = 1e-12
# Pinocchio vs MuJoCo for a URDF arm: the two parsers round the URDF inertias
# differently (the same tolerance as test_plants_external.py's URDF cross-check)
TOL_URDF = 1e-6


def _rel_err(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(1e-300, np.max(np.abs(b))))


def _configurations(m, n, seed):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-np.pi, np.pi, m), rng.uniform(-2.0, 2.0, m)) for _ in range(n)]


class _UserPlant(PlantBase):
    """A user's plant written against the Plant protocol only (a damped integrator)."""

    n_joints = 3

    def __init__(self):
        self.tau_max = np.full(3, 5.0)

    def forward_dynamics(self, q, dq, tau):
        return np.asarray(tau, float) - 0.5 * np.asarray(dq, float)


# --- what each plant declares ----------------------------------------------------------
def _factories():
    out = [("two_link", TwoLinkArm.paper, {"dyn", "inplace", "variant"}),
           ("user", _UserPlant, set())]
    try:
        import pinocchio  # noqa: F401

        from nsmc.plants import robots

        out += [("pinocchio_two_link", robots.two_link_pinocchio_plant,
                 {"dyn", "inplace", "variant"}),
                ("pinocchio_ur5", robots.ur5_plant, {"dyn", "inplace", "variant"})]
    except ImportError:
        pass
    try:
        import mujoco  # noqa: F401

        from nsmc.plants.mujoco_plant import MujocoPlant

        out += [("mujoco_two_link", MujocoPlant.two_link_arm, {"dyn", "variant"})]
    except ImportError:
        pass
    return out


FACTORIES = _factories()


@pytest.mark.parametrize("factory, caps", [(f, c) for _, f, c in FACTORIES],
                         ids=[i for i, _, _ in FACTORIES])
def test_plants_declare_their_capabilities(factory, caps):
    plant = factory()
    assert isinstance(plant, Plant) and isinstance(plant, NamedJoints)
    assert isinstance(plant, DynamicsModel) == ("dyn" in caps)
    assert isinstance(plant, InPlaceDynamics) == ("inplace" in caps)
    assert isinstance(plant, VariantPlant) == ("variant" in caps)
    # and check_plant runs exactly the checks of what is declared
    names = [n for n, _ in plant_checks(plant)]
    expected = ["protocol", "forward_dynamics", "advance", "joint_names"]
    expected += ["dynamics_model"] if "dyn" in caps else []
    expected += ["variants"] if "variant" in caps else []
    assert names == expected
    for _, check in plant_checks(plant):
        check(plant, 3)


def test_user_plant_gets_generic_joint_names():
    plant = _UserPlant()
    assert plant.joint_names == ("joint1", "joint2", "joint3")
    plant.joint_names = ["x", None, "z"]  # PlantBase validates and fills gaps
    assert plant.joint_names == ("x", "joint2", "z")
    with pytest.raises(ConfigError) as exc:
        plant.joint_names = ("a", "b")
    assert exc.value.field == "joint_names"


def test_an_object_with_a_model_only_is_a_dynamics_model_not_a_plant():
    class Model:
        n_joints = 1

        def mass_matrix(self, q):
            return np.eye(1)

        def bias(self, q, dq):
            return np.zeros(1)

    assert isinstance(Model(), DynamicsModel)
    assert not isinstance(Model(), Plant) and not isinstance(Model(), VariantPlant)
    assert [n for n, _ in plant_checks(Model())] == ["protocol"]


# --- joint names -----------------------------------------------------------------------
def test_joint_names_helper():
    assert joint_names_or_default(None, 2) == ("joint1", "joint2")
    assert joint_names_or_default(["a", ""], 2) == ("a", "joint2")
    # an unnamed joint beside one already called "joint2" gets a distinct name
    assert joint_names_or_default(["joint2", None], 2) == ("joint2", "joint2_1")
    for bad in (["a"], ["a", "a"], ["a", 3]):
        with pytest.raises(ConfigError) as exc:
            joint_names_or_default(bad, 2)
        assert exc.value.field == "joint_names"


def test_two_link_joint_names_kept_by_every_variant():
    assert TwoLinkArm().joint_names == ("joint1", "joint2")
    assert TwoLinkArm.paper().joint_names == ("base", "elbow")
    arm = TwoLinkArm(TwoLinkArmParams(), joint_names=("shoulder", "wrist"))
    variants = [arm.with_params(coulomb=(1.0, 0.2)), arm.with_payload(1.0), arm.scaled(1.2),
                arm.changed(payload=0.5, friction_scale=2.0), arm.nominal_copy(0.8)]
    assert all(v.joint_names == ("shoulder", "wrist") for v in variants)
    assert "joint_names=('shoulder', 'wrist')" in repr(arm)
    assert repr(TwoLinkArm()) == f"TwoLinkArm({TwoLinkArmParams()!r})"
    with pytest.raises(ConfigError) as exc:
        TwoLinkArm(joint_names=("only_one",))
    assert exc.value.field == "joint_names"


def test_backend_joint_names_come_from_the_models():
    pytest.importorskip("pinocchio")
    pytest.importorskip("mujoco")
    from nsmc.plants import robots

    assert robots.ur5_plant().joint_names == robots.UR5_JOINTS
    assert robots.ur5_mujoco_plant().joint_names == robots.UR5_JOINTS
    assert robots.panda_plant().joint_names == robots.PANDA_ARM_JOINTS
    assert robots.panda_mujoco_plant().joint_names == robots.PANDA_ARM_JOINTS
    assert robots.two_link_mujoco_plant().joint_names == ("joint1", "joint2")
    assert robots.ur5_mujoco_plant().describe()["joint_names"] == list(robots.UR5_JOINTS)


def test_unnamed_mujoco_joints_get_generic_names():
    mujoco = pytest.importorskip("mujoco")
    from nsmc.plants.mujoco_plant import MujocoPlant

    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint name="joint2" axis="0 0 1"/>'
        '<geom size="0.1" pos="0.2 0 0"/><body pos="0.4 0 0"><joint axis="0 0 1"/>'
        '<geom size="0.1" pos="0.2 0 0"/></body></body></worldbody></mujoco>')
    assert MujocoPlant(model).joint_names == ("joint2", "joint2_1")


# --- the analytic arm: variants equal what the configs built by hand --------------------
def _hand_built_changed(arm, payload, fscale):
    """The config reader's (nsmc/scenario/config.py) former construction of the changed
    analytic arm."""
    pr = arm.params
    new = TwoLinkArm(pr.with_payload(payload) if payload else pr)
    if fscale != 1.0:
        new = new.with_params(viscous=tuple(v * fscale for v in pr.viscous),
                              coulomb=tuple(v * fscale for v in pr.coulomb))
    return new


@pytest.mark.parametrize("payload, fscale", [(0.0, 1.0), (2.0, 1.0), (0.0, 3.0),
                                              (1.5, 0.5), (0.7, 0.0), (-0.5, 1.0)])
def test_two_link_changed_is_the_hand_built_plant_bit_for_bit(payload, fscale):
    arm = TwoLinkArm.paper().with_payload(1.0)  # so that -0.5 kg is a valid change
    new, old = arm.changed(payload=payload, friction_scale=fscale), \
        _hand_built_changed(arm, payload, fscale)
    assert new.params == old.params
    assert np.array_equal(new.p, old.p) and np.array_equal(new.tau_max, old.tau_max)
    assert new is not arm and arm.params.payload == 1.0  # the plant itself is unchanged


@pytest.mark.parametrize("scale", [1.0, 0.7, 1.3])
def test_two_link_nominal_copy_is_the_hand_built_model_bit_for_bit(scale):
    arm = TwoLinkArm.paper().with_params(friction_model="smooth")
    new, old = arm.nominal_copy(scale), TwoLinkArm(arm.params).scaled(scale)
    assert new is not arm and new.params == old.params and np.array_equal(new.p, old.p)
    assert not np.shares_memory(new.p, arm.p)
    q = np.array([0.3, -1.1])
    np.testing.assert_array_equal(new.mass_matrix(q), scale * arm.mass_matrix(q))


# --- MuJoCo and Pinocchio against the analytic arm ------------------------------------
@pytest.mark.parametrize("payload", [0.5, 2.0, 10.0])
@pytest.mark.parametrize("fscale", [1.0, 2.5, 0.0])
def test_changed_two_link_arm_same_in_three_codes(payload, fscale):
    pytest.importorskip("pinocchio")
    pytest.importorskip("mujoco")
    from nsmc.plants import robots

    def three(pr):
        return [make(pr).changed(payload=payload, friction_scale=fscale) for make in
                (TwoLinkArm, robots.two_link_mujoco_plant, robots.two_link_pinocchio_plant)]

    # M and bias (kinetic friction) with the paper's friction; forward dynamics with
    # viscous friction only, since MuJoCo's dry friction is a constraint whose force
    # leaves its bound F_c under hard braking (mujoco_plant's module docstring)
    arm, mj, pn = three(TwoLinkArmParams.paper())
    arm_v, mj_v, pn_v = three(TwoLinkArmParams(coulomb=(0.0, 0.0)))
    assert mj.describe()["params"]["payload"] == pytest.approx(payload)
    tau = np.array([3.0, -1.0])
    for q, dq in _configurations(2, 50, seed=11):
        M = arm.mass_matrix(q)
        assert _rel_err(mj.mass_matrix(q), M) < TOL_EXACT
        assert _rel_err(pn.mass_matrix(q), M) < TOL_EXACT
        h = arm.bias(q, dq)
        assert _rel_err(mj.bias(q, dq), h) < TOL_EXACT
        assert _rel_err(pn.bias(q, dq), h) < TOL_EXACT
        # M^-1 (tau - bias): a solve, so relative to the condition of M (< 30 here)
        ddq = arm_v.forward_dynamics(q, dq, tau)
        assert _rel_err(mj_v.forward_dynamics(q, dq, tau), ddq) < 1e-10
        assert _rel_err(pn_v.forward_dynamics(q, dq, tau), ddq) < 1e-10


def test_mujoco_payload_equals_a_compiled_payload_body():
    """Editing the compiled model equals compiling the payload as a body of its own, also
    in the dry-friction constraint (stiction band), whose softness depends on the
    inertias at qpos0 (MuJoCo's invweight0, recomputed after the edit)."""
    mujoco = pytest.importorskip("mujoco")
    from nsmc.plants.mujoco_plant import MujocoPlant, two_link_arm_xml
    from nsmc.plants.two_link_geometry import two_link_links

    pr = TwoLinkArmParams.paper()
    offset = (0.1, 0.05, 0.0)
    edited = MujocoPlant.two_link_arm(pr).changed(payload=2.0, payload_offset=offset)
    spec = mujoco.MjSpec.from_file(str(two_link_arm_xml()))
    for i, link in enumerate(two_link_links(pr), start=1):
        body = spec.body(f"link{i}")
        body.mass, body.ipos, body.iquat = link.mass, [link.com, 0, 0], [1, 0, 0, 0]
        body.inertia = [link.inertia] * 3
    spec.body("link2").pos = [pr.l1, 0.0, 0.0]
    point = spec.body("link2").add_body(name="payload", pos=list(offset))
    point.mass, point.ipos, point.inertia = 2.0, [0, 0, 0], [0, 0, 0]
    point.explicitinertial = True
    compiled = MujocoPlant(spec.compile())
    np.testing.assert_allclose(edited.model.dof_invweight0, compiled.model.dof_invweight0,
                               rtol=1e-12)
    assert edited.model.stat.meaninertia == pytest.approx(compiled.model.stat.meaninertia,
                                                          rel=1e-12)
    rng = np.random.default_rng(12)
    for q, dq in _configurations(2, 40, seed=12):
        dq = dq * rng.choice([1e-5, 1.0])  # inside and outside the stiction band
        tau = rng.uniform(-3.0, 3.0, 2)
        assert _rel_err(edited.mass_matrix(q), compiled.mass_matrix(q)) < TOL_EXACT
        # measured 2e-14 relative: the same constraint problem solved twice
        assert _rel_err(edited.forward_dynamics(q, dq, tau),
                        compiled.forward_dynamics(q, dq, tau)) < 1e-9


def test_mujoco_payload_on_a_one_joint_body_under_the_world():
    """MuJoCo fixes the inertia of a body jointed to the world with its inertial frame at
    its own (a 'simple' body): a payload there is refused with the way out, and with
    ``simple="false"`` it reaches M as I_zz + m_p r^2."""
    mujoco = pytest.importorskip("mujoco")
    from nsmc.plants.mujoco_plant import MujocoPlant

    xml = ('<mujoco><option gravity="0 0 0"/><worldbody><body {}><joint axis="0 0 1"/>'
           '<inertial pos="0 0 0" mass="2" diaginertia="0.3 0.3 0.3"/></body>'
           '</worldbody></mujoco>')
    simple = MujocoPlant(mujoco.MjModel.from_xml_string(xml.format("")))
    assert simple.model.body_simple[1]
    with pytest.raises(ConfigError) as exc:
        simple.changed(payload=1.5, payload_offset=(0.4, 0.0, 0.2))
    assert exc.value.field == "payload" and 'simple="false"' in exc.value.allowed
    # its nominal copy only scales the inertia, which keeps the frame: allowed
    assert simple.nominal_copy(2.0).mass_matrix(np.zeros(1))[0, 0] == pytest.approx(0.6)
    plant = MujocoPlant(mujoco.MjModel.from_xml_string(xml.format('simple="false"')))
    loaded = plant.changed(payload=1.5, payload_offset=(0.4, 0.0, 0.2))
    for q, _ in _configurations(1, 5, seed=13):
        assert loaded.mass_matrix(q)[0, 0] == pytest.approx(0.3 + 1.5 * 0.4**2, rel=1e-12)


def test_urdf_arm_changed_pinocchio_equals_mujoco():
    pytest.importorskip("pinocchio")
    pytest.importorskip("mujoco")
    from nsmc.plants import robots

    offset = (0.0, 0.1, 0.05)  # m, in the wrist-3 link's frame (the same in both)
    a = robots.ur5_plant(friction_viscous=0.4).changed(payload=2.0, friction_scale=1.5,
                                                       payload_offset=offset)
    b = robots.ur5_mujoco_plant(friction_viscous=0.4).changed(
        payload=2.0, friction_scale=1.5, payload_offset=offset)
    bare = robots.ur5_plant()
    np.testing.assert_allclose(b.model.dof_damping, 0.6, rtol=1e-15)
    np.testing.assert_allclose(a.friction_viscous, 0.6, rtol=1e-15)
    for q, dq in _configurations(6, 20, seed=14):
        M = a.mass_matrix(q)
        assert _rel_err(b.mass_matrix(q), M) < TOL_URDF
        assert _rel_err(b.bias(q, dq), a.bias(q, dq)) < TOL_URDF
        assert _rel_err(M, bare.mass_matrix(q)) > 1e-3  # the payload is visible


def test_nominal_copy_is_a_separate_instance_with_scaled_inertia():
    pytest.importorskip("pinocchio")
    pytest.importorskip("mujoco")
    from nsmc.plants import robots

    pr = TwoLinkArmParams.paper()
    arm = TwoLinkArm(pr).nominal_copy(1.4)
    for plant in (robots.two_link_mujoco_plant(pr), robots.two_link_pinocchio_plant(pr)):
        nominal = plant.nominal_copy(1.4)
        assert nominal is not plant and nominal.model is not plant.model
        assert nominal.data is not plant.data
        for q, dq in _configurations(2, 20, seed=15):
            # interleaved calls: no scratch shared with the plant
            M_plant = plant.mass_matrix(q + 1.0)
            assert _rel_err(nominal.mass_matrix(q), arm.mass_matrix(q)) < TOL_EXACT
            assert _rel_err(nominal.bias(q, dq), arm.bias(q, dq)) < TOL_EXACT
            assert _rel_err(plant.mass_matrix(q + 1.0), M_plant) == 0.0
    mj = robots.two_link_mujoco_plant(pr).nominal_copy(1.4)
    assert mj.describe()["params"]["p1"] == pytest.approx(1.4 * pr.p1)


def test_changed_leaves_the_plant_as_it_was():
    pytest.importorskip("mujoco")
    from nsmc.plants.mujoco_plant import MujocoPlant

    plant = MujocoPlant.two_link_arm()
    before = {k: np.array(getattr(plant.model, k)) for k in
              ("body_mass", "body_ipos", "body_inertia", "dof_damping", "dof_frictionloss",
               "dof_invweight0")}
    q, dq = np.array([0.4, 1.2]), np.array([0.5, -0.3])
    M, h = plant.mass_matrix(q), plant.bias(q, dq)
    plant.changed(payload=3.0, friction_scale=2.0)
    plant.nominal_copy(0.5)
    for k, v in before.items():
        np.testing.assert_array_equal(getattr(plant.model, k), v, err_msg=k)
    np.testing.assert_array_equal(plant.mass_matrix(q), M)
    np.testing.assert_array_equal(plant.bias(q, dq), h)


# --- bad values ------------------------------------------------------------------------
_BAD = [
    ("nominal_copy", {"scale": 0.0}, "nominal_scale"),
    ("nominal_copy", {"scale": float("nan")}, "nominal_scale"),
    ("changed", {"payload": float("inf")}, "payload"),
    ("changed", {"payload": -1.0}, "payload"),
    ("changed", {"friction_scale": -1.0}, "friction_scale"),
    ("changed", {"friction_scale": float("nan")}, "friction_scale"),
]
# the back ends' payload point can be moved; the analytic arm's is its tip
_BAD_BACKEND = [("changed", {"payload": 1.0, "payload_offset": (0.1, 0.2)}, "payload_offset"),
                ("changed", {"payload": 1.0, "payload_offset": (0.1, np.nan, 0)},
                 "payload_offset")]


_BAD_CASES = [(name, *case) for name, _, caps in FACTORIES if "variant" in caps
              for case in _BAD + (_BAD_BACKEND if name != "two_link" else [])]


@pytest.mark.parametrize("name, method, kwargs, field", _BAD_CASES,
                         ids=[f"{c[0]}-{c[1]}-{c[3]}-{i}" for i, c in enumerate(_BAD_CASES)])
def test_bad_variant_values_raise_config_error(name, method, kwargs, field):
    plant = {i: f for i, f, _ in FACTORIES}[name]()
    with pytest.raises(ConfigError) as exc:
        getattr(plant, method)(**kwargs)
    assert exc.value.field == field
