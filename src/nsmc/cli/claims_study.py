"""``nsmc claims-study``: the paper's claims for the recommended NSMC over every reading
(:mod:`nsmc.studies.paper.claims_study`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..studies.paper import claims_study
from ..studies.paper.claims_study import run_study, to_markdown
from .format import HelpFormatter
from .options import add_scheduler_arguments


def register(sub: Any) -> None:
    p = sub.add_parser("claims-study", help="the paper's claims for the recommended NSMC "
                       "over every reading and stabiliser, on Dask",
                       description=claims_study.__doc__, formatter_class=HelpFormatter)
    p.add_argument("--out", metavar="DIR", default="results/claims_study",
                   help="output folder (default %(default)s)")
    p.add_argument("--duration", metavar="S", type=float, default=40.0,
                   help="simulated seconds per run (default %(default)s)")
    add_scheduler_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    res = run_study(args.out, duration=args.duration, scheduler=args.scheduler,
                    workers=args.workers, progress=not args.no_progress)
    print(to_markdown(res))
    print(f"nsmc claims-study: {res['n_run_now']} of {res['n_points']} points run now; "
          f"wrote {Path(args.out) / 'claims_study.md'}", file=sys.stderr)
    return 0
