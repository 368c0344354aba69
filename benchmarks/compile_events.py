"""Which numba kernels compile, and for how long (numba's ``numba:compile`` events).

    NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/compile_events.py reproduce OUT
    NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/compile_events.py kinds pd smc nsmc

``reproduce OUT`` runs ``nsmc reproduce --quick --out OUT --no-progress`` and prints the
total wall time, the time spent in top-level compilations and the 25 kernels that took
longest (summed over their specialisations). ``kinds K...`` runs a 10 ms paper-arm run
per preset K and prints the tree of compilations (each kernel with the callees it
compiled, and its own share). Run it with an empty cache to see a cold start.
"""

from __future__ import annotations

import collections
import sys
import time
from typing import Any

import numba.core.event as ev

_top: list[tuple[str, str, float, list[Any]]] = []


class _Listener(ev.Listener):
    def __init__(self) -> None:
        self.stack: list[tuple[str, str, float, list[Any]]] = []

    def on_start(self, event: Any) -> None:
        fn = event.data["dispatcher"].py_func
        self.stack.append((fn.__module__, fn.__qualname__, time.perf_counter(), []))

    def on_end(self, event: Any) -> None:
        mod, name, t0, kids = self.stack.pop()
        rec = (mod, name, time.perf_counter() - t0, kids)
        (self.stack[-1][3] if self.stack else _top).append(rec)


def _show(rec: tuple[str, str, float, list[Any]], depth: int = 0) -> None:
    mod, name, dt, kids = rec
    own = dt - sum(k[2] for k in kids)
    print("  " * depth + f"{dt:7.2f} s  {mod}.{name}  (own {own:.2f} s)")
    for k in kids:
        _show(k, depth + 1)


def main(argv: list[str]) -> int:
    if len(argv) < 2 or argv[0] not in ("reproduce", "kinds"):
        print(__doc__, file=sys.stderr)
        return 2
    ev.register("numba:compile", _Listener())
    t0 = time.perf_counter()
    if argv[0] == "reproduce":
        from nsmc.cli import main as cli

        try:
            cli(["reproduce", "--quick", "--out", argv[1], "--no-progress"])
        except SystemExit:
            pass
        total = time.perf_counter() - t0
        print(f"total wall {total:.1f} s, top-level compilation "
              f"{sum(r[2] for r in _top):.1f} s")
        agg: dict[str, float] = collections.defaultdict(float)
        count: collections.Counter[str] = collections.Counter()
        for mod, name, dt, _ in _top:
            agg[f"{mod}.{name}"] += dt
            count[f"{mod}.{name}"] += 1
        for key, dt in sorted(agg.items(), key=lambda kv: -kv[1])[:25]:
            print(f"{dt:7.2f} s  x{count[key]}  {key}")
        return 0
    from nsmc.controllers import build_controller
    from nsmc.plants import TwoLinkArm
    from nsmc.sim import simulate
    from nsmc.trajectories import paper_reference

    arm, ref = TwoLinkArm.paper(), paper_reference()
    for kind in argv[1:]:
        c = build_controller(kind, arm, 0.002, reference=ref)
        t = time.perf_counter()
        simulate(arm, c, ref, 0.01)
        print(f"{kind}: first run {time.perf_counter() - t:.2f} s")
    for rec in _top:
        _show(rec)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
