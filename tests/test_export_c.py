"""The C export (nsmc.deploy.export_c, ``nsmc export-c``) against the Python step.

Contract checked here:

- every exported kind, compiled with the system ``cc -std=c99 -O2 -Wall -Wextra
  -Werror`` and driven through ctypes with the inputs of the Python step over a closed
  loop of the paper scenario, gives max |tau_C - tau_py| / max(1, |tau_py|) <= 1e-12
  every sample and the same learned state (same tolerance) at the end; whether it is
  bit-identical is reported (``-s`` prints it; the record is in docs/deployment.md);
- the same on random inputs for every conformance case (three joints included) and for
  every NSMC option the port implements;
- a warm start from a saved learned state exports that state; ``reset`` returns to it;
- the export is C99 with no writable global (``nm``: no data or bss symbols) and
  includes only <math.h> and its own header;
- what the port does not implement is refused with a ConfigError naming it: a
  controller stepped in Python, a kind without a port, a nominal model without a closed
  form, an NSMC parameter slot the port does not know, a state file of another
  controller; no compiler is a clear error (CompilerNotFound) and writes nothing;
- ``nsmc export-c`` writes the files a config's controller compiles to, exit 2 with one
  line on bad input.

Skipped only when no C compiler exists.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nsmc.cli import main as nsmc_main
from nsmc.controllers import NSMC, PD, SMC, Controller, build_controller
from nsmc.controllers.nsmc_kernel import PARAMS
from nsmc.deploy import CompilerNotFound, export_c, load_compiled
from nsmc.deploy.c_ports import C_PORTS, slots_read
from nsmc.deploy.export_c import CFLAGS, render
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm
from nsmc.trajectories import paper_reference

CC = shutil.which("cc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc) on PATH")
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TOL = 1e-12
BIT_IDENTICAL: dict[str, bool] = {}


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / max(1, |b|)."""
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b)))) if a.size else 0.0


def closed_loop(controller: Controller, compiled: Any, plant: Any, reference: Any, *,
                Ts: float, substeps: int, duration: float, e0: Any) -> dict[str, Any]:
    """Run the plant under the Python step (torques clamped to the plant's limits, held
    over ``substeps`` RK4 steps); the C step gets the same inputs every sample."""
    m = int(plant.n_joints)
    qd, dqd, ddqd = (np.asarray(a, float).reshape(m) for a in reference.evaluate(0.0))
    q = qd - np.asarray(e0, float)
    dq = dqd.copy()
    tau_c = np.zeros(m)
    tau_max = np.asarray(plant.tau_max, float)
    worst, bit = 0.0, True
    n = int(round(duration / Ts))
    for k in range(n):
        t = k * Ts
        qd, dqd, ddqd = (np.ascontiguousarray(np.asarray(a, float).reshape(m))
                         for a in reference.evaluate(t))
        q, dq = np.ascontiguousarray(q, float), np.ascontiguousarray(dq, float)
        tau = controller.step(t, q, dq, qd, dqd, ddqd).copy()
        compiled.step(t, q, dq, qd, dqd, ddqd, tau_c)
        worst = max(worst, rel_err(tau_c, tau))
        bit = bit and bool(np.array_equal(tau_c, tau))
        u = np.clip(tau, -tau_max, tau_max)
        for _ in range(substeps):
            q, dq = plant.advance(q, dq, u, Ts / substeps)
        assert np.all(np.isfinite(q)), f"the closed loop diverged at t = {t:g} s"
    py = controller.get_state()
    c = compiled.learned()
    state_err = max((rel_err(c[k].ravel(), py[k].ravel()) for k in py), default=0.0)
    state_bit = all(np.array_equal(c[k], py[k]) for k in py)
    return {"tau_err": worst, "tau_bit": bit, "state_err": state_err,
            "state_bit": state_bit, "samples": n}


