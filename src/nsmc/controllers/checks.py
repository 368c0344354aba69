"""Conformance checks every controller must pass, as named checks.

As scikit-learn's ``parametrize_with_checks``: :func:`controller_checks` yields
``(name, check)`` pairs, so a test parametrised over controllers x checks says which
property broke; :func:`check_controller` runs them all. Each check takes a fresh
controller and raises AssertionError with a reason.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..plants.base import PlantReport
from .base import Controller, n_diag

Check = Callable[[Controller], None]


def _inputs(m: int, seed: int, k: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed + 1000 * k)
    return [rng.uniform(-1, 1, m) for _ in range(5)]


def check_reset_deterministic(c: Controller) -> None:
    """reset(seed) gives the same learned state twice."""
    c.reset(0)
    assert c.state_ is not None, "reset did not build the learned state"
    s0 = c.state_.copy()
    c.reset(0)
    assert np.array_equal(s0, c.state_), "reset(seed) is not deterministic"


def check_step_output(c: Controller) -> None:
    """step returns finite (m,) torques in the same buffer every call and leaves its
    inputs unchanged."""
    m = int(c.n_joints)
    c.reset(0)
    ids = set()
    for k in range(20):
        args = _inputs(m, 0, k)
        copies = [a.copy() for a in args]
        tau = c.step(k * 0.002, *args)
        ids.add(id(tau))
        assert np.shape(tau) == (m,), f"step returned shape {np.shape(tau)}"
        assert np.all(np.isfinite(tau)), "step returned non-finite torque"
        for a, b in zip(args, copies, strict=True):
            assert np.array_equal(a, b), "step modified its inputs"
    assert len(ids) == 1, "step allocated a new output array per call"


def check_diagnostics_shapes(c: Controller) -> None:
    """diagnostics have the documented shapes."""
    m = int(c.n_joints)
    c.reset(0)
    c.step(0.0, *_inputs(m, 0, 0))
    assert c.diagnostics_buffer.shape == (n_diag(m),)
    for key, shp in {"S": (m,), "U_eq": (m,), "U_c": (m,), "G": (m, 2 * m),
                     "K": (m, m)}.items():
        got = c.diagnostics[key].shape
        assert got == shp, f"diagnostics[{key!r}] shape {got} != {shp}"


def check_state_roundtrip(c: Controller) -> None:
    """get_state/set_state round-trips the learned state exactly."""
    m = int(c.n_joints)
    c.reset(0)
    for k in range(5):
        c.step(k * 0.002, *_inputs(m, 0, k))
    assert c.state_ is not None
    before = c.state_.copy()
    c.set_state(c.get_state())
    assert np.array_equal(c.state_, before), "set_state(get_state()) changed state"


def check_params_unchanged(c: Controller) -> None:
    """reset and step leave the hyperparameters as they were."""
    m = int(c.n_joints)
    before = repr(c.get_params())
    c.reset(0)
    for k in range(5):
        c.step(k * 0.002, *_inputs(m, 0, k))
    assert repr(c.get_params()) == before, "hyperparameters changed"


def check_params_live(c: Controller) -> None:
    """get_params reads the live attributes; clone() gives an equal, separate
    controller whose steps equal the original's."""
    params = c.get_params()
    for key, value in params.items():
        # a hyperparameter set after construction is what get_params reports (not a
        # snapshot taken at construction); a fresh object, then the value back
        marker = object()
        c.set_params(**{key: marker})
        live = c.get_params()[key] is marker
        c.set_params(**{key: value})
        assert live, f"get_params()[{key!r}] is not the live value"
    twin = c.clone()
    assert twin is not c and repr(twin.get_params()) == repr(params), "clone differs"
    m = int(c.n_joints)
    c.reset(0)
    twin.reset(0)
    for k in range(5):
        args = _inputs(m, 0, k)
        a = c.step(k * 0.002, *args).copy()
        b = twin.step(k * 0.002, *args).copy()
        assert np.array_equal(a, b), "a clone's torques differ from the original's"


def check_capabilities(c: Controller) -> None:
    """capabilities agree with the class's model flag."""
    caps = c.capabilities
    assert caps.needs_model == c.needs_model, "capabilities.needs_model != needs_model"
    if not c.needs_model:
        assert getattr(c, "nominal", None) is None, "a model-free controller holds a model"


CHECKS: tuple[Check, ...] = (check_reset_deterministic, check_step_output,
                             check_diagnostics_shapes, check_state_roundtrip,
                             check_params_unchanged, check_params_live, check_capabilities)


def controller_checks() -> Iterator[tuple[str, Check]]:
    """(name, check) for every conformance check."""
    for chk in CHECKS:
        yield chk.__name__, chk


def check_controller(controller: Controller, seed: int = 0) -> None:
    """Run every conformance check on ``controller`` (AssertionError names the first
    that fails). ``seed`` is kept for compatibility; the checks seed themselves."""
    for name, chk in controller_checks():
        try:
            chk(controller)
        except AssertionError as exc:
            raise AssertionError(f"{name}: {exc}") from None


def plant_support(plant: Any, Ts: float = 0.002, reference: Any = None,
                  seed: int = 0) -> PlantReport:
    """:func:`nsmc.plants.check_plant` of ``plant``, with every registered preset built
    for it at sample time ``Ts`` (s) and ``reference`` (None: the presets' defaults):
    the report's ``controllers`` maps each preset to None, or to the reason it cannot be
    built (its ConfigError, e.g. the capability it needs and the plant lacks)."""
    from dataclasses import replace

    from ..plants.base import check_plant
    from .registry import build_controller, presets

    report = check_plant(plant, seed)
    reasons: dict[str, str | None] = {}
    for name in presets():
        try:
            build_controller(name, plant, Ts, reference=reference).reset(seed)
            reasons[name] = None
        except ConfigError as exc:
            reasons[name] = exc.allowed
    return replace(report, controllers=reasons)
