"""The controller interface shared by simulation and hardware loops.

A controller is constructed from hyperparameters only, keyword-only and stored as
given (scikit-learn's estimator convention): :meth:`Controller.get_params` reads the
*live* attributes named by the constructor's signature, so what a result records is
what ran; :meth:`set_params` and :meth:`clone` work as in scikit-learn.
``reset(seed)`` validates the hyperparameters, builds the compiled parameter vector
``params_`` and the learned state ``state_``; ``step`` maps what a robot gives at a
sample instant (t, measured q and q', q_d, q_d', q_d'') to joint torques, writing into
preallocated buffers: it allocates nothing per call, prints nothing and never sees the
simulated plant. A model-based controller is given its own *nominal* model (the public
attribute ``nominal``).

A built-in controller is one module: its class, decorated with
:func:`nsmc.controllers.registry.register_controller`, which names its compiled step;
that registration alone makes it known to the compiled loop, configs, sweeps and the
conformance tests (docs/architecture.md). A controller written in Python overrides
:meth:`step` instead and runs on the Python engine.

Learned state (NN1 weights, adapted G and K, integrators) is kept in ``state_``, a
flat vector, apart from the hyperparameters; its named blocks are declared once by the
controller's :meth:`state_layout`, and :meth:`get_state`/:meth:`set_state` and
:meth:`save_state`/:meth:`load_state` expose them by name for warm starts.

Diagnostics vector (length 3m + 3m^2, every controller): [S (m), U_eq (m), U_c (m),
G (m x 2m), K (m x m)]; zeros where a controller has no such term.
"""

from __future__ import annotations

import copy
import inspect
import json
import os
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, real_array
from ..io import atomic_path, read_npz, to_jsonable
from ..plants.base import DynamicsModel, InPlaceDynamics, NominalCopy  # protocols only
from .layout import StateLayout

FloatArray = np.ndarray


def n_diag(m: int) -> int:
    """Length of the diagnostics vector for m joints."""
    return 3 * m + 3 * m * m


@dataclass(frozen=True)
class Capabilities:
    """What a controller has, for metrics, reports and the simulator.

    Attributes
    ----------
    needs_model : bool
        It is handed a nominal model (``mass_matrix``, ``bias``).
    sliding_variable : bool
        Its diagnostics carry a sliding variable S (reaching time is defined).
    equivalent_control : bool
        Its diagnostics carry an equivalent-control term U_eq (its model's, or an
        estimate), which equivalent-control metrics compare with the true one.
    learns : bool
        Its learned state changes while it runs.
    """

    needs_model: bool = False
    sliding_variable: bool = False
    equivalent_control: bool = False
    learns: bool = False

    def to_dict(self) -> dict[str, bool]:
        return asdict(self)


