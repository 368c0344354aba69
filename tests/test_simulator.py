"""The sampled-data loop: timing, every option's effect, divergence, engines, batches."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from nsmc.controllers import NSMC, PD, SMC, Controller
from nsmc.errors import ConfigError
from nsmc.plants import PlantBase, TwoLinkArm
from nsmc.sim import SimOptions, SimulationResult, simulate, simulate_batch
from nsmc.trajectories import Sinusoid, paper_reference

ARM = TwoLinkArm.paper()
REF = paper_reference()
E0 = (0.1, -0.1)


def _run(options=None, controller=None, plant=ARM, reference=REF, duration=0.6, **kw):
    kw.setdefault("initial_error", E0)
    return simulate(plant, controller if controller is not None else PD(), reference,
                    duration, options=options, **kw)


def _setpoint(q_star):
    """A constant reference (rad)."""
    return Sinusoid(amplitude=(0.0, 0.0), frequency=(0.0, 0.0), offset=tuple(q_star))


# --- timing and the zero-order hold --------------------------------------------------
def test_grid_initial_state_and_record_layout():
    opts = SimOptions(Ts=0.004, substeps=3)
    r = _run(opts, t0=0.5, duration=0.4)
    N = 100
    assert r.success and r.message == ""
    assert r.t.shape == (N,) and r.q.shape == (N, 2)
    np.testing.assert_allclose(r.t, 0.5 + 0.004 * np.arange(N), rtol=0, atol=1e-15)
    np.testing.assert_allclose(r.e[0], E0, rtol=0, atol=1e-15)  # e(t0) = q_d(t0) - q(t0)
    assert np.array_equal(r.dq[0], r.dq_d[0])
    qd, dqd, ddqd = REF.evaluate(r.t)
    assert np.array_equal(r.q_d, qd) and np.array_equal(r.dq_d, dqd)
    assert np.array_equal(r.ddq_d, ddqd)
    # exact sensors: the controller saw the true state
    assert np.array_equal(r.q_meas, r.q) and np.array_equal(r.dq_meas, r.dq)
    for k in ("S", "U_eq", "U_c", "u_cmd"):
        assert r.diagnostics[k].shape == (N, 2)
    assert r.diagnostics["G"].shape == (N, 2, 4) and r.diagnostics["K"].shape == (N, 2, 2)


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_zero_order_hold_replays_open_loop(engine):
    """q[k+1] is q[k] advanced by `substeps` RK4 steps with u[k] + d(t_k + j h) held."""
    def d(t):
        return np.array([3.0 * np.sin(40.0 * t), np.cos(25.0 * t)])

    opts = SimOptions(substeps=3, disturbance=d)
    r = _run(opts, engine=engine, duration=0.3)
    h = opts.Ts / opts.substeps
    N = r.t.size
    q, dq = r.q[0].copy(), r.dq[0].copy()
    for k in range(N):
        for j in range(opts.substeps):
            q, dq = ARM.advance(q, dq, r.u[k] + d(r.t[0] + k * opts.Ts + j * h), h)
        # the state at the next sample (x_final after the last sample's hold)
        x_next = r.x_final if k == N - 1 else np.concatenate([r.q[k + 1], r.dq[k + 1]])
        assert np.array_equal(np.concatenate([q, dq]), x_next), k


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_continuing_a_run_from_x_final(engine):
    """Two halves chained through x_final and the kept learned state are the whole run,
    bit for bit: t_k snaps to the grid k Ts, so the second half sees the same times."""
    c = NSMC.paper()
    whole = _run(controller=c, duration=1.2, engine=engine)
    state_whole = c.state_.copy()
    first = _run(controller=c, duration=0.6, engine=engine)
    x = first.x_final
    assert np.array_equal(x, np.concatenate([whole.q[300], whole.dq[300]]))
    second = simulate(ARM, c, REF, 0.6, q0=x[:2], dq0=x[2:], t0=first.t[-1] + 0.002,
                      reset=False, engine=engine)
    assert np.array_equal(second.t, whole.t[300:])
    for f in ("q", "dq", "u", "q_d"):
        assert np.array_equal(getattr(second, f), getattr(whole, f)[300:]), f
    for k in ("S", "U_eq", "U_c", "G", "K"):
        assert np.array_equal(second.diagnostics[k], whole.diagnostics[k][300:]), k
    assert np.array_equal(second.x_final, whole.x_final)
    assert np.array_equal(c.state_, state_whole)
    # the halves did not trivially coincide: the learned state moved over the run
    assert np.abs(whole.diagnostics["K"][-1] - whole.diagnostics["K"][0]).max() > 1e-3


# --- one-sample delay ----------------------------------------------------------------
@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_delay_applies_previous_command(engine):
    opts = SimOptions(delay=True, saturate=False)
    r = _run(opts, engine=engine)
    u_cmd = r.diagnostics["u_cmd"]
    assert np.array_equal(r.u[0], np.zeros(2))
    assert np.array_equal(r.u[1:], u_cmd[:-1])
    assert np.abs(u_cmd[0]).min() > 1.0  # the first command was not zero, yet held back
    r0 = _run(SimOptions(saturate=False), engine=engine)
    assert np.array_equal(r0.u, r0.diagnostics["u_cmd"])
    assert np.abs(r.q - r0.q).max() > 1e-4  # the delayed closed loop is another loop


# --- sensors -------------------------------------------------------------------------
def test_encoder_quantisation():
    counts = 4096
    opts = SimOptions(encoder_counts=counts)
    r = _run(opts, duration=1.5)
    step = 2 * np.pi / counts
    n = r.q_meas / step
    np.testing.assert_allclose(n, np.round(n), rtol=0, atol=1e-9)
    assert np.abs(r.q_meas - r.q).max() <= 0.5 * step * (1 + 1e-12)
    assert np.abs(r.q_meas - r.q).max() > 0.25 * step  # quantisation did act
    assert np.array_equal(r.dq_meas, r.dq)  # velocity still exact
    assert np.abs(r.q - _run(duration=1.5).q).max() > 1e-6


def test_velocity_from_quantised_position():
    opts = SimOptions(encoder_counts=2000, velocity_from_position=True)
    r = _run(opts, duration=1.5)
    assert np.array_equal(r.dq_meas[0], r.dq[0])  # no earlier sample: true velocity
    np.testing.assert_allclose(r.dq_meas[1:], np.diff(r.q_meas, axis=0) / opts.Ts,
                               rtol=1e-15, atol=0)
    # velocities come in quanta of (2 pi / counts) / Ts
    n = r.dq_meas[1:] * opts.Ts / opts.quant_step
    np.testing.assert_allclose(n, np.round(n), rtol=0, atol=1e-7)


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_gaussian_noise_is_seeded_and_has_the_set_std(engine):
    sq, sdq = 2e-3, 5e-2
    opts = SimOptions(noise_q=sq, noise_dq=sdq, noise_seed=11)
    a = _run(opts, duration=4.0, engine=engine)
    b = _run(opts, duration=4.0, engine=engine)
    c = _run(replace(opts, noise_seed=12), duration=4.0, engine=engine)
    assert a.success
    assert np.array_equal(a.q_meas, b.q_meas) and np.array_equal(a.q, b.q)
    assert not np.allclose(a.q_meas - a.q, c.q_meas - c.q)
    N = a.t.size  # 2000 samples per joint
    for err, sigma in ((a.q_meas - a.q, sq), (a.dq_meas - a.dq, sdq)):
        # the sample std has a relative standard error 1 / sqrt(2N) = 1.6 %: allow 5 of them
        np.testing.assert_allclose(err.std(axis=0), sigma, rtol=5 / np.sqrt(2 * N))
        assert np.all(np.abs(err.mean(axis=0)) < 5 * sigma / np.sqrt(N))
    # joint noises and position/velocity noises are independent draws
    cc = np.corrcoef(np.hstack([a.q_meas - a.q, a.dq_meas - a.dq]).T)
    assert np.abs(cc - np.eye(4)).max() < 5 / np.sqrt(N)


# --- actuator ------------------------------------------------------------------------
def test_actuator_saturation():
    stiff = PD(Kp=(1e5, 1e4), Kd=(1e3, 1e2))
    r = _run(SimOptions(saturate=True), controller=stiff, initial_error=(0.2, 0.2))
    tau_max = ARM.tau_max
    assert np.all(np.abs(r.u) <= tau_max)
    assert np.array_equal(np.abs(r.u).max(axis=0), tau_max)  # the limit is reached
    assert np.array_equal(r.u, np.clip(r.diagnostics["u_cmd"], -tau_max, tau_max))
    assert np.all(np.abs(r.diagnostics["u_cmd"]).max(axis=0) > 5 * tau_max)
    free = _run(SimOptions(saturate=False), controller=stiff, initial_error=(0.2, 0.2),
                duration=0.01)
    assert np.array_equal(free.u, free.diagnostics["u_cmd"])
    assert np.all(np.abs(free.u[0]) > tau_max)


# --- disturbance ---------------------------------------------------------------------
@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_constant_disturbance_shifts_pd_steady_state_by_d_over_kp(engine):
    arm = ARM.with_params(coulomb=(0.0, 0.0))  # no stiction band: a unique equilibrium
    Kp = np.array([2500.0, 250.0])
    pd = PD(Kp=Kp, Kd=(125.0, 12.5))
    q_star = np.array([0.3, -0.2])
    d = np.array([10.0, 2.0])
    ref = _setpoint(q_star)
    runs = {}
    for name, dist in (("free", None), ("disturbed", lambda t: d)):
        runs[name] = simulate(arm, pd, ref, 4.0, options=SimOptions(disturbance=dist),
                              q0=q_star + 0.05, dq0=np.zeros(2), engine=engine)
    np.testing.assert_allclose(runs["free"].q[-1], q_star, rtol=0, atol=1e-9)
    # at rest Kp (q* - q) + d = 0, so q = q* + d / Kp
    np.testing.assert_allclose(runs["disturbed"].q[-1], q_star + d / Kp, rtol=0, atol=1e-8)
    np.testing.assert_allclose(runs["disturbed"].dq[-1], 0.0, atol=1e-8)
    # the controller's own torque balances the disturbance
    np.testing.assert_allclose(runs["disturbed"].u[-1], -d, rtol=1e-6)


# --- parameter change ----------------------------------------------------------------
@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_plant_change_at_change_time(engine):
    t_c = 1.3  # during the first move of the reference
    opts = SimOptions(change_time=t_c, change_plant=ARM.with_payload(2.0))
    changed = _run(opts, duration=2.0, engine=engine)
    same = _run(duration=2.0, engine=engine)
    k = int(np.flatnonzero(changed.t >= t_c - 1e-12)[0])
    assert changed.t[k] == pytest.approx(t_c)
    # the change acts from sample k on: up to and including q[k] bit for bit the same
    for f in ("q", "dq", "u", "q_meas"):
        assert np.array_equal(getattr(changed, f)[: k + 1], getattr(same, f)[: k + 1]), f
    assert not np.array_equal(changed.q[k + 1], same.q[k + 1])
    assert np.abs(changed.q[k + 1:] - same.q[k + 1:]).max() > 1e-4
    # the heavier arm lags more during the rest of the move
    assert (np.sqrt(np.mean(changed.e[k:] ** 2)) > np.sqrt(np.mean(same.e[k:] ** 2)))


def test_plant_change_switches_torque_limits():
    weak = ARM.with_params(tau_max=(40.0, 10.0))
    opts = SimOptions(change_time=0.2, change_plant=weak)
    stiff = PD(Kp=(1e4, 1e3), Kd=(300.0, 30.0))
    r = _run(opts, controller=stiff, initial_error=(0.1, 0.1), duration=0.4)
    k = int(np.searchsorted(r.t, 0.2 - 1e-12))
    assert np.all(np.abs(r.u[:k]).max(axis=0) > weak.tau_max)
    assert np.all(np.abs(r.u[k:]) <= weak.tau_max)


# --- divergence and bad torques: reported, never raised -----------------------------
@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_divergence_is_reported(engine):
    opts = SimOptions(Ts=0.02, saturate=False)
    # Kp Ts^2 / J = 2 and 4 with no damping: the sampled loop grows every sample
    unstable = PD(Kp=(2e4, 2e3), Kd=(0.0, 0.0))
    r = _run(opts, controller=unstable, duration=5.0, engine=engine)
    assert not r.success
    assert r.message.startswith("diverged:")
    assert 1 < r.t.size < 250
    assert f"t = {r.t[-1] + opts.Ts:.4f} s" in r.message
    assert r.q.shape == (r.t.size, 2) and r.diagnostics["u_cmd"].shape == (r.t.size, 2)
    x = r.x_final
    assert (not np.all(np.isfinite(x)) or np.abs(x[:2]).max() > opts.max_position
            or np.abs(x[2:]).max() > opts.max_velocity)


def test_divergence_on_sign_smc_with_absurd_gain():
    smc = SMC(nominal=ARM, switching="sign", K=((1e7, 0.0), (0.0, 1e7)))
    r = _run(SimOptions(saturate=False), controller=smc, duration=2.0)
    assert not r.success and r.message.startswith("diverged:")


class _Breaking(PlantBase):
    """A unit double integrator whose model breaks down (NaN) beyond q = 0.5 rad."""

    n_joints = 1
    tau_max = np.array([100.0])

    def forward_dynamics(self, q, dq, tau):
        if q[0] > 0.5:
            return np.array([np.nan])
        return np.asarray(tau, float).copy()


def test_user_plant_returning_nan_is_reported():
    ref = Sinusoid(amplitude=(1.0,), frequency=(0.5,))
    pd = PD(n_joints=1, Kp=(400.0,), Kd=(40.0,))
    r = simulate(_Breaking(), pd, ref, 3.0)
    assert not r.success
    assert r.message.startswith("diverged: non-finite state")
    assert r.params["engine"] == "python"
    assert np.all(np.isfinite(r.q)) and r.q[-1, 0] <= 0.5 and r.q[-1, 0] > 0.4
    assert not np.all(np.isfinite(r.x_final))


class _NaNAfter(Controller):
    """A PD that outputs NaN from t_bad on (a broken user controller)."""

    name = "nan_after"

    def __init__(self, *, n_joints: int = 2, t_bad: float = 0.1) -> None:
        self._store(n_joints=n_joints, t_bad=t_bad)

    def _build(self, seed):
        return np.zeros(1), np.zeros(1)

    def step(self, t, q, dq, qd, dqd, ddqd):
        self._tau[:] = 400.0 * (qd - q) + 40.0 * (dqd - dq)
        if t >= self.t_bad - 1e-12:
            self._tau[0] = np.nan
        return self._tau


def test_non_finite_controller_output_is_reported():
    r = _run(controller=_NaNAfter(t_bad=0.1), duration=1.0)
    assert not r.success
    assert r.message == "controller returned a non-finite torque at t = 0.1000 s"
    assert r.t.size == 51 and r.t[-1] == pytest.approx(0.1)
    assert np.isnan(r.diagnostics["u_cmd"][-1, 0])
    assert np.all(np.isfinite(r.x_final))  # the bad torque was never applied
    assert np.array_equal(r.x_final, np.concatenate([r.q[-1], r.dq[-1]]))


@pytest.mark.filterwarnings("ignore:overflow encountered", "ignore:invalid value encountered")
@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_non_finite_builtin_controller_output_is_reported(engine):
    # a reference whose velocity overflows: q_d' = A 2 pi f cos(.) = inf for A = 1e308
    ref = Sinusoid(amplitude=(1e308, 0.0), frequency=(1.0, 0.0))
    r = simulate(ARM, PD(), ref, 1.0, q0=np.zeros(2), dq0=np.zeros(2), engine=engine)
    assert not r.success
    assert r.message == "controller returned a non-finite torque at t = 0.0000 s"
    assert r.t.size == 1 and np.array_equal(r.x_final, np.zeros(4))


# --- engines -------------------------------------------------------------------------
CONTROLLERS = {  # the few the option-heavy tests run (the full set: conftest.py)
    "pd": lambda: PD(),
    "smc_sigmoid": lambda: SMC(nominal=ARM, switching="sigmoid"),
    "nsmc_paper": lambda: NSMC.paper(),
}
RECORDED = ("q", "dq", "u", "q_meas", "dq_meas")


def _assert_same_run(a, b):
    for f in RECORDED:
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    for k in a.diagnostics:
        assert np.array_equal(a.diagnostics[k], b.diagnostics[k]), k
    assert np.array_equal(a.x_final, b.x_final)
    assert (a.success, a.message) == (b.success, b.message)


def test_compiled_and_python_engines_agree_bit_for_bit(two_link_controller_case):
    make = two_link_controller_case
    rc = _run(controller=make(), duration=1.5, engine="compiled")
    rp = _run(controller=make(), duration=1.5, engine="python")
    assert rc.params["engine"] == "compiled" and rp.params["engine"] == "python"
    assert rc.success
    _assert_same_run(rc, rp)


@pytest.mark.parametrize("name", ["pd", "nsmc_paper", "smc_sigmoid"])
def test_engines_agree_with_every_option_on(name):
    opts = SimOptions(delay=True, encoder_counts=8192, velocity_from_position=True,
                      noise_q=1e-4, noise_seed=3, disturbance=lambda t: (2.0 * np.sin(t), 0.5),
                      change_time=0.8, change_plant=ARM.with_payload(1.0), substeps=2)
    rc = _run(opts, controller=CONTROLLERS[name](), duration=1.5, engine="compiled")
    rp = _run(opts, controller=CONTROLLERS[name](), duration=1.5, engine="python")
    assert rc.success
    _assert_same_run(rc, rp)


def test_engines_agree_on_sign_smc_in_rms():
    """Switching control is not bit-reproducible in general: compare RMS errors."""
    smc = {e: _run(controller=SMC(nominal=ARM, switching="sign"), duration=1.5, engine=e)
           for e in ("compiled", "python")}
    rms = {e: np.sqrt(np.mean(r.e ** 2, axis=0)) for e, r in smc.items()}
    assert smc["compiled"].success and smc["python"].success
    np.testing.assert_allclose(rms["compiled"], rms["python"], rtol=1e-3)
    assert np.all(rms["compiled"] < 0.05)


def test_engine_selection_and_errors():
    assert _run(duration=0.01).params["engine"] == "compiled"
    with pytest.raises(ConfigError) as exc:
        _run(engine="fortran", duration=0.01)
    assert exc.value.field == "engine"
    ref1 = Sinusoid(amplitude=(0.1,), frequency=(1.0,))
    with pytest.raises(ConfigError) as exc:
        simulate(_Breaking(), PD(n_joints=1, Kp=(1.0,), Kd=(1.0,)), ref1, 0.1,
                 engine="compiled")
    assert exc.value.field == "engine"
    with pytest.raises(ConfigError) as exc:
        _run(duration=0.0005)
    assert exc.value.field == "duration"
    with pytest.raises(ConfigError) as exc:
        _run(controller=PD(n_joints=1, Kp=(1.0,), Kd=(1.0,)), duration=0.01)
    assert exc.value.field == "controller.n_joints"
    with pytest.raises(ConfigError) as exc:
        _run(reference=ref1, duration=0.01)
    assert exc.value.field == "reference"
    with pytest.raises(ConfigError) as exc:
        _run(q0=(0.0, 0.0, 0.0), duration=0.01)
    assert exc.value.field == "q0/dq0"
    with pytest.raises(ConfigError) as exc:
        _run(initial_error=(0.1, 0.1, 0.1), duration=0.01)
    assert exc.value.field == "initial_error"
    # a scalar initial error applies to every joint
    np.testing.assert_allclose(_run(initial_error=0.05, duration=0.01).e[0], 0.05, atol=1e-15)


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"Ts": 0.0}, "sim.Ts"),
        ({"Ts": float("nan")}, "sim.Ts"),
        ({"substeps": 0}, "sim.substeps"),
        ({"substeps": 2.5}, "sim.substeps"),
        ({"encoder_counts": 1}, "sim.encoder_counts"),
        ({"noise_q": -1e-3}, "sim.noise_q"),
        ({"noise_dq": float("inf")}, "sim.noise_dq"),
        ({"change_time": 1.0}, "sim.change_plant"),
        ({"max_position": 0.0}, "sim.max_position"),
        ({"max_velocity": -1.0}, "sim.max_velocity"),
    ],
)
def test_invalid_options_raise_config_error(kw, field):
    with pytest.raises(ConfigError) as exc:
        SimOptions(**kw)
    assert exc.value.field == field


# --- batches -------------------------------------------------------------------------
PLANTS = (ARM, ARM.with_payload(1.0), ARM.with_payload(2.5))
SEEDS = (0, 7, 42)
ERRORS = ((0.1, 0.1), (-0.05, 0.2), (0.0, -0.1))


def _batch_matches_single_runs(out, options, make, change_plants=None, duration=1.0):
    for b, (plant, seed, e0) in enumerate(zip(PLANTS, SEEDS, ERRORS, strict=True)):
        opts = options
        if opts.noise_q or opts.noise_dq:  # the batch seeds each run's sensor noise
            opts = replace(opts, noise_seed=seed)
        if change_plants is not None:
            opts = replace(opts, change_plant=change_plants[b])
        c = make()
        r = simulate(plant, c, REF, duration, options=opts, initial_error=e0, seed=seed)
        for f in RECORDED + ("u_cmd",):
            single = r.diagnostics["u_cmd"] if f == "u_cmd" else getattr(r, f)
            assert np.array_equal(out[f][b], single), (b, f)
        assert out["status"][b] == 0 and out["n_run"][b] == r.t.size
        assert np.array_equal(out["x_final"][b], r.x_final)
        yield b, r, c


def test_batch_equals_single_runs_bit_for_bit():
    controllers = [NSMC.paper() for _ in PLANTS]
    out = simulate_batch(PLANTS, controllers, REF, 1.0, initial_errors=ERRORS, seeds=SEEDS)
    n = 0
    for b, r, c in _batch_matches_single_runs(out, SimOptions(), NSMC.paper):
        for k in ("S", "U_eq", "U_c", "G", "K"):
            assert np.array_equal(out.diagnostics[k][b], r.diagnostics[k]), k
        assert np.array_equal(controllers[b].state_, c.state_)  # learned state written back
        n += 1
    assert n == len(PLANTS)
    # the runs do differ from each other (seeds, payloads and initial errors matter)
    assert not np.array_equal(out["q"][0], out["q"][1])


def test_batch_with_options_equals_single_runs():
    opts = SimOptions(delay=True, encoder_counts=8192, noise_q=1e-4, noise_dq=1e-3,
                      disturbance=lambda t: (1.0, -0.5 * t), change_time=0.5,
                      change_plant=ARM)
    after = [p.with_payload(0.5) for p in PLANTS]
    out = simulate_batch(PLANTS, [NSMC.paper() for _ in PLANTS], REF, 1.0, options=opts,
                         initial_errors=ERRORS, seeds=SEEDS, change_plants=after)
    assert len(list(_batch_matches_single_runs(out, opts, NSMC.paper, after))) == len(PLANTS)


def test_batch_error_statistics_without_recording():
    kw = dict(initial_errors=ERRORS, seeds=SEEDS)
    full = simulate_batch(PLANTS, [NSMC.paper() for _ in PLANTS], REF, 1.0, **kw)
    stat = simulate_batch(PLANTS, [NSMC.paper() for _ in PLANTS], REF, 1.0, record=False,
                          stat_from=0.4, **kw)
    k0 = 200  # first sample with t >= 0.4
    e = full["q_d"][None, k0:] - full["q"][:, k0:]
    np.testing.assert_allclose(stat["sse"], np.sum(e**2, axis=1), rtol=1e-12)
    assert np.array_equal(stat["count"], np.full(len(PLANTS), 500.0 - k0))
    assert stat["q"].shape == (len(PLANTS), 1, 2)
    assert np.array_equal(stat["q"][:, 0], full["q"][:, -1])  # row 0 holds the last sample
    assert np.array_equal(stat["x_final"], full["x_final"])


def test_batch_item_is_the_single_run_result():
    """batch[b] is a SimulationResult equal to simulate's, loop memories included."""
    out = simulate_batch(PLANTS, [NSMC.paper() for _ in PLANTS], REF, 0.5,
                         initial_errors=ERRORS, seeds=SEEDS)
    assert len(out) == len(PLANTS)
    for b, run in enumerate(out):
        single = simulate(PLANTS[b], NSMC.paper(), REF, 0.5, initial_error=ERRORS[b],
                          seed=SEEDS[b])
        assert isinstance(run, SimulationResult) and run.success
        for f in RECORDED:
            assert np.array_equal(getattr(run, f), getattr(single, f)), (b, f)
        for k, v in single.diagnostics.items():
            assert np.array_equal(run.diagnostics[k], v), (b, k)
        assert run.loop_state.k == single.loop_state.k
        assert np.array_equal(run.loop_state.q_meas_prev, single.loop_state.q_meas_prev)
        assert run.params["controller"]["params"] == single.params["controller"]["params"]


def test_batch_broadcasts_a_single_plant_or_controller():
    """One plant or one controller stands for all B runs (as mujoco.rollout broadcasts
    singleton inputs); a single controller is cloned so each run learns on its own."""
    per_run = simulate_batch([ARM] * 3, [NSMC.paper() for _ in range(3)], REF, 0.3,
                             initial_errors=ERRORS[:3], seeds=[0, 1, 2])
    c = NSMC.paper()
    broadcast = simulate_batch(ARM, c, REF, 0.3, initial_errors=ERRORS[:3], seeds=[0, 1, 2])
    assert len(broadcast) == 3
    for f in ("q", "u", "x_final"):
        assert np.array_equal(getattr(per_run, f), getattr(broadcast, f)), f
    assert not np.array_equal(broadcast.q[0], broadcast.q[1])


def test_batch_rejects_mixed_inputs():
    with pytest.raises(ConfigError):
        simulate_batch([ARM, ARM, ARM], [NSMC.paper(), NSMC.paper()], REF, 0.1)
    with pytest.raises(ConfigError):
        simulate_batch([ARM, ARM], [NSMC.paper(), PD()], REF, 0.1)
