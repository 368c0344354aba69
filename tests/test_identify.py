"""Identification: the model's quantities exactly (from_model), the experiment's
estimates held to them with stated tolerances (noise-free and with noisy encoders),
the envelope that stops it, and the JSON round trip."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from nsmc.errors import ConfigError
from nsmc.identify import (
    ExperimentSettings,
    Identification,
    IdentificationError,
    as_identification,
    from_model,
    identify,
    load_identification,
)
from nsmc.plants.arms import arm
from nsmc.sim import SimOptions


@pytest.fixture(scope="module")
def paper():
    p = arm("paper")
    return p.make_plant(), p.make_reference(), p.Ts


def test_from_model_reads_the_model_exactly(paper):
    plant, ref, Ts = paper
    ident = from_model(plant, ref, Ts)
    for q, A, g in zip(ident.poses, ident.inverse_mass, ident.static_torque, strict=True):
        np.testing.assert_array_equal(A, np.linalg.inv(plant.mass_matrix(np.asarray(q))))
        np.testing.assert_array_equal(g, plant.gravity(np.asarray(q)))
    np.testing.assert_allclose(ident.friction_viscous, plant.params.viscous, rtol=1e-12)
    np.testing.assert_allclose(ident.friction_coulomb, plant.params.coulomb, rtol=1e-12)
    assert ident.b_max.shape == (2,) and np.all(ident.b_max >= ident.b_min)
    # the slope limit is the loop gain's inverse
    np.testing.assert_allclose(ident.loop_gain(ident.slope_limit(0.5)), 0.5, rtol=1e-12)


def test_sensor_noise_from_options(paper):
    plant, ref, Ts = paper
    opts = SimOptions(Ts=Ts, noise_q=1e-4, velocity_estimator="backward_difference")
    ident = from_model(plant, ref, Ts, options=opts)
    np.testing.assert_allclose(ident.noise_q, 1e-4)
    np.testing.assert_allclose(ident.noise_dq, np.sqrt(2) * 1e-4 / Ts)


def test_json_round_trip(tmp_path, paper):
    plant, ref, Ts = paper
    ident = from_model(plant, ref, Ts)
    f = tmp_path / "ident.json"
    ident.save(f)
    back = load_identification(f)
    assert back == ident
    d = json.loads(f.read_text())
    assert d["format"] == 1 and d["source"] == "model"


@pytest.mark.parametrize("change, field", [
    (lambda d: d.update(format=99), "identification"),
    (lambda d: d.pop("inverse_mass"), "identification"),
    (lambda d: d.update(noise_q=[0.0]), "identification.noise_q"),
    (lambda d: d.update(inverse_mass=[[[-1.0, 0.0], [0.0, 1.0]]] * 5),
     "identification.inverse_mass"),
])
def test_malformed_identification_is_refused(paper, change, field):
    plant, ref, Ts = paper
    d = from_model(plant, ref, Ts).to_dict()
    change(d)
    with pytest.raises(ConfigError) as e:
        Identification.from_dict(d)
    assert e.value.field == field


def test_missing_file_and_wrong_arm(tmp_path, paper):
    plant, ref, Ts = paper
    with pytest.raises(ConfigError, match="existing identification"):
        load_identification(tmp_path / "none.json")
    with pytest.raises(ConfigError, match="3-joint arm"):
        as_identification(from_model(plant, ref, Ts), 3)


# --- the experiment against the model -----------------------------------------------------
@pytest.mark.parametrize("name, b_tol, g_tol, ueq_tol", [
    ("slotine_li", 0.03, 0.02, 0.25), ("pelican", 0.03, 0.02, 0.25),
    ("lewis", 0.1, 0.03, 0.25), ("paper", 0.08, 0.02, None)])
def test_experiment_meets_the_model(name, b_tol, g_tol, ueq_tol):
    """b = (M^-1)_jj at every pose within b_tol (the paper arm's Karnopp stiction at
    velocity reversals biases its b low by up to 6 %; the Lewis arm's gravity moves b
    3x over its poses), the static torque within g_tol of tau_max (-M c: M's error
    carries into it; on the Lewis arm, whose gravity torque is up to 47 % of tau_max, b's
    8 % at one pose gives 2.6 %), the equivalent-control
    peak within ueq_tol (Coriolis terms are not identified; on the paper arm the
    stiction also biases the friction estimates, and with them that peak, by up to 70 %,
    so it is not held there)."""
    p = arm(name)
    plant, ref = p.make_plant(), p.make_reference()
    e = identify(plant, ref, Ts=p.Ts)
    mo = from_model(plant, ref, p.Ts)
    assert e.source == "experiment"
    np.testing.assert_allclose(e.b, mo.b, rtol=b_tol)
    tau = np.asarray(plant.tau_max)
    assert np.all(np.abs(np.asarray(e.static_torque) - mo.static_torque) <= g_tol * tau)
    if ueq_tol is not None:
        np.testing.assert_allclose(e.ueq_peak, mo.ueq_peak, rtol=ueq_tol)


def test_experiment_with_noisy_encoders():
    """Noisy positions differenced into velocities: b within 5 %, the noise level of q
    within 30 % of the sensor's."""
    p = arm("pelican")
    plant, ref = p.make_plant(), p.make_reference()
    opts = SimOptions(Ts=p.Ts, noise_q=2e-5, velocity_estimator="backward_difference",
                      noise_seed=3)
    e = identify(plant, ref, Ts=p.Ts, options=opts)
    mo = from_model(plant, ref, p.Ts, options=opts)
    np.testing.assert_allclose(e.b, mo.b, rtol=0.05)
    np.testing.assert_allclose(e.noise_q, mo.noise_q, rtol=0.3)


