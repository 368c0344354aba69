"""``nsmc suite``: every controller on the standard arms under the faults that matter.

The grid is arm x scenario x controller x seed:

* arms: the standard arm registry (:mod:`nsmc.plants.arms`, ``docs/arms.md``), each with
  its own reference, sample time and torque limits, config files (``FILE.toml``: its
  plant, e.g. a user's own ``[plant] python = ...``, periodic reference and Ts, named
  by the file's stem), and optionally a generated population (``population:N[:SEED]``:
  :func:`nsmc.plants.population`), each of its arms recorded with the spec that
  regenerates it (:func:`expand_arms`);
* scenarios: the suite-scenario registry (:mod:`.conditions`);
* controllers: every registered preset (:func:`nsmc.controllers.registry.presets`)
  but the variants of another (``smc_sign``, ``smc_sat``, ``smc_sigmoid``: ``smc`` with
  its switching fixed; run when named), each built for the arm by its own sizing rule
  from the arm's limits and reference (no per-arm tuning). A controller that cannot be
  built for an arm (a ConfigError of its sizing rule) and a scenario that cannot apply
  to it are *not applicable* cells with the reason; a scenario that changes only the
  nominal model (``model_only``) is run by the model-based controllers only, the
  others' nominal runs standing for it;
* seeds: Monte Carlo run ``s`` draws its initial error from seed ``s``
  (:func:`.conditions.initial_error`), resets the controller's learned state
  with ``s`` and seeds the sensor noise with ``s``.

Every run is a pipeline :class:`~.pipeline.Scenario`; its metrics are the metric
registry's over the final reference cycle. A cell (arm, scenario, controller) is one
Dask task (threads, local processes or a ``tcp://`` scheduler, as ``nsmc sweep``);
on the compiled two-link arms its seeds run as one batch of the compiled engine
(:func:`nsmc.sim.simulate_batch`, equal to single runs bit for bit), elsewhere one by
one. Each run writes ``runs/<id>.npz`` (compressed; the trajectories from which every
table number is recomputed) and then ``points/<id>.json`` (its metrics and exact
config), each atomically; a run whose files exist is not run again, so a killed suite
resumes with nothing lost or duplicated. At the end: ``suite.json``, ``suite.csv``
(one row per run and joint), ``suite.parquet`` (the same columns; with pyarrow),
``leaderboard.md``, ``leaderboard.html`` and the figures.
"""

from __future__ import annotations

import csv
import functools
import hashlib
import io
import json
import math
import re
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, cast

import numpy as np

from ... import __version__
from ...controllers.registry import build_controller, preset, presets, spec_of
from ...errors import ConfigError
from ...experiments.parallel import (
    check_scheduler,
    compute_tasks,
    folder_lock,
    scheduler_client,
)
from ...io import (
    atomic_path,
    atomic_write_text,
    output_folder,
    remove_stale_temporaries,
    to_jsonable,
    write_json,
)
from ...metrics import cycle_rms_error, evaluate
from ...plugins import load_from_environment
from ...scenario import Scenario, covers
from ...sim import SimOptions, SimulationResult, simulate_batch
from .conditions import (
    ArmContext,
    ConditionSetup,
    NotApplicable,
    acceleration_bound,
    initial_error,
    inverse_dynamics_peak,
    substeps_for,
    suite_condition,
    suite_conditions,
)

#: the metrics of a suite row, in CSV order: the issue's columns first (worst_cycle_rms
#: is the registry's worst_cycle_rms_error), then the others that the saved runs
#: recompute (every one a function of t, q, q', q_d, q_d', u and the torque limits)
COLUMNS = {
    "rms_error": "rms_error",
    "worst_cycle_rms": "worst_cycle_rms_error",
    "max_abs_error": "max_abs_error",
    "chattering_index": "chattering_index",
    "saturation_fraction": "saturation_fraction",
    "control_rms": "control_rms",
    "peak_control": "peak_control",
    "hf_power_ratio": "hf_power_ratio",
    "rms_velocity_error": "rms_velocity_error",
    "worst_cycle_chattering_index": "worst_cycle_chattering_index",
    "cycles_to_settle": "cycles_to_settle",
}


