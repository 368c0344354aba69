"""Rigid-body dynamics of a fixed-base tree of 1-DOF joints, compiled (numba), for the
compiled closed loop of arms that are not the analytic two-link arm
(:mod:`nsmc.sim.rigid_loop`).

A :class:`RigidBodyModel` is a kinematic tree as three arrays, extracted from a
``pinocchio.Model`` (:func:`from_pinocchio`):

* ``topo`` (n, 3) int64: the parent body of each joint (-1: the base), the joint
  type (:data:`REVOLUTE`, :data:`PRISMATIC`) and, for a joint along a coordinate axis,
  the one non-zero entry of its motion subspace S (else -1);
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
        return REVOLUTE, tuple(float(a) for a in joint.extract().axis)  # type: ignore[return-value]
    if name == "JointModelPrismaticUnaligned":
        return PRISMATIC, tuple(float(a) for a in joint.extract().axis)  # type: ignore[return-value]
    return None


def from_pinocchio(plant: Any) -> RigidBodyModel | None:
    """The :class:`RigidBodyModel` of a :class:`~nsmc.plants.pinocchio_plant.PinocchioPlant`,
    or None if the compiled kernels would not compute what the plant does: a joint
    other than a revolute or prismatic one of one coordinate, joints not in Pinocchio's
    order of coordinates, a gravity with an angular part, or a subclass that redefines
    the plant's dynamics."""
    # the class that offers the arrays: a subclass that redefines its dynamics (and not
    # rigid_body_model with them) would not be what the arrays describe
    owner = next((c for c in type(plant).__mro__ if "rigid_body_model" in vars(c)), None)
    if owner is None:
        return None
    for name in ("advance", "forward_dynamics", "mass_matrix_into", "bias_into",
                 "_friction_into"):
        if getattr(type(plant), name, None) is not getattr(owner, name, None):
            return None
    model = plant.model
    n = int(model.nv)
    if model.njoints - 1 != n or model.nq != n:
        return None
    topo = np.zeros((n, 3), dtype=np.int64)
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
        s = 3 if jtype == REVOLUTE else 0
        body[b, B_S + s:B_S + s + 3] = axis
        nonzero = [k for k in range(3) if axis[k] != 0.0]
        topo[b, 2] = s + nonzero[0] if len(nonzero) == 1 and axis[nonzero[0]] == 1.0 else -1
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
    """Scratch for the kernels of an n-joint tree (allocated once per run): placements
    R (n, 9) and p (n, 3), velocities v, velocity-product accelerations c, accelerations
    a, bias forces pA, U = IA S (n, 6 each), articulated inertias IA (n, 6, 6), D and u
    (n,), and a 6x6, a 6x6 and a (1, 6) scratch."""
    return (np.zeros((n, 9)), np.zeros((n, 3)), np.zeros((n, 6)), np.zeros((n, 6)),
            np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6)), np.zeros((n, 6, 6)),
            np.zeros(n), np.zeros(n), np.zeros((6, 6)), np.zeros((6, 6)), np.zeros((1, 6)))


# --------------------------------------------------------------------------------------
# Spatial algebra (motion and force vectors in (linear, angular) order). The helpers
# take whole arrays and row indices (no views: a view costs reference counting in
# the inner loops).
# --------------------------------------------------------------------------------------
@kernel
def _joint_placement(topo, body, i, qi, R, p):
    """R[i] (9, row-major), p[i] (3): joint i's frame in its parent's at coordinate qi
    (the placement times the joint's motion)."""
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
            R[i, 3 * r] = a0 * J00 + a1 * J10 + a2 * J20
            R[i, 3 * r + 1] = a0 * J01 + a1 * J11 + a2 * J21
            R[i, 3 * r + 2] = a0 * J02 + a1 * J12 + a2 * J22
            p[i, r] = body[i, B_P + r]
    else:
        for r in range(3):
            a0 = body[i, B_R + 3 * r]
            a1 = body[i, B_R + 3 * r + 1]
            a2 = body[i, B_R + 3 * r + 2]
            R[i, 3 * r] = a0
            R[i, 3 * r + 1] = a1
            R[i, 3 * r + 2] = a2
            p[i, r] = body[i, B_P + r] + (a0 * ax + a1 * ay + a2 * az) * qi


