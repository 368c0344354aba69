"""Speed benchmarks of nsmc, as ratios against references run alongside (``make bench``).

    python benchmarks/bench.py [--json FILE] [--repeats N] [--quick]
    python benchmarks/bench.py --compare-with OTHER_SRC [--src SRC] [--json FILE]

The first form measures the nsmc that ``import nsmc`` finds (in ``make``'s venv, this
checkout's ``src``); the second measures two source trees in one session
(:mod:`bench_compare`). Only the public API of nsmc and its command line are used
(:mod:`bench_measure`), so the harness also measures older or refactored revisions.
Every number comes from one run on this machine, on the paper scenario: the two-link
arm (``TwoLinkArm.paper()``), ``NSMC.paper(nn2_increments="rate")``, the paper
reference, initial error 0.1 rad per joint, 20 s simulated, Ts = 2 ms, 4 RK4 substeps.

``closed_loop_s``
    Wall time of one 20 s run through ``nsmc.sim.simulate(..., engine="compiled")``
    (the loop plus evaluating the reference on the sample grid, recording and building
    the result), median over ``4 x repeats`` calls after a warm-up.
``numpy_reference_s``, ``numpy_reference_ratio``
    The same run in plain numpy (``nsmc.reference.numpy_loop``), and its ratio to
    ``closed_loop_s``.
``opensmc_s``, ``opensmc_ratio``
    OpenSMC 2.0's own ``Simulator`` (RK4, dt = 0.5 ms, 20 s) on its ``TwoLinkArm``
    with the paper arm's inertia and viscous friction and no gravity, driven by its
    multi-channel ``PID`` with nsmc's PD gains; the exact configuration is written to
    the JSON (``details.opensmc``).
``step_us``, ``step_us_recommended``
    ``NSMC.step`` of ``NSMC.paper(nn2_increments="rate")`` (and of
    ``NSMC.recommended()``) called from Python with preallocated arrays, microseconds
    per call (median over batches of calls; the Python loop's own cost is included).
``batch_runs_per_s``
    Paper-scenario runs per second through ``nsmc.sim.simulate_batch`` with
    ``record=False`` (numba ``prange`` over this machine's cores), distinct seeds.
``panda_realtime_factor``
    Simulated seconds per wall second of ``examples/panda.toml``'s scenario (7-DOF
    Panda, Pinocchio, NSMC at 1 kHz), from ``nsmc run``'s own timing of the simulation.
``cold_start_s``
    Wall time of ``nsmc reproduce --quick`` in a fresh process, first with an empty
    numba cache (``NUMBA_CACHE_DIR`` set to a new folder), then again with that cache.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, NoReturn

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:  # the sibling modules, also when loaded from a path
    sys.path.insert(0, str(HERE))

import bench_compare  # noqa: E402
import bench_measure as bm  # noqa: E402

CHECKOUT_SRC = HERE.parent / "src"

TARGETS = {  # name: (target, "<=" or ">=")
    "closed_loop_s": (0.015, "<="),
    "numpy_reference_ratio": (100.0, ">="),
    "opensmc_ratio": (100.0, ">="),
    "step_us": (2.0, "<="),
    "batch_runs_per_s": (120.0, ">="),
    "panda_realtime_factor": (20.0, ">="),
}


def _log(msg: str) -> None:
    print(f"[bench] {msg}", file=sys.stderr, flush=True)


def write_json(path: Path, doc: dict[str, Any]) -> None:
    """Write ``doc`` atomically: a temp file in the same folder, then os.replace."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(json.dumps(doc, indent=2) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# --------------------------------------------------------------------------------------
