"""One conformance check over every plant, including a user's own plant classes.

``check_plant`` must pass for each built-in plant and for plants written by a user on
top of ``PlantBase`` (one with the protocol only, one declaring every capability), run
as named checks (``plant_checks``) so that a failure says which property broke; and it
must reject plants that break the protocol or a capability they declare, naming the
check.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from nsmc.controllers import NSMC
from nsmc.metrics import rms_error
from nsmc.plants import (
    DynamicsModel,
    Plant,
    PlantBase,
    TwoLinkArm,
    TwoLinkArmParams,
    VariantPlant,
    check_plant,
    plant_checks,
)
from nsmc.sim import simulate
from nsmc.trajectories import Sinusoid


class Pendulum(PlantBase):
    """A user's plant: a 1-DOF pendulum, m l^2 q'' + b q' + m g l sin q = tau.

    q = 0 hangs straight down. Written only against the documented protocol.
    """

    n_joints = 1

    def __init__(self, mass: float = 1.0, length: float = 0.5, damping: float = 0.1,
                 g: float = 9.81, tau_max: float = 20.0) -> None:
        self.mass, self.length, self.damping, self.g = mass, length, damping, g
        self.tau_max = np.array([tau_max])

    def forward_dynamics(self, q, dq, tau):
        ml2 = self.mass * self.length**2
        return (tau - self.damping * dq - self.mass * self.g * self.length * np.sin(q)) / ml2

    def energy(self, q, dq):
        return float(0.5 * self.mass * self.length**2 * dq[0] ** 2
                     - self.mass * self.g * self.length * math.cos(q[0]))


class ModelPendulum(Pendulum):
    """The user's pendulum declaring every capability: its model and its variants.

    The bob is a point mass at the tip, so a payload adds to its mass.
    """

    def mass_matrix(self, q):
        return np.array([[self.mass * self.length**2]])

    def friction(self, dq):
        return self.damping * np.asarray(dq, dtype=float)

    def bias(self, q, dq):
        return self.friction(dq) + self.mass * self.g * self.length * np.sin(q)

    def inverse_dynamics(self, q, dq, ddq):
        return self.mass_matrix(q) @ ddq + self.bias(q, dq)

    def nominal_copy(self, scale=1.0):
        return type(self)(self.mass * scale, self.length, self.damping * scale, self.g,
                          float(self.tau_max[0]))

    def changed(self, payload=0.0, friction_scale=1.0):
        return type(self)(self.mass + payload, self.length, self.damping * friction_scale,
                          self.g, float(self.tau_max[0]))


def _builtin_plants():
    """(id, factory) for every plant class the package ships, and the users' plants."""
    out = [
        ("two_link_karnopp", TwoLinkArm.paper),
        ("two_link_smooth", lambda: TwoLinkArm(TwoLinkArmParams(friction_model="smooth"))),
        ("two_link_payload", lambda: TwoLinkArm.paper().with_payload(2.0)),
        ("pendulum_user", Pendulum),
        ("pendulum_user_model", ModelPendulum),
    ]
    try:
        import pinocchio  # noqa: F401

        from nsmc.plants import robots

        out += [
            ("pinocchio_two_link", robots.two_link_pinocchio_plant),
            ("pinocchio_two_link_smooth",
             lambda: robots.two_link_pinocchio_plant(coulomb_smooth_velocity=0.01)),
            ("pinocchio_ur5", robots.ur5_plant),
            ("pinocchio_panda", robots.panda_plant),
            ("pinocchio_panda_friction",
             lambda: robots.panda_plant(friction_viscous=0.5, friction_coulomb=0.8)),
        ]
    except ImportError:
        pass
    try:
        import mujoco  # noqa: F401

        from nsmc.plants.mujoco_plant import MujocoPlant

        out += [("mujoco_two_link", MujocoPlant.two_link_arm)]
        try:
            import pinocchio  # noqa: F401, F811  (the URDF files ship with example-robot-data)

            from nsmc.plants import robots

            out += [("mujoco_ur5", robots.ur5_mujoco_plant),
                    ("mujoco_panda", robots.panda_mujoco_plant)]
        except ImportError:
            pass
    except ImportError:
        pass
    return out


PLANTS = _builtin_plants()