@dataclass(frozen=True)
class Mode:
    """How much a suite runs: Monte Carlo runs per cell and reference cycles per run.

    Attributes
    ----------
    name : str
        "full" or "quick".
    seeds : int
        Runs per cell (seeds 0 .. seeds - 1).
    cycles : int
        Reference cycles per run on the compiled (analytic two-link) arms, at least.
    min_duration : float
        ... and at least this long, s (whole cycles): short-period arms get as much
        time to learn as the others.
    cycles_model_arms : float
        Reference cycles per run on the arms simulated in Python (Pinocchio: UR5,
        Panda), whose runs cost ~30x more per simulated second.
    """

    name: str
    seeds: int
    cycles: int
    min_duration: float
    cycles_model_arms: float


FULL = Mode("full", seeds=10, cycles=5, min_duration=20.0, cycles_model_arms=2)
QUICK = Mode("quick", seeds=1, cycles=2, min_duration=0.0, cycles_model_arms=0.5)


@dataclass(frozen=True)
class Plan:
    """The suite's grid after planning: the cells to run and those not applicable."""

    cells: list[dict[str, Any]]
    not_applicable: list[dict[str, Any]]
    arms: dict[str, dict[str, Any]]
    scenarios: dict[str, dict[str, Any]]
    controllers: list[str]
    mode: Mode
    #: the effort budget of the leaderboard's ranking: this multiple of the chattering
    #: of the smoothest tracking controller of each cell (:mod:`.report`)
    effort_budget: float = 10.0


# --- arms ----------------------------------------------------------------------------
#: an arms item that asks for a generated population: population:N[:SEED]
POPULATION_SPEC = re.compile(r"^population:(\d+)(?::(\d+))?$")
#: at most this many generated arms per suite
POPULATION_MAX = 1000
_SAFE_NAME = re.compile(r"^[A-Za-z0-9_-]+$")


def _arm_registry() -> dict[str, Any]:
    from ...plants.arms import arms

    return arms()


def _population_generator() -> Any:
    """:func:`nsmc.plants.population.population` (imported when asked for: it needs
    Pinocchio), or a ConfigError that says it is not in this installation."""
    import importlib

    try:
        return importlib.import_module("nsmc.plants.population").population
    except ImportError as exc:
        raise ConfigError("--arms", "population", f"the population generator is "
                          f"unavailable in this installation ({exc}; it needs "
                          "nsmc[pinocchio]); use registered arm names") from None


@functools.lru_cache(maxsize=16)
def _population(spec: str) -> tuple[Any, ...]:
    m = POPULATION_SPEC.match(spec)
    if m is None:
        raise ConfigError("--arms", spec, "population:N or population:N:SEED")
    n, seed = int(m.group(1)), int(m.group(2) or 0)
    return tuple(_population_generator()(n, seed))


def expand_arms(items: Sequence[str] | None) -> dict[str, str | None]:
    """Arm name -> its source: None for a registered arm, the ``population:N:SEED`` spec
    for a generated one (a worker regenerates it from the spec).

    ``items``: registered names and ``population:N[:SEED]`` (SEED 0 by default); None:
    every registered arm. Population items alone run beside every registered arm; with
    names, beside those.
    """
    registry = list(_arm_registry())
    if items is None:
        return dict.fromkeys(registry)
    configs = [i for i in items if i.endswith(".toml")]
    items = [i for i in items if not i.endswith(".toml")]
    if configs and not items:  # config arms alone run alone
        return _config_arms(configs, {})
    names = [i for i in items if not i.startswith("population")]
    specs = [i for i in items if i.startswith("population")]
    bad = next((n for n in names if n not in registry), None)
    if bad is not None or not items:
        raise ConfigError("--arms", bad if bad is not None else ",".join(items),
                          f"comma-separated names from: {', '.join(registry)}, or "
                          f"population:N[:SEED]")
    out: dict[str, str | None] = dict.fromkeys(names or registry)
    for item in specs:
        m = POPULATION_SPEC.match(item)
        if m is None or not 1 <= int(m.group(1)) <= POPULATION_MAX:
            raise ConfigError("--arms", item, f"population:N[:SEED] with 1 <= N <= "
                                              f"{POPULATION_MAX} and SEED an integer >= 0")
        spec = f"population:{int(m.group(1))}:{int(m.group(2) or 0)}"
        generated = _population(spec)
        for a in generated:
            name = getattr(a, "name", None)
            if not (isinstance(name, str) and _SAFE_NAME.match(name)) or name in out:
                raise ConfigError("--arms", item, f"a generator whose arms have distinct "
                                                  f"names of letters, digits, _ and - "
                                                  f"(got {name!r})")
            out[name] = spec
    return _config_arms(configs, out)


