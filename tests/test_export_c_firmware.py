"""The C export's options for a firmware loop (nsmc.deploy.c_options, ``nsmc export-c
--prefix --real --clamp --nan-guard --example``).

Contract checked here:

- the default export states in its header that tau is not clamped, that a NaN input
  propagates and that t is not used, and has no guard or clamp code;
- the clamp: tau is the Python step's torque clipped to the exported limits, bit for bit,
  while the learned state is the unclamped law's;
- the NaN guard: a NaN or inf in any input gives zero torque, status BAD_INPUT and a
  state equal to the one before, byte for byte; the run then goes on equal to the Python
  step; a law whose output is not finite gives zero torque and BAD_OUTPUT;
- the prefix: two controllers exported with different prefixes compile and link into
  one program, and each gives its own Python step's torques;
- the float build: compiles with ``-Wdouble-promotion -Werror`` (no double operation),
  and over the paper task fed the double build's measured states differs from it by at
  most FLOAT_BOUND of tau_max (measured 1.2e-6 over 2 s; the 20 s run is opt-in);
- the example main.c compiles and runs its fixed-rate loop: every cycle, paced by the
  absolute deadlines, the record finite, the tracking error brought down;
- bad options are ConfigErrors naming them; from the command, exit 2 with one line.

Skipped (the compiling ones) only when no C compiler exists.
"""

from __future__ import annotations

import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from nsmc.cli import main as nsmc_main
from nsmc.controllers import NSMC, PD, build_controller
from nsmc.deploy import export_c, load_compiled
from nsmc.deploy.c_options import STEP_BAD_INPUT, STEP_BAD_OUTPUT, STEP_OK
from nsmc.deploy.export_c import CFLAGS, render
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm
from nsmc.trajectories import paper_reference

CC = shutil.which("cc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc) on PATH")
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
OBJ_FLAGS = [f for f in CFLAGS if f not in ("-shared", "-fPIC")]
#: max |tau_float - tau_double| / tau_max over the paper task (NSMC recommended, measured
#: 1.2e-6 in 2 s and 3.0e-6 in 20 s; see docs/deployment.md), with a margin
FLOAT_BOUND = 2e-5


def _cc(*args: str) -> None:
    assert CC is not None
    run = subprocess.run([CC, *args], capture_output=True, text=True, check=False)
    assert run.returncode == 0, run.stderr


# --------------------------------------------------------------------------------------
# what the header says
# --------------------------------------------------------------------------------------
def test_default_header_states_the_edges():
    h, src, info = render(NSMC.recommended())
    assert "tau is NOT clamped" in h and "propagates into tau" in h
    assert "t is not used" in h and "every Ts = 0.002 s" in h
    assert "void nsmc_step(double *state" in h and "typedef double nsmc_real;" in h
    assert "isfinite" not in src and "TAU_MAX" not in src
    assert info["prefix"] == "nsmc" and info["real"] == "double" and not info["guard"]


def test_options_header_states_them():
    h, src, _ = render(PD(), prefix="arm_a", real="float", tau_max=[5.0, 3.0],
                       nan_guard=True)
    assert "tau is clamped" in h and "tau_max = (5.0, 3.0) N m" in h
    assert "ARM_A_STEP_BAD_INPUT" in h and "state is not touched" in h
    assert "int arm_a_step(float *state, float t," in h
    assert "#define ARM_A_N_JOINTS 2" in h and "#ifndef ARM_A_CONTROLLER_H" in h
    assert "single precision" in h
    assert "double" not in src.replace("doubles", "")


# --------------------------------------------------------------------------------------
# clamp and guard, against the Python step
# --------------------------------------------------------------------------------------
@needs_cc
def test_clamp_is_the_clipped_law(tmp_path):
    c = NSMC.recommended().reset(0)
    limit = np.array([3.0, 1.5])
    compiled = load_compiled(c, tmp_path, tau_max=limit)
    rng = np.random.default_rng(3)
    tau_c = np.zeros(2)
    clipped = 0
    for k in range(300):
        q, dq, qd, dqd, ddqd = (rng.uniform(-1.0, 1.0, 2) for _ in range(5))
        tau = c.step(k * 0.002, q, dq, qd, dqd, ddqd)
        compiled.step(k * 0.002, q, dq, qd, dqd, ddqd, tau_c)
        assert np.array_equal(tau_c, np.clip(tau, -limit, limit))
        clipped += int(np.any(np.abs(tau) > limit))
    assert clipped > 30  # the clamp was exercised
    assert np.array_equal(compiled.state[:c.state_.size], c.state_)  # the law's own state


