"""The one experiment pipeline: scenarios -> runs -> metrics -> report and figures.

A :class:`~nsmc.scenario.Scenario` names everything one run needs (plant, controller,
reference, sim options with their changes, duration, seed, initial error). :func:`run_experiment`
simulates a list of them, saves every run, applies the metric registry
(:mod:`nsmc.metrics`) over each run's final window, writes ``metrics.json``,
``metrics.csv``, the figures of the figure registry (:mod:`nsmc.figures`) and
``report.md``. ``nsmc run`` (one scenario from a config), ``nsmc reproduce`` (the paper
preset's scenarios plus its claims plug-in), ``nsmc sweep`` and ``nsmc study`` (one
scenario per point, :func:`~nsmc.scenario.scenario_metrics`) all go through here.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..figures import FIGURES, FigureContext
from ..io import atomic_write_text
from ..report import metrics_csv, metrics_json, report_markdown
from ..scenario import Scenario
from ..scenario.document import Experiment, document, split_runs
from ..sim import SimulationResult, run_samples


def run_experiment(scenarios: Sequence[Scenario], out_dir: str | Path, experiment: Experiment,
                   *, progress: bool = True) -> dict[str, Any]:
    """Run ``scenarios`` and write every output into ``out_dir`` (each file atomically).

    Writes ``runs/<name>.npz`` per scenario, ``metrics.json``, ``metrics.csv``, the
    figures and ``report.md``. Returns the metrics document with ``"files"`` (the paths
    written) and ``"wall_time_s"``.
    """
    from ..plots import save_figure

    t_start = time.perf_counter()
    if not scenarios:
        raise ValueError("run_experiment needs at least one scenario")
    for sc in scenarios:  # refuse an impossible run before anything is written
        run_samples(sc.duration, sc.options, int(sc.plant.n_joints))
    out = Path(out_dir)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    results: dict[str, SimulationResult] = {}
    walls: dict[str, float] = {}
    files: list[Path] = []
    bar: Any = scenarios
    if progress:
        from tqdm import tqdm

        bar = tqdm(scenarios, desc="run", unit="run", file=sys.stderr, leave=False)
    for sc in bar:
        if progress:
            bar.set_postfix_str(sc.name)
        t0 = time.perf_counter()
        results[sc.name] = sc.simulate()
        walls[sc.name] = time.perf_counter() - t0
        files.append(results[sc.name].save(out / "runs" / f"{sc.name}.npz"))
    doc = document(scenarios, results, experiment, walls)
    files.append(atomic_write_text(out / "metrics.json", metrics_json(doc)))
    files.append(atomic_write_text(out / "metrics.csv", metrics_csv(doc)))

    runs, variant_runs = split_runs(scenarios, results)
    first = next((s for s in scenarios if s.variant_of is None), scenarios[0])
    ctx = FigureContext(runs=runs, variants=variant_runs, primary=experiment.primary,
                        final=first.final_window(),
                        initial=(0.0, min(first.period, first.duration)),
                        reference=first.reference, plant=first.plant, period=first.period,
                        title=experiment.title if len(runs) == 1 else "")
    drawn: list[tuple[str, str]] = []
    for name in experiment.figures:
        spec = FIGURES[name]
        fig = spec.make(ctx)
        if fig is not None:
            files.append(save_figure(fig, out / name))
            drawn.append((name, spec.caption))
    doc["wall_time_s"] = time.perf_counter() - t_start  # for the report (not in metrics.json)
    intro = experiment.intro(doc) if callable(experiment.intro) else list(experiment.intro)
    claims = experiment.claims.markdown(doc) if experiment.claims is not None else []
    files.append(atomic_write_text(out / "report.md", report_markdown(
        doc, title=experiment.title, intro=intro, figures=drawn, claims=claims,
        figure_note=experiment.figure_note)))
    doc["files"] = [str(p) for p in files]
    doc["figures"] = [n for n, _ in drawn]
    doc["wall_time_s"] = time.perf_counter() - t_start
    return doc