def _config_arms(configs: list[str], out: dict[str, str | None]) -> dict[str, str | None]:
    """``out`` with the arm of each config file (:func:`nsmc.scenario.arm.config_arm`: its plant,
    e.g. a user's ``[plant] python = ...``, its periodic reference, Ts), named by the
    file's stem, its source ``config:<absolute path>``."""
    for item in configs:
        path = Path(item).resolve()
        name = path.stem
        if not _SAFE_NAME.match(name) or name in out:
            raise ConfigError("--arms", item, "a config file whose name (letters, digits, _ "
                                              "and -) is not another arm's")
        if not path.is_file():
            raise ConfigError("--arms", item, "an existing TOML config file")
        arm_preset(name, f"config:{path}")  # its errors now, before anything runs
        out[name] = f"config:{path}"
    return out


def arm_preset(name: str, source: str | None = None) -> Any:
    """The :class:`~nsmc.plants.arms.ArmPreset` of ``name``: registered (``source``
    None), of a config file (``config:<path>``) or generated by the population spec
    ``source``."""
    if source is None:
        from ...plants.arms import arm

        return arm(name)
    if source.startswith("config:"):
        from ...scenario.arm import preset_from_config

        return preset_from_config(source.partition(":")[2])
    for a in _population(source):
        if a.name == name:
            return a
    raise ConfigError("--arms", name, f"an arm of {source}")


def compiled_arm(plant: Any) -> bool:
    """True if the arm runs on the compiled engine (the analytic two-link arm)."""
    from ...plants import TwoLinkArm

    return type(plant) is TwoLinkArm


def arm_context(name: str, mode: Mode, source: str | None = None) -> ArmContext:
    """The arm ``name`` (of ``source``: :func:`arm_preset`) as the scenarios see it in
    ``mode`` (cached per thread: a plant keeps scratch data, e.g. Pinocchio's, that two
    threads must not share)."""
    return _arm_context(name, mode, source, threading.get_ident())


@functools.lru_cache(maxsize=64)
def _arm_context(name: str, mode: Mode, source: str | None, thread: int) -> ArmContext:
    a = arm_preset(name, source)
    plant = a.make_plant()
    reference = a.make_reference()
    period = float(a.period)
    if compiled_arm(plant):
        cycles: float = max(mode.cycles, math.ceil(mode.min_duration / period - 1e-9))
    else:
        cycles = mode.cycles_model_arms
    _, _, ddqd = reference.evaluate(np.linspace(0.0, period, 2001))
    Ts = float(a.Ts)
    # on the sample grid, so that the last sample closes the final cycle
    duration = math.ceil(cycles * period / Ts - 1e-6) * Ts
    return ArmContext(name=name, plant=plant, reference=reference, Ts=Ts,
                      duration=duration, period=period,
                      peak_torque=inverse_dynamics_peak(plant, reference, period),
                      ddq_max=float(np.max(np.abs(ddqd))),
                      accel_max=acceleration_bound(plant, reference.evaluate(
                          np.zeros(1))[0][0]), compiled=compiled_arm(plant))


def _options(ctx: ArmContext, setup: ConditionSetup, seed: int = 0) -> SimOptions:
    kw: dict[str, Any] = {"Ts": ctx.Ts, "substeps": substeps_for(ctx.Ts, ctx.compiled)}
    kw.update(setup.options)
    kw["noise_seed"] = int(seed)
    d = kw.get("disturbance")
    if d is not None and hasattr(d, "for_seed"):  # random torque noise: the run's stream
        kw["disturbance"] = d.for_seed(int(seed))
    return SimOptions(**kw)


