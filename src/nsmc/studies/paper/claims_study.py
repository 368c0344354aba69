"""``nsmc claims-study``: the paper's claims C1-C6 for the recommended NSMC under every
combination of the open points' readings and the NN1 stabilisers, on Dask.

Each point is ``NSMC.recommended(arm, reference)`` on the paper scenario with some
hyperparameters changed (a grid over :data:`GRID`), run nominal and with the mid-run
payload beside its exact twin and the sign-switching SMC; the claims are measured by
the paper preset's own :func:`nsmc.studies.paper.preset.evaluate_claims`, thresholds
unchanged. The question it answers: does any reading make C5 and C6 hold together with
C2 and C4?

Points run as Dask tasks (``--scheduler`` as for ``nsmc sweep``: processes, threads,
synchronous or a tcp:// address); each writes ``points/<id>.json`` atomically, so an
interrupted study resumes, and a lock keeps two studies out of one folder.
``claims_study.md`` tabulates every point; ``claims_study.json`` holds the numbers.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...controllers import NSMC, Controller
from ...errors import ConfigError
from ...experiments.parallel import (
    check_scheduler,
    compute_tasks,
    study_points,
)
from ...io import atomic_write_text, finished_json, output_folder, write_json
from ..rule import recommended_rule
from .preset import PaperScenario, controller_metrics, evaluate_claims

#: the readings and stabilisers crossed, each a hyperparameter of NSMC and its values
GRID: dict[str, tuple[Any, ...]] = {
    "nn2_increments": ("rate", "per_sample"),
    "boundary_layer": (0.5, 0.1, 2.0),
    "integral_reset": (False, True),
    "mu": (0.2, 0.5),
    "stabiliser": ("none", "normalised", "sigma", "projection"),
    "nn1_hidden": ("per_joint", "shared"),
}
#: what each stabiliser name sets
STABILISERS: dict[str, dict[str, Any]] = {
    "none": {}, "normalised": {"nn1_step": "normalised"}, "sigma": {"nn1_leak": 1e-4},
    "projection": {"nn1_weight_max": 1.0}}
NAME = "nsmc_recommended"
TWIN = "nsmc_recommended_model_free"
CLAIMS = ("C1", "C2", "C3", "C4", "C5", "C6")


@dataclass(frozen=True)
class ReadingScenario(PaperScenario):
    """The paper scenario whose recommended NSMC carries ``overrides`` (its twin and
    every other controller unchanged)."""

    overrides: tuple[tuple[str, Any], ...] = ()

    def controller(self, name: str) -> Controller:
        if name == NAME:
            return NSMC.recommended(self.plant(), self.reference(), Ts=self.Ts,
                                    **dict(self.overrides))
        return super().controller(name)


def points(grid: dict[str, tuple[Any, ...]] = GRID) -> list[dict[str, Any]]:
    """Every combination of ``grid`` as {"point": {key: value}, "overrides": {...}}."""
    out = []
    for values in itertools.product(*grid.values()):
        point = dict(zip(grid, values, strict=True))
        over = {k: v for k, v in point.items() if k != "stabiliser"}
        over.update(STABILISERS[point.get("stabiliser", "none")])
        out.append({"point": point, "overrides": over})
    return out


def point_id(point: dict[str, Any], duration: float) -> str:
    """A point file's name: the reading, the duration and the rule it varies."""
    key = json.dumps({"point": point, "duration": duration, "rule": recommended_rule()},
                     sort_keys=True)
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def run_point(point: dict[str, Any], overrides: dict[str, Any], duration: float,
              out_file: str) -> dict[str, Any]:
    """Run one reading (nominal and payload, with its twin and sign-SMC) and write its
    claims to ``out_file``."""
    sc = ReadingScenario(duration=duration, overrides=tuple(sorted(overrides.items())))
    names = (NAME, TWIN, "smc_sign")
    results = {n: sc.scenario(n).simulate() for n in names}
    payload = {n: sc.scenario(n, payload=True).simulate() for n in (NAME, TWIN)}
    metrics = {n: controller_metrics(results[n], sc, n) for n in names}
    claims = [c for c in evaluate_claims(sc, results, payload, metrics)
              if c.get("controller") == NAME]
    doc = {"point": point, "overrides": overrides, "duration": duration,
           "success": all(r.success for r in (*results.values(), *payload.values())),
           "holds": {c["id"]: c["holds"] for c in claims},
           "measured": {c["id"]: c["measured"] for c in claims}}
    write_json(out_file, doc, indent=1)
    return doc