@kernel
def _motion_act_inv(R, p, i, src, s, dst, d):
    """dst[d] = X_i^-1 src[s]: a parent-frame motion in joint i's frame."""
    w0 = src[s, 3]
    w1 = src[s, 4]
    w2 = src[s, 5]
    l0 = src[s, 0] - (p[i, 1] * w2 - p[i, 2] * w1)
    l1 = src[s, 1] - (p[i, 2] * w0 - p[i, 0] * w2)
    l2 = src[s, 2] - (p[i, 0] * w1 - p[i, 1] * w0)
    for k in range(3):
        r0 = R[i, k]
        r1 = R[i, 3 + k]
        r2 = R[i, 6 + k]
        dst[d, k] = r0 * l0 + r1 * l1 + r2 * l2
        dst[d, 3 + k] = r0 * w0 + r1 * w1 + r2 * w2


@kernel
def _force_act_add(R, p, i, src, s, dst, d):
    """dst[d] += X_i* src[s]: a force in joint i's frame in its parent's frame."""
    f0 = src[s, 0]
    f1 = src[s, 1]
    f2 = src[s, 2]
    g0 = R[i, 0] * f0 + R[i, 1] * f1 + R[i, 2] * f2
    g1 = R[i, 3] * f0 + R[i, 4] * f1 + R[i, 5] * f2
    g2 = R[i, 6] * f0 + R[i, 7] * f1 + R[i, 8] * f2
    f3 = src[s, 3]
    f4 = src[s, 4]
    f5 = src[s, 5]
    dst[d, 0] += g0
    dst[d, 1] += g1
    dst[d, 2] += g2
    dst[d, 3] += R[i, 0] * f3 + R[i, 1] * f4 + R[i, 2] * f5 + (p[i, 1] * g2 - p[i, 2] * g1)
    dst[d, 4] += R[i, 3] * f3 + R[i, 4] * f4 + R[i, 5] * f5 + (p[i, 2] * g0 - p[i, 0] * g2)
    dst[d, 5] += R[i, 6] * f3 + R[i, 7] * f4 + R[i, 8] * f5 + (p[i, 0] * g1 - p[i, 1] * g0)


@kernel
def _inertia_act_add(R, p, i, I, tmp, dst, d):
    """dst[d] += X_i* I X_i^-1: a symmetric 6x6 inertia I (6, 6) in joint i's frame in
    its parent's frame; tmp (6, 6) scratch. As X* I X*^T = X* (X* I)^T for a symmetric
    I, both passes transform columns as forces."""
    r00 = R[i, 0]
    r01 = R[i, 1]
    r02 = R[i, 2]
    r10 = R[i, 3]
    r11 = R[i, 4]
    r12 = R[i, 5]
    r20 = R[i, 6]
    r21 = R[i, 7]
    r22 = R[i, 8]
    p0 = p[i, 0]
    p1 = p[i, 1]
    p2 = p[i, 2]
    for j in range(6):  # tmp[j] = X* I[:, j]
        f0 = I[0, j]
        f1 = I[1, j]
        f2 = I[2, j]
        g0 = r00 * f0 + r01 * f1 + r02 * f2
        g1 = r10 * f0 + r11 * f1 + r12 * f2
        g2 = r20 * f0 + r21 * f1 + r22 * f2
        f3 = I[3, j]
        f4 = I[4, j]
        f5 = I[5, j]
        tmp[j, 0] = g0
        tmp[j, 1] = g1
        tmp[j, 2] = g2
        tmp[j, 3] = r00 * f3 + r01 * f4 + r02 * f5 + (p1 * g2 - p2 * g1)
        tmp[j, 4] = r10 * f3 + r11 * f4 + r12 * f5 + (p2 * g0 - p0 * g2)
        tmp[j, 5] = r20 * f3 + r21 * f4 + r22 * f5 + (p0 * g1 - p1 * g0)
    for j in range(6):  # dst[:, j] += X* tmp[:, j]
        f0 = tmp[0, j]
        f1 = tmp[1, j]
        f2 = tmp[2, j]
        g0 = r00 * f0 + r01 * f1 + r02 * f2
        g1 = r10 * f0 + r11 * f1 + r12 * f2
        g2 = r20 * f0 + r21 * f1 + r22 * f2
        f3 = tmp[3, j]
        f4 = tmp[4, j]
        f5 = tmp[5, j]
        dst[d, 0, j] += g0
        dst[d, 1, j] += g1
        dst[d, 2, j] += g2
        dst[d, 3, j] += r00 * f3 + r01 * f4 + r02 * f5 + (p1 * g2 - p2 * g1)
        dst[d, 4, j] += r10 * f3 + r11 * f4 + r12 * f5 + (p2 * g0 - p0 * g2)
        dst[d, 5, j] += r20 * f3 + r21 * f4 + r22 * f5 + (p0 * g1 - p1 * g0)


