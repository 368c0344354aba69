"""``nsmc any-arm``: the recommended NSMC on every standard arm, without tuning, against
its exact model-free twin.

For each arm of :mod:`nsmc.plants.arms` the controller is ``NSMC.recommended(plant,
reference)`` (the one sizing rule, from the torque limits and the reference) and the
twin ``NSMC.model_free(plant, reference)`` (same G and K, both networks off). Each runs
``cycles`` reference cycles at the arm's sample time from an initial error of
``initial_error`` rad on every joint, and the table states, per arm, the measured
figures behind each target (worst joint shown):

- final-cycle RMS error / the twin's, every joint (target <= 0.2);
- worst cycle after the 3rd / the final cycle's RMS (target <= 3);
- saturated samples in any cycle after the 3rd (target <= 1 %);
- chattering index in each cycle after the 3rd / the twin's in the same cycle
  (target <= 2);
- divergence over ``seeds`` runs with seeded initial errors of up to ``max_error`` rad
  (target: none);

with the transient beside them (the first cycle's RMS error and the cycles until every
joint is within 2x of its final cycle). A second table gives, from each arm's model
(which the controller never sees) what the outcome depends on: the equivalent
control's peak over the reference as a fraction of NN1's output scale, the sliding
loop's slowest rate h'(0) G_v K / M_jj (1/s; times Ts, the loop gain per sample) and
the reference's rate (:func:`arm_characteristics`). ``--set KEY=VALUE`` and ``--nn1-scale F``
measure a variant beside the rule (a study, not the preset). ``--perturb KEY=F1,F2``
measures the targets again with a numeric hyperparameter of the variant multiplied by
each factor: a result that holds only at the rule's exact value is luck, not a rule.
``--config FILE`` adds the arm of a config (its plant, periodic reference and [sim]
section: sample time, substeps, sensors, delay; not its disturbance or plant change):
a user's own arm, with its own sensors. ``--doc FILE`` rewrites the tables between the markers
``<!-- any-arm:begin -->`` and ``<!-- any-arm:end -->`` of FILE (``--marker NAME``:
``<!-- NAME:begin -->``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from ... import metrics as mt
from ...controllers import NSMC
from ...errors import ConfigError
from ...io import atomic_write_text
from ...plants.arms import ArmPreset, arm, arms, feasibility
from ...report import num
from ...scenario.arm import config_arm
from ...sim import SimOptions, simulate

TARGETS = {"final_vs_twin": 0.2, "worst_vs_final": 3.0, "saturation": 0.01,
           "chattering_vs_twin": 2.0}
#: cycles whose worst case the targets bound: those after the 3rd
SKIP = 3


def _cycles(r: Any, period: float, fn: Any) -> np.ndarray:
    return np.array([fn(r, w) for w in mt.cycle_windows(r, period)])


def variant(plant: Any, nn1_scale: float | None, overrides: dict[str, Any]) -> dict[str, Any]:
    """The NSMC overrides of a variant: ``overrides``, and NN1's U_max as ``nn1_scale``
    x the plant's torque limits when given."""
    if nn1_scale is None:
        return dict(overrides)
    return {**overrides, "U_max": nn1_scale * np.asarray(plant.tau_max, float)}


#: where a sizing's identification comes from: none (the rules without one), the
#: plant's model (exact), the identification experiment on the simulated arm
IDENTIFY = ("none", "model", "experiment")


def arm_identification(preset: ArmPreset, source: str, options: SimOptions | None = None
                       ) -> Any:
    """The identification of ``preset``'s arm along its reference: None for "none",
    :func:`nsmc.identify.from_model` for "model", the experiment
    (:func:`nsmc.identify.identify`, under ``options``' sensors) for "experiment"."""
    if source not in IDENTIFY:
        raise ConfigError("--identify", source, f"one of {IDENTIFY}")
    if source == "none":
        return None
    from ...identify import from_model, identify

    plant, ref = preset.make_plant(), preset.make_reference()
    opts = options if options is not None else _options(preset)
    if source == "model":
        return from_model(plant, ref, preset.Ts, options=opts)
    return identify(plant, ref, Ts=preset.Ts, options=opts)


