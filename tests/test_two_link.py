"""Physical identities and parameter handling of the analytic two-link arm (43)."""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.errors import ConfigError
from nsmc.plants import Link, TwoLinkArm, TwoLinkArmParams, check_plant, rk4_step
from nsmc.plants.two_link import TAU_MAX_OFFSET, arm_rk4_step, arm_tau_max

RNG_SEED = 20000


def _frictionless() -> TwoLinkArm:
    return TwoLinkArm.paper().with_params(coulomb=(0.0, 0.0), viscous=(0.0, 0.0))


def _integrate(arm: TwoLinkArm, x0: np.ndarray, tau: np.ndarray, T: float, h: float):
    """x(T) by n = T / h compiled RK4 steps with tau held."""
    x = np.array(x0, dtype=float)
    n = int(round(T / h))
    assert abs(n * h - T) < 1e-12
    for _ in range(n):
        arm_rk4_step(arm.p, x, tau, h)
    return x


# --- inertia matrix and Coriolis -----------------------------------------------------
def test_mass_matrix_symmetric_positive_definite():
    arm = TwoLinkArm.paper()
    pr = arm.params
    rng = np.random.default_rng(RNG_SEED)
    qs = rng.uniform(-4 * np.pi, 4 * np.pi, size=(2000, 2))
    qs[:4] = [[0, 0], [0, np.pi], [1, np.pi / 2], [-2, -np.pi]]  # cos q2 = 1, -1, 0, -1
    lam_min = np.inf
    for q in qs:
        M = arm.mass_matrix(q)
        assert np.array_equal(M, M.T)
        lam = np.linalg.eigvalsh(M)
        lam_min = min(lam_min, lam[0])
        # det M = p2 (p1 - p2) - p3^2 cos^2 q2: the closed form the validation relies on
        det = pr.p2 * (pr.p1 - pr.p2) - (pr.p3 * np.cos(q[1])) ** 2
        assert np.linalg.det(M) == pytest.approx(det, rel=1e-12)
        # M depends on q2 only (no gravity, revolute base joint)
        np.testing.assert_allclose(arm.mass_matrix([q[0] + 1.234, q[1]]), M, rtol=0, atol=1e-15)
    # smallest eigenvalue over q2 is attained at cos q2 = +-1; it must stay clearly > 0
    assert lam_min > 0.01


def test_mdot_minus_2c_is_skew_symmetric():
    arm = TwoLinkArm.paper()
    rng = np.random.default_rng(RNG_SEED + 1)
    eps = 1e-5
    p3 = arm.params.p3
    worst = largest = 0.0
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 2)
        dq = rng.uniform(-5.0, 5.0, 2)
        # M' along the motion by central finite difference: O(eps^2) truncation
        Mdot = (arm.mass_matrix(q + eps * dq) - arm.mass_matrix(q - eps * dq)) / (2 * eps)
        N = Mdot - 2.0 * arm.coriolis(q, dq)
        scale = p3 * np.abs(dq).max()  # the size of C's entries
        worst = max(worst, np.abs(N + N.T).max() / scale)
        v = rng.standard_normal(2)
        assert abs(v @ N @ v) <= 1e-8 * scale * (v @ v)
        largest = max(largest, np.abs(N).max() / scale)
    assert worst < 1e-8, worst
    assert largest > 0.5  # N itself is far from zero: the identity is not vacuous


def test_bias_is_coriolis_times_velocity_plus_friction():
    for model in ("karnopp", "smooth"):
        arm = TwoLinkArm.paper().with_params(friction_model=model)
        rng = np.random.default_rng(RNG_SEED + 2)
        for _ in range(50):
            q, dq = rng.uniform(-3, 3, 2), rng.uniform(-4, 4, 2)
            expected = arm.coriolis(q, dq) @ dq + arm.friction(dq)
            np.testing.assert_allclose(arm.bias(q, dq), expected, rtol=1e-13, atol=1e-12)