@kernel
def _force_cross_inertia(body, i, v, s, a, sa, out, d):
    """out[d] = I_i a[sa] + v[s] x* (I_i v[s]) (with a = None-like sa < 0: only the
    velocity-product term)."""
    y0 = 0.0
    y1 = 0.0
    y2 = 0.0
    y3 = 0.0
    y4 = 0.0
    y5 = 0.0
    for k in range(6):
        vk = v[s, k]
        y0 += body[i, B_I + k] * vk
        y1 += body[i, B_I + 6 + k] * vk
        y2 += body[i, B_I + 12 + k] * vk
        y3 += body[i, B_I + 18 + k] * vk
        y4 += body[i, B_I + 24 + k] * vk
        y5 += body[i, B_I + 30 + k] * vk
    v0 = v[s, 0]
    v1 = v[s, 1]
    v2 = v[s, 2]
    v3 = v[s, 3]
    v4 = v[s, 4]
    v5 = v[s, 5]
    out[d, 0] = v4 * y2 - v5 * y1
    out[d, 1] = v5 * y0 - v3 * y2
    out[d, 2] = v3 * y1 - v4 * y0
    out[d, 3] = v4 * y5 - v5 * y4 + v1 * y2 - v2 * y1
    out[d, 4] = v5 * y3 - v3 * y5 + v2 * y0 - v0 * y2
    out[d, 5] = v3 * y4 - v4 * y3 + v0 * y1 - v1 * y0
    if sa >= 0:
        for r in range(6):
            acc = 0.0
            for k in range(6):
                acc += body[i, B_I + 6 * r + k] * a[sa, k]
            out[d, r] += acc


