"""The metrics document of a set of scenarios' runs (``metrics.json``).

:func:`document` evaluates every registered metric of each run over its scenario's
final window, nests variants under their run and adds the claims of an
:class:`Experiment`'s plug-in. :func:`nsmc.experiments.pipeline.run_experiment` writes
it with the report and figures; ``nsmc serve`` writes it for a served run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from .. import __version__
from ..io import to_jsonable
from ..sim import SimulationResult
from . import Scenario, scenario_metrics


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


def split_runs(scenarios: Sequence[Scenario], results: dict[str, SimulationResult]
           ) -> tuple[dict[str, SimulationResult], dict[str, dict[str, SimulationResult]]]:
    """The runs by their entry (``key``), and the variant runs by the run they vary and
    their variant's name."""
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
    runs, variant_runs = split_runs(scenarios, results)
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
