"""Measurements of the benchmark harness, through the public API of nsmc only.

Used in-process by ``benchmarks/bench.py`` (the normal benchmark) and, for the
revision comparison, as a long-lived worker process per source tree::

    PYTHONPATH=<src> NUMBA_CACHE_DIR=<dir> python benchmarks/bench_measure.py --serve

The worker reads one JSON request per line on stdin (``{"op": ..., "args": {...}}``,
optionally ``"cpu": N`` to run it with the main thread on CPU N)
and answers one JSON line on stdout (``{"ok": true, "result": ...}`` or ``{"ok":
false, "error": ...}``); anything else the process prints goes to stderr.

nsmc is imported lazily, so whichever tree is first on ``sys.path`` is the one
measured. The only nsmc names used: ``nsmc.controllers.NSMC`` (constructors,
``reset``, ``step``), ``nsmc.sim.simulate`` / ``simulate_batch`` / ``SimOptions``,
``nsmc.plants.TwoLinkArm``, ``nsmc.trajectories.paper_reference``,
``nsmc.reference.numpy_loop`` and the ``nsmc`` command line (``python -m nsmc.cli``).
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

DURATION = 20.0  # s, simulated per run
TS = 0.002  # s
SUBSTEPS = 4
INITIAL_ERROR = (0.1, 0.1)  # rad
OPENSMC_DT = 0.5e-3  # s
# nsmc's PD gains (nsmc.controllers.PD defaults), used for OpenSMC's PID: like-for-like
# tracking loops. Written out so the harness does not depend on PD.
PD_KP = (2500.0, 250.0)
PD_KD = (125.0, 12.5)
BATCH_RUNS = 1000
BATCH_RUNS_QUICK = 200
STEP_PRESETS = ("paper_rate", "recommended")  # NSMC.paper(nn2_increments="rate"), .recommended()
SCENARIO = {"plant": "TwoLinkArm.paper()", "controller": "NSMC.paper(nn2_increments='rate')",
            "reference": "paper_reference()", "initial_error_rad": list(INITIAL_ERROR),
            "duration_s": DURATION, "Ts_s": TS, "substeps": SUBSTEPS}


def busy_ticks() -> int | None:
    """Busy CPU time of the whole machine (user, nice, system, irq, softirq, steal),
    clock ticks; None if unknown (no /proc/stat)."""
    try:
        with open("/proc/stat") as fh:
            f = [int(x) for x in fh.readline().split()[1:9]]
    except (OSError, ValueError):
        return None
    user, nice, system, _idle, _iowait, irq, softirq, steal = f
    return user + nice + system + irq + softirq + steal


def timed(fn: Callable[[], Any], repeats: int) -> list[float]:
    """Wall times (s) of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def field(batch: Any, name: str) -> Any:
    """A field of :func:`nsmc.sim.simulate_batch`'s result, whether a dict or an object."""
    return batch[name] if isinstance(batch, dict) else getattr(batch, name)


def make_controller(preset: str) -> Any:
    from nsmc.controllers import NSMC

    if preset == "paper_rate":
        return NSMC.paper(nn2_increments="rate")
    if preset == "recommended":
        return NSMC.recommended()
    raise ValueError(f"unknown controller preset {preset!r}; one of {STEP_PRESETS}")


