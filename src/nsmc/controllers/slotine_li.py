"""Slotine-Li adaptive control (Slotine & Li, Int. J. Robotics Research 6(3), 1987).

In Slotine-Li's own convention (note the signs: the paper's S = G E = -s):

    q~ = q - q_d,   s = q~' + Lambda q~,   q_r' = q_d' - Lambda q~,   q_r'' = q_d'' - Lambda q~'
    tau = Y(q, q', q_r', q_r'') theta_hat - K_D s
    theta_hat' = -Gamma Y' s            (rectangle rule: theta_hat += -Ts Gamma Y' s)

with Y theta = M(q) q_r'' + C(q, q') q_r' + g(q) + f(q') linear in the parameters
theta. With the Christoffel C (M' - 2C skew-symmetric), V = 1/2 s'Ms +
1/2 theta~' Gamma^-1 theta~ has V' = -s' K_D s <= 0 (theta~ = theta_hat - theta).

Two regressors:

* the analytic two-link arm (``model=None``, m = 2), closed form in the compiled step,
  theta = (p1, p2, p3, fv1, fv2, fc1, fc2) (:data:`TWO_LINK_THETA`), so it runs on the
  compiled engine with no model object;
* any arm through a *structure model* (``model=``, e.g. a URDF plant's
  ``nominal_copy()``): an object with ``regressor_into(q, dq, dq_r, ddq_r, Y)`` and
  ``regressor_parameter_names()`` (:class:`~nsmc.plants.pinocchio_plant.PinocchioPlant`
  builds Y from Pinocchio's ``computeJointTorqueRegressor``). Only its kinematic
  structure (the regressor) is used, unless ``theta_init="model"`` starts theta_hat at
  its parameters. This variant's step runs in Python (:class:`SlotineLiModel`).

docs/baselines/slotine_li.md gives the equations, the conditions, the sizing rule and
the measurements.
"""

from __future__ import annotations

import math
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..compiled import kernel
from ..errors import ConfigError, real_array
from .base import Capabilities, Controller, as_matrix, joint_count
from .layout import StateLayout
from .registry import register_controller
from .sizing import torque_limits

#: theta of the analytic two-link arm, in the compiled regressor's column order
TWO_LINK_THETA = ("p1", "p2", "p3", "fv1", "fv2", "fc1", "fc2")
#: K_D = K_D_FRACTION diag(tau_max) N m s/rad: the slope at S = 0 of NSMC's
#: U_c = K h(S) with the paper's K = 0.8 U_max (h'(0) = 1/2)
K_D_FRACTION = 0.4
#: the surface slope, as NSMC's S_i = 20 e_i + e_i'
DEFAULT_LAMBDA = 20.0
#: time constant of the averaged parameter-error dynamics the Gamma rule aims at, s
DEFAULT_ADAPTATION_TIME = 3.0
#: |q|, |q'|, |q''| (rad, rad/s, rad/s^2) of the excitation when no reference is given
DEFAULT_BOUNDS = (math.pi, 5.0, 25.0)
#: samples of the reference (or of the default box) the Gamma rule averages over
N_EXCITATION = 400
#: with an identification, Gamma x min_j f_j x IDENTIFIED_GAMMA_FACTOR, f_j the factor
#: that lowered K_D,j: the min keeps the averaged parameter-error dynamics' fastest
#: mode no faster than 1 / T_a at the lowered K_D (Gamma was sized at the torque-sized
#: one); the factor slows it further. On the generated arms (population seeds 1-4, 80
#: arms, 8 cycles) saturation after the 3rd cycle stays <= 5 % on 59 / 64 / 71 / 75 / 78
#: of 80 with Gamma unchanged / factor 1 / 0.1 / 0.03 / 0.01: theta_hat drifts (no
#: modification, the light joints' K_D lowered 20-50x) until Y theta_hat reaches
#: 1e2-1e5 tau_max. No plateau: the count rises as the law nears a PD (pd: 77), and the
#: final error with it (4.8x / 5.6x the lowered-K_D rule's at 0.03 / 0.01); 0.03 is the
#: largest factor measured that meets 72 of 80
IDENTIFIED_GAMMA_FACTOR = 0.03


