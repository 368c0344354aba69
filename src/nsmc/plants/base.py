"""The plant protocol and the capabilities a plant may declare.

A plant is the *simulated* robot. Controllers never see it; a model-based controller
is handed its own nominal model instead (a separate instance, :meth:`VariantPlant.nominal_copy`).

A user's own plant needs only ``n_joints``, ``tau_max``, ``forward_dynamics`` and
``advance`` (:class:`Plant`); :class:`PlantBase` supplies RK4 integration (``advance``)
and generic joint names on top of ``forward_dynamics``. Plants with their own
integrator (MuJoCo) override ``advance``.

Capabilities beyond :class:`Plant` are declared as protocols, so that a consumer asks
``isinstance(plant, DynamicsModel)`` instead of probing attribute names:

=========================  ================================================================
protocol                   members
=========================  ================================================================
:class:`Plant`             ``n_joints``, ``tau_max``, ``forward_dynamics``, ``advance``
:class:`NamedJoints`       ``joint_names`` (tuple of m str)
:class:`DynamicsModel`     ``n_joints``, ``mass_matrix(q)``, ``bias(q, dq)``: a nominal model
:class:`InPlaceDynamics`   ``mass_matrix_into(q, M)``, ``bias_into(q, dq, h)`` (no allocation)
:class:`NominalCopy`       ``nominal_copy(scale)``: a model-based controller's own model
:class:`VariantPlant`      :class:`Plant` + ``nominal_copy(scale)``, ``changed(payload,
                           friction_scale)``
=========================  ================================================================

:func:`check_plant` runs the conformance checks that apply to a plant: the
:class:`Plant` checks always, and the checks of every capability it declares; it
returns a :class:`PlantReport` naming the capabilities the plant lacks (and what needs
each).
:func:`plant_checks` lists them by name (one test per check and plant).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError

FloatArray = NDArray[np.float64]


# --- protocols -------------------------------------------------------------------------
@runtime_checkable
class Plant(Protocol):
    """Protocol every simulated plant implements.

    Attributes
    ----------
    n_joints : int
        Number of actuated joints m.
    tau_max : ndarray, shape (m,)
        Actuator torque limits, N m (``inf`` for none). The simulator clips to them
        when actuator saturation is on.
    """

    n_joints: int
    tau_max: FloatArray

    def forward_dynamics(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        """Joint accelerations ddq (rad/s^2) for positions q (rad), velocities dq (rad/s)
        and joint torques tau (N m)."""
        ...

    def advance(
        self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float
    ) -> tuple[FloatArray, FloatArray]:
        """State after holding tau constant for h seconds (one integration step)."""
        ...


@runtime_checkable
class NamedJoints(Protocol):
    """A plant whose joints have names (for reports, configs and logs).

    Attributes
    ----------
    joint_names : tuple of str, length m
        Distinct joint names in the plant's joint order.
    """

    @property
    def joint_names(self) -> tuple[str, ...]: ...


@runtime_checkable
class DynamicsModel(Protocol):
    """What a model-based controller needs as its nominal model.

        M(q) q'' + bias(q, q') = tau,   bias = C(q, q') q' + f(q') + g(q)      (1)

    Attributes
    ----------
    n_joints : int
        Number of joints m.
    """

    n_joints: int

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """Joint-space inertia matrix M(q), shape (m, m), symmetric positive definite
        (kg m^2 for revolute joints), at positions q (rad)."""
        ...

    def bias(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """Torque at zero acceleration, C(q, q') q' + f(q') + g(q), shape (m,), N m, at
        positions q (rad) and velocities dq (rad/s); f is the kinetic friction."""
        ...


@runtime_checkable
class InPlaceDynamics(DynamicsModel, Protocol):
    """A :class:`DynamicsModel` that writes into caller-owned buffers (no allocation),
    for compiled or fixed-rate loops."""

    def mass_matrix_into(self, q: FloatArray, M: FloatArray) -> None:
        """Write M(q) (kg m^2) into the (m, m) float64 array M."""
        ...

    def bias_into(self, q: FloatArray, dq: FloatArray, h: FloatArray) -> None:
        """Write bias(q, q') (N m) into the (m,) float64 array h."""
        ...


@runtime_checkable
class NominalCopy(Protocol):
    """A plant that can give a model-based controller its own nominal model."""

    def nominal_copy(self, scale: float = 1.0) -> DynamicsModel:
        """A separate instance for a model-based controller's nominal model.

        Parameters
        ----------
        scale : float
            Factor (> 0) on every mass and inertia and on the friction coefficients:
            1 gives an exact model, other values a model mismatch.
        """
        ...


@runtime_checkable
class VariantPlant(NominalCopy, Plant, Protocol):
    """A plant that can build its own variants: a controller's nominal model and the
    plant after a parameter change (a payload, worn joints)."""

    def nominal_copy(self, scale: float = 1.0) -> DynamicsModel:
        """A separate instance for a model-based controller's nominal model
        (:meth:`NominalCopy.nominal_copy`)."""
        ...

    def changed(self, payload: float = 0.0, friction_scale: float = 1.0) -> Plant:
        """A new plant after a parameter change (this plant is not modified).

        Parameters
        ----------
        payload : float
            Point mass added at the plant's payload point (the tip, where it has one),
            kg.
        friction_scale : float
            Factor (>= 0) on the viscous and Coulomb friction coefficients.
        """
        ...


#: capability -> (protocol, its members as a user writes them, what needs it)
CAPABILITIES: dict[str, tuple[type, tuple[str, ...], str]] = {
    "Plant": (Plant, ("n_joints", "tau_max", "forward_dynamics(q, dq, tau)",
                      "advance(q, dq, tau, h)"), "every command"),
    "NamedJoints": (NamedJoints, ("joint_names",), "joint names in figures and records "
                                                   "(joint1.. without it)"),
    "DynamicsModel": (DynamicsModel, ("mass_matrix(q)", "bias(q, dq)"),
                      "a nominal model, the feasibility check of a reference, the "
                      "equivalent-control metrics"),
    "NominalCopy": (NominalCopy, ("nominal_copy(scale)",),
                    "the model-based controllers (their own nominal model)"),
    "VariantPlant": (VariantPlant, ("nominal_copy(scale)",
                                    "changed(payload, friction_scale)"),
                     "[change] sections, the suite's payload and friction scenarios, "
                     "[plant] payload"),
}


def missing_members(plant: Any, capability: str) -> list[str]:
    """The members of ``capability`` (a key of :data:`CAPABILITIES`) that ``plant``
    lacks, as a user writes them (``"changed(payload, friction_scale)"``); [] if it has
    them all."""
    _, members, _ = CAPABILITIES[capability]
    return [m for m in members if not hasattr(plant, m.partition("(")[0])]


# private: used by the checks only (optional methods of the plants that have them)
@runtime_checkable
class _InverseDynamics(Protocol):
    def inverse_dynamics(self, q: FloatArray, dq: FloatArray, ddq: FloatArray
                         ) -> FloatArray: ...


@runtime_checkable
class _Friction(Protocol):
    def friction(self, dq: FloatArray) -> FloatArray: ...


# --- helpers shared by the plants --------------------------------------------------------
def joint_vector(field: str, value: Any, default: Any, m: int, *,
                 positive: bool = False) -> FloatArray:
    """A per-joint vector from a scalar or a sequence, validated.

    Parameters
    ----------
    field : str
        Name used in the ConfigError (e.g. ``"friction_viscous"``).
    value : float, sequence of float or None
        A number for every joint, or one per joint; None takes ``default``.
    default : array-like, shape (m,)
        Used when ``value`` is None.
    m : int
        Number of joints.
    positive : bool
        Require numbers > 0, ``inf`` allowed (limits); otherwise finite numbers >= 0
        (coefficients).

    Returns
    -------
    ndarray, shape (m,)
        A new float64 array.
    """
    if value is None:
        v = np.array(default, dtype=float).reshape(-1)
    else:
        try:
            v = np.broadcast_to(np.asarray(value, dtype=float), (m,)).copy()
        except (TypeError, ValueError) as exc:
            raise ConfigError(field, value, f"a number or {m} numbers") from exc
    if v.shape != (m,):
        raise ConfigError(field, value, f"{m} numbers, one per joint")
    if positive:
        if np.any(np.isnan(v)) or np.any(v <= 0):
            raise ConfigError(field, value, "numbers > 0 (inf for no limit)")
    elif not (np.all(np.isfinite(v)) and np.all(v >= 0)):
        raise ConfigError(field, value, "finite numbers >= 0")
    return v


def point3(field: str, value: Any) -> FloatArray:
    """A point or offset (x, y, z), m: three finite numbers as a new float64 array.

    Raises
    ------
    ConfigError
        ``field`` if ``value`` is not three finite numbers.
    """
    try:
        v = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(field, value, "three finite numbers (m)") from exc
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ConfigError(field, value, "three finite numbers (m)")
    return v


def joint_names_or_default(names: Iterable[str | None] | None, m: int) -> tuple[str, ...]:
    """Joint names as a tuple of m distinct str, generic names where none is given.

    Parameters
    ----------
    names : iterable of str or None, or None
        Names in joint order; None (all) or an empty/None entry gets ``"joint<i>"``
        (1-based), made distinct from the given names if one of them is already taken.
    m : int
        Number of joints.

    Raises
    ------
    ConfigError
        ``joint_names`` if the count is not m, an entry is not a str, or two given
        names are equal.
    """
    given: list[str | None] = [None] * m if names is None else list(names)
    if len(given) != m or not all(n is None or isinstance(n, str) for n in given):
        raise ConfigError("joint_names", names, f"{m} names (str), one per joint")
    named = [n for n in given if n]
    if len(set(named)) != len(named):
        raise ConfigError("joint_names", names, "distinct names")
    taken = set(named)
    out = []
    for i, n in enumerate(given):
        if not n:
            n, k = f"joint{i + 1}", 1
            while n in taken:  # an unnamed joint beside one called "joint<i>"
                n, k = f"joint{i + 1}_{k}", k + 1
            taken.add(n)
        out.append(n)
    return tuple(out)


def rk4_step(plant: Plant, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float):
    """One classical fourth-order Runge-Kutta step of q'' = FD(q, q', tau), tau held."""
    a1 = plant.forward_dynamics(q, dq, tau)
    q2, dq2 = q + 0.5 * h * dq, dq + 0.5 * h * a1
    a2 = plant.forward_dynamics(q2, dq2, tau)
    q3, dq3 = q + 0.5 * h * dq2, dq + 0.5 * h * a2
    a3 = plant.forward_dynamics(q3, dq3, tau)
    q4, dq4 = q + h * dq3, dq + h * a3
    a4 = plant.forward_dynamics(q4, dq4, tau)
    q_next = q + (h / 6.0) * (dq + 2.0 * dq2 + 2.0 * dq3 + dq4)
    dq_next = dq + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return q_next, dq_next


class PlantBase(ABC):
    """Convenience base class: implement ``forward_dynamics``; get RK4 ``advance`` and
    ``joint_names`` (generic ``"joint1"``, ... unless a subclass sets them)."""

    n_joints: int
    tau_max: FloatArray

    @abstractmethod
    def forward_dynamics(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        """Joint accelerations (rad/s^2) for q (rad), q' (rad/s) and tau (N m)."""

    def advance(
        self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float
    ) -> tuple[FloatArray, FloatArray]:
        return rk4_step(self, q, dq, tau, h)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names, tuple of m str (validated on assignment)."""
        names = self.__dict__.get("_joint_names")
        return names if names is not None else joint_names_or_default(None, self.n_joints)

    @joint_names.setter
    def joint_names(self, names: Iterable[str | None] | None) -> None:
        self._joint_names = joint_names_or_default(names, int(self.n_joints))


# --- conformance checks ----------------------------------------------------------------
# Each check takes (plant, seed) and raises AssertionError with a reason. States are
# drawn in free motion: q, q' uniform in [-1, 1] (rad, rad/s), |q'| well outside any
# stiction band, so forward dynamics is M^-1 (tau - bias) with kinetic friction.
_N_STATES = 5


def _states(m: int, seed: int) -> Iterable[tuple[FloatArray, FloatArray, FloatArray]]:
    rng = np.random.default_rng(seed)
    for _ in range(_N_STATES):
        q = rng.uniform(-1.0, 1.0, m)
        dq = rng.uniform(-1.0, 1.0, m)
        dq = np.where(np.abs(dq) < 0.1, 0.1, dq)  # clear of stiction bands
        yield q, dq, rng.uniform(-1.0, 1.0, m)


def _close(a: Any, b: Any, rtol: float, what: str) -> None:
    """max |a - b| <= rtol (1 + max |b|): relative to the size of the quantity."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = 1.0 + float(np.max(np.abs(b))) if b.size else 1.0
    err = float(np.max(np.abs(a - b))) if b.size else 0.0
    assert err <= rtol * scale, f"{what}: max error {err:.3g} > {rtol:g} (1 + {scale - 1:.3g})"


def check_protocol(plant: Any, seed: int = 0) -> None:
    """The :class:`Plant` members: ``n_joints`` >= 1, ``tau_max`` of shape (m,) > 0."""
    assert isinstance(plant, Plant), f"{type(plant).__name__} does not implement Plant"
    m = int(plant.n_joints)
    assert m >= 1, f"n_joints = {m}"
    tau_max = np.asarray(plant.tau_max, dtype=float)
    assert tau_max.shape == (m,), f"tau_max has shape {tau_max.shape}, expected ({m},)"
    assert np.all(tau_max > 0), "tau_max must be positive"


def check_forward_dynamics(plant: Any, seed: int = 0) -> None:
    """``forward_dynamics`` returns finite (m,) accelerations and leaves its inputs."""
    m = int(plant.n_joints)
    tau_scale = np.minimum(np.asarray(plant.tau_max, dtype=float), 10.0)
    for q, dq, u in _states(m, seed):
        tau = u * tau_scale
        args = (q.copy(), dq.copy(), tau.copy())
        ddq = np.asarray(plant.forward_dynamics(*args))
        assert ddq.shape == (m,), f"forward_dynamics returned shape {ddq.shape}"
        assert np.all(np.isfinite(ddq)), "forward_dynamics returned non-finite values"
        for a, b in zip(args, (q, dq, tau), strict=True):
            assert np.array_equal(a, b), "forward_dynamics modified its inputs"


def check_advance(plant: Any, seed: int = 0) -> None:
    """``advance`` over h -> 0 moves the state along (q', forward_dynamics)."""
    m = int(plant.n_joints)
    tau_scale = np.minimum(np.asarray(plant.tau_max, dtype=float), 10.0)
    h = 1e-6
    for q, dq, u in _states(m, seed):
        tau = u * tau_scale
        ddq = np.asarray(plant.forward_dynamics(q.copy(), dq.copy(), tau.copy()))
        q1, dq1 = plant.advance(q.copy(), dq.copy(), tau.copy(), h)
        assert np.asarray(q1).shape == (m,) and np.asarray(dq1).shape == (m,)
        np.testing.assert_allclose((np.asarray(q1) - q) / h, dq, rtol=1e-3, atol=1e-3,
                                   err_msg="advance: dq/dt != q' over a tiny step")
        np.testing.assert_allclose((np.asarray(dq1) - dq) / h, ddq, rtol=1e-2, atol=1e-2,
                                   err_msg="advance: ddq/dt != forward_dynamics over a tiny step")


def check_joint_names(plant: Any, seed: int = 0) -> None:
    """``joint_names`` is a tuple of m distinct non-empty str."""
    names = plant.joint_names
    m = int(plant.n_joints)
    assert isinstance(names, tuple), f"joint_names is a {type(names).__name__}, not a tuple"
    assert len(names) == m, f"joint_names has {len(names)} names for {m} joints"
    assert all(isinstance(n, str) and n for n in names), f"joint_names {names}: not all str"
    assert len(set(names)) == m, f"joint_names {names} are not distinct"


def check_dynamics_model(plant: Any, seed: int = 0) -> None:
    """M(q) symmetric positive definite; bias finite; M q'' + bias agrees with
    ``inverse_dynamics`` (if the plant has it) and is inverted by ``forward_dynamics``
    (if it is a plant), to 1e-9 relative to the size of each quantity (the shipped
    plants agree to 3e-14: away from rest MuJoCo's dry-friction constraint force sits
    exactly at its bound F_c, the kinetic level ``bias`` uses)."""
    m = int(plant.n_joints)
    for q, dq, ddq in _states(m, seed):
        M = np.asarray(plant.mass_matrix(q.copy()), dtype=float)
        assert M.shape == (m, m), f"mass_matrix returned shape {M.shape}"
        assert np.all(np.isfinite(M)), "mass_matrix returned non-finite values"
        _close(M, M.T, 1e-12, "mass_matrix is not symmetric")
        eig = np.linalg.eigvalsh(0.5 * (M + M.T))
        assert eig[0] > 1e-12 * max(1.0, eig[-1]), \
            f"mass_matrix is not positive definite (eigenvalues {eig})"
        h = np.asarray(plant.bias(q.copy(), dq.copy()), dtype=float)
        assert h.shape == (m,), f"bias returned shape {h.shape}"
        assert np.all(np.isfinite(h)), "bias returned non-finite values"
        tau = M @ ddq + h
        if isinstance(plant, _InverseDynamics):
            _close(plant.inverse_dynamics(q.copy(), dq.copy(), ddq.copy()), tau, 1e-9,
                   "inverse_dynamics != M q'' + bias")
        if isinstance(plant, Plant):
            _close(plant.forward_dynamics(q.copy(), dq.copy(), tau), ddq, 1e-9,
                   "forward_dynamics(M q'' + bias) != q''")


def _array_attributes(obj: Any) -> dict[str, np.ndarray]:
    return {k: v for k, v in vars(obj).items() if isinstance(v, np.ndarray)}


def check_variants(plant: Any, seed: int = 0) -> None:
    """``nominal_copy(1)`` is a separate instance (no shared arrays) with the same M
    and bias; ``nominal_copy(2)`` has a larger M; ``changed()`` is a copy;
    ``changed(payload=1)`` adds a positive semidefinite, nonzero term to M;
    ``changed(friction_scale=s)`` scales the friction, bias(s) = bias(1) + (s - 1) f.
    Joint names carry over."""
    m = int(plant.n_joints)
    exact = plant.nominal_copy(1.0)
    assert exact is not plant, "nominal_copy(1.0) returned the plant itself"
    assert isinstance(exact, DynamicsModel), "nominal_copy() is not a DynamicsModel"
    own = _array_attributes(plant)
    for k, v in _array_attributes(exact).items():
        assert not any(np.shares_memory(v, w) for w in own.values()), \
            f"nominal_copy() shares its array {k!r} with the plant"
    heavy = plant.nominal_copy(2.0)
    same = plant.changed()
    assert same is not plant, "changed() returned the plant itself"
    payload = plant.changed(payload=1.0)
    fr0, fr2 = plant.changed(friction_scale=0.0), plant.changed(friction_scale=2.0)
    for variant, what in ((exact, "nominal_copy"), (same, "changed"), (payload, "changed")):
        if isinstance(plant, NamedJoints):
            names = getattr(variant, "joint_names", None)
            assert names == plant.joint_names, f"{what}() lost the joint names: {names}"
    for q, dq, _ in _states(m, seed):
        M = plant.mass_matrix(q)
        h = plant.bias(q, dq)
        _close(exact.mass_matrix(q), M, 1e-12, "nominal_copy(1.0) has another M(q)")
        _close(exact.bias(q, dq), h, 1e-12, "nominal_copy(1.0) has another bias")
        _close(same.mass_matrix(q), M, 1e-12, "changed() has another M(q)")
        _close(same.bias(q, dq), h, 1e-12, "changed() has another bias")
        eig = np.linalg.eigvalsh(heavy.mass_matrix(q) - M)
        assert eig[0] >= -1e-9 * np.abs(M).max() and eig[-1] > 0, \
            f"nominal_copy(2.0) does not increase M(q) (eigenvalues of the change {eig})"
        dM = payload.mass_matrix(q) - M
        eig = np.linalg.eigvalsh(0.5 * (dM + dM.T))
        assert eig[0] >= -1e-9 * np.abs(M).max() and eig[-1] > 1e-12 * np.abs(M).max(), \
            f"changed(payload=1.0) does not increase M(q) (eigenvalues of the change {eig})"
        h0, h2 = fr0.bias(q, dq), fr2.bias(q, dq)
        _close(h2 - h, h - h0, 1e-9, "changed(friction_scale=2.0): friction not doubled")
        if isinstance(plant, _Friction) and callable(plant.friction):
            f = np.asarray(plant.friction(dq), dtype=float)
            _close(h - h0, f, 1e-9, "changed(friction_scale=0.0) leaves friction in bias")
            if np.any(f != 0):
                assert np.any(h2 != h), \
                    "changed(friction_scale=2.0) leaves bias unchanged at q' != 0"


#: name -> (capability the check applies to, check); in the order they run
_CHECKS: dict[str, tuple[type, Callable[[Any, int], None]]] = {
    "protocol": (object, check_protocol),
    "forward_dynamics": (Plant, check_forward_dynamics),
    "advance": (Plant, check_advance),
    "joint_names": (NamedJoints, check_joint_names),
    "dynamics_model": (DynamicsModel, check_dynamics_model),
    "variants": (VariantPlant, check_variants),
}


def plant_checks(plant: Any) -> list[tuple[str, Callable[[Any, int], None]]]:
    """The conformance checks that apply to ``plant``, as (name, check) in run order.

    ``protocol`` always applies; the others only to a plant that implements
    :class:`Plant` and the capability each one checks (:class:`NamedJoints`,
    :class:`DynamicsModel`, :class:`VariantPlant`). Each check is called as
    ``check(plant, seed)`` and raises AssertionError with a reason.
    """
    if not isinstance(plant, Plant):
        return [("protocol", check_protocol)]
    return [(name, fn) for name, (cap, fn) in _CHECKS.items() if isinstance(plant, cap)]


@dataclass(frozen=True)
class PlantReport:
    """What :func:`check_plant` found: the checks that ran and passed, the capabilities
    the plant lacks with their missing members, and (filled by
    :func:`nsmc.controllers.checks.plant_support`) each controller preset that cannot be
    built for it, with the reason.

    Attributes
    ----------
    plant : str
        The plant's class name.
    passed : tuple of str
        Names of the checks that ran (:func:`plant_checks`); all passed.
    missing : dict
        Capability (:data:`CAPABILITIES`) -> the members the plant lacks.
    controllers : dict
        Preset name -> None if it can be built for the plant, else the reason.
    """

    plant: str
    passed: tuple[str, ...]
    missing: dict[str, tuple[str, ...]]
    controllers: dict[str, str | None] = field(default_factory=dict)

    @property
    def unusable(self) -> dict[str, str]:
        """Presets that cannot be built for the plant -> why."""
        return {k: v for k, v in self.controllers.items() if v is not None}

    def lines(self) -> list[str]:
        """The report as text lines."""
        out = [f"{self.plant}: checks passed: {', '.join(self.passed)}"]
        for cap, members in self.missing.items():
            out.append(f"lacks {cap} ({', '.join(members)}): needed by "
                       f"{CAPABILITIES[cap][2]}")
        if self.controllers:
            ok = [k for k, v in self.controllers.items() if v is None]
            out.append(f"controllers that build for it ({len(ok)}): {', '.join(ok) or '-'}")
            out += [f"not usable: {k}: {v}" for k, v in self.unusable.items()]
        return out

    def __str__(self) -> str:
        return "\n".join(self.lines())


def capability_gaps(plant: Any) -> dict[str, tuple[str, ...]]:
    """Capability -> the members ``plant`` lacks, for every capability it does not
    fully have (:data:`CAPABILITIES`)."""
    gaps = {cap: tuple(missing_members(plant, cap)) for cap in CAPABILITIES}
    return {k: v for k, v in gaps.items() if v}


def check_plant(plant: Any, seed: int = 0) -> PlantReport:
    """Conformance check for a plant: every check of :func:`plant_checks`, and a report
    of the capabilities it lacks.

    Checks the protocol attributes, output shapes and finiteness, that the plant does
    not modify its inputs, that ``advance`` with h -> 0 keeps the state and agrees with
    the plant's own ``forward_dynamics`` to first order, and the declared capabilities
    (joint names; M(q) symmetric positive definite and consistent with the other
    dynamics; nominal copies and changed plants).

    Returns
    -------
    PlantReport
        The checks that passed and the missing capabilities with what needs each
        (``print(report)`` lists them); :func:`nsmc.controllers.checks.plant_support`
        adds the controllers that cannot be built for the plant.

    Raises
    ------
    AssertionError
        Naming the check that failed, ``[name] reason``.
    """
    checks = plant_checks(plant)
    for name, check in checks:
        try:
            check(plant, seed)
        except AssertionError as exc:
            raise AssertionError(f"[{name}] {exc}") from exc
        except Exception as exc:  # a user's plant raising is a failed check, named
            text = str(exc).strip().splitlines()
            raise AssertionError(f"[{name}] raised {type(exc).__name__}: "
                                 f"{text[0] if text else ''}") from exc
    return PlantReport(plant=type(plant).__name__, passed=tuple(n for n, _ in checks),
                       missing=capability_gaps(plant))
