"""Parameter sweeps that resume and scale out (Dask).

A sweep is a scenario config (:mod:`nsmc.scenario.config`) plus a ``[sweep]``
section mapping dotted config keys to lists of values; the grid is their Cartesian
product::

    [sweep]
    "controller.mu" = [0.04, 0.1, 0.2]
    "change.payload" = [0.0, 1.0, 2.0]
    "run.seed" = [0, 1, 2]

Each point is one simulation whose final-window metrics are written to
``points/<id>.json`` atomically, ``id`` being a hash of the point's full config. A
point whose file exists is not run again, so an interrupted sweep resumes where it
stopped and a finished one re-reads its results. At the end ``sweep.json`` and
``sweep.csv`` (one row per point and joint) collect every point.

Points run as Dask tasks: ``scheduler="processes"`` (default, all local cores),
``"threads"``, ``"synchronous"`` (in-process, for debugging) or the address of a
Dask distributed scheduler (``tcp://host:8786``) to spread a sweep over machines.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import io
import itertools
import json
import sys
import time
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..io import atomic_write_text, output_folder, remove_stale_temporaries, to_jsonable, write_json
from ..metrics import metric_names
from .parallel import (
    check_scheduler,
    compute_tasks,
    folder_lock,
    scheduler_client,
)


def _set(cfg: dict[str, Any], dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    if len(parts) < 2 or not all(parts):
        raise ConfigError(f"sweep.{dotted}", value, "a key 'section.name', e.g. 'controller.mu'")
    node = cfg
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise ConfigError(f"sweep.{dotted}", value, f"a key inside a table ({p} is not)")
    node[parts[-1]] = value


def expand(spec: dict[str, Any]) -> list[dict[str, Any]]:
    """The grid's points: one full config per combination, with its ``point`` values."""
    spec = copy.deepcopy(spec)
    grid = spec.pop("sweep", None)
    if not isinstance(grid, dict) or not grid:
        raise ConfigError("sweep", grid, "a [sweep] table of 'section.key' = [values, ...]")
    from ..scenario.config import SECTIONS

    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise ConfigError(f"sweep.{k}", v, "a non-empty list of values")
        section = k.split(".")[0]
        if section not in SECTIONS or section == "sweep":
            raise ConfigError(f"sweep.{k}", v, "a key 'section.name' of a config section: "
                              + ", ".join(s for s in SECTIONS if s != "sweep"))
        seen = [json.dumps(x, sort_keys=True) for x in v]
        if len(set(seen)) != len(seen):
            raise ConfigError(f"sweep.{k}", v, "distinct values (a repeated value is the "
                                               "same point)")
    keys = list(grid)
    points = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        cfg = copy.deepcopy(spec)
        for k, v in zip(keys, combo, strict=True):
            _set(cfg, k, v)
        points.append({"point": dict(zip(keys, combo, strict=True)), "config": cfg})
    return points


def point_id(config: dict[str, Any]) -> str:
    """A stable id of a point: the hash of its canonical JSON config."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def run_point(config: dict[str, Any], base: str, out_file: str) -> dict[str, Any]:
    """Simulate one point and write its metrics to ``out_file`` (atomically)."""
    from ..plugins import load_from_environment
    from ..scenario import scenario_metrics
    from ..scenario.config import scenario_from_dict

    load_from_environment()  # in a worker process: the parent's --plugin modules
    sc = scenario_from_dict(copy.deepcopy(config), base=Path(base))
    t = time.perf_counter()
    r = sc.simulate()
    row = scenario_metrics(sc, r)
    row.update(wall_s=time.perf_counter() - t, window=list(sc.final_window()))
    doc = to_jsonable({"config": config, **row})
    write_json(out_file, doc, indent=1)
    return doc


def run_sweep(spec: dict[str, Any], out_dir: str | Path, *, base: str | Path = ".",
              scheduler: str = "processes", workers: int | None = None,
              progress: bool = True) -> dict[str, Any]:
    """Run (or resume) a sweep; returns the collected results."""

    from ..scenario.config import scenario_from_dict
    from ..sim.simulator import run_samples

    out = output_folder(out_dir)
    check_scheduler(scheduler)
    points = expand(spec)
    # validate every point before spending time on any, or writing anything
    runs = []
    for p in points:
        try:
            sc = scenario_from_dict(copy.deepcopy(p["config"]), base=Path(base))
            run_samples(sc.duration, sc.options, int(sc.plant.n_joints))  # size limits
            runs.append((sc.plant, sc.controller))
        except ConfigError as exc:
            raise ConfigError(exc.field, exc.value,
                              f"{exc.allowed} (sweep point {p['point']})") from None
    client = scheduler_client(scheduler, workers)  # unreachable: refused, nothing made
    if progress and client is None:  # (a remote cluster compiles in its own caches)
        from .cold_start import say_if_compiling

        say_if_compiling(runs)
    try:
        (out / "points").mkdir(parents=True, exist_ok=True)
        with folder_lock(out):
            remove_stale_temporaries(out / "points")  # what a killed sweep was writing
            return _run_locked(points, out, base, scheduler, client, workers, progress)
    finally:
        if client is not None:
            client.close()


def _run_locked(points: list[dict[str, Any]], out: Path, base: str | Path, scheduler: str,
                client: Any, workers: int | None, progress: bool) -> dict[str, Any]:
    import dask

    todo = []
    for p in points:
        p["id"] = point_id(p["config"])
        p["file"] = out / "points" / f"{p['id']}.json"
        if p["file"].exists() and not _readable_point(p["file"]):
            aside = p["file"].with_suffix(".json.corrupt")
            p["file"].replace(aside)
            print(f"nsmc sweep: {p['file']} was not a complete point file; moved to "
                  f"{aside.name}, running the point again", file=sys.stderr)
        if not p["file"].exists():
            todo.append(p)
    tasks = [dask.delayed(run_point)(p["config"], str(base), str(p["file"]),
                                     dask_key_name=f"point-{p['id']}") for p in todo]
    compute_tasks(tasks, scheduler, client, workers, progress, "point")
    rows = []
    for p in points:
        doc = json.loads(p["file"].read_text())
        rows.append({"id": p["id"], "point": p["point"],
                     **{k: v for k, v in doc.items() if k != "config"}})
    result = {"n_points": len(points), "n_run_now": len(todo), "points": rows}
    write_json(out / "sweep.json", result, indent=1)
    atomic_write_text(out / "sweep.csv", _csv(rows, list(points[0]["point"])))
    return result


def _readable_point(path: Path) -> bool:
    """True if ``path`` holds a complete point document (an interrupted or damaged
    write leaves an empty or truncated file)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(doc, dict) and "success" in doc and "config" in doc


def _csv(rows: list[dict[str, Any]], keys: list[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    metric_keys = metric_names()
    w.writerow(["id", *keys, "joint", "success", *metric_keys])
    for r in rows:
        m = len(r.get("rms_error") or [None])
        for j in range(m):
            vals = [(r.get(k) or [None] * m)[j] for k in metric_keys]
            w.writerow([r["id"], *(r["point"][k] for k in keys), j + 1, r["success"],
                        *["" if v is None else v for v in vals]])
    return buf.getvalue()
