"""Rigid-body dynamics of a fixed-base tree of 1-DOF joints, compiled (numba), for the
compiled closed loop of arms that are not the analytic two-link arm.

A :class:`RigidBodyModel` is a kinematic tree as three arrays, extracted from a
``pinocchio.Model`` (:func:`from_pinocchio`):

* ``topo`` (n, 2) int64: the parent body of each joint (-1: the base) and the joint
  type (:data:`REVOLUTE`, :data:`PRISMATIC`);
* ``body`` (n, :data:`NB`) float64: the joint's placement in its parent's frame
  (rotation, row-major, then translation), its unit axis, the body's 6x6 spatial
  inertia about the joint frame's origin (linear-angular order, Pinocchio's
  ``Inertia.matrix()``), the rotor inertia (``armature``), the viscous and Coulomb
  friction coefficients and the motion subspace S (6);
* ``glob`` (6,) float64: gravity (linear, m/s^2), the Coulomb smoothing velocity
  (<= 0: the exact sign), and two flags (any friction; any Coulomb friction).

On it the kernels here compute the same quantities as Pinocchio:

* :func:`rb_aba` -- forward dynamics q'' (Featherstone's articulated-body algorithm,
  Pinocchio's ``aba``, rotor inertia included);
* :func:`rb_crba` -- the joint-space inertia matrix M(q) (``crba``, both triangles);
* :func:`rb_bias` -- C(q, q') q' + g(q) + f(q') (``nonLinearEffects`` plus the
  friction of :class:`~nsmc.plants.pinocchio_plant.PinocchioPlant`);
* :func:`rb_rk4_step` -- one RK4 step of :meth:`PinocchioPlant.advance`, with the
  same friction arithmetic and the same stage and combination formulas.

The spatial algebra follows Pinocchio's conventions (motion = (linear, angular),
a joint's placement maps child coordinates to parent ones, base acceleration
-gravity), so each quantity is Pinocchio's to rounding: the operations are the same,
their order is not (Pinocchio's Eigen expressions), and the results differ by a few
units in the last place (tested against ``pinocchio.aba``, ``crba`` and ``rnea`` at
random states to 1e-12 relative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..compiled import kernel

REVOLUTE = 0
PRISMATIC = 1

# columns of ``body``
B_R = 0        # placement rotation, 9, row-major
B_P = 9        # placement translation, 3
B_AXIS = 12    # joint axis, 3
B_I = 15       # spatial inertia, 36, row-major
B_ARM = 51     # rotor inertia
B_FV = 52      # viscous friction
B_FC = 53      # Coulomb friction
B_S = 54       # motion subspace, 6
NB = 60

# entries of ``glob``
G_GRAVITY = 0  # 3
G_VS = 3       # Coulomb smoothing velocity (<= 0: exact sign)
G_FRICTION = 4  # 1.0 if any viscous or Coulomb coefficient is non-zero
G_COULOMB = 5  # 1.0 if any Coulomb coefficient is non-zero
NG = 6

# the joint types Pinocchio names, and their (type, fixed axis)
_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class RigidBodyModel:
    """A fixed-base tree of 1-DOF joints as arrays (module docstring)."""

    topo: np.ndarray
    body: np.ndarray
    glob: np.ndarray

    @property
    def n_joints(self) -> int:
        return int(self.topo.shape[0])


def _joint_kind(joint: Any) -> tuple[int, tuple[float, float, float]] | None:
    """(type, axis) of a Pinocchio joint model, or None for a joint not represented."""
    name = joint.shortname()
    if joint.nq != 1 or joint.nv != 1:
        return None
    for prefix, jtype in (("JointModelR", REVOLUTE), ("JointModelP", PRISMATIC)):
        tail = name[len(prefix):] if name.startswith(prefix) else None
        if tail in _AXES:
            return jtype, _AXES[tail]
    if name == "JointModelRevoluteUnaligned":
        return REVOLUTE, tuple(float(a) for a in joint.axis)  # type: ignore[return-value]
    if name == "JointModelPrismaticUnaligned":
        return PRISMATIC, tuple(float(a) for a in joint.axis)  # type: ignore[return-value]
    return None


def from_pinocchio(plant: Any) -> RigidBodyModel | None:
    """The :class:`RigidBodyModel` of a :class:`~nsmc.plants.pinocchio_plant.PinocchioPlant`,
    or None if the compiled kernels would not compute what the plant does: a joint
    other than a revolute or prismatic one of one coordinate, joints not in Pinocchio's
    order of coordinates, a gravity with an angular part, or a subclass that redefines
    the plant's dynamics."""
    from ..plants.pinocchio_plant import PinocchioPlant

    if not isinstance(plant, PinocchioPlant):
        return None
    for name in ("advance", "forward_dynamics", "mass_matrix_into", "bias_into",
                 "_friction_into"):
        if getattr(type(plant), name) is not getattr(PinocchioPlant, name):
            return None
    model = plant.model
    n = int(model.nv)
    if model.njoints - 1 != n or model.nq != n:
        return None
    topo = np.zeros((n, 2), dtype=np.int64)
    body = np.zeros((n, NB))
    for i in range(1, model.njoints):
        joint = model.joints[i]
        kind = _joint_kind(joint)
        if kind is None or joint.idx_q != i - 1 or joint.idx_v != i - 1:
            return None
        jtype, axis = kind
        b = i - 1
        topo[b, 0] = int(model.parents[i]) - 1
        topo[b, 1] = jtype
        placement = model.jointPlacements[i]
        body[b, B_R:B_R + 9] = np.asarray(placement.rotation, float).ravel()
        body[b, B_P:B_P + 3] = np.asarray(placement.translation, float)
        body[b, B_AXIS:B_AXIS + 3] = axis
        body[b, B_I:B_I + 36] = np.asarray(model.inertias[i].matrix(), float).ravel()
        body[b, B_ARM] = float(model.armature[b])
        body[b, B_FV] = float(plant.friction_viscous[b])
        body[b, B_FC] = float(plant.friction_coulomb[b])
        s = B_S + (3 if jtype == REVOLUTE else 0)
        body[b, s:s + 3] = axis
    gravity = model.gravity
    if np.any(np.asarray(gravity.angular, float) != 0.0):
        return None
    glob = np.zeros(NG)
    glob[G_GRAVITY:G_GRAVITY + 3] = np.asarray(gravity.linear, float)
    v_s = plant.coulomb_smooth_velocity
    glob[G_VS] = -1.0 if v_s is None else float(v_s)
    glob[G_FRICTION] = float(bool(plant._has_viscous or plant._has_coulomb))
    glob[G_COULOMB] = float(bool(plant._has_coulomb))
    return RigidBodyModel(topo, body, glob)


