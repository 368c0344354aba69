"""One scenario run through the experiment pipeline, as ``nsmc run`` runs a config.

:func:`run_scenario` writes metrics, report, figures (the ``run`` group) and the run;
:func:`task_warnings` are ``nsmc check``'s warnings for it (:mod:`nsmc.identify.check`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..figures import figure_group
from ..scenario import Scenario
from ..scenario.document import Experiment
from ..trajectories import final_cycle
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


def task_warnings(sc: Scenario, config: str | Path) -> list[str]:
    """``nsmc check``'s warnings for the scenario (its identification if the config
    names one, else the plant's model; none for a plant without a model)."""
    from ..identify.check import check_lines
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
