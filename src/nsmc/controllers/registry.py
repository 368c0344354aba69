"""The controller registry: one registration makes a controller known everywhere.

Two things are registered, each by the controller's own module:

* a **controller class** with its compiled step, by the class decorator
  :func:`register_controller`. The step is a numba kernel of the uniform signature
  ``(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag)`` (p: the compiled
  hyperparameters, s: learned state + scratch, M_hat/h_hat: the nominal model's terms
  for model-based laws, tau and diag written in place). From that alone the compiled
  closed loop and the batch run it (through a :class:`nsmc.compiled.KernelRef`, no
  edit of the loop), and the class becomes a config kind of the same name.
* **presets**: named ways to build a controller for a plant, as a config's
  ``[controller] kind`` (``nsmc_recommended``, ``smc_model_free``, ...), by
  :func:`register_preset`. A class registered without presets gets one, its kind,
  built by :meth:`build_for` (``n_joints`` from the plant, ``Ts`` and the nominal model
  where its constructor takes them).

Configs, sweeps, ``nsmc run``, ``reproduce --controllers`` and the conformance tests
read this registry; nothing else lists controllers.
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..compiled import KernelRef
from ..errors import ConfigError


@dataclass(frozen=True)
class ControllerSpec:
    """A registered controller class.

    Attributes
    ----------
    kind : str
        Its name in configs and records.
    cls : type
        The :class:`~nsmc.controllers.base.Controller` subclass.
    kernel : numba dispatcher
        The compiled step, uniform signature (module docstring).
    fast_step : numba dispatcher or None
        Optional entry ``(p, s, q, dq, qd, dqd, tau, diag)`` for laws that need
        neither t, q_d'' nor a model (fewer arguments, less call overhead from Python).
    fast_step_checks : bool
        The fast entry itself raises ValueError when an input's length is not m (so
        ``Controller.step`` skips its own, slower, check on that path).
    two_joint_kernel : numba dispatcher or None
        Optional step of the uniform signature for two joints only, which the analytic
        arm's loop (always two joints) compiles instead of ``kernel``: a kernel that
        specialises its body for m = 2 then compiles only that body there (the same
        operations in the same order, so the same numbers as ``kernel``).
    ref : KernelRef
        The kernel as a compiled loop takes it.
    """

    kind: str
    cls: type[Any]
    kernel: Any
    fast_step: Any = None
    fast_step_checks: bool = False
    two_joint_kernel: Any = None
    ref: KernelRef = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "ref", KernelRef(self.kind, self.kernel))


@dataclass(frozen=True)
class Preset:
    """A named way to build a controller for a plant (a config ``kind``).

    ``build(plant, Ts, reference=..., **hyper)`` returns an unreset controller sized
    for ``plant`` (its torque limits; a nominal model only for model-based ones) and
    the task ``reference`` (its maxima, :func:`nsmc.trajectories.reference_bounds`;
    may be None); ``hyper`` are the config's other keys, checked against ``cls``'s
    constructor by the caller.
    """

    name: str
    cls: type[Any]
    build: Callable[..., Any]
    description: str = ""
    needs_model: bool = False  # it builds a nominal model (takes nominal_scale)
    #: the preset this one is a variant of (the same class and sizing rule with one
    #: hyperparameter fixed, e.g. ``smc_sign`` of ``smc``); None for a preset of its own
    variant_of: str | None = None
    #: keys of the sizing rule itself that ``build`` takes beside ``cls``'s (e.g. a
    #: bandwidth the gains are placed at)
    sizing_keys: tuple[str, ...] = ()


_BY_CLASS: dict[type[Any], ControllerSpec] = {}
_PRESETS: dict[str, Preset] = {}


def register_controller(kind: str, *, kernel: Any, fast_step: Any = None,
                        fast_step_checks: bool = False, two_joint_kernel: Any = None,
                        preset: bool = True) -> Callable[[type[Any]], type[Any]]:
    """Class decorator registering a controller and its compiled step.

    Parameters
    ----------
    kind : str
        Config kind and record name (``[controller] kind = "<kind>"``).
    kernel : numba dispatcher
        Compiled step of the uniform signature (see the module docstring).
    fast_step : numba dispatcher, optional
        Reduced entry for Python calls (see :class:`ControllerSpec`).
    fast_step_checks : bool
        The reduced entry checks its inputs' lengths itself (see :class:`ControllerSpec`).
    two_joint_kernel : numba dispatcher, optional
        The step for two joints only (see :class:`ControllerSpec`).
    preset : bool
        Also register ``kind`` as a preset built by ``cls.build_for`` (default).
    """
    if not (isinstance(kind, str) and kind.isidentifier()):
        raise ValueError(f"controller kind {kind!r} must be an identifier")

    def decorate(cls: type[Any]) -> type[Any]:
        for other in _BY_CLASS.values():
            if other.kind == kind and other.cls.__qualname__ != cls.__qualname__:
                raise ValueError(f"controller kind {kind!r} is already registered by "
                                 f"{other.cls.__name__}")
        cls.kind = kind
        _BY_CLASS[cls] = ControllerSpec(kind, cls, kernel, fast_step, fast_step_checks,
                                        two_joint_kernel)
        if preset and kind not in _PRESETS:
            register_preset(kind, cls, cls.build_for, description=summary(cls))
        return cls

    return decorate


def register_preset(name: str, cls: type[Any], build: Callable[..., Any],
                    description: str = "", needs_model: bool | None = None,
                    variant_of: str | None = None, sizing_keys: tuple[str, ...] = ()) -> None:
    """Register ``name`` as a config kind building a ``cls`` for a plant:
    ``build(plant, Ts, reference=..., **hyper)`` (see :class:`Preset`). ``variant_of``:
    the registered preset this one varies (``presets(variants=False)`` leaves it out);
    ``sizing_keys``: config keys of the sizing rule that ``build`` takes."""
    if variant_of is not None and variant_of not in _PRESETS:
        raise ValueError(f"preset {name!r}: variant_of {variant_of!r} is not a registered "
                         f"preset")
    if not (isinstance(name, str) and name.isidentifier()):
        raise ValueError(f"preset name {name!r} must be an identifier")
    if needs_model is None:  # a class-level flag (an instance-level property: say it)
        flag = getattr(cls, "needs_model", False)
        needs_model = flag if isinstance(flag, bool) else False
    _PRESETS[name] = Preset(name, cls, build, description, needs_model, variant_of,
                            tuple(sizing_keys))


def unregister_controller(kind: str) -> None:
    """Remove controller ``kind`` (every class registered under it) and the presets that
    build those classes; a no-op for an unknown kind. The undo of
    :func:`register_controller`, for a host of plugins or a test that registered its
    own (tests/conftest.py restores the registries after every test)."""
    classes = [c for c, s in _BY_CLASS.items() if s.kind == kind]
    for c in classes:
        del _BY_CLASS[c]
    for name in [n for n, p in _PRESETS.items() if p.cls in classes]:
        del _PRESETS[name]


def unregister_preset(name: str) -> None:
    """Remove preset ``name`` (a no-op if unknown): the undo of :func:`register_preset`."""
    _PRESETS.pop(name, None)


def summary(obj: Any) -> str:
    """The first sentence of ``obj``'s docstring (its first paragraph up to a full stop
    that ends a sentence, "et al." not counted), without the stop."""
    doc = inspect.getdoc(obj) or str(getattr(obj, "__name__", ""))
    para = " ".join(doc.split("\n\n")[0].split())
    return re.split(r"(?<!\bal)\.\s", para)[0].rstrip(".")


def spec_of(cls: type[Any]) -> ControllerSpec | None:
    """The registration of ``cls`` or of its nearest registered base class."""
    for c in cls.__mro__:
        spec = _BY_CLASS.get(c)
        if spec is not None:
            return spec
    return None


def controller_specs() -> dict[str, ControllerSpec]:
    """Every registered controller class, by kind."""
    return {s.kind: s for s in _BY_CLASS.values()}


def presets(variants: bool = True) -> dict[str, Preset]:
    """Every registered preset (config kind), by name, in registration order; with
    ``variants=False`` only those of their own (the set a command runs when it runs
    "every controller": the suite, any-arm's population baselines)."""
    return {n: p for n, p in _PRESETS.items() if variants or p.variant_of is None}


def preset(name: Any) -> Preset:
    """The preset ``name`` (ConfigError ``controller.kind`` if unknown)."""
    p = _PRESETS.get(name) if isinstance(name, str) else None
    if p is None:
        raise ConfigError("controller.kind", name, f"one of {tuple(_PRESETS)}")
    return p


def build_controller(name: str, plant: Any, Ts: float, /, reference: Any = None,
                     identification: Any = None, **hyper: Any) -> Any:
    """Build preset ``name`` for ``plant`` at sample time ``Ts`` (s) and the task
    ``reference`` (its maxima may size the gains; None: the preset's defaults), with
    config overrides ``hyper`` (plus ``nominal_scale`` for model-based controllers);
    unknown keys raise ConfigError naming them.

    ``identification`` (an :class:`nsmc.identify.Identification` or the path of its
    JSON): the rule then also reads what the arm showed. NSMC's presets take it into
    their sizing; a class with ``sized_to(identification, Ts) -> dict`` has those
    hyperparameters replaced (keys given in ``hyper`` are kept as given); a class
    without it (the model-based laws, whose loop does not depend on b) is unchanged
    (docs/identification.md).
    """
    p = preset(name)
    if identification is not None:
        from ..identify.result import as_identification

        ident = as_identification(identification, int(plant.n_joints),
                                  "controller.identification")
        if "identification" in inspect.signature(p.build).parameters:
            return _build_checked(p, plant, Ts, reference, hyper, identification=ident)
        c = _build_checked(p, plant, Ts, reference, hyper)
        adjust = getattr(c, "sized_to", None)
        if adjust is not None:
            c.set_params(**{k: v for k, v in adjust(ident, Ts).items() if k not in hyper})
        return c
    return _build_checked(p, plant, Ts, reference, hyper)


def _build_checked(p: Preset, plant: Any, Ts: float, reference: Any, hyper: dict[str, Any],
                   **extra: Any) -> Any:
    known = [k for k in p.cls.param_names() if k not in ("nominal", "n_joints")]
    keys = (["nominal_scale"] if p.needs_model else []) + list(p.sizing_keys)
    for k, v in hyper.items():
        if k not in known and k not in keys:
            raise ConfigError(f"controller.{k}", v,
                              f"a known key: {', '.join(['kind', *keys, *known])}")
    c = p.build(plant, Ts, reference=reference, **extra, **hyper)
    # what runs is what the caller gave: a preset that fixes a key (the model-free twins
    # fix their networks off) must not drop a given value silently
    params = c.get_params()
    for k, v in hyper.items():
        if k in params and not _same_value(params[k], v):
            raise ConfigError(f"controller.{k}", v, f"left out: kind {p.name!r} sets it "
                                                    f"({k} = {params[k]!r})")
    return c


def _same_value(a: Any, b: Any) -> bool:
    """``a`` and ``b`` are the same hyperparameter value (an array and its list, 2 and
    2.0; a string or flag only itself)."""
    if isinstance(a, str | bool | np.bool_) or isinstance(b, str | bool | np.bool_):
        return type(a) is type(b) and a == b
    try:
        return bool(np.array_equal(np.asarray(a, float), np.asarray(b, float), equal_nan=True))
    except (TypeError, ValueError):
        return a is b
