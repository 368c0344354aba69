"""``docs/guide/presets.md``: each controller preset's actual values on the paper arm.

    python -m nsmc.experiments.presets_doc > docs/guide/presets.md

Every registered preset of the package is built for the paper arm
(``TwoLinkArm.paper()``), the paper's reference and Ts = 2 ms by its own sizing rule,
exactly as ``nsmc run`` builds ``[controller] kind = "<preset>"`` for that arm, and its
live hyperparameters (``get_params()``) are listed, the ones that differ from the
class's constructor defaults marked. ``tests/test_presets_doc.py`` fails when the
committed page differs from a fresh one.
"""

from __future__ import annotations

import inspect
import sys
from typing import Any

import numpy as np

from ..controllers.registry import build_controller, presets, summary
from ..plants import TwoLinkArm
from ..report import num
from ..trajectories import paper_reference

TS = 0.002


def _value(v: Any) -> str:
    if isinstance(v, str | bool) or v is None:
        return f"`{v!r}`"
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        return f"`{type(v).__name__}`"  # an object (a nominal model)
    if not np.all(np.isfinite(a)):  # (num() shows a non-finite value as n/a)
        return str(a.tolist() if a.ndim else float(a))
    return num(a.tolist() if a.ndim else float(a))


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, str | bool) or isinstance(b, str | bool) or a is None or b is None:
        return type(a) is type(b) and a == b
    try:
        return bool(np.array_equal(np.asarray(a, float), np.asarray(b, float)))
    except (TypeError, ValueError):
        return a is b


def render() -> str:
    """The page, as markdown."""
    arm, ref = TwoLinkArm.paper(), paper_reference()
    L = ["# Preset values on the paper arm", "",
         "What each `[controller] kind` is on the paper's arm (`TwoLinkArm.paper()`, torque "
         "limits 500 / 200 N m), the paper's reference and Ts = 2 ms: the preset built by "
         "its sizing rule, as `nsmc run` builds it. **bold**: set by the preset or its "
         "sizing rule (differs from the class's constructor default). On another arm the "
         "torque-sized values scale with its limits. Generated "
         "(`python -m nsmc.experiments.presets_doc`); a test keeps it current.", ""]
    for name, p in presets().items():
        if not str(p.cls.__module__).startswith("nsmc."):
            continue
        c = build_controller(name, arm, TS, reference=ref)
        params = c.get_params()
        defaults = {k: q.default for k, q in inspect.signature(p.cls.__init__).parameters.items()
                    if q.default is not inspect.Parameter.empty}
        L += [f"## `{name}`", "", (p.description or summary(p.cls)) + ".", "",
              "| hyperparameter | value |", "|---|---|"]
        for k, v in params.items():
            if k == "nominal":
                continue
            text = _value(v)
            changed = k in defaults and not _same(defaults[k], v)
            L.append(f"| `{k}` | {'**' + text + '**' if changed else text} |")
        L.append("")
    return "\n".join(L)


if __name__ == "__main__":
    sys.stdout.write(render())