def paper_closed_loop(controller: Controller, tmp_path: Path, duration: float
                      ) -> dict[str, Any]:
    controller.reset(0)
    compiled = load_compiled(controller, tmp_path, seed=0)
    return closed_loop(controller, compiled, TwoLinkArm.paper(), paper_reference(),
                       Ts=0.002, substeps=4, duration=duration, e0=(0.1, 0.1))


def _check(name: str, r: dict[str, Any]) -> None:
    BIT_IDENTICAL[name] = r["tau_bit"] and r["state_bit"]
    print(f"{name}: {r['samples']} samples, max rel torque error {r['tau_err']:.3g}, "
          f"learned state {r['state_err']:.3g}, bit-identical "
          f"{r['tau_bit'] and r['state_bit']}")
    assert r["tau_err"] <= TOL, name
    assert r["state_err"] <= TOL, name


def _exported_or_refused(make: Any) -> Controller:
    """The controller, or (for a kind without a port) the refusal checked and a skip."""
    c = make()
    kind = type(c).kind
    if kind not in C_PORTS:
        with pytest.raises(ConfigError, match="C export"):
            render(c)
        pytest.skip(f"{kind} has no C port (refusal checked)")
    return c


# --------------------------------------------------------------------------------------
# parity
# --------------------------------------------------------------------------------------
@needs_cc
def test_paper_closed_loop_parity(two_link_controller_case, tmp_path, request):
    """2 s of the paper scenario, every two-joint conformance case."""
    c = _exported_or_refused(two_link_controller_case)
    _check(request.node.callspec.id, paper_closed_loop(c, tmp_path, duration=2.0))


@needs_cc
def test_random_inputs_parity(controller_case, tmp_path):
    """Inputs far from any trajectory (so every branch of the laws is taken), any m."""
    c = _exported_or_refused(controller_case).reset(5)
    compiled = load_compiled(c, tmp_path, seed=5)
    m = int(c.n_joints)
    rng = np.random.default_rng(0)
    tau_c = np.zeros(m)
    for k in range(400):
        q, dq, qd, dqd, ddqd = (rng.uniform(-2.0, 2.0, m) for _ in range(5))
        tau = c.step(k * 0.002, q, dq, qd, dqd, ddqd)
        compiled.step(k * 0.002, q, dq, qd, dqd, ddqd, tau_c)
        assert rel_err(tau_c, tau) <= TOL
    assert rel_err(compiled.state[:c.state_.size], c.state_) <= TOL
    diag = compiled.diagnostics_buffer
    assert rel_err(diag, c.diagnostics_buffer) <= TOL


NSMC_OPTIONS = {
    "paper_rate": dict(nn2_increments="rate"),
    "integral_variants": dict(integral="trapezoid", integral_leak=0.5, integral_reset=True,
                              nn1_derivative="exact", nn1_bias=True,
                              boundary_layer_rule=False, adapt_stop_error=0.0),
    "normalised": dict(nn1_step="normalised"),
    "sigma_leak": dict(nn1_leak=0.02),
    "e_leak": dict(nn1_leak=0.02, nn1_leak_rule="e"),
    "dead_zone": dict(nn1_dead_zone=0.01),
    # binds: free weights reach 0.0126 (per joint) and 0.0139 (shared) within 1 s
    "weight_max": dict(nn1_weight_max=0.012),
    "frozen_nn1": dict(learn_nn1=False),
    # a low level makes the guard fire on the paper arm (checked in test_guard_fires)
    "gain_backoff": dict(gain_backoff=0.9, gain_backoff_floor=0.05,
                         gain_backoff_level=0.005),
    # the estimator and the per-joint step; the elbow's gain per sample (~0.65) meets
    # the cap 0.1, the base joint's (~0.06) does not
    "sliding_rate": dict(nn1_step="sliding_rate", nn1_rate_cap=0.1),
    # b given per joint (an identification's): the estimator's sums run but are not read
    "sliding_rate_given_b": dict(nn1_step="sliding_rate", nn1_rate_cap=0.1,
                                 nn1_rate_b=(0.9, 9.0)),
    "normalised_leak": dict(nn1_step="normalised", nn1_leak=0.02),
}