def rigid_body_model(plant: Any) -> RigidBodyModel | None:
    """The plant's :class:`RigidBodyModel` if it offers one (a ``rigid_body_model()``
    method returning it), else None: the capability the compiled loop needs."""
    get = getattr(plant, "rigid_body_model", None)
    if get is None or not callable(get):
        return None
    model = get()
    return model if isinstance(model, RigidBodyModel) else None


# --------------------------------------------------------------------------------------
# Workspace
# --------------------------------------------------------------------------------------
@kernel
def rb_workspace(n):
    """Scratch for the kernels of an n-joint tree (allocated once per run)."""
    return (np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros((n, 6)), np.zeros((n, 6)),
            np.zeros((n, 6, 6)), np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6)),
            np.zeros(n), np.zeros(n), np.zeros((6, 6)), np.zeros(6), np.zeros(6),
            np.zeros((6, 6)), np.zeros(6), np.zeros(6))


# --------------------------------------------------------------------------------------
# Spatial algebra (motion and force vectors in (linear, angular) order)
# --------------------------------------------------------------------------------------
@kernel
def _joint_placement(topo, body, i, qi, R, p):
    """R (3, 3), p (3,): joint i's frame in its parent's at coordinate qi (the
    placement times the joint's motion)."""
    ax = body[i, B_AXIS]
    ay = body[i, B_AXIS + 1]
    az = body[i, B_AXIS + 2]
    if topo[i, 1] == REVOLUTE:
        c = math.cos(qi)
        s = math.sin(qi)
        t = 1.0 - c
        J00 = c + t * ax * ax
        J01 = t * ax * ay - s * az
        J02 = t * ax * az + s * ay
        J10 = t * ax * ay + s * az
        J11 = c + t * ay * ay
        J12 = t * ay * az - s * ax
        J20 = t * ax * az - s * ay
        J21 = t * ay * az + s * ax
        J22 = c + t * az * az
        for r in range(3):
            a0 = body[i, B_R + 3 * r]
            a1 = body[i, B_R + 3 * r + 1]
            a2 = body[i, B_R + 3 * r + 2]
            R[r, 0] = a0 * J00 + a1 * J10 + a2 * J20
            R[r, 1] = a0 * J01 + a1 * J11 + a2 * J21
            R[r, 2] = a0 * J02 + a1 * J12 + a2 * J22
            p[r] = body[i, B_P + r]
    else:
        for r in range(3):
            a0 = body[i, B_R + 3 * r]
            a1 = body[i, B_R + 3 * r + 1]
            a2 = body[i, B_R + 3 * r + 2]
            R[r, 0] = a0
            R[r, 1] = a1
            R[r, 2] = a2
            p[r] = body[i, B_P + r] + (a0 * ax + a1 * ay + a2 * az) * qi