def _options(preset: ArmPreset) -> SimOptions:
    return SimOptions(Ts=preset.Ts) if preset.substeps is None else SimOptions(
        Ts=preset.Ts, substeps=preset.substeps)


def _ratio(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a / b, inf where only b is 0 (a twin that holds its torque still), 1 where both."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(b > 0, a / b, np.where(a > 0, np.inf, 1.0))


def evaluate_arm(preset: ArmPreset, *, cycles: int = 10, initial_error: float = 0.1,
                 seeds: int = 10, max_error: float = 0.2, nn1_scale: float | None = None,
                 options: SimOptions | None = None, identification: Any = None,
                 **overrides: Any) -> dict[str, Any]:
    """The targets' figures for the recommended NSMC on one arm (JSON-ready).

    ``overrides`` change NSMC hyperparameters of both the controller and its twin (NN1
    options do nothing in the twin); ``nn1_scale`` sets NN1's U_max to that fraction of
    the arm's torque limits instead of the rule's 0.5. ``options``: the simulation's
    options (sensors, delay; a config's [sim]) instead of the preset's Ts and substeps;
    its Ts must be the preset's."""
    plant, ref = preset.make_plant(), preset.make_reference()
    overrides = variant(plant, nn1_scale, overrides)
    m = int(plant.n_joints)
    if options is not None:
        if options.Ts != preset.Ts:
            raise ConfigError("sim.Ts", options.Ts, f"the arm's sample time {preset.Ts:g} s")
        opts = options
    else:
        opts = SimOptions(Ts=preset.Ts) if preset.substeps is None else SimOptions(
            Ts=preset.Ts, substeps=preset.substeps)
    # whole samples covering every cycle (a period off the sample grid, as 2 pi s, would
    # otherwise leave the last cycle a fraction of a sample short, and uncounted)
    duration = (math.ceil(cycles * preset.period / preset.Ts - 1e-6) + 1) * preset.Ts

    def run(c: NSMC, e0: Any, seed: int = 0) -> Any:
        return simulate(plant, c, ref, duration, options=opts, initial_error=e0, seed=seed)

    nsmc = NSMC.recommended(plant, ref, Ts=preset.Ts, identification=identification,
                            **overrides)
    twin = NSMC.model_free(plant, ref, Ts=preset.Ts, identification=identification,
                           **overrides)
    e0 = [initial_error] * m
    a, b = run(nsmc, e0), run(twin, e0)
    out: dict[str, Any] = {"arm": preset.name, "title": preset.title, "Ts": preset.Ts,
                           "period": preset.period, "cycles": cycles,
                           "initial_error": initial_error, "n_joints": m,
                           "success": bool(a.success and b.success),
                           "message": a.message or b.message}
    if out["success"]:
        tau = plant.tau_max
        rms, rms_t = _cycles(a, preset.period, mt.rms_error), _cycles(b, preset.period,
                                                                      mt.rms_error)
        assert len(rms) == cycles, (len(rms), cycles)
        ch, ch_t = (_cycles(a, preset.period, mt.chattering_index),
                    _cycles(b, preset.period, mt.chattering_index))
        sat = _cycles(a, preset.period, lambda r, w: mt.saturation_fraction(r, tau, w))
        # from the second cycle on: bursts the after-the-3rd targets do not see, and
        # chattering per unit of torque limit, beside the ratio to a twin that may not move
        out.update(worst_from_2nd=rms[1:].max(axis=0) / rms[-1],
                   chattering_vs_twin_from_2nd=_ratio(ch[1:], ch_t[1:]).max(axis=0),
                   chattering_vs_twin_cycles=_ratio(ch[1:], ch_t[1:]).max(axis=1),
                   chattering_per_limit=(ch[1:] / np.asarray(tau, float)).max(axis=0),
                   twin_chattering_per_limit=(ch_t[1:] / np.asarray(tau, float)).max(axis=0),
                   saturation_from_2nd=sat[1:].max(axis=0))
        out.update(
            final_rms=rms[-1], twin_final_rms=rms_t[-1], final_vs_twin=rms[-1] / rms_t[-1],
            worst_vs_final=rms[SKIP:].max(axis=0) / rms[-1],
            saturation=sat[SKIP:].max(axis=0),
            chattering_vs_twin=_ratio(ch[SKIP:], ch_t[SKIP:]).max(axis=0),
            first_cycle_rms=rms[0], cycle_rms=rms, twin_cycle_rms=rms_t,
            cycles_to_settle=mt.cycles_to_settle(a, preset.period))
    # divergence: seeded initial errors of up to max_error on every joint, random signs
    rng = np.random.default_rng(12345)
    diverged = []
    for k in range(seeds):
        amp = max_error * (k + 1) / seeds
        err = amp * rng.choice([-1.0, 1.0], size=m)
        r = run(nsmc, err, seed=k)
        if not r.success:
            diverged.append({"seed": k, "initial_error": err.tolist(), "message": r.message})
    out.update(seeds=seeds, max_error=max_error, diverged=diverged)
    out.update(arm_characteristics(preset, nsmc))
    out["meets"] = _meets(out)
    return _jsonable(out)


def perturbed(preset: ArmPreset, key: str, factor: float, *, cycles: int = 10,
              nn1_scale: float | None = None, options: SimOptions | None = None,
              **overrides: Any) -> dict[str, Any]:
    """The targets of :func:`evaluate_arm` with hyperparameter ``key`` of the variant
    multiplied by ``factor`` (in the controller and its twin; no divergence runs, so
    that target is not counted): whether a result holds near the rule or only at it."""
    given = perturbed_overrides(preset, key, factor, nn1_scale, overrides)
    d = evaluate_arm(preset, cycles=cycles, seeds=0, options=options, **given)
    meets = {k: v for k, v in d["meets"].items() if k != "no_divergence"}
    return {"key": key, "factor": factor, "value": np.asarray(given[key]).tolist(),
            "success": d["success"], "meets": meets, **{k: d[k] for k in TARGETS if k in d}}


def perturbed_overrides(preset: ArmPreset, key: str, factor: float,
                        nn1_scale: float | None, overrides: dict[str, Any]) -> dict[str, Any]:
    """The variant's NSMC overrides with ``key`` at ``factor`` x its value in the
    variant; ConfigError naming ``--perturb`` when that value is 0 or not finite (a
    factor would change nothing) and the controller's own error when the product is
    out of range."""
    plant, ref = preset.make_plant(), preset.make_reference()
    given = variant(plant, nn1_scale, overrides)
    base = np.asarray(NSMC.recommended(plant, ref, Ts=preset.Ts, **given).get_params()[key],
                      dtype=float)
    if not (np.all(np.isfinite(base)) and np.any(base != 0)):
        raise ConfigError("--perturb", f"{key}={factor:g}",
                          f"a key whose value in the variant is finite and not 0 "
                          f"({key} = {base.tolist()} on {preset.name})")
    value = factor * base
    out = {**given, key: float(value) if value.ndim == 0 else value}
    NSMC.recommended(plant, ref, Ts=preset.Ts, **out).reset(0)  # in range?
    return out


def parse_perturbations(items: list[str]) -> list[tuple[str, float]]:
    """``KEY=F1,F2,...`` items as (key, factor) pairs; ConfigError naming
    ``--perturb`` unless KEY is a numeric NSMC hyperparameter and each F a finite
    factor > 0."""
    allowed = ("KEY=F1,F2,... with KEY a numeric NSMC hyperparameter (not n_joints or Ts) "
               "and factors > 0")
    defaults = NSMC.recommended().get_params()
    out: list[tuple[str, float]] = []
    for item in items:
        key, sep, factors = item.partition("=")
        key = key.strip()
        numeric = key in defaults and key not in ("n_joints", "Ts") and not isinstance(
            defaults[key], bool | str) and np.asarray(defaults[key]).dtype.kind in "fi"
        try:
            fs = [float(x) for x in factors.split(",")] if sep else []
        except ValueError:
            fs = []
        if not numeric or not fs or not all(math.isfinite(x) and x > 0 for x in fs):
            raise ConfigError("--perturb", item, allowed)
        out += [(key, x) for x in fs]
    return out


def arm_characteristics(preset: ArmPreset, controller: NSMC) -> dict[str, Any]:
    """What the outcome depends on that the sizing rule cannot see (it needs the model):

    - ``ueq_vs_nn1_scale``: max over one reference period of |M(q_d) q_d'' + h(q_d,
      q_d')| / U_max per joint (the equivalent control NN1 must reach, over its output
      scale; near 1 NN1's output sigmoid must saturate to represent it);
    - ``sliding_rate``: min over the period of h'(0) G_v K_jj / M_jj(q_d) per joint
      (1/s), with h'(0) = 1/2 and G_v, K the initial velocity coefficient and gain: the
      rate at which the sliding loop removes a torque error, against which the learning
      loop's gain must stay small;
    - ``reference_rate``: max |q_d''| / max |q_d'| per joint (rad/s; a sinusoid's
      angular frequency).
    """
    from ...trajectories import reference_bounds

    plant, ref = preset.make_plant(), preset.make_reference()
    m = int(plant.n_joints)
    p = controller.get_params()
    U = np.broadcast_to(np.asarray(p["U_max"], float), (m,))
    G = np.asarray(p["G_init"], float)
    K = np.asarray(p["K_init"], float)
    peak = np.asarray(feasibility(preset, samples=200)["peak_torque"])
    t = np.arange(50) * (preset.period / 50)
    qd = np.asarray(ref.evaluate(t)[0], float)
    mass: Any = getattr(plant, "mass_matrix", None)  # every standard arm has its model
    Mjj = (np.array([np.diag(np.asarray(mass(q), dtype=float)) for q in qd]).max(axis=0)
           if mass is not None else np.full(m, np.nan))
    b = reference_bounds(ref)
    dq = np.maximum(np.asarray(b.dq, float), 1e-12)
    return {"ueq_vs_nn1_scale": (peak / U).tolist(),
            "sliding_rate": (0.5 * np.diag(G[:, m:]) * np.diag(K) / Mjj).tolist(),
            "reference_rate": (np.asarray(b.ddq, float) / dq).tolist()}


def _meets(d: dict[str, Any]) -> dict[str, bool]:
    if not d["success"]:
        return {k: False for k in [*TARGETS, "no_divergence"]}
    res = {k: bool(np.all(np.asarray(d[k]) <= v)) for k, v in TARGETS.items()}
    res["no_divergence"] = not d["diverged"]
    return res


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}


