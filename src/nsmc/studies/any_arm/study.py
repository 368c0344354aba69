"""``nsmc any-arm-study``: the targets of ``nsmc any-arm`` for a grid of variants of the
recommended NSMC's rule, on every standard arm, on Dask.

Each point changes the rule's choices (:data:`GRID`): NN1's output scale as a fraction
of tau_max, the learning rate mu, the NN1 step (plain or normalised), the hidden-layer
derivative (printed or exact), NN2's adaptation on or off, and the factor on the
normalising maxima of NN1's measured-state inputs X (``state_input_scale``; 1 is the
rule's reference maxima). Every (point, arm) pair is one task running the recommended
NSMC so changed and its twin from :func:`nsmc.studies.any_arm.evaluate.evaluate_arm` (the
divergence check is not run: ``seeds`` 0). The question it answers: does any one rule
meet every target on every arm?

Tasks run on Dask (``--scheduler`` as for ``nsmc sweep``); each writes
``points/<id>.json`` atomically, so an interrupted study resumes, and a lock keeps two
studies out of one folder. ``any_arm_study.md`` ranks the points by targets met;
``any_arm_study.json`` holds every figure.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np

from ...controllers import NSMC
from ...controllers.nsmc import recommended_sizing
from ...errors import ConfigError
from ...experiments.parallel import (
    check_scheduler,
    compute_tasks,
    study_points,
)
from ...io import atomic_write_text, finished_json, output_folder, write_json
from ...plants.arms import arm, arms
from ..rule import recommended_rule
from .evaluate import SKIP, TARGETS, evaluate_arm, variant

#: the rule's choices crossed (the rule itself: 0.75, 0.2, plain, printed, True, 1.0)
GRID: dict[str, tuple[Any, ...]] = {
    "nn1_scale": (0.5, 0.75, 1.0),
    "mu": (0.1, 0.2, 0.5),
    "nn1_step": ("plain", "normalised"),
    "nn1_derivative": ("printed", "exact"),
    "adapt_nn2": (True, False),
    "state_input_scale": (0.7, 1.0, 1.5),
}
#: a small grid for a quick look (and the tests)
QUICK_GRID: dict[str, tuple[Any, ...]] = {"nn1_scale": (0.5, 1.0), "mu": (0.2,)}
#: keys of a point that are not NSMC hyperparameters
RULE_KEYS = ("nn1_scale", "state_input_scale")
TARGET_KEYS = tuple(TARGETS)


def points(grid: dict[str, tuple[Any, ...]] = GRID) -> list[dict[str, Any]]:
    """Every combination of ``grid`` as a dict."""
    return [dict(zip(grid, values, strict=True)) for values in itertools.product(*grid.values())]


def point_id(point: dict[str, Any], arm_name: str, cycles: int) -> str:
    """A point file's name: the point, the arm, the cycles and the rule it varies."""
    key = json.dumps({"point": point, "arm": arm_name, "cycles": cycles,
                      "rule": recommended_rule()}, sort_keys=True)
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def _overrides(point: dict[str, Any], plant: Any, reference: Any
               ) -> tuple[float | None, dict[str, Any]]:
    """(NN1 scale, NSMC overrides) of a point on an arm's plant and reference."""
    over = {k: v for k, v in point.items() if k not in RULE_KEYS}
    x = point.get("state_input_scale", 1.0)
    if x != 1.0:
        m = int(plant.n_joints)
        im = np.array(recommended_sizing(plant, reference)["input_max"], float)
        im[2 * m:] *= x  # [q_d, q_d', q, q'] maxima: the measured-state half
        over["input_max"] = im
    return point.get("nn1_scale"), over


def run_task(point: dict[str, Any], arm_name: str, cycles: int, out_file: str
             ) -> dict[str, Any]:
    """One point on one arm: the any-arm figures, written to ``out_file``."""
    p = arm(arm_name)
    scale, over = _overrides(point, p.make_plant(), p.make_reference())
    d = evaluate_arm(p, cycles=cycles, seeds=0, nn1_scale=scale, **over)
    doc = {"point": point, "arm": arm_name, "cycles": cycles, "success": d["success"],
           "meets": {k: d["meets"][k] for k in TARGET_KEYS},
           "worst": ({k: float(np.max(d[k])) for k in TARGET_KEYS} if d["success"] else {})}
    write_json(out_file, doc, indent=1)
    return doc


