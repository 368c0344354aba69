"""Metrics on synthetic signals whose values are known in closed form, plus cross-checks."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal as sps

from nsmc import metrics as mt
from nsmc.controllers import SMC
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm
from nsmc.sim import simulate
from nsmc.sim.result import SimulationResult
from nsmc.trajectories import paper_reference

TS = 1e-3


def make_result(t, *, e=None, de=None, u=None, u_cmd=None, S=None, q=None, dq=None,
                q_d=None, dq_d=None, ddq_d=None, diagnostics=None, Ts=None):
    """A hand-built result: any signal not given is zero; e = q_d - q with q = 0."""
    t = np.asarray(t, float)
    N = t.size
    m = 2
    z = np.zeros((N, m))
    if e is not None:
        q_d = np.asarray(e, float)
        q = z.copy() if q is None else q
    if de is not None:
        dq_d = np.asarray(de, float)
        dq = z.copy() if dq is None else dq
    diag = dict(diagnostics or {})
    if u_cmd is not None:
        diag["u_cmd"] = np.asarray(u_cmd, float)
    if S is not None:
        diag["S"] = np.asarray(S, float)
    arr = {k: (z.copy() if v is None else np.asarray(v, float))
           for k, v in dict(q=q, dq=dq, q_d=q_d, dq_d=dq_d, ddq_d=ddq_d, u=u).items()}
    return SimulationResult(t=t, q_meas=arr["q"].copy(), dq_meas=arr["dq"].copy(),
                            diagnostics=diag, params={} if Ts is None else {"Ts": Ts}, **arr)


def grid(duration, Ts=TS, t0=0.0):
    return t0 + np.arange(int(round(duration / Ts))) * Ts


# --------------------------------------------------------------------------------------
# tracking errors
# --------------------------------------------------------------------------------------
def test_rms_of_sinusoid_is_amplitude_over_sqrt2():
    t = grid(2.0)
    A = np.array([0.3, 0.02])
    f = np.array([2.0, 7.0])  # integer periods in the run and in the window
    e = A * np.sin(2 * np.pi * f * t[:, None] + 0.4)
    r = make_result(t, e=e)
    np.testing.assert_allclose(mt.rms_error(r), A / np.sqrt(2), rtol=1e-12)
    np.testing.assert_allclose(mt.rms_error(r, window=(0.5, 1.5)), A / np.sqrt(2), rtol=1e-12)
    # the position error is q_d - q, not q_d alone
    r2 = make_result(t, q_d=e + 1.0, q=np.ones_like(e))
    np.testing.assert_allclose(mt.rms_error(r2), A / np.sqrt(2), rtol=1e-12)


def test_max_abs_error_and_velocity_rms():
    t = grid(1.0)
    A, B = 0.25, 0.7
    # joint 1 peaks at t = 0.125 (a sample), joint 2 has its negative peak at t = 0.5
    e = np.column_stack([A * np.sin(2 * np.pi * 2 * t), B * np.cos(2 * np.pi * t)])
    de = np.column_stack([3.0 * np.cos(2 * np.pi * 5 * t), -1.5 * np.sin(2 * np.pi * 3 * t)])
    r = make_result(t, e=e, de=de)
    np.testing.assert_allclose(mt.max_abs_error(r), [A, B], rtol=1e-12)
    np.testing.assert_allclose(mt.max_abs_error(r, window=(0.4, 0.6)),
                               [A * abs(np.sin(2 * np.pi * 2 * 0.4)), B], rtol=1e-12)
    np.testing.assert_allclose(mt.rms_velocity_error(r), [3.0 / np.sqrt(2), 1.5 / np.sqrt(2)],
                               rtol=1e-12)


def test_window_keeps_t0_and_drops_t1():
    rng = np.random.default_rng(1)
    t = grid(1.0)
    r = make_result(t, e=rng.normal(size=(t.size, 2)), u=rng.normal(size=(t.size, 2)))
    sub = r.window(0.2, 0.7)
    assert sub.t[0] == pytest.approx(0.2) and sub.t[-1] == pytest.approx(0.699)
    for f in (mt.rms_error, mt.max_abs_error, mt.control_rms, mt.control_energy):
        # equal up to Ts rounding (t[1] - t[0] of the copy); one sample more or less would
        # change them by ~1e-3
        np.testing.assert_allclose(f(r, window=(0.2, 0.7)), f(sub), rtol=1e-13)
    # a window reaching past the run keeps what is there
    np.testing.assert_array_equal(mt.rms_error(r, window=(0.5, 99.0)),
                                  mt.rms_error(r.window(0.5, 1.0)))


def test_cycle_rms_error_per_cycle():
    P = 0.5
    t = grid(2.2)  # 4 complete cycles, the fifth is cut short and dropped
    amp = np.where(t < 0.5, 0.4, np.where(t < 1.0, 0.2, np.where(t < 1.5, 0.1, 0.05)))
    e = np.column_stack([amp * np.sin(2 * np.pi * t / P), 2 * amp * np.cos(4 * np.pi * t / P)])
    out = mt.cycle_rms_error(make_result(t, e=e), P)
    assert out.shape == (4, 2)
    A = np.array([0.4, 0.2, 0.1, 0.05])
    np.testing.assert_allclose(out, np.column_stack([A, 2 * A]) / np.sqrt(2), rtol=1e-12)
    # cycles are counted from the run's first sample
    out_shift = mt.cycle_rms_error(make_result(t + 3.0, e=e), P)
    np.testing.assert_allclose(out_shift, out, rtol=1e-9)
    # one cycle = the whole run
    np.testing.assert_allclose(mt.cycle_rms_error(make_result(t, e=e), 2.2)[0],
                               mt.rms_error(make_result(t, e=e)), rtol=1e-12)


# --------------------------------------------------------------------------------------
# chattering, spectrum, effort
# --------------------------------------------------------------------------------------
def square(t, A, f):
    """A for the first half of each period, -A for the second (jumps at multiples of 1/2f)."""
    return np.where(np.mod(t * f + 1e-9, 1.0) < 0.5, A, -A)


def test_chattering_index_of_square_wave():
    t = grid(2.0)
    A = np.array([3.0, 0.5])
    f = np.array([5.0, 20.0])
    u = square(t[:, None], A, f)
    r = make_result(t, u=u)
    # a window strictly inside the run holds 2 f jumps of 2 A per second: TV/s = 4 A f
    np.testing.assert_allclose(mt.chattering_index(r, window=(0.05, 1.05)), 4 * A * f,
                               rtol=1e-12)
    # the whole run: 2 f T - 1 jumps (the one at t = 0 has no earlier sample), T = N Ts
    T = t.size * TS
    np.testing.assert_allclose(mt.chattering_index(r), (2 * f * T - 1) * 2 * A / T, rtol=1e-12)


def test_chattering_index_of_ramp_and_of_commanded_torque():
    t = grid(1.0)
    c = np.array([40.0, -4.0])  # N m/s
    u_cmd = c * t[:, None]
    u = np.clip(u_cmd, -5.0, 5.0)  # saturation flattens joint 1 after t = 0.125
    r = make_result(t, u=u, u_cmd=u_cmd)
    T = t.size * TS
    np.testing.assert_allclose(mt.chattering_index(r, signal="u_cmd"),
                               np.abs(c) * (T - TS) / T, rtol=1e-12)
    np.testing.assert_allclose(mt.chattering_index(r), [5.0 / T, 4.0 * (T - TS) / T],
                               rtol=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 998), st.integers(0, 2**31 - 1))
def test_chattering_index_is_additive_over_adjacent_windows(k_split, seed):
    t = grid(1.0)
    u = np.random.default_rng(seed).normal(size=(t.size, 2))
    r = make_result(t, u=u)
    ts = t[k_split]
    a = mt.chattering_index(r, window=(0.0, ts)) * ts
    b = mt.chattering_index(r, window=(ts, 1.0)) * (1.0 - ts)
    np.testing.assert_allclose(a + b, mt.chattering_index(r) * 1.0, rtol=1e-9)


def test_hf_power_ratio_of_two_tones():
    t = grid(1.0)  # fs = 1 kHz: 10 Hz and 200 Hz lie on frequency bins
    a1 = np.array([2.0, 0.5])
    a2 = np.array([0.5, 1.5])
    u = (7.0 + a1 * np.sin(2 * np.pi * 10 * t[:, None])
         + a2 * np.sin(2 * np.pi * 200 * t[:, None] + 0.3))
    r = make_result(t, u=u)
    expected = a2**2 / (a1**2 + a2**2)
    np.testing.assert_allclose(mt.hf_power_ratio(r), expected, rtol=1e-10)
    np.testing.assert_allclose(mt.hf_power_ratio(r, cutoff=150.0), expected, rtol=1e-10)
    np.testing.assert_allclose(mt.hf_power_ratio(r, cutoff=5.0), [1.0, 1.0], rtol=1e-12)
    np.testing.assert_allclose(mt.hf_power_ratio(r, cutoff=300.0), [0.0, 0.0], atol=1e-20)
    # nothing is observable above the Nyquist frequency (500 Hz)
    np.testing.assert_array_equal(mt.hf_power_ratio(r, cutoff=600.0), [0.0, 0.0])


def test_hf_power_ratio_nyquist_tone_and_constant():
    t = grid(0.1)
    alt = (-1.0) ** np.arange(t.size)  # all its power at 500 Hz, the Nyquist bin
    u = np.column_stack([alt, np.full(t.size, 3.0)])
    out = mt.hf_power_ratio(make_result(t, u=u))
    assert out[0] == pytest.approx(1.0, rel=1e-12)
    assert math.isnan(out[1])


@pytest.mark.parametrize("N", [500, 501])
def test_hf_power_ratio_matches_scipy_periodogram(N):
    rng = np.random.default_rng(N)
    t = np.arange(N) * 2e-3
    u = np.cumsum(rng.normal(size=(N, 2)), axis=0) + rng.normal(size=(N, 2))
    f, Pxx = sps.periodogram(u, fs=500.0, detrend="constant", axis=0, scaling="spectrum")
    for fc in (10.0, 50.0, 123.4):
        expected = Pxx[f > fc].sum(axis=0) / Pxx.sum(axis=0)
        np.testing.assert_allclose(mt.hf_power_ratio(make_result(t, u=u), cutoff=fc),
                                   expected, rtol=1e-10)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(1.0, 400.0))
def test_hf_power_ratio_in_unit_interval_and_falls_with_cutoff(seed, fc):
    t = grid(0.3)
    u = np.random.default_rng(seed).normal(size=(t.size, 2))
    r = make_result(t, u=u)
    lo, hi = mt.hf_power_ratio(r, cutoff=fc), mt.hf_power_ratio(r, cutoff=fc + 50.0)
    assert np.all((lo >= 0) & (lo <= 1)) and np.all(hi <= lo + 1e-15)


def test_control_rms_and_energy():
    t = grid(2.0)
    A = np.array([40.0, 3.0])
    u = A * np.sin(2 * np.pi * np.array([3.0, 11.0]) * t[:, None])
    r = make_result(t, u=u)
    np.testing.assert_allclose(mt.control_rms(r), A / np.sqrt(2), rtol=1e-12)
    # int_0^T A^2 sin^2 dt = A^2 T / 2 over whole periods, exact for the held samples
    np.testing.assert_allclose(mt.control_energy(r), A**2 * 2.0 / 2, rtol=1e-12)
    np.testing.assert_allclose(mt.control_energy(r, window=(1.0, 1.5)), A**2 * 0.5 / 2,
                               rtol=1e-12)
    c = make_result(t, u=np.tile([2.0, -5.0], (t.size, 1)))
    np.testing.assert_allclose(mt.control_energy(c), np.array([4.0, 25.0]) * 2.0, rtol=1e-12)


def test_saturation_fraction_counts_samples_at_the_limit():
    t = grid(1.0)
    tau_max = np.array([500.0, 200.0])
    k = np.arange(t.size)
    u = np.zeros((t.size, 2))
    u[k % 4 == 0, 0] = 500.0  # 25 %
    u[k % 4 == 2, 0] = -500.0  # another 25 %: the limit is on |u|
    u[k % 10 == 0, 1] = 200.0 - 0.5e-9  # within tol: 10 %
    u[k % 10 == 5, 1] = 200.0 - 2e-9  # outside tol
    r = make_result(t, u=u)
    np.testing.assert_allclose(mt.saturation_fraction(r, tau_max), [0.5, 0.1], rtol=1e-12)
    np.testing.assert_allclose(mt.saturation_fraction(r, tau_max, tol=1e-8), [0.5, 0.2],
                               rtol=1e-12)
    np.testing.assert_allclose(mt.saturation_fraction(r, 1000.0), [0.0, 0.0])


# --------------------------------------------------------------------------------------
# reaching time
# --------------------------------------------------------------------------------------
def test_reaching_time_of_exponential_decay():
    t = grid(3.0, t0=5.0)  # measured from the first sample
    tau = np.array([0.2, 0.45])
    S0 = np.array([4.0, -2.5])
    S = S0 * np.exp(-(t[:, None] - 5.0) / tau)
    b = 0.1
    t_cross = tau * np.log(np.abs(S0) / b)  # ~0.738 and ~1.66 s, off the grid
    expected = np.ceil(t_cross / TS) * TS
    r = make_result(t, S=S)
    np.testing.assert_allclose(mt.reaching_time(r, b), expected, atol=1e-9)
    np.testing.assert_allclose(mt.reaching_time(r, [b, b], dwell=0.0), expected, atol=1e-9)


def test_reaching_time_ignores_short_visits_and_unconfirmed_stays():
    t = grid(2.0)
    s1 = np.full(t.size, 5.0)
    s1[(t >= 0.3) & (t < 0.35)] = 0.0  # 50 ms inside: shorter than the dwell
    s1[t >= 0.8] = 0.05  # for good
    s2 = np.full(t.size, 5.0)
    s2[t >= 1.95] = 0.0  # enters, but the run ends 49 ms later
    r = make_result(t, S=np.column_stack([s1, s2]))
    out = mt.reaching_time(r, 0.1, dwell=0.1)
    assert out[0] == pytest.approx(0.8, abs=1e-9)
    assert math.isnan(out[1])
    out0 = mt.reaching_time(r, 0.1, dwell=0.0)
    np.testing.assert_allclose(out0, [0.3, 1.95], atol=1e-9)
    # a stay of exactly the dwell (first to last inside sample) counts
    assert mt.reaching_time(r, 0.1, dwell=0.049)[0] == pytest.approx(0.3, abs=1e-9)
    # per-joint layer widths
    np.testing.assert_allclose(mt.reaching_time(r, [0.01, 0.1], dwell=0.0), [0.3, 1.95],
                               atol=1e-9)
    np.testing.assert_array_equal(np.isnan(mt.reaching_time(r, [0.04, 0.1])), [True, True])
    # no S diagnostics: NaN
    assert np.all(np.isnan(mt.reaching_time(make_result(t), 0.1)))


# --------------------------------------------------------------------------------------
# equivalent control
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def arm():
    return TwoLinkArm.paper()


@pytest.fixture(scope="module")
def smc_run(arm):
    return simulate(arm, SMC(nominal=arm, switching="sigmoid"), paper_reference(), 2.0,
                    initial_error=[0.05, 0.05])


def test_true_equivalent_control_equals_smc_with_exact_model(arm, smc_run):
    r = smc_run
    assert r.success
    np.testing.assert_array_equal(r.q_meas, r.q)  # the controller saw the true state
    U = mt.true_equivalent_control(r, arm)
    assert U.shape == r.q.shape
    scale = np.max(np.abs(U), axis=0)
    assert np.all(scale > 1.0)  # a run that actually moves the arm
    np.testing.assert_allclose(r.diagnostics["U_eq"], U, rtol=0, atol=1e-9 * scale.max())
    np.testing.assert_allclose(mt.ueq_relative_error(r, arm), 0.0, atol=1e-9)
    np.testing.assert_allclose(mt.ueq_correlation(r, arm), 1.0, atol=1e-9)


def random_state_result(arm, N=50, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(N) * 2e-3
    m = 2
    G = np.empty((N, m, 2 * m))
    G[:, :, :m] = rng.uniform(-5, 20, size=(N, m, m))
    # G_v full (not diagonal), well conditioned
    G[:, :, m:] = np.eye(m) * 2.0 + rng.uniform(-0.8, 0.8, size=(N, m, m))
    diag = {"G": G, "U_eq": rng.normal(size=(N, m))}
    return make_result(t, q=rng.uniform(-3, 3, (N, m)), dq=rng.uniform(-3, 3, (N, m)),
                       q_d=rng.uniform(-3, 3, (N, m)), dq_d=rng.uniform(-3, 3, (N, m)),
                       ddq_d=rng.uniform(-10, 10, (N, m)), diagnostics=diag)


def test_true_equivalent_control_is_15_for_full_G(arm):
    r = random_state_result(arm)
    U = mt.true_equivalent_control(r, arm)
    m = 2
    for k in range(r.t.size):
        G = r.diagnostics["G"][k]
        M = arm.mass_matrix(r.q[k])
        Minv = np.linalg.inv(M)
        h = arm.bias(r.q[k], r.dq[k])
        B = np.vstack([np.zeros((m, m)), Minv])
        F = np.concatenate([r.dq[k], -Minv @ h])
        dphi = G @ np.concatenate([r.dq_d[k], r.ddq_d[k]])  # phi = G X_d, G frozen at t_k
        U15 = -np.linalg.solve(G @ B, G @ F - dphi)  # (15)
        np.testing.assert_allclose(U[k], U15, rtol=1e-10, atol=1e-10 * np.abs(U15).max())
        # and with U_eq applied the surface does not move: S' = 0 (13)
        ddq = arm.forward_dynamics(r.q[k], r.dq[k], U[k])
        dS = G[:, :m] @ (r.dq_d[k] - r.dq[k]) + G[:, m:] @ (r.ddq_d[k] - ddq)
        assert np.max(np.abs(dS)) < 1e-9 * (1.0 + np.max(np.abs(G @ np.concatenate(
            [r.dq_d[k] - r.dq[k], r.ddq_d[k]]))))


def test_true_equivalent_control_singular_Gv_gives_nan_row(arm):
    r = random_state_result(arm, N=10)
    r.diagnostics["G"][3, :, 2:] = 0.0
    U = mt.true_equivalent_control(r, arm)
    assert np.all(np.isnan(U[3]))
    assert np.all(np.isfinite(np.delete(U, 3, axis=0)))


def test_ueq_relative_error_and_correlation(arm, smc_run):
    U = mt.true_equivalent_control(smc_run, arm)
    eps = np.array([0.1, -0.03])

    def with_hat(U_hat):
        r = smc_run.window(-1.0, 99.0)
        r.diagnostics["U_eq"] = U_hat
        return r

    r = with_hat(U * (1 + eps))
    np.testing.assert_allclose(mt.ueq_relative_error(r, arm), np.abs(eps), rtol=1e-9)
    r = with_hat(np.column_stack([3.0 * U[:, 0] + 40.0, -0.5 * U[:, 1] + 1.0]))
    np.testing.assert_allclose(mt.ueq_correlation(r, arm), [1.0, -1.0], atol=1e-12)
    r = with_hat(np.column_stack([np.full(len(U), 2.0), U[:, 1]]))
    rho = mt.ueq_correlation(r, arm)
    assert math.isnan(rho[0]) and rho[1] == pytest.approx(1.0, abs=1e-12)
    # over a window the metrics use only the window's samples
    w = (0.5, 1.5)
    k = (smc_run.t >= 0.5 - 1e-12) & (smc_run.t < 1.5 - 1e-12)
    U_hat = U.copy()
    U_hat[~k] += 1000.0  # garbage outside the window
    U_hat[k] *= 1.2
    np.testing.assert_allclose(mt.ueq_relative_error(with_hat(U_hat), arm, window=w), 0.2,
                               rtol=1e-9)


# --------------------------------------------------------------------------------------
# summary and validation
# --------------------------------------------------------------------------------------
def test_summary_collects_every_metric(arm, smc_run):
    r = smc_run
    s = mt.summary(r, tau_max=arm.tau_max, boundary_layer=0.5, plant=arm, window=(0.2, 2.0))
    assert list(s) == mt.metric_names() == list(mt.METRICS)
    periodic = {k for k, v in mt.METRICS.items() if "periodic" in v.needs}
    assert all(s[k] is None for k in periodic)  # no period given
    assert all(len(v) == 2 and all(isinstance(x, float) for x in v)
               for k, v in s.items() if k not in periodic)
    w = (0.2, 2.0)
    np.testing.assert_array_equal(s["rms_error"], mt.rms_error(r, w))
    np.testing.assert_array_equal(s["chattering_index"], mt.chattering_index(r, w))
    np.testing.assert_array_equal(s["hf_power_ratio"], mt.hf_power_ratio(r, w))
    np.testing.assert_array_equal(s["saturation_fraction"],
                                  mt.saturation_fraction(r, arm.tau_max, w))
    np.testing.assert_array_equal(s["reaching_time"], mt.reaching_time(r, 0.5))
    np.testing.assert_array_equal(s["ueq_correlation"], mt.ueq_correlation(r, arm, w))
    json.dumps(s)
    s2 = mt.summary(r, tau_max=arm.tau_max, boundary_layer=0.5)
    # without the true plant the equivalent-control metrics are not defined
    assert s2["ueq_relative_error"] is None and s2["ueq_correlation"] is None
    assert s2["rms_error"] == mt.rms_error(r).tolist()


def test_metrics_need_the_controllers_capabilities(arm, smc_run):
    """A metric that needs a sliding variable or an equivalent control is None for a
    run whose controller has none (read from the recorded capabilities), not computed
    from whatever the diagnostics hold."""
    from dataclasses import replace

    r = smc_run
    assert r.capabilities["sliding_variable"] and r.capabilities["equivalent_control"]
    caps = {**r.capabilities, "sliding_variable": False, "equivalent_control": False}
    params = {**r.params, "controller": {**r.params["controller"], "capabilities": caps}}
    bare = replace(r, params=params)
    ctx = mt.MetricContext(window=(0.2, 2.0), tau_max=arm.tau_max, plant=arm, period=0.5)
    full, cut = mt.evaluate(r, ctx), mt.evaluate(bare, ctx)
    for name, metric in mt.METRICS.items():
        if metric.needs & {"sliding_variable", "equivalent_control"}:
            assert full[name] is not None and cut[name] is None, name
        else:
            assert cut[name] == full[name], name


@pytest.mark.parametrize("window", [(1.0, 0.5), (0.5, 0.5), (float("nan"), 1.0), "ab", 3.0,
                                    (0.1, 0.2, 0.3), (5.0, 6.0)])
def test_bad_window_is_a_config_error(window):
    r = make_result(grid(1.0), u=np.ones((1000, 2)))
    with pytest.raises(ConfigError) as exc:
        mt.rms_error(r, window=window)
    assert exc.value.field == "window"


@pytest.mark.parametrize("call, field", [
    (lambda r: mt.chattering_index(r, signal="tau"), "signal"),
    (lambda r: mt.chattering_index(r, signal="u_cmd"), "signal"),
    (lambda r: mt.hf_power_ratio(r, cutoff=0.0), "cutoff"),
    (lambda r: mt.hf_power_ratio(r, cutoff=float("inf")), "cutoff"),
    (lambda r: mt.hf_power_ratio(r, cutoff="fast"), "cutoff"),
    (lambda r: mt.saturation_fraction(r, [500.0, -1.0]), "tau_max"),
    (lambda r: mt.saturation_fraction(r, [1.0, 2.0, 3.0]), "tau_max"),
    (lambda r: mt.saturation_fraction(r, 1.0, tol=-1.0), "tol"),
    (lambda r: mt.reaching_time(r, 0.0), "boundary_layer"),
    (lambda r: mt.reaching_time(r, 0.1, dwell=-0.1), "dwell"),
    (lambda r: mt.cycle_rms_error(r, 0.0), "period"),
    (lambda r: mt.cycle_rms_error(r, 2.0), "period"),
    (lambda r: mt.true_equivalent_control(r, TwoLinkArm.paper()), "result.diagnostics"),
    (lambda r: mt.ueq_relative_error(r, TwoLinkArm.paper()), "result.diagnostics"),
])
def test_bad_arguments_name_their_field(call, field):
    r = make_result(grid(1.0), u=np.ones((1000, 2)))
    with pytest.raises(ConfigError) as exc:
        call(r)
    assert exc.value.field == field


def test_plant_must_be_a_model(smc_run):
    with pytest.raises(ConfigError) as exc:
        mt.true_equivalent_control(smc_run, object())
    assert exc.value.field == "plant"


# --------------------------------------------------------------------------------------
# beyond the final cycle: per-cycle series, worst cycle, settling
# --------------------------------------------------------------------------------------
def _decaying_error(n_cycles=8, P=1.0, burst=None):
    """Per-cycle constant error levels 2^-c (cycle c), optionally one burst cycle."""
    t = grid(n_cycles * P)
    c = np.floor(t / P + 1e-9).astype(int)
    level = 2.0 ** -c
    if burst is not None:
        level = np.where(c == burst, 0.5, level)
    e = np.stack([level, 0.1 * level], axis=1)
    return make_result(t, e=e), level


def test_per_cycle_rms_and_the_worst_cycle_after_the_transient():
    r, _ = _decaying_error(burst=5)
    curve = mt.per_cycle(r, 1.0, mt.rms_error)
    np.testing.assert_allclose(curve, mt.cycle_rms_error(r, 1.0), rtol=1e-12)
    expected = [2.0 ** -c for c in range(8)]
    expected[5] = 0.5
    np.testing.assert_allclose(curve[:, 0], expected, rtol=1e-12)
    # the final cycle hides the burst; the worst cycle after the 3rd shows it
    np.testing.assert_allclose(mt.worst_after(curve, 3), [0.5, 0.05], rtol=1e-12)
    assert curve[-1, 0] == 2.0 ** -7


def test_cycles_to_settle_counts_the_cycles_until_within_2x_of_the_final():
    r, _ = _decaying_error()
    # levels 1, 1/2, ..., 1/128: within 2x of 1/128 from cycle 7 (1-based) on
    np.testing.assert_array_equal(mt.cycles_to_settle(r, 1.0), [7.0, 7.0])
    r2, _ = _decaying_error(burst=6)
    np.testing.assert_array_equal(mt.cycles_to_settle(r2, 1.0), [8.0, 8.0])


def test_cycle_metrics_need_a_repeating_reference():
    r, _ = _decaying_error()
    ctx = mt.MetricContext(window=(7.0, 8.0), tau_max=[1.0, 1.0])  # period inf
    out = mt.evaluate(r, ctx)
    assert out["worst_cycle_rms_error"] is None and out["cycles_to_settle"] is None
    periodic = mt.evaluate(r, mt.MetricContext(window=(7.0, 8.0), tau_max=[1.0, 1.0],
                                               period=1.0))
    # after the 3rd cycle: cycles 4..8, the worst is cycle 4 (index 3) at 2^-3
    np.testing.assert_allclose(periodic["worst_cycle_rms_error"], [1 / 8, 0.1 / 8],
                               rtol=1e-12)
    # fewer cycles than are skipped: not a number (None in JSON), not a fake zero
    short, _ = _decaying_error(n_cycles=3)
    few = mt.evaluate(short, mt.MetricContext(window=(2.0, 3.0), tau_max=[1.0, 1.0],
                                              period=1.0))
    assert all(math.isnan(x) for x in few["worst_cycle_rms_error"])
