"""Ready-made robots: the paper's arm for Pinocchio and MuJoCo, a UR5, a Franka Panda, and a
UR10 and a UFactory xArm7 (arms the recommended rule was not designed on).

Everything here works offline. The UR5 and Panda URDFs are read from the files of the
installed ``example-robot-data`` package (a dependency of ``nsmc[pinocchio]``), as are
the UR10's and xArm7's; no loader that downloads anything is used.

Friction and torque limits of the ready arms (all from the URDFs, which carry them):

========  ==========================  ===================  ===========================
arm       torque limit (N m)          viscous (N m s/rad)  Coulomb (N m)
========  ==========================  ===================  ===========================
UR5       150, 150, 150, 28, 28, 28   0 (URDF: 0)          0 (URDF: 0)
Panda     87, 87, 87, 87, 12, 12, 12  0.003 (URDF)         0 (URDF: 0)
UR10      330, 330, 150, 54, 54, 54   0 (URDF: 0)          0 (URDF: 0)
xArm7     50, 50, 30, 30, 30, 20, 20  10, 10, 5, 5, 5, 2, 2  0 (URDF: 0)
========  ==========================  ===================  ===========================

Both URDFs describe friction-free (UR5) or nearly friction-free (Panda) joints; pass
``friction_viscous=`` / ``friction_coulomb=`` to study friction. The Panda is reduced
to its 7 arm joints: the two finger joints are locked at 0 (fingers closed), their
links riding rigidly on the hand.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ConfigError
from .two_link import TwoLinkArmParams
from .two_link_geometry import two_link_links  # also public here, robots.two_link_links

if TYPE_CHECKING:  # imported lazily at run time: both back ends are optional
    from .mujoco_plant import MujocoPlant
    from .pinocchio_plant import PinocchioPlant

UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
              "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
PANDA_ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
PANDA_FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")

_UR5_URDF = "ur_description/urdf/ur5_robot.urdf"
_PANDA_URDF = "panda_description/urdf/panda.urdf"
_UR10_URDF = "ur_description/urdf/ur10_robot.urdf"
_XARM7_URDF = "xarm_description/urdf/xarm7.urdf"


# --- the paper's arm for Pinocchio and MuJoCo ----------------------------------------
def two_link_pinocchio_model(params: TwoLinkArmParams | None = None) -> Any:
    """The two-link arm as a ``pinocchio.Model``: two z-axis revolute joints, no gravity.

    Friction and torque limits are written into the model (``damping``, ``friction``,
    ``effortLimit``) from ``params``.
    """
    import pinocchio as pin

    pr = params if params is not None else TwoLinkArmParams.paper()
    link1, link2 = two_link_links(pr)
    model = pin.Model()
    model.name = "two_link_arm"
    parent = 0
    placement = pin.SE3.Identity()
    for i, link in enumerate((link1, link2), start=1):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i}")
        # Ixx = Iyy = Izz: only Izz acts for rotation about z, and this is a valid inertia
        inertia = pin.Inertia(link.mass, np.array([link.com, 0.0, 0.0]),
                              np.eye(3) * link.inertia)
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        frame = model.addJointFrame(jid, -1)
        model.addBodyFrame(f"link{i}", jid, pin.SE3.Identity(), frame)
        parent = jid
        placement = pin.SE3(np.eye(3), np.array([link.length, 0.0, 0.0]))
    model.gravity = pin.Motion.Zero()
    model.damping = np.array(pr.viscous, dtype=float)
    model.friction = np.array(pr.coulomb, dtype=float)
    model.effortLimit = np.array(pr.tau_max, dtype=float)
    return model


def two_link_pinocchio_plant(params: TwoLinkArmParams | None = None,
                             **kwargs: Any) -> PinocchioPlant:
    """The paper's arm simulated by Pinocchio (a cross-check of :class:`TwoLinkArm`).

    Friction, torque limits and the Coulomb form follow ``params``: the ``"smooth"``
    model maps to ``coulomb_smooth_velocity = params.smooth_velocity``; the
    ``"karnopp"`` model maps to the exact sign (no stiction band), so the two plants
    differ only while a joint with Coulomb friction is at rest. The payload point of
    :meth:`PinocchioPlant.changed` is the tip, (l2, 0, 0) in joint 2's frame, as for
    :meth:`TwoLinkArm.changed`. ``kwargs`` override.
    """
    from .pinocchio_plant import PinocchioPlant

    pr = params if params is not None else TwoLinkArmParams.paper()
    kw: dict[str, Any] = {"gravity": False, "payload_offset": (pr.l2, 0.0, 0.0)}
    if pr.friction_model == "smooth":
        kw["coulomb_smooth_velocity"] = pr.smooth_velocity
    kw.update(kwargs)
    plant = PinocchioPlant(two_link_pinocchio_model(pr), **kw)
    plant.source = "nsmc.plants.robots.two_link_pinocchio_model"
    return plant


def two_link_mujoco_plant(params: TwoLinkArmParams | None = None,
                          **kwargs: Any) -> MujocoPlant:
    """The paper's arm in MuJoCo (same as :meth:`MujocoPlant.two_link_arm`)."""
    from .mujoco_plant import MujocoPlant

    return MujocoPlant.two_link_arm(params, **kwargs)