class Measurements:
    """The paper scenario (module constants) and the timed operations on it."""

    def __init__(self) -> None:
        from nsmc.plants import TwoLinkArm
        from nsmc.sim import SimOptions
        from nsmc.trajectories import paper_reference

        self.arm = TwoLinkArm.paper()
        self.ref = paper_reference()
        self.opts = SimOptions(Ts=TS, substeps=SUBSTEPS)
        self.ctrl = make_controller("paper_rate")
        self.step_ctrls = {p: make_controller(p) for p in STEP_PRESETS}
        self.step_args = (np.array([0.1, -0.2]), np.array([0.3, 0.1]),
                          np.array([0.12, -0.18]), np.array([0.31, 0.12]), np.zeros(2))

    # ---- the operations -------------------------------------------------------------
    def simulate_once(self) -> Any:
        from nsmc.sim import simulate

        return simulate(self.arm, self.ctrl, self.ref, DURATION, options=self.opts,
                        initial_error=INITIAL_ERROR, engine="compiled")

    def closed_loop(self, calls: int) -> list[float]:
        """Wall times (s) of ``calls`` 20 s runs through simulate(engine="compiled")."""
        return timed(self.simulate_once, calls)

    def step(self, preset: str, batches: int, calls: int) -> list[float]:
        """``NSMC.step`` from a Python loop, same preallocated arrays: us per call, per
        batch of ``calls`` calls (the controller is reset first)."""
        ctrl = self.step_ctrls[preset]
        ctrl.reset(0)
        step = ctrl.step
        q, dq, qd, dqd, ddqd = self.step_args

        def run() -> None:
            for _ in range(calls):
                step(0.0, q, dq, qd, dqd, ddqd)

        return [1e6 * x / calls for x in timed(run, batches)]

    def batch(self, runs: int) -> float:
        """Wall time (s) of simulate_batch(record=False) over ``runs`` paper runs with
        seeds 0..runs-1, including building the controllers."""
        from nsmc.sim import simulate_batch

        t0 = time.perf_counter()
        ctrls = [make_controller("paper_rate") for _ in range(runs)]
        out = simulate_batch([self.arm] * runs, ctrls, self.ref, DURATION, options=self.opts,
                             initial_errors=INITIAL_ERROR, seeds=range(runs), record=False)
        wall = time.perf_counter() - t0
        if not np.all(np.asarray(field(out, "status")) == 0):
            raise RuntimeError("a batch run failed")
        return wall

    # ---- set-up ---------------------------------------------------------------------
    def check(self) -> dict[str, Any]:
        """One run: it must succeed; its RMS error is reported."""
        r = self.simulate_once()
        if not r.success:
            raise RuntimeError(f"the paper run failed: {r.message}")
        return {"rms_error_rad": np.sqrt(np.mean(r.e**2, axis=0)).tolist()}

    def warmup(self, seconds: float = 0.5, batch_runs: int = 50) -> dict[str, Any]:
        """Compile or load every kernel, then run each operation for a while (the first
        calls after loading run slower)."""
        t0 = time.perf_counter()
        info = self.check()
        for p in STEP_PRESETS:
            self.step(p, 1, 1000)
        self.batch(2)
        t_loaded = time.perf_counter() - t0
        t_end = time.perf_counter() + seconds
        while time.perf_counter() < t_end:
            self.simulate_once()
        for p in STEP_PRESETS:
            self.step(p, 5, 20_000)
        self.batch(batch_runs)
        return {**info, "load_s": t_loaded, "warmup_s": time.perf_counter() - t0}


