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
Python loop for any plant and controller (``engine="python"``,
:func:`~nsmc.sim.stepper.run_python`). ``engine="auto"`` picks the compiled one
whenever it applies, which is decided by capability (:mod:`nsmc.sim.engines`): the
controller's step is its registered compiled kernel (not a Python override), and the
plant, the post-change plant and a model-based controller's nominal model all offer
one compiled loop's dynamics arrays: ``two_link_parameters()`` (the analytic arm,
:func:`~nsmc.sim.loop.arm_closed_loop`) or ``rigid_body_model()`` (rigid-body trees such
as every :class:`~nsmc.plants.pinocchio_plant.PinocchioPlant` of revolute and
prismatic joints, :func:`~nsmc.sim.rigid_loop.rigid_closed_loop`). Both engines start
from the same prepared inputs (:func:`~nsmc.sim.setup.prepare_run`).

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

from ..controllers.base import Controller, split_diagnostics
from ..controllers.registry import spec_of
from ..errors import ConfigError
from ..io import to_jsonable
from ..plants.base import Plant
from ..trajectories import Reference
from .engines import CompiledModels, compiled_models, uses_builtin_step
from .loop import (
    STATUS_BAD_TORQUE,
    STATUS_BOUND,
    STATUS_NONFINITE,
    STATUS_OK,
    LoopControl,
    LoopPlant,
)
from .options import SimOptions
from .result import BatchResult, LoopState, SimulationResult
from .setup import RunInputs, check_sample_time, prepare_batch, prepare_run, run_samples
from .stepper import STATUS_CONTROLLER_ERROR, STATUS_PLANT_ERROR, run_python

__all__ = ["ENGINES", "engine_for", "joint_names", "run_samples", "simulate",
           "simulate_batch"]

ENGINES = ("auto", "compiled", "python")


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


def engine_for(plant: Any, controller: Controller, options: SimOptions | None = None) -> str:
    """The engine ``simulate(..., engine="auto")`` runs ``controller`` on ``plant``
    with: ``"compiled"`` (module docstring) or ``"python"``; compiles nothing."""
    opts = options if options is not None else SimOptions()
    return "python" if compiled_models(plant, controller, opts.change_plant) is None \
        else "compiled"


def run_compiled(models: CompiledModels, plant: Any, controller: Controller,
                 run: RunInputs) -> tuple[int, int]:
    """One run on its compiled loop (``models``: :func:`~nsmc.sim.engines.compiled_models`).
    Returns (status, samples run)."""
    after = run.opts.change_plant if run.opts.change_plant is not None else plant
    spec_ref = models.loop.step_ref(_spec(controller))
    status, n_run = models.loop.single(
        spec_ref,
        tuple(LoopPlant(models.plant, models.after, np.asarray(plant.tau_max, float),
                        np.asarray(after.tau_max, float), run.k_change)),
        tuple(LoopControl(controller.params_, controller.state_, models.nominal,
                          controller.needs_model)),
        run.signals(), run.options(), run.memory(), run.records())
    return int(status), int(n_run)


def _spec(controller: Controller) -> Any:
    spec = spec_of(type(controller))
    assert spec is not None  # compiled_models checked it
    return spec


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
    run = prepare_run(plant, controller, reference, duration, opts, t0=t0, q0=q0, dq0=dq0,
                      initial_error=initial_error, seed=seed, reset=reset,
                      continue_from=continue_from)
    models = None if engine == "python" else \
        compiled_models(plant, controller, opts.change_plant)
    if engine == "compiled" and models is None:
        raise ConfigError("engine", engine, "'compiled' needs a registered controller and a "
                          "plant (post-change plant, nominal model) offering a compiled "
                          "loop's arrays: two_link_parameters() or rigid_body_model()")
    q_init, dq_init = run.x[:run.m].copy(), run.x[run.m:].copy()
    error = ""
    if models is not None:
        status, n_run = run_compiled(models, plant, controller, run)
    else:
        status, n_run, error = run_python(plant, controller, run, progress)
    t, out, m = run.t, run.out, run.m
    t0 = run.t0
    sl = slice(0, n_run)
    diag = {k: v[sl].copy() for k, v in split_diagnostics(run.out_diag, m).items()}
    diag["u_cmd"] = out["u_cmd"][sl]
    # a bad torque or a failed step is caught at its own sample; a bad state after that
    # sample's hold
    if status == STATUS_CONTROLLER_ERROR:
        t_end = float(t[n_run]) if n_run < t.size else float(t0)
    else:
        t_end = ((t[n_run - 1] + (0.0 if status == STATUS_BAD_TORQUE else opts.Ts))
                 if n_run else t0)
    params = describe_run(opts, duration, t0, seed, "python" if models is None else
                          "compiled", plant, controller, reference)
    params["q0"], params["dq0"] = q_init.tolist(), dq_init.tolist()
    return SimulationResult(
        t=t[sl], q=out["q"][sl], dq=out["dq"][sl], q_d=run.qd[sl], dq_d=run.dqd[sl],
        ddq_d=run.ddqd[sl], u=out["u"][sl], q_meas=out["q_meas"][sl],
        dq_meas=out["dq_meas"][sl], diagnostics=diag, x_final=run.x.copy(),
        success=status == STATUS_OK, message=_status_message(status, t_end, opts, error),
        params=params, loop_state=LoopState.from_array(run.k0 + n_run, run.mem))