# --- integration ---------------------------------------------------------------------
def test_energy_conserved_without_friction_and_torque():
    arm = _frictionless()
    x = np.array([0.3, -0.7, 2.0, -3.0])
    E0 = arm.energy(x[:2], x[2:])
    tau = np.zeros(2)
    h = 5e-4
    worst = 0.0
    q2_range = [x[1], x[1]]
    for _ in range(int(round(10.0 / h))):  # 10 s
        arm_rk4_step(arm.p, x, tau, h)
        worst = max(worst, abs(arm.energy(x[:2], x[2:]) - E0) / E0)
        q2_range = [min(q2_range[0], x[1]), max(q2_range[1], x[1])]
    assert worst < 1e-6, worst
    # the motion is not trivial: the elbow swings through a wide range, so M(q) varies
    assert q2_range[1] - q2_range[0] > 1.0


def test_energy_drift_falls_as_dt_to_the_fourth():
    """At 0.5 ms the drift sits at round-off; at coarser steps it shows RK4's order."""
    arm = _frictionless()
    drift = []
    for h in (8e-3, 4e-3, 2e-3):
        x = np.array([0.3, -0.7, 2.0, -3.0])
        E0 = arm.energy(x[:2], x[2:])
        worst = 0.0
        for _ in range(int(round(10.0 / h))):
            arm_rk4_step(arm.p, x, np.zeros(2), h)
            worst = max(worst, abs(arm.energy(x[:2], x[2:]) - E0) / E0)
        drift.append(worst)
    orders = [np.log2(drift[i] / drift[i + 1]) for i in range(2)]
    for p in orders:
        assert 3.7 <= p <= 4.3, (drift, orders)


def test_power_balance_with_friction_and_torque():
    """dE/dt = q'^T (tau - f(q')): energy change over one short step matches the power."""
    arm = TwoLinkArm.paper().with_params(friction_model="smooth", smooth_velocity=0.2)
    rng = np.random.default_rng(RNG_SEED + 3)
    h = 1e-4
    for _ in range(20):
        q, dq = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)
        tau = rng.uniform(-20, 20, 2)
        q1, dq1 = arm.advance(q, dq, tau, h)
        dE = arm.energy(q1, dq1) - arm.energy(q, dq)
        # trapezoidal power over the step: second-order accurate in h
        P0 = dq @ (tau - arm.friction(dq))
        P1 = dq1 @ (tau - arm.friction(dq1))
        assert dE == pytest.approx(0.5 * h * (P0 + P1), rel=1e-5, abs=1e-9)


@pytest.mark.parametrize("case", ["frictionless", "smooth"])
def test_rk4_global_error_is_fourth_order(case):
    if case == "frictionless":
        arm, tau = _frictionless(), np.zeros(2)
    else:
        arm = TwoLinkArm.paper().with_params(friction_model="smooth", smooth_velocity=0.2)
        tau = np.array([20.0, -3.0])
    x0 = np.array([0.3, -0.7, 2.0, -3.0])
    T = 1.0
    x_ref = _integrate(arm, x0, tau, T, 0.02 / 32)
    hs = (0.02, 0.01, 0.005)
    err = [np.abs(_integrate(arm, x0, tau, T, h) - x_ref).max() for h in hs]
    orders = [np.log2(err[i] / err[i + 1]) for i in range(len(hs) - 1)]
    for p in orders:
        assert 3.7 <= p <= 4.3, (err, orders)