def table(rows: list[dict[str, Any]], command: str) -> str:
    """The markdown table of :func:`evaluate_arm` rows (worst joint per cell; a cell is
    marked when it misses its target)."""
    def cell(d: dict[str, Any], key: str, fmt: Any = num) -> str:
        if not d["success"]:
            return "failed"
        v = float(np.max(d[key]))
        ok = d["meets"].get(key, True)
        return fmt(v) + ("" if ok else " **x**")

    head = ("| arm | joints | final RMS / twin (<= 0.2) | worst cycle > 3 / final (<= 3) | "
            "saturated > 3 (<= 1 %) | chattering / twin > 3 (<= 2) | diverged (of seeds) | "
            "final RMS (mrad) | 1st-cycle RMS (mrad) | cycles to settle |")
    lines = [f"Measured by `{command}` (worst joint per cell; **x**: misses its target).",
             "", head, "|---" * 10 + "|"]
    for d in rows:
        if d["success"]:
            settle = " / ".join(str(int(x)) if x == x else "-" for x in d["cycles_to_settle"])
            extra = [_mrad(d["final_rms"]), _mrad(d["first_cycle_rms"]), settle]
        else:
            extra = ["-", "-", "-"]
        div = f"{len(d['diverged'])} of {d['seeds']} (e0 <= {num(d['max_error'])} rad)"
        if d["diverged"]:
            div += " **x**"
        lines.append(" | ".join([
            f"| `{d['arm']}`", str(d["n_joints"]), cell(d, "final_vs_twin"),
            cell(d, "worst_vs_final"),
            cell(d, "saturation", lambda v: f"{100 * v:.2g} %"),
            cell(d, "chattering_vs_twin"), div, *extra]) + " |")
    lines += ["", "Each arm's model (which the controller does not see; "
              "`arm_characteristics`), per joint:", "",
              "| arm | equivalent control peak / NN1 scale | sliding loop's slowest rate "
              "(1/s) | reference rate max q_d'' / max q_d' (rad/s) |", "|---" * 4 + "|"]
    for d in rows:
        lines.append(f"| `{d['arm']}` | " + " | ".join(
            " / ".join(f"{x:.2g}" for x in d[k])
            for k in ("ueq_vs_nn1_scale", "sliding_rate", "reference_rate")) + " |")
    seen = [d for d in rows if d["success"] and "chattering_vs_twin_cycles" in d]
    if seen:
        lines += ["", "From the 2nd cycle on (bursts the targets after the 3rd do not see; "
                  "worst joint):", "",
                  "| arm | worst cycle from the 2nd / final | chattering / twin, cycles 2, "
                  "3, ... | chattering / tau_max, worst cycle (1/s) | the twin's (1/s) | "
                  "saturated, worst cycle from the 2nd |", "|---" * 6 + "|"]
        for d in seen:
            lines.append(f"| `{d['arm']}` | " + " | ".join([
                num(float(np.max(d["worst_from_2nd"]))),
                " / ".join(num(float(x)) for x in d["chattering_vs_twin_cycles"]),
                num(float(np.max(d["chattering_per_limit"]))),
                num(float(np.max(d["twin_chattering_per_limit"]))),
                f"{100 * float(np.max(d['saturation_from_2nd'])):.2g} %"]) + " |")
    if any(d.get("perturbed") for d in rows):
        lines += ["", "The same targets with one hyperparameter of the variant multiplied "
                  "(controller and twin; no divergence runs): targets met of 4, the missed "
                  "ones with their worst joint's figure.", "", "| arm | " + " | ".join(
                      f"`{q['key']}` x {q['factor']:g}" for q in rows[0]["perturbed"])
                  + " |", "|---" * (1 + len(rows[0]["perturbed"])) + "|"]
        for d in rows:
            lines.append(f"| `{d['arm']}` | " + " | ".join(
                _met(q) for q in d["perturbed"]) + " |")
    return "\n".join(lines) + "\n"


