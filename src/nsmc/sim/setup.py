"""What a run is given before its first sample, made once for every engine.

:func:`prepare_run` (one run) and :func:`prepare_batch` (B runs over a leading axis)
check the run, evaluate the reference on the sample grid, draw the disturbances and
the sensor noise, set the initial state and the loop's memories, and allocate the
records: a :class:`RunInputs`, whose groups (:meth:`RunInputs.signals`,
:meth:`~RunInputs.options`, :meth:`~RunInputs.memory`, :meth:`~RunInputs.records`) are
the arguments of the compiled loops (:mod:`nsmc.sim.loop`) and what the Python engine
(:class:`~nsmc.sim.stepper.SampleStepper`) reads.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controllers.base import Controller, n_diag
from ..errors import ConfigError
from .loop import LoopMemory, LoopOptions, LoopRecords, LoopSignals
from .options import SimOptions
from .result import LoopState

#: what one run may allocate for its records, bytes, and integrate, RK4 steps (beyond
#: either the run is refused before anything is allocated, with the estimate)
MAX_RUN_BYTES = 8 * 2**30
MAX_RUN_STEPS = 2 * 10**9

#: the records of a run, each (N, m) (with a leading B in a batch)
RECORDS = ("q", "dq", "u", "u_cmd", "q_meas", "dq_meas")


def run_samples(duration: float, options: SimOptions, n_joints: int, runs: int = 1) -> int:
    """Samples of a run of ``duration`` s under ``options``, after the checks
    :func:`~nsmc.sim.simulate` makes before allocating anything (ConfigError if the
    duration is not a finite number >= Ts, or the records or the integration exceed
    the limits)."""
    return _grid(duration, options.Ts, n_joints, options.substeps, runs,
                 options.disturbance is not None)


def _grid(duration: float, Ts: float, m: int = 2, substeps: int = 1, runs: int = 1,
          disturbed: bool = False) -> int:
    """Samples of a run of ``duration`` s; ConfigError for a duration that is not a
    finite number >= Ts, or a run whose records or integration would exceed the limits
    (:data:`MAX_RUN_BYTES`, :data:`MAX_RUN_STEPS`)."""
    if not (isinstance(duration, int | float) and not isinstance(duration, bool)
            and np.isfinite(duration) and duration >= Ts * (1 - 1e-9)):
        raise ConfigError("duration", duration, f"a duration >= Ts = {Ts} s")
    samples = duration / Ts
    # per sample: q, dq, u, u_cmd, q_meas, dq_meas, the reference (3), noise (2),
    # disturbances per substep (if any), and the diagnostics (3m + 3m^2), float64
    per_sample = 8 * runs * (11 * m + (substeps * m if disturbed else 0) + n_diag(m))
    if samples * per_sample > MAX_RUN_BYTES:
        raise ConfigError("duration", duration,
                          f"a run of at most {MAX_RUN_BYTES / 2**30:g} GiB of records: "
                          f"{samples:.3g} samples at Ts = {Ts} s would need "
                          f"{samples * per_sample / 2**30:.3g} GiB")
    if samples * substeps * runs > MAX_RUN_STEPS:
        raise ConfigError("sim.substeps" if substeps > 1000 else "duration",
                          substeps if substeps > 1000 else duration,
                          f"at most {MAX_RUN_STEPS:.3g} integration steps: {samples:.3g} "
                          f"samples x {substeps} substeps would be "
                          f"{samples * substeps * runs:.3g}")
    return int(round(samples))


def sample_times(t0: float, N: int, Ts: float) -> np.ndarray:
    """t_k = (k0 + k) Ts when t0 lies on the sample grid (k0 = t0 / Ts), else t0 + k Ts.

    Building times from the integer sample index makes a run resumed at t0 = k0 Ts see
    bit-identical sample times (and reference values) to an uninterrupted run.
    """
    k0 = round(t0 / Ts)
    if abs(k0 * Ts - t0) <= 1e-9 * Ts:
        return (k0 + np.arange(N)) * Ts
    return t0 + np.arange(N) * Ts


def disturbance_array(opts: SimOptions, t: np.ndarray, m: int) -> np.ndarray:
    """d at the start of every substep of every sample t_k: shape (N, substeps, m)."""
    N = t.size
    if opts.disturbance is None:
        return np.zeros((1, 1, m))
    h = opts.Ts / opts.substeps
    ts = t[:, None] + np.arange(opts.substeps)[None, :] * h
    d = np.array([np.broadcast_to(np.asarray(opts.disturbance(float(t)), float), (m,))
                  for t in ts.ravel()])
    return d.reshape(N, opts.substeps, m)


def noise_array(opts: SimOptions, N: int, m: int, skip: int = 0) -> np.ndarray:
    """Sensor noise of samples skip .. skip + N - 1 of the stream seeded by
    ``noise_seed`` (a continued run takes up the stream where its first part stopped)."""
    if opts.noise_q == 0.0 and opts.noise_dq == 0.0:
        return np.zeros((1, 2 * m))
    rng = np.random.default_rng(opts.noise_seed)
    if skip > 0:
        rng.standard_normal((skip, 2 * m))
    z = rng.standard_normal((N, 2 * m))
    z[:, :m] *= opts.noise_q
    z[:, m:] *= opts.noise_dq
    return z


def initial_state(reference: Any, t0: float, q0: Any, dq0: Any, initial_error: Any,
                  m: int) -> tuple[np.ndarray, np.ndarray]:
    """(q, q') at t0: the reference's unless given, less ``initial_error``."""
    qd0, dqd0, _ = reference.evaluate(np.array([t0]))
    q = qd0[0].copy() if q0 is None else np.asarray(q0, float).copy()
    dq = dqd0[0].copy() if dq0 is None else np.asarray(dq0, float).copy()
    if q.shape != (m,) or dq.shape != (m,):
        raise ConfigError("q0/dq0", (q0, dq0), f"vectors of {m} joint values")
    # a non-finite initial state is the caller's, not a controller's, fault
    if not np.all(np.isfinite(q)):
        raise ConfigError("q0" if q0 is not None else "reference", q.tolist(),
                          "finite initial joint positions (rad)")
    if not np.all(np.isfinite(dq)):
        raise ConfigError("dq0" if dq0 is not None else "reference", dq.tolist(),
                          "finite initial joint velocities (rad/s)")
    if initial_error is not None:
        e0 = np.asarray(initial_error, float)
        if e0.shape not in ((), (m,)) or not np.all(np.isfinite(e0)):
            raise ConfigError("initial_error", initial_error,
                              f"a finite number or {m} joint values (rad)")
        q = q - np.broadcast_to(e0, (m,))
    return q, dq


def check_sample_time(controller: Controller, opts: SimOptions) -> None:
    """A controller that integrates or scales by its own Ts must run at the loop's Ts
    (read from its live hyperparameters: what will run)."""
    Ts = controller.get_params().get("Ts")
    if Ts is not None and abs(float(Ts) - opts.Ts) > 1e-12 * opts.Ts:
        raise ConfigError(f"{controller.name}.Ts", Ts,
                          f"the simulator's sample time sim.Ts = {opts.Ts} s")


def check_joints(plant: Any, controller: Controller, reference: Any,
                 opts: SimOptions) -> int:
    """The plant's joint count m, after checking that the controller and the reference
    have m joints, the controller runs at the loop's Ts and a per-joint option has one
    value or m."""
    m = int(plant.n_joints)
    if int(controller.n_joints) != m:
        raise ConfigError("controller.n_joints", controller.n_joints,
                          f"{m} (the plant's joint count)")
    if int(reference.n_joints) != m:
        raise ConfigError("reference", reference.to_dict(), f"a {m}-joint reference")
    check_sample_time(controller, opts)
    opts.levant_bounds(m)  # a per-joint L of another length is refused before any work
    return m


def change_index(opts: SimOptions, t: np.ndarray) -> int:
    """The first sample at which the plant change acts (past the end if none)."""
    if opts.change_time is None:
        return t.size + 1
    return int(np.searchsorted(t, opts.change_time - 1e-12))


@dataclass
class RunInputs:
    """Everything one run (or, with a leading axis B on the per-run arrays, a batch)
    starts from: the sample grid and the reference on it, disturbances, sensor noise,
    the initial state and memories, and the record buffers."""

    opts: SimOptions
    m: int
    t0: float
    t: np.ndarray
    qd: np.ndarray
    dqd: np.ndarray
    ddqd: np.ndarray
    k_change: int
    dist: np.ndarray
    noise: np.ndarray
    use_noise: bool
    x: np.ndarray
    k0: int
    mem: np.ndarray
    out: dict[str, np.ndarray]
    out_diag: np.ndarray
    stat: np.ndarray
    record: bool = True
    k_stat: int = 0

    @property
    def N(self) -> int:
        return int(self.t.size)

    # the groups as plain tuples (the compiled loops take them so, numba typing a named
    # tuple as another type than the tuples the batch kernels build per run)
    def signals(self) -> tuple[Any, ...]:
        """:class:`~nsmc.sim.loop.LoopSignals`, as the compiled loops take it."""
        return tuple(LoopSignals(t=self.t, qd=self.qd, dqd=self.dqd, ddqd=self.ddqd,
                                 dist=self.dist, use_dist=self.opts.disturbance is not None,
                                 noise=self.noise, use_noise=self.use_noise))

    def options(self) -> tuple[Any, ...]:
        """:class:`~nsmc.sim.loop.LoopOptions`."""
        o = self.opts
        return tuple(LoopOptions(Ts=o.Ts, substeps=o.substeps, delay=o.delay,
                                 quant=o.quant_step, vel_mode=o.velocity_mode,
                                 lev_L=o.levant_bounds(self.m), saturate=o.saturate,
                                 max_q=o.max_position, max_dq=o.max_velocity))

    def memory(self) -> tuple[Any, ...]:
        """:class:`~nsmc.sim.loop.LoopMemory`."""
        return tuple(LoopMemory(x=self.x, k0=self.k0, mem=self.mem))

    def records(self) -> tuple[Any, ...]:
        """:class:`~nsmc.sim.loop.LoopRecords`."""
        o = self.out
        return tuple(LoopRecords(record=self.record, k_stat=self.k_stat, q=o["q"], dq=o["dq"],
                                 u=o["u"], u_cmd=o["u_cmd"], q_meas=o["q_meas"],
                                 dq_meas=o["dq_meas"], diag=self.out_diag, stat=self.stat))


def _buffers(lead: tuple[int, ...], R: int, m: int
             ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    out = {k: np.zeros(lead + (R, m)) for k in RECORDS}
    return out, np.zeros(lead + (R, n_diag(m))), np.zeros(lead + (m + 1,))


def prepare_run(plant: Any, controller: Controller, reference: Any, duration: float,
                opts: SimOptions, *, t0: float = 0.0, q0: Any = None, dq0: Any = None,
                initial_error: Any = None, seed: int | None = 0, reset: bool = True,
                continue_from: Any = None) -> RunInputs:
    """One run's inputs (module docstring); resets ``controller`` with ``seed`` when
    ``reset`` or it has not run. ``continue_from``: a
    :class:`~nsmc.sim.SimulationResult` whose final state, next sample time and loop
    memories the run starts from (then q0, dq0, t0, initial_error and reset are
    ignored)."""
    m = check_joints(plant, controller, reference, opts)
    memory = LoopState.start(m)
    if continue_from is not None:
        memory = continue_from.loop_state
        if controller.state_ is None:
            raise ConfigError("continue_from", "a result",
                              "a controller that has run (its learned state continues)")
        if memory.u_prev.shape != (m,) or continue_from.t.size == 0:
            raise ConfigError("continue_from", f"a result with {continue_from.t.size} "
                              f"samples of {memory.u_prev.size} joints",
                              f"a non-empty result of this {m}-joint plant")
        t0 = float(continue_from.t[-1]) + opts.Ts
        x_end = np.asarray(continue_from.x_final, float)
        q0, dq0, initial_error, reset = x_end[:m], x_end[m:], None, False
    N = run_samples(duration, opts, m)
    t = sample_times(t0, N, opts.Ts)
    qd, dqd, ddqd = (np.ascontiguousarray(a) for a in reference.evaluate(t))
    q_init, dq_init = initial_state(reference, t0, q0, dq0, initial_error, m)
    if reset or controller.state_ is None:
        controller.reset(seed)
    noise = noise_array(opts, N, m, skip=memory.k)
    out, out_diag, stat = _buffers((), N, m)
    return RunInputs(opts=opts, m=m, t0=t0, t=t, qd=qd, dqd=dqd, ddqd=ddqd,
                     k_change=change_index(opts, t), dist=disturbance_array(opts, t, m),
                     noise=noise, use_noise=noise.shape[0] > 1,
                     x=np.concatenate([q_init, dq_init]), k0=memory.k,
                     mem=memory.to_array(), out=out, out_diag=out_diag, stat=stat)


def prepare_batch(m: int, reference: Any, duration: float, opts: SimOptions, *,
                  seeds: list[int], initial_errors: Any = None, record: bool = True,
                  stat_from: float | None = None) -> RunInputs:
    """The inputs of B = len(seeds) runs of m joints from t = 0 (per-run arrays with a
    leading axis B): run b starts at the reference less ``initial_errors`` (one or B
    rows) and its sensor noise is seeded by seeds[b]; without ``record`` only the last
    sample is kept and the squared error from ``stat_from`` on is accumulated."""
    B = len(seeds)
    N = run_samples(duration, opts, m, B)
    t = np.arange(N) * opts.Ts
    qd, dqd, ddqd = (np.ascontiguousarray(a) for a in reference.evaluate(t))
    e0 = np.zeros((B, m)) if initial_errors is None else np.broadcast_to(
        np.asarray(initial_errors, float), (B, m))
    x = np.concatenate([qd[0] - e0, np.broadcast_to(dqd[0], (B, m))], axis=1).copy()
    # the kernel indexes dist[b] as (N or 1, substeps or 1, m): keep a 4-D array
    d_one = disturbance_array(opts, t, m)
    dist = np.ascontiguousarray(np.broadcast_to(d_one, (B,) + d_one.shape))
    if opts.noise_q or opts.noise_dq:
        noise = np.stack([noise_array(SimOptions(noise_q=opts.noise_q, noise_dq=opts.noise_dq,
                                                  noise_seed=sd), N, m) for sd in seeds])
    else:
        noise = np.zeros((B, 1, 2 * m))
    out, out_diag, stat = _buffers((B,), N if record else 1, m)
    k_stat = 0 if stat_from is None else int(np.searchsorted(t, stat_from - 1e-12))
    return RunInputs(opts=opts, m=m, t0=0.0, t=t, qd=qd, dqd=dqd, ddqd=ddqd,
                     k_change=change_index(opts, t), dist=dist, noise=noise,
                     use_noise=noise.shape[1] > 1, x=x, k0=0, mem=np.zeros((B, 4 * m)),
                     out=out, out_diag=out_diag, stat=stat, record=record, k_stat=k_stat)
