"""The sampled-data loop one sample at a time, for a caller that decides each torque
(a reinforcement-learning environment, an interactive session).

:class:`SampleStepper` runs the sequence of :func:`nsmc.sim.simulate`'s Python engine,
split at the point where the controller computes: :meth:`~SampleStepper.observe`
senses sample k (quantisation, noise, velocity estimation), the caller picks the
command (the controller's own :meth:`~SampleStepper.controller_torque`, plus anything),
and :meth:`~SampleStepper.apply` delays, saturates, records it and integrates the plant
over the hold (disturbance, plant change, ``substeps`` steps). With the controller's
own torque at every sample the records equal :func:`~nsmc.sim.simulate`'s bit for bit
(tests/test_gym_env.py), on both engines (they agree bit for bit on the analytic arm).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..controllers.base import Controller, n_diag
from ..errors import ConfigError
from .loop import (
    STATUS_BAD_TORQUE,
    STATUS_OK,
    actuate,
    record_sample,
    sense,
    state_status,
)
from .options import SimOptions
from .simulator import (
    check_sample_time,
    disturbance_array,
    initial_state,
    noise_array,
    run_samples,
    sample_times,
    torque_vector,
)

#: the run went on past an exception of the plant's own ``advance``
STATUS_PLANT_FAILED = 11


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
    q, dq, u, u_cmd, q_meas, dq_meas, diag : ndarray
        Records up to sample k, as :class:`~nsmc.sim.SimulationResult`'s.
    status : int
        ``loop.STATUS_*``: OK while running; else why the run stopped.
    """

    def __init__(self, plant: Any, controller: Controller, reference: Any, duration: float,
                 *, options: SimOptions | None = None, initial_error: Any = None,
                 seed: int = 0) -> None:
        opts = options if options is not None else SimOptions()
        m = int(plant.n_joints)
        if int(controller.n_joints) != m:
            raise ConfigError("controller.n_joints", controller.n_joints,
                              f"{m} (the plant's joint count)")
        check_sample_time(controller, opts)
        self.plant, self.controller, self.options, self.m = plant, controller, opts, m
        self.N = run_samples(duration, opts, m)
        self.t = sample_times(0.0, self.N, opts.Ts)
        self.q_d, self.dq_d, self.ddq_d = (np.ascontiguousarray(a)
                                           for a in reference.evaluate(self.t))
        q, dq = initial_state(reference, 0.0, None, None, initial_error, m)
        controller.reset(seed)
        self.x = np.concatenate([q, dq])
        self.k_change = self.N + 1
        if opts.change_time is not None:
            self.k_change = int(np.searchsorted(self.t, opts.change_time - 1e-12))
        self._dist = disturbance_array(opts, self.t, m)
        self._noise = noise_array(opts, self.N, m)
        self._use_noise = self._noise.shape[0] > 1
        self._u_prev = np.zeros(m)
        self._qm_prev = np.zeros(m)
        self._est = np.zeros(2 * m)
        self._lev_L = opts.levant_bounds(m)
        self.qm, self.dqm = np.zeros(m), np.zeros(m)
        self._applied, self._tau_sub = np.zeros(m), np.zeros(m)
        self.q, self.dq, self.u, self.u_cmd, self.q_meas, self.dq_meas = (
            np.zeros((self.N, m)) for _ in range(6))
        self.diag = np.zeros((self.N, n_diag(m)))
        self._current = plant
        self._tau_max = np.asarray(plant.tau_max, float)
        self.k = 0
        self._sensed = -1
        self.status = STATUS_OK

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
            sense(k, self.x, self.m, o.quant_step, o.velocity_mode, o.Ts,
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
        h = o.Ts / o.substeps
        use_dist = o.disturbance is not None
        try:
            for j in range(o.substeps):
                if use_dist:
                    np.add(self._applied, self._dist[k, j], out=self._tau_sub)
                q, dq = self._current.advance(q, dq, self._tau_sub if use_dist
                                              else self._applied, h)
        except (FloatingPointError, ArithmeticError, np.linalg.LinAlgError):
            q = np.full(m, np.nan)
        except Exception:  # the plant's own code: the run stops here
            self.status = STATUS_PLANT_FAILED
            return self.status
        self.x[:m] = q
        self.x[m:] = dq
        self.status = state_status(self.x, o.max_position, o.max_velocity)
        return self.status
