"""``nsmc run CONFIG.toml``: any plant / controller / reference / disturbance from a config.

Writes into the output folder, as ``reproduce`` does: ``metrics.json`` (the same shape,
one controller), ``metrics.csv``, ``report.md``, figures (errors, torques, U_eq and
gains per joint) and the run itself (``runs/<name>.npz``). Every config section, kind
and key: docs/configuration.md (from :mod:`nsmc.scenario.config`).

Exit status: 0 if the simulation succeeded; 1 if it stopped early (diverged, non-finite
state; the reason is printed on stderr and in ``report.md``, and every file is still
written, with the metrics that need the final window left empty); 2 for a bad config
or option (one line on stderr naming the field).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..experiments.cold_start import say_if_compiling
from ..experiments.run_config import run_scenario, task_warnings
from ..scenario.config import load_config, read_toml
from ..sim.simulator import run_samples
from .format import HelpFormatter


def register(sub: Any) -> None:
    p = sub.add_parser("run", help="run a scenario from a TOML config (exit 1 if the "
                                   "simulation fails, 2 on a bad config)",
                       description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("config", help="scenario config (TOML); see examples/")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default results/<config name>/)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (nor the note that kernels are being compiled)")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    if "sweep" in read_toml(args.config):
        raise ConfigError("CONFIG", args.config, "a scenario without a [sweep] table (run it "
                                                 "with nsmc sweep)")
    sc = load_config(args.config)
    out = Path(args.out) if args.out else Path("results") / sc.name
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", str(out), "a folder")
    # the run's size is refused before the note on compiling, so bad input stays one line
    run_samples(sc.duration, sc.options, int(sc.plant.n_joints))
    for line in task_warnings(sc, args.config):
        print(f"nsmc run: warning: {line}", file=sys.stderr)
    if not args.no_progress:
        say_if_compiling([(sc.plant, sc.controller)])
    doc = run_scenario(sc, out, progress=not args.no_progress)
    name, e = next(iter(doc["controllers"].items()))
    rms = e.get("rms_error")
    # a run that stopped before the final window has no RMS to print (None entries)
    has_rms = bool(rms) and all(isinstance(v, int | float) for v in rms)
    print(f"{sc.name}: {name} {'ok' if e['success'] else 'FAILED'}"
          + (f"; final-window RMS error {', '.join(f'{v:.3g}' for v in rms)} rad"
             if has_rms else "") + f"; wrote {out}/")
    if not e["success"]:
        print(f"nsmc run: simulation failed: {e['message']}", file=sys.stderr)
        return 1
    return 0
