"""The four recipes of docs/architecture.md, each done exactly as written there.

Each extension is defined in this file alone (a new module's worth of code) and must
then be known to everything without an edit elsewhere:

- a controller (class + compiled step + registration) runs on the compiled engine, in a
  batch, through ``nsmc run`` configs and ``nsmc reproduce --controllers``;
- a plant kind runs through ``nsmc run``;
- a metric appears in metrics.json, the CSV and the report table;
- a figure is drawn by ``nsmc run`` and embedded in report.md with its caption.
"""

from __future__ import annotations

import csv
import json
from typing import Any

import numpy as np
import pytest
from registries import ModuleRegistrations

from nsmc.cli import main
from nsmc.compiled import kernel
from nsmc.controllers import Capabilities, Controller, check_controller, presets
from nsmc.controllers.base import as_matrix, joint_count
from nsmc.controllers.layout import StateLayout
from nsmc.controllers.registry import register_controller
from nsmc.figures import register_figure
from nsmc.metrics import register_metric, window_slice
from nsmc.plants import PlantBase, TwoLinkArm
from nsmc.plots import fig_joint_signals
from nsmc.scenario.config import no_extra_keys, register_plant_kind
from nsmc.sim import SimOptions, simulate, simulate_batch
from nsmc.trajectories import paper_reference

# the recipes register at import, as a user's module does; for this module's tests only
# (taken out again at the end of the module, put in by the fixture below)
_OWN = ModuleRegistrations()


@pytest.fixture(autouse=True, scope="module")
def _recipes_registered():
    with _OWN.applied():
        yield


# --- recipe 1: a controller ------------------------------------------------------------
# p = [m, Ts, Kp (m), Ki (m), Kd (m)];  s = [integral of e (m)]
@kernel
def toy_pid_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    m = int(p[0])
    Ts = p[1]
    for i in range(m):
        e = qd[i] - q[i]
        s[i] += Ts * e
        tau[i] = p[2 + i] * e + p[2 + m + i] * s[i] + p[2 + 2 * m + i] * (dqd[i] - dq[i])
    for i in range(diag.size):
        diag[i] = 0.0


@register_controller("toy_pid", kernel=toy_pid_step)
class ToyPID(Controller):
    """PID with an integral state: tau = Kp e + Ki int e dt + Kd e'."""

    name = "toy_pid"

    def __init__(self, *, n_joints: int = 2, Ts: float = 0.002, Kp: Any = 2000.0,
                 Ki: Any = 500.0, Kd: Any = 100.0) -> None:
        self._store(n_joints=n_joints, Ts=Ts, Kp=Kp, Ki=Ki, Kd=Kd)

    @property
    def capabilities(self) -> Capabilities:
        return Capabilities(learns=True)  # its integral changes while it runs

    def state_layout(self) -> StateLayout:
        return StateLayout([("int_e", (int(self.n_joints),))])

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        m = joint_count("toy_pid", self.n_joints)
        gains = [as_matrix(f"toy_pid.{k}", getattr(self, k), (m,)) for k in ("Kp", "Ki", "Kd")]
        Ts = float(as_matrix("toy_pid.Ts", self.Ts, ()))
        return np.concatenate([[m, Ts], *gains]), np.zeros(self.state_layout().size)


ARM = TwoLinkArm.paper()
REF = paper_reference()


def test_new_controller_passes_the_conformance_checks():
    check_controller(ToyPID())
    assert "toy_pid" in presets()


def test_new_controller_runs_on_the_compiled_engine_as_in_python():
    runs = {e: simulate(ARM, ToyPID(), REF, 1.0, initial_error=[0.1, 0.1], engine=e)
            for e in ("compiled", "python")}
    assert runs["compiled"].params["engine"] == "compiled"
    for f in ("q", "dq", "u"):
        assert np.array_equal(getattr(runs["compiled"], f), getattr(runs["python"], f)), f
    assert runs["compiled"].params["controller"]["kind"] == "toy_pid"
    # it does control the arm: the 0.1 rad initial error is mostly gone after 1 s
    assert np.abs(runs["compiled"].e[-50:]).max() < 0.02


def test_new_controller_runs_in_a_batch():
    batch = simulate_batch(ARM, ToyPID(), REF, 0.5, initial_errors=[[0.1, 0.1], [0.0, 0.05]],
                           seeds=[0, 1])
    for b in range(2):
        single = simulate(ARM, ToyPID(), REF, 0.5, initial_error=[[0.1, 0.1], [0.0, 0.05]][b],
                          seed=b)
        assert np.array_equal(batch[b].u, single.u)


