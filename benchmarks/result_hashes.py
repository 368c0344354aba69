"""Fingerprints of the results the package produces, to check that a refactor is exact.

One SHA-256 (first 20 hex digits) per saved array and one exact ``repr`` per number of
the written metrics, over

* ``reproduce``: ``nsmc reproduce --quick`` (every default controller, the payload
  runs): every array of ``runs/*.npz`` and every number of ``metrics.json``;
* ``examples``: every config in ``examples/``: ``nsmc run`` for a scenario,
  ``nsmc sweep`` (synchronous) for a config with a ``[sweep]`` table: the runs' arrays,
  or every number of each sweep point;
* ``suite``: ``nsmc suite --quick`` on the analytic arms (:data:`SUITE_ARMS`: every
  registered controller preset under every registered fault scenario): the runs' arrays
  and every number of ``suite.json``;
* ``batch``: a compiled :func:`nsmc.sim.simulate_batch` of NSMC forms over payloads,
  with a mid-run change: every output array.

Wall times are left out, metadata strings are not fingerprinted. Only the command line
and public functions are used, so the same script fingerprints another revision: put
that revision's ``src`` first on ``PYTHONPATH`` (and give it its own
``NUMBA_CACHE_DIR``)::

    PYTHONPATH=/old/src NUMBA_CACHE_DIR=/tmp/old_cache \\
        python benchmarks/result_hashes.py --out old.json
    python benchmarks/result_hashes.py --out new.json --keep results/hashes_new
    python benchmarks/result_hashes.py --compare old.json new.json

Without ``--out`` the fingerprints are printed (JSON). ``--parts`` picks some of
``reproduce,examples,suite,batch``; ``--keep DIR`` keeps the written outputs (e.g. to
run another check on ``DIR/reproduce/metrics.json``), ``--reuse DIR`` fingerprints such
kept outputs again without running the commands. ``--compare`` exits 1 if any
fingerprint differs or is missing from the new file; suite runs are matched by their
coordinates (their file names also hold a digest of the kernel's source).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PARTS = ("reproduce", "examples", "suite", "batch")
#: the suite's arms here: the analytic ones (the Pinocchio arms cost ~30x more per
#: simulated second, and the examples already run the rigid-body loop on them)
SUITE_ARMS = ("paper", "slotine_li", "pelican", "lewis")
WALL_KEYS = ("wall_time_s", "wall_s", "realtime_factor", "simulated_s", "n_run_now",
             "created", "elapsed_s")
#: keys of a fingerprint file that describe it rather than a result
META = "__meta__"


def array_digest(a: np.ndarray) -> str:
    """SHA-256 of an array's dtype, shape and bytes (first 20 hex digits)."""
    a = np.ascontiguousarray(a)
    text = str(a.dtype).encode() + str(a.shape).encode()
    return hashlib.sha256(text + a.tobytes()).hexdigest()[:20]


#: False: fingerprint the outputs already in the work folder (``--reuse``)
RUN = {"commands": True}


def _nsmc(*args: str) -> None:
    if not RUN["commands"]:
        return
    subprocess.run([sys.executable, "-m", "nsmc.cli", *args, "--no-progress"], check=True,
                   stdout=subprocess.DEVNULL)


def _runs(folder: Path, prefix: str, out: dict[str, str]) -> None:
    for f in sorted((folder / "runs").glob("*.npz")):
        with np.load(f, allow_pickle=False) as z:
            for k in z.files:
                if k != "__meta__":
                    out[f"{prefix}/{f.stem}/{k}"] = array_digest(z[k])


