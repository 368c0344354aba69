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

from ..cli_format import HelpFormatter
from ..errors import ConfigError
from ..figures import figure_group
from ..scenario import Scenario
from ..scenario.config import load_config
from ..scenario.document import Experiment
from ..sim.simulator import run_samples
from ..trajectories import final_cycle
from .cold_start import say_if_compiling
from .pipeline import run_experiment


def final_window(sc: Scenario, t_end: float) -> tuple[float, float]:
    """The last full reference period if the reference repeats, else the last 20 %, s
    (:func:`nsmc.trajectories.final_cycle`)."""
    return final_cycle(sc.period, t_end)


def _intro(sc: Scenario, label: str) -> Any:
    def lines(doc: dict[str, Any]) -> list[str]:
        e = doc["controllers"][label]
        wall = float(e.get("wall_time_s") or 0.0)
        span = (f"{sc.duration:g} s simulated in {wall:.2f} s wall "
                f"({sc.duration / wall if wall > 0 else float('inf'):.1f}x real time)"
                if e["success"] else
                f"stopped after {e.get('simulated_s', 0.0):g} of {sc.duration:g} s "
                f"({wall:.2f} s wall)")
        out = [f"Plant `{type(sc.plant).__name__}` ({sc.plant.n_joints} joints), controller "
               f"`{label}`, {span}.", "",
               f"Outcome: {'success' if e['success'] else 'FAILED: ' + e['message']}."]
        if not any(isinstance(v, int | float) for v in e.get("rms_error") or []):
            w = doc["window"]["final"]
            out += ["", f"No metrics: the run stopped before the end of the final window "
                        f"{w[0]:g}-{w[1]:g} s."]
        return out
    return lines


def run_scenario(sc: Scenario, out_dir: str | Path, progress: bool = True) -> dict[str, Any]:
    """Simulate the scenario and write metrics, report, figures and the run
    (``runs/<name>.npz``), through the experiment pipeline."""
    label = sc.key
    describe = {**sc.config, "name": sc.name, "duration": sc.duration,
                "plant_description": _describe(sc.plant)}
    experiment = Experiment(title=sc.name, describe=describe, intro=_intro(sc, label),
                            figures=figure_group("run"), primary=label)
    return run_experiment([sc], out_dir, experiment, progress=progress)


def _describe(plant: Any) -> Any:
    describe = getattr(plant, "describe", None)
    return describe() if callable(describe) else type(plant).__name__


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


def task_warnings(sc: Scenario, config: str | Path) -> list[str]:
    """``nsmc check``'s warnings for the scenario (its identification if the config
    names one, else the plant's model; none for a plant without a model)."""
    from ..identify.cli import check_lines
    from ..identify.result import load_identification

    given = sc.config.get("controller", {}).get("identification")
    ident = None
    if isinstance(given, str):
        p = Path(given)
        ident = load_identification(p if p.is_absolute() else Path(config).parent / p,
                                    "controller.identification")
    if ident is None and getattr(sc.plant, "mass_matrix", None) is None:
        return []
    lines = check_lines(sc, ident)
    if ident is not None:  # the controller was sized from it: the loop gain is held
        lines = [x for x in lines if not x.startswith("sample time:")]
    return lines


def _main(args: argparse.Namespace) -> int:
    from ..scenario.config import read_toml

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
