"""Controllers in closed loop and behind their interface.

Classical SMC with the true model tracks the paper reference; PD and computed torque
settle on a set-point as their linearised sampled-data closed loops predict, and
within the stiction band Coulomb friction leaves them; NSMC runs are reproducible
from their seed and continue exactly across save/load; every controller passes
``check_controller``; bad hyperparameters raise ConfigError naming the field.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from nsmc.controllers import NSMC, PD, SMC, ComputedTorque, check_controller
from nsmc.controllers.checks import controller_checks
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm
from nsmc.sim import SimOptions, simulate
from nsmc.trajectories import QuinticPointToPoint, paper_reference

ARM = TwoLinkArm.paper()
Q_SET = (0.3, -0.5)  # rad: a set-point with cos q2 != 1, so M(q) is coupled
SET_POINT = QuinticPointToPoint(waypoints=(Q_SET, Q_SET))  # q_d constant, q_d' = q_d'' = 0


def rms(x, axis=0):
    return np.sqrt(np.mean(np.asarray(x) ** 2, axis=axis))


# --------------------------------------------------------------------------------------
# Classical SMC with the true model (14)-(18)
# --------------------------------------------------------------------------------------
def test_smc_sigmoid_with_true_model_tracks_paper_reference():
    ref = paper_reference()
    r = simulate(ARM, SMC(nominal=ARM, switching="sigmoid"), ref, 8.0, initial_error=[0.1, 0.1])
    assert r.success, r.message
    e = r.q_d - r.q
    assert np.allclose(e[0], 0.1)  # the initial error was applied
    after_first_cycle = r.t >= ref.period  # 4 s
    err = rms(e[after_first_cycle])
    assert np.all(err < 1e-3), err  # rad, per joint


# --------------------------------------------------------------------------------------
# PD and computed torque on a set-point
# --------------------------------------------------------------------------------------
def linear_prediction(arm, feedback, x0, Ts, N):
    """Samples x_k = [q - q*, q'] of the closed loop linearised at q*, q' = 0.

    Plant M(q*) q'' + F_v q' = tau (Coriolis is quadratic in q', Coulomb is 0 here),
    discretised exactly under zero-order hold; tau_k = feedback @ x_k.
    """
    M0 = arm.mass_matrix(np.array(Q_SET))
    Minv = np.linalg.inv(M0)
    Fv = np.diag(arm.params.viscous)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [np.zeros((2, 2)), -Minv @ Fv]])
    B = np.vstack([np.zeros((2, 2)), Minv])
    blk = expm(np.block([[A, B], [np.zeros((2, 6))]]) * Ts)
    Phi = blk[:4, :4] + blk[:4, 4:] @ feedback
    xs = np.empty((N, 4))
    xs[0] = x0
    for k in range(1, N):
        xs[k] = Phi @ xs[k - 1]
    return xs


def _set_point_feedback(name, arm):
    M0 = arm.mass_matrix(np.array(Q_SET))
    Fv = np.diag(arm.params.viscous)
    if name == "pd":
        ctrl = PD()
        Kp, Kd = np.diag(ctrl.Kp), np.diag(ctrl.Kd)
        # tau = Kp (q* - q) - Kd q'
        return ctrl, np.hstack([-Kp, -Kd])
    ctrl = ComputedTorque(nominal=arm)
    Kp, Kd = ctrl.Kp * np.eye(2), ctrl.Kd * np.eye(2)
    # tau = M (Kp (q* - q) - Kd q') + C q' + F_v q'
    return ctrl, np.hstack([-M0 @ Kp, -M0 @ Kd + Fv])


@pytest.mark.parametrize("name", ["pd", "computed_torque"])
def test_set_point_follows_linearised_sampled_closed_loop(name):
    arm = ARM.with_params(coulomb=(0.0, 0.0))
    ctrl, F = _set_point_feedback(name, arm)
    e0 = np.array([0.01, -0.01])  # rad: small, so the linearisation holds to O(e0^2)
    duration = 2.0
    r = simulate(arm, ctrl, SET_POINT, duration, initial_error=e0)
    assert r.success, r.message
    x_sim = np.hstack([r.q - np.array(Q_SET), r.dq])
    x_lin = linear_prediction(arm, F, np.concatenate([-e0, [0.0, 0.0]]), 0.002, r.t.size)
    dev = np.max(np.abs(x_sim - x_lin), axis=0)
    # positions within 0.2 % of the initial error, velocities within 0.5 % of their peak
    assert np.all(dev[:2] <= 2e-3 * np.max(np.abs(e0))), dev
    assert np.all(dev[2:] <= 5e-3 * np.max(np.abs(x_lin[:, 2:]), axis=0)), dev
    # and it converges: the prediction is ~0 at the end, so is the simulation
    assert np.all(np.abs(x_lin[-1]) < 1e-9)
    assert np.all(np.abs(r.q_d[-1] - r.q[-1]) < 1e-8), r.q_d[-1] - r.q[-1]


def test_pd_set_point_error_within_coulomb_stiction_bound():
    """With Coulomb friction a PD joint stops where the friction can hold it.

    In the plant's Karnopp model a joint sticks while |q_i'| <= v_s and the net torque
    on it, |Kp_i e_i - (Kd_i + F_v,i) q_i'|, is at most F_c,i; so a settled joint has
    |e_i| <= (F_c,i + (Kd_i + F_v,i) v_s) / Kp_i, which is F_c,i / Kp_i for v_s -> 0.
    """
    ctrl = PD()
    r = simulate(ARM, ctrl, SET_POINT, 6.0, initial_error=[0.1, 0.1])
    assert r.success, r.message
    pr = ARM.params
    Kp, Kd = np.asarray(ctrl.Kp), np.asarray(ctrl.Kd)
    Fc, Fv, vs = np.asarray(pr.coulomb), np.asarray(pr.viscous), pr.stiction_velocity
    bound = (Fc + (Kd + Fv) * vs) / Kp  # rad: 1.05e-3, 2.05e-3
    settled = r.t >= 4.0
    e = np.abs(r.q_d - r.q)[settled]
    assert np.all(e <= bound * (1 + 1e-6)), (e.max(axis=0), bound)
    assert np.all(np.abs(r.dq[settled]) <= vs), np.abs(r.dq[settled]).max(axis=0)
    # friction is what stops it: without Coulomb friction the error would be ~0
    assert np.all(np.abs(r.q_d[0] - r.q[0]) > 10 * bound)


def test_computed_torque_set_point_error_within_coulomb_stiction_bound():
    """The true nominal model feeds F_c sgn(q') forward; a joint sticks while
    |(M (Kp e - Kd q'))_i + F_c,i sgn(q_i')| <= F_c,i, so |(M v)_i| <= 2 F_c,i."""
    ctrl = ComputedTorque(nominal=ARM)
    r = simulate(ARM, ctrl, SET_POINT, 6.0, initial_error=[0.1, 0.1])
    assert r.success, r.message
    settled = r.t >= 4.0
    e = (r.q_d - r.q)[settled]
    v = ctrl.Kp * e - ctrl.Kd * r.dq[settled]
    Mv = np.array([ARM.mass_matrix(q) @ vk for q, vk in zip(r.q[settled], v, strict=True)])
    Fc = np.asarray(ARM.params.coulomb)
    assert np.all(np.abs(Mv) <= 2 * Fc * (1 + 1e-3)), (np.abs(Mv).max(axis=0), 2 * Fc)
    # in rad: well below the 0.1 rad start (the bound above is in N m)
    assert np.all(np.abs(e) < 1e-2)


# --------------------------------------------------------------------------------------
# NSMC: reproducible from its seed; save/load continues a run exactly
# --------------------------------------------------------------------------------------
def _nsmc_run(seed, duration=2.0):
    return simulate(
        ARM,
        NSMC.paper(nn2_increments="rate"),
        paper_reference(),
        duration,
        initial_error=[0.1, 0.1],
        seed=seed,
    )


def test_same_seed_same_run_bit_for_bit():
    a, b = _nsmc_run(11), _nsmc_run(11)
    assert a.success and b.success
    for k in ("q", "dq", "u"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    for k in ("S", "U_eq", "U_c", "G", "K"):
        assert np.array_equal(a.diagnostics[k], b.diagnostics[k]), k


def test_different_seeds_differ_through_nn1_init():
    c1, c2 = NSMC.paper().reset(11), NSMC.paper().reset(12)
    s1, s2 = c1.get_state(), c2.get_state()
    assert not np.array_equal(s1["W_z"], s2["W_z"])
    assert not np.array_equal(s1["W_y"], s2["W_y"])
    assert np.array_equal(s1["G"], s2["G"]) and np.array_equal(s1["K"], s2["K"])
    for s in (s1, s2):  # uniform in [-0.01, 0.01] (Sec. 4.1)
        assert np.max(np.abs(s["W_z"])) <= 0.01 and np.max(np.abs(s["W_y"])) <= 0.01
    a, b = _nsmc_run(11), _nsmc_run(12)
    assert np.max(np.abs(a.u - b.u)) > 0.0
    assert np.max(np.abs(a.q - b.q)) > 0.0


def _continuation(tmp_path, Ts, n_half, seed=5):
    """Run 0..T once, and 0..T/2 + save/load + T/2..T; return both."""
    opts = SimOptions(Ts=Ts)
    hyper = dict(Ts=Ts, nn2_increments="rate")
    ref = paper_reference()
    T = 2 * n_half * Ts
    full = simulate(
        ARM, NSMC.paper(**hyper), ref, T, options=opts, initial_error=[0.1, 0.1], seed=seed
    )
    first_ctrl = NSMC.paper(**hyper)
    r1 = simulate(ARM, first_ctrl, ref, T / 2, options=opts, initial_error=[0.1, 0.1], seed=seed)
    path = tmp_path / "nsmc_state.npz"
    first_ctrl.save_state(path)
    resumed = NSMC.paper(**hyper)
    resumed.load_state(path)
    for k, v in first_ctrl.get_state().items():
        assert np.array_equal(resumed.get_state()[k], v), k
    r2 = simulate(
        ARM,
        resumed,
        ref,
        T / 2,
        options=opts,
        t0=T / 2,
        q0=r1.x_final[:2],
        dq0=r1.x_final[2:],
        reset=False,
    )
    assert full.success and r1.success and r2.success
    assert r1.t.size == r2.t.size == n_half and full.t.size == 2 * n_half
    return full, r1, r2


def _assert_continues_exactly(full, r1, r2):
    for k in ("q", "dq", "u"):
        joined = np.concatenate([getattr(r1, k), getattr(r2, k)])
        assert np.array_equal(joined, getattr(full, k)), (
            k,
            np.max(np.abs(joined - getattr(full, k))),
        )
    for k in ("G", "K", "U_eq"):
        joined = np.concatenate([r1.diagnostics[k], r2.diagnostics[k]])
        assert np.array_equal(joined, full.diagnostics[k]), k
    assert np.array_equal(r2.x_final, full.x_final)


def test_save_load_continues_exactly_on_a_binary_sample_grid(tmp_path):
    """Ts = 2^-9 s: t0 + k Ts and (k0 + k) Ts are the same double, so the reference
    is sampled identically and the controller's save/load alone is under test."""
    Ts = 2.0**-9
    full, r1, r2 = _continuation(tmp_path, Ts, 512)
    assert np.array_equal(np.concatenate([r1.t, r2.t]), full.t)
    _assert_continues_exactly(full, r1, r2)


def test_save_load_continues_exactly_at_paper_sample_time(tmp_path):
    full, r1, r2 = _continuation(tmp_path, 0.002, 500)
    _assert_continues_exactly(full, r1, r2)
    assert np.array_equal(np.concatenate([r1.t, r2.t]), full.t)


# --------------------------------------------------------------------------------------
# The interface: check_controller over every controller; NSMC needs no model
# --------------------------------------------------------------------------------------
def test_check_controller(controller_case):
    check_controller(controller_case())


@pytest.mark.parametrize("check", [c for _, c in controller_checks()],
                         ids=[n for n, _ in controller_checks()])
def test_conformance(controller_case, check):
    """Each named check on each controller, so a failure says which property broke."""
    check(controller_case())


def test_for_joints_builds_a_3_joint_controller():
    ctrl = NSMC.for_joints(3, U_max=[50, 50, 20]).reset(0)
    st = ctrl.get_state()
    assert st["G"].shape == (3, 6) and st["K"].shape == (3, 3)
    assert st["W_z"].shape == (24, 13) and st["W_y"].shape == (3, 25)  # 4n hidden
    np.testing.assert_allclose(np.diag(st["K"]), 0.8 * np.array([50.0, 50.0, 20.0]))


class _AllocatingPD(PD):
    def step(self, t, q, dq, qd, dqd, ddqd):
        return super().step(t, q, dq, qd, dqd, ddqd).copy()


class _InputWritingPD(PD):
    def step(self, t, q, dq, qd, dqd, ddqd):
        tau = super().step(t, q, dq, qd, dqd, ddqd)
        q[0] = 0.0
        return tau


@pytest.mark.parametrize(
    "bad, reason", [(_AllocatingPD, "allocated"), (_InputWritingPD, "modified its inputs")]
)
def test_check_controller_rejects_a_broken_controller(bad, reason):
    with pytest.raises(AssertionError, match=reason):
        check_controller(bad())


def test_nsmc_paper_is_almost_model_free():
    """C3: NSMC is given no model of the arm, and runs on one it has never seen."""
    ctrl = NSMC.paper()
    assert not ctrl.needs_model
    params = ctrl.get_params()
    assert not any("nominal" in k or "model" in k for k in params), sorted(params)
    assert all(not hasattr(v, "mass_matrix") for v in params.values())
    plant = ARM.with_payload(1.0)  # the controller was built before the plant existed
    for engine in ("compiled", "python"):
        r = simulate(plant, ctrl, paper_reference(), 0.5, initial_error=[0.1, 0.1], engine=engine)
        assert r.success, (engine, r.message)
        assert np.all(np.isfinite(r.u)) and np.all(np.isfinite(r.q))
        assert r.params["engine"] == engine


# --------------------------------------------------------------------------------------
# Invalid hyperparameters: ConfigError naming the field (raised when built)
# --------------------------------------------------------------------------------------
BAD = [
    (lambda: NSMC(G_init=((200.0, 0.0, 1.0, 0.0), (0.0, 20.0, 0.0, 1.0))), "nsmc.G_init"),
    (lambda: NSMC(K_init=((600.0, 0.0), (0.0, 135.0))), "nsmc.K_init"),
    (lambda: NSMC(K_init=np.eye(3)), "nsmc.K_init"),
    (lambda: NSMC(G_min=np.zeros((2, 3))), "nsmc.G_min"),
    (lambda: NSMC(U_max=(500.0, 200.0, 100.0)), "nsmc.U_max"),
    (lambda: NSMC(gammas=(10.0, 1.0, 0.5)), "nsmc.gammas"),
    (lambda: NSMC(gammas=(10.0, -1.0, 0.5, 1e-4)), "nsmc.gammas"),
    (lambda: NSMC(K_min=((600.0, -1.0), (-1.0, 1.0))), "nsmc.K_min"),
    (lambda: NSMC(nn2_increments="per_step"), "nsmc.nn2_increments"),
    (lambda: NSMC(nn1_derivative="approximate"), "nsmc.nn1_derivative"),
    (lambda: NSMC(integral="simpson"), "nsmc.integral"),
    (lambda: NSMC(boundary_layer=0.0), "nsmc.boundary_layer"),
    (lambda: NSMC(Ts=-0.002), "nsmc.Ts"),
    (lambda: SMC(nominal=ARM, switching="tanh"), "smc.switching"),
    (lambda: SMC(nominal=ARM, G=((20.0, 0.0, 1.0, 0.5), (0.0, 20.0, 0.0, 1.0))), "smc.G"),
    (lambda: ComputedTorque(nominal=None), "computed_torque.nominal"),
    (lambda: PD(Kp=(1.0, 2.0, 3.0)), "pd.Kp"),
]


@pytest.mark.parametrize("make, field", BAD, ids=[f for _, f in BAD])
def test_invalid_hyperparameters_raise_config_error(make, field):
    ctrl = make()  # stored as given; validated when built
    with pytest.raises(ConfigError) as info:
        ctrl.reset(0)
    assert info.value.field == field
    assert field in str(info.value)


def test_simulate_reports_an_invalid_controller_before_running():
    with pytest.raises(ConfigError) as info:
        simulate(ARM, NSMC(nn2_increments="per_step"), paper_reference(), 0.1)
    assert info.value.field == "nsmc.nn2_increments"