def machine_info() -> dict[str, Any]:
    import numba

    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count() or 1
    return {"cpu": cpu, "cores": os.cpu_count(), "usable_cores": usable,
            "numba_threads": numba.get_num_threads(), "numba": numba.__version__,
            "numpy": np.__version__, "python": platform.python_version(),
            "platform": platform.platform(),
            "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None}


def nsmc_info() -> dict[str, Any]:
    import nsmc

    return {"nsmc_file": str(Path(nsmc.__file__).resolve()),
            "nsmc_version": getattr(nsmc, "__version__", "?")}


# --------------------------------------------------------------------------------------
# references run alongside (normal benchmark)
# --------------------------------------------------------------------------------------
def measure_numpy_reference(repeats: int) -> dict[str, Any]:
    """The paper run in plain numpy (nsmc.reference.numpy_loop)."""
    from nsmc.plants import TwoLinkArm
    from nsmc.reference.numpy_loop import simulate_reference
    from nsmc.trajectories import paper_reference

    arm, ref = TwoLinkArm.paper(), paper_reference()
    times = []
    for _ in range(repeats):
        ctrl = make_controller("paper_rate")
        t0 = time.perf_counter()
        rr = simulate_reference(arm, ctrl, ref, DURATION, Ts=TS, substeps=SUBSTEPS,
                                initial_error=INITIAL_ERROR)
        times.append(time.perf_counter() - t0)
        if not rr.success:
            raise RuntimeError(f"numpy reference run failed: {rr.message}")
    return {"numpy_reference_s": statistics.median(times), "raw_s": times}


def opensmc_arm_parameters(params: Any) -> dict[str, float]:
    """OpenSMC ``TwoLinkArm`` link parameters with the same M(q) as ``params`` (p1..p3).

    OpenSMC's M11 = m1 lc1^2 + I1 + m2 (l1^2 + lc2^2 + 2 l1 lc2 cos q2) + I2,
    M12 = m2 (lc2^2 + l1 lc2 cos q2) + I2, M22 = m2 lc2^2 + I2; so p3 = m2 l1 lc2,
    p2 = m2 lc2^2 + I2, p1 - p2 = m1 lc1^2 + I1 + m2 l1^2. With the project's link
    lengths, both centres of mass at mid-link and I1 taking half of m1 lc1^2 + I1.
    """
    l1, l2 = float(params.l1), float(params.l2)
    lc1, lc2 = 0.5 * l1, 0.5 * l2
    m2 = params.p3 / (l1 * lc2)
    I2 = params.p2 - m2 * lc2**2
    rest = params.p1 - params.p2 - m2 * l1**2  # m1 lc1^2 + I1
    if I2 <= 0 or rest <= 0:
        raise ValueError(f"p1..p3 = {(params.p1, params.p2, params.p3)} are not realisable "
                         "with mid-link centres of mass")
    I1 = 0.5 * rest
    m1 = (rest - I1) / lc1**2
    return {"m1": m1, "m2": m2, "l1": l1, "l2": l2, "lc1": lc1, "lc2": lc2, "I1": I1,
            "I2": I2, "g": 0.0, "b1": float(params.viscous[0]),
            "b2": float(params.viscous[1])}


def measure_opensmc(repeats: int) -> dict[str, Any]:
    """OpenSMC's Simulator + TwoLinkArm + multi-channel PID, dt = 0.5 ms, 20 s."""
    try:
        import opensmc
        from opensmc.controllers.pid import PID
        from opensmc.plants.two_link_arm import TwoLinkArm as OSArm
        from opensmc.simulator import Simulator
    except ImportError as exc:
        return {"opensmc_s": None, "error": f"opensmc not importable: {exc}"}

    from nsmc.plants import TwoLinkArm
    from nsmc.trajectories import paper_reference

    arm, ref = TwoLinkArm.paper(), paper_reference()
    link = opensmc_arm_parameters(arm.params)
    plant = OSArm(**link)
    # the OpenSMC arm must have the paper arm's inertia matrix
    for q2 in np.linspace(-np.pi, np.pi, 7):
        np.testing.assert_allclose(plant.mass_matrix(0.0, q2),
                                   arm.mass_matrix(np.array([0.0, q2])), rtol=1e-12)
    Kp = np.asarray(PD_KP, dtype=np.float64)
    Kd = np.asarray(PD_KD, dtype=np.float64)
    tau_max = np.asarray(arm.params.tau_max, dtype=np.float64)
    sim = Simulator(dt=OPENSMC_DT, T=DURATION, method="rk4")
    n_steps = int(sim.T / sim.dt)
    # reference on the simulator's grid, as OpenSMC's state order [q1, q1', q2, q2']
    t_grid = np.arange(n_steps + 1) * OPENSMC_DT
    qd, dqd, _ = ref.evaluate(t_grid)
    xref = np.stack([qd[:, 0], dqd[:, 0], qd[:, 1], dqd[:, 1]], axis=1)

    def ref_fn(t: float) -> np.ndarray:  # a table look-up: the reference costs nothing
        return xref[int(round(t / OPENSMC_DT))]

    x0 = xref[0].copy()
    x0[[0, 2]] -= np.asarray(INITIAL_ERROR)
    times, result = [], None
    for _ in range(repeats):
        ctrl = PID(Kp=Kp, Kd=Kd, Ki=0.0, dt=OPENSMC_DT, u_max=tau_max, n_channels=2)
        t0 = time.perf_counter()
        result = sim.run(ctrl, plant, ref_fn, None, x0)
        times.append(time.perf_counter() - t0)
    assert result is not None
    e = result["e"][:, [0, 2]]
    if not np.all(np.isfinite(e)):
        raise RuntimeError("the OpenSMC run diverged")
    return {
        "opensmc_s": statistics.median(times), "raw_s": times,
        "config": {
            "opensmc_version": getattr(opensmc, "__version__", "?"),
            "simulator": {"class": "opensmc.simulator.Simulator", "dt_s": OPENSMC_DT,
                          "T_s": DURATION, "method": "rk4", "steps": n_steps},
            "plant": {"class": "opensmc.plants.two_link_arm.TwoLinkArm", **link,
                      "note": "same M(q) as the paper arm (checked to 1e-12), no gravity, "
                              "viscous friction 5.3 / 1.1 N m s; OpenSMC's arm has no "
                              "Coulomb friction"},
            "controller": {"class": "opensmc.controllers.pid.PID", "Kp": Kp.tolist(),
                           "Kd": Kd.tolist(), "Ki": 0.0, "dt": OPENSMC_DT,
                           "u_max": tau_max.tolist(), "n_channels": 2,
                           "note": "gains of nsmc's PD; called every integration step "
                                   "(OpenSMC has no sample-and-hold)"},
            "reference": "nsmc paper_reference() tabulated on the dt grid (look-up)",
            "x0": x0.tolist(),
        },
        "rms_error_rad": np.sqrt(np.mean(e**2, axis=0)).tolist(),
    }


# --------------------------------------------------------------------------------------
# the nsmc command line in fresh processes
# --------------------------------------------------------------------------------------
def cli_env(src: str | os.PathLike, cache_dir: str | os.PathLike | None) -> dict[str, str]:
    """Environment for ``python -m nsmc.cli`` on the tree ``src``, with the numba cache
    ``cache_dir`` (None: this process's setting)."""
    env = dict(os.environ, PYTHONPATH=str(Path(src).resolve()), MPLBACKEND="Agg")
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(Path(cache_dir).resolve())
    return env


def run_cli(args: list[str], src: str | os.PathLike, cache_dir: str | os.PathLike | None,
            cwd: str | os.PathLike) -> float:
    """Wall time (s) of ``python -m nsmc.cli ARGS`` in a fresh process (run from ``cwd``,
    so the current folder cannot shadow ``src``)."""
    cmd = [sys.executable, "-m", "nsmc.cli", *args]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=cli_env(src, cache_dir), cwd=cwd, capture_output=True,
                          text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"nsmc {' '.join(args)} failed ({proc.returncode}) with "
                           f"PYTHONPATH={src}: {proc.stderr.strip()[-500:]}")
    return wall


