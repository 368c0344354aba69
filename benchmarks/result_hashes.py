"""Fingerprints of every result the package produces, to check a refactor is exact.

Runs the full reproduction (every controller, with the payload runs), the example
configs, the example sweep and a compiled batch, and writes one SHA-256 per saved
array (``runs/*.npz``), per metric list (``metrics.json``) and per sweep point, to a
JSON file. Two such files, from two revisions, are compared with ``--compare``::

    python benchmarks/result_hashes.py --out /tmp/new.json
    python benchmarks/result_hashes.py --compare /tmp/old.json /tmp/new.json

Only the nsmc command line and :func:`nsmc.sim.simulate_batch` are used, so the same
script fingerprints an older revision (run it with that revision's ``src`` first on
``PYTHONPATH``). Wall times are excluded; metadata strings are not fingerprinted.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ("dd_arm", "ur5", "panda")
WALL_KEYS = ("wall_time_s", "wall_s", "realtime_factor", "simulated_s")


def _sha(a: np.ndarray) -> str:
    a = np.ascontiguousarray(a)
    return hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()
                          ).hexdigest()[:20]


def _nsmc(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "nsmc.cli", *args], check=True,
                   stdout=subprocess.DEVNULL)


def _runs(folder: Path, prefix: str, out: dict[str, str]) -> None:
    for f in sorted((folder / "runs").glob("*.npz")):
        with np.load(f, allow_pickle=False) as z:
            for k in z.files:
                if k != "__meta__":
                    out[f"{prefix}/{f.stem}/{k}"] = _sha(z[k])


def _numbers(doc: object, prefix: str, out: dict[str, str]) -> None:
    """Every number of a JSON document under its path (wall times left out)."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            if k not in WALL_KEYS:
                _numbers(v, f"{prefix}.{k}", out)
    elif isinstance(doc, list) and doc and all(isinstance(x, int | float | type(None))
                                               for x in doc):
        out[prefix] = repr([x for x in doc])
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            _numbers(v, f"{prefix}[{i}]", out)
    elif isinstance(doc, int | float) and not isinstance(doc, bool):
        out[prefix] = repr(doc)


def _batch(out: dict[str, str]) -> None:
    from nsmc.controllers import NSMC
    from nsmc.plants import TwoLinkArm
    from nsmc.sim import SimOptions, simulate_batch
    from nsmc.trajectories import paper_reference

    arm = TwoLinkArm.paper()
    plants = [arm, arm.with_payload(1.0), arm.with_payload(2.0)]
    ctrls = [NSMC.recommended(), NSMC.recommended(mu=0.1), NSMC.paper()]
    b = simulate_batch(plants, ctrls, paper_reference(), 8.0,
                       options=SimOptions(change_time=4.0, change_plant=arm.with_payload(0.5)),
                       initial_errors=[0.1, 0.1], seeds=[0, 1, 2])
    for k in ("q", "dq", "u", "u_cmd", "q_meas", "dq_meas", "sse", "count", "x_final"):
        v = b[k] if isinstance(b, dict) else getattr(b, k)
        out[f"batch/{k}"] = _sha(np.asarray(v))


def fingerprint() -> dict[str, str]:
    out: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        _nsmc("reproduce", "--out", str(d / "paper"), "--no-progress")
        _runs(d / "paper", "reproduce", out)
        _numbers(json.loads((d / "paper" / "metrics.json").read_text())["controllers"],
                 "reproduce.metrics", out)
        for name in EXAMPLES:
            _nsmc("run", str(ROOT / "examples" / f"{name}.toml"), "--out", str(d / name),
                  "--no-progress")
            _runs(d / name, f"run_{name}", out)
        _nsmc("sweep", str(ROOT / "examples" / "sweep_payload.toml"), "--out",
              str(d / "sweep"), "--scheduler", "synchronous", "--no-progress")
        for p in sorted((d / "sweep" / "points").glob("*.json")):
            doc = json.loads(p.read_text())
            key = json.dumps(doc["config"].get("sweep"), sort_keys=True) + json.dumps(
                {k: doc["config"][k] for k in ("controller", "change", "run")}, sort_keys=True)
            _numbers({k: v for k, v in doc.items() if k != "config"},
                     f"sweep[{hashlib.sha256(key.encode()).hexdigest()[:8]}]", out)
    _batch(out)
    return out


def compare(old: dict[str, str], new: dict[str, str]) -> int:
    common = sorted(set(old) & set(new))
    differ = [k for k in common if old[k] != new[k]]
    only_old = sorted(set(old) - set(new))
    only_new = sorted(set(new) - set(old))
    print(f"{len(common)} fingerprints in both, {len(differ)} differ; "
          f"{len(only_old)} only in the old, {len(only_new)} only in the new")
    for k in differ[:50]:
        print(f"  differs: {k}")
    for k in only_old[:50]:
        print(f"  only old: {k}")
    for k in only_new[:50]:
        print(f"  only new: {k}")
    return 1 if differ or only_old else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write the fingerprints (JSON) here")
    ap.add_argument("--compare", nargs=2, metavar=("OLD", "NEW"))
    a = ap.parse_args()
    if a.compare:
        return compare(*(json.loads(Path(p).read_text()) for p in a.compare))
    fp = fingerprint()
    text = json.dumps(fp, indent=1, sort_keys=True)
    if a.out:
        Path(a.out).write_text(text)
        print(f"{len(fp)} fingerprints -> {a.out}")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
