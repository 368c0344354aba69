"""``nsmc check``: is the task feasible and the sample time fast enough for this arm? (the
description is :mod:`nsmc.cli.identify`'s, which covers both commands)"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..identify.check import check_lines
from ..identify.result import as_identification, load_identification
from ..scenario.config import load_config
from . import identify
from .format import HelpFormatter


def _check_main(args: argparse.Namespace) -> int:

    sc = load_config(args.config)
    ident = None
    if args.identification:
        ident = as_identification(args.identification, int(sc.plant.n_joints),
                                  "--identification")
    else:
        given = sc.config.get("controller", {}).get("identification")
        if isinstance(given, str):
            p = Path(given)
            ident = load_identification(p if p.is_absolute() else Path(args.config).parent / p,
                                        "controller.identification")
    lines = check_lines(sc, ident)
    for line in lines:
        print(f"nsmc check: {line}")
    if not lines:
        print("nsmc check: feasible within the torque limits; the sample time suits the "
              "arm's loop")
    return 1 if any(x.startswith("infeasible") for x in lines) else 0


def register(sub: Any) -> None:
    c = sub.add_parser("check", help="is the task feasible and the sample time fast "
                       "enough for this arm?", description=identify.__doc__,
                       formatter_class=HelpFormatter)
    c.add_argument("config", help="the scenario config")
    c.add_argument("--identification", metavar="FILE", default=None,
                   help="an identification JSON (default: the config's "
                        "controller.identification, else the plant's model)")
    c.set_defaults(func=_check_main)
