"""``nsmc table``: a markdown table of metrics from a metrics.json
(:mod:`nsmc.experiments.table`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..experiments import table
from ..experiments.table import DEFAULT_METRICS, comparison_table
from ..metrics import METRICS, metric_names
from .format import HelpFormatter


def register(sub: Any) -> None:
    p = sub.add_parser("table", help="print a markdown table of metrics from a metrics.json",
                       description=table.__doc__, formatter_class=HelpFormatter)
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
