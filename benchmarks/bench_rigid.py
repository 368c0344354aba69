"""URDF arms on the compiled rigid-body loop: the Panda at 1 kHz and a batch of Panda runs.

    python benchmarks/bench_rigid.py [--json FILE] [--seconds S] [--repeats N]

Scenario: ``examples/panda.toml`` (7-joint Franka Panda from example-robot-data through
Pinocchio, gravity; ``nsmc_recommended`` with input_max = [2.5, 0.5], mu = 0.04; the
quintic moves; Ts = 1 ms, 2 RK4 substeps), initial error 0.02 rad per joint. Measured in
one run, repeats alternating between the figures (medians reported):

* real-time factor (simulated s per wall s, one core) of ``simulate()`` on the
  compiled engine and on the Python engine;
* the physics-only limits of both engines with zero torque: the compiled engine's own
  RK4 step (``rb_rk4_step``, 2 per sample, in a compiled loop) and the Python engine's
  (``PinocchioPlant.advance``, ``pinocchio.aba``, in a Python loop);
* a batch of 32 Panda runs (seeds 0..31) through ``simulate_batch(record=False)`` on
  all cores (numba ``prange``), runs per second, against the same 32 runs one after
  another through ``simulate()`` on the compiled engine.

With ``--cold``, first the compile cost: in a fresh process with an empty numba cache,
the first 10 ms UR5 run of each of ``pd``, ``nsmc_recommended``, ``computed_torque``
and ``smc`` on the compiled engine (the first includes the rigid-body kernels, each
later one its own specialisation of the loop and its step), then the same in a second
process on that cache.

Ratios are between figures of this run only.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from nsmc.compiled import kernel
from nsmc.controllers import build_controller
from nsmc.plants import robots
from nsmc.plants.rigid_body import rb_rk4_step, rb_workspace
from nsmc.sim import SimOptions, simulate, simulate_batch
from nsmc.trajectories import QuinticPointToPoint

WAYPOINTS = [[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
             [0.3, -0.485, 0.3, -2.056, 0.3, 1.871, 1.085]]
TS = 0.001
SUBSTEPS = 2


@kernel
def _physics_only(topo, body, glob, x, samples, substeps, h):
    """The compiled engine's plant alone: samples x substeps RK4 steps, zero torque."""
    n = topo.shape[0]
    ws = rb_workspace(n)
    rk = np.zeros((11, n))
    tau = np.zeros(n)
    for _ in range(samples):
        for _ in range(substeps):
            rb_rk4_step(topo, body, glob, x, tau, h, rk, ws)


def _scenario() -> tuple[Any, Any, SimOptions]:
    plant = robots.panda_plant()
    ref = QuinticPointToPoint(waypoints=WAYPOINTS, move_time=1.5, dwell=0.5)
    return plant, ref, SimOptions(Ts=TS, substeps=SUBSTEPS)


def _controller(plant: Any, ref: Any) -> Any:
    return build_controller("nsmc_recommended", plant, TS, reference=ref,
                            input_max=[2.5, 0.5], mu=0.04)


def _rtf_simulate(engine: str, seconds: float) -> float:
    plant, ref, opts = _scenario()
    c = _controller(plant, ref)
    t0 = time.perf_counter()
    r = simulate(plant, c, ref, seconds, options=opts, initial_error=0.02, engine=engine)
    wall = time.perf_counter() - t0
    assert r.success and r.params["engine"] == engine, r.message
    return seconds / wall


def _rtf_physics_compiled(seconds: float) -> float:
    plant, ref, opts = _scenario()
    model = plant.rigid_body_model()
    x = np.concatenate([np.array(WAYPOINTS[0]), np.zeros(7)])
    samples = int(round(seconds / TS))
    t0 = time.perf_counter()
    _physics_only(model.topo, model.body, model.glob, x, samples, SUBSTEPS, TS / SUBSTEPS)
    return seconds / (time.perf_counter() - t0)


def _rtf_physics_python(seconds: float) -> float:
    plant, ref, opts = _scenario()
    q, dq, tau = np.array(WAYPOINTS[0]), np.zeros(7), np.zeros(7)
    h = TS / SUBSTEPS
    t0 = time.perf_counter()
    for _ in range(int(round(seconds / TS))):
        for _ in range(SUBSTEPS):
            q, dq = plant.advance(q, dq, tau, h)
    return seconds / (time.perf_counter() - t0)


def _batch_runs_per_s(runs: int, seconds: float) -> float:
    plant, ref, opts = _scenario()
    c = _controller(plant, ref)
    t0 = time.perf_counter()
    b = simulate_batch(plant, c, ref, seconds, options=opts, initial_errors=0.02,
                       seeds=list(range(runs)), record=False)
    wall = time.perf_counter() - t0
    assert bool(np.all(b.success))
    return runs / wall