# --------------------------------------------------------------------------------------
# The algorithms
# --------------------------------------------------------------------------------------
@kernel
def _forward_kinematics(topo, body, glob, q, dq, with_gravity, ws):
    """Placements, velocities v_i and velocity-product accelerations c_i = v_i x S qd_i
    of every body; a_i = X^-1 a_parent + c_i (a_base = -gravity) if with_gravity."""
    R, p, v, c, a, pA, U, IA, D, u, T6, T6b, g6 = ws
    n = topo.shape[0]
    if with_gravity:
        for k in range(3):
            g6[0, k] = -glob[G_GRAVITY + k]
            g6[0, 3 + k] = 0.0
    for i in range(n):
        _joint_placement(topo, body, i, q[i], R, p)
        par = topo[i, 0]
        if par >= 0:
            _motion_act_inv(R, p, i, v, par, v, i)
        else:
            for k in range(6):
                v[i, k] = 0.0
        w = dq[i]
        si = topo[i, 2]
        if si >= 0:  # S = e_si: c = v x (e_si w)
            v[i, si] += w
            if si >= 3:  # revolute about axis si - 3
                e = si - 3
                e1 = (e + 1) % 3
                e2 = (e + 2) % 3
                # (w e) x (v_lin, v_ang): linear v_lin x (w e) ... written out
                c[i, e] = 0.0
                c[i, e1] = v[i, e2] * w
                c[i, e2] = -v[i, e1] * w
                c[i, 3 + e] = 0.0
                c[i, 3 + e1] = v[i, 3 + e2] * w
                c[i, 3 + e2] = -v[i, 3 + e1] * w
            else:  # prismatic along si: c = (w_ang x e_si w, 0)
                e = si
                e1 = (e + 1) % 3
                e2 = (e + 2) % 3
                c[i, e] = 0.0
                c[i, e1] = v[i, 3 + e2] * w
                c[i, e2] = -v[i, 3 + e1] * w
                c[i, 3] = 0.0
                c[i, 4] = 0.0
                c[i, 5] = 0.0
        else:
            s0 = body[i, B_S] * w
            s1 = body[i, B_S + 1] * w
            s2 = body[i, B_S + 2] * w
            s3 = body[i, B_S + 3] * w
            s4 = body[i, B_S + 4] * w
            s5 = body[i, B_S + 5] * w
            v[i, 0] += s0
            v[i, 1] += s1
            v[i, 2] += s2
            v[i, 3] += s3
            v[i, 4] += s4
            v[i, 5] += s5
            c[i, 0] = v[i, 4] * s2 - v[i, 5] * s1 + v[i, 1] * s5 - v[i, 2] * s4
            c[i, 1] = v[i, 5] * s0 - v[i, 3] * s2 + v[i, 2] * s3 - v[i, 0] * s5
            c[i, 2] = v[i, 3] * s1 - v[i, 4] * s0 + v[i, 0] * s4 - v[i, 1] * s3
            c[i, 3] = v[i, 4] * s5 - v[i, 5] * s4
            c[i, 4] = v[i, 5] * s3 - v[i, 3] * s5
            c[i, 5] = v[i, 3] * s4 - v[i, 4] * s3
        if with_gravity:
            if par >= 0:
                _motion_act_inv(R, p, i, a, par, a, i)
            else:
                _motion_act_inv(R, p, i, g6, 0, a, i)
            for k in range(6):
                a[i, k] += c[i, k]


@kernel
def _s_dot(topo, body, i, x, s):
    """S_i . x[s]."""
    si = topo[i, 2]
    if si >= 0:
        return x[s, si]
    acc = 0.0
    for k in range(6):
        acc += body[i, B_S + k] * x[s, k]
    return acc


