"""``nsmc table METRICS.json``: a markdown table of chosen metrics from a metrics document.

Reads the ``metrics.json`` that ``nsmc run``, ``reproduce`` or any pipeline experiment
wrote and prints one row per controller, one column per metric (per-joint values joined
with " / "), optionally with a variant's metrics (e.g. the mid-run payload) beside them.
Docs quote these tables; the command that produced each is written above it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from ..cli_format import HelpFormatter
from ..errors import ConfigError
from ..metrics import METRICS, metric_names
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


def register(sub: Any) -> None:
    p = sub.add_parser("table", help="print a markdown table of metrics from a metrics.json",
                       description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("metrics_json", help="a metrics.json written by run/reproduce")
    p.add_argument("--metrics", metavar="A,B,...", default=",".join(DEFAULT_METRICS),
                   help="comma-separated metric names (default %(default)s)")
    p.add_argument("--variant", metavar="NAME", default=None,
                   help="also show this variant's metrics (e.g. payload)")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    path = Path(args.metrics_json)
    if not path.is_file():
        raise ConfigError("METRICS_JSON", str(path), "an existing metrics.json file")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        doc["controllers"], doc["window"]["final"]
    except (ValueError, KeyError, TypeError, UnicodeDecodeError):
        raise ConfigError("METRICS_JSON", str(path), "a metrics.json written by nsmc") from None
    keys = [k.strip() for k in args.metrics.split(",") if k.strip()]
    bad = [k for k in keys if k not in METRICS]
    if not keys or bad:
        raise ConfigError("--metrics", args.metrics, f"names from {', '.join(metric_names())}")
    print(comparison_table(doc, keys, args.variant), end="")
    return 0