def _serial_runs_per_s(runs: int, seconds: float) -> float:
    plant, ref, opts = _scenario()
    c = _controller(plant, ref)
    t0 = time.perf_counter()
    for seed in range(runs):
        r = simulate(plant, c, ref, seconds, options=opts, initial_error=0.02, seed=seed)
        assert r.success
    return runs / (time.perf_counter() - t0)


COLD_KINDS = ("pd", "nsmc_recommended", "computed_torque", "smc")
_COLD_SCRIPT = """
import json, time
from nsmc.controllers import build_controller
from nsmc.plants import robots
from nsmc.sim import simulate
from nsmc.trajectories import Sinusoid
plant = robots.ur5_plant()
ref = Sinusoid(amplitude=(0.2,) * 6, frequency=(0.5,) * 6,
               offset=(0.0, -1.2, 1.0, 0.0, 0.5, 0.0))
out = {}
for kind in KINDS:
    c = build_controller(kind, plant, 0.002, reference=ref)
    t = time.perf_counter()
    r = simulate(plant, c, ref, 0.01, engine="compiled")
    out[kind] = time.perf_counter() - t
    assert r.success
print(json.dumps(out))
"""


def cold_compile() -> dict[str, dict[str, float]]:
    """First-run seconds per controller kind with an empty numba cache, then warm."""
    folder = tempfile.mkdtemp(prefix="nsmc-cold-rigid-")
    env = {**os.environ, "NUMBA_CACHE_DIR": folder}
    script = _COLD_SCRIPT.replace("KINDS", repr(COLD_KINDS))
    try:
        runs = {}
        for label in ("empty_cache", "warm_cache"):
            done = subprocess.run([sys.executable, "-c", script], env=env, check=True,
                                  capture_output=True, text=True)
            runs[label] = json.loads(done.stdout.strip().splitlines()[-1])
        return runs
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write every figure and repeat here")
    ap.add_argument("--seconds", type=float, default=5.0,
                    help="simulated seconds per compiled run (default 5)")
    ap.add_argument("--python-seconds", type=float, default=1.0,
                    help="simulated seconds per Python-engine run (default 1)")
    ap.add_argument("--batch-seconds", type=float, default=2.0,
                    help="simulated seconds per batch run (default 2)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cold", action="store_true",
                    help="also measure the first-run compile cost (empty numba cache)")
    args = ap.parse_args(argv)
    cold = cold_compile() if args.cold else None
    if cold is not None:
        for label, times in cold.items():
            print(f"first 10 ms UR5 run, {label}: " +
                  ", ".join(f"{k} {v:.2f} s" for k, v in times.items()))
    # warm up: compile or load every kernel
    _rtf_simulate("compiled", 0.05)
    _rtf_simulate("python", 0.05)
    _rtf_physics_compiled(0.05)
    _batch_runs_per_s(2, 0.05)
    figures: dict[str, list[float]] = {k: [] for k in (
        "compiled_rtf", "python_rtf", "physics_compiled_rtf", "physics_python_rtf",
        "batch32_runs_per_s", "serial32_runs_per_s")}
    for _ in range(args.repeats):
        figures["compiled_rtf"].append(_rtf_simulate("compiled", args.seconds))
        figures["physics_compiled_rtf"].append(_rtf_physics_compiled(args.seconds))
        figures["python_rtf"].append(_rtf_simulate("python", args.python_seconds))
        figures["physics_python_rtf"].append(_rtf_physics_python(args.python_seconds))
    for _ in range(max(1, args.repeats // 2)):
        figures["batch32_runs_per_s"].append(_batch_runs_per_s(32, args.batch_seconds))
        figures["serial32_runs_per_s"].append(_serial_runs_per_s(32, args.batch_seconds))
    med = {k: statistics.median(v) for k, v in figures.items()}
    ratios = {
        "compiled_over_python_engine": med["compiled_rtf"] / med["python_rtf"],
        "physics_limit_over_compiled": med["physics_compiled_rtf"] / med["compiled_rtf"],
        "python_physics_limit_over_compiled":
            med["physics_python_rtf"] / med["compiled_rtf"],
        "batch_over_serial": med["batch32_runs_per_s"] / med["serial32_runs_per_s"],
    }
    print(f"{'figure':<34s} {'median':>10s}   repeats")
    for k, v in med.items():
        print(f"{k:<34s} {v:10.2f}   " + " ".join(f"{x:.2f}" for x in figures[k]))
    for k, v in ratios.items():
        print(f"{k:<34s} {v:10.2f}")
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps({"median": med, "ratios": ratios, "repeats": figures,
                                   "cold_compile_s": cold,
                                   "args": vars(args), "cpus": os.cpu_count(),
                                   "python": sys.version.split()[0]}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