def _numbers(doc: object, prefix: str, out: dict[str, str]) -> None:
    """Every number of a JSON document under its path (wall times left out)."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            if k not in WALL_KEYS:
                _numbers(v, f"{prefix}.{k}", out)
    elif isinstance(doc, list) and doc and all(
            isinstance(x, int | float | type(None)) and not isinstance(x, bool) for x in doc):
        out[prefix] = repr(list(doc))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            _numbers(v, f"{prefix}[{i}]", out)
    elif isinstance(doc, int | float) and not isinstance(doc, bool):
        out[prefix] = repr(doc)


def reproduce(work: Path, out: dict[str, str]) -> None:
    d = work / "reproduce"
    _nsmc("reproduce", "--quick", "--out", str(d))
    _runs(d, "reproduce", out)
    _numbers(json.loads((d / "metrics.json").read_text())["controllers"],
             "reproduce.metrics", out)


def examples(work: Path, out: dict[str, str]) -> None:
    # a copy, with the files a config's header says to write first (the FR3 model)
    src = work / "examples_src"
    if RUN["commands"]:
        shutil.copytree(ROOT / "examples", src, dirs_exist_ok=True)
        if not (src / "fr3_sim.xml").exists():
            subprocess.run([sys.executable, "-m", "nsmc.cli", "franka-model", "--out",
                            str(src / "fr3_sim.xml")], check=True, stdout=subprocess.DEVNULL)
    else:
        src = ROOT / "examples"
    for cfg in sorted(src.glob("*.toml")):
        d = work / "examples" / cfg.stem
        if "sweep" in tomllib.loads(cfg.read_text()):
            _nsmc("sweep", str(cfg), "--out", str(d), "--scheduler", "synchronous")
            for p in sorted((d / "points").glob("*.json")):
                doc = json.loads(p.read_text())
                # a point by its full config (the file name is a hash of it and the code)
                point = json.dumps(doc["config"], sort_keys=True)
                key = hashlib.sha256(point.encode()).hexdigest()[:8]
                _numbers({k: v for k, v in doc.items() if k != "config"},
                         f"sweep_{cfg.stem}[{key}]", out)
        else:
            _nsmc("run", str(cfg), "--out", str(d))
            _runs(d, f"run_{cfg.stem}", out)


def suite(work: Path, out: dict[str, str]) -> None:
    d = work / "suite"
    _nsmc("suite", "--quick", "--arms", ",".join(SUITE_ARMS), "--scheduler", "synchronous",
          "--out", str(d))
    _runs(d, "suite", out)
    doc = json.loads((d / "suite.json").read_text())
    _numbers(doc, "suite.json", out)


def batch(work: Path, out: dict[str, str]) -> None:
    from nsmc.controllers import NSMC
    from nsmc.plants import TwoLinkArm
    from nsmc.sim import SimOptions, simulate_batch
    from nsmc.trajectories import paper_reference

    arm = TwoLinkArm.paper()
    plants = [arm, arm.with_payload(1.0), arm.with_payload(2.0), arm.with_payload(0.5)]
    ctrls = [NSMC.recommended(), NSMC.recommended(mu=0.1), NSMC.paper(),
             NSMC.paper(nn2_increments="rate", integral="trapezoid", nn1_step="normalised",
                        nn1_leak=0.01, nn1_leak_rule="e", nn1_dead_zone=0.01,
                        nn1_weight_max=5.0, gain_backoff=0.5)]
    b = simulate_batch(plants, ctrls, paper_reference(), 8.0,
                       options=SimOptions(change_time=4.0, change_plant=arm.with_payload(0.5)),
                       initial_errors=[0.1, 0.1], seeds=[0, 1, 2, 3])
    for k in ("q", "dq", "u", "u_cmd", "q_meas", "dq_meas", "sse", "count", "x_final"):
        v = b[k] if isinstance(b, dict) else getattr(b, k)
        out[f"batch/{k}"] = array_digest(np.asarray(v))


STEPS: dict[str, Callable[[Path, dict[str, str]], None]] = {
    "reproduce": reproduce, "examples": examples, "suite": suite, "batch": batch}


def fingerprint(parts: tuple[str, ...], keep: Path | None = None) -> dict[str, str]:
    import nsmc

    out: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = keep if keep is not None else Path(tmp)
        for part in parts:
            t0 = time.perf_counter()
            STEPS[part](work, out)
            print(f"{part}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    out[META] = json.dumps({"nsmc": str(Path(nsmc.__file__).parent), "parts": list(parts)})
    return out


#: a suite run's file name ends in a digest of its config, which includes the source
#: digest of its controller's kernel (an edited kernel is a new run, by design): runs
#: are compared by their coordinates (arm, scenario, controller, seed)
_RUN_DIGEST = re.compile(r"^(suite/[^/]+)\.[0-9a-f]{10}(/.*)$")


def _by_coordinates(fp: dict[str, str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for k, v in fp.items():
        if k != META:
            m = _RUN_DIGEST.match(k)
            out[m.group(1) + m.group(2) if m else k] = v
    return out


def compare(old: dict[str, str], new: dict[str, str]) -> int:
    old, new = _by_coordinates(old), _by_coordinates(new)
    common = sorted(set(old) & set(new))
    differ = [k for k in common if old[k] != new[k]]
    only_old = sorted(set(old) - set(new))
    only_new = sorted(set(new) - set(old))
    print(f"{len(common)} fingerprints in both, {len(differ)} differ; "
          f"{len(only_old)} only in the old, {len(only_new)} only in the new")
    for label, keys in (("differs", differ), ("only old", only_old), ("only new", only_new)):
        for k in keys[:50]:
            print(f"  {label}: {k}")
    return 1 if differ or only_old else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--out", help="write the fingerprints (JSON) here")
    ap.add_argument("--parts", default=",".join(PARTS),
                    help=f"comma-separated, of {','.join(PARTS)} (default: all)")
    ap.add_argument("--keep", metavar="DIR", help="keep the written outputs in DIR")
    ap.add_argument("--reuse", metavar="DIR", help="fingerprint the outputs a run with "
                    "--keep DIR left (the batch is run again)")
    ap.add_argument("--compare", nargs=2, metavar=("OLD", "NEW"))
    a = ap.parse_args()
    if a.compare:
        return compare(*(json.loads(Path(p).read_text()) for p in a.compare))
    parts = tuple(x for x in a.parts.split(",") if x)
    bad = [x for x in parts if x not in STEPS]
    if bad:
        print(f"--parts: {bad} not among {list(PARTS)}", file=sys.stderr)
        return 2
    keep = Path(a.keep) if a.keep else None
    if a.reuse:
        RUN["commands"] = False
        keep = Path(a.reuse)
    fp = fingerprint(parts, keep)
    text = json.dumps(fp, indent=1, sort_keys=True)
    if a.out:
        tmp = Path(a.out).with_suffix(".tmp")
        tmp.write_text(text)
        os.replace(tmp, a.out)
        print(f"{len(fp) - 1} fingerprints -> {a.out}")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
