"""The sampled-data closed loop.

Timing (as Drake's discrete systems and MuJoCo's frame_skip):

* at t_k = t0 + k Ts the controller sees the state sampled at t_k (after the sensor
  model: quantisation, noise, velocity estimation) and computes u_k;
* u_k (or u_k-1 with ``delay``), clipped to the actuator limits with ``saturate``, is
  held constant over [t_k, t_k+1) while the plant is integrated with ``substeps``
  fixed RK4 steps of Ts / substeps (or the plant's own ``advance``);
* a disturbance d(t) is added to the held torque at the start of each substep;
* at the first t_k >= ``change_time`` the plant is replaced by ``change_plant``;
* after every sample the state is checked; a non-finite state, a state beyond the
  bounds or a non-finite torque ends the run with ``success=False`` and a message
  (no exception escapes a sweep).

Two engines run this same sequence: a compiled loop (``engine="compiled"``) and a
Python loop for any plant and controller (``engine="python"``). ``engine="auto"``
picks the compiled one whenever it applies, which is decided by capability:

* the controller's step is its registered compiled kernel (not a Python override);
* the plant (and the post-change plant, and a model-based controller's nominal
  model) is the analytic two-link arm (:class:`~nsmc.plants.two_link.TwoLinkArm`,
  its own compiled loop), or offers its dynamics as rigid-body arrays through
  ``rigid_body_model()`` (:class:`~nsmc.plants.rigid_body.RigidBodyModel`; every
  :class:`~nsmc.plants.pinocchio_plant.PinocchioPlant` of revolute and prismatic
  joints does), run by :func:`~nsmc.sim.rigid_loop.rigid_closed_loop`.

On the analytic arm both engines agree bit for bit. On a rigid-body tree the compiled
loop computes Pinocchio's algorithms with its own arithmetic order (its ABA, CRBA
and RNEA agree with Pinocchio's to about 1e-15 relative), so the two engines agree to
rounding, amplified by the closed loop over a run (tests/test_rigid_loop.py states
the bounds).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, cast

import numpy as np

from ..controllers.base import Controller, n_diag, split_diagnostics
from ..controllers.registry import spec_of
from ..errors import ConfigError
from ..io import to_jsonable
from ..plants.base import Plant
from ..plants.rigid_body import RigidBodyModel, rigid_body_model
from ..plants.two_link import N_ARM_PARAMS, TwoLinkArm
from ..trajectories import Reference
from .loop import (
    STATUS_BAD_TORQUE,
    STATUS_BOUND,
    STATUS_NONFINITE,
    STATUS_OK,
    actuate,
    arm_closed_loop,
    arm_closed_loop_batch,
    loop_ref,
    record_sample,
    sense,
    state_status,
)
from .options import SimOptions
from .result import BatchResult, LoopState, SimulationResult
from .rigid_loop import rigid_closed_loop, rigid_closed_loop_batch, rigid_loop_ref

ENGINES = ("auto", "compiled", "python")


# failures of user code on the Python engine (a controller's step, a plant's advance)
STATUS_CONTROLLER_ERROR = 10
STATUS_PLANT_ERROR = 11


def _status_message(status: int, t: float, opts: SimOptions, error: str = "") -> str:
    if status == STATUS_OK:
        return ""
    if status == STATUS_CONTROLLER_ERROR:
        return f"controller step failed at t = {t:.4f} s: {error}"
    if status == STATUS_PLANT_ERROR:
        return f"plant failed at t = {t:.4f} s: {error}"
    if status == STATUS_NONFINITE:
        return f"diverged: non-finite state at t = {t:.4f} s"
    if status == STATUS_BOUND:
        return (f"diverged: state beyond |q| <= {opts.max_position} rad or "
                f"|q'| <= {opts.max_velocity} rad/s at t = {t:.4f} s")
    if status == STATUS_BAD_TORQUE:
        return f"controller returned a non-finite torque at t = {t:.4f} s"
    return f"unknown status {status}"


def _uses_builtin_step(controller: Controller) -> bool:
    """True if the controller's step is its registered compiled kernel (not overridden
    in Python)."""
    cls = type(controller)
    return (spec_of(cls) is not None and cls.step is Controller.step
            and cls.nominal_terms is Controller.nominal_terms)


def check_sample_time(controller: Controller, opts: SimOptions) -> None:
    """A controller that integrates or scales by its own Ts must run at the loop's Ts
    (read from its live hyperparameters: what will run)."""
    Ts = controller.get_params().get("Ts")
    if Ts is not None and abs(float(Ts) - opts.Ts) > 1e-12 * opts.Ts:
        raise ConfigError(f"{controller.name}.Ts", Ts,
                          f"the simulator's sample time sim.Ts = {opts.Ts} s")


def _compiled_applies(plant: Any, controller: Controller, opts: SimOptions) -> bool:
    if type(plant) is not TwoLinkArm or not _uses_builtin_step(controller):
        return False
    if controller.needs_model and type(getattr(controller, "nominal", None)) is not TwoLinkArm:
        return False
    return opts.change_plant is None or type(opts.change_plant) is TwoLinkArm


def _rigid_models(plant: Any, controller: Controller, opts: SimOptions
                  ) -> tuple[RigidBodyModel, RigidBodyModel, RigidBodyModel] | None:
    """(plant, post-change plant, nominal) rigid-body arrays if the rigid-body compiled
    loop applies (module docstring), else None. The nominal is the plant's own arrays
    for a controller without a model (unused then)."""
    if not _uses_builtin_step(controller):
        return None
    m = int(plant.n_joints)
    rb = rigid_body_model(plant)
    if rb is None or rb.n_joints != m:
        return None
    rb2 = rb if opts.change_plant is None else rigid_body_model(opts.change_plant)
    if rb2 is None or rb2.n_joints != m:
        return None
    nominal = rb
    if controller.needs_model:
        nominal = rigid_body_model(getattr(controller, "nominal", None))  # type: ignore[assignment]
        if nominal is None or nominal.n_joints != m:
            return None
    return rb, rb2, nominal


def engine_for(plant: Any, controller: Controller, options: SimOptions | None = None) -> str:
    """The engine ``simulate(..., engine="auto")`` runs ``controller`` on ``plant``
    with: ``"compiled"`` (the analytic arm's loop or the rigid-body loop, module
    docstring) or ``"python"``; compiles nothing."""
    opts = options if options is not None else SimOptions()
    if _compiled_applies(plant, controller, opts) or \
            _rigid_models(plant, controller, opts) is not None:
        return "compiled"
    return "python"


#: what one run may allocate for its records, bytes, and integrate, RK4 steps (beyond
#: either the run is refused before anything is allocated, with the estimate)
MAX_RUN_BYTES = 8 * 2**30
MAX_RUN_STEPS = 2 * 10**9


def run_samples(duration: float, options: SimOptions, n_joints: int, runs: int = 1) -> int:
    """Samples of a run of ``duration`` s under ``options``, after the checks
    :func:`simulate` makes before allocating anything (ConfigError if the duration is
    not a finite number >= Ts, or the records or the integration exceed the limits)."""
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


def simulate(
    plant: Plant,
    controller: Controller,
    reference: Reference,
    duration: float,
    *,
    options: SimOptions | None = None,
    q0: Any = None,
    dq0: Any = None,
    initial_error: Any = None,
    t0: float = 0.0,
    seed: int | None = 0,
    reset: bool = True,
    continue_from: SimulationResult | None = None,
    engine: str = "auto",
    progress: bool = False,
) -> SimulationResult:
    """Simulate ``controller`` on ``plant`` tracking ``reference`` for ``duration`` s.

    Parameters
    ----------
    plant : Plant
        The simulated manipulator.
    controller : Controller
        Reset with ``seed`` first unless ``reset=False`` (continue a trained one). Its
        ``Ts``, if it has one, must equal ``options.Ts``.
    reference : Reference
        Evaluated once on the sample grid.
    duration : float
        Simulated time, s; N = round(duration / Ts) samples.
    options : SimOptions
        Timing, sensors, actuator, disturbances, plant change.
    q0, dq0 : array (m,), optional
        Initial state; default the reference at t0.
    initial_error : array (m,), optional
        Initial position error e(t0) = q_d(t0) - q(t0), rad, subtracted from q0.
    t0 : float
        Time of the first sample, s.
    continue_from : SimulationResult, optional
        Continue that run exactly: its final state, next sample time and the loop's
        memories (sample index, delayed command, previous measured position; see
        :class:`~nsmc.sim.result.LoopState`), with ``controller`` carrying on from its
        current learned state (not reset). The continued run is bit-identical to the
        uninterrupted one, sensor noise included. Excludes q0, dq0, t0,
        initial_error and reset.
    engine : {"auto", "compiled", "python"}
        See module docstring.
    progress : bool
        Show a progress bar (Python engine).
    """
    opts = options if options is not None else SimOptions()
    if engine not in ENGINES:
        raise ConfigError("engine", engine, f"one of {ENGINES}")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)
                             or seed < 0):
        raise ConfigError("seed", seed, "an integer >= 0, or None")
    if isinstance(t0, bool) or not isinstance(t0, int | float | np.number) or \
            not math.isfinite(t0):
        raise ConfigError("t0", t0, "a finite time (s)")
    m = int(plant.n_joints)
    if int(controller.n_joints) != m:
        raise ConfigError("controller.n_joints", controller.n_joints,
                          f"{m} (the plant's joint count)")
    if int(reference.n_joints) != m:
        raise ConfigError("reference", reference.to_dict(), f"a {m}-joint reference")
    check_sample_time(controller, opts)
    opts.levant_bounds(m)  # a per-joint L of another length is refused before any work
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
    k_change = N + 1
    if opts.change_time is not None:
        k_change = int(np.searchsorted(t, opts.change_time - 1e-12))
    dist = disturbance_array(opts, t, m)
    noise = noise_array(opts, N, m, skip=memory.k)

    use_arm = engine != "python" and _compiled_applies(plant, controller, opts)
    rigid = None if use_arm or engine == "python" else _rigid_models(plant, controller, opts)
    use_compiled = use_arm or rigid is not None
    if engine == "compiled" and not use_compiled:
        raise ConfigError("engine", engine, "'compiled' needs a registered controller and a "
                          "plant (post-change plant, nominal model) that is the two-link "
                          "arm or offers rigid_body_model()")

    nd = n_diag(m)
    out = {k: np.zeros((N, m)) for k in ("q", "dq", "u", "u_cmd", "q_meas", "dq_meas")}
    out_diag = np.zeros((N, nd))
    x = np.concatenate([q_init, dq_init])
    mem = memory.to_array()
    k0 = memory.k
    if rigid is not None:
        spec = spec_of(type(controller))
        assert spec is not None
        rb, rb2, nom = rigid
        change_tau = opts.change_plant.tau_max if opts.change_plant is not None else \
            plant.tau_max
        status, n_run = rigid_closed_loop(
            rb.topo, rb.body, rb.glob, rb2.topo, rb2.body, rb2.glob,
            np.asarray(plant.tau_max, float), np.asarray(change_tau, float), k_change,
            rigid_loop_ref(spec), controller.params_, controller.state_, nom.topo, nom.body,
            nom.glob, controller.needs_model, t, qd, dqd, ddqd, dist,
            opts.disturbance is not None, noise, noise.shape[0] > 1, opts.Ts, opts.substeps,
            opts.delay, opts.quant_step, opts.velocity_mode, opts.levant_bounds(m),
            opts.saturate, opts.max_position, opts.max_velocity, x, k0, mem, True, N,
            out["q"], out["dq"], out["u"], out["u_cmd"], out["q_meas"], out["dq_meas"],
            out_diag, np.zeros(m + 1))
    elif use_compiled:
        spec = spec_of(type(controller))
        assert spec is not None
        arm = cast(TwoLinkArm, plant)  # _compiled_applies checked the types
        change = cast(TwoLinkArm, opts.change_plant) if opts.change_plant is not None else arm
        nominal = cast(TwoLinkArm, getattr(controller, "nominal", None))
        pn = nominal.p if controller.needs_model else np.zeros(N_ARM_PARAMS)
        status, n_run = arm_closed_loop(
            arm.p, change.p, np.asarray(plant.tau_max, float),
            np.asarray(change.tau_max, float), k_change, loop_ref(spec), controller.params_,
            controller.state_, pn, controller.needs_model, t, qd, dqd, ddqd, dist,
            opts.disturbance is not None, noise, noise.shape[0] > 1, opts.Ts, opts.substeps,
            opts.delay, opts.quant_step, opts.velocity_mode, opts.levant_bounds(m),
            opts.saturate, opts.max_position, opts.max_velocity, x, k0, mem, True, N,
            out["q"], out["dq"],
            out["u"], out["u_cmd"], out["q_meas"], out["dq_meas"], out_diag, np.zeros(m + 1))
    error = ""
    if not use_compiled:
        status, n_run, error = _python_loop(plant, controller, t, qd, dqd, ddqd, dist, noise,
                                            opts, k_change, x, k0, mem, out, out_diag,
                                            progress)
    sl = slice(0, n_run)
    diag = {k: v[sl].copy() for k, v in split_diagnostics(out_diag, m).items()}
    diag["u_cmd"] = out["u_cmd"][sl]
    # a bad torque or a failed step is caught at its own sample; a bad state after that
    # sample's hold
    if status == STATUS_CONTROLLER_ERROR:
        t_end = float(t[n_run]) if n_run < t.size else float(t0)
    else:
        t_end = ((t[n_run - 1] + (0.0 if status == STATUS_BAD_TORQUE else opts.Ts))
                 if n_run else t0)
    params = {
        "Ts": opts.Ts, "duration": duration, "t0": t0, "seed": seed,
        "engine": "compiled" if use_compiled else "python",
        "plant": _describe(plant),
        "joint_names": list(joint_names(plant)),
        "controller": {"name": controller.name, "kind": controller.kind,
                       "class": type(controller).__name__,
                       "capabilities": controller.capabilities.to_dict(),
                       "params": to_jsonable(controller.get_params())},
        "reference": to_jsonable(reference.to_dict()), "options": opts.to_dict(),
        "q0": q_init.tolist(), "dq0": dq_init.tolist(),
    }
    return SimulationResult(
        t=t[sl], q=out["q"][sl], dq=out["dq"][sl], q_d=qd[sl], dq_d=dqd[sl], ddq_d=ddqd[sl],
        u=out["u"][sl], q_meas=out["q_meas"][sl], dq_meas=out["dq_meas"][sl],
        diagnostics=diag, x_final=x.copy(), success=status == STATUS_OK,
        message=_status_message(status, t_end, opts, error), params=params,
        loop_state=LoopState.from_array(k0 + n_run, mem))


def joint_names(plant: Any) -> tuple[str, ...]:
    """The plant's joint names, or joint1..jointm if it has none."""
    names = getattr(plant, "joint_names", None)
    m = int(plant.n_joints)
    if names is not None and len(names) == m:
        return tuple(str(n) for n in names)
    return tuple(f"joint{i + 1}" for i in range(m))


