"""The Python-called step of every registered controller preset on the paper arm.

    python benchmarks/step_times.py [--json FILE]

For each preset (``nsmc.controllers.presets()``), built for the paper arm by its own
sizing rule: microseconds per ``controller.step(t, q, q', q_d, q_d', q_d'')`` with
preallocated inputs (best of 7 batches of 20 000 calls after a warm-up, the Python call
included), and its ratio to PD's measured in the same run, so the table reads the same
on a faster or slower machine. Model-based presets include their nominal model's
M(q) and h(q, q') (the compiled two-link arm, written in place).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import timeit
from pathlib import Path

import numpy as np

from nsmc.controllers import build_controller, presets
from nsmc.plants import TwoLinkArm
from nsmc.trajectories import paper_reference

CALLS = 20_000
BATCHES = 7


def step_us(name: str) -> float:
    arm = TwoLinkArm.paper()
    c = build_controller(name, arm, 0.002, reference=paper_reference()).reset(0)
    rng = np.random.default_rng(0)
    q, dq, qd, dqd, ddqd = (rng.uniform(-0.1, 0.1, 2) for _ in range(5))
    for _ in range(100):
        c.step(0.0, q, dq, qd, dqd, ddqd)
    best = min(timeit.repeat(lambda: c.step(0.0, q, dq, qd, dqd, ddqd), number=CALLS,
                             repeat=BATCHES))
    return best / CALLS * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the figures here (JSON)")
    args = ap.parse_args()
    times = {name: step_us(name) for name in presets()}
    ref = times["pd"]
    print(f"{'preset':<24s} {'step (us)':>10s} {'/ pd':>7s}")
    for name, us in times.items():
        print(f"{name:<24s} {us:10.3f} {us / ref:7.2f}")
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=out.parent, suffix=".json")
        with os.fdopen(fd, "w") as f:
            json.dump({"step_us": times, "ratio_to_pd": {k: v / ref for k, v in
                                                         times.items()}}, f, indent=1)
        os.replace(tmp, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