def run_duration(ctx: ArmContext, setup: ConditionSetup) -> float:
    """The arm's run length on the scenario's sample grid (a scenario may change Ts), so
    that the last sample closes the final cycle."""
    Ts = float(setup.options.get("Ts", ctx.Ts))
    return ctx.duration if Ts == ctx.Ts else math.ceil(ctx.duration / Ts - 1e-6) * Ts


def _build(ctx: ArmContext, setup: ConditionSetup, controller: str) -> Any:
    """The controller for the arm and scenario, by its sizing rule (NotApplicable with
    the reason if its rule refuses the arm)."""
    hyper: dict[str, Any] = {}
    if setup.nominal_scale is not None and preset(controller).needs_model:
        hyper["nominal_scale"] = setup.nominal_scale
    Ts = float(setup.options.get("Ts", ctx.Ts))
    try:
        c = build_controller(controller, ctx.plant, Ts, reference=ctx.reference, **hyper)
        c.reset(0)
    except ConfigError as exc:
        raise NotApplicable(f"{type(exc).__name__}: {exc}") from None
    return c


# --- planning ------------------------------------------------------------------------
def run_config(ctx: ArmContext, setup: ConditionSetup, scenario: str, controller_name: str,
               seed: int, controller: Any, source: str | None = None) -> dict[str, Any]:
    """Everything that defines one run, as JSON data (recorded with it, and hashed into
    its id: a changed sizing rule, option, magnitude or controller kernel is a new
    run; a generated arm's population spec too)."""
    extra = {} if source is None else {"arm_source": source}
    return to_jsonable({
        **extra, "arm": ctx.name, "scenario": scenario, "controller": controller_name,
        "seed": seed, "initial_error": initial_error(seed, int(ctx.plant.n_joints)),
        "duration": run_duration(ctx, setup), "scenario_setup": setup.describe,
        "nominal_scale": setup.nominal_scale, "options": _options(ctx, setup, seed).to_dict(),
        "controller_params": {k: v for k, v in controller.get_params().items()
                              if k != "nominal"},
        # the compiled step's name and source digest: an edited kernel is a new run
        "kernel": _kernel_key(controller),
        "nsmc_version": __version__})


def _kernel_key(controller: Any) -> str | None:
    spec = spec_of(type(controller))
    return spec.ref.key if spec is not None else None