def run_study(out_dir: str | Path, *, duration: float = 40.0, scheduler: str = "processes",
              workers: int | None = None, progress: bool = True,
              grid: dict[str, tuple[Any, ...]] = GRID) -> dict[str, Any]:
    """Run (or resume) the study into ``out_dir``; returns the collected points."""
    import dask

    period = PaperScenario(duration=8.0).period
    if not (isinstance(duration, int | float) and duration >= 2 * period):
        raise ConfigError("--duration", duration, f"a number of seconds >= {2 * period:g}")
    check_scheduler(scheduler)
    out = output_folder(out_dir)
    pts = points(grid)
    for p in pts:  # refuse a bad grid before running anything
        ReadingScenario(duration=duration,
                        overrides=tuple(sorted(p["overrides"].items()))).controller(NAME).reset(0)
    with study_points(out, "claims-study", scheduler, workers) as client:
        todo = []
        for p in pts:
            p["id"] = point_id(p["point"], duration)
            p["file"] = out / "points" / f"{p['id']}.json"
            if not finished_json(p["file"], "holds"):
                todo.append(p)
        tasks = [dask.delayed(run_point)(p["point"], p["overrides"], duration,
                                         str(p["file"]), dask_key_name=f"reading-{p['id']}")
                 for p in todo]
        compute_tasks(tasks, scheduler, client, workers, progress, "reading")
        rows = [json.loads(p["file"].read_text()) for p in pts]
        result = {"duration": duration, "grid": {k: list(v) for k, v in grid.items()},
                  "n_points": len(pts), "n_run_now": len(todo), "points": rows}
        write_json(out / "claims_study.json", result, indent=1)
        atomic_write_text(out / "claims_study.md", to_markdown(result))
        return result


def _mark(v: Any) -> str:
    return {True: "yes", False: "no", None: "-"}[v]


def to_markdown(study: dict[str, Any]) -> str:
    """Every point's verdicts, the points where C2, C4, C5 and C6 all hold first."""
    keys = list(study["grid"])
    rows = study["points"]
    together = [r for r in rows if all(r["holds"].get(c) for c in ("C2", "C4", "C5", "C6"))]
    lines = [f"{len(rows)} readings of the recommended NSMC on the paper scenario "
             f"({study['duration']:g} s, payload at mid-run); C2, C4, C5 and C6 hold "
             f"together in {len(together)}.", "",
             "| " + " | ".join(keys) + " | " + " | ".join(CLAIMS)
             + " | C2 ratio | C6 ratio (twin's) |",
             "|---" * (len(keys) + len(CLAIMS) + 2) + "|"]
    order = sorted(rows, key=lambda r: -sum(bool(r["holds"].get(c)) for c in CLAIMS))
    for r in order:
        m = r["measured"]
        c2 = m.get("C2", {}).get("ratio")
        c6 = m.get("C6", {})
        c6s = (f"{_pair(c6.get('ratio'))} ({_pair(c6.get('twin_ratio'))})" if c6 else "-")
        lines.append("| " + " | ".join(str(r["point"][k]) for k in keys) + " | "
                     + " | ".join(_mark(r["holds"].get(c)) for c in CLAIMS) + f" | "
                     f"{_pair(c2)} | {c6s} |")
    return "\n".join(lines) + "\n"


def _pair(v: Any) -> str:
    if not v:
        return "-"
    return " / ".join("-" if x is None else f"{x:.3g}" for x in v)
