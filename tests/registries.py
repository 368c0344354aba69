"""Every extension registry of nsmc, read and restored through its public functions.

``snapshot()`` is the registries' contents (name -> registered object, in order);
``restore(snap)`` puts them back exactly (entries added since removed, removed or
replaced ones registered again, the order kept); ``changes(before, after)`` names what
differs. tests/conftest.py uses them to check that no test leaves a registration behind
(and to undo it when one does), and gives the fixture ``registrations_restored`` to a
test that registers its own controller, plant kind, metric, figure, arm, suite scenario
or C port. ``ModuleRegistrations`` lets a test module register at import (as the recipes
of docs/architecture.md do) for its own tests only.

The built-in registrations are made at import by the modules that hold them;
``import_registrants()`` imports every module of the package that may register
something at import, so that a baseline taken afterwards holds them all.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import re
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

import nsmc

SRC = Path(nsmc.__file__).parent
Snapshot = dict[str, list[tuple[str, Any]]]
#: what the test modules' imports (collection) left registered, found by tests/conftest.py
COLLECTION_LEAKS = pytest.StashKey[list[str]]()


@dataclass(frozen=True)
class Registry:
    """One registry: its entries (name -> object), and how to add and remove one."""

    label: str
    items: Callable[[], dict[str, Any]]
    add: Callable[[str, Any], None]
    remove: Callable[[str], None]
    #: what an entry is compared by (a controller registered again gets a new spec)
    key: Callable[[Any], Any] = lambda obj: obj


def _dict_registry(label: str, table: dict[str, Any]) -> Registry:
    return Registry(label, lambda: dict(table), table.__setitem__,
                    lambda name: table.pop(name, None))


def registries() -> list[Registry]:
    """The registries of docs/architecture.md ("Registries: the only lists"), controller
    classes before presets (removing a class removes its presets)."""
    from nsmc import figures, metrics
    from nsmc.controllers import registry as ctl
    from nsmc.deploy import c_ports
    from nsmc.reference import numpy_loop
    from nsmc.scenario import config
    from nsmc.studies.suite import conditions

    arms = importlib.import_module("nsmc.plants.arms")  # (nsmc.plants.arms is also a function)

    # the registered objects themselves go back (registering again would rebuild them
    # from the arguments this file knows of, dropping any field added since)
    def add_controller(kind: str, spec: Any) -> None:
        ctl._BY_CLASS[spec.cls] = spec
        spec.cls.kind = kind

    def add_preset(name: str, p: Any) -> None:
        ctl._PRESETS[name] = p

    def add_scenario(name: str, s: Any) -> None:
        conditions.register_suite_condition(name, s.description, s.apply,
                                            model_only=s.model_only)

    return [
        Registry("controller", ctl.controller_specs, add_controller, ctl.unregister_controller,
                 lambda s: (s.cls, s.kernel, s.fast_step, s.fast_step_checks)),
        Registry("preset", ctl.presets, add_preset, ctl.unregister_preset),
        _dict_registry("plant kind", config.PLANT_KINDS),
        _dict_registry("metric", metrics.METRICS),
        _dict_registry("figure", figures.FIGURES),
        _dict_registry("numpy reference", numpy_loop.REFERENCES),
        Registry("arm", arms.arms, lambda name, a: arms.register_arm(a), arms.unregister_arm),
        Registry("suite condition", conditions.suite_conditions, add_scenario,
                 conditions.unregister_suite_condition),
        _dict_registry("C port", c_ports.C_PORTS),
    ]


def import_registrants() -> list[str]:
    """Import every module of the package that names a ``register_...`` function (the
    modules that register at import, through a decorator of their own or not, are among
    them); their names. A module whose optional dependency is missing is left out (its
    registrations cannot happen in this environment either)."""
    pattern = re.compile(r"\bregister_[a-z_]+\b")
    names = []
    for path in sorted(SRC.rglob("*.py")):
        if pattern.search(path.read_text(encoding="utf-8")):
            parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            try:
                importlib.import_module(name)
            except ImportError:
                continue
            names.append(name)
    return names


def snapshot() -> Snapshot:
    """Every registry's entries, in order, plus the plugin list of the environment."""
    snap = {r.label: list(r.items().items()) for r in registries()}
    snap["NSMC_PLUGINS"] = [("value", os.environ.get("NSMC_PLUGINS"))]
    return snap


def changes(before: Snapshot, after: Snapshot) -> list[str]:
    """What differs, one phrase per entry ("controller 'toy_pid' added", ...)."""
    keys = {r.label: r.key for r in registries()}
    out = []
    for label, now in after.items():
        key = keys.get(label, lambda obj: obj)
        old = dict(before.get(label, []))
        new = dict(now)
        found = [f"{label} {k!r} added" for k in new if k not in old]
        found += [f"{label} {k!r} removed" for k in old if k not in new]
        found += [f"{label} {k!r} replaced" for k in new if k in old
                  and key(new[k]) != key(old[k])]
        if not found and list(old) != list(new):
            found.append(f"{label} order changed")
        out += found
    return out


def restore(before: Snapshot) -> None:
    """Put every registry back as ``before`` had it (and the plugin list)."""
    for r in registries():
        old = before[r.label]
        now = list(r.items().items())
        if [(k, r.key(v)) for k, v in now] == [(k, r.key(v)) for k, v in old]:
            continue
        for name in list(r.items()):
            r.remove(name)
        for name, obj in old:
            r.add(name, obj)
    (value,) = [v for _, v in before["NSMC_PLUGINS"]]
    if value is None:
        os.environ.pop("NSMC_PLUGINS", None)
    else:
        os.environ["NSMC_PLUGINS"] = value


@contextlib.contextmanager
def restored() -> Iterator[None]:
    """The registries (and the user modules loaded from files) as they were, afterwards."""
    before = snapshot()
    modules = {n for n in sys.modules if n.startswith("nsmc_user.")}
    try:
        yield
    finally:
        restore(before)
        # a user module loaded again later must run (and register) again
        for name in [n for n in sys.modules if n.startswith("nsmc_user.")]:
            if name not in modules:
                del sys.modules[name]


class ModuleRegistrations:
    """Registrations a test module makes at import, for its own tests only.

    ``own = ModuleRegistrations()`` before the module's registrations, ``own.stop()``
    after them (they are taken out of the registries again, so that tests of other
    modules collected later never see them) and ``with own.applied(): ...`` around the
    module's tests (a module-scoped autouse fixture)."""

    def __init__(self) -> None:
        self._before = snapshot()
        self._after: Snapshot | None = None

    def stop(self) -> None:
        self._after = snapshot()
        restore(self._before)

    @contextlib.contextmanager
    def applied(self) -> Iterator[None]:
        assert self._after is not None, "ModuleRegistrations.stop() was not called"
        before = snapshot()
        restore(self._after)
        try:
            yield
        finally:
            restore(before)