def describe_run(opts: SimOptions, duration: float, t0: float, seed: Any, engine: str,
                 plant: Any, controller: Controller, reference: Any) -> dict[str, Any]:
    """A result's ``params``: what ran, on what, with which settings."""
    return {
        "Ts": opts.Ts, "duration": duration, "t0": t0, "seed": seed, "engine": engine,
        "plant": _describe(plant), "joint_names": list(joint_names(plant)),
        "controller": {"name": controller.name, "kind": controller.kind,
                       "class": type(controller).__name__,
                       "capabilities": controller.capabilities.to_dict(),
                       "params": to_jsonable(controller.get_params())},
        "reference": to_jsonable(reference.to_dict()), "options": opts.to_dict(),
    }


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
    if change_plants is not None:
        after_list = _broadcast("change_plants", change_plants, B)
    else:  # the same post-change plant for every run, or none
        after_list = [opts.change_plant] * B
    m = int(plant_list[0].n_joints)
    models = _batch_models(plant_list, ctrl_list, after_list, opts, m)
    seed_list = list(range(B)) if seeds is None else _broadcast("seeds", seeds, B)
    run = prepare_batch(m, reference, duration, opts, seeds=seed_list,
                        initial_errors=initial_errors, record=record, stat_from=stat_from)
    for c, sd in zip(ctrl_list, seed_list, strict=True):
        c.reset(sd)
    loop = models[0].loop
    cp = np.stack([cast(np.ndarray, c.params_) for c in ctrl_list])
    cs = np.stack([cast(np.ndarray, c.state_) for c in ctrl_list])
    afters = [a if a is not None else p for p, a in zip(plant_list, after_list, strict=True)]
    status = np.zeros(B, dtype=np.int64)
    n_run = np.zeros(B, dtype=np.int64)
    loop.batch(
        loop.step_ref(_spec(ctrl_list[0])),
        tuple(LoopPlant(loop.stack([mb.plant for mb in models]),
                        loop.stack([mb.after for mb in models]),
                        np.stack([np.asarray(p.tau_max, float) for p in plant_list]),
                        np.stack([np.asarray(p.tau_max, float) for p in afters]),
                        run.k_change)),
        tuple(LoopControl(cp, cs, loop.stack([mb.nominal for mb in models]),
                          ctrl_list[0].needs_model)),
        run.signals(), run.options(), run.memory(), run.records(), status, n_run)
    for c, s_b in zip(ctrl_list, cs, strict=True):
        assert c.state_ is not None
        c.state_[...] = s_b
    t = run.t
    messages = []
    for b in range(B):
        nr = int(n_run[b])
        t_end = (t[nr - 1] + (0.0 if status[b] == STATUS_BAD_TORQUE else opts.Ts)) if nr else 0.0
        messages.append(_status_message(int(status[b]), t_end, opts))
    out = run.out
    diagnostics = split_diagnostics(run.out_diag, m)
    diagnostics["u_cmd"] = out["u_cmd"]
    last = slice(None) if record else slice(-1, None)
    return BatchResult(
        t=t[last], q_d=run.qd[last], dq_d=run.dqd[last], ddq_d=run.ddqd[last], q=out["q"],
        dq=out["dq"], u=out["u"], u_cmd=out["u_cmd"], q_meas=out["q_meas"],
        dq_meas=out["dq_meas"], diagnostics=diagnostics, sse=run.stat[:, :m],
        count=run.stat[:, m], status=status, n_run=n_run, x_final=run.x,
        success=status == STATUS_OK, message=messages, loop_memory=run.mem, record=record,
        params=[describe_run(opts, duration, 0.0, sd, "compiled", p, c, reference)
                for p, c, sd in zip(plant_list, ctrl_list, seed_list, strict=True)])


def _batch_models(plants: list[Any], controllers: list[Controller], afters: list[Any],
                  opts: SimOptions, m: int) -> list[CompiledModels]:
    """Each run's compiled arrays, after checking that every run can share one compiled
    batch: one registered controller class, every run on the same compiled loop."""
    classes = {type(c) for c in controllers}
    if len(classes) != 1:
        raise ConfigError("batch", sorted(c.__name__ for c in classes),
                          "one controller class for every run")
    opts.levant_bounds(m)
    models: list[CompiledModels] = []
    for b, (p, c, a) in enumerate(zip(plants, controllers, afters, strict=True)):
        check_sample_time(c, opts)
        if not uses_builtin_step(c):
            raise ConfigError("batch", type(c).__name__,
                              "registered controllers (a Python step cannot run in the batch)")
        mb = compiled_models(p, c, a) if int(p.n_joints) == m else None
        if mb is None or (models and mb.loop is not models[0].loop):
            raise ConfigError(f"batch run {b}", _run_description(p, c, a),
                              f"plants of {m} joints (post-change plants and nominal models "
                              "alike) offering the same compiled loop's arrays as run 0: "
                              "two_link_parameters() or rigid_body_model()")
        models.append(mb)
    return models


def _run_description(plant: Any, controller: Controller, after: Any) -> str:
    text = f"{type(controller).__name__} on {type(plant).__name__}"
    if controller.needs_model:
        text += f" (nominal {type(getattr(controller, 'nominal', None)).__name__})"
    return text + (f", then {type(after).__name__}" if after is not None else "")