def test_compiled_rk4_matches_generic_rk4():
    arm = TwoLinkArm.paper().with_params(friction_model="smooth")
    rng = np.random.default_rng(RNG_SEED + 4)
    for _ in range(20):
        q, dq, tau = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2), rng.uniform(-50, 50, 2)
        qa, dqa = arm.advance(q, dq, tau, 1e-3)
        qb, dqb = rk4_step(arm, q, dq, tau, 1e-3)
        np.testing.assert_allclose(qa, qb, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(dqa, dqb, rtol=1e-13, atol=1e-13)


def test_check_plant_passes():
    for model in ("karnopp", "smooth"):
        check_plant(TwoLinkArm.paper().with_params(friction_model=model))


# --- inverse and forward dynamics ----------------------------------------------------
@pytest.mark.parametrize("model", ["smooth", "karnopp"])
def test_inverse_dynamics_inverts_forward_dynamics(model):
    arm = TwoLinkArm.paper().with_params(friction_model=model)
    band = arm.params.stiction_velocity
    rng = np.random.default_rng(RNG_SEED + 5)
    for _ in range(500):
        q = rng.uniform(-np.pi, np.pi, 2)
        dq = rng.uniform(-5, 5, 2)
        if model == "karnopp":  # outside the stiction band the friction is kinetic
            dq = np.where(np.abs(dq) <= 10 * band, np.sign(dq + 1e-300) * 0.1, dq)
        tau = rng.uniform(-1, 1, 2) * arm.tau_max
        ddq = arm.forward_dynamics(q, dq, tau)
        np.testing.assert_allclose(arm.inverse_dynamics(q, dq, ddq), tau, rtol=0, atol=1e-10)
        ddq_any = rng.uniform(-50, 50, 2)
        np.testing.assert_allclose(
            arm.forward_dynamics(q, dq, arm.inverse_dynamics(q, dq, ddq_any)), ddq_any,
            rtol=1e-12, atol=1e-10)


def test_karnopp_stiction_holds_below_breakaway_and_releases_above():
    arm = TwoLinkArm.paper()
    Fc = np.array(arm.params.coulomb)
    rng = np.random.default_rng(RNG_SEED + 6)
    zero = np.zeros(2)
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 2)
        tau = rng.uniform(-0.99, 0.99, 2) * Fc  # |net torque| < F_c on both joints
        assert np.array_equal(arm.forward_dynamics(q, zero, tau), zero)
        # held over many integration steps: the state does not move at all
        qk, dqk = q.copy(), zero.copy()
        for _ in range(50):
            qk, dqk = arm.advance(qk, dqk, tau, 1e-3)
        assert np.array_equal(qk, q) and np.array_equal(dqk, zero)

    # above breakaway on joint i only: only F_c is subtracted, M ddq = tau - F_c sign(tau)
    q = np.array([0.2, 0.9])
    for i in range(2):
        for sgn in (1.0, -1.0):
            tau = np.zeros(2)
            tau[i] = sgn * (Fc[i] + 0.5)
            ddq = arm.forward_dynamics(q, zero, tau)
            net = np.zeros(2)
            net[i] = sgn * 0.5
            np.testing.assert_allclose(ddq, np.linalg.solve(arm.mass_matrix(q), net),
                                       rtol=1e-12, atol=1e-14)
            qk, dqk = q.copy(), zero.copy()
            for _ in range(100):  # 0.1 s
                qk, dqk = arm.advance(qk, dqk, tau, 1e-3)
            assert sgn * dqk[i] > 10 * arm.params.stiction_velocity  # it broke away
            assert sgn * (qk[i] - q[i]) > 0


def test_karnopp_friction_outside_band_is_kinetic():
    arm = TwoLinkArm.paper()
    Fc, Fv = np.array(arm.params.coulomb), np.array(arm.params.viscous)
    dq = np.array([0.3, -0.02])
    np.testing.assert_allclose(arm.friction(dq), Fv * dq + Fc * np.sign(dq), rtol=1e-15)
    smooth = arm.with_params(friction_model="smooth")
    v_s = smooth.params.smooth_velocity
    np.testing.assert_allclose(smooth.friction(dq), Fv * dq + Fc * np.tanh(dq / v_s),
                               rtol=1e-14)


# --- physical parameters -------------------------------------------------------------
LINK1 = Link(mass=8.0, length=0.36, com=0.15, inertia=0.12)
LINK2 = Link(mass=2.5, length=0.24, com=0.11, inertia=0.015)