# the normal benchmark: this environment's nsmc, in this process
# --------------------------------------------------------------------------------------
def run_benchmarks(repeats: int = 5, quick: bool = False,
                   workdir: str | os.PathLike | None = None) -> dict[str, Any]:
    """Measure everything (module docstring) and return the JSON document.

    Parameters
    ----------
    repeats : int
        Repeats of each fast measurement (median reported); the slow references
        (numpy, OpenSMC, the batch, the Panda) use at most 3, or 1 with ``quick``.
    quick : bool
        Fewer repeats and calls, and a batch of 200 runs instead of 1000.
    workdir : path, optional
        Where the cold-start and Panda scratch folders are made (and removed);
        default the current directory.
    """
    if not (isinstance(repeats, int) and repeats >= 1):
        raise ValueError(f"repeats = {repeats!r}: an integer >= 1")
    work = (Path(workdir) if workdir is not None else Path.cwd()).resolve()
    work.mkdir(parents=True, exist_ok=True)
    slow = 1 if quick else min(repeats, 3)
    t_start = time.perf_counter()
    info = bm.nsmc_info()
    src = Path(info["nsmc_file"]).parents[1]  # the tree the subprocesses must run too
    _log(f"nsmc from {src}; warm-up")
    m = bm.Measurements()
    warm = m.warmup()

    _log("closed loop (simulate, engine='compiled')")
    t_loop = m.closed_loop(4 * repeats)
    closed = statistics.median(t_loop)
    _log("numpy reference")
    ref = bm.measure_numpy_reference(slow)
    _log("OpenSMC")
    osmc = bm.measure_opensmc(slow)
    _log("controller step")
    batches, calls = (10, 10_000) if quick else (25, 20_000)
    steps = {p: m.step(p, batches, calls) for p in bm.STEP_PRESETS}
    n_batch = bm.BATCH_RUNS_QUICK if quick else bm.BATCH_RUNS
    _log(f"batch of {n_batch} runs")
    t_batch = [m.batch(n_batch) for _ in range(slow)]
    batch_rate = n_batch / statistics.median(t_batch)
    _log("Panda (Pinocchio) at 1 kHz, through nsmc run")
    panda = bm.measure_panda(2.0 if quick else 5.0, slow, src, None, work)
    _log("cold start (two fresh processes)")
    cold = bm.measure_cold_start(src, work)

    doc: dict[str, Any] = {
        "closed_loop_s": closed,
        "numpy_reference_s": ref["numpy_reference_s"],
        "numpy_reference_ratio": ref["numpy_reference_s"] / closed,
        "opensmc_s": osmc["opensmc_s"],
        "opensmc_ratio": None if osmc["opensmc_s"] is None else osmc["opensmc_s"] / closed,
        "step_us": statistics.median(steps["paper_rate"]),
        "step_us_recommended": statistics.median(steps["recommended"]),
        "batch_runs_per_s": batch_rate,
        "cold_start_s": cold["cold_start_s"],
        "panda_realtime_factor": panda["panda_realtime_factor"],
        "machine": bm.machine_info(),
        "nsmc": {**info, "src": str(src)},
    }
    doc["targets"] = {
        k: {"target": v, "rule": rule,
            "met": None if doc[k] is None else bool(doc[k] <= v if rule == "<=" else doc[k] >= v)}
        for k, (v, rule) in TARGETS.items()
    }
    doc["details"] = {
        "scenario": bm.SCENARIO, "quick": quick, "repeats": repeats, "slow_repeats": slow,
        "closed_loop": {"closed_loop_s": closed, "closed_loop_min_s": min(t_loop),
                        "calls": len(t_loop), "raw_s": t_loop,
                        "measured": "nsmc.sim.simulate(..., engine='compiled')",
                        "rms_error_rad": warm["rms_error_rad"]},
        "warmup": warm, "numpy_reference": ref, "opensmc": osmc,
        "step": {p: {"median_us": statistics.median(v), "min_us": min(v), "raw_us": v}
                 for p, v in steps.items()} | {"calls": batches * calls},
        "batch": {"batch_runs_per_s": batch_rate, "runs": n_batch, "raw_s": t_batch},
        "cold_start": cold, "panda": panda,
        "bench_wall_s": time.perf_counter() - t_start,
    }
    return doc


