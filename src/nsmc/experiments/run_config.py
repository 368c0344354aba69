"""``nsmc run CONFIG.toml``: any plant / controller / reference / disturbance from a config.

Writes into the output folder, as ``reproduce`` does: ``metrics.json`` (the same shape,
one controller), ``metrics.csv``, ``report.md``, figures (errors, torques, U_eq and
gains per joint) and the run itself (``runs/<name>.npz``). See
:mod:`nsmc.experiments.config` for the config's sections and keys.

Exit status: 0 if the simulation succeeded; 1 if it stopped early (diverged, non-finite
state; the reason is printed on stderr and in ``report.md``, and every file is still
written, with the metrics that need the final window left empty); 2 for a bad config
or option (one line on stderr naming the field).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__, metrics, plots
from ..errors import ConfigError
from ..io import to_jsonable as _jsonable
from ..report import atomic_write_text, json_safe, metrics_csv
from ..sim import simulate
from ..trajectories import final_cycle
from .config import Scenario, load_config


def final_window(sc: Scenario, t_end: float) -> tuple[float, float]:
    """The last full reference period if the reference repeats, else the last 20 %, s
    (:func:`nsmc.trajectories.final_cycle`)."""
    return final_cycle(float(getattr(sc.reference, "period", float("inf"))), t_end)


def run_scenario(sc: Scenario, out_dir: str | Path, progress: bool = True) -> dict[str, Any]:
    """Simulate the scenario and write metrics, report, figures and the run."""
    out = Path(out_dir)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    r = simulate(sc.plant, sc.controller, sc.reference, sc.duration, options=sc.options,
                 initial_error=sc.initial_error, seed=sc.seed, progress=progress)
    wall = time.perf_counter() - t_start
    r.save(out / "runs" / f"{sc.name}.npz")
    window = final_window(sc, sc.duration)
    name = str(sc.config.get("controller", {}).get("kind", sc.controller.name))
    entry: dict[str, Any] = {"success": r.success, "message": r.message,
                             "rms_error": [None] * r.n_joints}
    if r.t.size and r.t[-1] >= window[0]:
        has_S = bool(np.any(r.diagnostics["S"]))
        entry.update(metrics.summary(
            r, tau_max=np.asarray(sc.plant.tau_max, float),
            boundary_layer=float(sc.controller.get_params().get("boundary_layer", 0.5)),
            plant=sc.plant if np.any(r.diagnostics["U_eq"]) else None, window=window))
        if not has_S:
            entry["reaching_time"] = [None] * r.n_joints
    # simulated time: the whole duration, or up to where a failed run stopped
    simulated = sc.duration if r.success else (float(r.t[-1] - r.t[0]) if r.t.size else 0.0)
    entry["simulated_s"] = simulated
    entry["wall_time_s"] = wall
    entry["realtime_factor"] = simulated / wall if wall > 0 else None
    doc = {"nsmc_version": __version__,
           "scenario": _jsonable({**sc.config, "name": sc.name, "plant_description":
                                  r.params.get("plant"), "duration": sc.duration}),
           "window": {"final": list(window)}, "controllers": {name: entry}, "claims": []}
    doc = json_safe(doc)
    atomic_write_text(out / "metrics.json", json.dumps(doc, indent=2))
    atomic_write_text(out / "metrics.csv", metrics_csv(doc))
    figures = plots.scenario_figures(r, out, title=f"{sc.name}: {name}", final=window)
    atomic_write_text(out / "report.md", _report(sc, name, doc, figures, wall))
    return doc


def _report(sc: Scenario, name: str, doc: dict[str, Any], figures: list[str],
            wall: float) -> str:
    e = doc["controllers"][name]
    w = doc["window"]["final"]
    simulated = e.get("simulated_s", sc.duration)
    span = (f"{sc.duration:g} s simulated in {wall:.2f} s wall "
            f"({sc.duration / wall if wall > 0 else float('inf'):.1f}x real time)"
            if e["success"] else
            f"stopped after {simulated:g} of {sc.duration:g} s ({wall:.2f} s wall)")
    lines = [f"# {sc.name}", "",
             f"Plant `{type(sc.plant).__name__}` ({sc.plant.n_joints} joints), controller "
             f"`{name}`, {span}.", "",
             f"Outcome: {'success' if e['success'] else 'FAILED: ' + e['message']}.", ""]
    if not any(isinstance(v, int | float) for v in e.get("rms_error") or []):
        lines += [f"No metrics: the run stopped before the final window {w[0]:g}-{w[1]:g} s.",
                  ""]
        lines += [f"![{f}]({f})" for f in figures]
        return "\n".join(lines) + "\n"
    lines += [f"Metrics over the final window {w[0]:g}-{w[1]:g} s, per joint:", "",
              "| metric | " + " | ".join(f"joint {j + 1}" for j in range(sc.plant.n_joints))
              + " |",
              "|---|" + "---|" * sc.plant.n_joints]
    for key in ("rms_error", "max_abs_error", "rms_velocity_error", "chattering_index",
                "hf_power_ratio", "control_rms", "saturation_fraction", "reaching_time",
                "ueq_relative_error", "ueq_correlation"):
        vals = e.get(key)
        if vals is None:
            continue
        cells = ["-" if v is None else f"{v:.4g}" for v in vals]
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    lines += ["", "Units: rad, rad/s, N m/s (chattering), N m, s.", ""]
    lines += [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def register(sub: Any) -> None:
    p = sub.add_parser("run", help="run a scenario from a TOML config (exit 1 if the "
                                   "simulation fails, 2 on a bad config)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", help="scenario config (TOML); see examples/")
    p.add_argument("--out", default=None,
                   help="output folder (default results/<config name>/)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    sc = load_config(args.config)
    out = Path(args.out) if args.out else Path("results") / sc.name
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", str(out), "a folder")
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
