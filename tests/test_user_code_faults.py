"""Faults in user code keep every sample up to the fault.

A controller's step or a plant's ``advance`` that raises, a step that returns the wrong
number of torques or not an array: ``simulate`` returns a result with
``success=False``, the samples before the fault and a message with the exception's type
and text (``raise_for_status()`` raises it for callers who prefer exceptions). The
Python step of every controller refuses inputs of the wrong length instead of reading
past the end of an array.
"""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.controllers import NSMC, PD, Controller
from nsmc.plants import TwoLinkArm
from nsmc.sim import SimulationError, simulate
from nsmc.trajectories import paper_reference

ARM = TwoLinkArm.paper()
REF = paper_reference()


class Faulty(Controller):
    """PD that misbehaves from sample ``at`` on, in the way named by ``how``."""

    def __init__(self, *, n_joints: int = 2, how: str = "raise", at: int = 10) -> None:
        self._store(n_joints=n_joints, how=how, at=at)
        self._k = 0

    def _build(self, seed):
        self._k = 0
        return np.zeros(1), np.zeros(1)

    def step(self, t, q, dq, qd, dqd, ddqd):
        self._k += 1
        if self._k > self.at:
            if self.how == "raise":
                raise RuntimeError("encoder lost")
            if self.how == "three":
                return np.ones(3)
            if self.how == "list":
                return [1.0, 2.0]
        self._tau[:] = 100.0 * (qd - q)
        return self._tau


@pytest.mark.parametrize(("how", "fragment"), [("raise", "RuntimeError: encoder lost"),
                                               ("three", "shape (3,)")])
def test_a_failing_controller_keeps_the_samples_before_the_fault(how, fragment):
    r = simulate(ARM, Faulty(how=how), REF, 0.2, initial_error=[0.1, 0.1])
    assert not r.success and r.t.size == 10
    assert fragment in r.message and "t = 0.0200 s" in r.message
    with pytest.raises(SimulationError, match="controller step failed"):
        r.raise_for_status()


def test_a_list_of_torques_is_taken_as_torques():
    r = simulate(ARM, Faulty(how="list"), REF, 0.1)
    assert r.success and np.array_equal(r.u[20], [1.0, 2.0])


class BrokenArm(TwoLinkArm):
    def advance(self, q, dq, tau, h):
        if q[0] > 0.05:
            raise ValueError("joint limit switch")
        return super().advance(q, dq, tau, h)


def test_a_failing_plant_keeps_the_samples_up_to_the_fault():
    r = simulate(BrokenArm(ARM.params), PD(), REF, 2.0, q0=[0.0, 0.0], dq0=[1.0, 0.0])
    assert not r.success
    assert "plant failed" in r.message and "ValueError: joint limit switch" in r.message
    assert 0 < r.t.size < 1000 and r.q[-1, 0] <= 0.05 + 1e-3


@pytest.mark.parametrize("make", [NSMC.recommended, PD], ids=["nsmc", "pd"])
@pytest.mark.parametrize("arg", range(5))
def test_step_refuses_an_input_of_the_wrong_length(make, arg):
    c = make().reset(0)
    args = [np.zeros(2) for _ in range(5)]
    args[arg] = np.zeros(1)
    name = ("q", "dq", "qd", "dqd", "ddqd")[arg]
    with pytest.raises(ValueError, match=f"step: {name} must be 2 real numbers"):
        c.step(0.0, *args)


def test_step_before_reset_is_a_clear_error():
    with pytest.raises(RuntimeError, match="before reset"):
        NSMC.recommended().step(0.0, *[np.zeros(2)] * 5)


def test_step_takes_lists_and_gives_what_arrays_give():
    c = NSMC.recommended().reset(0)
    a = c.step(0.0, [0.1, 0.2], [0.0, 0.1], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]).copy()
    c.reset(0)
    b = c.step(0.0, np.array([0.1, 0.2]), np.array([0.0, 0.1]), *[np.zeros(2)] * 3)
    assert np.array_equal(a, b)
