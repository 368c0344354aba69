"""``nsmc study``: every reading of the paper's open points
(:mod:`nsmc.studies.paper.open_points`)."""

from __future__ import annotations

from typing import Any

from ..io import output_folder
from ..studies.paper import open_points
from ..studies.paper.open_points import VARIANTS, write_study
from .format import HelpFormatter


def register(sub: Any) -> None:
    p = sub.add_parser("study", help="measure every reading of the paper's open points",
                       description=open_points.__doc__, formatter_class=HelpFormatter)
    p.add_argument("--out", metavar="DIR", default="results/study",
                   help="output folder (default %(default)s)")
    p.add_argument("--duration", metavar="S", type=float, default=100.0,
                   help="simulated seconds per run (default %(default)s)")
    p.add_argument("--variants", metavar="A,B,...", default=None,
                   help=f"comma-separated subset of: {', '.join(VARIANTS)}")
    p.add_argument("--seed", metavar="N", type=int, default=0,
                   help="NN1 initialisation seed (default 0)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (nor the note that kernels are being compiled)")
    p.set_defaults(func=_main)


def _main(args: Any) -> int:
    variants = None if args.variants is None else [v.strip() for v in args.variants.split(",")]
    out = output_folder(args.out)
    md = write_study(out, args.duration, variants, args.seed, progress=not args.no_progress)
    print(md)
    print(f"nsmc study: wrote {out}/study.md and {out}/study.json")
    return 0
