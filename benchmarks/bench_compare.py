"""Revision comparison: the same figures for two source trees in one session.

``python benchmarks/bench.py --compare-with OLD_SRC [--src NEW_SRC]``. Each tree gets
its own worker process (``bench_measure.py --serve`` with ``PYTHONPATH=<src>`` and its
own ``NUMBA_CACHE_DIR``), warmed up; the calls measuring every figure alternate
between the two (old, new, new, old, old, new, ...), so drift on the machine affects
both alike. Per figure: each tree's median over repeats, the ratio new/old of the
medians, and the ratios of the paired repeats (their spread is the noise level). Cold
start (``nsmc reproduce --quick`` in a fresh process, empty numba cache, then warm) is
measured for both the same way.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import IO, Any

import bench_measure as bm

HERE = Path(__file__).resolve().parent
LABELS = ("old", "new")
CHUNKS = 5  # calls per tree in a repeat of the closed loop and the step, alternating
BATCH_CHUNK = 200  # runs per batch call; a repeat alternates its chunks between the trees
QUIET_CORES = 0.2  # background CPU (cores) above which a repeat counts as disturbed


def _process_ticks(pid: int) -> int | None:
    """CPU time (user + system, all threads) of process ``pid``, clock ticks."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            f = fh.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return int(f[11]) + int(f[12])


def _children_seconds() -> float:
    """CPU time (user + system) of this process's finished children, s."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


class Worker:
    """One source tree's measuring process."""

    def __init__(self, label: str, src: Path, cache_dir: Path, log_path: Path) -> None:
        self.label, self.src, self.log_path = label, src, log_path
        env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=str(cache_dir))
        self._log: IO[str] = open(log_path, "w")  # closed in close()
        self.proc = subprocess.Popen(
            [sys.executable, str(HERE / "bench_measure.py"), "--serve"], cwd=HERE, env=env,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log, text=True,
            bufsize=1)

    def send(self, op: str, cpu: int | None = None, **args: Any) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps({"op": op, "args": args, "cpu": cpu}) + "\n")
        self.proc.stdin.flush()

    def receive(self) -> Any:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            self._log.flush()
            tail = self.log_path.read_text()[-1500:] if self.log_path.exists() else ""
            raise RuntimeError(f"the {self.label} worker ({self.src}) exited "
                               f"({self.proc.poll()}): {tail.strip()}")
        res = json.loads(line)
        if not res["ok"]:
            raise RuntimeError(f"{self.label} worker ({self.src}): {res['error']}\n"
                               f"{res.get('traceback', '')}")
        return res["result"]

    def call(self, op: str, cpu: int | None = None, **args: Any) -> Any:
        self.send(op, cpu, **args)
        return self.receive()

    def timed_call(self, op: str, cpu: int | None = None,
                   **args: Any) -> tuple[Any, float, float | None]:
        """The call's result, its wall time (s), and the CPU time (s) the rest of the
        machine used meanwhile: busy time of all CPUs less this worker's (from /proc,
        10 ms ticks; None where unavailable). Contention outside this OS (other virtual
        machines on the host) is not seen."""
        t0, busy0, own0 = time.perf_counter(), bm.busy_ticks(), _process_ticks(self.proc.pid)
        result = self.call(op, cpu, **args)
        t1, busy1, own1 = time.perf_counter(), bm.busy_ticks(), _process_ticks(self.proc.pid)
        if busy0 is None or busy1 is None or own0 is None or own1 is None:
            return result, t1 - t0, None
        others = (busy1 - busy0) - (own1 - own0)
        return result, t1 - t0, max(others, 0) / os.sysconf("SC_CLK_TCK")

    def close(self) -> None:
        try:
            if self.proc.stdin is not None:
                self.proc.stdin.close()
            self.proc.wait(timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            self.proc.kill()
            self.proc.wait()
        finally:
            self._log.close()


def _git(src: Path) -> dict[str, Any]:
    """Commit and dirtiness of the checkout holding ``src`` (None if not a git tree)."""
    try:
        rev = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"],
                             capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(src), "status", "--porcelain", "--", "."],
                               capture_output=True, text=True, check=True).stdout.strip()
        return {"commit": rev, "src_modified": bool(dirty)}
    except (OSError, subprocess.CalledProcessError):
        return {"commit": None, "src_modified": None}