class Controller(ABC):
    """Base class of every controller.

    A subclass either is registered with a compiled step (``@register_controller``) or
    overrides :meth:`step` in Python; constructing one that does neither is refused.
    Subclasses implement ``_build(seed) -> (p, s)`` and store every constructor
    argument as an attribute of the same name.
    """

    #: config kind name, set by ``register_controller``
    kind: str = ""
    #: short name used in result records and error fields
    name: str = "controller"
    needs_model: bool = False
    n_joints: int
    params_: np.ndarray | None
    state_: np.ndarray | None
    _kernel: Any  # the registered compiled step (set by reset)
    _fast: Any
    _in_place: bool  # the nominal model fills M and h in place (InPlaceDynamics)
    _shape: tuple[int] | None  # (m,) once reset
    _fast_checks: bool  # the reduced entry checks input lengths itself

    def __new__(cls, *args: Any, **kwargs: Any) -> Controller:
        from .registry import spec_of

        if spec_of(cls) is None and cls.step is Controller.step:
            raise TypeError(
                f"{cls.__name__} has no compiled step: register it with "
                f"@register_controller(kind=..., kernel=...) (nsmc.controllers.registry) "
                f"or override step() in Python")
        obj = super().__new__(cls)
        obj.params_ = None
        obj.state_ = None
        obj._shape = None  # (m,) once reset: step refuses anything before that
        obj._fast_checks = False
        return obj

    def _store(self, **hyper: Any) -> None:
        """Store the constructor's arguments as attributes of the same names."""
        for k, v in hyper.items():
            setattr(self, k, v)

    # --- hyperparameters (scikit-learn semantics) -------------------------------------
    @classmethod
    def param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [p.name for p in sig.parameters.values()
                if p.name != "self" and p.kind == p.KEYWORD_ONLY]

    def get_params(self) -> dict[str, Any]:
        """The hyperparameters as they are now (the live attributes named by the
        constructor's signature), in signature order."""
        return {k: getattr(self, k) for k in self.param_names()}

    def set_params(self, **params: Any) -> Controller:
        """Set hyperparameters by name (validated at the next :meth:`reset`); returns
        self. Unknown names raise ConfigError."""
        names = self.param_names()
        for k, v in params.items():
            if k not in names:
                raise ConfigError(f"{self.name}.{k}", v, f"a hyperparameter: {', '.join(names)}")
            setattr(self, k, v)
        return self

    def clone(self) -> Controller:
        """A new, unreset controller with copies of the same hyperparameters (a model
        hyperparameter, such as the nominal model, is shared: it is a constant model,
        not state)."""
        kw = {k: (v if isinstance(v, DynamicsModel) else copy.deepcopy(v))
              for k, v in self.get_params().items()}
        return type(self)(**kw)

    @classmethod
    def build_for(cls, plant: Any, Ts: float, /, *, reference: Any = None,
                  nominal_scale: float = 1.0, **hyper: Any) -> Controller:
        """The default preset: this controller for ``plant`` at sample time ``Ts`` (s).

        A subclass overrides this with its sizing rule, from what a user knows: the
        plant's torque limits, the ``reference``'s maxima, the sample time (and a
        nominal model for a model-based controller); the default uses none of them.

        ``n_joints`` comes from the plant and ``Ts`` from the loop where the constructor
        takes them; a model-based controller gets ``plant.nominal_copy(nominal_scale)``
        as its own nominal model (a separate instance). Other hyperparameters keep their
        defaults unless given in ``hyper``.
        """
        names = cls.param_names()
        kw = dict(hyper)
        if "n_joints" in names:
            kw.setdefault("n_joints", int(plant.n_joints))
        if "Ts" in names:
            kw.setdefault("Ts", Ts)  # a config's own controller.Ts is kept (and checked)
        if cls.needs_model:
            kw["nominal"] = nominal_model(plant, nominal_scale)
        return cls(**kw)

    @property
    def capabilities(self) -> Capabilities:
        """What this controller has (override where it depends on hyperparameters)."""
        return Capabilities(needs_model=self.needs_model)

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items() if k != "nominal")
        return f"{type(self).__name__}({args})"

    # --- to implement ----------------------------------------------------------------
    @abstractmethod
    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        """Return (p, s): compiled hyperparameters and initial learned state + scratch."""

    def state_layout(self) -> StateLayout:
        """Named learned-state blocks within ``state_`` (none by default)."""
        return StateLayout(())

    # --- lifecycle -------------------------------------------------------------------
    def reset(self, seed: int | None = 0) -> Controller:
        """(Re)initialise learned state from ``seed``; allocate the step buffers."""
        from .registry import spec_of

        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)
                                 or seed < 0):  # numpy's generators take these only
            raise ConfigError("seed", seed, "an integer >= 0, or None")
        self.params_, self.state_ = self._build(seed)  # validates the hyperparameters
        m = int(self.n_joints)
        self.seed_ = seed
        self._tau = np.zeros(m)
        self._diag = np.zeros(n_diag(m))
        self._M = np.zeros((m, m))
        self._h = np.zeros(m)
        self._shape = (m,)
        spec = spec_of(type(self))
        self._kernel = spec.kernel if spec is not None else None
        # the reduced entry passes no model terms: not for an instance that uses a model
        self._fast = spec.fast_step if spec is not None and not self.needs_model else None
        self._fast_checks = self._fast is not None and spec is not None and spec.fast_step_checks
        # decided once here: a runtime protocol check costs microseconds per step
        self._in_place = isinstance(getattr(self, "nominal", None), InPlaceDynamics)
        return self

    def _ensure(self) -> None:
        if self.state_ is None:
            self.reset(0)

    # --- the step --------------------------------------------------------------------
    def nominal_terms(self, q: FloatArray, dq: FloatArray) -> None:
        """Fill the M_hat and h_hat buffers from the nominal model (model-based only).

        A model with ``mass_matrix_into(q, M)`` and ``bias_into(q, dq, h)`` (the
        compiled two-link arm) writes straight into the buffers: no allocation.
        """
        nominal: Any = getattr(self, "nominal", None)
        if self._in_place:
            nominal.mass_matrix_into(q, self._M)
            nominal.bias_into(q, dq, self._h)
            return
        self._M[...] = nominal.mass_matrix(q)
        self._h[...] = nominal.bias(q, dq)

    def step(self, t: float, q: FloatArray, dq: FloatArray, qd: FloatArray,
             dqd: FloatArray, ddqd: FloatArray) -> FloatArray:
        """Torque (N m) for one sample. Returns an internal buffer: copy to keep it.

        Parameters
        ----------
        t : float
            Sample time, s.
        q, dq : ndarray, shape (m,)
            Measured joint positions (rad) and velocities (rad/s).
        qd, dqd, ddqd : ndarray, shape (m,)
            Reference position (rad), velocity (rad/s), acceleration (rad/s^2).
        """
        # The kernels index m-element buffers without bounds checks: a shorter array
        # would be read past its end. A reduced entry that checks lengths itself costs
        # nothing more; otherwise one tuple comparison per argument, and anything
        # unusual goes to the careful path, which names the argument.
        if self._fast_checks:
            if len(ddqd) != self._shape[0]:  # type: ignore[index]  # unused by the entry
                self._checked_inputs(q, dq, qd, dqd, ddqd)
            try:
                self._fast(self.params_, self.state_, q, dq, qd, dqd, self._tau, self._diag)
            except Exception:
                self._checked_inputs(q, dq, qd, dqd, ddqd)  # raises for a bad input
                raise
            return self._tau
        shape = self._shape
        try:
            ok = (q.shape == shape and dq.shape == shape and qd.shape == shape
                  and dqd.shape == shape and ddqd.shape == shape)
        except AttributeError:
            ok = False
        if not ok:
            q, dq, qd, dqd, ddqd = self._checked_inputs(q, dq, qd, dqd, ddqd)
        # A law that needs neither t, q_d'' nor a model may register a compiled entry
        # with fewer arguments: each array argument costs the dispatcher ~50 ns of type
        # checks (docs/performance.md). Same kernel body, same result.
        fast = self._fast
        if fast is not None:
            fast(self.params_, self.state_, q, dq, qd, dqd, self._tau, self._diag)
            return self._tau
        if self.needs_model:
            self.nominal_terms(q, dq)
        self._kernel(self.params_, self.state_, t, q, dq, qd, dqd, ddqd, self._M, self._h,
                     self._tau, self._diag)
        return self._tau

    __call__ = step

    def _checked_inputs(self, *args: Any) -> tuple[np.ndarray, ...]:
        """The step's array arguments as float arrays of shape (m,), or ValueError
        naming the first one that is not m real numbers."""
        if self._shape is None:
            raise RuntimeError(f"{type(self).__name__}.step called before reset(seed)")
        m = self._shape[0]
        out = []
        for name, a in zip(("q", "dq", "qd", "dqd", "ddqd"), args, strict=True):
            try:
                arr = np.asarray(a)
            except (TypeError, ValueError):  # ragged
                arr = np.asarray(None)
            if arr.shape != (m,) or arr.dtype.kind not in "iuf":
                got = f"shape {arr.shape}, dtype {arr.dtype}"
                raise ValueError(f"{type(self).__name__}.step: {name} must be {m} real "
                                 f"numbers (one per joint), got {got}")
            out.append(arr.astype(float, copy=False))
        return tuple(out)

    @property
    def diagnostics(self) -> dict[str, np.ndarray]:
        """Views of the last step's S, U_eq, U_c (m,), G (m, 2m), K (m, m)."""
        return split_diagnostics(self._diag, int(self.n_joints))

    @property
    def diagnostics_buffer(self) -> np.ndarray:
        """The flat diagnostics vector the last step wrote (a view, see module doc)."""
        return self._diag

    # --- learned state ---------------------------------------------------------------
    def get_state(self) -> dict[str, np.ndarray]:
        """Copies of the learned state blocks, by name."""
        self._ensure()
        assert self.state_ is not None
        return {k: v.copy() for k, v in self.state_layout().views(self.state_).items()}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Load learned state blocks (shapes must match this controller's)."""
        self._ensure()
        assert self.state_ is not None
        self.state_layout().load(self.state_, state)

    def save_state(self, path: str | os.PathLike) -> None:
        """Write the learned state (npz) and the hyperparameters (JSON inside), atomically."""
        path = Path(path)
        state = self.get_state()
        meta = json.dumps({"controller": type(self).__name__,
                           "params": to_jsonable(self.get_params())})
        # typed as Any: numpy's stub would otherwise match the block names against
        # savez's allow_pickle keyword
        arrays: dict[str, Any] = {"__meta__": np.array(meta), **state}
        with atomic_path(path, suffix=".npz") as tmp:
            np.savez(tmp, **arrays)

    def load_state(self, path: str | os.PathLike) -> None:
        """Warm start: load learned state saved by :meth:`save_state`."""
        with read_npz(path, "Controller.save_state") as z:
            meta = json.loads(str(z["__meta__"]))
            if meta["controller"] != type(self).__name__:
                raise ValueError(f"{path} holds a {meta['controller']} state, "
                                 f"not {type(self).__name__}")
            self.set_state({k: z[k] for k in z.files if k != "__meta__"})


def split_diagnostics(diag: np.ndarray, m: int) -> dict[str, np.ndarray]:
    """Name the blocks of a diagnostics vector (or of an array of them, last axis)."""
    n = 2 * m
    lead = diag.shape[:-1]
    return {
        "S": diag[..., 0:m],
        "U_eq": diag[..., m:2 * m],
        "U_c": diag[..., 2 * m:3 * m],
        "G": diag[..., 3 * m:3 * m + m * n].reshape(lead + (m, n)),
        "K": diag[..., 3 * m + m * n:3 * m + m * n + m * m].reshape(lead + (m, m)),
    }


# --- validation helpers shared by the controller modules --------------------------------
def as_matrix(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Validate a gain or limit as a finite float array of the given shape.

    Only real numbers are accepted (no strings, booleans or ragged lists); a scalar is
    broadcast to a 1-D ``shape``; ``shape=()`` validates a single number.

    Parameters
    ----------
    name : str
        Field named in the error, e.g. ``"nsmc.G_init"``.
    value : array-like
        The value as given.
    shape : tuple of int
        Required shape.

    Raises
    ------
    ConfigError
        If ``value`` is not finite real numbers of that shape.
    """
    what = "a finite number" if shape == () else f"finite numbers of shape {shape}"
    shown = value.tolist() if isinstance(value, np.ndarray) else value  # for the message
    a = real_array(name, shown, what)
    if a.ndim == 0 and len(shape) == 1:
        a = np.full(shape, float(a))
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise ConfigError(name, shown, what)
    return a


def joint_count(name: str, n_joints: Any) -> int:
    """m as int; ConfigError ``<name>.n_joints`` unless an integer >= 1."""
    if not (isinstance(n_joints, int | np.integer) and not isinstance(n_joints, bool)
            and n_joints >= 1):
        raise ConfigError(f"{name}.n_joints", n_joints, "an integer >= 1")
    return int(n_joints)


def nominal_model(plant: Any, scale: float = 1.0) -> Any:
    """A model-based controller's own model of ``plant``: ``plant.nominal_copy(scale)``
    (a separate instance; scale multiplies inertias and friction, 1 = exact)."""
    if not (isinstance(scale, int | float) and not isinstance(scale, bool)
            and np.isfinite(scale) and scale > 0):
        raise ConfigError("controller.nominal_scale", scale, "a factor > 0")
    if not isinstance(plant, NominalCopy):
        raise ConfigError("controller.kind", "model-based",
                          f"a plant with nominal_copy(scale) returning its nominal model "
                          f"(mass_matrix(q), bias(q, dq)); {type(plant).__name__} lacks "
                          f"nominal_copy")
    nominal = plant.nominal_copy(float(scale))
    if not isinstance(nominal, DynamicsModel):
        raise ConfigError("controller.kind", "model-based",
                          f"a plant whose nominal_copy(scale) has mass_matrix(q) and "
                          f"bias(q, dq); {type(plant).__name__}'s returns "
                          f"{type(nominal).__name__}")
    return nominal


def check_nominal(name: str, nominal: Any, m: int) -> None:
    """ConfigError ``<name>.nominal`` unless a model with ``mass_matrix``/``bias`` of m
    joints."""
    if not isinstance(nominal, DynamicsModel):
        raise ConfigError(f"{name}.nominal", nominal,
                          "a nominal model with mass_matrix(q) and bias(q, dq)")
    if int(getattr(nominal, "n_joints", m)) != m:
        raise ConfigError(f"{name}.nominal", nominal, f"a model with {m} joints")
