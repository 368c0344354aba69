"""No test leaves a registration behind: the registries of docs/architecture.md can be
read, undone and restored through public functions, tests/conftest.py fails a test that
leaves one behind, and no test module's import (collection) leaves one either."""

from __future__ import annotations

import os
import sys

import numpy as np
import registries

from nsmc.controllers import PD, presets
from nsmc.controllers.registry import (
    controller_specs,
    register_controller,
    register_preset,
    unregister_controller,
    unregister_preset,
)
from nsmc.metrics import METRICS, register_metric


def test_no_test_module_leaves_a_registration_at_import(pytestconfig):
    """Collection imports every test module before any test runs: a registration made
    there and not taken out again (registries.ModuleRegistrations) would be seen by the
    tests of every module collected after it."""
    assert pytestconfig.stash.get(registries.COLLECTION_LEAKS, []) == []


def test_every_registry_of_the_architecture_is_watched():
    labels = [r.label for r in registries.registries()]
    assert labels == ["controller", "preset", "plant kind", "metric", "figure",
                      "numpy reference", "arm", "suite condition", "C port"]
    snap = registries.snapshot()
    assert all(snap[label] for label in labels)  # the built-in ones are there


class _ToyPD(PD):
    """A PD under a kind of its own (the compiled step of PD's)."""


def test_unregister_controller_removes_the_class_and_its_presets():
    kernel = controller_specs()["pd"].kernel
    before = registries.snapshot()
    register_controller("toy_pd_kind", kernel=kernel)(_ToyPD)
    register_preset("toy_pd_alias", _ToyPD, _ToyPD.build_for)
    assert {"toy_pd_kind", "toy_pd_alias"} <= set(presets())
    assert registries.changes(before, registries.snapshot()) == [
        "controller 'toy_pd_kind' added", "preset 'toy_pd_kind' added",
        "preset 'toy_pd_alias' added"]
    unregister_controller("toy_pd_kind")
    assert "toy_pd_kind" not in controller_specs()
    assert not {"toy_pd_kind", "toy_pd_alias"} & set(presets())
    assert registries.changes(before, registries.snapshot()) == []
    unregister_controller("toy_pd_kind")  # a no-op once gone
    unregister_preset("toy_pd_alias")


def test_a_registration_left_behind_is_found_and_restore_undoes_it():
    before = registries.snapshot()
    register_metric("toy_peak", unit="N m", title="toy")(lambda r, ctx: np.zeros(2))
    old_rms = METRICS.pop("rms_error")  # a removed one, registered again in its place
    try:
        assert registries.changes(before, registries.snapshot()) == [
            "metric 'toy_peak' added", "metric 'rms_error' removed"]
    finally:
        registries.restore(before)
    assert registries.changes(before, registries.snapshot()) == []
    assert list(METRICS)[: len(before["metric"])] == [k for k, _ in before["metric"]]
    assert METRICS["rms_error"] is old_rms


def test_restore_keeps_the_order_of_every_registry():
    before = registries.snapshot()
    unregister_controller("pd")  # PD and its preset, registered again at the end
    assert "pd" not in presets()
    registries.restore(before)
    assert registries.changes(before, registries.snapshot()) == []
    assert list(presets()) == [k for k, _ in before["preset"]]
    assert list(controller_specs()) == [k for k, _ in before["controller"]]


def test_restored_undoes_registrations_plugins_and_user_modules(tmp_path, monkeypatch):
    """What ``registrations_restored`` does: a user module loaded from a file (which
    registers a metric) and the plugin list of the environment are gone afterwards, so
    that a later test loading the same file runs it, and registers, again."""
    from nsmc.plugins import ENV_VAR, load_plugins

    monkeypatch.delenv(ENV_VAR, raising=False)
    plugin = tmp_path / "toy_plugin.py"
    plugin.write_text("from nsmc.metrics import register_metric\n"
                      "register_metric('toy_plugin_metric', unit='-', title='toy')"
                      "(lambda r, ctx: None)\n")
    for _ in range(2):
        with registries.restored():
            (module,) = load_plugins([str(plugin)])
            assert "toy_plugin_metric" in METRICS and ENV_VAR in os.environ
        assert "toy_plugin_metric" not in METRICS
        assert ENV_VAR not in os.environ
        assert module.__name__ not in sys.modules
