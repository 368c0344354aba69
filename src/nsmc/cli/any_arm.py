"""The ``nsmc any-arm`` command: standard and config arms (nsmc.studies.any_arm.evaluate) or a
generated population (nsmc.studies.any_arm.population)."""

from __future__ import annotations

import argparse
from typing import Any

from ..errors import ConfigError
from ..studies.any_arm import evaluate as any_arm
from ..studies.any_arm.evaluate import IDENTIFY, SKIP, standard_main
from ..studies.any_arm.population import population_main
from .format import HelpFormatter
from .options import add_arm_arguments


def _main(args: argparse.Namespace) -> int:
    if args.cycles < SKIP + 1:
        raise ConfigError("--cycles", args.cycles, f"an integer >= {SKIP + 1}")
    if args.seeds < 0:
        raise ConfigError("--seeds", args.seeds, "an integer >= 0")
    if args.identify not in IDENTIFY:
        raise ConfigError("--identify", args.identify, f"one of {IDENTIFY}")
    if args.population is not None:
        return population_main(args)
    return standard_main(args)


def register(sub: Any) -> None:
    p = sub.add_parser("any-arm", help="the recommended NSMC on every standard arm against "
                       "its model-free twin", description=any_arm.__doc__,
                       formatter_class=HelpFormatter)
    add_arm_arguments(p)
    p.add_argument("--seeds", type=int, default=10, help="runs for the divergence check "
                   "(default %(default)s)")
    p.add_argument("--out", default="results/any_arm", help="output folder "
                   "(default %(default)s)")
    p.add_argument("--config", metavar="FILE", action="append", default=None,
                   help="also (without --arms: only) the arm of this config: its plant, "
                        "periodic reference and [sim] section, sensors included "
                        "(repeatable)")
    p.add_argument("--doc", default=None, help="also rewrite the table in this markdown file")
    p.add_argument("--marker", metavar="NAME", default="any-arm",
                   help="--doc's markers <!-- NAME:begin --> .. <!-- NAME:end --> "
                        "(default %(default)s)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=None,
                   help="an NSMC hyperparameter for the controller and its twin, e.g. "
                        "nn1_step=\"normalised\" (repeatable; a study beside the rule)")
    p.add_argument("--nn1-scale", metavar="F", type=float, default=None,
                   help="NN1's U_max as this fraction of tau_max (the rule: 0.5)")
    p.add_argument("--perturb", metavar="KEY=F1,F2", action="append", default=None,
                   help="also measure the targets with numeric hyperparameter KEY x each "
                        "factor, e.g. mu=0.9,1.1: does a result hold near the rule? "
                        "(repeatable)")
    p.add_argument("--identify", choices=IDENTIFY, default="none",
                   help="size from an identification: the plant's model (exact) or the "
                        "identification experiment on the simulated arm (default "
                        "%(default)s: the rules without one)")
    p.add_argument("--population", metavar="N", type=int, default=None,
                   help="instead of the standard arms, N generated arms "
                        "(nsmc.plants.population)")
    p.add_argument("--seed", type=int, default=0, help="the population's seed "
                   "(default %(default)s)")
    p.add_argument("--baselines", action="store_true",
                   help="with --population: also run every baseline for its saturation")
    p.add_argument("--jobs", type=int, default=1, help="with --population: arms run in "
                   "this many processes (default %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no per-arm progress lines")
    p.set_defaults(func=_main)