@pytest.mark.parametrize("factory", [f for _, f in PLANTS], ids=[i for i, _ in PLANTS])
def test_check_plant_passes(factory):
    plant = factory()
    assert isinstance(plant, Plant)
    for seed in (0, 1):
        check_plant(plant, seed=seed)


def _named_checks():
    """One case per plant and check that applies to it (scikit-learn's
    ``parametrize_with_checks``)."""
    return [pytest.param(factory, name, id=f"{pid}-{name}")
            for pid, factory in PLANTS for name, _ in plant_checks(factory())]


@pytest.mark.parametrize("factory, name", _named_checks())
def test_named_check(factory, name):
    plant = factory()
    check = dict(plant_checks(plant))[name]
    for seed in (0, 1, 2):
        check(plant, seed)


def test_checks_follow_the_declared_capabilities():
    assert not isinstance(Pendulum(), DynamicsModel)
    assert isinstance(ModelPendulum(), VariantPlant)
    assert [n for n, _ in plant_checks(Pendulum())] == [
        "protocol", "forward_dynamics", "advance", "joint_names"]
    assert [n for n, _ in plant_checks(ModelPendulum())] == [
        "protocol", "forward_dynamics", "advance", "joint_names", "dynamics_model",
        "variants"]


def test_every_shipped_backend_is_covered():
    ids = {i for i, _ in PLANTS}
    pytest.importorskip("pinocchio")
    pytest.importorskip("mujoco")
    assert {"pinocchio_two_link", "pinocchio_ur5", "pinocchio_panda", "mujoco_two_link",
            "mujoco_panda"} <= ids


# --- the checker catches broken plants -----------------------------------------------
class _WrongShape(Pendulum):
    def forward_dynamics(self, q, dq, tau):
        return np.zeros(2)


class _ModifiesInputs(Pendulum):
    def forward_dynamics(self, q, dq, tau):
        out = super().forward_dynamics(q, dq, tau)
        dq *= 0.5  # writes into the caller's array
        return out


class _AdvanceIgnoresTorque(Pendulum):
    def advance(self, q, dq, tau, h):
        return super().advance(q, dq, np.zeros_like(tau), h)


class _AdvanceWrongSign(Pendulum):
    def advance(self, q, dq, tau, h):
        q1, dq1 = super().advance(q, dq, tau, h)
        return q - (q1 - q), dq1


class _NonFinite(Pendulum):
    def forward_dynamics(self, q, dq, tau):
        return np.full(1, np.nan)


class _BadLimits(Pendulum):
    def __init__(self):
        super().__init__()
        self.tau_max = np.array([0.0])


class _NoProtocol:
    n_joints = 1

    def forward_dynamics(self, q, dq, tau):
        return np.zeros(1)


class _TooManyNames(Pendulum):
    joint_names = ("hinge", "extra")


class _IndefiniteM(ModelPendulum):
    def mass_matrix(self, q):
        return -super().mass_matrix(q)


class _BiasWithoutGravity(ModelPendulum):
    def bias(self, q, dq):
        return self.friction(dq)


class _InverseWithoutFriction(ModelPendulum):
    def inverse_dynamics(self, q, dq, ddq):
        return super().inverse_dynamics(q, dq, ddq) - self.friction(dq)


class _NominalIsSelf(ModelPendulum):
    def nominal_copy(self, scale=1.0):
        return self


class _NominalSharesArrays(ModelPendulum):
    def nominal_copy(self, scale=1.0):
        copy = super().nominal_copy(scale)
        copy.tau_max = self.tau_max
        return copy


class _NominalIgnoresScale(ModelPendulum):
    def nominal_copy(self, scale=1.0):
        return super().nominal_copy(1.0)


class _PayloadIgnored(ModelPendulum):
    def changed(self, payload=0.0, friction_scale=1.0):
        return super().changed(0.0, friction_scale)


class _FrictionIgnored(ModelPendulum):
    def changed(self, payload=0.0, friction_scale=1.0):
        return super().changed(payload, 1.0)


class _ChangedLosesNames(ModelPendulum):
    def changed(self, payload=0.0, friction_scale=1.0):
        new = super().changed(payload, friction_scale)
        new.joint_names = ("renamed",)
        return new