@needs_cc
@pytest.mark.parametrize("where", ["t", "q", "dq", "qd", "dqd", "ddqd"])
def test_nan_guard_keeps_the_state(where, tmp_path):
    c = NSMC.recommended().reset(0)
    compiled = load_compiled(c, tmp_path, nan_guard=True, tau_max=[500.0, 200.0])
    rng = np.random.default_rng(4)
    tau_c = np.zeros(2)
    names = ["q", "dq", "qd", "dqd", "ddqd"]
    for k in range(60):
        t = k * 0.002
        x = {n: rng.uniform(-0.5, 0.5, 2) for n in names}
        if k in (20, 40):  # a bad sample: the C step only
            before = compiled.state.copy()
            bad = np.nan if k == 20 else np.inf
            tb = bad if where == "t" else t
            xb = {n: (v.copy() if n != where else np.array([0.1, bad])) for n, v in x.items()}
            tau_c[:] = 7.0
            compiled.step(tb, *(xb[n] for n in names), tau_c)
            assert compiled.status == STEP_BAD_INPUT
            assert np.array_equal(tau_c, np.zeros(2))
            assert compiled.state.tobytes() == before.tobytes()
            continue
        tau = c.step(t, *(x[n] for n in names))
        compiled.step(t, *(x[n] for n in names), tau_c)
        assert compiled.status == STEP_OK
        assert np.array_equal(tau_c, tau)
    assert np.array_equal(compiled.state[:c.state_.size], c.state_)


@needs_cc
def test_nan_guard_on_a_diverged_state(tmp_path):
    compiled = load_compiled(NSMC.recommended(), tmp_path, nan_guard=True)
    compiled.learned()["K"][...] = np.nan  # a learned state gone bad
    tau = np.full(2, 7.0)
    z = np.full(2, 0.1)
    compiled.step(0.0, z, z, np.zeros(2), np.zeros(2), np.zeros(2), tau)
    assert compiled.status == STEP_BAD_OUTPUT and np.array_equal(tau, np.zeros(2))
    compiled.reset()
    compiled.step(0.0, z, z, np.zeros(2), np.zeros(2), np.zeros(2), tau)
    assert compiled.status == STEP_OK and np.all(np.isfinite(tau)) and np.any(tau != 0)


# --------------------------------------------------------------------------------------
# two controllers in one program
# --------------------------------------------------------------------------------------
TWO_MAIN = r"""
#include <stdio.h>
#include "left_controller.h"
#include "right_controller.h"

int main(void)
{
    static double sl[LEFT_STATE_SIZE], sr[RIGHT_STATE_SIZE];
    double t, x[5][2], tl[2], tr[2];
    left_reset(sl);
    right_reset(sr);
    while (scanf("%lf", &t) == 1) {
        for (int i = 0; i < 5; i++) {
            if (scanf("%lf %lf", &x[i][0], &x[i][1]) != 2) {
                return 1;
            }
        }
        left_step(sl, t, x[0], x[1], x[2], x[3], x[4], tl);
        if (right_step(sr, t, x[0], x[1], x[2], x[3], x[4], tr) != RIGHT_STEP_OK) {
            return 1;
        }
        printf("%a %a %a %a\n", tl[0], tl[1], tr[0], tr[1]);
    }
    return 0;
}
"""