@runtime_checkable
class RegressorModel(Protocol):
    """A structure model: a linear parameterisation of an arm's inverse dynamics."""

    def regressor_parameter_names(self) -> tuple[str, ...]: ...

    def regressor_into(self, q: np.ndarray, dq: np.ndarray, dq_r: np.ndarray,
                       ddq_r: np.ndarray, Y: np.ndarray) -> None: ...


# --------------------------------------------------------------------------------------
# compiled parts. p = [m, nt, Ts, project, coulomb_velocity, Lambda (m), K_D (m),
# Gamma (nt), theta_min (nt), theta_max (nt)];
# s = [theta_hat (nt), Y (m x nt), s (m), q_r' (m), q_r'' (m)]
# --------------------------------------------------------------------------------------
P_HEADER = 5


@kernel(inline=True)
def sl_offsets(m, nt):
    """Offsets in p (Lambda, K_D, Gamma, theta_min, theta_max, end) and in s (theta,
    Y, s, q_r', q_r'', end)."""
    o_lam = P_HEADER
    o_kd = o_lam + m
    o_gam = o_kd + m
    o_lo = o_gam + nt
    o_hi = o_lo + nt
    p_end = o_hi + nt
    o_th = 0
    o_y = nt
    o_s = o_y + m * nt
    o_vr = o_s + m
    o_ar = o_vr + m
    s_end = o_ar + m
    return o_lam, o_kd, o_gam, o_lo, o_hi, p_end, o_th, o_y, o_s, o_vr, o_ar, s_end


@kernel
def sl_surface(p, s, q, dq, qd, dqd, ddqd):
    """s = q~' + Lambda q~, q_r' = q_d' - Lambda q~, q_r'' = q_d'' - Lambda q~' into s."""
    m = int(p[0])
    nt = int(p[1])
    o_lam, _, _, _, _, _, _, _, o_s, o_vr, o_ar, _ = sl_offsets(m, nt)
    for i in range(m):
        lam = p[o_lam + i]
        e = q[i] - qd[i]
        de = dq[i] - dqd[i]
        s[o_s + i] = de + lam * e
        s[o_vr + i] = dqd[i] - lam * e
        s[o_ar + i] = ddqd[i] - lam * de


@kernel
def sl_law(p, s, tau, diag):
    """tau = Y theta_hat - K_D s (diagnostics), then theta_hat -= Ts Gamma Y' s (clipped
    to [theta_min, theta_max] when projecting). Y and s are in s's scratch."""
    m = int(p[0])
    nt = int(p[1])
    Ts = p[2]
    o_lam, o_kd, o_gam, o_lo, o_hi, _, o_th, o_y, o_s, _, _, _ = sl_offsets(m, nt)
    n = 2 * m
    for i in range(m):
        u = 0.0
        for j in range(nt):
            u += s[o_y + i * nt + j] * s[o_th + j]
        uc = -p[o_kd + i] * s[o_s + i]
        tau[i] = u + uc
        diag[i] = s[o_s + i]
        diag[m + i] = u
        diag[2 * m + i] = uc
        # G = [Lambda I] in the paper's convention S = G E (the U_eq metrics read it)
        for k in range(n):
            diag[3 * m + i * n + k] = 0.0
        diag[3 * m + i * n + i] = p[o_lam + i]
        diag[3 * m + i * n + m + i] = 1.0
    for k in range(3 * m + m * n, diag.size):
        diag[k] = 0.0
    project = p[3] != 0.0
    for j in range(nt):
        g = 0.0
        for i in range(m):
            g += s[o_y + i * nt + j] * s[o_s + i]
        v = s[o_th + j] - Ts * p[o_gam + j] * g
        if project:
            lo = p[o_lo + j]
            hi = p[o_hi + j]
            v = lo if v < lo else (hi if v > hi else v)
        s[o_th + j] = v


