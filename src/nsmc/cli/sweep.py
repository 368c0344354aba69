"""``nsmc sweep``: run (or resume) a parameter sweep (:mod:`nsmc.experiments.sweep`)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..experiments import sweep
from ..experiments.sweep import run_sweep
from ..scenario.config import read_toml
from .format import HelpFormatter
from .options import add_scheduler_arguments


def register(sub: Any) -> None:
    p = sub.add_parser("sweep", help="run (or resume) a parameter sweep with Dask",
                       description=sweep.__doc__, formatter_class=HelpFormatter)
    p.add_argument("config", help="scenario config with a [sweep] table (TOML)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default results/<name>/)")
    add_scheduler_arguments(p)
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (nor the note that kernels are being compiled)")
    p.set_defaults(func=_main)


def _main(args: Any) -> int:
    path = Path(args.config)
    spec = read_toml(path)
    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers", args.workers, "an integer >= 1")
    out = Path(args.out) if args.out else Path("results") / path.stem
    res = run_sweep(spec, out, base=path.parent, scheduler=args.scheduler,
                    workers=args.workers, progress=not args.no_progress)
    ok = sum(bool(r["success"]) for r in res["points"])
    print(f"{path.stem}: {res['n_points']} points ({res['n_run_now']} run now, "
          f"{res['n_points'] - res['n_run_now']} from earlier), {ok} successful; "
          f"wrote {out}/sweep.csv")
    if ok < res["n_points"]:
        print(f"nsmc sweep: {res['n_points'] - ok} of {res['n_points']} points failed "
              f"(their messages are in sweep.csv and points/)", file=sys.stderr)
        return 1
    return 0