REPRODUCE_QUICK = "python -m nsmc.cli reproduce --quick --out <tmpdir> --no-progress"


def reproduce_quick(src: str | os.PathLike, cache_dir: str | os.PathLike,
                    scratch: str | os.PathLike) -> float:
    """Wall time (s) of ``nsmc reproduce --quick`` on ``src`` with ``cache_dir``."""
    out = Path(tempfile.mkdtemp(prefix="reproduce-", dir=Path(scratch).resolve()))
    try:
        return run_cli(["reproduce", "--quick", "--out", str(out), "--no-progress"], src,
                       cache_dir, scratch)
    finally:
        shutil.rmtree(out, ignore_errors=True)


def measure_cold_start(src: str | os.PathLike, workdir: Path) -> dict[str, Any]:
    """``nsmc reproduce --quick`` in fresh processes: empty numba cache, then warm."""
    scratch = Path(tempfile.mkdtemp(prefix=".bench-cold-", dir=Path(workdir).resolve()))
    try:
        cache = scratch / "numba_cache"
        times = {key: reproduce_quick(src, cache, scratch) for key in ("first", "second")}
        return {"cold_start_s": times, "command": REPRODUCE_QUICK, "src": str(src)}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


PANDA_TOML = """\
# examples/panda.toml's scenario: Franka Panda (Pinocchio), NSMC at 1 kHz, 2 RK4 substeps
[plant]
kind = "panda"
[controller]
kind = "nsmc_recommended"
input_max = [2.5, 0.5]
mu = 0.04
[reference]
kind = "quintic"
waypoints = [[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
             [0.3, -0.485, 0.3, -2.056, 0.3, 1.871, 1.085]]
move_time = 1.5
dwell = 0.5
[sim]
Ts = 0.001
substeps = 2
[run]
duration = {duration}
"""
PANDA_SHORT = 0.5  # s, the run whose wall time is subtracted


def _panda_run(duration: float, src: str | os.PathLike,
               cache_dir: str | os.PathLike | None, scratch: Path) -> tuple[float, float]:
    """(simulated s, wall s of the simulation alone) from ``nsmc run``'s metrics.json."""
    work = Path(tempfile.mkdtemp(prefix="panda-", dir=scratch))
    try:
        cfg = work / "panda.toml"
        cfg.write_text(PANDA_TOML.format(duration=duration))
        run_cli(["run", str(cfg), "--out", str(work / "out"), "--no-progress"], src,
                cache_dir, scratch)
        doc = json.loads((work / "out" / "metrics.json").read_text())
        (entry,) = doc["controllers"].values()
        if not entry["success"]:
            raise RuntimeError(f"the Panda run failed: {entry.get('message')}")
        return float(entry["simulated_s"]), float(entry["wall_time_s"])
    finally:
        shutil.rmtree(work, ignore_errors=True)


