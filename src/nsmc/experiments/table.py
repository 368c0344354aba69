"""``nsmc table METRICS.json``: a markdown table of chosen metrics from a metrics document.

Reads the ``metrics.json`` that ``nsmc run``, ``reproduce`` or any pipeline experiment
wrote and prints one row per controller, one column per metric (per-joint values joined
with " / "), optionally with a variant's metrics (e.g. the mid-run payload) beside them.
Docs quote these tables; the command that produced each is written above it.
"""

from __future__ import annotations

from typing import Any

from ..metrics import METRICS
from ..report import joint_names, num

DEFAULT_METRICS = ("rms_error", "chattering_index", "peak_control")


def comparison_table(doc: dict[str, Any], metrics: list[str], variant: str | None = None
                     ) -> str:
    """The table (markdown) of ``metrics`` for every controller of ``doc``; with
    ``variant``, the same metrics of that variant run in further columns."""
    first = next(iter(doc["controllers"].values()))
    names = " / ".join(joint_names(doc, len(first["rms_error"])))
    cols = [METRICS[k].title for k in metrics]
    if variant:
        cols += [f"{METRICS[k].title}, {variant}" for k in metrics]
    lines = [f"Per-joint values: {names}; window {num(doc['window']['final'])} s.", "",
             "| controller | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for name, c in doc["controllers"].items():
        cells = [_cell(c, k) for k in metrics]
        if variant:
            v = c.get(variant)
            cells += [_cell(v, k) if v else "-" for k in metrics]
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _cell(entry: dict[str, Any], key: str) -> str:
    if not entry.get("success", True):
        return "failed"
    v = entry.get(key)
    return "n/a" if v is None else " / ".join(num(x) for x in v)
