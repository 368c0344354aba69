"""Any fixed-base manipulator from a URDF (or a ``pinocchio.Model``), through Pinocchio.

    M(q) q'' + C(q, q') q' + g(q) + f(q') = tau                      (1) with gravity

Forward dynamics is Pinocchio's articulated-body algorithm (ABA) on
tau - f(q'); M(q) is the composite-rigid-body algorithm (CRBA), C q' + g the
recursive Newton-Euler algorithm with zero acceleration (``nonLinearEffects``).
Joint friction is added on top of the rigid-body model, per joint:

    f_i(q_i') = F_v,i q_i' + F_c,i sgn(q_i')            (exact sign, the default)
    f_i(q_i') = F_v,i q_i' + F_c,i tanh(q_i' / v_s)     (``coulomb_smooth_velocity`` = v_s)

Unless given, F_v and F_c come from the URDF's ``<dynamics damping=... friction=...>``
(Pinocchio's ``model.damping`` and ``model.friction``) and the torque limits from
``<limit effort=...>`` (``model.effortLimit``). Rotor inertia, if the model carries
it (``model.armature``), is part of M(q) in every algorithm.

The plant owns a private copy of the model and one ``pinocchio.Data``, reused by every
call (Pinocchio's Model/Data split: the model is constant, the data is scratch).
Pinocchio is an optional dependency (``pip install nsmc[pinocchio]``); it is imported
when a plant is built.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from ..errors import ConfigError
from .base import FloatArray, PlantBase, joint_vector, point3


class _Captured:
    text = ""


@contextlib.contextmanager
def _stderr_captured() -> Iterator[_Captured]:
    """Collect what C++ code writes to file descriptor 2 inside the block (urdfdom
    prints parse errors there, around Python's own error): ``.text`` after it."""
    captured = _Captured()
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with tempfile.TemporaryFile() as tmp:
            os.dup2(tmp.fileno(), 2)
            try:
                yield captured
            finally:
                os.dup2(saved, 2)
                tmp.seek(0)
                captured.text = tmp.read().decode("utf-8", "replace")
    finally:
        os.close(saved)


def _first_line(text: str, drop: str = "") -> str:
    """The first non-empty line of ``text`` without the prefix ``drop``, its runs of
    white space single."""
    for line in text.splitlines():
        line = line.strip()
        if drop and line.startswith(drop):
            line = line[len(drop):]
        if line.strip():
            return " ".join(line.split())
    return ""


@njit(cache=True)
def _effective_torque(tau, dq, fv, fc, v_s, out):
    """out = tau - F_v q' - F_c sgn(q') (v_s <= 0) or - F_c tanh(q' / v_s)."""
    for i in range(tau.shape[0]):
        v = dq[i]
        if v_s > 0.0:
            c = fc[i] * np.tanh(v / v_s)
        else:
            c = fc[i] * (1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0))
        out[i] = tau[i] - fv[i] * v - c


@njit(cache=True)
def _rk4_stage(q, dq, dq_prev, a_prev, h, q_out, dq_out):
    """RK4 stage input: q_out = q + h dq_prev, dq_out = dq + h a_prev."""
    for i in range(q.shape[0]):
        q_out[i] = q[i] + h * dq_prev[i]
        dq_out[i] = dq[i] + h * a_prev[i]


@njit(cache=True)
def _rk4_stage_torque(q, dq, dq_prev, a_prev, h, tau, fv, fc, v_s, q_out, dq_out, tau_out):
    """:func:`_rk4_stage` followed by :func:`_effective_torque` at the new stage state."""
    _rk4_stage(q, dq, dq_prev, a_prev, h, q_out, dq_out)
    _effective_torque(tau, dq_out, fv, fc, v_s, tau_out)


@njit(cache=True)
def _rk4_combine(q, dq, dq2, dq3, dq4, a1, a2, a3, a4, h, q_next, dq_next):
    k = h / 6.0
    for i in range(q.shape[0]):
        q_next[i] = q[i] + k * (dq[i] + 2.0 * dq2[i] + 2.0 * dq3[i] + dq4[i])
        dq_next[i] = dq[i] + k * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])