def test_envelope_breach_stops_with_a_message():
    p = arm("lewis")  # gravity pulls the arm from rest
    plant, ref = p.make_plant(), p.make_reference()
    tight = ExperimentSettings(envelope=0.002, swing=0.0)
    with pytest.raises(IdentificationError, match=r"joint \d left the envelope"):
        identify(plant, ref, Ts=p.Ts, settings=tight)


def test_bad_settings_are_refused():
    with pytest.raises(ConfigError) as e:
        ExperimentSettings(servo_gain=3.0)
    assert e.value.field == "identify.servo_gain"
    with pytest.raises(ConfigError) as e:
        ExperimentSettings(swing=1.0, envelope=0.5)
    assert e.value.field == "identify.swing"


class _DroppingRobot:
    """A RobotInterface in this process: the paper arm, integrated over each period with
    the torque in effect; every command is lost with probability ``p_miss`` (the robot
    holds the torque before it) and the next state says so unless ``flag`` is off."""

    def __init__(self, plant, q0, Ts, p_miss, flag=True, seed=3):
        self.plant, self.Ts, self.flag = plant, Ts, flag
        self.q, self.dq = np.array(q0, float), np.zeros(plant.n_joints)
        self.held = np.zeros(plant.n_joints)
        self.rng = np.random.default_rng(seed)
        self.p_miss, self.k, self.missed = p_miss, 0, False
        self.dropped = 0

    def connect(self, timeout):
        pass

    def read_state(self, timeout):
        from nsmc.deploy.packets import STATE_MISSED
        flags = STATE_MISSED if (self.missed and self.flag) else 0
        return SimpleNamespace(sequence=self.k, flags=flags, t=self.k * self.Ts,
                           q=self.q.copy(), dq=self.dq.copy())

    def write_command(self, sequence, tau, flags=0):
        self.missed = bool(self.rng.random() < self.p_miss)
        if self.missed:
            self.dropped += 1
        else:
            self.held = np.array(tau, float)
        for _ in range(4):
            self.q, self.dq = self.plant.advance(self.q, self.dq, self.held, self.Ts / 4)
        self.k += 1

    def close(self):
        pass


def test_commands_the_robot_did_not_apply_are_taken_out_of_the_fit(paper):
    """With 30 % of commands lost, the experiment reads the robot's STATE_MISSED flag and
    regresses on the torque that acted: b as close to the model as with none lost
    (within 6 %, tests/test_experiment_meets_the_model's tolerance on this arm). Without
    the flag the same losses bias b: the check would see the difference."""
    from nsmc.identify import identify_robot
    from nsmc.identify.experiment import Program

    plant, ref, Ts = paper
    settings = ExperimentSettings(poses=2)
    model = from_model(plant, ref, Ts, poses=2)
    q0 = Program(ref, plant.tau_max, Ts, settings).poses[0]
    errs = {}
    for flag in (True, False):
        robot = _DroppingRobot(plant, q0, Ts, 0.3, flag=flag)
        ident = identify_robot(robot, ref, Ts=Ts, tau_max=plant.tau_max, settings=settings)
        assert robot.dropped > 0.2 * robot.k
        errs[flag] = float(np.max(np.abs(ident.b / model.b - 1.0)))
    assert errs[True] <= 0.06, errs
    assert errs[False] > 2 * errs[True], errs