MODEL_BASED = ("smc", "computed_torque", "terminal_smc", "super_twisting_model",
               "adaptive_smc_model", "slotine_li")


def _two_link_arms() -> dict[str, Any]:
    from nsmc.plants.arms import arms

    return {name: a for name, a in arms().items() if name not in ("ur5", "panda")}


@needs_cc
@pytest.mark.parametrize("arm_name", list(_two_link_arms()))
def test_nominal_model_terms_parity(arm_name, tmp_path):
    """The model-based laws on every standard two-link arm (the off-axis COM term p4 and
    gravity included); a law that then steps in Python (Slotine-Li with the arm's
    structure model) is refused."""
    a = _two_link_arms()[arm_name]
    plant = a.make_plant()
    rng = np.random.default_rng(2)
    for kind in MODEL_BASED:
        c = build_controller(kind, plant, a.Ts, reference=a.make_reference()).reset(0)
        if type(c).step is not Controller.step:
            with pytest.raises(ConfigError, match="compiled step"):
                render(c)
            continue
        compiled = load_compiled(c, tmp_path)
        tau_c = np.zeros(2)
        for _ in range(200):
            q, dq, qd, dqd, ddqd = (rng.uniform(-2.0, 2.0, 2) for _ in range(5))
            tau = c.step(0.0, q, dq, qd, dqd, ddqd)
            compiled.step(0.0, q, dq, qd, dqd, ddqd, tau_c)
            assert rel_err(tau_c, tau) <= TOL, kind
        assert rel_err(compiled.state[:c.state_.size], c.state_) <= TOL, kind


@needs_cc
@pytest.mark.parametrize("hidden", ["per_joint", "shared"])
@pytest.mark.parametrize("options", list(NSMC_OPTIONS.values()), ids=list(NSMC_OPTIONS))
def test_nsmc_options_parity(options, hidden, tmp_path):
    """Every NSMC option the port implements, on per-joint hidden groups (the
    recommended form) and on the shared layer, 2 s of the paper scenario."""
    c = NSMC.recommended(**options, nn1_hidden=hidden)
    _check(f"nsmc {options} {hidden}", paper_closed_loop(c, tmp_path, 2.0))


def test_guard_fires_in_its_parity_case():
    """The gain_backoff parity case exercises the guard: its K ends below the same run's
    without it (Python engine, 2 s of the paper scenario)."""
    from nsmc.sim import SimOptions, simulate

    opts = NSMC_OPTIONS["gain_backoff"]
    K = []
    for kw in (opts, {**opts, "gain_backoff": 0.0}):
        c = NSMC.recommended(**kw)
        simulate(TwoLinkArm.paper(), c, paper_reference(), 2.0,
                 options=SimOptions(Ts=0.002, substeps=4), initial_error=(0.1, 0.1))
        K.append(np.diag(c.state_layout().views(c.state_)["K"]))
    assert np.all(K[0] < 0.95 * K[1]), K  # 0.81: two crossings a joint (0.9^2)


@needs_cc
def test_warm_start_from_a_saved_state(tmp_path):
    arm, ref = TwoLinkArm.paper(), paper_reference()
    c = NSMC.recommended().reset(0)
    first = load_compiled(c, tmp_path / "cold")
    closed_loop(c, first, arm, ref, Ts=0.002, substeps=4, duration=1.0, e0=(0.1, 0.1))
    c.save_state(tmp_path / "learned.npz")
    warm = load_compiled(c, tmp_path / "warm", state=tmp_path / "learned.npz")
    learned = warm.learned()
    for k, v in c.get_state().items():
        assert np.array_equal(learned[k], v), k
    assert not np.array_equal(learned["W_z"], NSMC.recommended().reset(0).get_state()["W_z"])
    # continue both from the learned state: still the same torques
    r = closed_loop(c, warm, arm, ref, Ts=0.002, substeps=4, duration=0.5, e0=(0.0, 0.0))
    assert r["tau_err"] <= TOL and r["state_err"] <= TOL
    warm.reset()
    for k, v in np.load(tmp_path / "learned.npz").items():
        if k != "__meta__":
            assert np.array_equal(warm.learned()[k], v), k