@kernel
def _motion_act_inv(R, p, m, out):
    """out = X^-1 m: a parent-frame motion in the child frame (R, p: child in parent)."""
    w0, w1, w2 = m[3], m[4], m[5]
    l0 = m[0] - (p[1] * w2 - p[2] * w1)
    l1 = m[1] - (p[2] * w0 - p[0] * w2)
    l2 = m[2] - (p[0] * w1 - p[1] * w0)
    for k in range(3):
        out[k] = R[0, k] * l0 + R[1, k] * l1 + R[2, k] * l2
        out[3 + k] = R[0, k] * w0 + R[1, k] * w1 + R[2, k] * w2


@kernel
def _force_act_add(R, p, f, out):
    """out += X* f: a child-frame force in the parent frame."""
    f0 = R[0, 0] * f[0] + R[0, 1] * f[1] + R[0, 2] * f[2]
    f1 = R[1, 0] * f[0] + R[1, 1] * f[1] + R[1, 2] * f[2]
    f2 = R[2, 0] * f[0] + R[2, 1] * f[1] + R[2, 2] * f[2]
    n0 = R[0, 0] * f[3] + R[0, 1] * f[4] + R[0, 2] * f[5]
    n1 = R[1, 0] * f[3] + R[1, 1] * f[4] + R[1, 2] * f[5]
    n2 = R[2, 0] * f[3] + R[2, 1] * f[4] + R[2, 2] * f[5]
    out[0] += f0
    out[1] += f1
    out[2] += f2
    out[3] += n0 + (p[1] * f2 - p[2] * f1)
    out[4] += n1 + (p[2] * f0 - p[0] * f2)
    out[5] += n2 + (p[0] * f1 - p[1] * f0)


@kernel
def _force_act(R, p, f, out):
    """out = X* f."""
    for k in range(6):
        out[k] = 0.0
    _force_act_add(R, p, f, out)