def _describe(plant: Any) -> dict[str, Any]:
    if hasattr(plant, "describe"):
        return plant.describe()
    if hasattr(plant, "params") and hasattr(plant.params, "to_dict"):
        return {"class": type(plant).__name__, **plant.params.to_dict()}
    return {"class": type(plant).__name__, "n_joints": int(plant.n_joints)}


def _python_loop(plant, controller, t, qd, dqd, ddqd, dist, noise, opts, k_change, x, k0, mem,
                 out, out_diag, progress):
    """The same sequence as the compiled loop, for any plant and controller (k0 and
    mem = [delayed command, previous measured position, estimator state] as there)."""
    m = int(plant.n_joints)
    N = t.size
    applied = np.zeros(m)
    tau_sub = np.zeros(m)
    u_prev = mem[:m].copy()
    est = mem[2 * m:].copy()
    qm = np.zeros(m)
    dqm = np.zeros(m)
    qm_prev = mem[m:2 * m].copy()
    use_noise = noise.shape[0] > 1
    use_dist = opts.disturbance is not None
    h_sub = opts.Ts / opts.substeps
    quant, vel_mode, Ts = opts.quant_step, opts.velocity_mode, opts.Ts
    lev_L = opts.levant_bounds(m)
    delay, saturate = opts.delay, opts.saturate
    max_q, max_dq = opts.max_position, opts.max_velocity
    substeps = range(opts.substeps)
    out_q, out_dq, out_u = out["q"], out["dq"], out["u"]
    out_ucmd, out_qm, out_dqm = out["u_cmd"], out["q_meas"], out["dq_meas"]
    step = controller.step
    diag = controller.diagnostics_buffer
    current = plant
    tau_max = np.asarray(current.tau_max, float)
    advance = current.advance
    status, n_run = STATUS_OK, 0
    iterator = range(N)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc="simulate", unit="sample", leave=False)
    for k in iterator:
        if k == k_change:
            current = opts.change_plant
            tau_max = np.asarray(current.tau_max, float)
            advance = current.advance
        sense(k0 + k, x, m, quant, vel_mode, Ts, noise[k if use_noise else 0], use_noise,
              qm_prev, qm, dqm, lev_L, est)
        try:
            tau_cmd = step(float(t[k]), qm, dqm, qd[k], dqd[k], ddqd[k])
            if not (isinstance(tau_cmd, np.ndarray) and tau_cmd.shape == (m,)
                    and tau_cmd.dtype == np.float64):
                tau_cmd = torque_vector(tau_cmd, m)
        except Exception as exc:  # user code: the run stops here, its samples are kept
            return STATUS_CONTROLLER_ERROR, k, _describe_error(exc)
        actuate(tau_cmd, u_prev, delay, saturate, tau_max, applied)
        bad = record_sample(k, x, applied, tau_cmd, qm, dqm, diag, out_q, out_dq, out_u,
                            out_ucmd, out_qm, out_dqm, out_diag)
        n_run = k + 1
        if bad:
            status = STATUS_BAD_TORQUE
            break
        q, dq = x[:m].copy(), x[m:].copy()
        try:
            for j in substeps:
                if use_dist:
                    np.add(applied, dist[k, j], out=tau_sub)
                q, dq = advance(q, dq, tau_sub if use_dist else applied, h_sub)
        except (FloatingPointError, ArithmeticError, np.linalg.LinAlgError):
            q = np.full(m, np.nan)
        except Exception as exc:  # user code: keep the samples up to this one
            return STATUS_PLANT_ERROR, n_run, _describe_error(exc)
        x[:m] = q
        x[m:] = dq
        status = state_status(x, max_q, max_dq)
        if status != STATUS_OK:
            break
    mem[:m] = u_prev
    mem[m:2 * m] = qm_prev
    mem[2 * m:] = est
    return status, n_run, ""


