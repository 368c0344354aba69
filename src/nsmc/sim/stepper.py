"""The sampled-data loop one sample at a time: the Python engine of
:func:`nsmc.sim.simulate`, and the loop of a caller that decides each torque (a
reinforcement-learning environment, an interactive session).

:class:`SampleStepper` splits the sequence at the point where the controller computes:
:meth:`~SampleStepper.observe` senses sample k (quantisation, noise, velocity
estimation), the caller picks the command (the controller's own
:meth:`~SampleStepper.controller_torque`, plus anything), and
:meth:`~SampleStepper.apply` delays, saturates, records it and integrates the plant over
the hold (disturbance, plant change, ``substeps`` steps). :func:`run_python` is
``simulate``'s Python engine: the controller's own torque at every sample. The sensor,
actuator and recording kernels are the compiled loops' own, so on the analytic arm the
two engines agree bit for bit (tests/test_simulator.py, tests/test_gym_env.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..controllers.base import Controller
from .loop import (
    STATUS_BAD_TORQUE,
    STATUS_OK,
    actuate,
    record_sample,
    sense,
    state_status,
)
from .options import SimOptions
from .setup import RunInputs, prepare_run

# failures of user code (a controller's step, a plant's advance): the run stops there
STATUS_CONTROLLER_ERROR = 10
STATUS_PLANT_ERROR = 11


class SampleStepper:
    """One closed-loop run of ``duration`` s, advanced one sample at a time.

    Parameters
    ----------
    plant, controller, reference, duration, options, initial_error, seed
        As :func:`nsmc.sim.simulate` (the controller is reset with ``seed``).

    Attributes
    ----------
    k : int
        Index of the next sample to apply (0 .. N).
    N : int
        Samples of the run.
    t, q_d, dq_d, ddq_d : ndarray
        Sample times (s) and the reference on them.
    x : ndarray (2m,)
        The true state [q, q'] now.
    q, dq, u, u_cmd, q_meas, dq_meas, diag : ndarray
        Records up to sample k, as :class:`~nsmc.sim.SimulationResult`'s.
    status : int
        ``loop.STATUS_*``: OK while running; else why the run stopped.
    error : str
        What a failing plant raised (``STATUS_PLANT_ERROR``), else "".
    """

    def __init__(self, plant: Any, controller: Controller, reference: Any, duration: float,
                 *, options: SimOptions | None = None, initial_error: Any = None,
                 seed: int = 0) -> None:
        opts = options if options is not None else SimOptions()
        self._start(plant, controller, prepare_run(plant, controller, reference, duration,
                                                   opts, initial_error=initial_error,
                                                   seed=seed))

    @classmethod
    def on(cls, plant: Any, controller: Controller, run: RunInputs) -> SampleStepper:
        """A stepper over prepared inputs (:func:`~nsmc.sim.setup.prepare_run`); its
        records are written into ``run``'s buffers and its memories into ``run.mem``
        when the run ends (:meth:`close`)."""
        self = cls.__new__(cls)
        self._start(plant, controller, run)
        return self

    def _start(self, plant: Any, controller: Controller, run: RunInputs) -> None:
        opts, m = run.opts, run.m
        self.plant, self.controller, self.options, self.m, self.run = \
            plant, controller, opts, m, run
        self.N, self.t, self.k_change, self.x = run.N, run.t, run.k_change, run.x
        self.q_d, self.dq_d, self.ddq_d = run.qd, run.dqd, run.ddqd
        self._k0 = run.k0
        self._dist, self._noise, self._use_noise = run.dist, run.noise, run.use_noise
        self._use_dist = opts.disturbance is not None
        self._u_prev = run.mem[:m].copy()
        self._qm_prev = run.mem[m:2 * m].copy()
        self._est = run.mem[2 * m:].copy()
        self._lev_L = opts.levant_bounds(m)
        self._h_sub = opts.Ts / opts.substeps
        self.qm, self.dqm = np.zeros(m), np.zeros(m)
        self._applied, self._tau_sub = np.zeros(m), np.zeros(m)
        out = run.out
        self.q, self.dq, self.u, self.u_cmd, self.q_meas, self.dq_meas = (
            out["q"], out["dq"], out["u"], out["u_cmd"], out["q_meas"], out["dq_meas"])
        self.diag = run.out_diag
        self._current = plant
        self._tau_max = np.asarray(plant.tau_max, float)
        self.k = 0
        self._sensed = -1
        self.status = STATUS_OK
        self.error = ""

    @property
    def done(self) -> bool:
        """The run ended: all N samples applied, or stopped early (:attr:`status`)."""
        return self.k >= self.N or self.status != STATUS_OK

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        """Sense sample k (once per sample): measured q (rad), q' (rad/s), views of
        buffers that the next sample overwrites."""
        if self.done:
            raise RuntimeError("the run has ended")
        k, o = self.k, self.options
        if self._sensed != k:
            if k == self.k_change:
                self._current = o.change_plant
                self._tau_max = np.asarray(self._current.tau_max, float)
            sense(self._k0 + k, self.x, self.m, o.quant_step, o.velocity_mode, o.Ts,
                  self._noise[k if self._use_noise else 0], self._use_noise, self._qm_prev,
                  self.qm, self.dqm, self._lev_L, self._est)
            self._sensed = k
        return self.qm, self.dqm

    def controller_torque(self) -> np.ndarray:
        """The controller's command at sample k, N m (its step: learning included)."""
        self.observe()
        k = self.k
        tau = self.controller.step(float(self.t[k]), self.qm, self.dqm, self.q_d[k],
                                   self.dq_d[k], self.ddq_d[k])
        if not (isinstance(tau, np.ndarray) and tau.shape == (self.m,)
                and tau.dtype == np.float64):
            tau = torque_vector(tau, self.m)
        return tau

    def apply(self, tau_cmd: np.ndarray, diagnostics: np.ndarray | None = None) -> int:
        """Hold ``tau_cmd`` (N m; delayed and saturated as the options say) over sample
        k's period and integrate the plant; returns :attr:`status`. ``diagnostics``: the
        controller's diagnostics row to record (default: its buffer)."""
        self.observe()
        k, o, m = self.k, self.options, self.m
        actuate(tau_cmd, self._u_prev, o.delay, o.saturate, self._tau_max, self._applied)
        diag = self.controller.diagnostics_buffer if diagnostics is None else diagnostics
        bad = record_sample(k, self.x, self._applied, tau_cmd, self.qm, self.dqm, diag,
                            self.q, self.dq, self.u, self.u_cmd, self.q_meas, self.dq_meas,
                            self.diag)
        self.k = k + 1
        if bad:
            self.status = STATUS_BAD_TORQUE
            return self.status
        q, dq = self.x[:m].copy(), self.x[m:].copy()
        advance, h, use_dist = self._current.advance, self._h_sub, self._use_dist
        try:
            for j in range(o.substeps):
                if use_dist:
                    np.add(self._applied, self._dist[k, j], out=self._tau_sub)
                q, dq = advance(q, dq, self._tau_sub if use_dist else self._applied, h)
        except (FloatingPointError, ArithmeticError, np.linalg.LinAlgError):
            q = np.full(m, np.nan)
        except Exception as exc:  # the plant's own code: the run stops here
            self.status, self.error = STATUS_PLANT_ERROR, describe_error(exc)
            return self.status
        self.x[:m] = q
        self.x[m:] = dq
        self.status = state_status(self.x, o.max_position, o.max_velocity)
        return self.status

    def close(self) -> None:
        """Write the loop's memories (delayed command, previous measured position,
        velocity estimator) into the inputs' ``mem``, for a continued run."""
        m, mem = self.m, self.run.mem
        mem[:m] = self._u_prev
        mem[m:2 * m] = self._qm_prev
        mem[2 * m:] = self._est


def run_python(plant: Any, controller: Controller, run: RunInputs,
               progress: bool = False) -> tuple[int, int, str]:
    """``simulate``'s Python engine: the controller's own command at every sample of
    ``run``, for any plant and controller. Returns (status, samples run, what a
    failing controller or plant raised)."""
    loop = SampleStepper.on(plant, controller, run)
    iterator: Any = range(loop.N)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc="simulate", unit="sample", leave=False)
    status, error = STATUS_OK, ""
    for _ in iterator:
        loop.observe()
        try:
            tau_cmd = loop.controller_torque()
        except Exception as exc:  # user code: the run stops here, its samples are kept
            status, error = STATUS_CONTROLLER_ERROR, describe_error(exc)
            break
        status = loop.apply(tau_cmd)
        if status != STATUS_OK:
            error = loop.error
            break
    loop.close()
    return status, loop.k, error


def torque_vector(tau: Any, m: int) -> np.ndarray:
    """A controller's output as m floats, else TypeError saying what it returned."""
    a = np.asarray(tau, dtype=float)
    if a.shape != (m,):
        raise TypeError(f"step returned {type(tau).__name__} of shape {np.shape(tau)}, "
                        f"not {m} torques")
    return a


def describe_error(exc: BaseException) -> str:
    """An exception as one line: its type and the first line of its message."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")
