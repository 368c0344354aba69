"""``docs/configuration.md``, generated from the registries and the schema itself.

    python -m nsmc.scenario.config_doc > docs/configuration.md

Every table is read from what the config reader accepts: the plant kinds registry, the
controller presets (with each class's constructor, its defaults and its docstring's
first line), the reference kinds, the ``SimOptions`` fields, the disturbance and change
keys. ``tests/test_config_doc.py`` fails when the committed page differs from a fresh
one, so the page cannot drift from the code.
"""

from __future__ import annotations

import inspect
import sys
from dataclasses import MISSING, fields
from typing import Any

from ..controllers.registry import presets, summary
from ..sim import SimOptions
from ..trajectories import REFERENCE_KEYS
from .config import DISTURBANCE_KINDS, PLANT_KINDS, SECTIONS


def _default(value: Any) -> str:
    if value is inspect.Parameter.empty or value is MISSING:
        return "(required)"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _ours(obj: Any) -> bool:
    """Defined in the package (a user's own registrations are not documented here)."""
    return str(getattr(obj, "__module__", "")).startswith("nsmc.")


def render() -> str:
    """The page, as markdown."""
    L = ["# Configuration files", "",
         "A config (TOML) names a plant, a controller, a reference, the loop's options and "
         "the run; `nsmc run CONFIG.toml` runs it and `nsmc sweep` runs a grid of them. "
         "Every unknown section or key, wrong type or value is refused with one line "
         "naming the field (`controller.mu`), the value and what is allowed.",
         "", "This page is generated from the code (`python -m nsmc.scenario.config_doc`); "
         "a test keeps it current.", "",
         f"Sections: {', '.join(f'`[{s}]`' for s in SECTIONS)}.", "",
         "## [plant] kind", "", "| kind | what |", "|---|---|"]
    for name, build in PLANT_KINDS.items():
        if not _ours(build):
            continue
        L.append(f"| `{name}` | {summary(build) or 'a ready robot model'} |")
    L += ["", "Register another with `nsmc.scenario.config.register_plant_kind`.", "",
          "## [controller] kind", "",
          "Every registered preset; the other keys are the class's hyperparameters "
          "(`n_joints` comes from the plant, `nominal` is built from it; model-based "
          "presets also take `nominal_scale`). The values listed are the constructor's "
          "defaults; each preset replaces some of them by its sizing rule, from the "
          "plant's torque limits, the reference and Ts (the class's `build_for`, the "
          "pages of docs/baselines/), unless the config gives them.", "",
          "Every preset also takes `identification = \"ident.json\"`: the JSON written "
          "by `nsmc identify` (a path relative to the config's folder). The sizing rule "
          "then also reads what the arm showed: its control effectiveness b = (M^-1)_jj, "
          "so the laws with a finite feedback slope hold their sampled loop's gain per "
          "sample (each rule's criterion: docs/identification.md).",
          ""]
    tables: dict[str, Any] = {}  # class name -> its hyperparameter table, if it has one
    for name, p in presets().items():
        if not (_ours(p.cls) and _ours(p.build)):
            continue
        extra = " (+ `nominal_scale`)" if p.needs_model else ""
        what = (p.description or summary(p.cls)).rstrip(".")
        table = getattr(p.cls, "hyperparameters", None)
        if table is not None:
            tables[p.cls.__name__] = table
            L += [f"- **`{name}`** ({p.cls.__name__}): {what}{extra}. Keys: the "
                  f"{p.cls.__name__} table below."]
            continue
        params = inspect.signature(p.cls.__init__).parameters
        keys = [f"`{k}` = {_default(v.default)}" for k, v in params.items()
                if k not in ("self", "n_joints", "nominal") and v.kind == v.KEYWORD_ONLY]
        L += [f"- **`{name}`** ({p.cls.__name__}): {what}{extra}. Keys: "
              + ", ".join(keys) + "."]
    for cls_name, table in tables.items():
        L += ["", f"### {cls_name} hyperparameters", "",
              f"The class's table (`{cls_name}.hyperparameters`), from which its "
              "constructor, its validation, its parameter vector and its C export's slot "
              "list are derived. Allowed values are stated for two joints; `slot of p` "
              "names where the compiled step reads the value (`-`: not in it; the initial "
              "learned state or a model). `n_joints` comes from the plant.", "", *table.markdown()]
    L += ["", "## [reference] kind", "", "| kind | keys |", "|---|---|"]
    for kind, ref_keys in REFERENCE_KEYS.items():
        L.append(f"| `{kind}` | {', '.join(f'`{k}`' for k in ref_keys) or '-'} |")
    L += ["", "## [sim]", "", "| key | default |", "|---|---|"]
    for f in fields(SimOptions):
        if f.name in ("disturbance", "change_time", "change_plant"):
            continue
        L.append(f"| `{f.name}` | {_default(f.default)} |")
    L += ["", "`disturbance`, `change_time` and `change_plant` are set by the sections below.",
          "", "## [disturbance]", "",
          f"`kind` one of {', '.join(f'`{k}`' for k in DISTURBANCE_KINDS)}; `amplitude` "
          "(N m, one per joint or one for all), `frequency` (Hz, sine), `start` (s).", "",
          "## [change]", "",
          "`time` (s, inside the run), `payload` (kg at the tip), `friction_scale` "
          "(factor on viscous and Coulomb friction): the plant's `changed(...)`.", "",
          "## [run]", "",
          "`duration` (s, default 20), `seed` (integer >= 0), `initial_error` (rad, one per "
          "joint or one for all).", "",
          "## [sweep]", "",
          "`\"section.key\" = [values, ...]`: the grid is the Cartesian product; values "
          "distinct, keys inside the sections above (`nsmc sweep`).", ""]
    return "\n".join(L)


if __name__ == "__main__":
    sys.stdout.write(render())