@kernel
def _inertia_act_add(R, p, I, tmp, col, res, out):
    """out += X* I X^-1 (a child-frame 6x6 inertia in the parent frame); tmp (6, 6),
    col, res (6,) scratch."""
    # tmp = (X* I)^T, column by column of I (I symmetric: X* I X*^T = X* (X* I)^T)
    for j in range(6):
        for k in range(6):
            col[k] = I[k, j]
        _force_act(R, p, col, res)
        for k in range(6):
            tmp[j, k] = res[k]
    for j in range(6):
        for k in range(6):
            col[k] = tmp[k, j]
        _force_act(R, p, col, res)
        for k in range(6):
            out[k, j] += res[k]


@kernel
def _motion_cross(a, b, out):
    """out = a x b (motion cross motion)."""
    out[0] = a[4] * b[2] - a[5] * b[1] + a[1] * b[5] - a[2] * b[4]
    out[1] = a[5] * b[0] - a[3] * b[2] + a[2] * b[3] - a[0] * b[5]
    out[2] = a[3] * b[1] - a[4] * b[0] + a[0] * b[4] - a[1] * b[3]
    out[3] = a[4] * b[5] - a[5] * b[4]
    out[4] = a[5] * b[3] - a[3] * b[5]
    out[5] = a[3] * b[4] - a[4] * b[3]


@kernel
def _force_cross(v, f, out):
    """out = v x* f (motion cross force)."""
    out[0] = v[4] * f[2] - v[5] * f[1]
    out[1] = v[5] * f[0] - v[3] * f[2]
    out[2] = v[3] * f[1] - v[4] * f[0]
    out[3] = v[4] * f[5] - v[5] * f[4] + v[1] * f[2] - v[2] * f[1]
    out[4] = v[5] * f[3] - v[3] * f[5] + v[2] * f[0] - v[0] * f[2]
    out[5] = v[3] * f[4] - v[4] * f[3] + v[0] * f[1] - v[1] * f[0]


@kernel
def _inertia_times(body, i, v, out):
    """out = I_i v (the body's spatial inertia)."""
    for r in range(6):
        acc = 0.0
        for k in range(6):
            acc += body[i, B_I + 6 * r + k] * v[k]
        out[r] = acc


# --------------------------------------------------------------------------------------
# The algorithms
# --------------------------------------------------------------------------------------
@kernel
def _forward_kinematics(topo, body, glob, q, dq, with_gravity, ws):
    """Placements, velocities v_i and velocity-product accelerations c_i = v_i x S qd_i
    of every body; a_i = X^-1 a_parent + c_i (a_base = -gravity) if with_gravity."""
    Rw, pw, v, c, IA, pA, U, a, D, u, T6, t6, s6, T6b, col, res = ws
    n = topo.shape[0]
    for i in range(n):
        _joint_placement(topo, body, i, q[i], Rw[i], pw[i])
        par = topo[i, 0]
        if par >= 0:
            _motion_act_inv(Rw[i], pw[i], v[par], v[i])
        else:
            for k in range(6):
                v[i, k] = 0.0
        for k in range(6):
            s6[k] = body[i, B_S + k] * dq[i]
            v[i, k] += s6[k]
        _motion_cross(v[i], s6, c[i])
        if with_gravity:
            if par >= 0:
                _motion_act_inv(Rw[i], pw[i], a[par], a[i])
            else:
                for k in range(3):
                    t6[k] = -glob[G_GRAVITY + k]
                    t6[3 + k] = 0.0
                _motion_act_inv(Rw[i], pw[i], t6, a[i])
            for k in range(6):
                a[i, k] += c[i, k]