def _met(q: dict[str, Any]) -> str:
    if not q["success"]:
        return "failed **x**"
    missed = [k for k, ok in q["meets"].items() if not ok]
    # 4 digits, so that a figure just beyond its target does not print as the target
    shown = {"saturation": lambda v: f"{100 * v:.2g} %"}
    figures = [k.replace("_", " ") + " " + shown.get(k, lambda v: f"{v:.4g}")(
        float(np.max(q[k]))) for k in missed]
    return f"{len(q['meets']) - len(missed)} / {len(q['meets'])}" + (
        " **x** (" + ", ".join(figures) + ")" if missed else "")


def _mrad(v: list[float]) -> str:
    return " / ".join(f"{1e3 * x:.3g}" for x in v)


def write_doc(path: Path, text: str, marker: str = "any-arm") -> None:
    """Replace the part of ``path`` between the markers ``<!-- marker:begin -->`` and
    ``<!-- marker:end -->`` with ``text``."""
    begin, end = f"<!-- {marker}:begin -->", f"<!-- {marker}:end -->"
    doc = path.read_text(encoding="utf-8")
    if begin not in doc or end not in doc:
        raise ConfigError("--doc", str(path), f"a file with the markers {begin} and {end}")
    a, b = doc.index(begin) + len(begin), doc.index(end)
    atomic_write_text(path, doc[:a] + "\n" + text + doc[b:])