def _mass_matrix_from_jacobians(links, payload, q):
    """M(q) = sum m J_v^T J_v + I J_w^T J_w over links and a tip point mass, built from
    the planar kinematics independently of the p1..p3 formulas."""
    (m1, l1, c1, i1), (m2, l2, c2, i2) = links
    q1, q12 = q[0], q[0] + q[1]
    # Jacobians of the centres of mass (x, y) with respect to (q1, q2)
    Jc1 = np.array([[-c1 * np.sin(q1), 0.0], [c1 * np.cos(q1), 0.0]])
    Jc2 = np.array([[-l1 * np.sin(q1) - c2 * np.sin(q12), -c2 * np.sin(q12)],
                    [l1 * np.cos(q1) + c2 * np.cos(q12), c2 * np.cos(q12)]])
    Jtip = np.array([[-l1 * np.sin(q1) - l2 * np.sin(q12), -l2 * np.sin(q12)],
                     [l1 * np.cos(q1) + l2 * np.cos(q12), l2 * np.cos(q12)]])
    Jw1, Jw2 = np.array([[1.0, 0.0]]), np.array([[1.0, 1.0]])
    return (m1 * Jc1.T @ Jc1 + i1 * Jw1.T @ Jw1 + m2 * Jc2.T @ Jc2 + i2 * Jw2.T @ Jw2
            + payload * Jtip.T @ Jtip)


def test_from_physical_matches_kinematic_mass_matrix():
    links = [(k.mass, k.length, k.com, k.inertia) for k in (LINK1, LINK2)]
    rng = np.random.default_rng(RNG_SEED + 7)
    for payload in (0.0, 2.0):
        arm = TwoLinkArm(TwoLinkArmParams.from_physical(LINK1, LINK2, payload=payload))
        for q in rng.uniform(-np.pi, np.pi, size=(50, 2)):
            np.testing.assert_allclose(arm.mass_matrix(q),
                                       _mass_matrix_from_jacobians(links, payload, q),
                                       rtol=1e-12, atol=1e-14)


def test_payload_paths_agree_and_match_point_mass():
    a = TwoLinkArmParams.from_physical(LINK1, LINK2).with_payload(2.0)
    b = TwoLinkArmParams.from_physical(LINK1, LINK2, payload=2.0)
    assert a == b and a.payload == 2.0
    # a tip payload is the same as a point mass at the end of link 2
    point2 = Link(mass=LINK2.mass + 2.0, length=LINK2.length,
                  com=(LINK2.mass * LINK2.com + 2.0 * LINK2.length) / (LINK2.mass + 2.0),
                  inertia=LINK2.inertia + LINK2.mass * 2.0 / (LINK2.mass + 2.0)
                  * (LINK2.length - LINK2.com) ** 2)  # parallel axis about the joint COM
    c = TwoLinkArmParams.from_physical(LINK1, point2)
    for name in ("p1", "p2", "p3"):
        assert getattr(a, name) == pytest.approx(getattr(c, name), rel=1e-12)
    # and removing it restores the bare arm
    bare = TwoLinkArmParams.from_physical(LINK1, LINK2)
    back = a.with_payload(-2.0)
    for name in ("p1", "p2", "p3"):
        assert getattr(back, name) == pytest.approx(getattr(bare, name), rel=1e-14)
    assert back.payload == pytest.approx(0.0, abs=1e-15)


def test_payload_raises_tip_inertia():
    arm = TwoLinkArm.paper()
    mp = 1.5
    loaded = arm.with_payload(mp)
    l1, l2 = arm.params.l1, arm.params.l2
    for q2 in (0.0, np.pi / 2, np.pi, 2.1):
        dM = loaded.mass_matrix([0.0, q2]) - arm.mass_matrix([0.0, q2])
        # elbow: m_p l2^2; base: m_p |tip radius|^2 = m_p (l1^2 + l2^2 + 2 l1 l2 cos q2)
        assert dM[1, 1] == pytest.approx(mp * l2**2, rel=1e-12)
        assert dM[0, 0] == pytest.approx(mp * (l1**2 + l2**2 + 2 * l1 * l2 * np.cos(q2)),
                                         rel=1e-12, abs=1e-15)
        assert dM[0, 1] == pytest.approx(mp * (l2**2 + l1 * l2 * np.cos(q2)), rel=1e-12,
                                         abs=1e-15)
        assert np.all(np.linalg.eigvalsh(dM) >= -1e-15)  # the payload only adds inertia
    # the same torque accelerates the loaded arm less (in the M-norm sense)
    tau = np.array([10.0, 2.0])
    q, dq = np.array([0.1, 0.7]), np.zeros(2)
    a0 = arm.with_params(coulomb=(0, 0)).forward_dynamics(q, dq, tau)
    a1 = loaded.with_params(coulomb=(0, 0)).forward_dynamics(q, dq, tau)
    assert tau @ a1 < tau @ a0


