"""Non-singular terminal SMC (Feng, Yu & Man 2002): finite-time convergence without a
singular control, its sizing rule, its validation and its configs."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from nsmc.controllers import build_controller
from nsmc.controllers.terminal_smc import TerminalSMC, finite_time_bound
from nsmc.errors import ConfigError
from nsmc.plants import PlantBase, TwoLinkArm
from nsmc.sim import SimOptions, simulate
from nsmc.trajectories import Sinusoid, paper_reference


class DoubleIntegrator(PlantBase):
    """m decoupled masses: M q'' = tau (its own exact nominal model)."""

    def __init__(self, masses: Any, tau_max: Any = 1e3) -> None:
        self.masses = np.asarray(masses, float)
        self.n_joints = int(self.masses.size)
        self.tau_max = np.broadcast_to(np.asarray(tau_max, float), (self.n_joints,)).copy()

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return np.asarray(tau, float) / self.masses

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        return np.diag(self.masses)

    def bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return np.zeros(self.n_joints)

    def nominal_copy(self, scale: float = 1.0) -> DoubleIntegrator:
        return DoubleIntegrator(self.masses * scale, self.tau_max)

    def changed(self, payload: float = 0.0, friction_scale: float = 1.0) -> DoubleIntegrator:
        return DoubleIntegrator(self.masses + payload, self.tau_max)


def _setpoint(m: int) -> Sinusoid:
    return Sinusoid(amplitude=(0.0,) * m, frequency=(0.0,) * m, offset=(0.0,) * m)


BETA, P, Q = 20.0, 7, 5
MASSES = (2.0, 0.5)
E0 = (0.5, 0.2)
PHI = 1e-3  # a thin boundary layer: close to the source's sign(S) (thinner ones chatter at
#             this sample time)


@pytest.fixture(scope="module")
def run():
    plant = DoubleIntegrator(MASSES)
    ctrl = TerminalSMC(nominal=plant, n_joints=2, beta=BETA, p=P, q=Q,
                       K=[20.0 * mm for mm in MASSES], boundary_layer=PHI)
    # starts at e' = 0 with e != 0: where the earlier terminal surface's control is singular
    return simulate(plant, ctrl, _setpoint(2), 2.0, options=SimOptions(Ts=1e-3, substeps=2),
                    initial_error=E0, engine="python")


def test_reaches_the_surface_then_the_origin_within_the_finite_time_bound(run):
    r = run
    S = r.diagnostics["S"]
    Ts = 1e-3
    for j in range(2):
        inside = np.flatnonzero(np.abs(S[:, j]) <= PHI)
        assert inside.size, "S never reached the boundary layer"
        k_r = inside[0]
        t_r = r.t[k_r]
        assert t_r < 0.5, t_r  # reaching from e' = 0: |e''| = K/M = 20 rad/s^2
        # it stays on the surface afterwards
        assert np.abs(S[k_r:, j]).max() <= PHI
        # the source's bound for the sliding phase, from the error where it starts
        e_r = r.e[k_r, j]
        t_s = finite_time_bound(e_r, BETA, P, Q)
        tol = 1e-4
        k_f = np.flatnonzero(np.abs(r.e[:, j]) < tol)[0]
        t_f = r.t[k_f] - t_r
        # finite time: the bound to |e| = 0, less the time from tol to 0 on the surface
        t_tol = finite_time_bound(tol, BETA, P, Q)
        assert t_s - t_tol - 5 * Ts <= t_f <= t_s + 5 * Ts, (j, t_f, t_s)
        # a linear surface e' = -lam e with the terminal one's slope at e_r takes
        # ln(e_r / tol) / lam to reach tol: over twice as long
        lam = BETA ** (Q / P) * abs(e_r) ** (Q / P - 1)
        assert t_f < 0.5 * np.log(abs(e_r) / tol) / lam
        # and the error keeps converging below tol
        assert np.abs(r.e[k_f:, j]).max() < tol


def test_control_stays_finite_and_bounded_as_e_dot_crosses_zero(run):
    r = run
    de = r.dq_d - r.dq
    for j in range(2):
        # e' starts at 0 (with e != 0) and crosses 0 where the error settles
        assert de[0, j] == 0.0
        crossings = np.flatnonzero(np.diff(np.sign(de[1:, j])) != 0)
        assert crossings.size >= 1
    u = r.u
    assert np.all(np.isfinite(u))
    # |U| <= M beta (q/p) max|e'|^(2-p/q) + K: the non-singular law's own bound
    bound = (np.asarray(MASSES) * BETA * Q / P * np.abs(de).max(axis=0) ** (2 - P / Q)
             + 20.0 * np.asarray(MASSES))
    assert np.all(np.abs(u).max(axis=0) <= bound * (1 + 1e-12))


def test_step_is_finite_and_continuous_at_e_dot_zero():
    arm = TwoLinkArm.paper()
    ctrl = TerminalSMC(nominal=arm).reset(0)
    q = np.array([0.2, -0.3])
    qd = np.array([0.25, -0.35])
    ddqd = np.array([1.0, -2.0])
    taus = []
    for de in (-1e-9, -1e-12, 0.0, 1e-12, 1e-9):
        dq = np.array([0.4, 0.1])
        taus.append(ctrl.step(0.0, q, dq, qd, dq + de, ddqd).copy())
    taus_a = np.array(taus)
    assert np.all(np.isfinite(taus_a))
    np.testing.assert_allclose(taus_a, np.tile(taus_a[2], (5, 1)), rtol=0, atol=1e-3)


def test_sizing_rule_uses_torque_limits_and_reference_speed():
    arm = TwoLinkArm.paper()
    c = build_controller("terminal_smc", arm, 0.002, reference=paper_reference())
    np.testing.assert_allclose(c.K, 0.2 * arm.tau_max)
    v = np.array([1.875, 2.8125])  # max |q_d'| of the paper reference
    np.testing.assert_allclose(c.beta, 20.0 * v ** (7 / 5 - 1), rtol=1e-3)
    assert (c.p, c.q) == (7, 5) and c.boundary_layer == pytest.approx(0.025)
    assert c.nominal is not arm  # its own model
    with pytest.raises(ConfigError) as exc:
        build_controller("terminal_smc", DoubleIntegrator((1.0,), tau_max=np.inf), 0.001)
    assert exc.value.field == "controller.K" and "boundary_layer" in exc.value.allowed
    # given gains need no limits
    build_controller("terminal_smc", DoubleIntegrator((1.0,), tau_max=np.inf), 0.001,
                     K=[5.0], boundary_layer=0.01).reset(0)


@pytest.mark.parametrize(("key", "value"), [
    ("p", 4), ("p", 11), ("q", 0), ("p", 5.0), ("beta", -1.0), ("beta", [1.0, 2.0, 3.0]),
    ("K", -3.0), ("boundary_layer", 0.0), ("n_joints", 0)])
def test_bad_hyperparameters_are_config_errors(key, value):
    kw: dict[str, Any] = {"nominal": TwoLinkArm.paper(), key: value}
    with pytest.raises(ConfigError) as exc:
        TerminalSMC(**kw).reset(0)
    assert exc.value.field == f"terminal_smc.{key}"