# --- example-robot-data --------------------------------------------------------------
def robot_data_dir() -> Path:
    """The ``robots`` folder of the installed ``example-robot-data`` package.

    The package installs its robot descriptions under
    ``<prefix>/share/example-robot-data/robots`` beside its Python module; this looks
    there (without importing the module) and then under every ``sys.path`` entry.
    """
    candidates: list[Path] = []
    spec = importlib.util.find_spec("example_robot_data")
    if spec is not None and spec.origin:
        # <prefix>/lib/pythonX.Y/site-packages/example_robot_data/__init__.py
        candidates.append(Path(spec.origin).resolve().parents[4] / "share")
    candidates += [Path(p).resolve().parent.parent.parent / "share" for p in sys.path if p]
    for share in candidates:
        robots = share / "example-robot-data" / "robots"
        if (robots / _UR5_URDF).is_file() or (robots / _PANDA_URDF).is_file():
            return robots
    raise ConfigError("example_robot_data", None,
                      "the installed example-robot-data package "
                      "(pip install nsmc[pinocchio])")


def _urdf(subpath: str) -> Path:
    path = robot_data_dir() / subpath
    if not path.is_file():
        raise ConfigError("example_robot_data", os.fspath(path),
                          "an example-robot-data install that contains this robot")
    return path


def ur5_urdf() -> Path:
    """Path of the UR5 URDF (``ur5_robot.urdf``) in example-robot-data."""
    return _urdf(_UR5_URDF)


def panda_urdf() -> Path:
    """Path of the Franka Panda URDF (``panda.urdf``) in example-robot-data."""
    return _urdf(_PANDA_URDF)


def _package_dirs() -> list[str]:
    # the URDFs name meshes "package://example-robot-data/robots/..."
    return [os.fspath(robot_data_dir().parent.parent)]


def ur5_plant(**kwargs: Any) -> PinocchioPlant:
    """Universal Robots UR5, 6 revolute joints, gravity on, through Pinocchio.

    Limits and friction from the URDF (module docstring); ``kwargs`` go to
    :class:`PinocchioPlant` (e.g. ``friction_viscous=2.0``, ``gravity=False``).
    """
    from .pinocchio_plant import PinocchioPlant

    return PinocchioPlant.from_urdf(ur5_urdf(), _package_dirs(), **kwargs)


def panda_plant(**kwargs: Any) -> PinocchioPlant:
    """Franka Emika Panda, its 7 arm joints (fingers locked at 0), through Pinocchio."""
    from .pinocchio_plant import PinocchioPlant

    kwargs.setdefault("joint_names", PANDA_ARM_JOINTS)
    return PinocchioPlant.from_urdf(panda_urdf(), _package_dirs(), **kwargs)


def ur10_plant(**kwargs: Any) -> PinocchioPlant:
    """Universal Robots UR10, 6 revolute joints, gravity on, through Pinocchio (limits and
    friction from example-robot-data's ``ur10_robot.urdf``)."""
    from .pinocchio_plant import PinocchioPlant

    return PinocchioPlant.from_urdf(_urdf(_UR10_URDF), _package_dirs(), **kwargs)


def xarm7_plant(**kwargs: Any) -> PinocchioPlant:
    """UFactory xArm7, 7 revolute joints, gravity on, through Pinocchio (limits and the
    joints' viscous damping from example-robot-data's ``xarm7.urdf``)."""
    from .pinocchio_plant import PinocchioPlant

    return PinocchioPlant.from_urdf(_urdf(_XARM7_URDF), _package_dirs(), **kwargs)


def ur5_mujoco_plant(**kwargs: Any) -> MujocoPlant:
    """The UR5 compiled into MuJoCo from the same URDF (meshes dropped, contacts off)."""
    from .mujoco_plant import MujocoPlant

    return MujocoPlant.from_urdf(ur5_urdf(), _package_dirs(), **kwargs)


def panda_mujoco_plant(**kwargs: Any) -> MujocoPlant:
    """The 7-joint Panda in MuJoCo from the same URDF (finger joints made fixed at 0)."""
    from .mujoco_plant import MujocoPlant

    kwargs.setdefault("locked_joints", PANDA_FINGER_JOINTS)
    return MujocoPlant.from_urdf(panda_urdf(), _package_dirs(), **kwargs)
