"""The paper's plant: a two-link direct-drive arm, in closed form.

    M(q) q'' + C(q, q') q' + f(q') + g(q) = tau                            (43)

    M11 = p1 + 2 p3 cos q2 + 2 p4 sin q2,  M12 = p2 + p3 cos q2 + p4 sin q2,  M22 = p2
    C   = h(q2) [[-q2', -(q1' + q2')], [q1', 0]],  h = p3 sin q2 - p4 cos q2
                                                         (Christoffel form)
    f   = F_v q' + F_c sgn(q')                           (viscous + Coulomb)
    g   = [g1c cos q1 + g1s sin q1 + g2(q), g2(q)],
    g2  = g2c cos(q1 + q2) + g2s sin(q1 + q2)           (gravity in the arm's plane)

The paper's arm is horizontal (g = 0) with link 2's centre of mass on the link's axis
(p4 = 0); both terms default to zero and the kernels skip them then, so such an arm's
arithmetic is exactly that of (43) without them. p4 is the coupling of a centre of mass
off link 2's axis (Slotine & Li's a4). Gravity is given physically
(:class:`TwoLinkArmParams` ``gravity``, ``mass_moment1``, ``mass_moment2``): for a
gravity vector (g_x, g_y) in the base frame (x along link 1 at q1 = 0) and a link's
first mass moment (m_x, m_y) in its own frame, that link's term is
A cos(angle) + B sin(angle) with A = g_x m_y - g_y m_x, B = g_x m_x + g_y m_y
(g1c, g1s from link 1, g2c, g2s from link 2), the derivative of the potential energy
A sin(angle) - B cos(angle). The compiled kernels below work on
a flat float64 parameter vector (layout ``_P_*``; the torque limits, which the
simulator reads, are public as :data:`TAU_MAX_OFFSET` and :func:`arm_tau_max`) so that
the closed-loop simulator and model-based controllers can call them from numba code;
:class:`TwoLinkArm` is the Python face of the same functions.

Coulomb friction has two named forms (``friction_model``):

``"karnopp"`` (exact sign with a stiction band)
    Outside |q_i'| <= ``stiction_velocity`` the friction is F_c,i sign(q_i'). Inside the
    band it opposes the net torque on the joint, tau_i - (C q')_i, up to F_c,i (Karnopp's
    model, applied joint by joint), so a joint at rest stays at rest until the torque
    on it exceeds the breakaway level. As in Karnopp's model the state is not reset:
    a joint that sticks keeps its small in-band velocity (|q_i'| <= stiction_velocity),
    i.e. it may creep at up to that speed while stuck.
``"smooth"``
    F_c,i tanh(q_i' / ``smooth_velocity``): differentiable, for gradient-based work.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from numba import njit

from ..errors import ConfigError
from .base import FloatArray, PlantBase, joint_names_or_default

#: Joint names of :meth:`TwoLinkArm.paper` (the paper's wording); other arms get
#: ``"joint1"``, ``"joint2"`` unless named.
PAPER_JOINT_NAMES = ("base", "elbow")

# Layout of the flat parameter vector used by the kernels.
_P_P1, _P_P2, _P_P3 = 0, 1, 2
_P_FV = 3  # two entries
_P_FC = 5  # two entries
_P_FRICTION_MODE = 7  # 0 karnopp, 1 smooth
_P_V_STICTION = 8
_P_V_SMOOTH = 9
_P_TAU_MAX = 10  # two entries
_P_P4 = 12  # link 2's centre of mass off its axis; 0 skips its terms
_P_GRAVITY = 13  # 1.0 when any gravity coefficient is nonzero, else 0 (terms skipped)
_P_G1C, _P_G1S, _P_G2C, _P_G2S = 14, 15, 16, 17  # gravity coefficients, N m
N_ARM_PARAMS = 18

#: Offset of the two torque limits U_max (N m) in the flat parameter vector p
#: (:meth:`TwoLinkArmParams.to_array`): ``p[TAU_MAX_OFFSET:TAU_MAX_OFFSET + 2]``.
TAU_MAX_OFFSET = _P_TAU_MAX

FRICTION_MODELS = ("karnopp", "smooth")

# error_model="numpy": a float division by zero yields inf/nan (which the simulator
# reports as divergence) instead of raising, so no zero test guards each division.


@njit(cache=True, error_model="numpy")
def arm_tau_max(p):
    """The torque limits U_max (N m) in the flat parameter vector p: a view, shape (2,)."""
    return p[_P_TAU_MAX:_P_TAU_MAX + 2]


@njit(cache=True, inline="always", error_model="numpy")
def _params(p):
    """The flat parameter vector p as a tuple of its N_ARM_PARAMS numbers. The RK4 step
    reads the parameters from it: a tuple is a value, while each inlined use of the
    array p takes and drops a reference count (an atomic update) around the calls."""
    return (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11],
            p[12], p[13], p[14], p[15], p[16], p[17])


@njit(cache=True, inline="always", error_model="numpy")
def _inertia_sc(p, c2, s2):
    """(M11, M12, M22) from c2 = cos q2 and s2 = sin q2 (read only where p4 != 0)."""
    m11 = p[_P_P1] + 2.0 * p[_P_P3] * c2
    m12 = p[_P_P2] + p[_P_P3] * c2
    if p[_P_P4] != 0.0:
        m11 += 2.0 * p[_P_P4] * s2
        m12 += p[_P_P4] * s2
    return m11, m12, p[_P_P2]


@njit(cache=True, inline="always", error_model="numpy")
def _inertia(p, q1):
    """(M11, M12, M22) at elbow angle q1 (the p4 terms only where p4 != 0)."""
    c2 = math.cos(q1)
    s2 = math.sin(q1) if p[_P_P4] != 0.0 else 0.0
    return _inertia_sc(p, c2, s2)


@njit(cache=True, inline="always", error_model="numpy")
def _coriolis_h_sc(p, s2, c2):
    """h(q2) = p3 sin q2 - p4 cos q2 from s2 = sin q2 and c2 = cos q2 (read only where
    p4 != 0)."""
    s = p[_P_P3] * s2
    if p[_P_P4] != 0.0:
        s -= p[_P_P4] * c2
    return s


@njit(cache=True, inline="always", error_model="numpy")
def _coriolis_h(p, q1):
    """h(q2) = p3 sin q2 - p4 cos q2 = -dM12/dq2 (the p4 term only where p4 != 0)."""
    s2 = math.sin(q1)
    c2 = math.cos(q1) if p[_P_P4] != 0.0 else 0.0
    return _coriolis_h_sc(p, s2, c2)


@njit(cache=True, inline="always", error_model="numpy")
def _gravity(p, q0, q1):
    """(g1, g2), N m, at (q0, q1); call only where p[_P_GRAVITY] != 0."""
    a12 = q0 + q1
    g2 = p[_P_G2C] * math.cos(a12) + p[_P_G2S] * math.sin(a12)
    return p[_P_G1C] * math.cos(q0) + p[_P_G1S] * math.sin(q0) + g2, g2


@njit(cache=True, error_model="numpy")
def arm_mass_matrix(p, q, M):
    """Fill M (2x2) with the inertia matrix at q."""
    m11, m12, m22 = _inertia(p, q[1])
    M[0, 0] = m11
    M[0, 1] = m12
    M[1, 0] = m12
    M[1, 1] = m22


@njit(cache=True, error_model="numpy")
def arm_gravity(p, q, g):
    """Fill g (2,) with the gravity torque g(q) (N m); zeros for a horizontal arm."""
    if p[_P_GRAVITY] != 0.0:
        g[0], g[1] = _gravity(p, q[0], q[1])
    else:
        g[0] = 0.0
        g[1] = 0.0


@njit(cache=True, error_model="numpy")
def arm_coriolis_matrix(p, q, dq, C):
    """Fill C (2x2) with the Coriolis/centripetal matrix (Christoffel form)."""
    s = _coriolis_h(p, q[1])
    C[0, 0] = -s * dq[1]
    C[0, 1] = -s * (dq[0] + dq[1])
    C[1, 0] = s * dq[0]
    C[1, 1] = 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _coulomb_kinetic(p, i, v):
    fc = p[_P_FC + i]
    if p[_P_FRICTION_MODE] == 1.0:
        return fc * math.tanh(v / p[_P_V_SMOOTH])
    if v > 0.0:
        return fc
    if v < 0.0:
        return -fc
    return 0.0


@njit(cache=True, error_model="numpy")
def _coulomb_unit(p, v):
    """The Coulomb term per unit level: tanh(v / v_smooth) or sgn(v) (0 at rest)."""
    if p[_P_FRICTION_MODE] == 1.0:
        return math.tanh(v / p[_P_V_SMOOTH])
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return 0.0


@njit(cache=True, error_model="numpy")
def arm_friction(p, dq, f):
    """Fill f (2,) with the kinetic friction torque F_v q' + F_c sgn(q') (N m).

    This is the friction seen at a given velocity; the stiction band of the Karnopp
    form only matters in forward dynamics (see :func:`arm_forward_dynamics`).
    """
    for i in range(2):
        f[i] = p[_P_FV + i] * dq[i] + _coulomb_kinetic(p, i, dq[i])


@njit(cache=True, error_model="numpy")
def arm_bias(p, q, dq, h):
    """Fill h (2,) with C(q, q') q' + f(q') + g(q) (N m)."""
    s = _coriolis_h(p, q[1])
    h[0] = -s * dq[1] * dq[0] - s * (dq[0] + dq[1]) * dq[1]
    h[1] = s * dq[0] * dq[0]
    for i in range(2):
        h[i] += p[_P_FV + i] * dq[i] + _coulomb_kinetic(p, i, dq[i])
    if p[_P_GRAVITY] != 0.0:
        g0, g1 = _gravity(p, q[0], q[1])
        h[0] += g0
        h[1] += g1


@njit(cache=True, inline="always", error_model="numpy")
def _forward_dynamics(p, q0, q1, dq0, dq1, tau0, tau1):
    """(q1'', q2'') = M^-1 (tau - C q' - g - f) from scalars; Karnopp stiction in the
    band (it holds against the net torque, gravity included). p: the parameter vector
    or its tuple (:func:`_params`). sin q2 and cos q2 are taken side by side, so that
    LLVM makes them one ``sincos`` call."""
    s2 = math.sin(q1)
    c2 = math.cos(q1)
    s = _coriolis_h_sc(p, s2, c2)
    r0 = tau0 - (-s * dq1 * dq0 - s * (dq0 + dq1) * dq1)
    r1 = tau1 - (s * dq0 * dq0)
    if p[_P_GRAVITY] != 0.0:
        g0, g1 = _gravity(p, q0, q1)
        r0 -= g0
        r1 -= g1
    karnopp = p[_P_FRICTION_MODE] == 0.0
    # joint 1 friction
    fv = p[_P_FV] * dq0
    fc = p[_P_FC]
    if karnopp and abs(dq0) <= p[_P_V_STICTION]:
        fcoul = min(max(r0 - fv, -fc), fc)  # stiction: holds up to F_c
    else:
        fcoul = _coulomb_kinetic(p, 0, dq0)
    r0 -= fv + fcoul
    # joint 2 friction
    fv = p[_P_FV + 1] * dq1
    fc = p[_P_FC + 1]
    if karnopp and abs(dq1) <= p[_P_V_STICTION]:
        fcoul = min(max(r1 - fv, -fc), fc)
    else:
        fcoul = _coulomb_kinetic(p, 1, dq1)
    r1 -= fv + fcoul
    m11, m12, m22 = _inertia_sc(p, c2, s2)
    det = m11 * m22 - m12 * m12
    return (m22 * r0 - m12 * r1) / det, (-m12 * r0 + m11 * r1) / det


@njit(cache=True, error_model="numpy")
def arm_forward_dynamics(p, q, dq, tau, ddq):
    """Fill ddq (2,) with M^-1 (tau - C q' - f - g); Karnopp stiction inside the band."""
    ddq[0], ddq[1] = _forward_dynamics(p, q[0], q[1], dq[0], dq[1], tau[0], tau[1])


@njit(cache=True, error_model="numpy")
def arm_inverse_dynamics(p, q, dq, ddq, tau):
    """Fill tau (2,) with M q'' + C q' + f + g (kinetic friction)."""
    m11, m12, m22 = _inertia(p, q[1])
    arm_bias(p, q, dq, tau)
    tau[0] += m11 * ddq[0] + m12 * ddq[1]
    tau[1] += m12 * ddq[0] + m22 * ddq[1]


@njit(cache=True, error_model="numpy")
def arm_rk4_step(p, x, tau, h):
    """Advance x = [q1, q2, q1', q2'] in place by one RK4 step of length h, tau held.

    The stages live in registers: no scratch, no allocation; the parameters are read
    once, into a tuple.
    """
    pv = _params(p)
    t0 = tau[0]
    t1 = tau[1]
    x0, x1, x2, x3 = x[0], x[1], x[2], x[3]
    # stage 1
    a10, a11 = _forward_dynamics(pv, x0, x1, x2, x3, t0, t1)
    k1q0, k1q1 = x2, x3
    # stage 2
    k2q0 = x2 + 0.5 * h * a10
    k2q1 = x3 + 0.5 * h * a11
    a20, a21 = _forward_dynamics(pv, x0 + 0.5 * h * k1q0, x1 + 0.5 * h * k1q1, k2q0, k2q1,
                                 t0, t1)
    # stage 3
    k3q0 = x2 + 0.5 * h * a20
    k3q1 = x3 + 0.5 * h * a21
    a30, a31 = _forward_dynamics(pv, x0 + 0.5 * h * k2q0, x1 + 0.5 * h * k2q1, k3q0, k3q1,
                                 t0, t1)
    # stage 4
    k4q0 = x2 + h * a30
    k4q1 = x3 + h * a31
    a40, a41 = _forward_dynamics(pv, x0 + h * k3q0, x1 + h * k3q1, k4q0, k4q1, t0, t1)
    x[0] = x0 + (h / 6.0) * (k1q0 + 2.0 * k2q0 + 2.0 * k3q0 + k4q0)
    x[1] = x1 + (h / 6.0) * (k1q1 + 2.0 * k2q1 + 2.0 * k3q1 + k4q1)
    x[2] = x2 + (h / 6.0) * (a10 + 2.0 * a20 + 2.0 * a30 + a40)
    x[3] = x3 + (h / 6.0) * (a11 + 2.0 * a21 + 2.0 * a31 + a41)


@njit(cache=True, error_model="numpy")
def arm_regressor(p, q, dq, v, a, Y):
    """Fill Y (2, 12) with the regressor of every term: columns p1, p2, p3, fv1, fv2,
    fc1, fc2, p4, g1c, g1s, g2c, g2s, so that Y theta = M q_r'' + C(q, q') q_r' + f(q')
    + g(q) with q_r' = v, q_r'' = a (kinetic friction, as in :func:`arm_friction`)."""
    c2 = math.cos(q[1])
    s2 = math.sin(q[1])
    for i in range(2):
        for j in range(12):
            Y[i, j] = 0.0
    Y[0, 0] = a[0]
    Y[0, 1] = a[1]
    Y[1, 1] = a[0] + a[1]
    # p3 and p4: inertia terms and the Christoffel Coriolis terms C(q, q') q_r',
    # C = h [[-q2', -(q1' + q2')], [q1', 0]] with h = p3 sin q2 - p4 cos q2
    cor0 = dq[1] * v[0] + (dq[0] + dq[1]) * v[1]
    cor1 = dq[0] * v[0]
    Y[0, 2] = c2 * (2.0 * a[0] + a[1]) - s2 * cor0
    Y[1, 2] = c2 * a[0] + s2 * cor1
    Y[0, 7] = s2 * (2.0 * a[0] + a[1]) + c2 * cor0
    Y[1, 7] = s2 * a[0] - c2 * cor1
    for i in range(2):
        Y[i, 3 + i] = dq[i]
        Y[i, 5 + i] = _coulomb_unit(p, dq[i])
    a12 = q[0] + q[1]
    Y[0, 8] = math.cos(q[0])
    Y[0, 9] = math.sin(q[0])
    Y[0, 10] = math.cos(a12)
    Y[0, 11] = math.sin(a12)
    Y[1, 10] = Y[0, 10]
    Y[1, 11] = Y[0, 11]


@dataclass(frozen=True)
class Link:
    """Physical description of one link of a planar arm.

    Parameters
    ----------
    mass : float
        Link mass, kg (including what rides on it, e.g. the elbow motor on link 1).
    length : float
        Joint-to-joint (or joint-to-tip) length, m.
    com : float
        Distance from the link's joint to its centre of mass, m.
    inertia : float
        Moment of inertia about the centre of mass (axis normal to the arm's plane),
        kg m^2, plus any rotor inertia reflected to the joint.
    com_angle : float
        Angle of the centre of mass from the link's axis (joint to next joint),
        rad, counterclockwise; 0 when it lies on the axis.
    """

    mass: float
    length: float
    com: float
    inertia: float
    com_angle: float = 0.0


@dataclass(frozen=True)
class TwoLinkArmParams:
    """Parameters of the two-link direct-drive arm.

    Parameters
    ----------
    p1, p2, p3 : float
        Inertia parameters, kg m^2 (see module docstring for M(q)).
    l1, l2 : float
        Link lengths, m. Used for tip payloads (:meth:`with_payload`) and kinematics.
    viscous : tuple of float
        Viscous friction F_v per joint, N m s/rad.
    coulomb : tuple of float
        Coulomb friction level F_c per joint, N m.
    tau_max : tuple of float
        Actuator torque limits U_max per joint, N m.
    friction_model : {"karnopp", "smooth"}
        Form of the Coulomb term (module docstring).
    stiction_velocity : float
        Half-width of the Karnopp stiction band, rad/s.
    smooth_velocity : float
        Velocity scale of the smooth (tanh) Coulomb form, rad/s.
    payload : float
        Point mass already at the tip of link 2, kg (bookkeeping of
        :meth:`with_payload`; its inertia is in p1..p3 and the mass moments).
    p4 : float
        Inertia coupling of a centre of mass off link 2's axis, kg m^2
        (-m2 l1 lc2 sin delta2; Slotine & Li's a4); 0 for the paper's arm.
    gravity : tuple of float
        Gravitational acceleration (g_x, g_y) in the arm's plane, m/s^2, in the base
        frame whose x axis is link 1 at q1 = 0: (0, -9.81) for joint angles from the
        horizontal, (9.81, 0) for angles from the downward vertical; (0, 0) for a
        horizontal arm.
    mass_moment1 : tuple of float
        First mass moment about joint 1 of link 1 and of what its far end carries
        (link 2's mass, a payload), in link 1's frame, kg m:
        (m1 lc1 cos delta1 + m2 l1, m1 lc1 sin delta1).
    mass_moment2 : tuple of float
        First mass moment of link 2 (and a payload) about joint 2, in link 2's frame,
        kg m: (m2 lc2 cos delta2, m2 lc2 sin delta2).
    """

    p1: float = 3.473
    p2: float = 0.196
    p3: float = 0.242
    l1: float = 0.36
    l2: float = 0.24
    viscous: tuple[float, float] = (5.3, 1.1)
    coulomb: tuple[float, float] = (2.5, 0.5)
    tau_max: tuple[float, float] = (500.0, 200.0)
    friction_model: str = "karnopp"
    stiction_velocity: float = 1e-3
    smooth_velocity: float = 1e-2
    payload: float = field(default=0.0)
    p4: float = 0.0
    gravity: tuple[float, float] = (0.0, 0.0)
    mass_moment1: tuple[float, float] = (0.0, 0.0)
    mass_moment2: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("p1", "p2", "p3", "l1", "l2", "stiction_velocity", "smooth_velocity"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"arm.{name}", v, "a finite number > 0")
        if not np.isfinite(self.p4):
            raise ConfigError("arm.p4", self.p4, "a finite number (kg m^2)")
        # det M = p2 (p1 - p2) - (p3 cos q2 + p4 sin q2)^2 > 0 for all q2
        #   <=>  p2 (p1 - p2) > p3^2 + p4^2
        if self.p2 * (self.p1 - self.p2) <= self.p3**2 + self.p4**2:
            raise ConfigError(
                "arm.p1..p4", (self.p1, self.p2, self.p3, self.p4),
                "p2 (p1 - p2) > p3^2 + p4^2 so that M(q) is positive definite for all q",
            )
        for name in ("viscous", "coulomb", "tau_max"):
            v = getattr(self, name)
            if len(v) != 2 or not all(np.isfinite(x) and x >= 0 for x in v):
                raise ConfigError(f"arm.{name}", v, "two finite numbers >= 0")
        for name in ("gravity", "mass_moment1", "mass_moment2"):
            v = getattr(self, name)
            if len(v) != 2 or not all(np.isfinite(x) for x in v):
                raise ConfigError(f"arm.{name}", v, "two finite numbers")
        if not all(x > 0 for x in self.tau_max):
            raise ConfigError("arm.tau_max", self.tau_max, "two numbers > 0 (N m)")
        if self.friction_model not in FRICTION_MODELS:
            raise ConfigError("arm.friction_model", self.friction_model,
                              f"one of {FRICTION_MODELS}")
        # with_payload's own tolerance: removing what was added may leave -1e-16
        if not (np.isfinite(self.payload) and self.payload >= -1e-12):
            raise ConfigError("arm.payload", self.payload, "a mass >= 0 (kg)")

    @classmethod
    def paper(cls) -> TwoLinkArmParams:
        """The built-in default: IMI-class direct-drive arm (see docs/reproduction.md).

        p1..p3 and the viscous coefficients are the IMI direct-drive arm's published
        values; Coulomb levels, torque limits and link lengths are this project's
        documented choices (the paper gives none).
        """
        return cls()

    @classmethod
    def from_physical(
        cls, link1: Link, link2: Link, payload: float = 0.0, **kwargs: object
    ) -> TwoLinkArmParams:
        """Build p1..p4 and the mass moments from link masses, lengths, centres of mass
        and inertias.

        p1 = I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2),  p2 = I2 + m2 lc2^2,
        p3 = m2 l1 lc2 cos delta2,  p4 = -m2 l1 lc2 sin delta2 (delta = ``com_angle``);
        mass moments as in the class docstring. A tip payload (point mass, kg) adds
        m_p (l1^2 + l2^2), m_p l2^2 and m_p l1 l2 to p1..p3 (:meth:`with_payload`).
        ``kwargs`` give the other fields (``gravity=(0, -9.81)`` for a vertical arm).
        """
        m1, l1, c1, i1 = link1.mass, link1.length, link1.com, link1.inertia
        m2, l2, c2, i2 = link2.mass, link2.length, link2.com, link2.inertia
        d1, d2 = link1.com_angle, link2.com_angle
        base = cls(
            p1=i1 + m1 * c1**2 + i2 + m2 * (l1**2 + c2**2),
            p2=i2 + m2 * c2**2,
            p3=m2 * l1 * c2 * math.cos(d2),
            l1=l1,
            l2=l2,
            p4=-m2 * l1 * c2 * math.sin(d2) + 0.0,  # + 0.0: no negative zero
            mass_moment1=(m1 * c1 * math.cos(d1) + m2 * l1, m1 * c1 * math.sin(d1)),
            mass_moment2=(m2 * c2 * math.cos(d2), m2 * c2 * math.sin(d2)),
            **kwargs,  # type: ignore[arg-type]
        )
        return base.with_payload(payload) if payload else base

    def with_payload(self, mass: float) -> TwoLinkArmParams:
        """A copy with a point mass (kg) added at the tip of link 2 (negative removes).

        The mass adds to the inertia (p1..p3) and to the first mass moments: m l1 to
        link 1's (at its far end), m l2 to link 2's, both along the links' axes, so
        it adds to the gravity torque of a vertical arm.
        """
        if not np.isfinite(mass):
            raise ConfigError("payload", mass, "a finite mass in kg")
        if self.payload + mass < -1e-12:
            raise ConfigError("payload", mass, f"total payload >= 0 (now {self.payload} kg)")
        mm1, mm2 = self.mass_moment1, self.mass_moment2
        return replace(
            self,
            p1=self.p1 + mass * (self.l1**2 + self.l2**2),
            p2=self.p2 + mass * self.l2**2,
            p3=self.p3 + mass * self.l1 * self.l2,
            payload=self.payload + mass,
            mass_moment1=(mm1[0] + mass * self.l1, mm1[1]),
            mass_moment2=(mm2[0] + mass * self.l2, mm2[1]),
        )

    def gravity_coefficients(self) -> tuple[float, float, float, float]:
        """(g1c, g1s, g2c, g2s), N m: g(q) of the module docstring from the gravity
        vector and the mass moments (A = g_x m_y - g_y m_x, B = g_x m_x + g_y m_y)."""
        gx, gy = self.gravity
        out: list[float] = []
        for mx, my in (self.mass_moment1, self.mass_moment2):
            out += [gx * my - gy * mx + 0.0, gx * mx + gy * my + 0.0]  # no -0.0
        return out[0], out[1], out[2], out[3]

    @property
    def has_gravity(self) -> bool:
        """True if any gravity coefficient is nonzero (a vertical arm with mass)."""
        return any(c != 0.0 for c in self.gravity_coefficients())

    def to_array(self) -> FloatArray:
        """Flat float64 vector in the kernels' layout."""
        p = np.zeros(N_ARM_PARAMS)
        p[_P_P1], p[_P_P2], p[_P_P3] = self.p1, self.p2, self.p3
        p[_P_FV : _P_FV + 2] = self.viscous
        p[_P_FC : _P_FC + 2] = self.coulomb
        p[_P_FRICTION_MODE] = FRICTION_MODELS.index(self.friction_model)
        p[_P_V_STICTION] = self.stiction_velocity
        p[_P_V_SMOOTH] = self.smooth_velocity
        p[_P_TAU_MAX : _P_TAU_MAX + 2] = self.tau_max
        p[_P_P4] = self.p4
        p[_P_GRAVITY] = 1.0 if self.has_gravity else 0.0
        p[_P_G1C], p[_P_G1S], p[_P_G2C], p[_P_G2S] = self.gravity_coefficients()
        return p

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in PAIR_FIELDS:
            d[k] = list(d[k])
        return d

    @classmethod
    def from_dict(cls, d: dict) -> TwoLinkArmParams:
        d = dict(d)
        for k in PAIR_FIELDS:
            if k in d:
                d[k] = tuple(float(x) for x in d[k])
        return cls(**d)


#: fields of :class:`TwoLinkArmParams` that hold one number per joint (or an (x, y) pair)
PAIR_FIELDS = ("viscous", "coulomb", "tau_max", "gravity", "mass_moment1", "mass_moment2")


class TwoLinkArm(PlantBase):
    """The two-link direct-drive arm as a simulated plant (and as a nominal model).

    Implements :class:`~nsmc.plants.base.Plant`, :class:`~nsmc.plants.base.NamedJoints`,
    :class:`~nsmc.plants.base.InPlaceDynamics` (hence
    :class:`~nsmc.plants.base.DynamicsModel`) and :class:`~nsmc.plants.base.VariantPlant`.

    Parameters
    ----------
    params : TwoLinkArmParams, optional
        Physical parameters; default :meth:`TwoLinkArmParams.paper`.
    joint_names : sequence of 2 str, optional
        Names of joint 1 and joint 2; default ``("joint1", "joint2")``. Every variant
        (:meth:`with_params`, :meth:`with_payload`, :meth:`scaled`, :meth:`changed`,
        :meth:`nominal_copy`) keeps them.
    """

    n_joints = 2

    def __init__(self, params: TwoLinkArmParams | None = None, *,
                 joint_names: Sequence[str] | None = None) -> None:
        self.params = params if params is not None else TwoLinkArmParams.paper()
        self.p = self.params.to_array()
        self.tau_max = np.array(self.params.tau_max, dtype=float)
        self.joint_names = joint_names  # validated by PlantBase

    def __repr__(self) -> str:
        if self.joint_names == joint_names_or_default(None, 2):
            return f"TwoLinkArm({self.params!r})"
        return f"TwoLinkArm({self.params!r}, joint_names={self.joint_names!r})"

    @classmethod
    def paper(cls) -> TwoLinkArm:
        """The paper's arm (:meth:`TwoLinkArmParams.paper`), joints named "base", "elbow"."""
        return cls(TwoLinkArmParams.paper(), joint_names=PAPER_JOINT_NAMES)

    def _new(self, params: TwoLinkArmParams) -> TwoLinkArm:
        return TwoLinkArm(params, joint_names=self.joint_names)

    def with_params(self, **changes: object) -> TwoLinkArm:
        """A new plant with some parameters replaced (e.g. ``coulomb=(5, 1)``)."""
        return self._new(replace(self.params, **changes))  # type: ignore[arg-type]

    def with_payload(self, mass: float) -> TwoLinkArm:
        """A new plant with a point mass (kg) added at the tip of link 2
        (:meth:`TwoLinkArmParams.with_payload`)."""
        return self._new(self.params.with_payload(mass))

    def scaled(self, factor: float) -> TwoLinkArm:
        """Inertia, mass-moment (so gravity) and friction parameters multiplied by
        ``factor`` (a model mismatch); the gravity vector and the lengths are kept."""
        pr = self.params
        return self._new(replace(
            pr, p1=pr.p1 * factor, p2=pr.p2 * factor, p3=pr.p3 * factor,
            p4=pr.p4 * factor,
            viscous=tuple(v * factor for v in pr.viscous),  # type: ignore[arg-type]
            coulomb=tuple(v * factor for v in pr.coulomb),  # type: ignore[arg-type]
            mass_moment1=tuple(v * factor for v in pr.mass_moment1),  # type: ignore[arg-type]
            mass_moment2=tuple(v * factor for v in pr.mass_moment2),  # type: ignore[arg-type]
        ))

    # -- variants (nominal models, parameter changes) -----------------------------------
    def nominal_copy(self, scale: float = 1.0) -> TwoLinkArm:
        """A separate instance for a model-based controller's nominal model.

        Parameters
        ----------
        scale : float
            Factor (> 0) on p1..p4 (so on M(q) and C), on the mass moments (so on
            g(q)) and on the viscous and Coulomb coefficients (:meth:`scaled`); 1 gives
            an exact model.

        Raises
        ------
        ConfigError
            ``nominal_scale`` if ``scale`` is not a finite number > 0.
        """
        if not (_is_real(scale) and math.isfinite(scale) and scale > 0):
            raise ConfigError("nominal_scale", scale, "a factor > 0")
        return self.scaled(scale)

    def changed(self, payload: float = 0.0, friction_scale: float = 1.0) -> TwoLinkArm:
        """A new plant after a parameter change (this one is not modified).

        Parameters
        ----------
        payload : float
            Point mass added at the tip of link 2, kg (:meth:`TwoLinkArmParams.with_payload`:
            to the inertia and, on a vertical arm, to the gravity torque; a negative
            value removes part of a payload already carried).
        friction_scale : float
            Factor (>= 0) on the viscous and Coulomb coefficients.

        Raises
        ------
        ConfigError
            ``payload`` if it is not finite or would leave a negative payload;
            ``friction_scale`` if it is not a finite number >= 0.
        """
        if not (_is_real(payload) and math.isfinite(payload)):
            raise ConfigError("payload", payload, "a finite mass in kg")
        if not (_is_real(friction_scale) and math.isfinite(friction_scale)
                and friction_scale >= 0):
            raise ConfigError("friction_scale", friction_scale, "a factor >= 0")
        pr = self.params
        new = self._new(pr.with_payload(payload) if payload else pr)
        if friction_scale != 1.0:
            # scaled from the original coefficients (with_payload leaves them alone)
            new = new.with_params(viscous=tuple(v * friction_scale for v in pr.viscous),
                                  coulomb=tuple(v * friction_scale for v in pr.coulomb))
        return new

    # -- dynamics, Python face -------------------------------------------------------
    def mass_matrix(self, q: FloatArray) -> FloatArray:
        M = np.empty((2, 2))
        arm_mass_matrix(self.p, np.asarray(q, float), M)
        return M

    def mass_matrix_into(self, q: FloatArray, M: FloatArray) -> None:
        """Write M(q) into the (2, 2) float64 array M (no allocation)."""
        arm_mass_matrix(self.p, q, M)

    def bias_into(self, q: FloatArray, dq: FloatArray, h: FloatArray) -> None:
        """Write C(q, q') q' + f(q') + g(q) into the (2,) float64 array h (no allocation)."""
        arm_bias(self.p, q, dq, h)

    def coriolis(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        C = np.empty((2, 2))
        arm_coriolis_matrix(self.p, np.asarray(q, float), np.asarray(dq, float), C)
        return C

    def friction(self, dq: FloatArray) -> FloatArray:
        f = np.empty(2)
        arm_friction(self.p, np.asarray(dq, float), f)
        return f

    def bias(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """C(q, q') q' + f(q') + g(q) (N m); g = 0 on a horizontal arm."""
        h = np.empty(2)
        arm_bias(self.p, np.asarray(q, float), np.asarray(dq, float), h)
        return h

    def gravity(self, q: FloatArray) -> FloatArray:
        """The gravity torque g(q) (N m): zeros on a horizontal arm."""
        g = np.empty(2)
        arm_gravity(self.p, np.asarray(q, float), g)
        return g

    def inverse_dynamics(self, q: FloatArray, dq: FloatArray, ddq: FloatArray) -> FloatArray:
        tau = np.empty(2)
        arm_inverse_dynamics(self.p, np.asarray(q, float), np.asarray(dq, float),
                             np.asarray(ddq, float), tau)
        return tau

    # -- linear parameterisation (adaptive control) -------------------------------------
    #: names of the columns of the paper's (horizontal, p4 = 0) arm, in column order
    REGRESSOR_PARAMETERS = ("p1", "p2", "p3", "fv1", "fv2", "fc1", "fc2")
    #: the further columns of an arm with p4 != 0 and of a vertical arm (:meth:`regressor`)
    P4_PARAMETER = ("p4",)
    GRAVITY_PARAMETERS = ("g1c", "g1s", "g2c", "g2s")

    def _regressor_columns(self) -> np.ndarray:
        """Indices of this arm's columns among the 12 of :func:`arm_regressor`."""
        cols = list(range(7))
        if self.params.p4 != 0.0:
            cols.append(7)
        if self.params.has_gravity:
            cols += [8, 9, 10, 11]
        return np.array(cols, dtype=np.int64)

    def regressor_parameter_names(self) -> tuple[str, ...]:
        """Names of the columns of :meth:`regressor`: p1, p2, p3 (kg m^2), the viscous
        coefficients fv1, fv2 (N m s/rad) and the Coulomb levels fc1, fc2 (N m); then
        p4 (kg m^2) if this arm has p4 != 0, and the gravity coefficients g1c, g1s,
        g2c, g2s (N m) if it has gravity. The parameterisation is the arm's structure:
        the paper's arm keeps its seven."""
        names: tuple[str, ...] = self.REGRESSOR_PARAMETERS
        if self.params.p4 != 0.0:
            names += self.P4_PARAMETER
        if self.params.has_gravity:
            names += self.GRAVITY_PARAMETERS
        return names

    def regressor_parameters(self) -> FloatArray:
        """theta of this arm in the order of :meth:`regressor_parameter_names`."""
        pr = self.params
        full = np.array([pr.p1, pr.p2, pr.p3, *pr.viscous, *pr.coulomb, pr.p4,
                         *pr.gravity_coefficients()], dtype=float)
        return full[self._regressor_columns()]

    def regressor(self, q: FloatArray, dq: FloatArray, dq_r: FloatArray,
                  ddq_r: FloatArray) -> FloatArray:
        """Y (2, n_theta) with Y theta = M(q) q_r'' + C(q, q') q_r' + f(q') + g(q)
        (Slotine-Li's form), theta = :meth:`regressor_parameters`.

        C is the Christoffel form of the module docstring; f the kinetic friction
        F_v q' + F_c sgn(q') (tanh(q' / smooth_velocity) for the smooth model), as in
        :meth:`inverse_dynamics`, which it equals for q_r' = q', q_r'' = q''.
        """
        Y = np.empty((2, len(self.regressor_parameter_names())))
        self.regressor_into(q, dq, dq_r, ddq_r, Y)
        return Y

    def regressor_into(self, q: FloatArray, dq: FloatArray, dq_r: FloatArray,
                       ddq_r: FloatArray, Y: FloatArray) -> None:
        """Write :meth:`regressor` into the (2, n_theta) float64 array Y (a structure
        model for :class:`~nsmc.controllers.slotine_li.SlotineLi`)."""
        full = self.__dict__.get("_regressor_scratch")
        if full is None:
            full = self._regressor_scratch = np.empty((2, 12))
            self._regressor_cols = self._regressor_columns()
        arm_regressor(self.p, np.asarray(q, float), np.asarray(dq, float),
                      np.asarray(dq_r, float), np.asarray(ddq_r, float), full)
        np.take(full, self._regressor_cols, axis=1, out=Y)

    def forward_dynamics(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        ddq = np.empty(2)
        arm_forward_dynamics(self.p, np.asarray(q, float), np.asarray(dq, float),
                             np.asarray(tau, float), ddq)
        return ddq

    def energy(self, q: FloatArray, dq: FloatArray) -> float:
        """Kinetic plus potential energy, 0.5 q'^T M(q) q' + P(q) (J).

        P(q) = g1c sin q1 - g1s cos q1 + g2c sin(q1 + q2) - g2s cos(q1 + q2), whose
        gradient is g(q) (zero on a horizontal arm): conserved without friction and
        torque.
        """
        q = np.asarray(q, float)
        dq = np.asarray(dq, float)
        g1c, g1s, g2c, g2s = self.params.gravity_coefficients()
        a12 = q[0] + q[1]
        potential = (g1c * math.sin(q[0]) - g1s * math.cos(q[0])
                     + g2c * math.sin(a12) - g2s * math.cos(a12))
        return float(0.5 * dq @ self.mass_matrix(q) @ dq + potential)

    def advance(self, q, dq, tau, h):
        x = np.concatenate([np.asarray(q, float), np.asarray(dq, float)])
        arm_rk4_step(self.p, x, np.asarray(tau, float), h)
        return x[:2], x[2:]

    def two_link_parameters(self) -> FloatArray | None:
        """The parameter vector the compiled arm loop integrates (the capability by
        which :func:`~nsmc.sim.simulate` runs this plant compiled), or None for a
        subclass that redefines the dynamics those parameters describe."""
        cls = type(self)
        if any(getattr(cls, name) is not getattr(TwoLinkArm, name)
               for name in _ARM_DYNAMICS):
            return None
        return self.p


# what the compiled loop computes from the parameter vector in place of these methods
_ARM_DYNAMICS = ("advance", "mass_matrix", "mass_matrix_into", "bias", "bias_into",
                 "forward_dynamics", "friction")


def _is_real(x: object) -> bool:
    """A real number (int or float, not bool): what a factor or a mass may be."""
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)
