"""``nsmc suite``: every controller on the standard arms under every condition
(:mod:`nsmc.studies.suite.run`)."""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

from ..controllers.registry import presets
from ..errors import ConfigError
from ..studies.suite.conditions import suite_conditions
from ..studies.suite.run import (
    FULL,
    QUICK,
    Mode,
    Plan,
    check_effort_budget,
    expand_arms,
    parse_names,
    run_suite,
)
from .options import add_scheduler_arguments


def register(sub: Any) -> None:
    p = sub.add_parser("suite", help="benchmark every controller on the standard arms and "
                                     "scenarios (Monte Carlo, Dask, resumable)",
                       description="Run every registered controller preset on the standard "
                                   "arms under every registered fault scenario, over N seeds "
                                   "(initial error, learned state, sensor noise), on Dask; "
                                   "resumable (one file per run). Writes suite.csv, suite.json, "
                                   "suite.parquet (with pyarrow), leaderboard.md, "
                                   "leaderboard.html, figures/ and the runs (runs/*.npz) "
                                   "into the output folder.")
    p.add_argument("--quick", action="store_true",
                   help=f"{QUICK.seeds} seed per cell, {QUICK.cycles} reference cycles "
                        f"({QUICK.cycles_model_arms:g} on the Pinocchio arms) instead of "
                        f"{FULL.seeds} seeds and {FULL.cycles} cycles, at least "
                        f"{FULL.min_duration:g} s ({FULL.cycles_model_arms:g} cycles)")
    p.add_argument("--arms", metavar="A,B,...", default=None,
                   help="comma-separated registered arms, config files (FILE.toml: its "
                        "plant, e.g. [plant] python = ..., periodic reference and Ts) and "
                        "population:N[:SEED] (N arms "
                        "of the population generator, beside the named arms or, with no "
                        "name, beside every registered arm; default: every registered arm)")
    p.add_argument("--scenarios", metavar="A,B,...", default=None,
                   help="comma-separated scenarios (default: all)")
    p.add_argument("--controllers", metavar="A,B,...", default=None,
                   help="comma-separated controller presets (default: every registered one "
                        "that is not a variant of another, e.g. not smc_sign)")
    p.add_argument("--seeds", metavar="N", type=int, default=None,
                   help="Monte Carlo runs per cell (default: the mode's)")
    p.add_argument("--effort-budget", metavar="K", type=float, default=None,
                   help="the budgeted ranking's effort budget: K x the chattering of the "
                        "smoothest tracking controller of each cell (default: "
                        f"{Plan.effort_budget:g}); changes the leaderboard, not the runs")
    add_scheduler_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    p.set_defaults(func=_main)


def _mode(args: argparse.Namespace) -> Mode:
    mode = QUICK if args.quick else FULL
    if args.seeds is not None:
        if isinstance(args.seeds, bool) or args.seeds < 1:
            raise ConfigError("--seeds", args.seeds, "an integer >= 1")
        mode = replace(mode, seeds=int(args.seeds))
    return mode


def _main(args: argparse.Namespace) -> int:
    arms = None if args.arms is None else [
        s.strip() for s in args.arms.split(",") if s.strip()]
    expand_arms(arms)  # refused here, before anything runs
    check_effort_budget(args.effort_budget)
    scenarios = parse_names(args.scenarios, list(suite_conditions()), "--scenarios")
    controllers = (None if args.controllers is None  # run_suite's default_controllers()
                   else parse_names(args.controllers, list(presets()), "--controllers"))
    mode = _mode(args)
    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers", args.workers, "an integer >= 1")
    doc = run_suite(args.out, arms=arms, scenarios=scenarios, controllers=controllers,
                    mode=mode, scheduler=args.scheduler, workers=args.workers,
                    progress=not args.no_progress, effort_budget=args.effort_budget)
    ok = sum(bool(r["success"]) for r in doc["runs"])
    print(f"nsmc suite: {doc['n_runs']} runs ({doc['n_run_now']} run now), {ok} successful, "
          f"{len(doc['not_applicable'])} cells not applicable, {doc['wall_time_s']:.1f} s; "
          f"wrote {args.out}/leaderboard.md and leaderboard.html")
    return 0