def run_id(config: dict[str, Any]) -> str:
    """The file name of one run: its coordinates and a hash of its config."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"))
    digest = hashlib.sha256(text.encode()).hexdigest()[:10]
    return f"{config['arm']}.{config['scenario']}.{config['controller']}.s{config['seed']}." \
           f"{digest}"


def parse_names(value: str | None, known: Sequence[str], option: str) -> list[str]:
    """Names from ``a,b,...`` (None: all of ``known``), validated, order kept."""
    if value is None:
        return list(known)
    names = [s.strip() for s in value.split(",") if s.strip()]
    if not names or any(n not in known for n in names):
        bad = next((n for n in names if n not in known), value)
        raise ConfigError(option, bad, f"comma-separated names from: {', '.join(known)}")
    return list(dict.fromkeys(names))


def plan(arms: Sequence[str] | dict[str, str | None], scenarios: Sequence[str],
         controllers: Sequence[str], mode: Mode) -> Plan:
    """Every cell of the grid, each either to run or not applicable (with the reason).

    ``arms``: registered names, or name -> source (:func:`expand_arms`)."""
    cells: list[dict[str, Any]] = []
    na: list[dict[str, Any]] = []
    arm_info: dict[str, dict[str, Any]] = {}
    sources = dict(arms) if isinstance(arms, dict) else dict.fromkeys(arms)
    for a, source in sources.items():
        ctx = arm_context(a, mode, source)
        preset_a = arm_preset(a, source)
        arm_info[a] = {
            "group": "standard" if source is None else "population",
            "population": source,
            "title": preset_a.title, "source": preset_a.source, "Ts": ctx.Ts,
            "period": ctx.period, "duration": ctx.duration, "n_joints": int(ctx.plant.n_joints),
            "tau_max": np.asarray(ctx.plant.tau_max, float).tolist(),
            "peak_torque": ctx.peak_torque.tolist(), "engine":
                "compiled" if compiled_arm(ctx.plant) else "python",
            "joint_names": _joint_names(ctx.plant), "setups": {}}
        for s in scenarios:
            sc = suite_condition(s)
            try:
                setup = sc.apply(ctx)
                arm_info[a]["setups"][s] = to_jsonable(setup.describe)
            except NotApplicable as exc:
                na += [{"arm": a, "scenario": s, "controller": c, "reason": str(exc)}
                       for c in controllers]
                continue
            for c in controllers:
                if sc.model_only and not preset(c).needs_model:
                    na.append({"arm": a, "scenario": s, "controller": c, "reason":
                               "needs no model: its nominal run stands for this scenario",
                               "same_as": "nominal"})
                    continue
                try:
                    built = _build(ctx, setup, c)
                except NotApplicable as exc:
                    na.append({"arm": a, "scenario": s, "controller": c, "reason": str(exc)})
                    continue
                seeds = list(range(mode.seeds))
                cells.append({
                    "arm": a, "arm_source": source, "scenario": s, "controller": c,
                    "seeds": seeds,
                    "ids": [run_id(run_config(ctx, setup, s, c, sd, built, source))
                            for sd in seeds],
                    "needs_model": bool(built.needs_model)})
    return Plan(cells, na, arm_info,
                {s: {"description": suite_condition(s).description,
                     "model_only": suite_condition(s).model_only} for s in scenarios},
                list(controllers), mode)


def _joint_names(plant: Any) -> list[str]:
    from ...sim.simulator import joint_names

    return list(joint_names(plant))


# --- one cell (a Dask task) ----------------------------------------------------------
def _scenario(ctx: ArmContext, setup: ConditionSetup, cell: dict[str, Any], seed: int,
              rid: str) -> Scenario:
    controller = _build(ctx, setup, cell["controller"])
    config = run_config(ctx, setup, cell["scenario"], cell["controller"], seed, controller,
                        cell.get("arm_source"))
    if run_id(config) != rid:  # the worker must build what the plan named
        raise RuntimeError(f"run {rid}: the worker built another config ({run_id(config)})")
    return Scenario(name=rid, plant=ctx.plant, controller=controller,
                    reference=ctx.reference, options=_options(ctx, setup, seed),
                    duration=run_duration(ctx, setup), seed=seed,
                    initial_error=np.asarray(config["initial_error"], float), config=config,
                    label=cell["controller"])


def suite_run(arm: str, scenario: str = "nominal", controller: str = "nsmc_recommended",
              seed: int = 0, mode: Mode = QUICK, **hyper: Any) -> Scenario:
    """One run of the suite's grid as a pipeline :class:`~.pipeline.Scenario`: the arm
    (a registered name or a config file, as ``--arms`` takes them), under the suite
    scenario, with the controller preset built by its sizing rule (``hyper``: extra
    hyperparameters), seed ``seed``'s initial error and sensor noise, the run length of
    ``mode``. ConfigError naming the argument if the scenario or the controller does not
    apply to the arm."""
    try:
        (name, src), = expand_arms([arm]).items()
        chosen = suite_condition(scenario)
    except ConfigError as exc:  # named as this function's arguments, not the flags
        raise ConfigError({"--arms": "arm"}.get(exc.field, "scenario"), exc.value,
                          exc.allowed) from None
    ctx = arm_context(name, mode, src)
    try:
        setup = chosen.apply(ctx)
    except NotApplicable as exc:
        raise ConfigError("scenario", scenario, f"a scenario that applies to {name} "
                                                f"({exc})") from None
    if setup.nominal_scale is not None and preset(controller).needs_model:
        hyper = {"nominal_scale": setup.nominal_scale, **hyper}
    Ts = float(setup.options.get("Ts", ctx.Ts))
    c = build_controller(controller, ctx.plant, Ts, reference=ctx.reference, **hyper)
    c.reset(seed)
    config = run_config(ctx, setup, scenario, controller, seed, c, src)
    return Scenario(name=run_id(config), plant=ctx.plant, controller=c,
                    reference=ctx.reference, options=_options(ctx, setup, seed),
                    duration=run_duration(ctx, setup), seed=seed,
                    initial_error=np.asarray(config["initial_error"], float), config=config,
                    label=controller)


def run_cell(cell: dict[str, Any], mode: Mode, out_dir: str) -> int:
    """Run the seeds of ``cell`` whose files are missing; returns how many ran."""
    load_from_environment()  # in a worker process: the parent's --plugin modules
    out = Path(out_dir)
    todo = [(sd, i) for sd, i in zip(cell["seeds"], cell["ids"], strict=True)
            if not run_done(out, i)]
    if not todo:
        return 0
    ctx = arm_context(cell["arm"], mode, cell.get("arm_source"))
    setup = suite_condition(cell["scenario"]).apply(ctx)
    scenarios = [_scenario(ctx, setup, cell, sd, rid) for sd, rid in todo]
    t0 = time.perf_counter()
    results = _run_batch(scenarios) if compiled_arm(ctx.plant) else None
    if results is not None:
        wall = (time.perf_counter() - t0) / len(scenarios)
        for sc, r in zip(scenarios, results, strict=True):
            _write_run(out, sc, r, wall, "batch")
        return len(scenarios)
    for sc in scenarios:
        t = time.perf_counter()
        r = sc.simulate()
        _write_run(out, sc, r, time.perf_counter() - t, "single")
    return len(scenarios)


def _run_batch(scenarios: list[Scenario]) -> list[SimulationResult] | None:
    """The scenarios (same arm, options but the noise seed, controller kind) as one
    compiled batch, or None where the batch does not apply."""
    first = scenarios[0]
    if len({repr(sc.options.disturbance) for sc in scenarios}) > 1:
        return None  # a disturbance per run (seeded torque noise): one run at a time
    opts = replace(first.options, noise_seed=0)  # the batch seeds each run's noise itself
    try:
        batch = simulate_batch(cast(Any, first.plant), [sc.controller for sc in scenarios],
                               first.reference, first.duration, options=opts,
                               initial_errors=np.stack([sc.initial_error for sc in scenarios]),
                               seeds=[sc.seed for sc in scenarios])
    except ConfigError:
        return None
    results = []
    for b, sc in enumerate(scenarios):
        r = batch[b]
        r.params["options"] = sc.options.to_dict()  # what ran: noise seeded by the seed
        r.params["q0"] = (r.q_d[0] - sc.initial_error).tolist() if r.t.size else None
        results.append(r)
    return results


def run_done(out: Path, rid: str) -> bool:
    """True if run ``rid`` has its saved run and a complete point file."""
    point = out / "points" / f"{rid}.json"
    if not (point.is_file() and (out / "runs" / f"{rid}.npz").is_file()):
        return False
    try:
        doc = json.loads(point.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(doc, dict) and doc.get("id") == rid and "success" in doc


def save_run(result: SimulationResult, path: Path) -> Path:
    """Write ``result`` compressed, without the controller's internal diagnostics
    (loadable with :meth:`SimulationResult.load`)."""
    lean = replace(result, diagnostics={})
    return lean.save(path, compressed=True)


def run_metrics(sc: Scenario, result: SimulationResult) -> dict[str, Any]:
    """The suite's metrics of one run (None per joint where not defined or the run did
    not cover the final window)."""
    m = int(sc.plant.n_joints)
    window = sc.final_window()
    names = list(COLUMNS.values())
    if covers(result, window):
        values = evaluate(result, sc.metric_context(), names=names)
        return {k: (v if v is not None else [None] * m) for k, v in values.items()}
    return {k: [None] * m for k in names}


def _write_run(out: Path, sc: Scenario, r: SimulationResult, wall: float, how: str) -> None:
    save_run(r, out / "runs" / f"{sc.name}.npz")
    curve = cycle_rms_error(r, sc.period) if r.t.size and r.t.size * r.Ts >= sc.period \
        else np.zeros((0, r.n_joints))
    doc = {"id": sc.name, "arm": sc.config["arm"], "scenario": sc.config["scenario"],
           "controller": sc.config["controller"], "seed": sc.seed,
           "success": bool(r.success), "message": r.message, "window": sc.final_window(),
           "engine": r.params.get("engine"), "executed_as": how, "wall_s": wall,
           "simulated_s": float(r.t[-1] + r.Ts) if r.t.size else 0.0,
           "joint_names": list(r.joint_names),
           "tau_max": np.asarray(sc.plant.tau_max, float),
           "metrics": run_metrics(sc, r), "cycle_rms": curve, "config": sc.config}
    write_json(out / "points" / f"{sc.name}.json", doc, indent=None)


# --- running -------------------------------------------------------------------------
def default_controllers() -> list[str]:
    """The controllers of a suite that names none: every registered preset that is not a
    variant of another (``smc_sign`` and its siblings are ``smc`` with the switching
    fixed)."""
    return list(presets(variants=False))


def run_suite(out_dir: str | Path, *, arms: Sequence[str] | None = None,
              scenarios: Sequence[str] | None = None,
              controllers: Sequence[str] | None = None, mode: Mode = FULL,
              scheduler: str = "processes", workers: int | None = None,
              progress: bool = True, figures: bool = True,
              effort_budget: float | None = None) -> dict[str, Any]:
    """Run (or resume) the suite into ``out_dir``; returns the suite document.

    ``arms``: registered names and ``population:N[:SEED]`` items (:func:`expand_arms`);
    ``scenarios``, ``controllers``: names (None: every registered one; for controllers
    every preset that is not a variant of another, ``presets(variants=False)``).
    ``effort_budget``: the leaderboard's budget factor (None: :attr:`Plan.effort_budget`).
    """
    out = output_folder(out_dir)
    check_scheduler(scheduler)
    check_effort_budget(effort_budget)
    arm_names = expand_arms(arms)
    scen_names = list(scenarios) if scenarios is not None else list(suite_conditions())
    ctrl_names = list(controllers) if controllers is not None else default_controllers()
    t_start = time.perf_counter()
    p = plan(arm_names, scen_names, ctrl_names, mode)
    if effort_budget is not None:
        p = replace(p, effort_budget=float(effort_budget))
    client = scheduler_client(scheduler, workers)  # unreachable: refused, nothing made
    try:
        (out / "points").mkdir(parents=True, exist_ok=True)
        (out / "runs").mkdir(parents=True, exist_ok=True)
        with folder_lock(out, "suite"):
            for sub in ("points", "runs"):  # what a killed suite was writing
                remove_stale_temporaries(out / sub)
            n_now = _execute(p, out, scheduler, client, workers, progress)
            t_runs = time.perf_counter() - t_start
            return write_outputs(p, out, n_run_now=n_now, wall_s=t_runs, figures=figures,
                                 scheduler=scheduler)
    finally:
        if client is not None:
            client.close()


def check_effort_budget(value: Any) -> None:
    """ConfigError ``--effort-budget`` unless None or a finite number >= 1."""
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            math.isfinite(value) and value >= 1.0):
        raise ConfigError("--effort-budget", value, "a finite factor >= 1 (a multiple of "
                                                    "the smoothest tracking controller's "
                                                    "chattering)")


def _execute(p: Plan, out: Path, scheduler: str, client: Any, workers: int | None,
             progress: bool) -> int:
    import dask

    todo = [c for c in p.cells if not all(run_done(out, i) for i in c["ids"])]
    if not todo:
        return 0
    # the slow cells first, so that no long task starts last
    todo.sort(key=lambda c: p.arms[c["arm"]]["engine"] != "python")
    tasks = [dask.delayed(run_cell)(c, p.mode, str(out),
                                    dask_key_name=f"cell-{c['arm']}-{c['scenario']}-"
                                                  f"{c['controller']}")
             for c in todo]
    return int(sum(compute_tasks(tasks, scheduler, client, workers, progress, "cell")))


# --- outputs -------------------------------------------------------------------------
def collect(p: Plan, out: Path) -> list[dict[str, Any]]:
    """The point documents of every planned run, in plan order."""
    runs = []
    for c in p.cells:
        for rid in c["ids"]:
            runs.append(json.loads((out / "points" / f"{rid}.json").read_text("utf-8")))
    return runs


#: the columns of suite.csv and suite.parquet, in order, with their Parquet types
ROW_COLUMNS = {"run_id": "string", "arm": "string", "scenario": "string",
               "controller": "string", "seed": "int64", "joint": "int64",
               "joint_name": "string", "success": "bool",
               **dict.fromkeys(COLUMNS, "float64"), "message": "string"}


def row_table(runs: Sequence[dict[str, Any]]) -> list[list[Any]]:
    """One row per run and joint, in :data:`ROW_COLUMNS` order (None: no value)."""
    rows = []
    for r in runs:
        names = r["joint_names"]
        for j, name in enumerate(names):
            vals = [(r["metrics"].get(metric) or [None] * len(names))[j]
                    for metric in COLUMNS.values()]
            rows.append([r["id"], r["arm"], r["scenario"], r["controller"], int(r["seed"]),
                         j + 1, name, bool(r["success"]),
                         *[None if v is None else float(v) for v in vals], r["message"]])
    return rows


def rows_csv(runs: Sequence[dict[str, Any]]) -> str:
    """suite.csv: one row per run and joint (an empty field: no value)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(ROW_COLUMNS))
    kinds = list(ROW_COLUMNS.values())
    for row in row_table(runs):
        w.writerow(["" if v is None else (repr(v) if k == "float64" else v)
                    for v, k in zip(row, kinds, strict=True)])
    return buf.getvalue()


