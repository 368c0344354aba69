"""The exported C step (``nsmc export-c``) against the Python-called numba step.

    python benchmarks/c_step.py [--json FILE] [--cc CC]

For NSMC (faithful and recommended), PD and SMC (model-based: the exported nominal
arm's M(q) and h(q, q') included) on the paper arm, measured in one run:

* ``numba_us``: ``controller.step(...)`` from Python (the compiled kernel, the Python
  call included), best of 7 batches of 20 000 calls, as ``step_times.py``;
* ``c_native_us``: ``nsmc_step`` called from C in a loop (a driver compiled with the
  export, ``cc -std=c99 -O2``), inputs cycled through 1024 precomputed samples, best of
  7 batches of 200 000 calls (``clock_gettime``);
* ``ctypes_us`` / ``ctypes_bound_us``: the C step through ``CompiledController.step``
  (arrays checked each call) and through a step bound to preallocated buffers
  (``CompiledController.bind``), as a Python loop sees them;

and the ratio of each to ``numba_us``, so the table reads the same on another machine.
Writes nothing but the optional JSON (and a temporary build folder it removes).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import timeit
from pathlib import Path

import numpy as np

from nsmc.controllers import build_controller
from nsmc.deploy import load_compiled
from nsmc.deploy.export_c import CFLAGS, find_compiler
from nsmc.plants import TwoLinkArm
from nsmc.trajectories import paper_reference

PRESETS = ("nsmc", "nsmc_recommended", "pd", "smc")
CALLS = 20_000
C_CALLS = 200_000
BATCHES = 7

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include <math.h>
#include "nsmc_controller.h"

#define N_SAMPLES 1024
#define M NSMC_N_JOINTS

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    static double state[NSMC_STATE_SIZE];
    static double in[N_SAMPLES][5][M];
    double tau[M];
    long calls = argc > 1 ? atol(argv[1]) : 200000;
    int batches = argc > 2 ? (int)atol(argv[2]) : 7;
    double best = 1e30, check = 0.0;
    for (int k = 0; k < N_SAMPLES; k++) {
        for (int j = 0; j < M; j++) {
            double t = 0.002 * k, w = 1.0 + j;
            in[k][2][j] = sin(w * t);              /* q_d */
            in[k][3][j] = w * cos(w * t);          /* q_d' */
            in[k][4][j] = -w * w * sin(w * t);     /* q_d'' */
            in[k][0][j] = in[k][2][j] - 0.01 * cos(3.0 * t);  /* q */
            in[k][1][j] = in[k][3][j] + 0.02 * sin(5.0 * t);  /* q' */
        }
    }
    nsmc_reset(state);
    for (int b = 0; b < batches; b++) {
        double t0 = now_s();
        for (long i = 0; i < calls; i++) {
            int k = (int)(i & (N_SAMPLES - 1));
            nsmc_step(state, 0.002 * (double)i, in[k][0], in[k][1], in[k][2], in[k][3],
                      in[k][4], tau);
            check += tau[0];
        }
        double dt = (now_s() - t0) / (double)calls;
        if (dt < best) {
            best = dt;
        }
    }
    printf("%.6f %.17g\n", best * 1e6, check);
    return 0;
}
"""
def c_native_us(work: Path, cc: str) -> float:
    """Microseconds per nsmc_step called from C (best batch)."""
    (work / "driver.c").write_text(DRIVER)
    exe = work / "driver"
    flags = [f for f in CFLAGS if f not in ("-shared", "-fPIC")]
    subprocess.run([cc, *flags, "-D_POSIX_C_SOURCE=199309L", "-o", str(exe),
                    str(work / "driver.c"), str(work / "nsmc_controller.c"), "-lm"],
                   check=True, capture_output=True, text=True)
    out = subprocess.run([str(exe), str(C_CALLS), str(BATCHES)], check=True,
                         capture_output=True, text=True).stdout.split()
    return float(out[0])


def measure(name: str, work: Path, cc: str) -> dict[str, float]:
    arm = TwoLinkArm.paper()
    c = build_controller(name, arm, 0.002, reference=paper_reference()).reset(0)
    compiled = load_compiled(c, work, cc=cc)
    rng = np.random.default_rng(0)
    q, dq, qd, dqd, ddqd = (rng.uniform(-0.1, 0.1, 2) for _ in range(5))
    tau = np.zeros(2)
    bound = compiled.bind(q, dq, qd, dqd, ddqd, tau)

    def best_us(fn: object) -> float:
        for _ in range(100):
            fn()  # type: ignore[operator]
        return min(timeit.repeat(fn, number=CALLS, repeat=BATCHES)) / CALLS * 1e6  # type: ignore[arg-type]

    numba = best_us(lambda: c.step(0.0, q, dq, qd, dqd, ddqd))
    via_ctypes = best_us(lambda: compiled.step(0.0, q, dq, qd, dqd, ddqd, tau))
    via_bound = best_us(lambda: bound(0.0))
    native = c_native_us(work, cc)
    return {"numba_us": numba, "c_native_us": native, "ctypes_us": via_ctypes,
            "ctypes_bound_us": via_bound}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the figures here (JSON)")
    ap.add_argument("--cc", default="cc", help="C compiler (default cc)")
    args = ap.parse_args()
    cc = find_compiler(args.cc)
    rows = {}
    with tempfile.TemporaryDirectory(prefix="nsmc_c_step_") as tmp:
        for name in PRESETS:
            work = Path(tmp) / name
            work.mkdir()
            rows[name] = measure(name, work, cc)
    print(f"{'preset':<18s} {'numba (us)':>10s} {'C (us)':>8s} {'C/numba':>8s} "
          f"{'ctypes (us)':>11s} {'bound (us)':>10s}")
    for name, r in rows.items():
        print(f"{name:<18s} {r['numba_us']:10.3f} {r['c_native_us']:8.3f} "
              f"{r['c_native_us'] / r['numba_us']:8.3f} {r['ctypes_us']:11.3f} "
              f"{r['ctypes_bound_us']:10.3f}")
    if args.json:
        doc = {"step_us": rows,
               "ratio_to_numba": {n: {k: v / r["numba_us"] for k, v in r.items()}
                                  for n, r in rows.items()},
               "cflags": list(CFLAGS), "cc": cc}
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_json = tempfile.mkstemp(dir=out.parent, suffix=".json")
        with os.fdopen(fd, "w") as f:
            json.dump(doc, f, indent=1)
        os.replace(tmp_json, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
