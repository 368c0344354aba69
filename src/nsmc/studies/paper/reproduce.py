"""``nsmc reproduce``: run the paper's experiment for every controller and report.

Writes into the output folder (atomically, file by file): ``metrics.json``,
``metrics.csv``, ``report.md``, the figures (PNG, named after the paper's) and the runs
``runs/<name>.npz`` / ``runs/<name>_payload.npz`` (loadable with
:meth:`nsmc.sim.SimulationResult.load`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ...experiments.pipeline import run_experiment
from .preset import (
    DEFAULT_CONTROLLERS,
    PaperScenario,
)

DEFAULT_OUT = Path("results") / "paper"


def reproduce(out_dir: str | Path, scenario: PaperScenario,
              controllers: Sequence[str] = DEFAULT_CONTROLLERS, *, progress: bool = True
              ) -> dict[str, Any]:
    """Run ``scenario`` for ``controllers``, write every output into ``out_dir``.

    Parameters
    ----------
    out_dir : path
        Output folder (created if missing).
    scenario : PaperScenario
        The experiment.
    controllers : sequence of str
        Names from :data:`nsmc.studies.paper.preset.DEFAULT_CONTROLLERS` (the paper's
        comparison set and the literature baselines) or any registered preset;
        those in ``ROBUSTNESS_CONTROLLERS`` are also run with the mid-run payload.
    progress : bool
        Show a progress bar on stderr.

    Returns
    -------
    dict
        The metrics document (as written to ``metrics.json``), with ``"files"``: the
        paths written, and ``"wall_time_s"``.
    """
    return run_experiment(scenario.scenarios(controllers), out_dir,
                          scenario.experiment(controllers), progress=progress)