@kernel
def two_link_regressor(q, dq, dqr, ddqr, cv, Y, o):
    """The analytic arm's Y (2 x 7, row-major at Y[o:]) for theta = TWO_LINK_THETA:
    Y theta = M(q) q_r'' + C(q, q') q_r' + F_v q' + F_c sgn(q') (tanh(q'/cv) if cv > 0)."""
    c2 = math.cos(q[1])
    s2 = math.sin(q[1])
    a0 = ddqr[0]
    a1 = ddqr[1]
    Y[o + 0] = a0
    Y[o + 1] = a1
    Y[o + 2] = c2 * (2.0 * a0 + a1) - s2 * (dq[1] * dqr[0] + (dq[0] + dq[1]) * dqr[1])
    Y[o + 7] = 0.0
    Y[o + 8] = a0 + a1
    Y[o + 9] = c2 * a0 + s2 * dq[0] * dqr[0]
    for i in range(2):
        r = o + 7 * i
        Y[r + 3] = 0.0
        Y[r + 4] = 0.0
        Y[r + 5] = 0.0
        Y[r + 6] = 0.0
        Y[r + 3 + i] = dq[i]
        v = dq[i]
        if cv > 0.0:
            Y[r + 5 + i] = math.tanh(v / cv)
        elif v > 0.0:
            Y[r + 5 + i] = 1.0
        elif v < 0.0:
            Y[r + 5 + i] = -1.0


@kernel
def slotine_li_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    """The analytic two-link arm's step (uniform signature; t and the model unused)."""
    sl_surface(p, s, q, dq, qd, dqd, ddqd)
    _, _, _, _, _, _, _, o_y, _, o_vr, o_ar, _ = sl_offsets(2, 7)
    two_link_regressor(q, dq, s[o_vr:o_vr + 2], s[o_ar:o_ar + 2], p[4], s, o_y)
    sl_law(p, s, tau, diag)


