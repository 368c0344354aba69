"""The one experiment pipeline: scenarios -> runs -> metrics -> report and figures.

A :class:`Scenario` names everything one run needs (plant, controller, reference, sim
options with their changes, duration, seed, initial error). :func:`run_experiment`
simulates a list of them, saves every run, applies the metric registry
(:mod:`nsmc.metrics`) over each run's final window, writes ``metrics.json``,
``metrics.csv``, the figures of the figure registry (:mod:`nsmc.figures`) and
``report.md``. ``nsmc run`` (one scenario from a config), ``nsmc reproduce`` (the paper
preset's scenarios plus its claims plug-in), ``nsmc sweep`` and ``nsmc study`` (one
scenario per point, :func:`scenario_metrics`) all go through here.

A scenario may be a *variant* of another (``variant_of``, ``variant``): its metrics are
nested under the other's entry (e.g. the paper's mid-run payload runs under
``controllers[name]["payload"]``).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from .. import __version__
from ..controllers import Controller
from ..figures import FIGURES, FigureContext
from ..io import atomic_write_text, to_jsonable
from ..metrics import DEFAULT_BOUNDARY_LAYER, METRICS, MetricContext, evaluate
from ..plants.base import Plant
from ..report import metrics_csv, metrics_json, report_markdown
from ..sim import SimOptions, SimulationResult, run_samples, simulate
from ..trajectories import Reference, final_cycle


@dataclass
class Scenario:
    """Everything one run needs.

    Attributes
    ----------
    name : str
        The run's name: its file is ``runs/<name>.npz``.
    plant, controller, reference : Plant, Controller, Reference
        What runs; the controller is reset with ``seed`` before the run.
    options : SimOptions
        Timing, sensors, actuator, disturbances, plant change.
    duration : float
        Simulated time, s.
    seed : int
        Seed of the controller's initial learned state.
    initial_error : array (m,) or None
        e(0) = q_d(0) - q(0), rad.
    window : (float, float) or None
        Where metrics are taken, s; None: the final reference cycle
        (:func:`nsmc.trajectories.final_cycle`).
    variant_of, variant : str or None
        This run is variant ``variant`` of the run named ``variant_of``.
    config : dict
        What the scenario was built from (recorded in metrics.json).
    label : str or None
        Its entry in metrics.json, the CSV and the report (default: ``name``).
    """

    name: str
    plant: Plant
    controller: Controller
    reference: Reference
    options: SimOptions
    duration: float
    seed: int = 0
    initial_error: Any = None
    window: tuple[float, float] | None = None
    variant_of: str | None = None
    variant: str | None = None
    config: dict[str, Any] = field(default_factory=dict)
    label: str | None = None

    @property
    def key(self) -> str:
        """The run's entry in the metrics document (``label``, else ``name``)."""
        return self.label if self.label is not None else self.name

    @property
    def period(self) -> float:
        """The reference's period, s (inf if it does not repeat)."""
        return float(getattr(self.reference, "period", float("inf")))

    def final_window(self) -> tuple[float, float]:
        """Where metrics are taken, s."""
        if self.window is not None:
            return (float(self.window[0]), float(self.window[1]))
        return final_cycle(self.period, self.duration)

    def simulate(self, progress: bool = False) -> SimulationResult:
        """Run it (the controller is reset with the scenario's seed)."""
        return simulate(self.plant, self.controller, self.reference, self.duration,
                        options=self.options, initial_error=self.initial_error,
                        seed=self.seed, progress=progress)

    def metric_context(self) -> MetricContext:
        """The plant's torque limits, the controller's S_b (else the paper NSMC's) and
        the simulated plant (before any change) for the equivalent-control metrics."""
        Sb = self.controller.get_params().get("boundary_layer", DEFAULT_BOUNDARY_LAYER)
        return MetricContext(window=self.final_window(),
                             tau_max=np.asarray(self.plant.tau_max, float),
                             boundary_layer=float(Sb), plant=self.plant, period=self.period)


def covers(result: SimulationResult, window: tuple[float, float]) -> bool:
    """True if the run has samples up to the end of ``window`` (a run that stopped
    early has no metrics there: a partial window is not the window)."""
    if not result.t.size:
        return False
    return bool(result.t[-1] >= window[1] - result.Ts * (1.0 + 1e-9))