def test_torque_limits_in_the_parameter_vector():
    """The public names for the kernels' torque-limit entries: a view into p (compiled
    code reads the limits without a copy)."""
    arm = TwoLinkArm(TwoLinkArmParams(tau_max=(321.0, 123.0)))
    np.testing.assert_array_equal(arm.p[TAU_MAX_OFFSET:TAU_MAX_OFFSET + 2], (321.0, 123.0))
    view = arm_tau_max(arm.p)
    np.testing.assert_array_equal(view, arm.tau_max)
    assert np.shares_memory(view, arm.p)


def test_params_dict_round_trip():
    p = TwoLinkArmParams.from_physical(LINK1, LINK2, payload=0.5, friction_model="smooth")
    assert TwoLinkArmParams.from_dict(p.to_dict()) == p


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"p1": -1.0}, "arm.p1"),
        ({"p2": 0.0}, "arm.p2"),
        ({"p3": float("nan")}, "arm.p3"),
        ({"l1": 0.0}, "arm.l1"),
        ({"p3": 1.0}, "arm.p1..p4"),  # p2 (p1 - p2) <= p3^2: M not positive definite
        ({"p4": 0.8}, "arm.p1..p4"),  # p2 (p1 - p2) <= p3^2 + p4^2
        ({"p4": float("nan")}, "arm.p4"),
        ({"gravity": (0.0, -9.81, 0.0)}, "arm.gravity"),
        ({"gravity": (float("inf"), 0.0)}, "arm.gravity"),
        ({"mass_moment1": (float("nan"), 0.0)}, "arm.mass_moment1"),
        ({"mass_moment2": (1.0,)}, "arm.mass_moment2"),
        ({"viscous": (-1.0, 0.0)}, "arm.viscous"),
        ({"coulomb": (1.0,)}, "arm.coulomb"),
        ({"coulomb": (float("inf"), 1.0)}, "arm.coulomb"),
        ({"tau_max": (100.0, 0.0)}, "arm.tau_max"),
        ({"friction_model": "stribeck"}, "arm.friction_model"),
        ({"stiction_velocity": 0.0}, "arm.stiction_velocity"),
        ({"smooth_velocity": -1e-3}, "arm.smooth_velocity"),
    ],
)
def test_invalid_params_raise_config_error(changes, field):
    with pytest.raises(ConfigError) as exc:
        TwoLinkArm.paper().with_params(**changes)
    assert exc.value.field == field
    assert field in str(exc.value)


def test_invalid_payload_raises_config_error():
    arm = TwoLinkArm.paper()
    with pytest.raises(ConfigError) as exc:
        arm.with_payload(float("nan"))
    assert exc.value.field == "payload"
    with pytest.raises(ConfigError) as exc:
        arm.with_payload(1.0).params.with_payload(-1.5)
    assert exc.value.field == "payload"


# --- the off-axis centre of mass (p4) and gravity in the arm's plane --------------------
def _vertical(**changes) -> TwoLinkArm:
    """An arm with every optional term: p4, gravity along an oblique in-plane direction,
    friction (Karnopp unless changed)."""
    params = TwoLinkArmParams.from_physical(
        Link(1.7, 0.4, 0.15, 0.03, com_angle=0.2), Link(0.9, 0.3, 0.12, 0.01, com_angle=-0.5),
        gravity=(3.0, -9.0), viscous=(0.4, 0.1), coulomb=(0.5, 0.2))
    return TwoLinkArm(params).with_params(**changes)


def test_defaults_leave_the_new_terms_off():
    arm = TwoLinkArm.paper()
    assert arm.params.p4 == 0.0 and not arm.params.has_gravity
    np.testing.assert_array_equal(arm.gravity([0.3, -1.0]), [0.0, 0.0])
    # the flag that skips them in the kernels
    assert arm.p[13] == 0.0 and _vertical().p[13] == 1.0