# --------------------------------------------------------------------------------------
# the sizing rule's pieces
# --------------------------------------------------------------------------------------
def excitation(reference: Any, m: int, n: int = N_EXCITATION
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, q', q'') samples (n, m) the Gamma rule averages over: the reference at n
    instants over one period (or 20 s if it does not repeat); without a reference,
    a fixed pseudo-random set in the box |q| <= pi, |q'| <= 5, |q''| <= 25."""
    if reference is None:
        rng = np.random.default_rng(0)
        q, dq, ddq = (rng.uniform(-b, b, (n, m)) for b in DEFAULT_BOUNDS)
        return q, dq, ddq
    period = float(getattr(reference, "period", float("inf")))
    span = period if math.isfinite(period) and period > 0 else 20.0
    t = np.arange(n) * (span / n)
    q, dq, ddq = (np.asarray(a, dtype=float).reshape(n, m) for a in reference.evaluate(t))
    return q, dq, ddq


def adaptation_gains(regressor: Any, samples: tuple[np.ndarray, ...], K_D: np.ndarray,
                     adaptation_time: float) -> np.ndarray:
    """Gamma (nt,) whose averaged parameter-error dynamics along the samples have their
    fastest mode at time constant ``adaptation_time``.

    In quasi-steady state K_D s = Y theta~ (from M s' = Y theta~ - K_D s), so
    theta~' = -Gamma A theta~ with A = mean_k Y(k)' K_D^-1 Y(k) (evaluated on the
    reference, q_r = q_d). Gamma = D^-1 / (T_a lambda_max(D^-1/2 A D^-1/2)),
    D = diag(A): each column normalised by its own excitation (Jacobi), the whole scaled
    so that lambda_max(Gamma A) = 1 / T_a. A column with A_jj < 1e-9 max A_jj (not
    excited by the task) is not adapted. ``regressor(q, dq, dq_r, ddq_r)`` returns Y
    (m, nt).
    """
    q, dq, ddq = samples
    m = q.shape[1]
    w = 1.0 / np.sqrt(K_D.reshape(m, 1))
    A = np.zeros((0, 0))
    for k in range(q.shape[0]):
        Yw = regressor(q[k], dq[k], dq[k], ddq[k]) * w
        A = Yw.T @ Yw if k == 0 else A + Yw.T @ Yw
    A /= q.shape[0]
    d = np.diag(A).copy()
    gam = np.zeros_like(d)
    live = d > 1e-9 * d.max()
    r = 1.0 / np.sqrt(d[live])
    R = A[np.ix_(live, live)] * r[:, None] * r[None, :]
    lam = float(np.linalg.eigvalsh(R)[-1])
    gam[live] = 1.0 / (adaptation_time * lam * d[live])
    return gam


def _two_link_regressor_py(cv: float) -> Any:
    def reg(q: np.ndarray, dq: np.ndarray, dqr: np.ndarray, ddqr: np.ndarray) -> np.ndarray:
        Y = np.zeros(14)
        two_link_regressor(q, dq, dqr, ddqr, cv, Y, 0)
        return Y.reshape(2, 7)
    return reg


def _model_regressor_py(model: Any, m: int, nt: int) -> Any:
    def reg(q: np.ndarray, dq: np.ndarray, dqr: np.ndarray, ddqr: np.ndarray) -> np.ndarray:
        Y = np.zeros((m, nt))
        model.regressor_into(q, dq, dqr, ddqr, Y)
        return Y
    return reg


# --------------------------------------------------------------------------------------
@register_controller("slotine_li", kernel=slotine_li_step)
class SlotineLi(Controller):
    """Slotine-Li adaptive control: tau = Y theta_hat - K_D s, theta_hat' = -Gamma Y' s.

    Parameters
    ----------
    n_joints : int
        Number of joints m (2 for the analytic regressor).
    Ts : float
        Sample time, s (the adaptation law's rectangle rule).
    Lambda : float or array (m,)
        Surface slopes (diagonal), 1/s: s = q~' + Lambda q~.
    K_D : float or array (m,)
        Gain on s (diagonal, > 0), N m s/rad.
    Gamma : float or array (nt,), optional
        Adaptation gains (diagonal, >= 0). None: the rule of :func:`adaptation_gains`
        over the default excitation box with ``adaptation_time``.
    adaptation_time : float
        T_a of that rule, s (used only when Gamma is None).
    theta_init : "zeros", "model" or array (nt,)
        theta_hat(0): zeros (default), the structure model's parameters, or given.
    theta_min, theta_max : array (nt,), optional
        Bounds of the projection (clipping) of theta_hat; None: no bound.
    coulomb_velocity : float
        Analytic arm only: the Coulomb columns are sgn(q') (0, default) or
        tanh(q' / coulomb_velocity).
    model : structure model, optional
        None: the analytic two-link regressor (compiled step). Otherwise an object with
        ``regressor_into`` and ``regressor_parameter_names`` (:class:`RegressorModel`);
        the controller is then a :class:`SlotineLiModel` (Python step).
    """

    name = "slotine_li"
    Ts: float
    Lambda: Any
    K_D: Any
    Gamma: Any
    adaptation_time: float
    theta_init: Any
    theta_min: Any
    theta_max: Any
    coulomb_velocity: float
    model: Any

    def __new__(cls, *args: Any, **kwargs: Any) -> SlotineLi:
        target = SlotineLiModel if (cls is SlotineLi and kwargs.get("model") is not None) \
            else cls
        return Controller.__new__(target)  # type: ignore[return-value]

    def __init__(self, *, n_joints: int = 2, Ts: float = 0.002,
                 Lambda: Any = DEFAULT_LAMBDA, K_D: Any = (200.0, 80.0), Gamma: Any = None,
                 adaptation_time: float = DEFAULT_ADAPTATION_TIME, theta_init: Any = "zeros",
                 theta_min: Any = None, theta_max: Any = None, coulomb_velocity: float = 0.0,
                 model: Any = None) -> None:
        self._store(n_joints=n_joints, Ts=Ts, Lambda=Lambda, K_D=K_D, Gamma=Gamma,
                    adaptation_time=adaptation_time, theta_init=theta_init,
                    theta_min=theta_min, theta_max=theta_max,
                    coulomb_velocity=coulomb_velocity, model=model)

    # --- sizing rule --------------------------------------------------------------------
    @classmethod
    def build_for(cls, plant: Any, Ts: float, /, *, reference: Any = None,
                  nominal_scale: float = 1.0, **hyper: Any) -> SlotineLi:
        """Lambda = 20 I; K_D = 0.4 diag(tau_max) (N m s/rad; ConfigError for infinite
        limits unless K_D is given); Gamma by :func:`adaptation_gains` along the
        ``reference`` (the default box without one). The analytic regressor when the
        plant's parameterisation is :data:`TWO_LINK_THETA`, else the plant's
        ``nominal_copy(nominal_scale)`` as the structure model."""
        m = int(plant.n_joints)
        kw: dict[str, Any] = {"n_joints": m, "Ts": Ts, **hyper}
        if "K_D" not in kw:
            kw["K_D"] = K_D_FRACTION * torque_limits(plant, "slotine_li", ("K_D",))
        names = getattr(plant, "regressor_parameter_names", None)
        analytic = m == 2 and names is not None and tuple(names()) == TWO_LINK_THETA
        if not analytic and "model" not in kw:
            if not isinstance(plant, RegressorModel) or not hasattr(plant, "nominal_copy"):
                raise ConfigError("controller.kind", "slotine_li",
                                  f"a plant with a regressor (the two-link arm or a "
                                  f"Pinocchio plant), not {type(plant).__name__}")
            kw["model"] = plant.nominal_copy(nominal_scale)
        c = cls(**kw)
        if kw.get("Gamma") is None:
            c.Gamma = c.sized_gamma(reference)
        return c

    def sized_gamma(self, reference: Any = None) -> np.ndarray:
        """Gamma by :func:`adaptation_gains` along ``reference`` (the default box if
        None) with this controller's K_D and adaptation_time."""
        m = joint_count(self.name, self.n_joints)
        K_D = self._positive("K_D", self.K_D, m)
        T_a = self._number("adaptation_time", self.adaptation_time, positive=True)
        return adaptation_gains(self._regressor_fn(m), excitation(reference, m), K_D, T_a)

    # --- validation ---------------------------------------------------------------------
    def _number(self, key: str, value: Any, positive: bool = False) -> float:
        x = float(as_matrix(f"{self.name}.{key}", value, ()))
        if not (x > 0 if positive else x >= 0):
            raise ConfigError(f"{self.name}.{key}", value,
                              "a number > 0" if positive else "a number >= 0")
        return x

    def _positive(self, key: str, value: Any, m: int) -> np.ndarray:
        a = as_matrix(f"{self.name}.{key}", value, (m,))
        if np.any(a <= 0):
            raise ConfigError(f"{self.name}.{key}", value, f"{m} numbers > 0 (diagonal)")
        return a

    def _theta_names(self, m: int) -> tuple[str, ...]:
        if self.model is None:
            if m != 2:
                raise ConfigError(f"{self.name}.model", None,
                                  "a structure model with a regressor for m != 2 joints "
                                  "(the analytic regressor is the two-link arm's)")
            return TWO_LINK_THETA
        if not isinstance(self.model, RegressorModel):
            raise ConfigError(f"{self.name}.model", self.model,
                              "a structure model with regressor_into(q, dq, dq_r, ddq_r, Y) "
                              "and regressor_parameter_names()")
        if int(getattr(self.model, "n_joints", m)) != m:
            raise ConfigError(f"{self.name}.model", self.model, f"a model with {m} joints")
        return tuple(self.model.regressor_parameter_names())

    def _regressor_fn(self, m: int) -> Any:
        nt = len(self._theta_names(m))
        if self.model is None:
            cv = self._number("coulomb_velocity", self.coulomb_velocity)
            return _two_link_regressor_py(cv)
        return _model_regressor_py(self.model, m, nt)

    def _theta_vector(self, key: str, value: Any, nt: int, fill: float) -> np.ndarray:
        if value is None:
            return np.full(nt, fill)
        return real_or_inf(f"{self.name}.{key}", value, nt)

    def sized_to(self, identification: Any, Ts: float) -> dict[str, Any]:
        """K_D held to the sampled loop gain K_D b_max Ts <= LOOP_GAIN of an
        identification (:func:`nsmc.controllers.sizing.slope_factor`); Gamma by the
        smallest of those factors times IDENTIFIED_GAMMA_FACTOR."""
        from .sizing import slope_factor

        K_D = np.broadcast_to(np.asarray(self.K_D, float), (int(self.n_joints),))
        f = slope_factor(K_D, identification, Ts)
        out: dict[str, Any] = {"K_D": K_D * f}
        if self.Gamma is not None:
            out["Gamma"] = (np.asarray(self.Gamma, float) * float(np.min(f))
                            * IDENTIFIED_GAMMA_FACTOR)
        return out

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        m = joint_count(self.name, self.n_joints)
        if self.model is not None and type(self) is SlotineLi:
            raise ConfigError(f"{self.name}.model", self.model,
                              "None on this instance: construct SlotineLi(model=...) for a "
                              "structure model's regressor")
        names = self._theta_names(m)
        nt = len(names)
        Ts = self._number("Ts", self.Ts, positive=True)
        lam = self._positive("Lambda", self.Lambda, m)
        K_D = self._positive("K_D", self.K_D, m)
        cv = self._number("coulomb_velocity", self.coulomb_velocity)
        # checked even where a given Gamma leaves it unused (sized_gamma reads it)
        self._number("adaptation_time", self.adaptation_time, positive=True)
        if self.Gamma is None:
            gam = self.sized_gamma(None)
        else:
            gam = as_matrix(f"{self.name}.Gamma", self.Gamma, (nt,))
            if np.any(gam < 0):
                raise ConfigError(f"{self.name}.Gamma", self.Gamma,
                                  f"{nt} numbers >= 0 (the diagonal of Gamma)")
        lo = self._theta_vector("theta_min", self.theta_min, nt, -np.inf)
        hi = self._theta_vector("theta_max", self.theta_max, nt, np.inf)
        if np.any(lo > hi):
            raise ConfigError(f"{self.name}.theta_min", lo.tolist(), "<= theta_max elementwise")
        if isinstance(self.theta_init, str):
            if self.theta_init == "zeros":
                th0 = np.zeros(nt)
            elif self.theta_init == "model" and self.model is not None:
                th0 = np.asarray(self.model.regressor_parameters(), dtype=float).copy()
            else:
                raise ConfigError(f"{self.name}.theta_init", self.theta_init,
                                  "'zeros', 'model' (with a structure model) or "
                                  f"{nt} numbers")
        else:
            th0 = as_matrix(f"{self.name}.theta_init", self.theta_init, (nt,))
        project = bool(np.any(np.isfinite(lo)) or np.any(np.isfinite(hi)))
        if project:
            th0 = np.clip(th0, lo, hi)
        p = np.concatenate([[m, nt, Ts, float(project), cv], lam, K_D, gam, lo, hi])
        s = np.zeros(sl_offsets(m, nt)[-1])
        s[:nt] = th0
        return p, s

    def state_layout(self) -> StateLayout:
        """theta_hat (learned), then scratch: Y (m, nt), s, q_r', q_r'' (m)."""
        m = int(self.n_joints)
        nt = len(self._theta_names(m))
        return StateLayout([("theta_hat", (nt,)), ("Y", (m, nt)), ("s", (m,)),
                            ("dq_r", (m,)), ("ddq_r", (m,))], n_learned=1)

    @property
    def theta_names(self) -> tuple[str, ...]:
        """Names of theta_hat's entries (the regressor's columns)."""
        return self._theta_names(int(self.n_joints))

    @property
    def capabilities(self) -> Capabilities:
        """A sliding variable (s, Slotine-Li's sign), an equivalent control (Y theta_hat),
        learned parameters. ``needs_model`` is False: it is never handed the nominal
        M_hat, h_hat; a structure model, where given, provides only the regressor (and
        theta_hat(0) with ``theta_init="model"``)."""
        return Capabilities(needs_model=False, sliding_variable=True,
                            equivalent_control=True, learns=True)


def real_or_inf(name: str, value: Any, n: int) -> np.ndarray:
    """A bound vector (n,): real numbers, +-inf allowed (no NaN)."""
    a = real_array(name, value.tolist() if isinstance(value, np.ndarray) else value,
                   f"{n} numbers (+-inf for no bound)")
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,) or np.any(np.isnan(a)):
        raise ConfigError(name, value, f"{n} numbers (+-inf for no bound)")
    return a


class SlotineLiModel(SlotineLi):
    """:class:`SlotineLi` with a structure model's regressor; the step runs in Python
    (two compiled calls around ``model.regressor_into``; no allocation of its own)."""

    def reset(self, seed: int | None = 0) -> SlotineLiModel:
        super().reset(seed)
        assert self.state_ is not None
        m = int(self.n_joints)
        nt = int(self.params_[1])  # type: ignore[index]
        o = sl_offsets(m, nt)
        s = self.state_
        self._Y = s[o[7]:o[8]].reshape(m, nt)
        self._dqr = s[o[9]:o[10]]
        self._ddqr = s[o[10]:o[11]]
        self._reg = self.model.regressor_into
        return self

    def step(self, t: float, q: np.ndarray, dq: np.ndarray, qd: np.ndarray,
             dqd: np.ndarray, ddqd: np.ndarray) -> np.ndarray:
        p, s = self.params_, self.state_
        sl_surface(p, s, q, dq, qd, dqd, ddqd)
        self._reg(q, dq, self._dqr, self._ddqr, self._Y)
        sl_law(p, s, self._tau, self._diag)
        return self._tau

    __call__ = step
