"""The compiled rigid-body dynamics and closed loop against Pinocchio and the Python
engine: UR5, Panda and a generated arm (unaligned and prismatic joints, a branch)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from nsmc.controllers import PD, ComputedTorque  # noqa: E402
from nsmc.controllers.registry import build_controller, spec_of  # noqa: E402
from nsmc.errors import ConfigError  # noqa: E402
from nsmc.experiments.cold_start import kernels_needed  # noqa: E402
from nsmc.plants import rigid_body as rb  # noqa: E402
from nsmc.plants import robots  # noqa: E402
from nsmc.plants.pinocchio_plant import PinocchioPlant  # noqa: E402
from nsmc.sim import SimOptions, engine_for, simulate, simulate_batch  # noqa: E402
from nsmc.sim.rigid_loop import rigid_closed_loop, rigid_loop_ref  # noqa: E402
from nsmc.trajectories import Sinusoid  # noqa: E402


def generated_arm(seed: int = 7) -> PinocchioPlant:
    """A random 6-joint tree: unaligned revolute axes, an x-axis revolute joint, a
    prismatic joint, a branch (joint 6 hangs on joint 3), random placements and
    inertias; gravity, viscous and smoothed Coulomb friction, rotor inertia."""
    rng = np.random.default_rng(seed)
    model = pin.Model()
    parents = [0, 1, 2, 3, 4, 3]
    kinds = ["ru", "rx", "ru", "py", "ru", "ru"]
    for i, (par, kind) in enumerate(zip(parents, kinds, strict=True), start=1):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        joint = {"ru": pin.JointModelRevoluteUnaligned(*axis), "rx": pin.JointModelRX(),
                 "py": pin.JointModelPY()}[kind]
        rot = pin.exp3(rng.normal(size=3))
        placement = pin.SE3(rot, rng.uniform(-0.3, 0.3, 3))
        jid = model.addJoint(par, joint, placement, f"j{i}")
        A = rng.normal(size=(3, 3))
        inertia = pin.Inertia(rng.uniform(0.5, 3.0), rng.uniform(-0.1, 0.1, 3),
                              A @ A.T * 0.02 + np.eye(3) * 0.01)
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
    model.armature = rng.uniform(0.0, 0.05, model.nv)
    model.effortLimit = np.full(model.nv, 60.0)
    return PinocchioPlant(model, friction_viscous=rng.uniform(0.0, 0.5, model.nv),
                          friction_coulomb=rng.uniform(0.0, 0.3, model.nv),
                          coulomb_smooth_velocity=0.05)


PLANTS = {"ur5": robots.ur5_plant, "panda": robots.panda_plant, "generated": generated_arm}


@pytest.fixture(scope="module", params=sorted(PLANTS))
def plant(request):
    return PLANTS[request.param]()


def _relative(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


# --- the dynamics against Pinocchio's -----------------------------------------------
def test_dynamics_match_pinocchio_at_random_states(plant):
    """ABA, CRBA and the bias against pinocchio.aba (on tau - f(q')), crba and
    nonLinearEffects + friction, and one RK4 step against PinocchioPlant.advance."""
    model = rb.rigid_body_model(plant)
    assert model is not None
    n = plant.n_joints
    ws = rb.rb_workspace(n)
    rng = np.random.default_rng(0)
    for _ in range(30):
        q = rng.uniform(-np.pi, np.pi, n)
        dq = rng.uniform(-3.0, 3.0, n)
        tau = rng.uniform(-40.0, 40.0, n)
        ddq = np.zeros(n)
        te = tau - plant.friction(dq)
        rb.rb_aba(model.topo, model.body, model.glob, q, dq, te, ddq, ws)
        assert _relative(ddq, pin.aba(plant.model, plant.data, q, dq, te)) < 1e-12
        np.testing.assert_allclose(ddq, plant.forward_dynamics(q, dq, tau), rtol=0,
                                   atol=1e-12 * np.max(np.abs(ddq)))
        M = np.zeros((n, n))
        rb.rb_crba(model.topo, model.body, model.glob, q, M, ws)
        assert _relative(M, plant.mass_matrix(q)) < 1e-12
        h = np.zeros(n)
        rb.rb_bias(model.topo, model.body, model.glob, q, dq, h, ws)
        assert _relative(h, plant.bias(q, dq)) < 1e-12
        x = np.concatenate([q, dq])
        rb.rb_rk4_step(model.topo, model.body, model.glob, x, tau, 1e-3, np.zeros((11, n)), ws)
        q1, dq1 = plant.advance(q, dq, tau, 1e-3)
        assert _relative(x, np.concatenate([q1, dq1])) < 1e-12


def test_rigid_body_model_refused_where_it_would_differ():
    """A subclass with its own dynamics, or a gravity with an angular part, gets no
    arrays (so it runs on the Python engine, and engine='compiled' is refused)."""
    class Damped(PinocchioPlant):
        def advance(self, q, dq, tau, h):
            return super().advance(q, dq, tau - 0.1 * dq, h)

    arm = robots.ur5_plant()
    own = Damped(arm.model)
    assert arm.rigid_body_model() is not None and own.rigid_body_model() is None
    twisted = pin.Model(arm.model)
    twisted.gravity = pin.Motion(np.array([0.0, 0.0, -9.81]), np.array([0.0, 0.1, 0.0]))
    assert PinocchioPlant(twisted).rigid_body_model() is None
    ref = Sinusoid(amplitude=(0.2,) * 6, frequency=(0.5,) * 6)
    r = simulate(own, PD(n_joints=6, Kp=50.0, Kd=5.0), ref, 0.01)
    assert r.params["engine"] == "python"
    with pytest.raises(ConfigError, match="engine"):
        simulate(own, PD(n_joints=6, Kp=50.0, Kd=5.0), ref, 0.01, engine="compiled")
    assert engine_for(arm, PD(n_joints=6)) == "compiled"
    assert engine_for(own, PD(n_joints=6)) == "python"
    # the first-run notice looks for the kernel each plant will run
    pd = PD(n_joints=6)
    assert kernels_needed(arm, pd) == [(rigid_closed_loop, rigid_loop_ref(spec_of(PD)).key)]
    assert kernels_needed(own, pd) == [(spec_of(PD).kernel, "")]


# --- the closed loop against the Python engine ----------------------------------------
def _scenario(plant, **options):
    n = plant.n_joints
    rng = np.random.default_rng(1)
    q0 = np.asarray(pin.neutral(plant.model)) + rng.uniform(-0.3, 0.3, n)
    ref = Sinusoid(amplitude=(0.2,) * n, frequency=(0.4,) * n, offset=tuple(q0))
    tau_max = np.where(np.isfinite(plant.tau_max), plant.tau_max, 100.0)
    opts = SimOptions(Ts=0.001, substeps=2, **options)
    return ref, opts, tau_max


#: bounds on the engines' difference over these 0.4 s runs (measured: at most 3e-16 rad
#: and 3e-15 of the torque scale on every plant and controller here). Longer runs stay
#: at rounding level without a quantising encoder (4 s: 5e-15 rad, 3e-12 of the
#: torque), but with the encoder and the other sensor options together a last-place
#: difference eventually flips a count or a sign and the runs part by the sensors'
#: resolution (docs/performance.md)
Q_TOL = 1e-10
U_TOL = 1e-9


def _assert_engines_agree(plant, make_controller, ref, opts, duration=0.4):
    runs = {e: simulate(plant, make_controller(), ref, duration, options=opts,
                        initial_error=0.02, seed=5, engine=e) for e in ("compiled", "python")}
    c, p = runs["compiled"], runs["python"]
    assert c.params["engine"] == "compiled" and p.params["engine"] == "python"
    assert c.success and p.success, (c.message, p.message)
    assert c.t.size == p.t.size
    np.testing.assert_allclose(c.q, p.q, rtol=0, atol=Q_TOL)
    np.testing.assert_allclose(c.dq, p.dq, rtol=0, atol=1e3 * Q_TOL)
    scale = np.max(np.abs(p.u))
    np.testing.assert_allclose(c.u, p.u, rtol=0, atol=U_TOL * scale)
    for key in ("S", "U_eq", "U_c"):
        np.testing.assert_allclose(c.diagnostics[key], p.diagnostics[key], rtol=0,
                                   atol=U_TOL * max(np.max(np.abs(p.diagnostics[key])), 1.0))
    return c, p


def test_engines_agree_nsmc(plant):
    ref, opts, tau_max = _scenario(plant)
    _assert_engines_agree(
        plant, lambda: build_controller("nsmc_recommended", plant, opts.Ts, reference=ref),
        ref, opts)


def test_engines_agree_model_based_with_every_option(plant):
    """Computed torque on a mismatched nominal model, with delay, quantisation, noise,
    Levant's differentiator, saturation, a disturbance and a payload change."""
    n = plant.n_joints

    def d(t):
        return 0.5 * np.sin(30.0 * t + np.arange(n))

    ref, opts, tau_max = _scenario(
        plant, delay=True, encoder_counts=2**20, noise_q=1e-5, noise_dq=1e-4, noise_seed=2,
        velocity_estimator="levant", levant_lipschitz=50.0, saturate=True, disturbance=d,
        change_time=0.2, change_plant=plant.changed(payload=0.5))
    nominal = plant.nominal_copy(1.1)
    c, p = _assert_engines_agree(
        plant, lambda: ComputedTorque(nominal=nominal, n_joints=n, Kp=400.0, Kd=40.0), ref,
        opts)
    assert not np.array_equal(c.q_meas, c.q)  # the sensor options acted


def test_batch_equals_simulate_bit_for_bit():
    """simulate_batch on rigid-body plants: each run is simulate's (compiled) run."""
    plant = generated_arm()
    plants = [plant, plant.changed(payload=0.3)]
    ref, opts, tau_max = _scenario(plant, noise_q=1e-5)
    ctrl = PD(n_joints=plant.n_joints, Kp=200.0, Kd=20.0)
    batch = simulate_batch(plants, ctrl, ref, 0.2, options=opts, initial_errors=0.02,
                           seeds=[3, 4])
    for b, p in enumerate(plants):
        o = replace(opts, noise_seed=[3, 4][b])
        r = simulate(p, ctrl.clone(), ref, 0.2, options=o, initial_error=0.02, seed=[3, 4][b])
        assert r.params["engine"] == "compiled"
        assert np.array_equal(batch.q[b], r.q) and np.array_equal(batch.u[b], r.u)
        assert np.array_equal(batch.x_final[b], r.x_final)


def test_continued_run_is_the_whole_run():
    """On the rigid-body loop too, a run continued from a result is bit-identical to
    the uninterrupted one (the loop's memories and the learned state carry over)."""
    plant = generated_arm()
    ref, opts, tau_max = _scenario(plant, noise_q=1e-5, delay=True)
    c = build_controller("nsmc_recommended", plant, opts.Ts, reference=ref)
    whole = simulate(plant, c, ref, 0.2, options=opts, initial_error=0.02, seed=1)
    state_whole = c.state_.copy()
    first = simulate(plant, c, ref, 0.1, options=opts, initial_error=0.02, seed=1)
    second = simulate(plant, c, ref, 0.1, options=opts, continue_from=first)
    assert whole.params["engine"] == second.params["engine"] == "compiled"
    assert np.array_equal(np.concatenate([first.q, second.q]), whole.q)
    assert np.array_equal(np.concatenate([first.u, second.u]), whole.u)
    assert np.array_equal(c.state_, state_whole)