@pytest.mark.parametrize("broken, check, reason", [
    (_WrongShape, "forward_dynamics", "shape"),
    (_ModifiesInputs, "forward_dynamics", "modified its inputs"),
    (_AdvanceIgnoresTorque, "advance", "forward_dynamics over a tiny step"),
    (_AdvanceWrongSign, "advance", "q'"),
    (_NonFinite, "forward_dynamics", "non-finite"),
    (_BadLimits, "protocol", "tau_max must be positive"),
    (_NoProtocol, "protocol", "does not implement Plant"),
    (_TooManyNames, "joint_names", "2 names for 1 joints"),
    (_IndefiniteM, "dynamics_model", "not positive definite"),
    (_BiasWithoutGravity, "dynamics_model", r"forward_dynamics\(M q'' \+ bias\) != q''"),
    (_InverseWithoutFriction, "dynamics_model", r"inverse_dynamics != M q'' \+ bias"),
    (_NominalIsSelf, "variants", "returned the plant itself"),
    (_NominalSharesArrays, "variants", "shares its array 'tau_max'"),
    (_NominalIgnoresScale, "variants", r"nominal_copy\(2.0\) does not increase M"),
    (_PayloadIgnored, "variants", r"changed\(payload=1.0\) does not increase M"),
    (_FrictionIgnored, "variants", "leaves friction in bias"),
    (_ChangedLosesNames, "variants", "lost the joint names"),
])
def test_check_plant_rejects_broken_plants(broken, check, reason):
    with pytest.raises(AssertionError, match=reason) as exc:
        check_plant(broken())
    assert str(exc.value).startswith(f"[{check}] ")


# --- a user's plant in closed loop ---------------------------------------------------
def test_user_pendulum_matches_rigid_body_model():
    """The user's pendulum equals the same pendulum built as a Pinocchio model."""
    pin = pytest.importorskip("pinocchio")
    from nsmc.plants import PinocchioPlant

    user = Pendulum(mass=1.3, length=0.4, damping=0.2)
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "hinge")
    # point mass at distance l below the hinge (inertia about the COM ~ 0)
    model.appendBodyToJoint(jid, pin.Inertia(1.3, np.array([0.0, 0.0, -0.4]),
                                             np.eye(3) * 1e-12), pin.SE3.Identity())
    rigid = PinocchioPlant(model, friction_viscous=0.2)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, dq, tau = rng.uniform(-3, 3, 1), rng.uniform(-3, 3, 1), rng.uniform(-5, 5, 1)
        np.testing.assert_allclose(rigid.forward_dynamics(q, dq, tau),
                                   user.forward_dynamics(q, dq, tau), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(rigid.energy(q, dq), user.energy(q, dq), rtol=1e-9,
                                   atol=1e-9)


def test_user_pendulum_closed_loop_with_nsmc():
    plant = Pendulum()
    check_plant(plant)
    ref = Sinusoid(amplitude=(0.5,), frequency=(0.5,), offset=(0.3,))
    ctrl = NSMC.for_joints(1, U_max=[20.0], nn2_increments="rate")
    r = simulate(plant, ctrl, ref, 4.0, initial_error=[0.2], seed=0)
    assert r.success, r.message
    assert r.params["engine"] == "python"
    assert r.q.shape == (2000, 1) and np.all(np.isfinite(r.u))
    assert np.all(np.abs(r.u) <= plant.tau_max + 1e-12)  # saturation is on by default
    e0 = abs(r.e[0, 0])
    late = rms_error(r, (2.0, 4.0))[0]
    # tracking: the initial 0.2 rad error is reduced more than 10-fold over 2-4 s
    # (measured RMS 0.0094 rad, max 0.014 rad, with the gravity term still being learned)
    assert late < e0 / 10.0, (late, e0)
    # replay: each sample is the user's RK4 advance of the previous one with u held
    h = r.params["options"]["Ts"] / r.params["options"]["substeps"]
    q, dq = r.q[100].copy(), r.dq[100].copy()
    for _ in range(r.params["options"]["substeps"]):
        q, dq = plant.advance(q, dq, r.u[100], h)
    np.testing.assert_allclose(q, r.q[101], rtol=0, atol=1e-14)
    np.testing.assert_allclose(dq, r.dq[101], rtol=0, atol=1e-14)