@kernel
def rb_aba(topo, body, glob, q, dq, tau, ddq, ws):
    """ddq = q'' of the tree at (q, q') under joint torques tau (no friction: the
    caller subtracts it), Featherstone's articulated-body algorithm."""
    Rw, pw, v, c, IA, pA, U, a, D, u, T6, t6, s6, T6b, col, res = ws
    n = topo.shape[0]
    _forward_kinematics(topo, body, glob, q, dq, False, ws)
    for i in range(n):
        for r in range(6):
            for k in range(6):
                IA[i, r, k] = body[i, B_I + 6 * r + k]
        _inertia_times(body, i, v[i], t6)
        _force_cross(v[i], t6, pA[i])
    for i in range(n - 1, -1, -1):
        d = 0.0
        sp = 0.0
        for r in range(6):
            acc = 0.0
            for k in range(6):
                acc += IA[i, r, k] * body[i, B_S + k]
            U[i, r] = acc
        for k in range(6):
            d += body[i, B_S + k] * U[i, k]
            sp += body[i, B_S + k] * pA[i, k]
        D[i] = d + body[i, B_ARM]
        u[i] = tau[i] - sp
        par = topo[i, 0]
        if par >= 0:
            Dinv = 1.0 / D[i]
            for r in range(6):
                for k in range(6):
                    T6[r, k] = IA[i, r, k] - U[i, r] * Dinv * U[i, k]
            uD = u[i] * Dinv
            for r in range(6):
                acc = pA[i, r] + U[i, r] * uD
                for k in range(6):
                    acc += T6[r, k] * c[i, k]
                t6[r] = acc
            _inertia_act_add(Rw[i], pw[i], T6, T6b, col, res, IA[par])
            _force_act_add(Rw[i], pw[i], t6, pA[par])
    for i in range(n):
        par = topo[i, 0]
        if par >= 0:
            _motion_act_inv(Rw[i], pw[i], a[par], a[i])
        else:
            for k in range(3):
                t6[k] = -glob[G_GRAVITY + k]
                t6[3 + k] = 0.0
            _motion_act_inv(Rw[i], pw[i], t6, a[i])
        ua = 0.0
        for k in range(6):
            a[i, k] += c[i, k]
            ua += U[i, k] * a[i, k]
        ddq[i] = (u[i] - ua) / D[i]
        for k in range(6):
            a[i, k] += body[i, B_S + k] * ddq[i]


@kernel
def rb_nonlinear(topo, body, glob, q, dq, h, ws):
    """h = C(q, q') q' + g(q) (recursive Newton-Euler at zero acceleration, Pinocchio's
    ``nonLinearEffects``; no friction)."""
    Rw, pw, v, c, IA, pA, U, a, D, u, T6, t6, s6, T6b, col, res = ws
    n = topo.shape[0]
    _forward_kinematics(topo, body, glob, q, dq, True, ws)
    for i in range(n):
        _inertia_times(body, i, a[i], pA[i])
        _inertia_times(body, i, v[i], t6)
        _force_cross(v[i], t6, s6)
        for k in range(6):
            pA[i, k] += s6[k]
    for i in range(n - 1, -1, -1):
        acc = 0.0
        for k in range(6):
            acc += body[i, B_S + k] * pA[i, k]
        h[i] = acc
        par = topo[i, 0]
        if par >= 0:
            _force_act_add(Rw[i], pw[i], pA[i], pA[par])


@kernel
def rb_friction(body, glob, i, v):
    """F_v,i v + F_c,i sgn(v) (or tanh(v / v_s)) with the plant's own arithmetic."""
    f = body[i, B_FV] * v
    if glob[G_COULOMB] != 0.0:
        v_s = glob[G_VS]
        if v_s > 0.0:
            s = np.tanh(v / v_s)
        else:
            s = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else (0.0 if v == 0.0 else v))
        f += s * body[i, B_FC]
    return f


@kernel
def rb_bias(topo, body, glob, q, dq, h, ws):
    """h = C(q, q') q' + g(q) + f(q'), as :meth:`PinocchioPlant.bias_into`."""
    rb_nonlinear(topo, body, glob, q, dq, h, ws)
    for i in range(topo.shape[0]):
        h[i] += rb_friction(body, glob, i, dq[i])


