"""Hyperparameters with scikit-learn semantics, what a result records, and exact
continuation.

- get_params() reads the live attributes: a hyperparameter changed after construction
  is what runs and what the result records; set_params/clone behave as scikit-learn's;
- the sample-time check reads the live Ts;
- a Controller subclass with neither a registered compiled step nor a Python step is
  refused at construction (it never falls back to another law);
- a run continued from a result (``continue_from``) is bit-identical to the
  uninterrupted run on both engines, with delay, velocity by backward difference and
  sensor noise on (the loop's memories travel in the result, and through save/load).
"""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.controllers import NSMC, PD, Controller
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm
from nsmc.sim import SimOptions, SimulationResult, simulate
from nsmc.trajectories import paper_reference

ARM = TwoLinkArm.paper()
REF = paper_reference()


def test_a_changed_hyperparameter_is_what_runs_and_what_is_recorded():
    mutated = NSMC.paper()
    mutated.mu = 0.5
    built = NSMC.paper(mu=0.5)
    a = simulate(ARM, mutated, REF, 1.0, initial_error=[0.1, 0.1])
    b = simulate(ARM, built, REF, 1.0, initial_error=[0.1, 0.1])
    assert np.array_equal(a.u, b.u)
    assert mutated.get_params()["mu"] == 0.5
    assert a.params["controller"]["params"]["mu"] == 0.5
    # and it differs from the published mu = 0.04 (the change did act)
    c = simulate(ARM, NSMC.paper(), REF, 1.0, initial_error=[0.1, 0.1])
    assert not np.array_equal(a.u, c.u)


def test_a_changed_sample_time_is_refused():
    c = NSMC.paper()
    c.Ts = 0.001
    with pytest.raises(ConfigError) as exc:
        simulate(ARM, c, REF, 0.1)
    assert exc.value.field == "nsmc.Ts" and exc.value.value == 0.001


def test_set_params_and_clone():
    c = NSMC.recommended()
    assert c.set_params(mu=0.3, boundary_layer=0.2) is c
    assert (c.mu, c.boundary_layer) == (0.3, 0.2)
    with pytest.raises(ConfigError) as exc:
        c.set_params(learning_rate=1.0)
    assert exc.value.field == "nsmc.learning_rate"
    twin = c.clone()
    assert twin is not c and twin.get_params().keys() == c.get_params().keys()
    assert twin.state_ is None  # unreset, as a scikit-learn clone is unfitted
    twin.G_init = np.zeros((2, 4))  # a deep copy: changing one leaves the other
    assert np.asarray(c.G_init).any()


def test_nominal_is_a_public_attribute_shared_by_a_clone():
    from nsmc.controllers import SMC

    nominal = ARM.scaled(0.9)
    c = SMC(nominal=nominal)
    assert c.nominal is nominal and c.get_params()["nominal"] is nominal
    assert c.clone().nominal is nominal


def test_a_controller_without_a_step_is_refused():
    class NoKind(Controller):
        def __init__(self, *, n_joints: int = 2) -> None:
            self._store(n_joints=n_joints)

        def _build(self, seed):
            return np.zeros(1), np.zeros(1)

    with pytest.raises(TypeError, match="has no compiled step"):
        NoKind()


def test_a_python_step_needs_no_registration():
    class Zero(Controller):
        def __init__(self, *, n_joints: int = 2) -> None:
            self._store(n_joints=n_joints)

        def _build(self, seed):
            return np.zeros(1), np.zeros(1)

        def step(self, t, q, dq, qd, dqd, ddqd):
            self._tau[:] = 0.0
            return self._tau

    r = simulate(ARM, Zero(), REF, 0.1)
    assert r.params["engine"] == "python" and not r.u.any()


def test_a_subclass_of_a_registered_controller_inherits_its_step():
    class MyPD(PD):
        pass

    r = simulate(ARM, MyPD(), REF, 0.1, initial_error=[0.1, 0.1])
    assert r.params["engine"] == "compiled" and r.params["controller"]["kind"] == "pd"


OPTIONS = SimOptions(delay=True, velocity_from_position=True, encoder_counts=4096,
                     noise_q=1e-5, noise_dq=1e-4, noise_seed=11)


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_continued_run_is_the_uninterrupted_run(engine, tmp_path):
    whole = simulate(ARM, NSMC.recommended(), REF, 1.2, options=OPTIONS,
                     initial_error=[0.1, 0.1], engine=engine)
    c = NSMC.recommended()
    first = simulate(ARM, c, REF, 0.6, options=OPTIONS, initial_error=[0.1, 0.1],
                     engine=engine)
    first = SimulationResult.load(first.save(tmp_path / "first.npz"))  # through a file
    assert first.loop_state.k == 300
    second = simulate(ARM, c, REF, 0.6, options=OPTIONS, continue_from=first, engine=engine)
    assert np.array_equal(second.t, whole.t[300:])
    for f in ("q", "dq", "u", "q_meas", "dq_meas"):
        assert np.array_equal(np.concatenate([getattr(first, f), getattr(second, f)]),
                              getattr(whole, f)), f
    assert np.array_equal(second.x_final, whole.x_final)
    assert second.loop_state.k == whole.loop_state.k == 600
    assert np.array_equal(second.loop_state.u_prev, whole.loop_state.u_prev)


def test_without_the_loop_memories_a_restart_differs():
    """What continue_from carries matters: restarting from the state alone (q0, dq0,
    t0, reset=False) loses the delayed command and the previous measured position."""
    whole = simulate(ARM, NSMC.recommended(), REF, 1.2, options=OPTIONS,
                     initial_error=[0.1, 0.1])
    c = NSMC.recommended()
    first = simulate(ARM, c, REF, 0.6, options=OPTIONS, initial_error=[0.1, 0.1])
    x = first.x_final
    restart = simulate(ARM, c, REF, 0.6, options=OPTIONS, q0=x[:2], dq0=x[2:],
                       t0=float(first.t[-1]) + 0.002, reset=False)
    assert not np.array_equal(restart.u, whole.u[300:])


def test_the_live_params_check_catches_a_snapshot():
    """The conformance check that get_params is live fails for the first release's
    behaviour (a dict taken at construction)."""
    from nsmc.controllers.checks import check_params_live

    class Snapshot(PD):
        def __init__(self, *, n_joints=2, Kp=(2500.0, 250.0), Kd=(125.0, 12.5)):
            super().__init__(n_joints=n_joints, Kp=Kp, Kd=Kd)
            self._taken = super().get_params()

        def get_params(self):
            return dict(self._taken)

    with pytest.raises(AssertionError, match="live value"):
        check_params_live(Snapshot())
    check_params_live(PD())
