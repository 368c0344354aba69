"""Manipulators simulated by MuJoCo: an MJCF file, a URDF, or the paper's two-link arm.

The plant's input is the joint torque vector tau (N m), written to ``qfrc_applied``;
the model's own actuators, if any, are disabled (``mjDSBL_ACTUATION``) so that tau is
the only drive. The state is (q, q') = (``qpos``, ``qvel``); every joint must be a
hinge or a slide (nq == nv).

What MuJoCo computes, in the terms of (1):

* ``mass_matrix``: M(q) from ``mj_fullM`` (includes joint ``armature``).
* ``bias``: ``qfrc_bias - qfrc_passive + frictionloss * sgn(q')``. ``qfrc_bias`` is
  C(q, q') q' + g(q) (recursive Newton-Euler at zero acceleration); ``qfrc_passive``
  holds joint damping -F_v q' and any joint springs, gravity compensation and fluid
  forces of the model. Dry friction (``frictionloss``) is not a passive force in
  MuJoCo but a soft constraint solved with the dynamics (``qfrc_constraint``): a force
  bounded by F_c that drives the joint velocity toward zero at a finite rate. While a
  joint slides and the other torques do not already brake it faster than that rate,
  the force sits at its bound, -F_c sgn(q'); near rest it is smaller (it holds the
  joint, like stiction), and under hard braking it can even push along the motion.
  ``bias`` adds the kinetic value F_c sgn(q'), the level a friction model states.
* ``forward_dynamics``: ``qacc`` of ``mj_forward``, i.e. with damping, springs,
  dry friction and any joint limits, tendons or equality constraints of the model.
* ``advance``: one ``mj_step`` of length h with tau held; the simulator calls it
  ``substeps`` times per sample, which is the zero-order hold. ``model.opt.timestep``
  is set to h when it differs. MuJoCo's automatic reset on a diverging state is
  disabled, so a NaN reaches the simulator, which ends the run with a message; a
  non-finite (or astronomically large) state or torque is passed on as NaN without
  calling MuJoCo. MuJoCo's warnings (e.g. a step that diverges inside it) become
  Python ``RuntimeWarning``s: its default handler, which appends to
  ``MUJOCO_LOG.TXT`` in the working directory, is replaced when no other handler has
  been installed.

Variants (:class:`~nsmc.plants.base.VariantPlant`) are edited copies of the compiled
model: ``nominal_copy(scale)`` scales every body's mass and inertia and the joint
friction; ``changed(payload, friction_scale)`` merges a point mass into the body of
the last joint (its mass, centre of mass and inertia, by the parallel-axis theorem)
and scales the joint friction. Both then recompute the constants MuJoCo's compiler
derives from the inertias (``mj_setConst``), so the result equals a model compiled
with the payload as a body of its own (tested).

Integrator: RK4 by default (``integrator="RK4"``), the same fourth-order scheme the
other plants use, so a given plant step h gives comparable accuracy across plants and
the cross-checks compare models rather than integrators. MuJoCo's own default
(semi-implicit Euler) is first order; ``"implicitfast"`` suits stiff joint damping.

MuJoCo is an optional dependency (``pip install nsmc[mujoco]``), imported when a
plant is built.
"""

from __future__ import annotations

import copy
import os
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError
from .base import FloatArray, joint_names_or_default, joint_vector, point3
from .two_link import TwoLinkArm, TwoLinkArmParams
from .two_link_geometry import two_link_links

INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")
MESH_MODES = ("none", "collision")
# dry-friction constraint impedance (MuJoCo solimp: d0, dwidth, width, midpoint, power);
# the same as models/two_link_arm.xml
SOLIMP_FRICTION = (0.99, 0.99, 0.001, 0.5, 2.0)
_MJ_INTEGRATOR = {"RK4": "mjINT_RK4", "Euler": "mjINT_EULER", "implicit": "mjINT_IMPLICIT",
                  "implicitfast": "mjINT_IMPLICITFAST"}
# formats MuJoCo's compiler reads; others (e.g. COLLADA .dae) are dropped or refused
_MESH_FORMATS = (".stl", ".obj", ".msh")