def parse_settings(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` pairs (VALUE in TOML syntax: 0.1, "normalised", true, inf) as NSMC
    hyperparameters; ConfigError naming ``--set`` for a malformed pair or unknown key."""
    names = NSMC.param_names()
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        try:
            out[key] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            sep = ""
        if not sep:
            raise ConfigError("--set", item, 'KEY=VALUE with a TOML value (0.1, "x", true)')
        if key not in names or key == "n_joints":
            keys = ", ".join(n for n in names if n != "n_joints")
            raise ConfigError("--set", item, f"a key of NSMC: {keys}")
    return out


def standard_main(args: argparse.Namespace) -> int:
    """nsmc any-arm over standard and config arms (the flags checked by
    nsmc.cli.any_arm)."""
    for flag, value, default in (("--seed", args.seed, 0), ("--jobs", args.jobs, 1),
                                 ("--baselines", args.baselines, False)):
        if value != default:
            raise ConfigError(flag, value, "given with --population only")
    if args.arms is None:
        names = [] if args.config else list(arms())
    else:
        names = [s for s in args.arms.split(",") if s]
    presets = [arm(n) for n in names]  # ConfigError names an unknown arm
    # a config arm runs under its [sim] section (sensors too); a standard arm under none
    sims: list[SimOptions | None] = [None] * len(names)
    for c in args.config or []:
        preset, options = config_arm(c)
        presets.append(preset)
        sims.append(options)
    overrides = parse_settings(args.set or [])
    if args.nn1_scale is not None and not (math.isfinite(args.nn1_scale)
                                           and args.nn1_scale > 0):
        raise ConfigError("--nn1-scale", args.nn1_scale, "a fraction of tau_max > 0")
    perturb = parse_perturbations(args.perturb or [])
    for p in presets:  # a bad setting is refused before anything runs
        plant = p.make_plant()
        NSMC.recommended(plant, p.make_reference(), Ts=p.Ts,
                         **variant(plant, args.nn1_scale, overrides)).reset(0)
        for k, f in perturb:
            perturbed_overrides(p, k, f, args.nn1_scale, overrides)
    out = Path(args.out)
    rows = []
    for p, sim in zip(presets, sims, strict=True):
        t0 = time.perf_counter()
        ident = arm_identification(p, args.identify, sim)
        row = evaluate_arm(p, cycles=args.cycles, seeds=args.seeds,
                           nn1_scale=args.nn1_scale, options=sim, identification=ident,
                           **overrides)
        if perturb:
            row["perturbed"] = [perturbed(p, k, f, cycles=args.cycles, options=sim,
                                          nn1_scale=args.nn1_scale, **overrides)
                                for k, f in perturb]
        rows.append(row)
        if not args.quiet:
            print(f"nsmc any-arm: {p.name} done in {time.perf_counter() - t0:.1f} s",
                  file=sys.stderr)
    command = "nsmc any-arm" + (f" --arms {args.arms}" if args.arms else "") + "".join(
        f" --config {c}" for c in args.config or []) + (
        f" --cycles {args.cycles}" if args.cycles != 10 else "") + (
        f" --seeds {args.seeds}" if args.seeds != 10 else "") + (
        f" --identify {args.identify}" if args.identify != "none" else "") + (
        f" --nn1-scale {args.nn1_scale:g}" if args.nn1_scale is not None else "") + "".join(
        f" --set {x}" for x in (args.set or [])) + "".join(
        f" --perturb {x}" for x in (args.perturb or []))
    text = table(rows, command)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "any_arm.json", json.dumps({"rows": rows}, indent=1))
    atomic_write_text(out / "any_arm.md", text)
    if args.doc:
        write_doc(Path(args.doc), text, args.marker)
    print(text)
    print(f"nsmc any-arm: wrote {out / 'any_arm.md'}", file=sys.stderr)
    return 0