@kernel
def rb_aba(topo, body, glob, q, dq, tau, ddq, ws):
    """ddq = q'' of the tree at (q, q') under joint torques tau (no friction: the
    caller subtracts it), Featherstone's articulated-body algorithm."""
    R, p, v, c, a, pA, U, IA, D, u, T6, T6b, g6 = ws
    n = topo.shape[0]
    _forward_kinematics(topo, body, glob, q, dq, False, ws)
    for i in range(n):
        for r in range(6):
            for k in range(6):
                IA[i, r, k] = body[i, B_I + 6 * r + k]
        _force_cross_inertia(body, i, v, i, a, -1, pA, i)
    for i in range(n - 1, -1, -1):
        si = topo[i, 2]
        if si >= 0:
            for r in range(6):
                U[i, r] = IA[i, r, si]
        else:
            for r in range(6):
                acc = 0.0
                for k in range(6):
                    acc += IA[i, r, k] * body[i, B_S + k]
                U[i, r] = acc
        D[i] = _s_dot(topo, body, i, U, i) + body[i, B_ARM]
        u[i] = tau[i] - _s_dot(topo, body, i, pA, i)
        par = topo[i, 0]
        if par >= 0:
            Dinv = 1.0 / D[i]
            uD = u[i] * Dinv
            for r in range(6):
                UDr = U[i, r] * Dinv
                for k in range(6):
                    T6[r, k] = IA[i, r, k] - UDr * U[i, k]
            for r in range(6):
                acc = pA[i, r] + U[i, r] * uD
                for k in range(6):
                    acc += T6[r, k] * c[i, k]
                g6[0, r] = acc
            _inertia_act_add(R, p, i, T6, T6b, IA, par)
            _force_act_add(R, p, i, g6, 0, pA, par)
    for k in range(3):
        g6[0, k] = -glob[G_GRAVITY + k]
        g6[0, 3 + k] = 0.0
    for i in range(n):
        par = topo[i, 0]
        if par >= 0:
            _motion_act_inv(R, p, i, a, par, a, i)
        else:
            _motion_act_inv(R, p, i, g6, 0, a, i)
        ua = 0.0
        for k in range(6):
            a[i, k] += c[i, k]
            ua += U[i, k] * a[i, k]
        qdd = (u[i] - ua) / D[i]
        ddq[i] = qdd
        si = topo[i, 2]
        if si >= 0:
            a[i, si] += qdd
        else:
            for k in range(6):
                a[i, k] += body[i, B_S + k] * qdd


@kernel
def rb_nonlinear(topo, body, glob, q, dq, h, ws):
    """h = C(q, q') q' + g(q) (recursive Newton-Euler at zero acceleration, Pinocchio's
    ``nonLinearEffects``; no friction)."""
    R, p, v, c, a, pA, U, IA, D, u, T6, T6b, g6 = ws
    n = topo.shape[0]
    _forward_kinematics(topo, body, glob, q, dq, True, ws)
    for i in range(n):
        _force_cross_inertia(body, i, v, i, a, i, pA, i)
    for i in range(n - 1, -1, -1):
        h[i] = _s_dot(topo, body, i, pA, i)
        par = topo[i, 0]
        if par >= 0:
            _force_act_add(R, p, i, pA, i, pA, par)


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
    R, p, v, c, a, pA, U, IA, D, u, T6, T6b, g6 = ws
    n = topo.shape[0]
    for i in range(n):
        _joint_placement(topo, body, i, q[i], R, p)
        for r in range(6):
            for k in range(6):
                IA[i, r, k] = body[i, B_I + 6 * r + k]
    for i in range(n - 1, -1, -1):
        si = topo[i, 2]
        for r in range(6):  # U[i] = F = Ycrb_i S_i
            if si >= 0:
                U[i, r] = IA[i, r, si]
            else:
                acc = 0.0
                for k in range(6):
                    acc += IA[i, r, k] * body[i, B_S + k]
                U[i, r] = acc
        M[i, i] = _s_dot(topo, body, i, U, i) + body[i, B_ARM]
        for k in range(6):
            g6[0, k] = U[i, k]
        j = i
        while topo[j, 0] >= 0:
            for k in range(6):
                pA[0, k] = 0.0
            _force_act_add(R, p, j, g6, 0, pA, 0)
            for k in range(6):
                g6[0, k] = pA[0, k]
            j = topo[j, 0]
            d = _s_dot(topo, body, j, g6, 0)
            M[j, i] = d
            M[i, j] = d
        par = topo[i, 0]
        if par >= 0:
            for r in range(6):
                for k in range(6):
                    T6[r, k] = IA[i, r, k]
            _inertia_act_add(R, p, i, T6, T6b, IA, par)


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
    q2 = rk[0]
    dq2 = rk[1]
    q3 = rk[2]
    dq3 = rk[3]
    q4 = rk[4]
    dq4 = rk[5]
    a1 = rk[6]
    a2 = rk[7]
    a3 = rk[8]
    a4 = rk[9]
    te = rk[10]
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