def _warn(message: str) -> None:
    warnings.warn(f"MuJoCo: {message}", RuntimeWarning, stacklevel=2)


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ConfigError("plant", "mujoco",
                          "install the optional dependency: pip install nsmc[mujoco]") from exc
    # MuJoCo's default warning handler appends to MUJOCO_LOG.TXT in the working
    # directory; route its warnings to Python's instead (unless a handler is set)
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_warn)
    return mujoco


def two_link_arm_xml() -> Path:
    """Path of the packaged MJCF file of the paper's two-link arm."""
    return Path(str(resources.files("nsmc.plants") / "models" / "two_link_arm.xml"))


class MujocoPlant:
    """A MuJoCo model (``mjModel`` + one ``mjData``) behind the plant protocol.

    Parameters
    ----------
    model : mujoco.MjModel
        The compiled model; copied, so the plant's changes (timestep, integrator,
        flags) do not reach the caller's model. Joints must be hinges (rad) or slides
        (m).
    integrator : {"RK4", "Euler", "implicit", "implicitfast"} or None
        Integrator of ``advance`` (module docstring); None keeps the model's.
    tau_max : float or array (m,), optional
        Actuator torque limits, N m (``inf`` for none). Default: the joints'
        ``actuatorfrcrange`` where limited (URDF ``<limit effort>``), else ``inf``.
    friction_viscous : float or array (m,), optional
        Joint damping F_v, N m s/rad, written to ``dof_damping``; default: the model's.
    friction_coulomb : float or array (m,), optional
        Dry friction level F_c, N m, written to ``dof_frictionloss``; default: the
        model's.
    gravity : bool
        Keep the model's gravity (default); False sets it to zero.
    source : str, optional
        Where the model came from (recorded by :meth:`describe`).
    payload_offset : sequence of 3 float
        Where :meth:`changed` puts a payload by default: a point in the frame of the
        last joint's body, m (default its origin; the tip for :meth:`two_link_arm`).

    Attributes
    ----------
    joint_names : tuple of str
        The model's joint names; an unnamed joint i is called ``"joint<i+1>"``.

    Notes
    -----
    Implements :class:`~nsmc.plants.base.Plant`, :class:`~nsmc.plants.base.NamedJoints`,
    :class:`~nsmc.plants.base.DynamicsModel` and :class:`~nsmc.plants.base.VariantPlant`.
    """

    def __init__(
        self,
        model: Any,
        *,
        integrator: str | None = "RK4",
        tau_max: Any = None,
        friction_viscous: Any = None,
        friction_coulomb: Any = None,
        gravity: bool = True,
        source: str | None = None,
        payload_offset: ArrayLike = (0.0, 0.0, 0.0),
    ) -> None:
        mj = _mujoco()
        self._mj = mj
        if not isinstance(model, mj.MjModel):
            raise ConfigError("model", type(model).__name__, "a mujoco.MjModel")
        model = copy.copy(model)
        self._check_joints(mj, model)
        if integrator is not None:
            if integrator not in INTEGRATORS:
                raise ConfigError("integrator", integrator, f"one of {INTEGRATORS} or None")
            model.opt.integrator = getattr(mj.mjtIntegrator, _MJ_INTEGRATOR[integrator])
        # no actuator forces (tau is the drive); no auto-reset, which would silently put
        # a diverging state back at qpos0 instead of letting the simulator see the NaN
        model.opt.disableflags |= (int(mj.mjtDisableBit.mjDSBL_ACTUATION)
                                   | int(mj.mjtDisableBit.mjDSBL_AUTORESET))
        if not gravity:
            model.opt.gravity[:] = 0.0
        nv = int(model.nv)
        model.dof_damping[:] = joint_vector("friction_viscous", friction_viscous,
                                            model.dof_damping, nv)
        model.dof_frictionloss[:] = joint_vector("friction_coulomb", friction_coulomb,
                                                 model.dof_frictionloss, nv)
        self.model = model
        self.data = mj.MjData(model)
        m = int(model.nv)
        self.n_joints = m
        self.joint_names = joint_names_or_default(
            [model.joint(i).name for i in range(model.njnt)], m)
        self.payload_offset = point3("payload_offset", payload_offset)
        self.integrator = integrator
        self.gravity_on = bool(gravity)
        self.source = source
        # set by the constructors that know them
        self.params: TwoLinkArmParams | None = None
        self.locked_joints: tuple[str, ...] = ()
        self.meshes: str | None = None
        default = np.full(m, np.inf)
        limited = np.asarray(model.jnt_actfrclimited, dtype=bool)
        rng = np.asarray(model.jnt_actfrcrange, dtype=float)
        level = np.minimum(-rng[:, 0], rng[:, 1])
        default[limited & (level > 0)] = level[limited & (level > 0)]
        self.tau_max = joint_vector("tau_max", tau_max, default, m, positive=True)
        self._M = np.zeros((m, m))

    @staticmethod
    def _check_joints(mj: Any, model: Any) -> None:
        if model.nv < 1:
            raise ConfigError("model", model.nv, "a model with at least one joint")
        ok = (int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE))
        for i in range(model.njnt):
            if int(model.jnt_type[i]) not in ok:
                raise ConfigError(f"model.joints[{model.joint(i).name}]",
                                  str(mj.mjtJoint(int(model.jnt_type[i]))),
                                  "hinge or slide joints only (nq == nv; no free or ball "
                                  "joints)")
        if model.nq != model.nv:
            raise ConfigError("model.nq", model.nq, f"nq == nv = {model.nv}")

    # -- constructors ------------------------------------------------------------------
    @classmethod
    def from_xml(cls, path: str | os.PathLike, **kwargs: Any) -> MujocoPlant:
        """Load an MJCF (or URDF) file MuJoCo can compile as it is.

        Parameters
        ----------
        path : str or path-like
            The model file.
        **kwargs
            Keyword arguments of :class:`MujocoPlant`.
        """
        mj = _mujoco()
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise ConfigError("mjcf", path, "an existing MJCF file")
        try:
            model = mj.MjModel.from_xml_path(path)
        except ValueError as exc:  # MuJoCo's message spans lines: one line here
            detail = " ".join(str(exc).split())
            raise ConfigError("mjcf", path, f"a model MuJoCo can compile ({detail})") from None
        kwargs.setdefault("source", os.path.abspath(path))
        return cls(model, **kwargs)

    @classmethod
    def two_link_arm(cls, params: TwoLinkArmParams | None = None,
                     **kwargs: Any) -> MujocoPlant:
        """The paper's horizontal two-link arm from ``models/two_link_arm.xml``.

        Link masses, centres of mass and inertias are set from
        :func:`nsmc.plants.two_link_geometry.two_link_links`, so that M(q) has exactly
        p1, p2, p3; joint damping = viscous friction F_v, frictionloss = Coulomb level F_c, torque
        limits = ``params.tau_max``; no gravity, no contacts. The payload point of
        :meth:`changed` is the tip (site ``tip``, (l2, 0, 0) in link 2's frame), as for
        :meth:`TwoLinkArm.changed`.

        Parameters
        ----------
        params : TwoLinkArmParams, optional
            Default :meth:`TwoLinkArmParams.paper`.
        **kwargs
            Keyword arguments of :class:`MujocoPlant` (``tau_max`` overrides).
        """
        mj = _mujoco()
        pr = params if params is not None else TwoLinkArmParams.paper()
        spec = mj.MjSpec.from_file(os.fspath(two_link_arm_xml()))
        for i, link in enumerate(two_link_links(pr), start=1):
            body = spec.body(f"link{i}")
            body.mass = link.mass
            body.ipos = [link.com, 0.0, 0.0]
            body.iquat = [1.0, 0.0, 0.0, 0.0]
            body.inertia = [link.inertia] * 3
            spec.geom(f"link{i}").fromto = [0.0, 0.0, 0.0, link.length, 0.0, 0.0]
            joint = spec.joint(f"joint{i}")
            joint.damping = [pr.viscous[i - 1], 0.0, 0.0]  # linear coefficient only
            joint.frictionloss = pr.coulomb[i - 1]
        spec.body("link2").pos = [pr.l1, 0.0, 0.0]
        spec.site("tip").pos = [pr.l2, 0.0, 0.0]
        kwargs.setdefault("tau_max", np.array(pr.tau_max, dtype=float))
        kwargs.setdefault("payload_offset", (pr.l2, 0.0, 0.0))
        kwargs.setdefault("source", os.fspath(two_link_arm_xml()))
        plant = cls(spec.compile(), **kwargs)
        plant.params = pr
        return plant

    @classmethod
    def from_urdf(
        cls,
        path: str | os.PathLike,
        package_dirs: Sequence[str | os.PathLike] | None = None,
        *,
        meshes: str = "none",
        locked_joints: Sequence[str] = (),
        joint_limits: bool = False,
        **kwargs: Any,
    ) -> MujocoPlant:
        """Compile a URDF into MuJoCo as a fixed-base arm in free space.

        ``<inertial>``, joint axes and origins, ``<limit effort>`` (joint
        ``actuatorfrcrange``, the default ``tau_max``) and ``<dynamics damping
        friction>`` (joint ``damping`` and ``frictionloss``) are kept. Visual geometry
        is always dropped (MuJoCo reads no COLLADA, and the dynamics needs none).
        Links joined by fixed joints are merged, as Pinocchio does. Contacts are off.
        Dry friction gets the stiffer constraint impedance of the packaged two-link arm
        (``solimpfriction`` 0.99: a joint held by friction creeps at about 2 % of its
        free acceleration, against about 10 % with MuJoCo's default 0.9).

        Parameters
        ----------
        path : str or path-like
            The URDF file.
        package_dirs : sequence of paths, optional
            Folders that ``package://NAME/...`` URIs resolve against
            (``<dir>/NAME/...``); used only with ``meshes="collision"``.
        meshes : {"none", "collision"}
            ``"none"`` (default): drop collision geometry too, the model is inertias
            and joints only. ``"collision"``: keep collision meshes (STL/OBJ),
            rewriting ``package://`` and relative paths to absolute ones, for viewing.
        locked_joints : sequence of str
            Joints turned into fixed joints at q = 0 (e.g. a gripper's fingers).
        joint_limits : bool
            Enforce the URDF position limits as MuJoCo limit constraints (default
            False: the same free rigid-body model as :class:`PinocchioPlant`).
        **kwargs
            Keyword arguments of :class:`MujocoPlant`.
        """
        mj = _mujoco()
        if meshes not in MESH_MODES:
            raise ConfigError("meshes", meshes, f"one of {MESH_MODES}")
        path = Path(os.fspath(path))
        if not path.is_file():
            raise ConfigError("urdf", os.fspath(path), "an existing URDF file")
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as exc:
            raise ConfigError("urdf", os.fspath(path), f"well-formed XML ({exc})") from exc
        dirs = [Path(os.fspath(p)) for p in (package_dirs or [])]
        for link in root.iter("link"):
            for tag in ("visual",) if meshes == "collision" else ("visual", "collision"):
                for elem in link.findall(tag):
                    link.remove(elem)
            for mesh in link.iter("mesh"):
                mesh.set("filename", _resolve_mesh(mesh.get("filename", ""), path.parent,
                                                   dirs))
        names = {j.get("name") for j in root.iter("joint")}
        unknown = [n for n in locked_joints if n not in names]
        if unknown:
            raise ConfigError("locked_joints", list(locked_joints),
                              f"joint names of the URDF, {sorted(n for n in names if n)}")
        for joint in root.iter("joint"):
            if joint.get("name") in locked_joints:
                joint.set("type", "fixed")
        for old in root.findall("mujoco"):
            root.remove(old)
        ext = ET.SubElement(root, "mujoco")
        ET.SubElement(ext, "compiler", fusestatic="true", discardvisual="true",
                      strippath="false", angle="radian")
        try:
            spec = mj.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
            flags = int(mj.mjtDisableBit.mjDSBL_CONTACT)
            if not joint_limits:
                flags |= int(mj.mjtDisableBit.mjDSBL_LIMIT)
            spec.option.disableflags |= flags
            for joint in spec.joints:
                joint.solimp_friction = list(SOLIMP_FRICTION)
            model = spec.compile()
        except ValueError as exc:
            raise ConfigError("urdf", os.fspath(path),
                              f"a URDF MuJoCo can compile ({exc})") from exc
        kwargs.setdefault("source", os.fspath(path.resolve()))
        plant = cls(model, **kwargs)
        plant.locked_joints = tuple(locked_joints)
        plant.meshes = meshes
        return plant

    # -- state in, MuJoCo out ----------------------------------------------------------
    def _set(self, q: FloatArray, dq: FloatArray) -> None:
        self.data.qpos[:] = q
        self.data.qvel[:] = dq

    def _position_velocity(self, q: FloatArray, dq: FloatArray) -> None:
        self._set(q, dq)
        self._mj.mj_fwdPosition(self.model, self.data)
        self._mj.mj_fwdVelocity(self.model, self.data)

    # -- the plant protocol ------------------------------------------------------------
    def forward_dynamics(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        """Joint accelerations ``qacc`` of ``mj_forward``, rad/s^2.

        Parameters
        ----------
        q : ndarray, shape (m,)
            Joint positions, rad.
        dq : ndarray, shape (m,)
            Joint velocities, rad/s.
        tau : ndarray, shape (m,)
            Joint torques, N m.
        """
        self._set(q, dq)
        self.data.qfrc_applied[:] = tau
        self._mj.mj_forward(self.model, self.data)
        return self.data.qacc.copy()

    def advance(self, q: FloatArray, dq: FloatArray, tau: FloatArray,
                h: float) -> tuple[FloatArray, FloatArray]:
        """State after one ``mj_step`` of h seconds with tau (N m) held."""
        q, dq, tau = (np.asarray(x, dtype=float) for x in (q, dq, tau))
        if not np.isfinite(q @ q + dq @ dq + tau @ tau):
            # already diverged: hand the NaN on rather than let MuJoCo warn and log it
            nan = np.full(self.n_joints, np.nan)
            return nan, nan.copy()
        if self.model.opt.timestep != h:
            self.model.opt.timestep = h
        self._set(q, dq)
        self.data.qfrc_applied[:] = tau
        self._mj.mj_step(self.model, self.data)
        return self.data.qpos.copy(), self.data.qvel.copy()

    # -- model terms -------------------------------------------------------------------
    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """Joint-space inertia matrix M(q) (``mj_fullM``), kg m^2."""
        self.data.qpos[:] = q
        self._mj.mj_fwdPosition(self.model, self.data)
        self._mj.mj_fullM(self.model, self.data, self._M)
        return self._M.copy()

    def coriolis_force(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """C(q, q') q' (N m) = ``qfrc_bias``(q, q') - ``qfrc_bias``(q, 0)."""
        self._position_velocity(q, dq)
        with_v = self.data.qfrc_bias.copy()
        self.data.qvel[:] = 0.0
        self._mj.mj_fwdVelocity(self.model, self.data)
        return with_v - self.data.qfrc_bias

    def gravity(self, q: FloatArray) -> FloatArray:
        """Gravity torque g(q) = ``qfrc_bias``(q, 0), N m."""
        self._position_velocity(q, np.zeros(self.n_joints))
        return self.data.qfrc_bias.copy()

    def friction(self, dq: FloatArray) -> FloatArray:
        """Joint friction -``qfrc_damper`` + ``frictionloss`` sgn(q'), N m (kinetic)."""
        dq = np.asarray(dq, dtype=float)
        self.data.qvel[:] = dq
        self._mj.mj_fwdPosition(self.model, self.data)
        self._mj.mj_fwdVelocity(self.model, self.data)
        return -self.data.qfrc_damper + self.model.dof_frictionloss * np.sign(dq)

    def bias(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """C q' + g - ``qfrc_passive`` + frictionloss sgn(q') (module docstring), N m."""
        self._position_velocity(q, dq)
        return (self.data.qfrc_bias - self.data.qfrc_passive
                + self.model.dof_frictionloss * np.sign(np.asarray(dq, dtype=float)))

    def inverse_dynamics(self, q: FloatArray, dq: FloatArray, ddq: FloatArray) -> FloatArray:
        """tau = M(q) q'' + ``bias``(q, q') (kinetic friction), N m."""
        return self.mass_matrix(q) @ np.asarray(ddq, dtype=float) + self.bias(q, dq)

    def energy(self, q: FloatArray, dq: FloatArray) -> float:
        """Kinetic + potential energy (gravity and springs), J (``mj_energyPos/Vel``)."""
        self._position_velocity(q, dq)
        self._mj.mj_energyPos(self.model, self.data)
        self._mj.mj_energyVel(self.model, self.data)
        return float(self.data.energy[0] + self.data.energy[1])

    # -- variants (nominal models, parameter changes) -----------------------------------
    # Both edit a copy of the compiled mjModel (so they work for a model from any
    # source, with no MjSpec kept) and then recompute what the compiler derives from
    # the inertias at qpos0 (subtree masses, dof_M0, the invweight0 that set the
    # softness of the dry-friction constraint, the mean inertia).
    def _variant(self, model: Any, scale_friction: float, params: TwoLinkArmParams | None
                 ) -> MujocoPlant:
        mj = self._mj
        mj.mj_setConst(model, mj.MjData(model))
        # the compiler's mean diagonal inertia at qpos0 (it scales the constraint
        # solver's tolerance), which mj_setConst leaves as it was
        model.stat.meaninertia = float(np.mean(model.dof_M0))
        plant = MujocoPlant(
            model, integrator=None, tau_max=self.tau_max,
            friction_viscous=model.dof_damping * scale_friction,
            friction_coulomb=model.dof_frictionloss * scale_friction,
            source=self.source, payload_offset=self.payload_offset)
        # the model already carries the integrator and gravity of this plant
        plant.integrator = self.integrator
        plant.gravity_on = self.gravity_on
        plant.locked_joints = self.locked_joints
        plant.meshes = self.meshes
        plant.params = params
        return plant

    def nominal_copy(self, scale: float = 1.0) -> MujocoPlant:
        """A separate instance (own mjModel and mjData) for a controller's nominal model.

        Parameters
        ----------
        scale : float
            Factor (> 0) on every body's mass and rotational inertia and on the joint
            friction (``dof_damping``, ``dof_frictionloss``); 1 gives an exact model.
            Joint ``armature`` (rotor inertia) is kept, as in
            :meth:`PinocchioPlant.nominal_copy`.

        Raises
        ------
        ConfigError
            ``nominal_scale`` if ``scale`` is not a finite number > 0.
        """
        if not (np.isfinite(scale) and scale > 0):
            raise ConfigError("nominal_scale", scale, "a factor > 0")
        model = copy.copy(self.model)
        model.body_mass[:] *= scale
        model.body_inertia[:] *= scale
        params = (TwoLinkArm(self.params).nominal_copy(scale).params
                  if self.params is not None else None)
        return self._variant(model, float(scale), params)

    def changed(self, payload: float = 0.0, friction_scale: float = 1.0,
                payload_offset: ArrayLike | None = None) -> MujocoPlant:
        """A new plant after a parameter change (this one is not modified).

        The payload is a point mass rigidly fixed to the body of the last joint: that
        body's mass, centre of mass (``body_ipos``) and inertia about the combined
        centre of mass (parallel-axis theorem for the body and the point, then
        re-diagonalised into ``body_inertia`` and ``body_iquat``) are replaced, so that
        the body stands for body and payload together; no body or geom is added.

        Parameters
        ----------
        payload : float
            Point mass, kg (>= 0).
        friction_scale : float
            Factor (>= 0) on joint damping F_v (``dof_damping``) and on the dry
            friction level F_c (``dof_frictionloss``), the plant's viscous and Coulomb
            terms. Tendon friction, if the model has any, is kept.
        payload_offset : sequence of 3 float, optional
            Where the mass sits in that body's frame, m; default the plant's
            ``payload_offset``.

        Raises
        ------
        ConfigError
            ``payload``, ``friction_scale`` or ``payload_offset`` out of range, or
            ``payload`` on a body MuJoCo compiled as "simple" (jointed directly to the
            world with its inertial frame at its own: MuJoCo fixes such a body's
            inertia at compile time; ``<body simple="false">`` lifts that).
        """
        if not (np.isfinite(payload) and payload >= 0):
            raise ConfigError("payload", payload, "a mass >= 0 (kg)")
        if not (np.isfinite(friction_scale) and friction_scale >= 0):
            raise ConfigError("friction_scale", friction_scale, "a factor >= 0")
        offset = (self.payload_offset if payload_offset is None
                  else point3("payload_offset", payload_offset))
        model = copy.copy(self.model)
        if payload:
            _add_point_mass(self._mj, model, int(model.jnt_bodyid[model.njnt - 1]),
                            float(payload), offset)
        # describe() keeps the analytic parameters while they still describe the model
        params = None
        if self.params is not None and (
                not payload or np.array_equal(offset, (self.params.l2, 0.0, 0.0))):
            params = TwoLinkArm(self.params).changed(payload, friction_scale).params
        return self._variant(model, float(friction_scale), params)

    # -- description -------------------------------------------------------------------
    def describe(self) -> dict[str, Any]:
        """JSON-able summary (infinite torque limits are written as None)."""
        mj = self._mj
        opt = self.model.opt
        return {
            "class": type(self).__name__,
            "source": self.source,
            "n_joints": self.n_joints,
            "joint_names": list(self.joint_names),
            "integrator": str(mj.mjtIntegrator(int(opt.integrator)).name),
            "timestep": float(opt.timestep),
            "damping": [float(x) for x in self.model.dof_damping],
            "frictionloss": [float(x) for x in self.model.dof_frictionloss],
            "armature": [float(x) for x in self.model.dof_armature],
            "tau_max": [float(x) if np.isfinite(x) else None for x in self.tau_max],
            "gravity": [float(x) for x in opt.gravity],
            "contacts": not bool(opt.disableflags & int(mj.mjtDisableBit.mjDSBL_CONTACT)),
            "joint_limits": bool(np.any(self.model.jnt_limited))
            and not bool(opt.disableflags & int(mj.mjtDisableBit.mjDSBL_LIMIT)),
            "locked_joints": list(self.locked_joints),
            "meshes": self.meshes,
            "total_mass": float(np.sum(self.model.body_mass)),
            "params": self.params.to_dict() if self.params is not None else None,
        }

    def __repr__(self) -> str:
        return f"MujocoPlant({self.source!r}, n_joints={self.n_joints})"


def _add_point_mass(mj: Any, model: Any, body: int, mass: float, point: FloatArray) -> None:
    """Make ``body`` of ``model`` carry a point mass (kg) at ``point`` (m, body frame).

    The combined inertia about the new centre of mass c' is

        I' = R diag(I) R^T + m (|d|^2 E - d d^T) + m_p (|e|^2 E - e e^T),
        d = c - c',  e = point - c',  c' = (m c + m_p point) / (m + m_p),

    with R the rotation of the old principal axes (``body_iquat``); its eigenvectors
    are the new principal axes.
    """
    if model.body_simple[body]:
        # a body jointed directly to the world with its inertia at its frame: MuJoCo
        # compiles its inertia as fixed and refuses a moved inertial frame
        raise ConfigError("payload", mass,
                          "a model whose last joint's body MuJoCo did not compile as "
                          "'simple' (give that body simple=\"false\" in the MJCF)")
    m0 = float(model.body_mass[body])
    c0 = np.array(model.body_ipos[body], dtype=float)
    rot = np.zeros(9)
    mj.mju_quat2Mat(rot, model.body_iquat[body])
    R = rot.reshape(3, 3)
    m1 = m0 + mass
    c1 = (m0 * c0 + mass * point) / m1

    def about_c1(m: float, r: FloatArray) -> FloatArray:  # point inertia at offset r
        return m * (float(r @ r) * np.eye(3) - np.outer(r, r))

    inertia = R @ np.diag(model.body_inertia[body]) @ R.T + about_c1(m0, c0 - c1) \
        + about_c1(mass, point - c1)
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0:  # a rotation, not a reflection
        axes[:, 0] = -axes[:, 0]
    quat = np.zeros(4)
    mj.mju_mat2Quat(quat, np.ascontiguousarray(axes).reshape(-1))
    model.body_mass[body] = m1
    model.body_ipos[body] = c1
    model.body_iquat[body] = quat
    model.body_inertia[body] = np.maximum(moments, 0.0)  # round-off below zero
    # the compiler's shortcut "inertial frame = body frame" no longer holds (MuJoCo 4's
    # mj_setConst recomputes the flag; earlier versions keep what it is set to here)
    model.body_sameframe[body] = int(mj.mjtSameFrame.mjSAMEFRAME_NONE)


def _resolve_mesh(filename: str, base: Path, package_dirs: Sequence[Path]) -> str:
    """Absolute path of a URDF mesh (``package://`` via ``package_dirs``, else relative)."""
    if filename.startswith("package://"):
        rel = filename[len("package://"):]
        hits = [d / rel for d in package_dirs if (d / rel).is_file()]
        if not hits:
            raise ConfigError("package_dirs", [os.fspath(d) for d in package_dirs],
                              f"folders that contain {rel}")
        target = hits[0]
    elif filename.startswith("file://"):
        target = Path(filename[len("file://"):])
    else:
        target = base / filename
    if target.suffix.lower() not in _MESH_FORMATS:
        raise ConfigError("meshes", os.fspath(target),
                          f"collision meshes MuJoCo reads ({', '.join(_MESH_FORMATS)}); "
                          "use meshes='none'")
    return os.fspath(target.resolve())