def test_new_controller_runs_from_a_config(tmp_path, capsys):
    cfg = tmp_path / "pid.toml"
    cfg.write_text('[controller]\nkind = "toy_pid"\nKi = 800.0\n'
                   '[run]\nduration = 8.0\ninitial_error = [0.1, 0.1]\n')
    assert main(["run", str(cfg), "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert list(doc["controllers"]) == ["toy_pid"]
    r = np.load(tmp_path / "out" / "runs" / "pid.npz")
    meta = json.loads(str(r["__meta__"]))
    assert meta["params"]["controller"]["params"]["Ki"] == 800.0
    assert meta["params"]["engine"] == "compiled"


def test_new_controller_runs_in_reproduce(tmp_path):
    out = tmp_path / "rep"
    assert main(["reproduce", "--quick", "--controllers", "toy_pid,nsmc", "--out", str(out),
                 "--no-progress"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc["controllers"]) == {"toy_pid", "nsmc"}


def test_a_bad_hyperparameter_of_the_new_controller_is_a_config_error(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[controller]\nkind = "toy_pid"\nKp = "high"\n')
    assert main(["run", str(cfg), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.startswith("nsmc: error: controller.Kp = 'high'")


# --- recipe 2: a plant ---------------------------------------------------------------------
class PointMasses(PlantBase):
    """m independent point masses on viscous rails: M q'' + c q' = tau."""

    def __init__(self, masses: Any, damping: float = 0.5) -> None:
        self.masses = np.asarray(masses, float)
        self.damping = float(damping)
        self.n_joints = int(self.masses.size)
        self.tau_max = np.full(self.n_joints, 50.0)

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return (tau - self.damping * dq) / self.masses


@register_plant_kind("point_masses")
def _point_masses(section: dict[str, Any], base: Any) -> PointMasses:
    masses = section.pop("masses", [1.0, 1.0])
    no_extra_keys(section, "plant", ["masses"])
    return PointMasses(masses)


def test_new_plant_kind_runs_from_a_config(tmp_path):
    cfg = tmp_path / "rails.toml"
    cfg.write_text('[plant]\nkind = "point_masses"\nmasses = [2.0, 0.5]\n'
                   '[controller]\nkind = "pd"\nKp = [100.0, 30.0]\nKd = [20.0, 6.0]\n'
                   '[reference]\nkind = "sinusoid"\namplitude = [0.2, 0.1]\n'
                   'frequency = [0.5, 0.5]\n'
                   '[run]\nduration = 4.0\n')
    assert main(["run", str(cfg), "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    e = doc["controllers"]["pd"]
    assert e["success"] and all(v < 0.05 for v in e["rms_error"])


# --- recipe 3: a metric --------------------------------------------------------------------
@register_metric("peak_torque", unit="N m", title="peak abs u (N m)")
def _peak_torque(result: Any, ctx: Any) -> np.ndarray:
    return np.max(np.abs(result.u[window_slice(result, ctx.window)]), axis=0)


def test_new_metric_appears_in_json_csv_and_report(tmp_path):
    cfg = tmp_path / "m.toml"
    cfg.write_text('[controller]\nkind = "smc_model_free"\n[run]\nduration = 8.0\n'
                   'initial_error = [0.1, 0.1]\n')
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--no-progress"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    peak = doc["controllers"]["smc_model_free"]["peak_torque"]
    r = np.load(out / "runs" / "m.npz")
    k = r["t"] >= 4.0 - 1e-9
    assert peak == np.abs(r["u"][k]).max(axis=0).tolist()
    rows = list(csv.DictReader((out / "metrics.csv").open()))
    assert [float(row["peak_torque"]) for row in rows] == peak
    assert "peak abs u (N m)" in (out / "report.md").read_text()


# --- recipe 4: a figure --------------------------------------------------------------------
@register_figure("sliding_variable.png", "The sliding variables S_j of the run.",
                 groups=("run",))
def _sliding_variable(ctx: Any) -> Any:
    r = ctx.main
    if r is None or not r.capabilities.get("sliding_variable"):
        return None  # not every controller has one
    return fig_joint_signals(r, r.diagnostics["S"], f"{ctx.title}: sliding variables", "S",
                             ctx.final)


@pytest.mark.parametrize(("kind", "drawn"), [("nsmc", True), ("pd", False)])
def test_new_figure_is_drawn_by_nsmc_run(tmp_path, kind, drawn):
    cfg = tmp_path / "f.toml"
    cfg.write_text(f'[controller]\nkind = "{kind}"\n[run]\nduration = 8.0\n')
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--no-progress"]) == 0
    md = (out / "report.md").read_text()
    assert (out / "sliding_variable.png").is_file() == drawn
    assert ("The sliding variables S_j of the run." in md) == drawn


def test_loop_options_still_apply_to_a_new_controller():
    """Delay and saturation are the loop's, not the controller's: they act on ToyPID."""
    opts = SimOptions(delay=True)
    r = simulate(ARM, ToyPID(), REF, 0.2, options=opts, initial_error=[0.1, 0.1])
    cmd = np.clip(r.diagnostics["u_cmd"], -ARM.tau_max, ARM.tau_max)
    assert np.array_equal(r.u[1:], cmd[:-1]) and np.all(r.u[0] == 0.0)
    assert np.any(np.abs(r.diagnostics["u_cmd"]) > ARM.tau_max)  # saturation did act


_OWN.stop()
