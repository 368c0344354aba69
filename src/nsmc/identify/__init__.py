"""Identification: what the sampled loop of an arm is, measured or read off its model.

``identify(plant, reference, Ts=...)`` runs the bounded experiment of
:mod:`nsmc.identify.experiment` on a simulated plant (through the simulator and its
sensor model); :func:`identify_robot` runs the same program on a robot through a
:class:`~nsmc.deploy.interface.RobotInterface`; :func:`from_model` reads the same
quantities off a plant's model. Each returns an :class:`Identification`, which every
sizing rule reads (``build_controller(name, plant, Ts, identification=ident)``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..controllers.base import Controller, joint_count
from ..errors import ConfigError
from .experiment import ExperimentSettings, IdentificationError, Program
from .model import DEFAULT_POSES, from_model, reference_poses
from .result import Identification, as_identification, load_identification

__all__ = ["ExperimentSettings", "Identification", "IdentificationError", "Program",
           "as_identification", "from_model", "identify", "identify_robot",
           "load_identification", "reference_poses", "DEFAULT_POSES"]


class _ProgramStep(Controller):
    """The experiment's program as a controller of the Python engine (it sees only the
    measured q, q' and answers with a torque)."""

    name = "identification"
    program: Any

    def __init__(self, *, n_joints: int = 2, program: Any = None) -> None:
        self._store(n_joints=n_joints, program=program)

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        joint_count("identification", self.n_joints)
        return np.zeros(1), np.zeros(1)

    def step(self, t: float, q: Any, dq: Any, qd: Any, dqd: Any, ddqd: Any) -> np.ndarray:
        return self.program.step(t, np.asarray(q, float), np.asarray(dq, float))


class _Hold:
    """A constant reference at the start pose (the simulator's record of q_d)."""

    def __init__(self, q: np.ndarray) -> None:
        self.q = np.asarray(q, float)
        self.n_joints = self.q.size
        self.period = float("inf")

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "hold", "q": self.q.tolist()}

    def evaluate(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, float)
        if t.ndim == 0:
            return self.q.copy(), np.zeros_like(self.q), np.zeros_like(self.q)
        Q = np.tile(self.q, (t.size, 1))
        return Q, np.zeros_like(Q), np.zeros_like(Q)


def identify(plant: Any, reference: Any, *, Ts: float, options: Any = None,
             settings: ExperimentSettings | None = None) -> Identification:
    """Run the identification experiment on a simulated ``plant``, starting at rest at
    ``reference``'s start pose, at sample time ``Ts`` (s), under ``options`` (a
    SimOptions: sensors, delay, substeps; its Ts must be ``Ts``).

    Raises IdentificationError if the arm leaves the experiment's envelope (the
    message names the joint, the phase and the figure)."""
    from ..sim import SimOptions, simulate

    opts = options if options is not None else SimOptions(Ts=Ts)
    if abs(opts.Ts - Ts) > 1e-12 * Ts:
        raise ConfigError("sim.Ts", opts.Ts, f"the identification's Ts = {Ts:g} s")
    tau = getattr(plant, "tau_max", None)
    program = Program(reference, tau, Ts, settings)
    m = int(plant.n_joints)
    if program.m != m:
        raise ConfigError("reference", f"{program.m} joints", f"{m} joints, as the plant")
    step = _ProgramStep(n_joints=m, program=program)
    pose = program.poses[0]
    r = simulate(plant, step, _Hold(pose), program.duration, options=opts, q0=pose,
                 dq0=np.zeros(m), engine="python")
    if not r.success and program.breach is None:
        raise IdentificationError(f"identification stopped: {r.message}")
    return program.result(reference, getattr(plant, "joint_names", ()))


def identify_robot(robot: Any, reference: Any, *, Ts: float, tau_max: Any,
                   settings: ExperimentSettings | None = None, timeout: float = 1.0,
                   joint_names: Any = ()) -> Identification:
    """Run the experiment on a robot through a RobotInterface (connected here, closed
    at the end): the robot is the clock, one command per state. The robot must be at
    rest at ``reference``'s start pose. A missing state (``timeout`` s) or a breached
    envelope stops the program with zero torque and raises IdentificationError."""
    from ..deploy.packets import COMMAND_STOP, STATE_MISSED

    program = Program(reference, tau_max, Ts, settings)
    robot.connect(timeout)
    last = None
    try:
        while not program.done:
            s = robot.read_state(timeout)
            if s is None:
                raise IdentificationError(
                    f"identification stopped: no robot state within {timeout:g} s at "
                    f"sample {program.k} of {program.n_samples}")
            last = s.sequence
            if s.flags & STATE_MISSED:
                program.previous_command_missed()
            tau = program.step(float(s.t), np.asarray(s.q, float), np.asarray(s.dq, float))
            robot.write_command(s.sequence, tau)
        s = robot.read_state(timeout)
        if s is not None:
            last = s.sequence
    finally:
        # zero torque and STOP whatever happened (the robot brakes on it), then close
        if last is not None:
            try:
                robot.write_command(last, np.zeros(program.m), COMMAND_STOP)
            except OSError:
                pass
        robot.close()
    return program.result(reference, joint_names)