def format_table(doc: dict[str, Any]) -> str:
    """The headline numbers as a text table."""
    tg = doc["targets"]

    def row(name: str, value: Any, unit: str) -> str:
        if value is None:
            shown = "n/a"
        elif isinstance(value, float) and abs(value) < 0.1:
            shown = f"{value:.4g}"
        else:
            shown = f"{value:,.3g}" if isinstance(value, float) and value < 1000 else \
                f"{value:,.0f}"
        target = ""
        if name in tg:
            t = tg[name]
            target = f"{t['rule']} {t['target']:g}  " + \
                ("ok" if t["met"] else ("n/a" if t["met"] is None else "MISSED"))
        return f"  {name:<24} {shown:>12} {unit:<8} {target}"

    cold = doc["cold_start_s"]
    m = doc["machine"]
    lines = [
        f"benchmarks/bench.py on {m['cpu']} ({m['usable_cores']} cores, numba {m['numba']}, "
        f"numpy {m['numpy']}); nsmc from {doc['nsmc']['src']}",
        row("closed_loop_s", doc["closed_loop_s"], "s"),
        row("numpy_reference_s", doc["numpy_reference_s"], "s"),
        row("numpy_reference_ratio", doc["numpy_reference_ratio"], "x"),
        row("opensmc_s", doc["opensmc_s"], "s"),
        row("opensmc_ratio", doc["opensmc_ratio"], "x"),
        row("step_us", doc["step_us"], "us"),
        row("step_us_recommended", doc["step_us_recommended"], "us"),
        row("batch_runs_per_s", doc["batch_runs_per_s"], "runs/s"),
        row("panda_realtime_factor", doc.get("panda_realtime_factor"), "x RT"),
        row("cold_start_s.first", cold["first"], "s"),
        row("cold_start_s.second", cold["second"], "s"),
    ]
    skipped = doc.get("details", {}).get("panda", {}).get("skipped")
    if skipped:
        lines.append(f"  (panda_realtime_factor skipped: {skipped[-300:]})")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2
        self.exit(2, f"bench: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="bench",
        description="Measure the compiled closed loop, the controller step, batched runs "
                    "and cold start on the paper scenario (NSMC, 20 s, Ts = 2 ms, 4 RK4 "
                    "substeps), with a plain-numpy implementation and OpenSMC run in the "
                    "same session for ratios; or, with --compare-with, the same figures "
                    "for two source trees in one session. Prints a table and optionally "
                    "writes JSON.")
    p.add_argument("--json", metavar="FILE", default=None,
                   help="write the results as JSON to FILE (folder created if missing)")
    p.add_argument("--repeats", metavar="N", type=int, default=None,
                   help="repeats per measurement, median reported (default 5; 7 with "
                        "--compare-with; the slow references use at most 3)")
    p.add_argument("--quick", action="store_true",
                   help="fewer repeats and calls, a 200-run batch: about 2 minutes on 2 "
                        "cores, most of it the two cold starts")
    p.add_argument("--compare-with", metavar="OLD_SRC", default=None,
                   help="the src folder of another checkout (e.g. a git worktree of an "
                        "older commit): measure it and --src alternately in one session, "
                        "report medians and ratios new/old")
    p.add_argument("--src", metavar="NEW_SRC", default=None,
                   help=f"with --compare-with: the new tree (default {CHECKOUT_SRC})")
    p.add_argument("--cold-repeats", metavar="N", type=int, default=1,
                   help="with --compare-with: cold-start repeats per tree, each with a "
                        "fresh cache (default 1; 0 skips the cold start)")
    return p


def _src_folder(parser: argparse.ArgumentParser, option: str, value: str) -> Path:
    path = Path(value).expanduser()
    if not (path / "nsmc" / "__init__.py").is_file():
        parser.error(f"{option} = {value}: a source folder holding nsmc/__init__.py "
                     "(the src folder of a checkout)")
    return path.resolve()


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    compare = args.compare_with is not None
    if args.repeats is None:
        args.repeats = 7 if compare else 5
    if args.repeats < 1:
        parser.error(f"--repeats = {args.repeats}: an integer >= 1")
    if args.cold_repeats < 0:
        parser.error(f"--cold-repeats = {args.cold_repeats}: an integer >= 0")
    if not compare and args.src is not None:
        parser.error("--src: only with --compare-with")
    out = Path(args.json) if args.json else None
    if out is not None and out.is_dir():
        parser.error(f"--json = {args.json}: a file path, not a folder")
    workdir = out.parent if out is not None else Path.cwd()
    try:
        if compare:
            old = _src_folder(parser, "--compare-with", args.compare_with)
            new = _src_folder(parser, "--src", args.src or str(CHECKOUT_SRC))
            doc = bench_compare.run_comparison(
                old, new, repeats=args.repeats, quick=args.quick,
                cold_repeats=args.cold_repeats, workdir=workdir, log=_log)
            print(bench_compare.format_table(doc))
        else:
            doc = run_benchmarks(repeats=args.repeats, quick=args.quick, workdir=workdir)
            print(format_table(doc))
    except KeyboardInterrupt:
        print("bench: interrupted", file=sys.stderr)
        return 130
    if out is not None:
        write_json(out, doc)
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
