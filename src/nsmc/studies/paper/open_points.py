"""The open-point study: every reading of what the paper leaves open, measured.

``nsmc study`` runs the paper scenario (IMI-class arm, paper reference, deliberate
initial error, 2 ms ZOH) once per NSMC variant, each differing from the faithful
``NSMC.paper()`` form in the named options only, and tabulates final-cycle RMS error,
chattering index, NN1's equivalent-control fit and whether the run stayed stable.
docs/reproduction.md quotes its table; the recommended preset is chosen from it.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from ...controllers import NSMC
from ...controllers.nsmc import recommended_sizing
from ...controllers.registry import build_controller
from ...errors import ConfigError
from ...experiments.cold_start import say_if_compiling
from ...io import atomic_write_text
from ...plants import TwoLinkArm
from ...scenario import Scenario, scenario_metrics
from ...sim import SimOptions
from ...trajectories import final_cycle, paper_reference

#: the study's reference rows: the controller presets of those names
REFERENCES = ("nsmc_recommended_model_free", "smc_sign")
RATE = {"nn2_increments": "rate"}
NN1 = {"nn1_bias": True, "input_max": (1.5, 3.0), "U_max": (100.0, 40.0)}
#: NSMC.recommended() on the paper arm: the sizing rule's values
REC = {k: v for k, v in recommended_sizing(TwoLinkArm.paper(), paper_reference()).items()
       if k != "n_joints"}

#: name -> (description, overrides of NSMC.paper())
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "faithful": ("NSMC.paper(): per-sample increments, rectangle integral, S_b = 0.5", {}),
    "faithful_Sb0.05": ("faithful, S_b = 0.05", {"boundary_layer": 0.05}),
    "faithful_Sb2": ("faithful, S_b = 2", {"boundary_layer": 2.0}),
    "faithful_no_stop": ("faithful, adaptation never stopped", {"adapt_stop_error": 0.0}),
    "rate": ("(37), (41) as rates (x Ts)", RATE),
    "rate_trapezoid": ("rate, trapezoidal Int h(S)", {**RATE, "integral": "trapezoid"}),
    "rate_leak": ("rate, Int h(S) leaking at 1/s", {**RATE, "integral_leak": 1.0}),
    "rate_reset": ("rate, Int h(S) reset on boundary-layer entry",
                   {**RATE, "integral_reset": True}),
    "rate_no_bl": ("rate, (37), (41) everywhere (no boundary layer)",
                   {**RATE, "boundary_layer_rule": False}),
    "rate_exact": ("rate, exact 1/2 in (30)", {**RATE, "nn1_derivative": "exact"}),
    "rate_bias": ("rate, NN1 biases", {**RATE, "nn1_bias": True}),
    "rate_inputs": ("rate, Z normalised by the reference maxima (1.5 rad, 3 rad/s)",
                    {**RATE, "input_max": (1.5, 3.0)}),
    "rate_umax": ("rate, NN1 output scale U_max = (100, 40) N m",
                  {**RATE, "U_max": (100.0, 40.0)}),
    "rate_nn1": ("rate + biases + reference maxima + U_max (100, 40), mu = 0.04",
                 {**RATE, **NN1}),
    "rate_nn1_mu0.2": ("rate_nn1 with mu = 0.2 (an earlier recommended preset)",
                       {**RATE, **NN1, "mu": 0.2}),
    "recommended": ("NSMC.recommended(): the sizing rule (K 0.8 tau_max, NN1 scale "
                    "0.75 tau_max, per-joint hidden groups, Z by the reference's maxima, rate, "
                    "biases, mu = 0.2)",
                    REC),
    "recommended_mu1": ("recommended with mu = 1", {**REC, "mu": 1.0}),
    # NN1 stabilisers beside the recommended preset (NSMC module docstring)
    "recommended_nlms": ("recommended, normalised (NLMS) NN1 step",
                         {**REC, "nn1_step": "normalised"}),
    "recommended_sigma": ("recommended, sigma-modification 0.01",
                          {**REC, "nn1_leak": 0.01}),
    "recommended_emod": ("recommended, e-modification 0.1",
                         {**REC, "nn1_leak": 0.1, "nn1_leak_rule": "e"}),
    "recommended_dead_zone": ("recommended, dead zone 2 % of U_max on U_c",
                              {**REC, "nn1_dead_zone": 0.02}),
    "recommended_projection": ("recommended, NN1 weights projected onto [-2, 2]",
                               {**REC, "nn1_weight_max": 2.0}),
    "recommended_sliding_rate": ("recommended, each joint's NN1 learning gain 0.7 x its "
                                 "sliding rate from the online inertia estimate",
                                 {**REC, "nn1_step": "sliding_rate"}),
}


def run_study(duration: float = 100.0, variants: list[str] | None = None, seed: int = 0,
              progress: bool = True) -> dict[str, Any]:
    """Run the variants on the paper scenario; return a JSON-ready table.

    Parameters
    ----------
    duration : float
        Simulated time per run, s (at least two reference periods).
    variants : list of str, optional
        Names from :data:`VARIANTS` (default: all).
    seed : int
        Seed of NN1's initial weights (>= 0).
    progress : bool
        Show a progress bar on stderr.
    """
    names = list(VARIANTS) if variants is None else variants
    for n in names:
        if n not in VARIANTS:
            raise ConfigError("--variants", n, f"names from {sorted(VARIANTS)}")
    arm = TwoLinkArm.paper()
    ref = paper_reference()
    period = ref.period
    if not (isinstance(duration, int | float) and math.isfinite(duration)
            and duration >= 2 * period):
        raise ConfigError("--duration", duration,
                          f"a number of seconds >= {2 * period:g} (two reference periods)")
    # numpy's generators take only non-negative integer seeds
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError("--seed", seed, "an integer >= 0")
    # the last full cycle, as for nsmc run and nsmc reproduce
    window = final_cycle(period, duration)
    e0 = (0.1, 0.1)
    opts = SimOptions()

    def measure(name: str, ctrl: Any) -> dict[str, Any]:
        sc = Scenario(name=name, plant=arm, controller=ctrl, reference=ref, options=opts,
                      duration=duration, seed=seed, initial_error=e0, window=window)
        t = time.perf_counter()
        r = sc.simulate()
        row: dict[str, Any] = {"success": r.success, "message": r.message,
                               "wall_s": time.perf_counter() - t}
        if not r.success or r.t[-1] < window[0]:
            return row
        m = scenario_metrics(sc, r)
        keys = ["rms_error", "chattering_index"]
        if r.capabilities.get("equivalent_control"):
            keys += ["ueq_correlation", "ueq_relative_error"]
        row.update({k: m[k] for k in keys})
        row["K11_final"] = float(r.diagnostics["K"][-1, 0, 0])
        row["G11_final"] = float(r.diagnostics["G"][-1, 0, 0])
        row["G13_final"] = float(r.diagnostics["G"][-1, 0, 2])
        return row

    rows: dict[str, Any] = {}
    # built as a config builds these presets for this arm
    refs = {n: build_controller(n, arm, opts.Ts, reference=ref) for n in REFERENCES}
    jobs = [(n, refs[n], "reference") for n in refs] + \
           [(n, NSMC.paper(**VARIANTS[n][1]), VARIANTS[n][0]) for n in names]
    iterator: Any = jobs
    if progress:
        from tqdm import tqdm

        say_if_compiling((arm, ctrl) for _, ctrl, _ in jobs)
        iterator = tqdm(jobs, desc="study", unit="run")
    for name, ctrl, desc in iterator:
        rows[name] = {"description": desc, **measure(name, ctrl)}
    mf = np.asarray(rows["nsmc_recommended_model_free"]["rms_error"])
    sign = np.asarray(rows["smc_sign"]["chattering_index"])
    for row in rows.values():
        if "rms_error" in row:
            row["rms_ratio_vs_model_free"] = (np.asarray(row["rms_error"]) / mf).tolist()
            row["chattering_vs_sign"] = (np.asarray(row["chattering_index"]) / sign).tolist()
    return {"duration": duration, "window": list(window), "seed": seed,
            "initial_error": list(e0), "rows": rows}


def to_markdown(study: dict[str, Any]) -> str:
    """The study as a markdown table (numbers per joint: base / elbow)."""

    def pair(v: Any, fmt: str) -> str:
        return "-" if v is None else " / ".join(format(x, fmt) for x in v)

    lines = [f"Final-cycle window {study['window'][0]:g}-{study['window'][1]:g} s of a "
             f"{study['duration']:g} s run; values base / elbow.", "",
             "| variant | stable | RMS error (mrad) | ratio vs model-free | chattering "
             "(N m/s) | U_eq corr | U_eq rel. err | K11 end | G11/G13 end | what |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in study["rows"].items():
        rms = r.get("rms_error")
        slope = (f"{r['G11_final'] / r['G13_final']:.1f}" if "G11_final" in r else "-")
        lines.append(
            f"| {name} | {'yes' if r['success'] else 'NO: ' + r['message']} | "
            f"{pair(None if rms is None else [1e3 * x for x in rms], '.3f')} | "
            f"{pair(r.get('rms_ratio_vs_model_free'), '.3f')} | "
            f"{pair(r.get('chattering_index'), '.1f')} | "
            f"{pair(r.get('ueq_correlation'), '.3f')} | "
            f"{pair(r.get('ueq_relative_error'), '.3f')} | "
            f"{r.get('K11_final', float('nan')):.1f} | {slope} | {r['description']} |")
    return "\n".join(lines) + "\n"


def write_study(out: Path, duration: float = 100.0, variants: list[str] | None = None,
                seed: int = 0, progress: bool = True) -> str:
    """Run the study and write ``study.json`` and ``study.md`` into ``out`` (created; the
    folders made for it are removed again if the study is refused or fails); returns
    the markdown."""
    # an unwritable place fails here, not after the runs; refused input leaves nothing
    made = [p for p in (out, *out.parents) if not p.exists()]
    out.mkdir(parents=True, exist_ok=True)
    try:
        study = run_study(duration, variants, seed, progress=progress)
    except BaseException:
        for folder in made:  # the innermost first; each still empty
            try:
                folder.rmdir()
            except OSError:
                break
        raise
    atomic_write_text(out / "study.json", json.dumps(study, indent=2, allow_nan=True))
    md = to_markdown(study)
    atomic_write_text(out / "study.md", md)
    return md