def _summary(values: dict[str, list[float]], higher_is_better: bool,
             unit: str) -> dict[str, Any]:
    old, new = values["old"], values["new"]
    pairs = [n / o for o, n in zip(old, new, strict=True)]
    m_old, m_new = statistics.median(old), statistics.median(new)
    return {"unit": unit, "better": "higher" if higher_is_better else "lower",
            "old": {"median": m_old, "min": min(old), "max": max(old), "repeats": old},
            "new": {"median": m_new, "min": min(new), "max": max(new), "repeats": new},
            "ratio_new_over_old": m_new / m_old,
            "ratio_of_best": (max(new) / max(old)) if higher_is_better else
                             (min(new) / min(old)),
            "pair_ratios": pairs, "pair_ratio_median": statistics.median(pairs),
            "pair_ratio_min": min(pairs), "pair_ratio_max": max(pairs)}


def run_comparison(old_src: Path, new_src: Path, *, repeats: int = 7, quick: bool = False,
                   cold_repeats: int = 1, workdir: Path | None = None,
                   log: Any = print) -> dict[str, Any]:
    """Measure both trees (module docstring) and return the JSON document."""
    work = (Path(workdir) if workdir is not None else Path.cwd()).resolve()
    work.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix=".bench-compare-", dir=work))
    srcs = {"old": old_src.resolve(), "new": new_src.resolve()}
    t_start = time.perf_counter()
    batch_runs = bm.BATCH_RUNS_QUICK if quick else bm.BATCH_RUNS
    # a repeat: CHUNKS calls per tree alternating, each about 50 ms (20 ms quick), so a
    # slow spell of the machine (often well under a second here) hits both trees
    chunks = 3 if quick else CHUNKS
    step_batches, step_calls = (1, 10_000) if quick else (2, 20_000)  # per call
    loop_calls = 2 if quick else 4  # per call
    workers: dict[str, Worker] = {}
    try:
        # cold start first, while nothing else runs; the last cache of each tree is then
        # its worker's (warm) cache
        caches = {k: scratch / f"cache-{k}" for k in LABELS}
        cold: dict[str, dict[str, list[float]]] = {"empty": {k: [] for k in LABELS},
                                                   "warm": {k: [] for k in LABELS}}
        cold_bg: dict[str, dict[str, list[float | None]]] = {
            "empty": {k: [] for k in LABELS}, "warm": {k: [] for k in LABELS}}
        for i in range(cold_repeats):
            for k in LABELS:
                shutil.rmtree(caches[k], ignore_errors=True)
            for phase in ("empty", "warm"):
                for k in (LABELS if i % 2 == 0 else LABELS[::-1]):
                    log(f"cold start {i + 1}/{cold_repeats}, {phase} cache: {k}")
                    busy0, own0 = bm.busy_ticks(), _children_seconds()
                    cold[phase][k].append(bm.reproduce_quick(srcs[k], caches[k], scratch))
                    busy1, own1 = bm.busy_ticks(), _children_seconds()
                    cold_bg[phase][k].append(
                        None if busy0 is None or busy1 is None else max(
                            (busy1 - busy0) / os.sysconf("SC_CLK_TCK") - (own1 - own0), 0.0)
                        / cold[phase][k][-1])

        for k in LABELS:
            workers[k] = Worker(k, srcs[k], caches[k], scratch / f"worker-{k}.log")
        info = {k: w.call("hello") for k, w in workers.items()}
        for k in LABELS:
            got = Path(info[k]["nsmc_file"])
            if not got.is_relative_to(srcs[k]):
                raise RuntimeError(f"the {k} worker imported nsmc from {got}, not from "
                                   f"{srcs[k]}")
        log("warm-up (both trees at once)")
        for w in workers.values():
            w.send("warmup")
        warm = {k: w.receive() for k, w in workers.items()}

        figures: dict[str, dict[str, list[float]]] = {}
        background: dict[str, dict[str, list[float | None]]] = {}

        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []

        def interleave(name: str, op: str, reduce: Any, chunks: int = 1, pin: bool = True,
                       **args: Any) -> None:
            """``repeats`` values per tree, old and new alternating; a value is ``reduce``
            of ``chunks`` calls, themselves alternating (old, new, new, old, old, ...). With
            ``pin`` (single-threaded figures) both calls of a pair run on the same CPU,
            the CPUs taken in turn over the repeats: on a virtual machine one virtual
            CPU can be slower than another for minutes."""
            log(f"{name}: {repeats} repeats, old/new alternating")
            vals: dict[str, list[float]] = {k: [] for k in LABELS}
            bg: dict[str, list[float | None]] = {k: [] for k in LABELS}
            for i in range(repeats):
                cpu = cpus[i % len(cpus)] if pin and cpus else None
                res: dict[str, list[Any]] = {k: [] for k in LABELS}
                wall = dict.fromkeys(LABELS, 0.0)
                other: dict[str, float | None] = dict.fromkeys(LABELS, 0.0)
                for c in range(chunks):
                    # old, new, then new, old: neither tree always goes second
                    for k in (LABELS if (i * chunks + c) % 2 == 0 else LABELS[::-1]):
                        r, w, o = workers[k].timed_call(op, cpu, **args)
                        res[k].append(r)
                        wall[k] += w
                        prev = other[k]
                        other[k] = None if o is None or prev is None else prev + o
                for k in LABELS:
                    vals[k].append(reduce(res[k]))
                    o = other[k]
                    bg[k].append(None if o is None else o / wall[k])
            figures[name] = vals
            background[name] = bg

        def median_all(rs: list[list[float]]) -> float:
            return statistics.median(x for r in rs for x in r)

        interleave("closed_loop_s", "closed_loop", median_all, chunks=chunks,
                   calls=loop_calls)
        for preset in bm.STEP_PRESETS:
            interleave(f"step_us.{preset}", "step", median_all, chunks=chunks,
                       preset=preset, batches=step_batches, calls=step_calls)
        # a repeat's batch runs in chunks, alternating, so both trees share any burst
        chunk = min(batch_runs, BATCH_CHUNK)
        n_chunks = max(batch_runs // chunk, 1)
        interleave("batch_runs_per_s", "batch", lambda walls: chunk * len(walls) / sum(walls),
                   chunks=n_chunks, pin=False, runs=chunk)
        batch_runs = chunk * n_chunks
    finally:
        for w in workers.values():
            w.close()
        shutil.rmtree(scratch, ignore_errors=True)

    summary = {name: _summary(vals, name.startswith("batch"),
                              "runs/s" if name.startswith("batch") else
                              ("us" if name.startswith("step") else "s"))
               for name, vals in figures.items()}
    if cold_repeats > 0:
        for phase in ("empty", "warm"):
            summary[f"cold_start_s.{phase}"] = _summary(cold[phase], False, "s")
            background[f"cold_start_s.{phase}"] = cold_bg[phase]
    for name, bg in background.items():
        fig = summary[name]
        fig["background_cpu_cores"] = bg
        known = [x for k in LABELS for x in bg[k] if x is not None]
        fig["background_cpu_cores_max"] = max(known) if known else None
        quiet = [r for r, bo, bn in zip(fig["pair_ratios"], bg["old"], bg["new"], strict=True)
                 if bo is not None and bn is not None and max(bo, bn) <= QUIET_CORES]
        fig["quiet_pairs"] = len(quiet)
        fig["quiet_pair_ratio_median"] = statistics.median(quiet) if quiet else None
    trees = {k: {"src": str(srcs[k]), **_git(srcs[k]), **info[k],
                 "rms_error_rad": warm[k]["rms_error_rad"],
                 "worker_load_s": warm[k]["load_s"]} for k in LABELS}
    return {
        "mode": "compare", "trees": trees, "figures": summary,
        "machine": bm.machine_info(),
        "details": {
            "scenario": bm.SCENARIO,
            "closed_loop": f"simulate(engine='compiled'), 20 s run; per repeat the median "
                           f"of {chunks} x {loop_calls} calls",
            "step": f"NSMC.step from Python, us per call; per repeat the median of "
                    f"{chunks} x {step_batches} batches of {step_calls} calls; presets "
                    "paper_rate = NSMC.paper(nn2_increments='rate'), recommended = "
                    "NSMC.recommended()",
            "batch": f"{batch_runs} runs of simulate_batch(record=False) per repeat, in "
                     f"calls of {min(batch_runs, BATCH_CHUNK)} runs alternating between the "
                     "trees; runs / total wall time, including building the controllers",
            "cold_start": bm.REPRODUCE_QUICK + "; empty = fresh NUMBA_CACHE_DIR, warm = "
                          "the same again",
            "order": "per figure, the calls alternate between the trees (old, new, new, "
                     "old, old, new, ...: neither always second), a repeat being several "
                     "calls per tree (above); pair ratios are new_i / old_i of the repeats; "
                     "closed loop and step: both trees of a repeat on the same CPU, the "
                     "CPUs in turn over the repeats",
            "background_cpu_cores": "per repeat, CPU used by the rest of the machine "
                                    "during the measurement (cores, from /proc/stat, "
                                    "10 ms ticks); quiet pairs: both repeats at most "
                                    f"{QUIET_CORES} cores",
            "repeats": repeats, "cold_repeats": cold_repeats, "quick": quick,
            "bench_wall_s": time.perf_counter() - t_start,
        },
    }


def format_table(doc: dict[str, Any]) -> str:
    """The comparison as a text table."""
    t = doc["trees"]

    def tree(k: str) -> str:
        g = t[k]
        rev = (g["commit"] or "?")[:10] + (" +modified" if g["src_modified"] else "")
        return f"  {k}: {g['src']} ({rev})"

    def num(x: float) -> str:
        return f"{x:.4g}"

    lines = ["benchmarks/bench.py --compare-with: medians over repeats, ratio new/old "
             f"({doc['details']['repeats']} repeats, cold start "
             f"{doc['details']['cold_repeats']})", tree("old"), tree("new"), "",
             f"  {'figure':<24} {'unit':<7} {'old':>10} {'new':>10} {'new/old':>8} "
             f"{'pairs':>6} {'min-max':<12} {'quiet':<11} {'best':>6}  better  background"]
    disturbed = []
    for name, s in doc["figures"].items():
        bg = s.get("background_cpu_cores_max")
        quiet = "" if "quiet_pairs" not in s else f"{s['quiet_pairs']}/{len(s['pair_ratios'])}"
        if s.get("quiet_pair_ratio_median") is not None:
            quiet += f" {s['quiet_pair_ratio_median']:.3f}"
        lines.append(
            f"  {name:<24} {s['unit']:<7} {num(s['old']['median']):>10} "
            f"{num(s['new']['median']):>10} {s['ratio_new_over_old']:>8.3f} "
            f"{s['pair_ratio_median']:>6.3f} {s['pair_ratio_min']:.3f}-{s['pair_ratio_max']:.3f}  "
            f"{quiet:<11} "
            f"{s['ratio_of_best']:>6.3f}  {s['better']:<6}  "
            f"{'' if bg is None else f'<= {bg:.2f} cores'}")
        if bg is not None and bg > QUIET_CORES:
            disturbed.append(name)
    lines.append(
        "  new/old: ratio of the medians; pairs: median of the ratios new_i / old_i of the "
        "repeats, measured in\n  alternation (the least noisy figure), and their min-max; "
        f"quiet: how many pairs, and their median, ran\n  while the rest of the machine used "
        f"<= {QUIET_CORES} cores (background: its maximum; load from outside this OS is\n"
        "  not seen); best: ratio of the best repeats (min time, max rate)")
    if disturbed:
        lines.append(f"  warning: other processes used CPU during {', '.join(disturbed)}: "
                     "those spreads include their load; compare the quiet pairs, or rerun "
                     "on an idle machine")
    return "\n".join(lines)
