"""``nsmc check-plant PLANT``: is a plant usable, and by which controllers?

PLANT is a user's plant (``myarm.py:VerticalArm``, called without arguments) or a
config file (its ``[plant]`` table, its reference and ``sim.Ts``). Runs the plant's
conformance checks (:func:`nsmc.plants.check_plant`), lists the capabilities it lacks
with what needs each, and builds every registered controller preset for it, naming
the ones that cannot be built and why (:func:`nsmc.controllers.checks.plant_support`).

Exit status: 0 if the checks pass (missing capabilities are reported, not failures);
1 if a check fails (its name and reason on stderr); 2 for a bad argument.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..controllers.checks import plant_support
from ..scenario.arm import plant_and_task
from .format import HelpFormatter


def _main(args: argparse.Namespace) -> int:
    plant, Ts, reference = plant_and_task(args.plant)
    try:
        report = plant_support(plant, Ts, reference)
    except AssertionError as exc:
        print(f"nsmc check-plant: {type(plant).__name__} fails {exc}", file=sys.stderr)
        return 1
    print(report)
    return 0


def register(sub: Any) -> None:
    p = sub.add_parser("check-plant", help="conformance checks of a plant and the "
                                           "controllers that can use it",
                       description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("plant", metavar="PLANT", help="file.py:Name, package.module:Name or a "
                                                  "config file (TOML)")
    p.set_defaults(func=_main)