def measure_panda(seconds: float = 5.0, repeats: int = 3, src: str | os.PathLike | None = None,
                  cache_dir: str | os.PathLike | None = None,
                  workdir: str | os.PathLike | None = None) -> dict[str, Any]:
    """Simulated seconds per wall second: 7-DOF Panda (Pinocchio plant, gravity) under
    NSMC at 1 kHz with 2 RK4 substeps (``examples/panda.toml``'s scenario), one core.

    Through ``nsmc run``: its metrics.json gives the wall time of the simulation alone;
    a ``PANDA_SHORT`` s run is subtracted from a ``PANDA_SHORT + seconds`` s run in the
    same conditions, so the first call's cache loading cancels out. ``src``: the tree
    to run (default that of the nsmc imported here); ``cache_dir``: its numba cache
    (default this process's); ``workdir``: where the scratch folder goes (default the
    current folder).
    """
    if src is None:
        src = Path(nsmc_info()["nsmc_file"]).parents[1]
    scratch = Path(tempfile.mkdtemp(prefix=".bench-panda-",
                                    dir=Path(workdir or Path.cwd()).resolve()))
    try:
        try:
            _panda_run(PANDA_SHORT, src, cache_dir, scratch)  # compiles or loads the cache
        except (RuntimeError, KeyError, ValueError, OSError) as exc:
            return {"panda_realtime_factor": None, "skipped": str(exc)[-500:]}
        factors, raw = [], []
        for _ in range(repeats):
            s0, w0 = _panda_run(PANDA_SHORT, src, cache_dir, scratch)
            s1, w1 = _panda_run(PANDA_SHORT + seconds, src, cache_dir, scratch)
            factors.append((s1 - s0) / (w1 - w0))
            raw.append({"short": [s0, w0], "long": [s1, w1]})
        return {"panda_realtime_factor": statistics.median(factors), "factors": factors,
                "raw_simulated_wall_s": raw, "simulated_s": seconds, "Ts_s": 0.001,
                "substeps": 2, "config": "examples/panda.toml's scenario via nsmc run",
                "method": f"(sim_long - sim_short) / (wall_long - wall_short), "
                          f"short = {PANDA_SHORT} s"}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


# --------------------------------------------------------------------------------------
# worker process (revision comparison)
# --------------------------------------------------------------------------------------
def _pinned(cpu: int | None, fn: Callable[..., Any], args: dict[str, Any]) -> Any:
    """``fn(**args)`` with the calling thread on CPU ``cpu`` (None: where it is)."""
    if cpu is None or not hasattr(os, "sched_setaffinity"):
        return fn(**args)
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {cpu})
    try:
        return fn(**args)
    finally:
        os.sched_setaffinity(0, before)


def serve() -> int:
    """Answer JSON requests on stdin (module docstring) until stdin closes."""
    reply = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # stray output from libraries goes to stderr, not into the replies
    sys.stdout = sys.stderr
    state: dict[str, Measurements] = {}

    def bench() -> Measurements:
        if "m" not in state:
            state["m"] = Measurements()
        return state["m"]

    ops: dict[str, Callable[..., Any]] = {
        "hello": lambda: {**nsmc_info(), "pid": os.getpid(),
                          "numba_cache_dir": os.environ.get("NUMBA_CACHE_DIR")},
        "warmup": lambda **kw: bench().warmup(**kw),
        "closed_loop": lambda **kw: bench().closed_loop(**kw),
        "step": lambda **kw: bench().step(**kw),
        "batch": lambda **kw: bench().batch(**kw),
    }
    for line in iter(sys.stdin.readline, ""):
        if not line.strip():
            continue
        try:
            req = json.loads(line)
            res = {"ok": True, "result": _pinned(req.get("cpu"), ops[req["op"]],
                                                 req.get("args", {}))}
        except Exception as exc:  # reported to the caller, which stops the comparison
            res = {"ok": False, "error": f"{type(exc).__name__}: {exc}",
                   "traceback": traceback.format_exc()[-2000:]}
        reply.write(json.dumps(res) + "\n")
    return 0


if __name__ == "__main__":
    if sys.argv[1:] != ["--serve"]:
        print("usage: python benchmarks/bench_measure.py --serve  (a worker of bench.py "
              "--compare-with; run benchmarks/bench.py instead)", file=sys.stderr)
        sys.exit(2)
    sys.exit(serve())
