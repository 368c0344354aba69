"""nsmc export-c CONFIG.toml --out DIR [--state FILE] [--seed N]: the controller of a
scenario config as plain C99.

The controller is built from the config exactly as nsmc run builds it (its preset sized
for the config's plant, reference and sample time, with the config's keys), and written
as DIR/nsmc_controller.h and DIR/nsmc_controller.c (see docs/deployment.md): the
hyperparameters baked in, the initial learned state from the seed (default: the
config's [run] seed) or from a learned state saved by Controller.save_state (--state,
a warm start).

Exit status: 0 when written; 2 for a bad config or option, a controller without a C
export or a nominal model without a closed form (one line on stderr naming the field).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..errors import ConfigError


def register(sub: Any) -> None:
    p = sub.add_parser("export-c", help="write a config's controller as C99 source "
                                        "(nsmc_controller.h, nsmc_controller.c)",
                       description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", help="scenario config (TOML), as for nsmc run")
    p.add_argument("--out", required=True, help="output folder for the two C files")
    p.add_argument("--state", default=None,
                   help="learned state file (.npz, Controller.save_state) to start from")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the initial learned state (default: the config's "
                        "[run] seed)")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from ..experiments.config import load_config, read_toml
    from .export_c import render, write_export

    if "sweep" in read_toml(args.config):
        raise ConfigError("CONFIG", args.config, "a scenario without a [sweep] table")
    if args.seed is not None and args.seed < 0:
        raise ConfigError("--seed", args.seed, "an integer >= 0")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", str(out), "a folder")
    sc = load_config(args.config)
    seed = sc.seed if args.seed is None else args.seed
    header, source, info = render(sc.controller, seed=seed, state=args.state)
    h, c = write_export(out, header, source)
    start = f"state from {args.state}" if args.state else f"seed {seed}"
    print(f"{sc.name}: {sc.label} ({info['controller']}, {info['n_joints']} joints, "
          f"{info['state_size']} doubles of state, {start}); wrote {h} and {c}")
    return 0