def torque_vector(tau: Any, m: int) -> np.ndarray:
    """A controller's output as m floats, else TypeError saying what it returned."""
    a = np.asarray(tau, dtype=float)
    if a.shape != (m,):
        raise TypeError(f"step returned {type(tau).__name__} of shape {np.shape(tau)}, "
                        f"not {m} torques")
    return a


def _describe_error(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def _broadcast(name: str, value: Any, B: int | None) -> list[Any]:
    """``value`` as a list of B items: a single item is repeated (as mujoco.rollout
    broadcasts a singleton), a sequence must have B items."""
    items = list(value) if isinstance(value, Sequence) and not isinstance(value, str) \
        else [value]
    if B is not None and len(items) == 1 and B > 1:
        items = items * B
    if B is not None and len(items) != B:
        raise ConfigError(name, f"{len(items)} items", f"1 or {B} (the batch size)")
    return items


def simulate_batch(
    plants: Plant | Sequence[Plant],
    controllers: Controller | Sequence[Controller],
    reference: Reference,
    duration: float,
    *,
    options: SimOptions | None = None,
    initial_errors: Any = None,
    seeds: Sequence[int] | None = None,
    change_plants: Plant | Sequence[Plant] | None = None,
    record: bool = True,
    stat_from: float | None = None,
) -> BatchResult:
    """Run B scenarios as one compiled call over a leading batch axis: two-link arms,
    or plants of one joint count that offer ``rigid_body_model()`` (URDF / Pinocchio
    arms, the compiled rigid-body loop of :mod:`nsmc.sim.rigid_loop`).

    All runs share the reference, duration and sensor/timing options; plants,
    controllers (one class, same sizes), seeds, initial errors and post-change plants
    vary per run. A single plant, controller or post-change plant is broadcast over the
    batch (a single controller is cloned per run, each with its own learned state);
    B is the length of the longest of plants, controllers and seeds. Run b's seed also
    seeds its sensor noise (so it equals :func:`simulate` with ``noise_seed =
    seeds[b]``). Runs are spread over the machine's cores (numba ``prange``). Each run
    equals :func:`simulate` of the same scenario bit for bit (tested).

    Returns
    -------
    BatchResult
        ``batch[b]`` is run b as a :class:`SimulationResult` (with ``record``); the
        stacked arrays (leading axis B) are attributes: ``q``, ``dq``, ``u``, ``u_cmd``,
        ``q_meas``, ``dq_meas``, ``diagnostics``, ``sse`` (sum of squared position
        errors per joint over t >= ``stat_from``), ``count``, ``status``, ``n_run``,
        ``x_final``, ``success``, ``message``.
    """
    opts = options if options is not None else SimOptions()
    sizes = [len(v) for v in (plants, controllers, seeds)
             if isinstance(v, Sequence) and not isinstance(v, str)]
    B = max(sizes) if sizes else 1
    plant_list = _broadcast("plants", plants, B)
    if isinstance(controllers, Controller):
        ctrl_list = [controllers] + [controllers.clone() for _ in range(B - 1)]
    else:
        ctrl_list = _broadcast("controllers", controllers, B)
    classes = {type(c) for c in ctrl_list}
    arm_batch = all(type(p) is TwoLinkArm for p in plant_list)
    models = None if arm_batch else [rigid_body_model(p) for p in plant_list]
    m = 2 if arm_batch else int(plant_list[0].n_joints)
    if len(classes) != 1 or not (arm_batch or all(
            r is not None and r.n_joints == m for r in cast(list, models))):
        raise ConfigError("batch", sorted(c.__name__ for c in classes),
                          "one controller class on two-link arm plants, or on plants of "
                          "one joint count that offer rigid_body_model()")
    opts.levant_bounds(m)
    for c in ctrl_list:
        check_sample_time(c, opts)
        if not _uses_builtin_step(c):
            raise ConfigError("batch", type(c).__name__,
                              "registered controllers (a Python step cannot run in the batch)")
        if c.needs_model and arm_batch and type(getattr(c, "nominal", None)) is not TwoLinkArm:
            raise ConfigError(f"{c.name}.nominal", getattr(c, "nominal", None),
                              "a TwoLinkArm nominal model in a batch")
        if c.needs_model and not arm_batch:
            nom = rigid_body_model(getattr(c, "nominal", None))
            if nom is None or nom.n_joints != m:
                raise ConfigError(f"{c.name}.nominal", getattr(c, "nominal", None),
                                  f"a {m}-joint nominal model offering rigid_body_model()")
    N = run_samples(duration, opts, m, B)
    t = np.arange(N) * opts.Ts
    qd, dqd, ddqd = (np.ascontiguousarray(a) for a in reference.evaluate(t))
    seed_list = list(range(B)) if seeds is None else _broadcast("seeds", seeds, B)
    params, states = [], []
    for c, sd in zip(ctrl_list, seed_list, strict=True):
        c.reset(sd)
        assert c.params_ is not None and c.state_ is not None
        params.append(c.params_)
        states.append(c.state_)
    cp = np.stack(params)
    cs = np.stack(states)
    needs_model = ctrl_list[0].needs_model
    if change_plants is not None:
        after = _broadcast("change_plants", change_plants, B)
    elif opts.change_plant is not None:  # the same post-change plant for every run
        after = [opts.change_plant] * B
    else:
        after = plant_list
    tau1 = np.stack([np.asarray(p.tau_max, float) for p in plant_list])
    tau2 = np.stack([np.asarray(p.tau_max, float) for p in after])
    if arm_batch:
        pn = np.stack([cast(Any, c).nominal.p if needs_model else np.zeros(N_ARM_PARAMS)
                       for c in ctrl_list])
        pp = np.stack([p.p for p in plant_list])
        pp2 = np.stack([p.p for p in after])
    else:
        rb1 = cast(list, models)
        rb2 = [rigid_body_model(p) for p in after]
        if any(r is None or r.n_joints != m for r in rb2):
            raise ConfigError("change_plants", [type(p).__name__ for p in after],
                              f"{m}-joint plants offering rigid_body_model()")
        rbn = ([rigid_body_model(cast(Any, c).nominal) for c in ctrl_list] if needs_model
               else rb1)
        stacked = [np.stack([getattr(r, f) for r in rs]) for rs in (rb1, rb2, rbn)
                   for f in ("topo", "body", "glob")]
    k_change = N + 1
    if opts.change_time is not None:
        k_change = int(np.searchsorted(t, opts.change_time - 1e-12))
    e0 = np.zeros((B, m)) if initial_errors is None else np.broadcast_to(
        np.asarray(initial_errors, float), (B, m))
    x = np.concatenate([qd[0] - e0, np.broadcast_to(dqd[0], (B, m))], axis=1).copy()
    # the kernel indexes dist[b] as (N or 1, substeps or 1, m): keep a 4-D array
    d_one = disturbance_array(opts, t, m)
    dist = np.ascontiguousarray(np.broadcast_to(d_one, (B,) + d_one.shape))
    if opts.noise_q or opts.noise_dq:
        noise = np.stack([noise_array(SimOptions(noise_q=opts.noise_q, noise_dq=opts.noise_dq,
                                                  noise_seed=sd), N, m) for sd in seed_list])
    else:
        noise = np.zeros((B, 1, 2 * m))
    R = N if record else 1
    nd = n_diag(m)
    out: dict[str, np.ndarray] = {
        k: np.zeros((B, R, m)) for k in ("q", "dq", "u", "u_cmd", "q_meas", "dq_meas")}
    out_diag = np.zeros((B, R, nd))
    stat = np.zeros((B, m + 1))
    status = np.zeros(B, dtype=np.int64)
    n_run = np.zeros(B, dtype=np.int64)
    mem = np.zeros((B, 4 * m))
    k_stat = 0 if stat_from is None else int(np.searchsorted(t, stat_from - 1e-12))
    spec = spec_of(type(ctrl_list[0]))
    assert spec is not None
    common = (needs_model, t, qd, dqd, ddqd, dist, opts.disturbance is not None, noise,
              noise.shape[1] > 1, opts.Ts, opts.substeps, opts.delay, opts.quant_step,
              opts.velocity_mode, opts.levant_bounds(m), opts.saturate, opts.max_position,
              opts.max_velocity, x, 0, mem, record, k_stat, out["q"], out["dq"], out["u"],
              out["u_cmd"], out["q_meas"], out["dq_meas"], out_diag, stat, status, n_run)
    if arm_batch:
        arm_closed_loop_batch(pp, pp2, tau1, tau2, k_change, loop_ref(spec), cp, cs, pn,
                              *common)
    else:
        rigid_closed_loop_batch(*stacked[:6], tau1, tau2, k_change, rigid_loop_ref(spec), cp,
                                cs, *stacked[6:], *common)
    for c, s_b in zip(ctrl_list, cs, strict=True):
        assert c.state_ is not None
        c.state_[...] = s_b
    messages = []
    for b in range(B):
        nr = int(n_run[b])
        t_end = (t[nr - 1] + (0.0 if status[b] == STATUS_BAD_TORQUE else opts.Ts)) if nr else 0.0
        messages.append(_status_message(int(status[b]), t_end, opts))
    diagnostics = split_diagnostics(out_diag, m)
    diagnostics["u_cmd"] = out["u_cmd"]
    return BatchResult(
        t=t if record else t[-1:], q_d=qd if record else qd[-1:], dq_d=dqd if record
        else dqd[-1:], ddq_d=ddqd if record else ddqd[-1:], q=out["q"], dq=out["dq"],
        u=out["u"], u_cmd=out["u_cmd"], q_meas=out["q_meas"], dq_meas=out["dq_meas"],
        diagnostics=diagnostics, sse=stat[:, :m], count=stat[:, m], status=status,
        n_run=n_run, x_final=x, success=status == STATUS_OK, message=messages,
        loop_memory=mem, record=record,
        params=[{"Ts": opts.Ts, "duration": duration, "t0": 0.0, "seed": sd,
                 "engine": "compiled", "plant": _describe(p), "joint_names":
                 list(joint_names(p)),
                 "controller": {"name": c.name, "kind": c.kind, "class": type(c).__name__,
                                "capabilities": c.capabilities.to_dict(),
                                "params": to_jsonable(c.get_params())},
                 "reference": to_jsonable(reference.to_dict()), "options": opts.to_dict()}
                for p, c, sd in zip(plant_list, ctrl_list, seed_list, strict=True)])