def pinocchio_module() -> Any:
    """The pinocchio package, or a ConfigError saying how to install it."""
    try:
        import pinocchio
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ConfigError("plant", "pinocchio",
                          "install the optional dependency: pip install nsmc[pinocchio]"
                          ) from exc
    return pinocchio


class PinocchioPlant(PlantBase):
    """A fixed-base manipulator simulated with Pinocchio's rigid-body algorithms.

    Implements :class:`~nsmc.plants.base.Plant`, :class:`~nsmc.plants.base.NamedJoints`,
    :class:`~nsmc.plants.base.InPlaceDynamics` and :class:`~nsmc.plants.base.VariantPlant`.

    Parameters
    ----------
    model : pinocchio.Model
        Kinematic tree; copied, so later changes to it do not reach the plant. Every
        joint must be revolute, continuous or prismatic: q is then joint angles (rad)
        or displacements (m) and ``q + h q'`` is a valid update. A continuous joint
        (nq = 2: cos, sin) becomes a revolute one about the same axis, its angle the
        coordinate (the dynamics are the same; :meth:`_bounded`).
    friction_viscous : float or array (m,), optional
        Viscous friction F_v, N m s/rad. Default: ``model.damping`` (URDF
        ``<dynamics damping>``).
    friction_coulomb : float or array (m,), optional
        Coulomb friction level F_c, N m. Default: ``model.friction`` (URDF
        ``<dynamics friction>``).
    coulomb_smooth_velocity : float, optional
        If given, the Coulomb term is F_c tanh(q' / v_s) with this v_s (rad/s), which is
        differentiable; if None (default) it is the exact F_c sgn(q').
    tau_max : float or array (m,), optional
        Actuator torque limits, N m (``inf`` for none). Default: ``model.effortLimit``
        (URDF ``<limit effort>``); a joint without a positive finite limit gets ``inf``.
    gravity : bool
        Keep the model's gravity (default, -9.81 m/s^2 along world z for a URDF);
        False sets it to zero (a horizontal arm, or gravity-compensated hardware).
    joint_names : sequence of str, optional
        Joints to keep, in any order (the plant uses the model's order). All other
        joints are locked at the model's neutral configuration
        (``pinocchio.buildReducedModel``), e.g. a gripper's finger joints. The
        attribute ``joint_names`` is then the kept joints' names, in model order.
    payload_offset : sequence of 3 float
        Where :meth:`changed` puts a payload by default: a point in the last joint's
        frame, m (default its origin; the tip, for an arm that has one).

    Attributes
    ----------
    joint_names : tuple of str
        The model's joint names (``model.names[1:]``).
    """

    def __init__(
        self,
        model: Any,
        *,
        friction_viscous: Any = None,
        friction_coulomb: Any = None,
        coulomb_smooth_velocity: float | None = None,
        tau_max: Any = None,
        gravity: bool = True,
        joint_names: Sequence[str] | None = None,
        payload_offset: ArrayLike = (0.0, 0.0, 0.0),
    ) -> None:
        pin = pinocchio_module()
        self._pin = pin
        if not isinstance(model, pin.Model):
            raise ConfigError("model", type(model).__name__, "a pinocchio.Model")
        model = pin.Model(model)  # private copy: the plant's physics is fixed
        if joint_names is not None:
            model = self._reduced(pin, model, joint_names)
        model = self._bounded(pin, model)
        self._check_joints(model)
        if not gravity:
            model.gravity = pin.Motion.Zero()
        self.model = model
        self.data = model.createData()
        m = int(model.nv)
        self.n_joints = m
        # PlantBase validates them (distinct, one per joint)
        self.joint_names = [str(model.names[i]) for i in range(1, model.njoints)]
        self.payload_offset = point3("payload_offset", payload_offset)

        self.friction_viscous = joint_vector("friction_viscous", friction_viscous,
                                             model.damping, m)
        self.friction_coulomb = joint_vector("friction_coulomb", friction_coulomb,
                                             model.friction, m)
        if coulomb_smooth_velocity is not None:
            v_s = float(coulomb_smooth_velocity)
            if not (np.isfinite(v_s) and v_s > 0):
                raise ConfigError("coulomb_smooth_velocity", coulomb_smooth_velocity,
                                  "a velocity > 0 (rad/s), or None for the exact sign")
            coulomb_smooth_velocity = v_s
        self.coulomb_smooth_velocity = coulomb_smooth_velocity
        effort = np.array(model.effortLimit, dtype=float)
        # Pinocchio stores "no limit" as the largest double; URDFs sometimes write 0
        effort = np.where((effort > 0) & (effort < 1e300), effort, np.inf)
        self.tau_max = joint_vector("tau_max", tau_max, effort, m, positive=True)
        self.gravity_on = bool(gravity)
        self.source: str | None = None
        self._package_dirs: list[str] = []
        self._has_viscous = bool(np.any(self.friction_viscous != 0))
        self._has_coulomb = bool(np.any(self.friction_coulomb != 0))
        # scratch reused by every call (forward_dynamics runs 4x per RK4 step)
        self._f = np.zeros(m)
        self._tmp = np.zeros(m)
        self._tau_eff = np.zeros(m)
        self._v_s = -1.0 if coulomb_smooth_velocity is None else float(coulomb_smooth_velocity)
        self._rk = tuple(np.zeros(m) for _ in range(6))  # RK4 stage states
        iu = np.triu_indices(m, 1)
        self._upper, self._lower = iu, (iu[1], iu[0])

    # -- construction ------------------------------------------------------------------
    @staticmethod
    def _reduced(pin: Any, model: Any, joint_names: Sequence[str]) -> Any:
        names = [str(model.names[i]) for i in range(1, model.njoints)]
        keep = [str(n) for n in joint_names]
        unknown = [n for n in keep if n not in names]
        if unknown or not keep:
            raise ConfigError("joint_names", list(joint_names),
                              f"a non-empty subset of the model's joints {names}")
        lock = [model.getJointId(n) for n in names if n not in keep]
        if not lock:
            return model
        return pin.buildReducedModel(model, lock, pin.neutral(model))

    @staticmethod
    def _bounded(pin: Any, model: Any) -> Any:
        """The model with each continuous joint (a URDF ``continuous``: Pinocchio's
        unbounded revolute, configuration (cos q, sin q), nq = 2, nv = 1) replaced by
        a revolute joint about the same axis with the same placement and body: the same
        dynamics, with the angle q itself as the configuration (nq = nv = 1), so
        ``q + h q'`` stays a valid update and an angle past pi is just an angle."""
        kinds = {"JointModelRUBX": "JointModelRX", "JointModelRUBY": "JointModelRY",
                 "JointModelRUBZ": "JointModelRZ"}
        names = [model.joints[i].shortname() for i in range(1, model.njoints)]
        if not any(n in kinds or n == "JointModelRevoluteUnboundedUnaligned" for n in names):
            return model
        out = pin.Model()
        out.name = model.name
        out.gravity = model.gravity
        for i in range(1, model.njoints):
            j = model.joints[i]
            kind = j.shortname()
            if kind in kinds:
                new_joint = getattr(pin, kinds[kind])()
            elif kind == "JointModelRevoluteUnboundedUnaligned":
                jd = j.createData()  # the axis: the angular part of the motion subspace
                j.calc(jd, np.array([1.0, 0.0]))
                axis = np.asarray(jd.S, dtype=float).reshape(6)[3:].copy()
                new_joint = pin.JointModelRevoluteUnaligned(axis)
            else:
                new_joint = j
            jid = out.addJoint(int(model.parents[i]), new_joint, model.jointPlacements[i],
                               str(model.names[i]))
            out.appendBodyToJoint(jid, model.inertias[i], pin.SE3.Identity())
            iv, nv = j.idx_v, j.nv
            o = out.joints[jid]
            out.effortLimit[o.idx_v:o.idx_v + nv] = model.effortLimit[iv:iv + nv]
            out.velocityLimit[o.idx_v:o.idx_v + nv] = model.velocityLimit[iv:iv + nv]
            out.damping[o.idx_v:o.idx_v + nv] = model.damping[iv:iv + nv]
            out.friction[o.idx_v:o.idx_v + nv] = model.friction[iv:iv + nv]
            out.armature[o.idx_v:o.idx_v + nv] = model.armature[iv:iv + nv]
            out.rotorInertia[o.idx_v:o.idx_v + nv] = model.rotorInertia[iv:iv + nv]
            out.rotorGearRatio[o.idx_v:o.idx_v + nv] = model.rotorGearRatio[iv:iv + nv]
            if o.nq == j.nq:
                out.lowerPositionLimit[o.idx_q:o.idx_q + o.nq] = \
                    model.lowerPositionLimit[j.idx_q:j.idx_q + j.nq]
                out.upperPositionLimit[o.idx_q:o.idx_q + o.nq] = \
                    model.upperPositionLimit[j.idx_q:j.idx_q + j.nq]
            else:  # a continuous joint has no position limit
                out.lowerPositionLimit[o.idx_q] = -np.inf
                out.upperPositionLimit[o.idx_q] = np.inf
        for f in list(model.frames)[1:]:  # in order, so parent frame indices hold
            out.addFrame(pin.Frame(f), False)
        return out

    @staticmethod
    def _check_joints(model: Any) -> None:
        if model.nv < 1:
            raise ConfigError("model", model.name, "a model with at least one joint")
        for i in range(1, model.njoints):
            j = model.joints[i]
            if j.nq != 1 or j.nv != 1:
                raise ConfigError(
                    f"model.joints[{model.names[i]}]", j.shortname(),
                    "1-DOF joints (revolute, continuous or prismatic; not "
                    "spherical, planar or free-flyer joints)")

    @classmethod
    def from_urdf(
        cls,
        path: str | os.PathLike,
        package_dirs: Sequence[str | os.PathLike] | None = None,
        **kwargs: Any,
    ) -> PinocchioPlant:
        """Build from a URDF file (fixed base).

        Parameters
        ----------
        path : str or path-like
            The URDF file.
        package_dirs : sequence of paths, optional
            Folders that ``package://`` URIs resolve against. The dynamic model reads
            only ``<inertial>``, ``<joint>``, ``<limit>`` and ``<dynamics>``, never the
            meshes, so these are recorded in :meth:`describe` but not opened; the
            argument is accepted so that the same call works for
            :meth:`MujocoPlant.from_urdf`.
        **kwargs
            Keyword arguments of :class:`PinocchioPlant`.
        """
        pin = pinocchio_module()
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise ConfigError("urdf", path, "an existing URDF file")
        with _stderr_captured() as chatter:
            try:
                model = pin.buildModelFromUrdf(path)
            except (RuntimeError, ValueError) as exc:
                failure: BaseException | None = exc
            else:
                failure = None
        if failure is not None:
            # urdfdom's own report of the XML error (written to fd 2), else Pinocchio's
            detail = _first_line(chatter.text, drop="Error:") or _first_line(str(failure))
            raise ConfigError("urdf", path, f"a URDF Pinocchio can parse ({detail})") from None
        if chatter.text:  # warnings of a model that parsed: passed on as they were
            sys.stderr.write(chatter.text)
        plant = cls(model, **kwargs)
        plant.source = os.path.abspath(path)
        plant._package_dirs = [os.fspath(p) for p in (package_dirs or [])]
        return plant

    # -- friction ----------------------------------------------------------------------
    def _friction_into(self, dq: FloatArray, out: FloatArray) -> FloatArray:
        """out = F_v q' + F_c sgn(q') (or the tanh form), without allocating."""
        np.multiply(self.friction_viscous, dq, out=out)
        if self._has_coulomb:
            if self.coulomb_smooth_velocity is None:
                np.sign(dq, out=self._tmp)
            else:
                np.divide(dq, self.coulomb_smooth_velocity, out=self._tmp)
                np.tanh(self._tmp, out=self._tmp)
            self._tmp *= self.friction_coulomb
            out += self._tmp
        return out

    def friction(self, dq: FloatArray) -> FloatArray:
        """Joint friction f(q') = F_v q' + F_c sgn(q') (or tanh form), N m."""
        return self._friction_into(np.asarray(dq, dtype=float), np.empty(self.n_joints))

    # -- dynamics ----------------------------------------------------------------------
    def forward_dynamics(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        """Joint accelerations q'' = ABA(q, q', tau - f(q')), rad/s^2.

        Parameters
        ----------
        q : ndarray, shape (m,)
            Joint positions, rad.
        dq : ndarray, shape (m,)
            Joint velocities, rad/s.
        tau : ndarray, shape (m,)
            Joint torques, N m.
        """
        dq = np.asarray(dq, dtype=float)
        tau = np.asarray(tau, dtype=float)
        if self._has_viscous or self._has_coulomb:
            _effective_torque(tau, dq, self.friction_viscous, self.friction_coulomb,
                              self._v_s, self._tau_eff)
            tau = self._tau_eff
        # pinocchio returns a fresh array here, so the result is safe to keep
        return self._pin.aba(self.model, self.data, np.asarray(q, dtype=float), dq, tau)

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """Joint-space inertia matrix M(q) (CRBA), symmetric, kg m^2."""
        M = np.empty((self.n_joints, self.n_joints))
        self.mass_matrix_into(q, M)
        return M

    def mass_matrix_into(self, q: FloatArray, M: FloatArray) -> None:
        """Write M(q) into the (m, m) array M (for controllers' nominal models)."""
        M[...] = self._pin.crba(self.model, self.data, np.asarray(q, dtype=float))
        # CRBA fills the upper triangle; mirror it so M is exactly symmetric
        M[self._lower] = M[self._upper]

    def bias_into(self, q: FloatArray, dq: FloatArray, h: FloatArray) -> None:
        """Write C(q, q') q' + g(q) + f(q') into the (m,) array h."""
        dq = np.asarray(dq, dtype=float)
        h[...] = self._pin.nonLinearEffects(self.model, self.data, np.asarray(q, dtype=float),
                                            dq)
        h += self._friction_into(dq, self._f)

    def coriolis(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """Coriolis/centripetal matrix C(q, q') with M' - 2C skew-symmetric, N m s."""
        return np.array(self._pin.computeCoriolisMatrix(
            self.model, self.data, np.asarray(q, dtype=float), np.asarray(dq, dtype=float)))

    def coriolis_force(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """C(q, q') q' (N m): the velocity-product torques."""
        return self.coriolis(q, dq) @ np.asarray(dq, dtype=float)

    def gravity(self, q: FloatArray) -> FloatArray:
        """Gravity torque g(q), N m (zero with ``gravity=False``)."""
        return np.array(self._pin.computeGeneralizedGravity(
            self.model, self.data, np.asarray(q, dtype=float)))

    def bias(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """C(q, q') q' + g(q) + f(q'), N m: torque at zero acceleration."""
        dq = np.asarray(dq, dtype=float)
        h = np.array(self._pin.nonLinearEffects(
            self.model, self.data, np.asarray(q, dtype=float), dq))
        return h + self._friction_into(dq, self._f)

    def inverse_dynamics(self, q: FloatArray, dq: FloatArray, ddq: FloatArray) -> FloatArray:
        """tau = M(q) q'' + C(q, q') q' + g(q) + f(q') (RNEA + friction), N m."""
        dq = np.asarray(dq, dtype=float)
        tau = np.array(self._pin.rnea(self.model, self.data, np.asarray(q, dtype=float), dq,
                                      np.asarray(ddq, dtype=float)))
        return tau + self._friction_into(dq, self._f)

    # -- linear parameterisation (adaptive control) -------------------------------------
    #: the ten inertial parameters of one body (Pinocchio's ``toDynamicParameters``):
    #: mass, first moment m c (in the joint frame), inertia about the joint frame's origin
    INERTIAL_PARAMETERS = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")

    def regressor_parameter_names(self) -> tuple[str, ...]:
        """Names of the columns of :meth:`regressor`, ``"<joint>.<parameter>"``: the ten
        inertial parameters of each joint's body (:data:`INERTIAL_PARAMETERS`), then each
        joint's rotor inertia (``armature``), viscous (``fv``) and Coulomb (``fc``)
        coefficients."""
        names = [f"{j}.{p}" for j in self.joint_names for p in self.INERTIAL_PARAMETERS]
        for p in ("armature", "fv", "fc"):
            names += [f"{j}.{p}" for j in self.joint_names]
        return tuple(names)

    def regressor_parameters(self) -> FloatArray:
        """theta (13 m,) of this plant in the order of :meth:`regressor_parameter_names`."""
        model = self.model
        inertial = [np.asarray(model.inertias[i].toDynamicParameters(), dtype=float)
                    for i in range(1, model.njoints)]
        return np.concatenate(inertial + [np.asarray(model.armature, dtype=float),
                                          self.friction_viscous, self.friction_coulomb])

    def regressor(self, q: FloatArray, dq: FloatArray, dq_r: FloatArray,
                  ddq_r: FloatArray) -> FloatArray:
        """Y (m, 13 m) with Y theta = M(q) q_r'' + C(q, q') q_r' + g(q) + f(q').

        C is the Christoffel-symbol Coriolis matrix (M' - 2C skew-symmetric), whose
        bilinear form C(q, a) b is symmetric in (a, b); so, with Pinocchio's inverse-
        dynamics regressor Y_rnea(q, v, a) (``computeJointTorqueRegressor``: its
        Y theta is M a + c(q, v) + g, c(q, v) = C(q, v) v),

            C(q, q') q_r' = [c(q, q' + q_r') - c(q, q' - q_r')] / 4,
            Y = Y_rnea(q, 0, q_r'') + [Y_rnea(q, q' + q_r', 0) - Y_rnea(q, q' - q_r', 0)] / 4

        (gravity cancels in the difference). Rotor inertia adds diag(q_r'') columns,
        friction diag(q') and diag(sgn q') (or tanh(q' / v_s)), as in
        :meth:`inverse_dynamics`, which Y theta equals for q_r' = q', q_r'' = q''.
        """
        Y = np.empty((self.n_joints, 13 * self.n_joints))
        self.regressor_into(q, dq, dq_r, ddq_r, Y)
        return Y

    def regressor_into(self, q: FloatArray, dq: FloatArray, dq_r: FloatArray,
                       ddq_r: FloatArray, Y: FloatArray) -> None:
        """Write :meth:`regressor` into the (m, 13 m) float64 array Y (scratch reused)."""
        m = self.n_joints
        nb = 10 * m
        scratch = getattr(self, "_reg_scratch", None)
        if scratch is None:
            scratch = self._reg_scratch = (np.zeros(m), np.zeros(m), np.zeros(m),
                                           np.zeros((m, nb)), np.arange(m))
        zero, vp, vm, tmp, rows = scratch
        pin, model, data = self._pin, self.model, self.data
        q = np.asarray(q, dtype=float)
        np.add(dq, dq_r, out=vp)
        np.subtract(dq, dq_r, out=vm)
        tmp[...] = pin.computeJointTorqueRegressor(model, data, q, vp, zero)
        tmp -= pin.computeJointTorqueRegressor(model, data, q, vm, zero)
        tmp *= 0.25
        np.add(tmp, pin.computeJointTorqueRegressor(model, data, q, zero,
                                                    np.asarray(ddq_r, dtype=float)),
               out=Y[:, :nb])
        Y[:, nb:] = 0.0
        Y[rows, nb + rows] = ddq_r
        Y[rows, nb + m + rows] = dq
        if self.coulomb_smooth_velocity is None:
            np.sign(dq, out=self._tmp)
        else:
            np.divide(dq, self.coulomb_smooth_velocity, out=self._tmp)
            np.tanh(self._tmp, out=self._tmp)
        Y[rows, nb + 2 * m + rows] = self._tmp

    def energy(self, q: FloatArray, dq: FloatArray) -> float:
        """Kinetic plus gravitational potential energy, J (potential zero at z = 0)."""
        q = np.asarray(q, dtype=float)
        kinetic = self._pin.computeKineticEnergy(self.model, self.data, q,
                                                 np.asarray(dq, dtype=float))
        potential = self._pin.computePotentialEnergy(self.model, self.data, q)
        return float(kinetic + potential)

    def advance(self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float
                ) -> tuple[FloatArray, FloatArray]:
        """One classical RK4 step of length h (s) with tau held: the arithmetic of
        :func:`nsmc.plants.base.rk4_step`, its vector updates compiled (this is the hot
        path of a Pinocchio simulation)."""
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        tau = np.asarray(tau, dtype=float)
        aba, model, data = self._pin.aba, self.model, self.data
        hh = 0.5 * h
        q2, dq2, q3, dq3, q4, dq4 = self._rk
        if self._has_viscous or self._has_coulomb:
            # forward_dynamics inlined: tau - f(q') into a buffer, then ABA
            fv, fc, v_s, te = (self.friction_viscous, self.friction_coulomb, self._v_s,
                               self._tau_eff)
            _effective_torque(tau, dq, fv, fc, v_s, te)
            a1 = aba(model, data, q, dq, te)
            _rk4_stage_torque(q, dq, dq, a1, hh, tau, fv, fc, v_s, q2, dq2, te)
            a2 = aba(model, data, q2, dq2, te)
            _rk4_stage_torque(q, dq, dq2, a2, hh, tau, fv, fc, v_s, q3, dq3, te)
            a3 = aba(model, data, q3, dq3, te)
            _rk4_stage_torque(q, dq, dq3, a3, h, tau, fv, fc, v_s, q4, dq4, te)
            a4 = aba(model, data, q4, dq4, te)
        else:
            a1 = aba(model, data, q, dq, tau)
            _rk4_stage(q, dq, dq, a1, hh, q2, dq2)
            a2 = aba(model, data, q2, dq2, tau)
            _rk4_stage(q, dq, dq2, a2, hh, q3, dq3)
            a3 = aba(model, data, q3, dq3, tau)
            _rk4_stage(q, dq, dq3, a3, h, q4, dq4)
            a4 = aba(model, data, q4, dq4, tau)
        q_next = np.empty_like(q)
        dq_next = np.empty_like(q)
        _rk4_combine(q, dq, dq2, dq3, dq4, a1, a2, a3, a4, h, q_next, dq_next)
        return q_next, dq_next

    # -- variants (nominal models, parameter changes) -------------------------------------
    def _variant(self, model: Any, friction_scale: float) -> PinocchioPlant:
        plant = PinocchioPlant(
            model, friction_viscous=self.friction_viscous * friction_scale,
            friction_coulomb=self.friction_coulomb * friction_scale,
            coulomb_smooth_velocity=self.coulomb_smooth_velocity, tau_max=self.tau_max,
            gravity=True, payload_offset=self.payload_offset)
        if not self.gravity_on:
            plant.model.gravity = self._pin.Motion.Zero()
            plant.gravity_on = False
        plant.source = self.source
        plant._package_dirs = list(self._package_dirs)
        return plant

    def nominal_copy(self, scale: float = 1.0) -> PinocchioPlant:
        """A separate instance for a model-based controller's nominal model.

        Parameters
        ----------
        scale : float
            Factor (> 0) on every link's mass and rotational inertia and on the
            friction coefficients (1: an exact model; other values: a model mismatch).
            Rotor inertia (``model.armature``) is kept as it is.

        Raises
        ------
        ConfigError
            ``nominal_scale`` if ``scale`` is not a finite number > 0.
        """
        if not (np.isfinite(scale) and scale > 0):
            raise ConfigError("nominal_scale", scale, "a factor > 0")
        pin = self._pin
        model = pin.Model(self.model)
        for i in range(1, model.njoints):
            I = model.inertias[i]
            model.inertias[i] = pin.Inertia(I.mass * scale, I.lever, I.inertia * scale)
        return self._variant(model, scale)

    def changed(self, payload: float = 0.0, friction_scale: float = 1.0,
                payload_offset: ArrayLike | None = None) -> PinocchioPlant:
        """A new plant after a parameter change (this one is not modified).

        Parameters
        ----------
        payload : float
            Point mass (kg, >= 0) fixed to the last link.
        friction_scale : float
            Factor (>= 0) on the viscous and Coulomb coefficients.
        payload_offset : sequence of 3 float, optional
            Where the mass sits, m, in the last joint's frame; default the plant's
            ``payload_offset``.

        Raises
        ------
        ConfigError
            ``payload``, ``friction_scale`` or ``payload_offset`` out of range.
        """
        if not (np.isfinite(payload) and payload >= 0):
            raise ConfigError("payload", payload, "a mass >= 0 (kg)")
        if not (np.isfinite(friction_scale) and friction_scale >= 0):
            raise ConfigError("friction_scale", friction_scale, "a factor >= 0")
        offset = (self.payload_offset if payload_offset is None
                  else point3("payload_offset", payload_offset))
        pin = self._pin
        model = pin.Model(self.model)
        if payload:
            last = model.njoints - 1
            point = pin.Inertia(float(payload), offset, np.zeros((3, 3)))
            model.inertias[last] = model.inertias[last] + point
        return self._variant(model, friction_scale)

    # -- description -------------------------------------------------------------------
    @property
    def friction_model(self) -> str:
        """``"sign"`` (exact F_c sgn(q')) or ``"smooth"`` (F_c tanh(q' / v_s))."""
        return "sign" if self.coulomb_smooth_velocity is None else "smooth"

    def describe(self) -> dict[str, Any]:
        """JSON-able summary (infinite torque limits are written as None)."""
        pin = self._pin
        return {
            "class": type(self).__name__,
            "model": str(self.model.name),
            "source": self.source,
            "package_dirs": list(self._package_dirs),
            "n_joints": self.n_joints,
            "joint_names": list(self.joint_names),
            "friction_viscous": self.friction_viscous.tolist(),
            "friction_coulomb": self.friction_coulomb.tolist(),
            "friction_model": self.friction_model,
            "coulomb_smooth_velocity": self.coulomb_smooth_velocity,
            "tau_max": [float(x) if np.isfinite(x) else None for x in self.tau_max],
            "gravity": [float(x) for x in self.model.gravity.linear],
            "armature": [float(x) for x in self.model.armature],
            "total_mass": float(pin.computeTotalMass(self.model)),
        }

    def __repr__(self) -> str:
        return (f"PinocchioPlant({self.model.name!r}, n_joints={self.n_joints}, "
                f"friction_model={self.friction_model!r})")

    # -- compiled dynamics --------------------------------------------------------------
    def rigid_body_model(self) -> Any:
        """This plant's dynamics as the arrays the compiled closed loop integrates
        (:class:`nsmc.plants.rigid_body.RigidBodyModel`), or None where those kernels
        would not compute what this plant does (see
        :func:`nsmc.plants.rigid_body.from_pinocchio`); then runs use the Python engine."""
        from .rigid_body import from_pinocchio

        return from_pinocchio(self)
