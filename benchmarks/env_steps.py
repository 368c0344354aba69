"""Steps per second of ``nsmc/Tracking-v0`` against ``simulate``'s samples per second.

    python benchmarks/env_steps.py [--arms paper,panda] [--seconds S] [--repeats N]
                                   [--json FILE]

For each arm, the suite's nominal run of NSMC's recommended form (seed 0) for S seconds
of simulated time (default 4 s), timed in one process (the loops only: building
the run and the env's reset are outside the timed part):

* ``simulate``: ``suite_run(...).simulate()``'s loop, samples per wall second (the
  compiled engine on the paper arm and on the Panda's rigid-body tree);
* ``env residual``: an episode of the env under the ``residual`` action with zero
  action (the same run, stepped from Python one sample at a time), env steps per wall
  second;
* ``env torque``: the ``torque`` action with zero torque (no controller step), steps
  per wall second.

Best of N repeats (default 3) after one warm-up run that compiles; the ratio of each
env rate to simulate's is the number to read (it carries over between machines).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from nsmc.envs import TrackingEnv
from nsmc.sim import simulate
from nsmc.studies.suite.run import suite_run


def _best(fn, repeats: int) -> float:
    """Smallest of ``repeats`` timings returned by ``fn`` (after one warm-up call)."""
    fn()  # warm-up: compiles
    return min(fn() for _ in range(repeats))


def measure(arm: str, seconds: float, repeats: int) -> dict[str, float | str]:
    """Wall time of the loops only: building the run (sizing the controller) and the
    env's reset are outside the timed part."""
    def sim() -> float:
        sc = suite_run(arm, "nominal", "nsmc_recommended", 0)
        t0 = time.perf_counter()
        simulate(sc.plant, sc.controller, sc.reference, seconds, options=sc.options,
                 initial_error=sc.initial_error, seed=0)
        return time.perf_counter() - t0

    def episode(action: str) -> float:
        env = TrackingEnv(arm=arm, action=action, episode_seconds=seconds)
        env.reset(seed=0)
        zero = np.zeros(env.action_space.shape, np.float32)
        t0 = time.perf_counter()
        while True:
            _, _, term, trunc, _ = env.step(zero)
            if term or trunc:
                return time.perf_counter() - t0

    sc = suite_run(arm, "nominal", "nsmc_recommended", 0)
    n = int(round(seconds / float(sc.options.Ts)))
    t_sim = _best(sim, repeats)
    t_res = _best(lambda: episode("residual"), repeats)
    t_tor = _best(lambda: episode("torque"), repeats)
    return {"arm": arm, "samples": n, "Ts": float(sc.options.Ts),
            "simulate_samples_per_s": n / t_sim, "env_residual_steps_per_s": n / t_res,
            "env_torque_steps_per_s": n / t_tor,
            "residual_over_simulate": t_sim / t_res, "torque_over_simulate": t_sim / t_tor}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arms", default="paper,panda")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    rows = [measure(a, args.seconds, args.repeats) for a in args.arms.split(",") if a]
    print(f"{'arm':8} {'samples':>8} {'simulate /s':>12} {'env residual /s':>16} "
          f"{'ratio':>8} {'env torque /s':>14} {'ratio':>8}")
    for r in rows:
        print(f"{r['arm']:8} {r['samples']:>8} {r['simulate_samples_per_s']:>12.0f} "
              f"{r['env_residual_steps_per_s']:>16.0f} {r['residual_over_simulate']:>8.4f} "
              f"{r['env_torque_steps_per_s']:>14.0f} {r['torque_over_simulate']:>8.4f}")
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump({"rows": rows, "seconds": args.seconds, "repeats": args.repeats}, f,
                      indent=2)
        os.replace(tmp, path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
