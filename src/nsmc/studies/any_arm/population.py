"""``nsmc any-arm --population N --seed S``: the any-arm targets on generated arms.

Each arm of :func:`nsmc.plants.population.population` is run as :func:`evaluate_arm`
runs a standard arm (the recommended NSMC against its exact twin), sized with the
identification named by ``--identify`` (none: the rules without one), and with
``--baselines`` every baseline preset once more, for its saturation after the 3rd
cycle. One JSON per arm is written (atomically) under ``OUT/arms/`` and reused when
the run is repeated, so an interrupted population resumes; ``--jobs`` runs arms in
parallel processes.

The table reports, per target, the share of arms that meet it, the divergences, the
bursts from the 2nd cycle on, and the worst arms with what characterises them.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from ... import metrics as mt
from ...errors import ConfigError
from ...io import atomic_write_text
from .evaluate import SKIP, TARGETS, arm_identification, evaluate_arm, parse_settings, write_doc

#: baselines whose saturation is counted (every registered preset but NSMC's own)
NSMC_PRESETS = ("nsmc", "nsmc_recommended", "smc_model_free", "nsmc_recommended_model_free")
#: the baselines' target: saturated samples in any cycle after the 3rd
BASELINE_SATURATION = 0.05


def _baseline_saturation(preset: Any, ident: Any, cycles: int) -> dict[str, Any]:
    from ...controllers.registry import build_controller, presets
    from ...sim import SimOptions, simulate

    plant, ref = preset.make_plant(), preset.make_reference()
    opts = SimOptions(Ts=preset.Ts)
    duration = (math.ceil(cycles * preset.period / preset.Ts - 1e-6) + 1) * preset.Ts
    out: dict[str, Any] = {}
    for name in presets(variants=False):
        if name in NSMC_PRESETS:
            continue
        try:
            c = build_controller(name, plant, preset.Ts, reference=ref, identification=ident)
            r = simulate(plant, c, ref, duration, options=opts,
                         initial_error=[0.1] * int(plant.n_joints))
        except Exception as exc:  # a baseline that cannot be built for this arm
            out[name] = {"error": f"{type(exc).__name__}: {exc}"[:200]}
            continue
        if not r.success:
            out[name] = {"diverged": True, "message": r.message, "saturation": 1.0}
            continue
        sat = np.array([mt.saturation_fraction(r, plant.tau_max, w)
                        for w in mt.cycle_windows(r, preset.period)])
        out[name] = {"diverged": False, "saturation": float(sat[SKIP:].max()),
                     "final_rms": float(mt.rms_error(r, mt.cycle_windows(r, preset.period)[-1]
                                                     ).max())}
    return out


def evaluate_population_arm(seed: int, index: int, identify: str, cycles: int, seeds: int,
                            baselines: bool, settings: dict[str, Any] | None = None
                            ) -> dict[str, Any]:
    """One generated arm's row (JSON-ready); ``settings``: NSMC hyperparameters of a
    variant (``--set``) for the controller and its twin."""
    from ...plants.population import describe, population_arm

    preset = population_arm(seed, index)
    t0 = time.perf_counter()
    row: dict[str, Any] = {"arm": preset.name, "index": index, "seed": seed,
                           "identify": identify, **describe(preset)}
    try:
        ident = arm_identification(preset, identify)
    except Exception as exc:  # the experiment left its envelope: the row says so
        row.update(success=False, message=f"identification: {exc}", meets={})
        return row
    if ident is not None:
        row["identified_b_max"] = ident.b_max.tolist()
    row.update(evaluate_arm(preset, cycles=cycles, seeds=seeds, identification=ident,
                            **(settings or {})))
    if baselines:
        row["baselines"] = _baseline_saturation(preset, ident, cycles)
    row["seconds"] = time.perf_counter() - t0
    return row


def variant_tag(settings: dict[str, Any] | None) -> str:
    """'' for the rule, else '-v' and a digest of the settings (the files of a variant
    never mix with the rule's)."""
    if not settings:
        return ""
    text = json.dumps(settings, sort_keys=True, default=str)
    return "-v" + hashlib.sha1(text.encode()).hexdigest()[:8]


def run_population(n: int, seed: int, out: Path, *, identify: str = "model",
                   cycles: int = 10, seeds: int = 10, baselines: bool = False,
                   jobs: int = 1, quiet: bool = False,
                   settings: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Every arm's row, from OUT/arms/<arm>-<tag>.json where it exists (resume)."""
    from ...plants.population import population

    arms_dir = out / "arms"
    arms_dir.mkdir(parents=True, exist_ok=True)
    tag = (f"{identify}-c{cycles}-s{seeds}" + ("-b" if baselines else "")
           + variant_tag(settings))
    population(1, seed)  # a bad n or seed is refused before anything runs
    rows: dict[int, dict[str, Any]] = {}
    todo = []
    for i in range(n):
        f = arms_dir / f"pop{seed}_{i:02d}-{tag}.json"
        if f.exists():
            rows[i] = json.loads(f.read_text(encoding="utf-8"))
        else:
            todo.append(i)

    def keep(i: int, row: dict[str, Any]) -> None:
        rows[i] = row
        atomic_write_text(arms_dir / f"pop{seed}_{i:02d}-{tag}.json",
                          json.dumps(row, indent=1))
        if not quiet:
            print(f"nsmc any-arm: {row['arm']} ({len(rows)} of {n}) "
                  f"{'meets all' if row.get('meets') and all(row['meets'].values()) else 'misses'}"
                  f" in {row.get('seconds', 0):.1f} s", file=sys.stderr)

    args = (identify, cycles, seeds, baselines, settings)
    if jobs > 1 and len(todo) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futs = {pool.submit(evaluate_population_arm, seed, i, *args): i for i in todo}
            for fut in as_completed(futs):
                keep(futs[fut], fut.result())
    else:
        for i in todo:
            keep(i, evaluate_population_arm(seed, i, *args))
    return [rows[i] for i in range(n)]


def _worst(rows: list[dict[str, Any]], key: str) -> list[dict[str, Any]]:
    ok = [r for r in rows if r.get("success")]
    return sorted(ok, key=lambda r: -float(np.max(r[key])))


def population_table(rows: list[dict[str, Any]], command: str, worst: int = 5) -> str:
    """The share of arms meeting each target, the divergences, the worst arms."""
    n = len(rows)
    ok = [r for r in rows if r.get("success")]
    lines = [f"Measured by `{command}`: {n} generated arms "
             f"({sum(1 for r in rows if r.get('identify') == 'none')} sized without an "
             "identification).", "",
             "| target | arms meeting it |", "|---|---|"]
    labels = {"final_vs_twin": "final RMS / twin <= 0.2",
              "worst_vs_final": "worst cycle after the 3rd / final <= 3",
              "saturation": "saturated after the 3rd <= 1 %",
              "chattering_vs_twin": "chattering / twin after the 3rd <= 2",
              "no_divergence": "no divergence (all seeds)"}
    for k, label in labels.items():
        met = sum(1 for r in rows if r.get("meets", {}).get(k))
        lines.append(f"| {label} | {met} of {n} ({100 * met / n:.0f} %) |")
    all4 = sum(1 for r in rows if r.get("meets") and all(
        r["meets"].get(k) for k in [*TARGETS, "no_divergence"]))
    lines.append(f"| **all of them** | **{all4} of {n} ({100 * all4 / n:.0f} %)** |")
    failed = [r for r in rows if not r.get("success")]
    div = [r for r in rows if r.get("diverged")]
    lines += ["", f"Runs that failed (nominal run diverged, or identification stopped): "
              f"{len(failed)}; arms with a diverged seeded run: {len(div)}."]
    if ok:
        w2 = np.array([float(np.max(r["worst_from_2nd"])) for r in ok])
        c2 = np.array([float(np.max(r["chattering_vs_twin_from_2nd"])) for r in ok])
        cl = np.array([float(np.max(r["chattering_per_limit"])) for r in ok])
        clt = np.array([float(np.max(r["twin_chattering_per_limit"])) for r in ok])
        s2 = np.array([float(np.max(r["saturation_from_2nd"])) for r in ok])
        lines += ["", "From the 2nd cycle on (median / 90th percentile / worst over the arms "
                  "that ran):", "",
                  "| figure | median | 90 % | worst |", "|---|---|---|---|"]
        for label, v, fmt in (
                ("worst cycle / final cycle RMS", w2, "{:.3g}"),
                ("chattering / twin's, worst cycle", c2, "{:.3g}"),
                ("chattering / tau_max (1/s), worst cycle", cl, "{:.3g}"),
                ("twin's chattering / tau_max (1/s)", clt, "{:.3g}"),
                ("saturated samples, worst cycle", 100 * s2, "{:.2g} %")):
            # order statistics (no interpolation: an inf, a twin that held its torque
            # still, would make nan of a percentile between it and a finite value)
            q = np.percentile(v, [50, 90, 100], method="higher")
            lines.append(f"| {label} | " + " | ".join(fmt.format(x) for x in q) + " |")
    with_b = [r for r in rows if r.get("baselines")]
    if with_b:
        names = sorted({k for r in with_b for k in r["baselines"]})
        lines += ["", f"Baselines: arms with saturation after the 3rd cycle <= "
                  f"{100 * BASELINE_SATURATION:g} % (diverged or not buildable counts as a "
                  "miss), of the arms where they were run:", "",
                  "| baseline | arms meeting it | diverged | not buildable |",
                  "|---|---|---|---|"]
        for b in names:
            rs = [r["baselines"].get(b, {}) for r in with_b]
            met = sum(1 for x in rs if not x.get("diverged") and "error" not in x
                      and x.get("saturation", 1.0) <= BASELINE_SATURATION)
            lines.append(f"| `{b}` | {met} of {len(rs)} ({100 * met / len(rs):.0f} %) | "
                         f"{sum(1 for x in rs if x.get('diverged'))} | "
                         f"{sum(1 for x in rs if 'error' in x)} |")
    lines += ["", "Worst arms (by final RMS / twin, then by the worst cycle from the 2nd on):",
              "", "| arm | joints | Ts (ms) | b_max range (1/(kg m^2)) | final / twin | "
              "worst from 2nd / final | saturated > 3 | chattering / twin > 3 | misses |",
              "|---" * 9 + "|"]
    shown = {r["arm"] for r in _worst(rows, "final_vs_twin")[:worst]} | {
        r["arm"] for r in _worst(rows, "worst_from_2nd")[:worst]} | {
        r["arm"] for r in failed[:worst]}
    for r in rows:
        if r["arm"] not in shown:
            continue
        bm = np.asarray(r["b_max"], float)
        miss = [k for k, v in r.get("meets", {}).items() if not v]
        if r.get("success"):
            cells = [f"{float(np.max(r['final_vs_twin'])):.3g}",
                     f"{float(np.max(r['worst_from_2nd'])):.3g}",
                     f"{100 * float(np.max(r['saturation'])):.2g} %",
                     f"{float(np.max(r['chattering_vs_twin'])):.3g}"]
        else:
            cells = ["failed: " + str(r.get("message", ""))[:80], "-", "-", "-"]
        lines.append(f"| `{r['arm']}` | {r['n_joints']} | {1e3 * r['Ts']:g} | "
                     f"{bm.min():.2g} .. {bm.max():.2g} | " + " | ".join(cells) + " | "
                     + (", ".join(miss) or "-") + " |")
    return "\n".join(lines) + "\n"


def population_main(args: argparse.Namespace) -> int:
    """nsmc any-arm --population: the rule (or a --set variant) on generated arms."""
    for flag, value in (("--arms", args.arms), ("--config", args.config),
                        ("--nn1-scale", args.nn1_scale), ("--perturb", args.perturb)):
        if value is not None:
            raise ConfigError(flag, value, "left out with --population (the generated arms "
                              "run the rule, or a --set variant of it)")
    settings = parse_settings(args.set or [])

    if args.population < 1:
        raise ConfigError("--population", args.population, "an integer >= 1")
    if args.seed < 0:
        raise ConfigError("--seed", args.seed, "an integer >= 0")
    if args.jobs < 1:
        raise ConfigError("--jobs", args.jobs, "an integer >= 1")
    out = Path(args.out)
    rows = run_population(args.population, args.seed, out, identify=args.identify,
                          cycles=args.cycles, seeds=args.seeds, baselines=args.baselines,
                          jobs=args.jobs, quiet=args.quiet, settings=settings)
    command = (f"nsmc any-arm --population {args.population} --seed {args.seed} "
               f"--identify {args.identify} --cycles {args.cycles} --seeds {args.seeds}"
               + (" --baselines" if args.baselines else "")
               + "".join(f" --set '{x}'" for x in args.set or []))
    text = population_table(rows, command)
    stem = f"population_{args.identify}{variant_tag(settings)}"
    atomic_write_text(out / f"{stem}.json",
                      json.dumps({"rows": rows, "settings": settings}, indent=1, default=str))
    atomic_write_text(out / f"{stem}.md", text)
    if args.doc:
        write_doc(Path(args.doc), text, args.marker)
    print(text)
    print(f"nsmc any-arm: wrote {out / f'{stem}.md'}", file=sys.stderr)
    return 0
