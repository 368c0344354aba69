"""benchmarks/result_hashes.py, the check that a refactor is exact, and
benchmarks/function_lengths.py:

- an array's fingerprint changes with one bit, its dtype or its shape;
- every number of a metrics document is fingerprinted under its path, wall times not;
- two fingerprint files compare equal only when every common entry agrees and none is
  missing from the new one; suite runs are matched by coordinates, not by the digest in
  their file names;
- the function lengths are counted from the def line to the last line.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"nsmc_bench_{name}",
                                                  ROOT / "benchmarks" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


rh = _load("result_hashes")


def test_an_array_fingerprint_sees_one_bit_its_dtype_and_its_shape():
    a = np.linspace(0.0, 1.0, 12)
    b = a.copy()
    b.view(np.uint64)[5] ^= 1  # the last bit of one entry
    d = rh.array_digest
    assert d(a) == d(a.copy()) and d(a) != d(b)
    assert d(a) != d(a.astype(np.float32)) and d(a) != d(a.reshape(3, 4))


def test_every_number_is_fingerprinted_under_its_path_and_wall_times_are_not():
    out: dict[str, str] = {}
    rh._numbers({"pd": {"rms_error": [0.1, 0.2], "wall_time_s": 3.0, "ok": True,
                        "rows": [{"x": 1}, {"x": 2.5}]}}, "m", out)
    assert out == {"m.pd.rms_error": "[0.1, 0.2]", "m.pd.rows[0].x": "1",
                   "m.pd.rows[1].x": "2.5"}


def test_compare_needs_every_entry_equal_and_matches_suite_runs_by_coordinates(capsys):
    old = {"batch/u": "a", "suite/paper.nominal.nsmc.s0.0123456789/u": "b", rh.META: "{}"}
    same = {"batch/u": "a", "suite/paper.nominal.nsmc.s0.abcdefabcd/u": "b"}
    assert rh.compare(old, same) == 0
    assert rh.compare(old, {**same, "batch/u": "c"}) == 1
    assert rh.compare(old, {"batch/u": "a"}) == 1  # a run missing from the new file
    assert "1 differ" in capsys.readouterr().out


def test_function_lengths(tmp_path):
    fl = _load("function_lengths")
    (tmp_path / "m.py").write_text("def f():\n    return 1\n\n\nclass C:\n"
                                   "    def g(self):\n        x = 1\n        return x\n")
    assert fl.lengths(tmp_path) == [(3, "m.py:C.g"), (2, "m.py:f")]