@needs_cc
def test_bind_is_the_step(tmp_path):
    c = PD()
    a, b = load_compiled(c, tmp_path), load_compiled(c, tmp_path)
    bufs = [np.zeros(2) for _ in range(6)]
    f = a.bind(*bufs)
    rng = np.random.default_rng(1)
    out = np.zeros(2)
    for _ in range(20):
        for x in bufs[:5]:
            x[:] = rng.uniform(-1, 1, 2)
        f(0.0)
        b.step(0.0, *bufs[:5], out)
        assert np.array_equal(bufs[5], out)
        assert np.array_equal(out, c.reset(0).step(0.0, *bufs[:5]))


@needs_cc
@pytest.mark.parametrize("bad, name", [
    (lambda z: z[:1], "q"), (lambda z: z.astype(np.float32), "q"),
    (lambda z: [0.0, 0.0], "q"), (lambda z: np.zeros((2, 2))[:, 0], "q"),
])
def test_step_refuses_arrays_it_would_read_wrongly(bad, name, tmp_path):
    compiled = load_compiled(PD(), tmp_path)
    z = np.zeros(2)
    with pytest.raises(ValueError, match=f"{name} must be"):
        compiled.step(0.0, bad(z), z, z, z, z, np.zeros(2))
    with pytest.raises(ValueError, match="tau_out must be"):
        compiled.step(0.0, z, z, z, z, z, np.zeros(3))


# --------------------------------------------------------------------------------------
# what the export is
# --------------------------------------------------------------------------------------
@needs_cc
@pytest.mark.parametrize("kind", ["nsmc_recommended", "smc"])
def test_plain_c99_without_writable_globals(kind, tmp_path):
    c = build_controller(kind, TwoLinkArm.paper(), 0.002)
    h, src = export_c(c, tmp_path)
    text = src.read_text() + h.read_text()
    assert sorted(set(re.findall(r"#include\s*(\S+)", text))) == ['"nsmc_controller.h"',
                                                                 "<math.h>"]
    assert not re.search(r"\b(malloc|calloc|realloc|free|alloca)\s*\(", text)
    for line in h.read_text().splitlines():  # the interface, exactly
        if line.startswith("#define NSMC_N_JOINTS"):
            assert line.split()[2] == "2"
    assert "void nsmc_reset(double *state);" in h.read_text()
    assert ("void nsmc_step(double *state, double t, const double *q, const double *dq,\n"
            "               const double *qd, const double *dqd, const double *ddqd, "
            "double *tau);") in h.read_text()
    obj = tmp_path / "x.o"
    flags = [f for f in CFLAGS if f != "-shared"]
    subprocess.run([CC, *flags, "-pedantic-errors", "-c", "-o", str(obj), str(src)],
                   check=True, capture_output=True)
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("no nm to list the object's symbols")
    syms = subprocess.run([nm, str(obj)], check=True, capture_output=True, text=True).stdout
    kinds = {line.split()[-2] for line in syms.splitlines() if len(line.split()) >= 2}
    assert not kinds & set("DdBbCG"), syms  # no writable data, no bss, no common
    assert {"nsmc_step", "nsmc_reset"} <= {line.split()[-1] for line in syms.splitlines()
                                            if line.split()[-2] == "T"}


def test_hyperparameters_are_baked_in_exactly():
    c = NSMC.recommended()
    _, src, info = render(c, seed=3)
    p = c.reset(3).params_
    body = re.search(r"NSMC_P\[\d+\] = \{(.*?)\};", src, re.S).group(1)
    values = [float(v.replace("INFINITY", "inf")) for v in body.replace("\n", "").split(",")]
    assert np.array_equal(np.array(values), p)
    assert info["state_size"] == c.state_.size + 3 * 2 + 3 * 4