def run_study(out_dir: str | Path, *, arm_names: list[str] | None = None, cycles: int = 10,
              scheduler: str = "processes", workers: int | None = None,
              progress: bool = True, grid: dict[str, tuple[Any, ...]] = GRID
              ) -> dict[str, Any]:
    """Run (or resume) the study into ``out_dir``; returns the collected results."""
    import dask

    names = list(arms()) if arm_names is None else list(arm_names)
    for n in names:
        arm(n)  # ConfigError naming an unknown arm
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < SKIP + 1:
        raise ConfigError("--cycles", cycles, f"an integer >= {SKIP + 1}")
    check_scheduler(scheduler)
    out = output_folder(out_dir)
    pts = points(grid)
    for n in names:  # refuse a bad grid before running anything
        p = arm(n)
        plant, ref = p.make_plant(), p.make_reference()
        for pt in pts:
            scale, over = _overrides(pt, plant, ref)
            NSMC.recommended(plant, ref, Ts=p.Ts, **variant(plant, scale, over)).reset(0)
    with study_points(out, "any-arm-study", scheduler, workers) as client:
        jobs = [(pt, n, out / "points" / f"{point_id(pt, n, cycles)}.json")
                for pt in pts for n in names]
        todo = [j for j in jobs if not finished_json(j[2], "meets")]
        tasks = [dask.delayed(run_task)(pt, n, cycles, str(f),
                                        dask_key_name=f"arm-point-{f.stem}")
                 for pt, n, f in todo]
        compute_tasks(tasks, scheduler, client, workers, progress, "run")
        rows = []
        for pt in pts:
            runs = {n: json.loads((out / "points" / f"{point_id(pt, n, cycles)}.json")
                                  .read_text()) for n in names}
            rows.append({"point": pt, "runs": runs,
                         "met": sum(sum(r["meets"].values()) for r in runs.values())})
        result = {"cycles": cycles, "arms": names,
                  "grid": {k: list(v) for k, v in grid.items()},
                  "n_points": len(pts), "n_run_now": len(todo), "points": rows}
        write_json(out / "any_arm_study.json", result, indent=1)
        atomic_write_text(out / "any_arm_study.md", to_markdown(result))
        return result


def _cell(run: dict[str, Any]) -> str:
    """Targets met of 4, then the figures of the missed ones."""
    if not run["success"]:
        return "failed"
    missed = [f"{k.split('_')[0]} {run['worst'][k]:.3g}"
              for k in TARGET_KEYS if not run["meets"][k]]
    n = sum(run["meets"].values())
    return f"{n}/4" + (f" ({', '.join(missed)})" if missed else "")


def to_markdown(study: dict[str, Any]) -> str:
    """The points ranked by targets met, with each arm's cell."""
    keys = list(study["grid"])
    names = study["arms"]
    rows = sorted(study["points"], key=lambda r: -r["met"])
    total = 4 * len(names)
    every = [r for r in rows if r["met"] == total]
    per_arm = {n: sum(all(r["runs"][n]["meets"].values()) for r in rows) for n in names}
    lines = [f"{len(rows)} variants of the recommended rule on {len(names)} arms "
             f"({study['cycles']} cycles; targets as `nsmc any-arm`, 4 per arm, no "
             f"divergence check). Every target on every arm: {len(every)} variants; "
             f"most targets met: {rows[0]['met'] if rows else 0} of {total}.", "",
             "Variants meeting all four targets, per arm: "
             + ", ".join(f"`{n}` {per_arm[n]}" for n in names) + ".", "",
             "Cells: targets met of 4, then the missed ones' figures (final: final RMS / "
             "twin; worst: worst cycle > 3 / final; saturation: fraction; chattering: / "
             "twin).", "",
             "| " + " | ".join(keys) + f" | met (of {total}) | "
             + " | ".join(f"`{n}`" for n in names) + " |",
             "|---" * (len(keys) + 1 + len(names)) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(str(r["point"][k]) for k in keys) + f" | {r['met']} | "
                     + " | ".join(_cell(r["runs"][n]) for n in names) + " |")
    return "\n".join(lines) + "\n"
