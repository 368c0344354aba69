"""The paper's plant: a horizontal two-link direct-drive SCARA arm, in closed form.

    M(q) q'' + C(q, q') q' + f(q') = tau                                   (43)

    M11 = p1 + 2 p3 cos q2,  M12 = p2 + p3 cos q2,  M22 = p2
    C   = p3 sin q2 [[-q2', -(q1' + q2')], [q1', 0]]     (Christoffel form)
    f   = F_v q' + F_c sgn(q')                           (viscous + Coulomb)

No gravity (the arm moves in the horizontal plane). The compiled kernels below work on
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
N_ARM_PARAMS = 12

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


@njit(cache=True, error_model="numpy")
def arm_mass_matrix(p, q, M):
    """Fill M (2x2) with the inertia matrix at q."""
    c2 = math.cos(q[1])
    M[0, 0] = p[_P_P1] + 2.0 * p[_P_P3] * c2
    M[0, 1] = p[_P_P2] + p[_P_P3] * c2
    M[1, 0] = M[0, 1]
    M[1, 1] = p[_P_P2]


@njit(cache=True, error_model="numpy")
def arm_coriolis_matrix(p, q, dq, C):
    """Fill C (2x2) with the Coriolis/centripetal matrix (Christoffel form)."""
    s = p[_P_P3] * math.sin(q[1])
    C[0, 0] = -s * dq[1]
    C[0, 1] = -s * (dq[0] + dq[1])
    C[1, 0] = s * dq[0]
    C[1, 1] = 0.0


@njit(cache=True, error_model="numpy")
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
def arm_friction(p, dq, f):
    """Fill f (2,) with the kinetic friction torque F_v q' + F_c sgn(q') (N m).

    This is the friction seen at a given velocity; the stiction band of the Karnopp
    form only matters in forward dynamics (see :func:`arm_forward_dynamics`).
    """
    for i in range(2):
        f[i] = p[_P_FV + i] * dq[i] + _coulomb_kinetic(p, i, dq[i])


@njit(cache=True, error_model="numpy")
def arm_bias(p, q, dq, h):
    """Fill h (2,) with C(q, q') q' + f(q') (N m)."""
    s = p[_P_P3] * math.sin(q[1])
    h[0] = -s * dq[1] * dq[0] - s * (dq[0] + dq[1]) * dq[1]
    h[1] = s * dq[0] * dq[0]
    for i in range(2):
        h[i] += p[_P_FV + i] * dq[i] + _coulomb_kinetic(p, i, dq[i])


@njit(cache=True, inline="always", error_model="numpy")
def _forward_dynamics(p, q0, q1, dq0, dq1, tau0, tau1):
    """(q1'', q2'') = M^-1 (tau - C q' - f) from scalars; Karnopp stiction in the band."""
    s = p[_P_P3] * math.sin(q1)
    c2 = math.cos(q1)
    r0 = tau0 - (-s * dq1 * dq0 - s * (dq0 + dq1) * dq1)
    r1 = tau1 - (s * dq0 * dq0)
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
    m11 = p[_P_P1] + 2.0 * p[_P_P3] * c2
    m12 = p[_P_P2] + p[_P_P3] * c2
    m22 = p[_P_P2]
    det = m11 * m22 - m12 * m12
    return (m22 * r0 - m12 * r1) / det, (-m12 * r0 + m11 * r1) / det


@njit(cache=True, error_model="numpy")
def arm_forward_dynamics(p, q, dq, tau, ddq):
    """Fill ddq (2,) with M^-1 (tau - C q' - f); Karnopp stiction inside the band."""
    ddq[0], ddq[1] = _forward_dynamics(p, q[0], q[1], dq[0], dq[1], tau[0], tau[1])


@njit(cache=True, error_model="numpy")
def arm_inverse_dynamics(p, q, dq, ddq, tau):
    """Fill tau (2,) with M q'' + C q' + f (kinetic friction)."""
    c2 = math.cos(q[1])
    m11 = p[_P_P1] + 2.0 * p[_P_P3] * c2
    m12 = p[_P_P2] + p[_P_P3] * c2
    m22 = p[_P_P2]
    arm_bias(p, q, dq, tau)
    tau[0] += m11 * ddq[0] + m12 * ddq[1]
    tau[1] += m12 * ddq[0] + m22 * ddq[1]


@njit(cache=True, error_model="numpy")
def arm_rk4_step(p, x, tau, h):
    """Advance x = [q1, q2, q1', q2'] in place by one RK4 step of length h, tau held.

    The stages live in registers: no scratch, no allocation.
    """
    t0 = tau[0]
    t1 = tau[1]
    x0, x1, x2, x3 = x[0], x[1], x[2], x[3]
    # stage 1
    a10, a11 = _forward_dynamics(p, x0, x1, x2, x3, t0, t1)
    k1q0, k1q1 = x2, x3
    # stage 2
    k2q0 = x2 + 0.5 * h * a10
    k2q1 = x3 + 0.5 * h * a11
    a20, a21 = _forward_dynamics(p, x0 + 0.5 * h * k1q0, x1 + 0.5 * h * k1q1, k2q0, k2q1,
                                 t0, t1)
    # stage 3
    k3q0 = x2 + 0.5 * h * a20
    k3q1 = x3 + 0.5 * h * a21
    a30, a31 = _forward_dynamics(p, x0 + 0.5 * h * k2q0, x1 + 0.5 * h * k2q1, k3q0, k3q1,
                                 t0, t1)
    # stage 4
    k4q0 = x2 + h * a30
    k4q1 = x3 + h * a31
    a40, a41 = _forward_dynamics(p, x0 + h * k3q0, x1 + h * k3q1, k4q0, k4q1, t0, t1)
    x[0] = x0 + (h / 6.0) * (k1q0 + 2.0 * k2q0 + 2.0 * k3q0 + k4q0)
    x[1] = x1 + (h / 6.0) * (k1q1 + 2.0 * k2q1 + 2.0 * k3q1 + k4q1)
    x[2] = x2 + (h / 6.0) * (a10 + 2.0 * a20 + 2.0 * a30 + a40)
    x[3] = x3 + (h / 6.0) * (a11 + 2.0 * a21 + 2.0 * a31 + a41)


@dataclass(frozen=True)
class Link:
    """Physical description of one link (planar, rotating about a vertical axis).

    Parameters
    ----------
    mass : float
        Link mass, kg (including what rides on it, e.g. the elbow motor on link 1).
    length : float
        Joint-to-joint (or joint-to-tip) length, m.
    com : float
        Distance from the link's joint to its centre of mass, m.
    inertia : float
        Moment of inertia about the centre of mass (vertical axis), kg m^2, plus any
        rotor inertia reflected to the joint.
    """

    mass: float
    length: float
    com: float
    inertia: float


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

    def __post_init__(self) -> None:
        for name in ("p1", "p2", "p3", "l1", "l2", "stiction_velocity", "smooth_velocity"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"arm.{name}", v, "a finite number > 0")
        # det M = p2 (p1 - p2) - p3^2 cos^2 q2 > 0 for all q2  <=>  p2 (p1 - p2) > p3^2
        if self.p2 * (self.p1 - self.p2) <= self.p3**2:
            raise ConfigError(
                "arm.p1..p3", (self.p1, self.p2, self.p3),
                "p2 (p1 - p2) > p3^2 so that M(q) is positive definite for all q",
            )
        for name in ("viscous", "coulomb", "tau_max"):
            v = getattr(self, name)
            if len(v) != 2 or not all(np.isfinite(x) and x >= 0 for x in v):
                raise ConfigError(f"arm.{name}", v, "two finite numbers >= 0")
        if not all(x > 0 for x in self.tau_max):
            raise ConfigError("arm.tau_max", self.tau_max, "two numbers > 0 (N m)")
        if self.friction_model not in FRICTION_MODELS:
            raise ConfigError("arm.friction_model", self.friction_model,
                              f"one of {FRICTION_MODELS}")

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
        """Build p1..p3 from link masses, lengths, centres of mass and inertias.

        p1 = I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2),  p2 = I2 + m2 lc2^2,
        p3 = m2 l1 lc2; a tip payload (point mass, kg) adds m_p (l1^2 + l2^2),
        m_p l2^2 and m_p l1 l2.
        """
        m1, l1, c1, i1 = link1.mass, link1.length, link1.com, link1.inertia
        m2, l2, c2, i2 = link2.mass, link2.length, link2.com, link2.inertia
        base = cls(
            p1=i1 + m1 * c1**2 + i2 + m2 * (l1**2 + c2**2),
            p2=i2 + m2 * c2**2,
            p3=m2 * l1 * c2,
            l1=l1,
            l2=l2,
            **kwargs,  # type: ignore[arg-type]
        )
        return base.with_payload(payload) if payload else base

    def with_payload(self, mass: float) -> TwoLinkArmParams:
        """A copy with a point mass (kg) added at the tip of link 2 (negative removes)."""
        if not np.isfinite(mass):
            raise ConfigError("payload", mass, "a finite mass in kg")
        if self.payload + mass < -1e-12:
            raise ConfigError("payload", mass, f"total payload >= 0 (now {self.payload} kg)")
        return replace(
            self,
            p1=self.p1 + mass * (self.l1**2 + self.l2**2),
            p2=self.p2 + mass * self.l2**2,
            p3=self.p3 + mass * self.l1 * self.l2,
            payload=self.payload + mass,
        )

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
        return p

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("viscous", "coulomb", "tau_max"):
            d[k] = list(d[k])
        return d

    @classmethod
    def from_dict(cls, d: dict) -> TwoLinkArmParams:
        d = dict(d)
        for k in ("viscous", "coulomb", "tau_max"):
            if k in d:
                d[k] = tuple(float(x) for x in d[k])
        return cls(**d)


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
        """Inertia and friction parameters multiplied by ``factor`` (a model mismatch)."""
        pr = self.params
        return self._new(replace(
            pr, p1=pr.p1 * factor, p2=pr.p2 * factor, p3=pr.p3 * factor,
            viscous=tuple(v * factor for v in pr.viscous),  # type: ignore[arg-type]
            coulomb=tuple(v * factor for v in pr.coulomb),  # type: ignore[arg-type]
        ))

    # -- variants (nominal models, parameter changes) -----------------------------------
    def nominal_copy(self, scale: float = 1.0) -> TwoLinkArm:
        """A separate instance for a model-based controller's nominal model.

        Parameters
        ----------
        scale : float
            Factor (> 0) on p1, p2, p3 (so on M(q) and C) and on the viscous and
            Coulomb coefficients (:meth:`scaled`); 1 gives an exact model.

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
            Point mass added at the tip of link 2, kg (:meth:`TwoLinkArmParams.with_payload`;
            a negative value removes part of a payload already carried).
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
        """Write C(q, q') q' + f(q') into the (2,) float64 array h (no allocation)."""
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
        """C(q, q') q' + f(q') (N m); no gravity on this arm."""
        h = np.empty(2)
        arm_bias(self.p, np.asarray(q, float), np.asarray(dq, float), h)
        return h

    def gravity(self, q: FloatArray) -> FloatArray:
        return np.zeros(2)

    def inverse_dynamics(self, q: FloatArray, dq: FloatArray, ddq: FloatArray) -> FloatArray:
        tau = np.empty(2)
        arm_inverse_dynamics(self.p, np.asarray(q, float), np.asarray(dq, float),
                             np.asarray(ddq, float), tau)
        return tau

    # -- linear parameterisation (adaptive control) -------------------------------------
    #: names of :meth:`regressor_parameters`, in the regressor's column order
    REGRESSOR_PARAMETERS = ("p1", "p2", "p3", "fv1", "fv2", "fc1", "fc2")

    def regressor_parameter_names(self) -> tuple[str, ...]:
        """Names of the columns of :meth:`regressor`: p1, p2, p3 (kg m^2), the viscous
        coefficients fv1, fv2 (N m s/rad) and the Coulomb levels fc1, fc2 (N m)."""
        return self.REGRESSOR_PARAMETERS

    def regressor_parameters(self) -> FloatArray:
        """theta = (p1, p2, p3, fv1, fv2, fc1, fc2) of this arm (:meth:`regressor`)."""
        pr = self.params
        return np.array([pr.p1, pr.p2, pr.p3, *pr.viscous, *pr.coulomb], dtype=float)

    def regressor(self, q: FloatArray, dq: FloatArray, dq_r: FloatArray,
                  ddq_r: FloatArray) -> FloatArray:
        """Y (2, 7) with Y theta = M(q) q_r'' + C(q, q') q_r' + f(q') (Slotine-Li's form).

        C is the Christoffel form of the module docstring; f the kinetic friction
        F_v q' + F_c sgn(q') (tanh(q' / smooth_velocity) for the smooth model), as in
        :meth:`inverse_dynamics`, which it equals for q_r' = q', q_r'' = q''.
        """
        q, dq, v, a = (np.asarray(x, dtype=float) for x in (q, dq, dq_r, ddq_r))
        c2, s2 = math.cos(q[1]), math.sin(q[1])
        Y = np.zeros((2, 7))
        Y[0, 0] = a[0]
        Y[0, 1] = a[1]
        Y[1, 1] = a[0] + a[1]
        # p3: inertia terms and the Christoffel Coriolis terms C(q, q') q_r'
        Y[0, 2] = c2 * (2.0 * a[0] + a[1]) - s2 * (dq[1] * v[0] + (dq[0] + dq[1]) * v[1])
        Y[1, 2] = c2 * a[0] + s2 * dq[0] * v[0]
        for i in range(2):
            Y[i, 3 + i] = dq[i]
            if self.params.friction_model == "smooth":
                Y[i, 5 + i] = math.tanh(dq[i] / self.params.smooth_velocity)
            else:
                Y[i, 5 + i] = float(np.sign(dq[i]))
        return Y

    def forward_dynamics(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        ddq = np.empty(2)
        arm_forward_dynamics(self.p, np.asarray(q, float), np.asarray(dq, float),
                             np.asarray(tau, float), ddq)
        return ddq

    def energy(self, q: FloatArray, dq: FloatArray) -> float:
        """Kinetic energy 0.5 q'^T M(q) q' (J); the arm is horizontal (no potential)."""
        dq = np.asarray(dq, float)
        return float(0.5 * dq @ self.mass_matrix(q) @ dq)

    def advance(self, q, dq, tau, h):
        x = np.concatenate([np.asarray(q, float), np.asarray(dq, float)])
        arm_rk4_step(self.p, x, np.asarray(tau, float), h)
        return x[:2], x[2:]


def _is_real(x: object) -> bool:
    """A real number (int or float, not bool): what a factor or a mass may be."""
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)