@needs_cc
def test_two_prefixes_link_into_one_program(tmp_path):
    left = PD(Kp=(40.0, 20.0), Kd=(4.0, 2.0))
    right = NSMC.recommended()
    export_c(left, tmp_path, prefix="left")
    export_c(right, tmp_path, prefix="right", nan_guard=True)
    (tmp_path / "two.c").write_text(TWO_MAIN)
    exe = tmp_path / "two"
    _cc(*OBJ_FLAGS, "-o", str(exe), str(tmp_path / "two.c"),
        str(tmp_path / "left_controller.c"), str(tmp_path / "right_controller.c"), "-lm")
    rng = np.random.default_rng(5)
    rows = [(k * 0.002, *(rng.uniform(-1.0, 1.0, 2) for _ in range(5))) for k in range(200)]
    text = "".join(f"{t!r} " + " ".join(repr(float(v)) for a in xs for v in a) + "\n"
                   for t, *xs in rows)
    run = subprocess.run([str(exe)], input=text, capture_output=True, text=True,
                         check=True, timeout=60)
    out = np.array([[float.fromhex(v) for v in line.split()]
                    for line in run.stdout.splitlines()])
    assert out.shape == (200, 4)
    left.reset(0)
    right.reset(0)
    expected = np.array([[*left.step(t, *xs), *right.step(t, *xs)] for t, *xs in rows])
    assert np.array_equal(out, expected)
    assert not np.array_equal(out[:, :2], out[:, 2:])  # two different laws


# --------------------------------------------------------------------------------------
# the float build
# --------------------------------------------------------------------------------------
def float_vs_double(kind: str, work: Path, duration: float) -> float:
    """max over samples and joints of |tau_float - tau_double| / tau_max on the paper
    task: the double build drives the arm, the float build gets the same states."""
    arm, ref = TwoLinkArm.paper(), paper_reference()
    tm = np.asarray(arm.tau_max, float)
    c = build_controller(kind, arm, 0.002)
    dbl = load_compiled(c, work / "double")
    flt = load_compiled(c, work / "float", real="float")
    qd, dqd, _ = (np.asarray(a, float).reshape(2) for a in ref.evaluate(0.0))
    q, dq = qd - 0.1, dqd.copy()
    tau_d, tau_f = np.zeros(2), np.zeros(2, np.float32)
    worst = 0.0
    for k in range(int(round(duration / 0.002))):
        t = k * 0.002
        x = [np.ascontiguousarray(np.asarray(a, float).reshape(2)) for a in ref.evaluate(t)]
        q, dq = np.ascontiguousarray(q, float), np.ascontiguousarray(dq, float)
        dbl.step(t, q, dq, *x, tau_d)
        flt.step(t, *(a.astype(np.float32) for a in (q, dq, *x)), tau_f)
        worst = max(worst, float(np.max(np.abs(tau_f.astype(float) - tau_d) / tm)))
        u = np.clip(tau_d, -tm, tm)
        for _ in range(4):
            q, dq = arm.advance(q, dq, u, 0.0005)
    assert np.all(np.isfinite(q))
    return worst


@needs_cc
def test_float_build_is_single_precision_throughout(tmp_path):
    _, src = export_c(NSMC.recommended(), tmp_path, real="float", tau_max=[500.0, 200.0],
                      nan_guard=True)
    _cc(*OBJ_FLAGS, "-pedantic-errors", "-Wdouble-promotion", "-c", "-o",
        str(tmp_path / "x.o"), str(src))


@needs_cc
def test_float_build_parity_bound(tmp_path):
    err = float_vs_double("nsmc_recommended", tmp_path, 2.0)
    print(f"nsmc_recommended 2 s: max |tau_float - tau_double| / tau_max = {err:.3g}")
    assert 0.0 < err <= FLOAT_BOUND  # 0 would mean the float build is not float


#: the laws whose float build drifts further: super-twisting integrates sign(S) and
#: adaptive SMC its gain, so a float rounding moves every later torque (measured over
#: 20 s: 4.7e-5 and 6.3e-4), with a margin
FLOAT_BOUND_20S = {"super_twisting": 3e-4, "adaptive_smc": 4e-3}


@needs_cc
@pytest.mark.slow
@pytest.mark.parametrize("kind", ["nsmc_recommended", "nsmc", "pd", "smc", "terminal_smc",
                                  "computed_torque", "rbf_smc", "fel", "slotine_li",
                                  "super_twisting", "adaptive_smc"])
def test_float_build_parity_bound_20s(kind, tmp_path):
    err = float_vs_double(kind, tmp_path, 20.0)
    print(f"{kind} 20 s: max |tau_float - tau_double| / tau_max = {err:.3g}")
    assert 0.0 < err <= FLOAT_BOUND_20S.get(kind, FLOAT_BOUND)


