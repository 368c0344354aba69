"""benchmarks/c_loop.py: the plain C loop of the two-link arm under the exported NSMC
step runs the same closed loop as ``simulate(..., engine="compiled")``: every recorded
value of every sample within 1e-12 (relative to max(1, |value|)), the same number of
samples, both successful. Whether it is bit-identical is printed (``-s``); on gcc and
glibc it is (docs/performance.md). No wall-clock figure is asserted.

Skipped only when no C compiler exists.
"""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CC = shutil.which("cc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc) on PATH")


@pytest.fixture(scope="module")
def c_loop():
    spec = importlib.util.spec_from_file_location("nsmc_bench_c_loop",
                                                  ROOT / "benchmarks" / "c_loop.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@needs_cc
def test_the_c_loop_runs_the_compiled_loops_trajectory(c_loop, tmp_path):
    agreement = c_loop.check(tmp_path, "cc", duration=2.0)
    print("C loop bit-identical:", agreement["bit_identical"],
          "max rel diff:", agreement["max_rel"])
    assert agreement["samples_c"] == agreement["samples_numba"] == 1000
    assert agreement["status_c"] == 0 and agreement["success_numba"]
    assert set(agreement["records"]) == {"q", "dq", "u", "u_cmd", "q_meas", "dq_meas",
                                         "diag"}
    for name, row in agreement["records"].items():
        assert row["max_rel"] <= c_loop.TOLERANCE, (name, row)


@needs_cc
def test_the_comparison_sees_a_difference_in_the_last_bits(c_loop, tmp_path):
    """The check is not vacuous: a C loop whose arm adds 1e-13 N m to one residual
    torque is reported as differing."""
    sc = c_loop.Scenario(duration=0.5)
    source = c_loop.C_LOOP
    assert source.count("    r1 -= fv + fcoul;\n") == 1
    c_loop.C_LOOP = source.replace("    r1 -= fv + fcoul;\n",
                                   "    r1 -= fv + fcoul;\n    r1 += 1e-13;\n")
    try:
        exe = c_loop.build(sc, tmp_path, CC)
    finally:
        c_loop.C_LOOP = source
    _, out = c_loop.run_c(exe, tmp_path, 1)
    agreement = c_loop.compare(c_loop.read_c_output(out, sc.N), sc.simulate())
    assert not agreement["bit_identical"]
    assert not agreement["records"]["q"]["bit_identical"]
    assert agreement["max_rel"] > 0.0


def test_bad_options_are_one_line_and_exit_2(c_loop, capsys):
    for argv, field in ((["--repeats", "0"], "--repeats"), (["--calls", "0"], "--calls"),
                        (["--duration", "0"], "--duration")):
        with pytest.raises(SystemExit) as exc:
            c_loop.main(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert field in err[-1], err
