"""``nsmc reproduce``: the paper's experiment for every controller
(:mod:`nsmc.studies.paper.reproduce`)."""

from __future__ import annotations

import argparse
import math
from typing import Any

from ..errors import ConfigError
from ..experiments.cold_start import say_if_compiling
from ..io import output_folder
from ..sim.precompile import precompile
from ..sim.simulator import run_samples
from ..studies.paper.preset import (
    CONTROLLERS,
    DEFAULT_CONTROLLERS,
    DEFAULT_DURATION,
    QUICK_DURATION,
    ROBUSTNESS_CONTROLLERS,
    PaperScenario,
    bottom_line,
    controller_names,
)
from ..studies.paper.reproduce import DEFAULT_OUT, reproduce
from .format import HelpFormatter


def _parse_controllers(value: str | None) -> list[str]:
    """Controller names from ``a,b,...`` (None: the paper's set and the baselines),
    validated, order kept."""
    if value is None:
        return list(DEFAULT_CONTROLLERS)
    names = [s.strip() for s in value.split(",")]
    known = controller_names()
    allowed = f"comma-separated names from: {', '.join(known)}"
    if not names or any(n not in known for n in names):
        raise ConfigError("--controllers", value, allowed)
    return list(dict.fromkeys(names))


def _scenario_from_args(args: argparse.Namespace) -> PaperScenario:
    """Validate the options and build the scenario (ConfigError naming the option)."""
    duration = args.duration
    if duration is None:
        duration = QUICK_DURATION if args.quick else DEFAULT_DURATION
    period = PaperScenario(duration=QUICK_DURATION).period
    if not (math.isfinite(duration) and duration >= 2 * period):
        raise ConfigError("--duration", duration,
                          f"a number of seconds >= {2 * period:g} (two reference periods)")
    if args.seed < 0:
        raise ConfigError("--seed", args.seed, "an integer >= 0")
    if not (math.isfinite(args.nominal_scale) and args.nominal_scale > 0):
        raise ConfigError("--nominal-scale", args.nominal_scale, "a number > 0")
    return PaperScenario(duration=duration, seed=args.seed, nominal_scale=args.nominal_scale,
                         identify=args.identify)


def _run(args: argparse.Namespace) -> int:
    controllers = _parse_controllers(args.controllers)
    scenario = _scenario_from_args(args)
    out = output_folder(args.out)
    # the runs' size is refused before the note on compiling, so bad input stays one line
    run_samples(scenario.duration, scenario.options(), 2)
    runs = [(sc.plant, sc.controller) for sc in scenario.scenarios(controllers)]
    if not args.no_progress:
        say_if_compiling(runs)  # and the missing loops in workers, if asked for
    else:
        precompile(runs)
    doc = reproduce(out, scenario, controllers, progress=not args.no_progress)
    print(f"nsmc reproduce: {len(controllers)} controllers, {scenario.duration:g} s simulated,"
          f" {doc['wall_time_s']:.1f} s wall time; wrote {out}/report.md")
    print("  claims (C1 chattering eliminated, C2 error below the model-free twin's, C3 no "
          "plant model, C4 NN1 learns U_eq, C5 adaptation as Figs. 13-16, C6 robust to a "
          "payload; nsmc: the paper as printed, nsmc_recommended: the recommended form):")
    for c in doc["claims"]:
        verdict = {True: "PASS", False: "FAIL", None: "not evaluated"}[c["holds"]]
        print(f"  {c['id']} {c.get('controller', ''):<17s} {verdict}")
    for line in bottom_line(doc["claims"], f"{out}/report.md"):
        print(line)
    return 0


def register(subparsers: Any) -> None:
    """Add the ``reproduce`` subcommand."""
    p = subparsers.add_parser(
        "reproduce",
        help="reproduce the paper's experiment and write metrics, figures and a report",
        description="Simulate the paper's experiment (two-link direct-drive arm, the "
                    "point-to-point reference, initial error 0.1 rad per joint, Ts = 2 ms) "
                    "for each controller, plus a mid-run 2 kg payload for "
                    f"{', '.join(ROBUSTNESS_CONTROLLERS)}; write metrics.json, metrics.csv, "
                    "report.md, the paper's figures (PNG) and the runs (runs/*.npz) into "
                    "the output folder, and measure the paper's claims C1-C6.",
        formatter_class=HelpFormatter,
    )
    p.add_argument("--out", metavar="DIR", default=str(DEFAULT_OUT),
                   help=f"output folder, created if missing (default: {DEFAULT_OUT})")
    p.add_argument("--duration", metavar="S", type=float, default=None,
                   help=f"simulated time per run in seconds, at least two reference periods "
                        f"(default: {DEFAULT_DURATION:g}, or {QUICK_DURATION:g} with --quick)")
    p.add_argument("--seed", metavar="N", type=int, default=0,
                   help="seed of the controllers' initial learned state (NN1 weights); "
                        "default 0")
    p.add_argument("--controllers", metavar="A,B,...", default=None,
                   help=f"comma-separated controllers to run (default: the paper's set "
                        f"{', '.join(CONTROLLERS)} and the literature baselines "
                        f"{', '.join(DEFAULT_CONTROLLERS[len(CONTROLLERS):])}; any "
                        f"registered preset may be named); "
                        f"claims whose runs are missing are reported as not evaluated")
    p.add_argument("--quick", action="store_true",
                   help=f"short run ({QUICK_DURATION:g} s simulated) for a smoke test; "
                        f"--duration overrides its length")
    p.add_argument("--nominal-scale", metavar="F", type=float, default=1.0,
                   help="the model-based controllers' nominal arm is the true arm with "
                        "inertia and friction scaled by F (default 1: exact model)")
    p.add_argument("--identify", choices=("none", "model"), default="none",
                   help="size the recommended NSMC, its twin and the baselines from the "
                        "arm's identification (its model); the faithful form keeps the "
                        "published values (default %(default)s)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (nor the note that kernels are being compiled)")
    p.set_defaults(func=_run)