@kernel
def rb_crba(topo, body, glob, q, M, ws):
    """M = M(q), the joint-space inertia matrix (composite-rigid-body algorithm, rotor
    inertia on the diagonal), both triangles."""
    Rw, pw, v, c, IA, pA, U, a, D, u, T6, t6, s6, T6b, col, res = ws
    n = topo.shape[0]
    for i in range(n):
        _joint_placement(topo, body, i, q[i], Rw[i], pw[i])
        for r in range(6):
            for k in range(6):
                IA[i, r, k] = body[i, B_I + 6 * r + k]
    for i in range(n - 1, -1, -1):
        for r in range(6):
            acc = 0.0
            for k in range(6):
                acc += IA[i, r, k] * body[i, B_S + k]
            t6[r] = acc
        d = 0.0
        for k in range(6):
            d += body[i, B_S + k] * t6[k]
        M[i, i] = d + body[i, B_ARM]
        j = i
        while topo[j, 0] >= 0:
            _force_act(Rw[j], pw[j], t6, s6)
            for k in range(6):
                t6[k] = s6[k]
            j = topo[j, 0]
            d = 0.0
            for k in range(6):
                d += body[j, B_S + k] * t6[k]
            M[j, i] = d
            M[i, j] = d
        par = topo[i, 0]
        if par >= 0:
            _inertia_act_add(Rw[i], pw[i], IA[i], T6, col, res, IA[par])


@kernel
def _effective_torque(topo, body, glob, tau, dq, out):
    """out = tau - F_v q' - F_c sgn(q') (or tanh), :func:`pinocchio_plant._effective_torque`;
    tau itself when the plant has no friction (as the plant then passes it)."""
    if glob[G_FRICTION] == 0.0:
        for i in range(tau.shape[0]):
            out[i] = tau[i]
        return
    v_s = glob[G_VS]
    for i in range(tau.shape[0]):
        v = dq[i]
        if v_s > 0.0:
            cc = body[i, B_FC] * np.tanh(v / v_s)
        else:
            cc = body[i, B_FC] * (1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0))
        out[i] = tau[i] - body[i, B_FV] * v - cc


@kernel
def rb_rk4_step(topo, body, glob, x, tau, h, rk, ws):
    """x = [q, q'] advanced in place by one classical RK4 step of length h with tau
    held, the arithmetic of :meth:`PinocchioPlant.advance`; rk (11, n) scratch."""
    n = topo.shape[0]
    q = x[:n]
    dq = x[n:]
    q2, dq2, q3, dq3, q4, dq4, a1, a2, a3, a4, te = (rk[0], rk[1], rk[2], rk[3], rk[4],
                                                     rk[5], rk[6], rk[7], rk[8], rk[9],
                                                     rk[10])
    hh = 0.5 * h
    _effective_torque(topo, body, glob, tau, dq, te)
    rb_aba(topo, body, glob, q, dq, te, a1, ws)
    for i in range(n):
        q2[i] = q[i] + hh * dq[i]
        dq2[i] = dq[i] + hh * a1[i]
    _effective_torque(topo, body, glob, tau, dq2, te)
    rb_aba(topo, body, glob, q2, dq2, te, a2, ws)
    for i in range(n):
        q3[i] = q[i] + hh * dq2[i]
        dq3[i] = dq[i] + hh * a2[i]
    _effective_torque(topo, body, glob, tau, dq3, te)
    rb_aba(topo, body, glob, q3, dq3, te, a3, ws)
    for i in range(n):
        q4[i] = q[i] + h * dq3[i]
        dq4[i] = dq[i] + h * a3[i]
    _effective_torque(topo, body, glob, tau, dq4, te)
    rb_aba(topo, body, glob, q4, dq4, te, a4, ws)
    k = h / 6.0
    for i in range(n):
        qn = q[i] + k * (dq[i] + 2.0 * dq2[i] + 2.0 * dq3[i] + dq4[i])
        dqn = dq[i] + k * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])
        q[i] = qn
        dq[i] = dqn
