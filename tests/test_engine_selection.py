"""Which engine runs a scenario, and the sample-time contract between loop and controller."""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.controllers import NSMC, PD, ComputedTorque
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm
from nsmc.sim import SimOptions, engine_for, simulate, simulate_batch
from nsmc.trajectories import paper_reference


class ZeroPD(PD):
    """A user subclass whose own step must be honoured (it returns no torque)."""

    def step(self, t, q, dq, qd, dqd, ddqd):
        self._tau[:] = 0.0
        return self._tau


def test_a_subclass_step_is_run_not_bypassed_by_the_compiled_engine():
    arm = TwoLinkArm.paper()
    r = simulate(arm, ZeroPD(), paper_reference(), 0.1, initial_error=[0.1, 0.1])
    assert r.params["engine"] == "python"
    assert np.array_equal(r.u, np.zeros_like(r.u))
    with pytest.raises(ConfigError, match="engine"):
        simulate(arm, ZeroPD(), paper_reference(), 0.1, engine="compiled")
    with pytest.raises(ConfigError, match="batch"):
        simulate_batch([arm], [ZeroPD()], paper_reference(), 0.1)
    # the plain PD does run compiled and does apply torque
    r = simulate(arm, PD(), paper_reference(), 0.1, initial_error=[0.1, 0.1])
    assert r.params["engine"] == "compiled" and np.abs(r.u).max() > 1.0


def test_controller_sample_time_must_match_the_loop():
    arm = TwoLinkArm.paper()
    with pytest.raises(ConfigError) as exc:
        simulate(arm, NSMC.paper(), paper_reference(), 0.1, options=SimOptions(Ts=0.001))
    assert exc.value.field == "nsmc.Ts"
    with pytest.raises(ConfigError):
        simulate_batch([arm], [NSMC.paper()], paper_reference(), 0.1,
                       options=SimOptions(Ts=0.001))
    r = simulate(arm, NSMC.paper(Ts=0.001), paper_reference(), 0.1,
                 options=SimOptions(Ts=0.001))
    assert r.success and r.t.size == 100


class DampedArm(TwoLinkArm):
    """A subclass that redefines the dynamics: the arm's parameter vector no longer
    describes it, so the compiled loop must not run it."""

    def advance(self, q, dq, tau, h):
        return super().advance(q, dq, np.asarray(tau) - 2.0 * np.asarray(dq), h)


class RenamedArm(TwoLinkArm):
    """A subclass that keeps the dynamics (only a name differs): compiled."""

    label = "renamed"


class ArmLike:
    """Not a TwoLinkArm: a plant that offers the arm loop's arrays itself."""

    n_joints = 2

    def __init__(self):
        self._arm = TwoLinkArm.paper()
        self.tau_max = self._arm.tau_max

    def advance(self, q, dq, tau, h):
        return self._arm.advance(q, dq, tau, h)

    def two_link_parameters(self):
        return self._arm.p


def test_the_compiled_loop_is_chosen_by_what_the_plant_offers_not_its_class():
    ref = paper_reference()
    pd = PD()
    base = simulate(TwoLinkArm.paper(), pd, ref, 0.2, initial_error=[0.1, 0.1])
    assert base.params["engine"] == "compiled"
    assert engine_for(DampedArm(), pd) == "python"
    assert DampedArm().two_link_parameters() is None
    damped = simulate(DampedArm(), PD(), ref, 0.2, initial_error=[0.1, 0.1])
    assert damped.params["engine"] == "python"
    assert not np.array_equal(damped.q, base.q)  # the damping acted
    with pytest.raises(ConfigError, match="batch run 1"):
        simulate_batch([TwoLinkArm.paper(), DampedArm()], PD(), ref, 0.1)
    for plant in (RenamedArm(), ArmLike()):
        r = simulate(plant, PD(), ref, 0.2, initial_error=[0.1, 0.1])
        assert r.params["engine"] == "compiled", type(plant).__name__
        assert np.array_equal(r.q, base.q) and np.array_equal(r.u, base.u)
    # a model-based law whose nominal model declines: Python engine, same numbers
    ct = ComputedTorque(nominal=TwoLinkArm.paper())
    ct_damped_nominal = ComputedTorque(nominal=DampedArm())
    a = simulate(TwoLinkArm.paper(), ct, ref, 0.2, initial_error=[0.1, 0.1])
    b = simulate(TwoLinkArm.paper(), ct_damped_nominal, ref, 0.2, initial_error=[0.1, 0.1])
    assert (a.params["engine"], b.params["engine"]) == ("compiled", "python")
    assert np.array_equal(a.u, b.u)  # the nominal's mass matrix and bias are the arm's
