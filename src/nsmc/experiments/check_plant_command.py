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
from pathlib import Path
from typing import Any

from ..cli_format import HelpFormatter
from ..controllers.checks import plant_support
from ..errors import ConfigError
from ..plants.base import Plant, missing_members
from ..plugins import load_object


def plant_and_task(spec: str) -> tuple[Any, float, Any]:
    """(plant, Ts, reference) of a ``file.py:Name`` spec (Ts 0.002 s, no reference) or
    of a config file."""
    if spec.endswith(".toml"):
        from ..scenario.config import plant_from_dict, read_toml
        from ..trajectories import reference_from_dict

        cfg = read_toml(spec)
        plant = plant_from_dict(dict(cfg.get("plant", {})), Path(spec).parent)
        Ts = cfg.get("sim", {}).get("Ts", 0.002)
        ref = reference_from_dict(dict(cfg.get("reference", {"kind": "paper"})),
                                  n_joints=int(plant.n_joints))
        return plant, float(Ts), ref
    make = load_object(spec, "PLANT")
    plant = make() if isinstance(make, type) or not isinstance(make, Plant) else make
    missing = missing_members(plant, "Plant")
    if missing:
        raise ConfigError("PLANT", spec, f"a plant: {type(plant).__name__} lacks "
                                         f"{', '.join(missing)}")
    return plant, 0.002, None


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