def test_mass_matrix_with_p4_is_positive_definite_and_its_det_is_closed_form():
    arm = _vertical()
    pr = arm.params
    for q2 in np.linspace(-np.pi, np.pi, 721):
        M = arm.mass_matrix([0.0, q2])
        det = pr.p2 * (pr.p1 - pr.p2) - (pr.p3 * np.cos(q2) + pr.p4 * np.sin(q2)) ** 2
        assert np.linalg.det(M) == pytest.approx(det, rel=1e-12)
        assert np.linalg.eigvalsh(M)[0] > 0


def test_mdot_minus_2c_is_skew_symmetric_with_p4():
    arm = _vertical()
    rng = np.random.default_rng(RNG_SEED + 40)
    eps = 1e-5
    for _ in range(100):
        q, dq = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5.0, 5.0, 2)
        Mdot = (arm.mass_matrix(q + eps * dq) - arm.mass_matrix(q - eps * dq)) / (2 * eps)
        N = Mdot - 2.0 * arm.coriolis(q, dq)
        assert np.abs(N + N.T).max() < 1e-8 * (1 + np.abs(N).max())


@pytest.mark.parametrize("model", ["smooth", "karnopp"])
def test_gravity_arm_kernels_agree(model):
    """bias = C q' + f + g; inverse and forward dynamics invert each other; the compiled
    RK4 equals the generic one; the conformance checks pass."""
    arm = _vertical(friction_model=model)
    check_plant(arm)
    rng = np.random.default_rng(RNG_SEED + 41)
    for _ in range(100):
        q, dq = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
        dq = np.where(np.abs(dq) < 0.1, 0.1, dq)  # clear of the stiction band
        np.testing.assert_allclose(
            arm.bias(q, dq), arm.coriolis(q, dq) @ dq + arm.friction(dq) + arm.gravity(q),
            rtol=1e-13, atol=1e-13)
        ddq = rng.uniform(-20, 20, 2)
        tau = arm.inverse_dynamics(q, dq, ddq)
        np.testing.assert_allclose(arm.forward_dynamics(q, dq, tau), ddq, rtol=1e-12,
                                   atol=1e-10)
        qa, dqa = arm.advance(q, dq, tau, 1e-3)
        qb, dqb = rk4_step(arm, q, dq, tau, 1e-3)
        np.testing.assert_allclose(qa, qb, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(dqa, dqb, rtol=1e-13, atol=1e-13)


def test_stiction_holds_a_joint_against_gravity_below_breakaway():
    """The Karnopp band opposes the net torque, gravity included: at rest, with tau
    balancing gravity up to less than F_c, the joint stays at rest."""
    arm = _vertical(coulomb=(2.0, 1.0))
    q = np.array([0.4, -0.8])
    off = np.array([1.5, 0.7])  # below the breakaway levels (2.0, 1.0)
    ddq = arm.forward_dynamics(q, np.zeros(2), arm.gravity(q) + off)
    np.testing.assert_allclose(ddq, 0.0, atol=1e-12)
    moving = arm.forward_dynamics(q, np.zeros(2), arm.gravity(q) + 2 * off)
    assert np.all(np.abs(moving) > 0.1)


def test_from_physical_with_com_angle():
    l1, m2, lc2, d2 = 0.4, 0.9, 0.12, -0.5
    pr = _vertical().params
    assert pr.p3 == pytest.approx(m2 * l1 * lc2 * np.cos(d2), rel=1e-15)
    assert pr.p4 == pytest.approx(-m2 * l1 * lc2 * np.sin(d2), rel=1e-15)
    assert pr.mass_moment2 == pytest.approx((m2 * lc2 * np.cos(d2), m2 * lc2 * np.sin(d2)))
    # on-axis centres of mass: p3 and p4 exactly as before the angle existed
    flat = TwoLinkArmParams.from_physical(Link(1.0, 0.4, 0.2, 0.01), Link(0.5, 0.3, 0.1, 0.01))
    assert flat.p3 == 0.5 * 0.4 * 0.1 and flat.p4 == 0.0 and not flat.has_gravity
