"""Super-twisting SMC (Levant 1993): finite-time convergence of S within the Moreno-Osorio
reaching-time bound, the discretised law, the nominal-model variant, the sizing rule,
and runs from configs on the two-link arm, UR5 and Panda."""

from __future__ import annotations

import math

import numpy as np
import pytest
from toy_plants import DoubleIntegrator

from nsmc.controllers import SMC, build_controller
from nsmc.controllers.super_twisting import SuperTwisting, super_twisting_gains
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm
from nsmc.sim import SimOptions, simulate
from nsmc.trajectories import Sinusoid, paper_reference, reference_bounds

ARM = TwoLinkArm.paper()


# --- the Moreno-Osorio reaching-time bound ------------------------------------------------
def _worst_decay(P: np.ndarray, k1: float, k2: float, delta: float, n: int) -> float:
    """q > 0 such that |zeta_1| V' <= -q |zeta|^2 for every perturbation |rho| <= delta,
    V = zeta' P zeta, zeta = (|x1|^(1/2) sign x1, x2) (n angles of the unit circle)."""
    th = np.linspace(0.0, np.pi, n)
    Z = np.stack([np.cos(th), np.sin(th)])
    A = np.array([[-0.5 * k1, 0.5], [-k2, 0.0]])
    w = (np.einsum("it,ij,jt->t", Z, A.T @ P + P @ A, Z)
         + 2.0 * delta * np.abs(Z[0]) * np.abs(P[:, 1] @ Z))
    return float(-w.max())


def moreno_osorio_bound(k1: float, k2: float, delta: float, x1: float, x2: float) -> float:
    """T <= 2 V(x0)^(1/2) / gamma, gamma = q lambda_min(P)^(1/2) / lambda_max(P), for the
    super-twisting system x1' = -k1 |x1|^(1/2) sign x1 + x2, x2' = -k2 sign x1 + rho,
    |rho| <= delta (Moreno & Osorio 2012: a quadratic strict Lyapunov function in
    zeta); the best bound over a grid of P = [[p1, p3], [p3, 1]]."""
    z0 = np.array([math.sqrt(abs(x1)) * math.copysign(1.0, x1), x2])

    def bound(P: np.ndarray, q: float) -> float:
        lam = np.linalg.eigvalsh(P)
        return 2.0 * math.sqrt(z0 @ P @ z0) / (q * math.sqrt(lam[0]) / lam[1])

    best, best_P = math.inf, None
    for p1 in np.logspace(-1, 3, 41):
        for r in np.linspace(-0.99, 0.99, 41):
            P = np.array([[p1, r * math.sqrt(p1)], [r * math.sqrt(p1), 1.0]])
            q = _worst_decay(P, k1, k2, delta, 2001)
            if q > 0 and bound(P, q) < best:
                best, best_P = bound(P, q), P
    assert best_P is not None, "no quadratic Lyapunov function on the grid"
    q = _worst_decay(best_P, k1, k2, delta, 400001)  # the chosen P, finely checked
    assert q > 0
    return bound(best_P, q)


def test_sliding_variable_reaches_zero_within_the_moreno_osorio_bound():
    """On J q'' = tau + d(t) with S = e' (q_d = 0), S obeys exactly the super-twisting
    system with rho = -d'/J; |d'| <= L. S must reach |S| <= 1e-5 (sampling leaves
    O(Ts^2) there) no later than the Moreno-Osorio bound and stay there."""
    J, A, w = 1.0, 2.0, 2.0
    L = A * w / J  # |rho| = |d'| / J <= A w / J
    k1, k2 = 3.0 * math.sqrt(L), 3.0 * L  # within the quadratic-Lyapunov conditions
    Ts = 1e-4
    ctrl = SuperTwisting(n_joints=1, Ts=Ts, G=[[0.0, 1.0]], k1=J * k1, k2=J * k2)
    plant = DoubleIntegrator(J)
    opts = SimOptions(Ts=Ts, substeps=1, disturbance=lambda t: A * math.sin(w * t))
    r = simulate(plant, ctrl, Sinusoid(amplitude=(0.0,), frequency=(0.0,)), 4.0,
                 options=opts, q0=[0.0], dq0=[1.0], engine="python")
    assert r.success, r.message
    S = r.diagnostics["S"][:, 0]
    assert S[0] == -1.0  # S = q_d' - q' = -1, x2(0) = -(v + d)(0) = 0
    T_bound = moreno_osorio_bound(k1, k2, L, S[0], 0.0)
    tol = 1e-5
    outside = np.flatnonzero(np.abs(S) > tol)
    t_reach = r.t[outside[-1] + 1]
    assert t_reach <= T_bound, (t_reach, T_bound)
    print(f"reaching time {t_reach:.4f} s, Moreno-Osorio bound {T_bound:.2f} s")
    assert t_reach < 2.0  # finite, and well inside the run: it stays there for 2 s
    assert np.abs(S[r.t >= t_reach]).max() <= tol
    # the integral term has taken up the disturbance: v = -d within a few k2 Ts
    v = r.u[:, 0] - k1 * J * np.sqrt(np.abs(S)) * np.sign(S)
    late = r.t >= t_reach + 0.5
    d = A * np.sin(w * r.t[late])
    assert np.abs(v[late] + d).max() <= 5.0 * J * k2 * Ts


