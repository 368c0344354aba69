"""Levant's robust exact differentiator as the loop's velocity estimator.

- On a sinusoid sampled with encoder quantisation, its velocity error is below the
  backward difference's (the difference amplifies the quantum eps to eps / Ts; the
  differentiator's error grows only as sqrt(eps L)).
- From a wrong initial velocity it converges in finite time of the order the theory
  gives: for the first-order differentiator, T ~ Delta / L (Delta the initial velocity
  error, L the bound on |q''|), and its residual error without noise is of the order
  of the discretisation's, L Ts.
- It runs on both engines bit for bit, with every controller, and continues exactly.
- A bound per joint acts on its own joint only; the identification's per-joint bound is
  the acceleration the torque limits give at each pose.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from nsmc.controllers import NSMC, PD
from nsmc.errors import ConfigError
from nsmc.plants import PlantBase, TwoLinkArm
from nsmc.sim import SimOptions, simulate
from nsmc.sim.loop import VELOCITY_LEVANT, sense
from nsmc.trajectories import Sinusoid, paper_reference

A, W = 0.5, 2 * np.pi * 0.5  # rad, rad/s: q = A sin(W t), |q''| <= A W^2


class Oscillator(PlantBase):
    """q'' = -W^2 q whatever the torque: a known sinusoidal motion to sense."""

    n_joints = 1
    tau_max = np.array([1.0])

    def forward_dynamics(self, q, dq, tau):
        return -W * W * q


def _velocity_error(estimator: str, counts: int = 4096, Ts: float = 0.002) -> float:
    opts = SimOptions(Ts=Ts, substeps=4, encoder_counts=counts, velocity_estimator=estimator,
                      levant_lipschitz=2.0 * A * W * W)
    ref = Sinusoid(amplitude=(A,), frequency=(0.5,), phase=(np.pi / 2,))
    r = simulate(Oscillator(), PD(n_joints=1, Kp=0.0, Kd=0.0), ref, 6.0, options=opts,
                 q0=[0.0], dq0=[A * W])
    k = r.t >= 1.0  # after the differentiator's transient
    return float(np.sqrt(np.mean((r.dq_meas[k] - r.dq[k]) ** 2)))


@pytest.mark.parametrize("counts", [1024, 4096, 16384])
def test_levant_beats_the_backward_difference_under_quantisation(counts):
    bd = _velocity_error("backward_difference", counts)
    lev = _velocity_error("levant", counts)
    assert lev < 0.5 * bd, (lev, bd)
    # and the estimate is usable: well below the velocity's own amplitude A W
    assert lev < 0.1 * A * W


@pytest.mark.parametrize(("L_factor", "delta"), [(1.0, 1.0), (1.0, 3.0), (2.0, 1.0),
                                                 (2.0, 3.0), (5.0, 3.0)])
def test_levant_converges_in_the_time_the_theory_gives(L_factor, delta):
    Ts = 0.002
    L = L_factor * A * W * W
    est, qm_prev, qm, dqm = np.zeros(2), np.zeros(1), np.zeros(1), np.zeros(1)
    errors = []
    for k in range(5000):
        t = k * Ts
        x = np.array([A * np.sin(W * t), A * W * np.cos(W * t)])
        if k == 0:  # start with a velocity error delta
            est[:] = [x[0], x[1] - delta]
            qm_prev[:] = x[0]
            continue
        sense(k, x, 1, 0.0, VELOCITY_LEVANT, Ts, np.zeros(2), False, qm_prev, qm, dqm,
              np.array([L]), est)
        errors.append(abs(dqm[0] - x[1]))
    errors = np.asarray(errors)
    tol = max(0.05 * delta, 4.0 * L * Ts)  # 4 L Ts: the discrete differentiator's floor
    late = np.flatnonzero(errors > tol)
    T = (late[-1] + 2) * Ts if late.size else Ts
    # measured T L / delta is 1.2-1.7 here; the theory says "of order one"
    assert 0.3 < T * L / delta < 5.0, T * L / delta
    assert errors[-1000:].max() < 3.0 * L * Ts


def test_levant_on_both_engines_bit_for_bit_and_in_continuation():
    arm = TwoLinkArm.paper()
    opts = SimOptions(encoder_counts=8192, velocity_estimator="levant", levant_lipschitz=50.0)
    runs = {e: simulate(arm, NSMC.recommended(), paper_reference(), 1.0, options=opts,
                        initial_error=[0.1, 0.1], engine=e) for e in ("compiled", "python")}
    for f in ("q", "u", "dq_meas"):
        assert np.array_equal(runs["compiled"].__dict__[f], runs["python"].__dict__[f]), f
    c = NSMC.recommended()
    first = simulate(arm, c, paper_reference(), 0.5, options=opts, initial_error=[0.1, 0.1])
    second = simulate(arm, c, paper_reference(), 0.5, options=opts, continue_from=first)
    assert np.array_equal(np.concatenate([first.dq_meas, second.dq_meas]),
                          runs["compiled"].dq_meas)
    # it is the differentiator that ran: the measured velocity is not the true one
    assert not np.array_equal(runs["compiled"].dq_meas[1:], runs["compiled"].dq[1:])


def test_levant_from_a_config(tmp_path):
    from nsmc.cli import main

    cfg = tmp_path / "lev.toml"
    cfg.write_text('[sim]\nencoder_counts = 4096\nvelocity_estimator = "levant"\n'
                   'levant_lipschitz = 50.0\n[run]\nduration = 8.0\ninitial_error = [0.1, 0.1]\n')
    assert main(["run", str(cfg), "--out", str(tmp_path / "o"), "--no-progress"]) == 0


class TwoOscillators(PlantBase):
    """Two uncoupled joints, q'' = -W^2 q whatever the torque."""

    n_joints = 2
    tau_max = np.array([1.0, 1.0])

    def forward_dynamics(self, q, dq, tau):
        return -W * W * q


def test_a_per_joint_bound_acts_on_its_own_joint_only():
    ref = Sinusoid(amplitude=(A, A), frequency=(0.5, 0.5), phase=(np.pi / 2, np.pi / 2))

    def run(L):
        opts = SimOptions(encoder_counts=4096, velocity_estimator="levant", levant_lipschitz=L)
        return simulate(TwoOscillators(), PD(n_joints=2, Kp=0.0, Kd=0.0), ref, 2.0,
                        options=opts, q0=[0.0, 0.0], dq0=[A * W, A * W]).dq_meas

    both = run([5.0, 80.0])
    assert np.array_equal(both[:, 0], run(5.0)[:, 0])
    assert np.array_equal(both[:, 1], run(80.0)[:, 1])
    assert not np.array_equal(both[:, 0], both[:, 1])


def test_per_joint_bounds_on_both_engines_bit_for_bit():
    arm = TwoLinkArm.paper()

    def run(L, engine):
        opts = SimOptions(encoder_counts=8192, velocity_estimator="levant", levant_lipschitz=L)
        return simulate(arm, NSMC.recommended(), paper_reference(), 0.5, options=opts,
                        initial_error=[0.1, 0.1], engine=engine)

    same = run((50.0, 50.0), "compiled")
    assert np.array_equal(same.dq_meas, run(50.0, "compiled").dq_meas)
    apart = {e: run([50.0, 400.0], e) for e in ("compiled", "python")}
    for f in ("q", "u", "dq_meas"):
        assert np.array_equal(getattr(apart["compiled"], f), getattr(apart["python"], f)), f
    assert not np.array_equal(apart["compiled"].dq_meas, same.dq_meas)


def test_a_per_joint_bound_of_the_wrong_length_is_refused_by_name():
    opts = SimOptions(velocity_estimator="levant", levant_lipschitz=[50.0, 60.0, 70.0])
    with pytest.raises(ConfigError) as exc:
        simulate(TwoLinkArm.paper(), PD(), paper_reference(), 0.1, options=opts)
    assert exc.value.field == "sim.levant_lipschitz"
    assert "2 (one per joint" in str(exc.value)


def test_the_identified_bound_is_the_torque_limits_acceleration_at_each_pose():
    from nsmc.identify import from_model

    arm = TwoLinkArm.paper()
    ident = from_model(arm, paper_reference(), 0.002)
    L = ident.levant_lipschitz()
    direct = np.max([np.abs(np.linalg.inv(arm.mass_matrix(np.asarray(q)))) @ arm.tau_max
                     for q in ident.poses], axis=0)
    np.testing.assert_allclose(L, direct, rtol=1e-9)
    # the two joints' bounds differ: one L for both would be the larger for each
    assert max(L) > 2.0 * min(L)
    free = dataclasses.replace(ident, tau_max=[float("inf"), 300.0])
    with pytest.raises(ConfigError) as exc:
        free.levant_lipschitz()
    assert exc.value.field == "identification.tau_max"


@pytest.mark.parametrize(("kw", "field"), [
    ({"velocity_estimator": "kalman"}, "sim.velocity_estimator"),
    ({"velocity_estimator": "sensed", "velocity_from_position": True},
     "sim.velocity_estimator"),
    ({"levant_lipschitz": 0.0}, "sim.levant_lipschitz"),
    ({"levant_lipschitz": float("inf")}, "sim.levant_lipschitz"),
    ({"levant_lipschitz": [50.0, -1.0]}, "sim.levant_lipschitz"),
    ({"levant_lipschitz": []}, "sim.levant_lipschitz"),
    ({"levant_lipschitz": [50.0, "a"]}, "sim.levant_lipschitz"),
])
def test_bad_estimator_options(kw, field):
    with pytest.raises(ConfigError) as exc:
        SimOptions(**kw)
    assert exc.value.field == field