# --------------------------------------------------------------------------------------
# the example loop
# --------------------------------------------------------------------------------------
@needs_cc
@pytest.mark.parametrize("real", ["double", "float"])
def test_example_loop_runs_at_its_rate(real, tmp_path):
    export_c(NSMC.recommended(), tmp_path, prefix="arm", real=real, tau_max=[500.0, 200.0],
             nan_guard=True, example=True)
    exe = tmp_path / "loop"
    _cc(*OBJ_FLAGS, "-o", str(exe), str(tmp_path / "main.c"),
        str(tmp_path / "arm_controller.c"), "-lm")
    record = tmp_path / "record.csv"
    start = time.monotonic()
    run = subprocess.run([str(exe), "0.4", str(record)], capture_output=True, text=True,
                         check=True, timeout=60)
    elapsed = time.monotonic() - start
    words = run.stdout.split()
    summary = dict(zip(words[0:8:2], words[1:8:2], strict=True))
    assert summary["cycles"] == "200" and summary["bad_steps"] == "0", run.stdout
    assert elapsed >= 200 * 0.002  # absolute deadlines: never faster than the rate
    rows = np.loadtxt(record, delimiter=",")
    assert rows.shape == (200, 7) and np.all(np.isfinite(rows))
    assert np.allclose(np.diff(rows[:, 0]), 0.002, atol=1e-6)
    err = np.abs(rows[:, 3:5] - rows[:, 1:3])  # q_d - q
    assert np.all(err[-20:].max(axis=0) < 0.5 * err[0]), (err[0], err[-20:].max(axis=0))
    assert np.all(np.abs(rows[:, 5:]) <= [500.0, 200.0])


# --------------------------------------------------------------------------------------
# bad options
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("kw, field", [
    (dict(prefix="Left"), "prefix"), (dict(prefix="1x"), "prefix"),
    (dict(prefix="a-b"), "prefix"), (dict(real="half"), "real"),
    (dict(tau_max=[1.0, -1.0]), "tau_max"), (dict(tau_max=[1.0, 2.0, 3.0]), "tau_max"),
    (dict(tau_max=[np.inf, 1.0]), "tau_max"), (dict(tau_max="big"), "tau_max"),
    (dict(nan_guard="yes"), "nan_guard"),
])
def test_bad_options_are_named(kw, field, tmp_path):
    with pytest.raises(ConfigError) as exc:
        export_c(PD(), tmp_path / "o", **kw)
    assert exc.value.field == field
    assert not (tmp_path / "o").exists()


def test_float_refuses_a_value_beyond_its_range(tmp_path):
    with pytest.raises(ConfigError, match="float's range") as exc:
        export_c(PD(Kp=(1e39, 1.0)), tmp_path / "o", real="float")
    assert exc.value.field == "real (params_)" and exc.value.value == 1e39
    assert not (tmp_path / "o").exists()
    export_c(PD(Kp=(1e39, 1.0)), tmp_path / "o")  # double holds it


@needs_cc
def test_cli_options(tmp_path, capsys):
    out = tmp_path / "c"
    assert nsmc_main(["export-c", str(EXAMPLES / "dd_arm.toml"), "--out", str(out),
                      "--prefix", "dd", "--real", "float", "--clamp", "--nan-guard",
                      "--example"]) == 0
    assert "main.c" in capsys.readouterr().out
    h = (out / "dd_controller.h").read_text()
    assert "tau is clamped" in h and "int dd_step(float *state" in h
    _cc(*OBJ_FLAGS, "-o", str(tmp_path / "loop"), str(out / "main.c"),
        str(out / "dd_controller.c"), "-lm")


@pytest.mark.parametrize("flags, words", [
    (["--prefix", "No Good"], "--prefix"), (["--real", "half"], "--real"),
])
def test_cli_bad_options_exit_2_with_one_line(flags, words, tmp_path, capsys):
    assert nsmc_main(["export-c", str(EXAMPLES / "dd_arm.toml"), "--out",
                      str(tmp_path / "o"), *flags]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and words in err
    assert not (tmp_path / "o").exists()