def test_levant_gains_also_converge_on_the_double_integrator():
    """The common choice k1 = 1.5 L^(1/2), k2 = 1.1 L (outside what the quadratic
    functions prove) converges in finite time too."""
    L, Ts = 4.0, 1e-4
    ctrl = SuperTwisting(n_joints=1, Ts=Ts, G=[[0.0, 1.0]], k1=1.5 * math.sqrt(L),
                         k2=1.1 * L)
    opts = SimOptions(Ts=Ts, substeps=1, disturbance=lambda t: 2.0 * math.sin(2.0 * t))
    r = simulate(DoubleIntegrator(), ctrl, Sinusoid(amplitude=(0.0,), frequency=(0.0,)),
                 4.0, options=opts, q0=[0.0], dq0=[1.0], engine="python")
    S = r.diagnostics["S"][:, 0]
    assert np.abs(S[r.t >= 2.0]).max() <= 1e-5


def test_one_sample_of_the_discretised_law():
    """U_c = k1 |S|^(1/2) sign S + v_k, v_{k+1} = v_k + Ts k2 sign S (clamped to
    v_limit); diagnostics S, U_c, G = the surface, K = diag(k1), U_eq = 0."""
    G = np.array([[20.0, 0.0, 1.0, 0.0], [0.0, 5.0, 0.0, 2.0]])
    c = SuperTwisting(Ts=0.01, G=G, k1=[3.0, 2.0], k2=[100.0, 50.0], v_limit=[0.5, 10.0])
    c.reset(0)
    q, dq = np.array([0.1, -0.2]), np.array([0.0, 0.3])
    qd, dqd = np.zeros(2), np.zeros(2)
    S = G @ np.concatenate([qd - q, dqd - dq])
    tau = c.step(0.0, q, dq, qd, dqd, np.zeros(2)).copy()
    assert np.array_equal(c.diagnostics["S"], S)
    np.testing.assert_allclose(tau, [3.0, 2.0] * np.sqrt(np.abs(S)) * np.sign(S), rtol=1e-15)
    np.testing.assert_array_equal(c.diagnostics["U_c"], tau)
    np.testing.assert_array_equal(c.diagnostics["U_eq"], 0.0)
    np.testing.assert_array_equal(c.diagnostics["G"], G)
    np.testing.assert_array_equal(c.diagnostics["K"], np.diag([3.0, 2.0]))
    v = c.get_state()["v"]
    np.testing.assert_allclose(v, np.sign(S) * [0.5, 0.01 * 50.0])  # joint 1 clamped
    tau2 = c.step(0.01, q, dq, qd, dqd, np.zeros(2))
    np.testing.assert_allclose(tau2, tau + v)


def test_nominal_model_adds_the_smc_equivalent_control():
    """With a nominal model: needs_model, U = U_eq + U_c with U_eq that of smc.py."""
    G = np.array([[20.0, 0.0, 1.0, 0.0], [0.0, 20.0, 0.0, 1.0]])
    st = SuperTwisting(G=G, nominal=ARM).reset(0)
    smc = SMC(nominal=ARM, G=G).reset(0)
    assert st.needs_model and st.capabilities.equivalent_control
    assert not SuperTwisting().needs_model
    rng = np.random.default_rng(0)
    for k in range(20):
        x = [rng.uniform(-1, 1, 2) for _ in range(5)]
        tau = st.step(0.002 * k, *x)
        smc.step(0.002 * k, *x)
        assert np.array_equal(st.diagnostics["U_eq"], smc.diagnostics["U_eq"])
        assert np.array_equal(tau, st.diagnostics["U_eq"] + st.diagnostics["U_c"])


def test_sizing_rule_uses_torque_limits_reference_and_sample_time():
    ref = paper_reference()
    c = build_controller("super_twisting", ARM, 0.002, reference=ref)
    b = reference_bounds(ref)
    omega = b.ddq / b.dq
    np.testing.assert_allclose(c.k2, 1.1 * 0.1 * ARM.tau_max * omega)
    np.testing.assert_allclose(c.k1, ARM.tau_max * math.sqrt(0.002 / 0.1))
    np.testing.assert_array_equal(c.v_limit, ARM.tau_max)
    np.testing.assert_array_equal(c.G, np.hstack([20.0 * np.eye(2), np.eye(2)]))
    assert c.nominal is None
    k1, k2 = super_twisting_gains(ARM.tau_max, 0.002, omega)
    assert np.array_equal(c.k1, k1) and np.array_equal(c.k2, k2)
    with_model = build_controller("super_twisting_model", ARM, 0.002, reference=ref,
                                  nominal_scale=0.9)
    assert with_model.needs_model and with_model.nominal is not ARM


def test_sizing_rule_refuses_unlimited_torque():
    plant = DoubleIntegrator()
    plant.tau_max = np.array([np.inf])
    with pytest.raises(ConfigError) as info:
        SuperTwisting.build_for(plant, 0.001)
    assert info.value.field == "plant.tau_max" and "controller.k1, controller.k2" in str(info.value)
    c = SuperTwisting.build_for(plant, 0.001, k1=[1.0], k2=[2.0])
    assert c.v_limit is None
    c.reset(0)


def test_tracks_the_paper_reference_from_its_sizing_rule():
    c = build_controller("super_twisting", ARM, 0.002, reference=paper_reference())
    r = simulate(ARM, c, paper_reference(), 4.0, initial_error=[0.1, 0.1])
    assert r.success and r.params["engine"] == "compiled"
    late = r.t >= 2.0
    assert np.abs(r.e[late]).max() < 5e-3
