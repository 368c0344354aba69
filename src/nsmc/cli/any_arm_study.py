"""``nsmc any-arm-study``: the any-arm targets for a grid of variants of the rule
(:mod:`nsmc.studies.any_arm.study`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..studies.any_arm import study
from ..studies.any_arm.study import GRID, QUICK_GRID, run_study, to_markdown
from .format import HelpFormatter
from .options import add_arm_arguments, add_scheduler_arguments


def register(sub: Any) -> None:
    p = sub.add_parser("any-arm-study", help="the any-arm targets for a grid of variants "
                       "of the recommended rule, on Dask", description=study.__doc__,
                       formatter_class=HelpFormatter)
    add_arm_arguments(p)
    p.add_argument("--quick", action="store_true", help="a 2-point grid (NN1 scale 0.5, "
                   "1.0) instead of the full one")
    p.add_argument("--out", metavar="DIR", default="results/any_arm_study",
                   help="output folder (default %(default)s)")
    add_scheduler_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    names = None if args.arms is None else [s for s in args.arms.split(",") if s]
    res = run_study(args.out, arm_names=names, cycles=args.cycles, scheduler=args.scheduler,
                    workers=args.workers, progress=not args.no_progress,
                    grid=QUICK_GRID if args.quick else GRID)
    print(to_markdown(res))
    print(f"nsmc any-arm-study: {res['n_run_now']} of {res['n_points'] * len(res['arms'])} "
          f"runs now; wrote {Path(args.out) / 'any_arm_study.md'}", file=sys.stderr)
    return 0
