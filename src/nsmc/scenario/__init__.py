"""The scenario: what one run is, and its metrics.

A :class:`Scenario` names everything one run needs (plant, controller, reference, sim
options with their changes, duration, seed, initial error); :func:`scenario_metrics`
evaluates the metric registry (:mod:`nsmc.metrics`) over its final window. Configs
(:mod:`nsmc.scenario.config`) are read into one; :mod:`nsmc.scenario.document` makes
the metrics document of a set of them. Everything that runs a scenario uses this
package: the experiment pipeline (:mod:`nsmc.experiments.pipeline`), sweeps, the
studies, ``nsmc serve`` and ``nsmc robot-sim``, the identification commands.

A scenario may be a *variant* of another (``variant_of``, ``variant``): its metrics are
nested under the other's entry (e.g. the paper's mid-run payload runs under
``controllers[name]["payload"]``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..controllers import Controller
from ..metrics import DEFAULT_BOUNDARY_LAYER, METRICS, MetricContext, evaluate
from ..plants.base import Plant
from ..sim import SimOptions, SimulationResult, simulate
from ..trajectories import Reference, final_cycle

__all__ = ["Scenario", "covers", "scenario_metrics"]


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