# --------------------------------------------------------------------------------------
# refusals
# --------------------------------------------------------------------------------------
class PythonStep(Controller):
    """A controller stepped in Python."""

    def __init__(self, *, n_joints: int = 2) -> None:
        self._store(n_joints=n_joints)

    def _build(self, seed):
        return np.zeros(1), np.zeros(1)

    def step(self, t, q, dq, qd, dqd, ddqd):
        return np.zeros(2)


class TableModel:
    """A nominal model with no closed form the export knows."""

    n_joints = 2

    def mass_matrix(self, q):
        return np.eye(2)

    def bias(self, q, dq):
        return np.zeros(2)


class NSMCWithUnknownSlot(NSMC):
    """An NSMC whose parameter vector sets a header slot the port does not know."""

    def _build(self, seed):
        p, s = super()._build(seed)
        p[self.slot] = 1.0
        return p, s


def _unknown_slot() -> int:
    read = slots_read("NP_", "nsmc.c.in")
    known = {i for sl in PARAMS.slots if f"NP_{sl.name.upper()}" in read
             for i in range(PARAMS.slot_of(sl.name), PARAMS.slot_of(sl.name) + sl.width)}
    return next(i for i in range(1, PARAMS.header) if i not in known)


def _nsmc_unknown_slot() -> NSMC:
    NSMCWithUnknownSlot.slot = _unknown_slot()  # a class attribute: clone keeps it
    return NSMCWithUnknownSlot()


def _arm_with_more_terms() -> TwoLinkArm:
    arm = TwoLinkArm.paper()
    arm.p = np.concatenate([arm.p, [0.3]])  # a term beyond those the port implements
    return arm


REFUSALS = {
    "python_step": (lambda: PythonStep(), "controller", "compiled step"),
    "no_closed_form": (lambda: SMC(nominal=TableModel()), "smc.nominal", "closed-form"),
    "arm_terms": (lambda: SMC(nominal=_arm_with_more_terms()), "smc.nominal",
                  "terms the C port implements"),
    "unknown_slot": (_nsmc_unknown_slot, "nsmc.", "does not implement"),
    "not_a_controller": (lambda: object(), "controller", "Controller"),
}


@pytest.mark.parametrize("make, field, words", list(REFUSALS.values()), ids=list(REFUSALS))
def test_refused_with_a_named_field(make, field, words, tmp_path):
    with pytest.raises(ConfigError, match=words) as exc:
        export_c(make(), tmp_path)
    assert exc.value.field.startswith(field)
    assert not list(tmp_path.iterdir())  # nothing written


def test_a_kind_without_a_port_is_refused(registrations_restored, tmp_path):
    del C_PORTS["pd"]  # (put back in its place after the test)
    with pytest.raises(ConfigError, match="a kind with a C export") as exc:
        export_c(PD(), tmp_path)
    assert exc.value.field == "controller.kind" and exc.value.value == "pd"


@pytest.mark.parametrize("which", ["other_controller", "missing", "not_npz"])
def test_a_state_file_not_of_this_controller(which, tmp_path):
    path = tmp_path / "state.npz"
    if which == "other_controller":
        build_controller("adaptive_smc", TwoLinkArm.paper(), 0.002).reset(0).save_state(path)
    elif which == "not_npz":
        path.write_text("not a state")
    with pytest.raises(ConfigError) as exc:
        export_c(NSMC.recommended(), tmp_path / "out", state=path)
    assert exc.value.field == "state"
    assert not (tmp_path / "out").exists()


def test_no_compiler_is_a_clear_error(tmp_path):
    with pytest.raises(CompilerNotFound, match="C compiler on PATH") as exc:
        load_compiled(PD(), tmp_path / "work", cc="nsmc-no-such-compiler")
    assert exc.value.field == "cc"
    assert not (tmp_path / "work").exists()