def parquet_available() -> bool:
    """True if pyarrow is installed (the ``report`` extra)."""
    try:
        import pyarrow  # noqa: F401
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


def write_parquet(runs: Sequence[dict[str, Any]], path: Path) -> Path:
    """suite.parquet: the rows of suite.csv, same columns, typed (:data:`ROW_COLUMNS`;
    null where the CSV field is empty), written atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = row_table(runs)
    types = {"string": pa.string(), "int64": pa.int64(), "bool": pa.bool_(),
             "float64": pa.float64()}
    schema = pa.schema([(n, types[k]) for n, k in ROW_COLUMNS.items()])
    columns = list(zip(*rows, strict=True)) if rows else [()] * len(ROW_COLUMNS)
    table = pa.Table.from_arrays([pa.array(list(col), type=schema.field(i).type)
                                  for i, col in enumerate(columns)], schema=schema)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def suite_document(p: Plan, runs: list[dict[str, Any]], **extra: Any) -> dict[str, Any]:
    """suite.json: the grid, the not-applicable cells, and one entry per run and joint
    (with the run's exact config)."""
    rows = []
    for r in runs:
        for j, name in enumerate(r["joint_names"]):
            rows.append({
                "run_id": r["id"], "arm": r["arm"], "scenario": r["scenario"],
                "controller": r["controller"], "seed": r["seed"], "joint": j + 1,
                "joint_name": name, "success": r["success"], "message": r["message"],
                **{col: (r["metrics"].get(metric) or [None] * (j + 1))[j]
                   for col, metric in COLUMNS.items()}})
    return to_jsonable({
        "nsmc_version": __version__, "mode": p.mode.__dict__, **extra,
        "arms": p.arms, "scenarios": p.scenarios, "controllers": p.controllers,
        "not_applicable": p.not_applicable,
        "runs": [{k: v for k, v in r.items() if k not in ("metrics",)} for r in runs],
        "rows": rows})


def write_outputs(p: Plan, out: Path, *, n_run_now: int, wall_s: float, figures: bool = True,
                  scheduler: str = "") -> dict[str, Any]:
    """suite.json, suite.csv, suite.parquet (with pyarrow), leaderboard.md,
    leaderboard.html and the figures from the point files."""
    from .html_page import leaderboard_html
    from .report import leaderboard_markdown

    runs = collect(p, out)
    parquet = parquet_available()
    doc = suite_document(p, runs, n_runs=len(runs), n_run_now=n_run_now,
                         wall_time_s=wall_s, scheduler=scheduler,
                         effort_budget=p.effort_budget,
                         parquet="suite.parquet" if parquet else None)
    write_json(out / "suite.json", doc, indent=None)
    atomic_write_text(out / "suite.csv", rows_csv(runs))
    if parquet:
        write_parquet(runs, out / "suite.parquet")
    drawn: list[tuple[str, str]] = []
    if figures:
        from .figures import draw_suite_figures

        drawn = draw_suite_figures(p, runs, out)
    atomic_write_text(out / "leaderboard.md", leaderboard_markdown(p, runs, figures=drawn))
    atomic_write_text(out / "leaderboard.html", leaderboard_html(p, runs, out, figures=drawn))
    doc["figures"] = [f for f, _ in drawn]
    return doc