def scenario_metrics(sc: Scenario, result: SimulationResult) -> dict[str, Any]:
    """success, message and every registered metric of ``result`` over the scenario's
    final window; every metric None (per joint) if the run did not cover the window or
    the metric is not defined for the controller."""
    m = int(sc.plant.n_joints)
    entry: dict[str, Any] = {"success": bool(result.success), "message": result.message}
    window = sc.final_window()
    if covers(result, window):
        values = evaluate(result, sc.metric_context())
        entry.update({k: (v if v is not None else [None] * m) for k, v in values.items()})
    else:
        entry.update({k: [None] * m for k in METRICS})
    return entry


class ClaimsPlugin(Protocol):
    """What an experiment adds to the generic report: claims measured from its runs."""

    def evaluate(self, doc: dict[str, Any], runs: dict[str, SimulationResult],
                 variants: dict[str, dict[str, SimulationResult]]) -> list[dict[str, Any]]:
        """The claims (``id``, ``text``, ``holds``, ``measured``, ...), computed from the
        runs and the document's metrics."""
        ...

    def markdown(self, doc: dict[str, Any]) -> list[str]:
        """The report's claims section."""
        ...


@dataclass
class Experiment:
    """How :func:`run_experiment` reports a set of scenarios.

    Attributes
    ----------
    title : str
        The report's heading.
    describe : dict
        ``metrics.json``'s ``scenario`` entry (the experiment's parameters).
    intro : callable or sequence of str
        The report's scenario lines, or ``intro(doc) -> lines``.
    figures : sequence of str
        Registered figure names to draw (those that do not apply are skipped).
    primary : str or None
        The run single-run figures show.
    claims : ClaimsPlugin or None
        Claims measured from the runs.
    figure_note : str
        A sentence above the figures.
    """

    title: str
    describe: dict[str, Any] = field(default_factory=dict)
    intro: Any = ()
    figures: Sequence[str] = ()
    primary: str | None = None
    claims: ClaimsPlugin | None = None
    figure_note: str = ""


def _split(scenarios: Sequence[Scenario], results: dict[str, SimulationResult]
           ) -> tuple[dict[str, SimulationResult], dict[str, dict[str, SimulationResult]]]:
    runs: dict[str, SimulationResult] = {}
    variant_runs: dict[str, dict[str, SimulationResult]] = {}
    for sc in scenarios:
        if sc.name not in results:
            continue
        if sc.variant_of is not None:
            variant_runs.setdefault(sc.variant_of, {})[str(sc.variant)] = results[sc.name]
        else:
            runs[sc.key] = results[sc.name]
    return runs, variant_runs


def document(scenarios: Sequence[Scenario], results: dict[str, SimulationResult],
             experiment: Experiment, wall_times: dict[str, float] | None = None
             ) -> dict[str, Any]:
    """The metrics document of ``results`` (by scenario name): every registered metric
    of each run over its scenario's final window, variants nested under their run, and
    the claims of the experiment's plug-in. Strict JSON data (NaN as None)."""
    entries: dict[str, dict[str, Any]] = {}
    for sc in scenarios:
        if sc.name not in results:
            continue
        r = results[sc.name]
        entry = scenario_metrics(sc, r)
        if wall_times and sc.name in wall_times:
            wall = wall_times[sc.name]
            simulated = float(r.t[-1] - r.t[0] + r.Ts) if r.t.size else 0.0
            entry.update(wall_time_s=wall, simulated_s=simulated,
                         realtime_factor=simulated / wall if wall > 0 else None)
        if sc.variant_of is not None:
            entries.setdefault(sc.variant_of, {})[str(sc.variant)] = entry
        else:
            entries[sc.key] = {**entry, **entries.get(sc.key, {})}
    runs, variant_runs = _split(scenarios, results)
    first = next((s for s in scenarios if s.variant_of is None), scenarios[0])
    doc: dict[str, Any] = {
        "nsmc_version": __version__,
        "scenario": {**experiment.describe,
                     "joint_names": list(runs[first.key].joint_names)
                     if first.key in runs else []},
        "window": {"final": list(first.final_window())},
        "controllers": entries,
        "claims": [],
    }
    doc = to_jsonable(doc)
    if experiment.claims is not None:
        doc["claims"] = to_jsonable(experiment.claims.evaluate(doc, runs, variant_runs))
    return doc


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

    runs, variant_runs = _split(scenarios, results)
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