# --------------------------------------------------------------------------------------
# the command
# --------------------------------------------------------------------------------------
@needs_cc
def test_cli_export_compiles_to_the_configs_controller(tmp_path, capsys):
    from nsmc.deploy.export_c import CompiledController, compile_shared
    from nsmc.scenario.config import load_config

    out = tmp_path / "c"
    assert nsmc_main(["export-c", str(EXAMPLES / "dd_arm.toml"), "--out", str(out),
                      "--seed", "4"]) == 0
    line = capsys.readouterr().out
    assert "nsmc_controller.h" in line and "seed 4" in line
    sc = load_config(EXAMPLES / "dd_arm.toml")
    _, _, info = render(sc.controller, seed=4)
    compiled = CompiledController(compile_shared(out / "nsmc_controller.c", tmp_path), info)
    c = sc.controller.clone().reset(4)
    r = closed_loop(c, compiled, sc.plant, sc.reference, Ts=0.002, substeps=4, duration=1.0,
                    e0=(0.1, 0.1))
    assert r["tau_err"] <= TOL and r["state_err"] <= TOL


@needs_cc
def test_cli_warm_start(tmp_path, capsys):
    c = NSMC.recommended().reset(0)
    c.step(0.0, np.full(2, 0.1), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))
    c.save_state(tmp_path / "s.npz")
    out = tmp_path / "c"
    assert nsmc_main(["export-c", str(EXAMPLES / "dd_arm.toml"), "--out", str(out),
                      "--state", str(tmp_path / "s.npz")]) == 0
    assert "state from" in capsys.readouterr().out
    compiled = load_compiled(c, tmp_path / "w", state=tmp_path / "s.npz")
    assert np.array_equal(compiled.learned()["K"], c.get_state()["K"])


def _write(tmp_path: Path, text: str) -> str:
    p = tmp_path / "cfg.toml"
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("args, words", [
    (lambda d: [_write(d, '[controller]\nkind = "nsmc"\n'), "--out", str(d / "o"),
                "--state", str(d / "none.npz")], "state"),
    (lambda d: [_write(d, '[controller]\nkind = "nsmc"\n'), "--out", str(d / "o"),
                "--seed", "-1"], "--seed"),
    (lambda d: [_write(d, '[controller]\nkind = "nope"\n'), "--out", str(d / "o")],
     "controller.kind"),
    (lambda d: [str(d / "missing.toml"), "--out", str(d / "o")], "CONFIG"),
])
def test_cli_bad_input_exits_2_with_one_line(args, words, tmp_path, capsys):
    assert nsmc_main(["export-c", *args(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and words in err
    assert not (tmp_path / "o").exists()


def test_cli_refuses_a_nominal_model_without_closed_form(tmp_path, capsys):
    pytest.importorskip("pinocchio")
    cfg = _write(tmp_path, '[plant]\nkind = "panda"\n[controller]\nkind = "smc"\n'
                           '[reference]\nkind = "quintic"\nwaypoints = [[0.0, -0.785, 0.0, '
                           '-2.356, 0.0, 1.571, 0.785], [0.3, -0.485, 0.3, -2.056, 0.3, '
                           '1.871, 1.085]]\n[sim]\nTs = 0.001\n')
    assert nsmc_main(["export-c", cfg, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "closed-form nominal model" in err and len(err.strip().splitlines()) == 1


# --------------------------------------------------------------------------------------
# slow: the full runs
# --------------------------------------------------------------------------------------
@needs_cc
@pytest.mark.slow
def test_paper_20s_parity(two_link_controller_case, tmp_path, request):
    c = _exported_or_refused(two_link_controller_case)
    _check(f"{request.node.callspec.id} 20 s", paper_closed_loop(c, tmp_path, 20.0))


@needs_cc
@pytest.mark.slow
def test_panda_nsmc_parity(tmp_path):
    pytest.importorskip("pinocchio")
    from nsmc.scenario.config import load_config

    sc = load_config(EXAMPLES / "panda.toml")
    c = sc.controller.clone().reset(0)
    compiled = load_compiled(c, tmp_path)
    r = closed_loop(c, compiled, sc.plant, sc.reference, Ts=sc.options.Ts,
                    substeps=sc.options.substeps, duration=sc.duration,
                    e0=np.zeros(sc.plant.n_joints))
    _check("panda nsmc_recommended", r)
