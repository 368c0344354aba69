"""The suite's leaderboard: per-run scores, per-cell statistics, ranks, and what NSMC
wins and loses, every sentence computed from the numbers of the runs.

A run's scores (from its final-cycle metrics, one number over the joints):

* ``rms``: sqrt(mean_j rms_error_j^2), rad; inf for a run that diverged (or stopped
  before its final cycle), so it ranks behind every finished run;
* ``chattering``: mean_j chattering_index_j / tau_max_j, 1/s (the torque's total
  variation per second in units of each joint's limit, comparable across joints);
* ``saturation``: mean_j saturation_fraction_j;
* ``worst_cycle``: max_j worst_cycle_rms_error_j, rad (NaN with too few cycles).

A cell (arm, scenario, controller) is summarised by the median over its seeds and the
interquartile range of ``rms``; controllers are ranked per (arm, scenario) by median
``rms``, ties by median chattering.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import __version__

NSMC = "nsmc_recommended"


def _vals(run: dict[str, Any], metric: str) -> np.ndarray:
    v = run["metrics"].get(metric)
    if v is None:
        return np.full(len(run["joint_names"]), np.nan)
    return np.array([np.nan if x is None else float(x) for x in v])


def run_scores(run: dict[str, Any]) -> dict[str, float]:
    """The scores of one run (module docstring)."""
    rms = _vals(run, "rms_error")
    ok = bool(run["success"]) and bool(np.all(np.isfinite(rms)))
    tau = np.asarray(run["tau_max"], float)
    scale = np.where(np.isfinite(tau) & (tau > 0), tau, 1.0)
    worst = _vals(run, "worst_cycle_rms_error")
    return {
        "rms": float(np.sqrt(np.mean(rms ** 2))) if ok else math.inf,
        "chattering": float(np.mean(_vals(run, "chattering_index") / scale)),
        "saturation": float(np.mean(_vals(run, "saturation_fraction"))),
        "worst_cycle": float(np.max(worst)) if np.all(np.isfinite(worst)) else math.nan,
        "diverged": not ok,
    }


def _median(x: Sequence[float]) -> float:
    a = np.asarray([v for v in x if not math.isnan(v)], float)
    return float(np.median(a)) if a.size else math.nan


def cell_stats(runs: Sequence[dict[str, Any]]) -> dict[tuple[str, str, str], dict[str, Any]]:
    """Per (arm, scenario, controller): median and IQR of ``rms`` over the seeds, median
    chattering, saturation and worst cycle, diverged and total run counts."""
    groups: dict[tuple[str, str, str], list[dict[str, float]]] = {}
    for r in runs:
        groups.setdefault((r["arm"], r["scenario"], r["controller"]), []).append(
            run_scores(r))
    out = {}
    for key, scores in groups.items():
        rms = np.array([s["rms"] for s in scores])
        with np.errstate(invalid="ignore"):
            q25, q50, q75 = (np.percentile(rms, [25, 50, 75]) if np.all(np.isfinite(rms))
                             else (math.nan, float(np.median(rms)), math.nan))
        out[key] = {"median_rms": float(q50), "iqr_rms": float(q75 - q25),
                    "chattering": _median([s["chattering"] for s in scores]),
                    "saturation": _median([s["saturation"] for s in scores]),
                    "worst_cycle": _median([s["worst_cycle"] for s in scores]),
                    "diverged": int(sum(s["diverged"] for s in scores)), "n": len(scores)}
    return out


def rankings(plan: Any, stats: dict[tuple[str, str, str], dict[str, Any]]
             ) -> dict[tuple[str, str], list[tuple[str, dict[str, Any], bool]]]:
    """Per (arm, scenario) with runs: [(controller, stats, borrowed)] best first;
    ``borrowed``: a model-free controller's nominal cell standing for a model-only
    scenario."""
    same_as = {(n["arm"], n["scenario"], n["controller"]): n["same_as"]
               for n in plan.not_applicable if n.get("same_as")}
    out: dict[tuple[str, str], list[tuple[str, dict[str, Any], bool]]] = {}
    for arm in plan.arms:
        for sc in plan.scenarios:
            entries = []
            for c in plan.controllers:
                if (arm, sc, c) in stats:
                    entries.append((c, stats[(arm, sc, c)], False))
                elif (arm, sc, c) in same_as and (arm, same_as[(arm, sc, c)], c) in stats:
                    entries.append((c, stats[(arm, same_as[(arm, sc, c)], c)], True))
            if any(not b for _, _, b in entries):
                entries.sort(key=lambda e: (_key(e[1]["median_rms"]),
                                            _key(e[1]["chattering"])))
                out[(arm, sc)] = entries
    return out


def _key(x: float) -> float:
    return math.inf if math.isnan(x) else x


def fmt(x: float, digits: int = 3) -> str:
    """A number for a table: 3 significant digits, "diverged" for inf, "-" for NaN."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if math.isinf(x):
        return "diverged"
    return f"{x:.{digits}g}"


def _cell_table(entries: list[tuple[str, dict[str, Any], bool]]) -> list[str]:
    lines = ["| rank | controller | median RMS e (rad) | IQR (rad) | chattering (1/s) | "
             "saturated | worst cycle (rad) | diverged |",
             "|---:|---|---:|---:|---:|---:|---:|---:|"]
    for i, (c, s, borrowed) in enumerate(entries, start=1):
        name = f"`{c}`" + (" (its nominal run)" if borrowed else "")
        if c == NSMC:
            name = f"**{name}**"
        lines.append(f"| {i} | {name} | {fmt(s['median_rms'])} | {fmt(s['iqr_rms'], 2)} | "
                     f"{fmt(s['chattering'], 2)} | {fmt(s['saturation'], 2)} | "
                     f"{fmt(s['worst_cycle'])} | {s['diverged']}/{s['n']} |")
    return lines


def rank_summary(plan: Any, ranks: dict[tuple[str, str], list[tuple[str, dict[str, Any], bool]]]
                 ) -> list[dict[str, Any]]:
    """Per controller over every cell it ran in: mean and median rank, firsts, cells."""
    by: dict[str, list[int]] = {c: [] for c in plan.controllers}
    for entries in ranks.values():
        for i, (c, _, borrowed) in enumerate(entries, start=1):
            if not borrowed:
                by[c].append(i)
    rows: list[dict[str, Any]] = [
        {"controller": c, "cells": len(r), "mean_rank": float(np.mean(r)),
         "median_rank": float(np.median(r)), "firsts": sum(x == 1 for x in r)}
        for c, r in by.items() if r]
    rows.sort(key=lambda x: float(x["mean_rank"]))
    return rows


def nsmc_statement(plan: Any, ranks: dict[tuple[str, str], list[tuple[str, dict[str, Any], bool]]]
                   ) -> list[str]:
    """What ``nsmc_recommended`` wins and loses, per arm and scenario, in sentences and a
    head-to-head table, from the ranks."""
    cells = [(k, e) for k, e in ranks.items() if any(c == NSMC for c, _, _ in e)]
    if not cells:
        return [f"`{NSMC}` was not run."]
    lines: list[str] = []
    wins, losses = [], []
    for (arm, sc), entries in cells:
        names = [c for c, _, _ in entries]
        i = names.index(NSMC)
        mine = entries[i][1]
        if i == 0:
            runner = entries[1] if len(entries) > 1 else None
            wins.append(f"{arm} / {sc}" + (
                f" (median RMS {fmt(mine['median_rms'])} rad vs {fmt(runner[1]['median_rms'])}"
                f" for `{runner[0]}`)" if runner else ""))
        else:
            best = entries[0]
            losses.append((arm, sc, i + 1, len(entries), best, mine))
    borrowed = sum(next(b for c, _, b in e if c == NSMC) for _, e in cells)
    lines.append(f"**`{NSMC}` ranks first in {len(wins)} of {len(cells)} arm x scenario "
                 f"cells** (by median final-cycle RMS error" + (
                     f"; in the {borrowed} model-error cells, where only the model-based "
                     f"controllers ran again, its nominal run stands" if borrowed else "")
                 + ").")
    if wins:
        lines.append("")
        lines.append("It wins: " + "; ".join(wins) + ".")
    if losses:
        lines.append("")
        lines.append("It loses (rank, and the winner):")
        lines.append("")
        for arm, sc, rank, n, best, mine in losses:
            lines.append(f"- {arm} / {sc}: " + _loss(rank, n, best[0], best[1], mine))
    # head to head
    h2h: dict[str, list[int]] = {}
    for _, entries in cells:
        mine = next(s for c, s, _ in entries if c == NSMC)
        for c, s, _ in entries:
            if c == NSMC:
                continue
            w = h2h.setdefault(c, [0, 0, 0])
            a, b = _key(mine["median_rms"]), _key(s["median_rms"])
            w[0 if a < b else (1 if a > b else 2)] += 1
    lines += ["", f"Head to head (cells where `{NSMC}`'s median RMS is lower / higher / "
                  f"equal):", "", "| against | lower | higher | equal |", "|---|---:|---:|---:|"]
    for c, (lo, hi, eq) in sorted(h2h.items(), key=lambda kv: -kv[1][0]):
        lines.append(f"| `{c}` | {lo} | {hi} | {eq} |")
    return lines


def _loss(rank: int, n: int, winner: str, best: dict[str, Any], mine: dict[str, Any]) -> str:
    """One lost cell in words: the rank, the winner and the two medians (or who
    diverged)."""
    b, a = best["median_rms"], mine["median_rms"]
    if math.isinf(b):
        return "no controller finished most of its runs (every median run diverged)"
    if math.isinf(a):
        return (f"rank {rank} of {n}: diverged in {mine['diverged']} of {mine['n']} runs; "
                f"`{winner}` {fmt(b)} rad")
    return (f"rank {rank} of {n}; `{winner}` {fmt(b)} rad vs {fmt(a)} rad "
            f"({fmt(a / b if b > 0 else math.inf, 2)}x), with {fmt(best['chattering'], 2)} "
            f"vs {fmt(mine['chattering'], 2)} 1/s chattering")


def leaderboard_markdown(plan: Any, runs: Sequence[dict[str, Any]],
                         figures: Sequence[tuple[str, str]] = ()) -> str:
    """The whole leaderboard.md."""
    stats = cell_stats(runs)
    ranks = rankings(plan, stats)
    mode = plan.mode
    n_div = sum(not r["success"] for r in runs)
    lines = [f"# nsmc suite leaderboard (nsmc {__version__}, {mode.name} mode)", "",
             f"{len(runs)} runs: {len(plan.arms)} arms x {len(plan.scenarios)} scenarios x "
             f"{len(plan.controllers)} controllers, {mode.seeds} Monte Carlo run(s) per cell "
             f"(seeded initial error, learned state and sensor noise); {n_div} runs "
             f"diverged. Scores over each run's final reference cycle: RMS e = sqrt(mean over "
             f"joints of the per-joint RMS error); chattering = mean over joints of the "
             f"torque's total variation per second / the joint's torque limit; saturated = "
             f"fraction of samples at the limit; worst cycle = the largest per-cycle RMS "
             f"error after the first 3 cycles (- with fewer cycles). Controllers are ranked "
             f"by median RMS e over the seeds (IQR: interquartile range).", ""]
    lines += ["## Arms", "",
              "| arm | Ts (ms) | period (s) | run (s) | engine | torque limits (N m) | "
              "peak reference torque (N m) |", "|---|---:|---:|---:|---|---|---|"]
    for arm, info in plan.arms.items():
        lines.append(f"| {arm} | {info['Ts'] * 1e3:g} | {info['period']:.4g} | "
                     f"{info['duration']:.4g} | {info['engine']} | "
                     f"{', '.join(fmt(x) for x in info['tau_max'])} | "
                     f"{', '.join(fmt(x) for x in info['peak_torque'])} |")
    lines += ["", "## Scenarios", "", "| scenario | what changes |", "|---|---|"]
    for sc, info in plan.scenarios.items():
        only = " (model-based controllers only; the others' nominal runs stand for it)" \
            if info["model_only"] else ""
        lines.append(f"| `{sc}` | {info['description']}{only} |")
    lines += ["", "## Summary of ranks", "",
              "| controller | cells | mean rank | median rank | firsts |",
              "|---|---:|---:|---:|---:|"]
    for row in rank_summary(plan, ranks):
        name = f"**`{row['controller']}`**" if row["controller"] == NSMC \
            else f"`{row['controller']}`"
        lines.append(f"| {name} | {row['cells']} | {row['mean_rank']:.2f} | "
                     f"{row['median_rank']:g} | {row['firsts']} |")
    lines += ["", f"## What NSMC (`{NSMC}`) wins and loses", ""]
    lines += nsmc_statement(plan, ranks)
    lines += ["", "## Rank of NSMC per arm and scenario", "",
              "| arm | " + " | ".join(plan.scenarios) + " |",
              "|---|" + "---:|" * len(plan.scenarios)]
    for arm in plan.arms:
        cells = []
        for sc in plan.scenarios:
            entries = ranks.get((arm, sc), [])
            names = [c for c, _, _ in entries]
            cells.append(f"{names.index(NSMC) + 1}/{len(names)}" if NSMC in names else "-")
        lines.append(f"| {arm} | " + " | ".join(cells) + " |")
    for arm, info in plan.arms.items():
        lines += ["", f"## {arm}: {info['title']}", "",
                  f"Ts = {info['Ts'] * 1e3:g} ms, reference period {info['period']:g} s, "
                  f"{info['duration']:g} s per run ({info['engine']} engine); torque limits "
                  f"{', '.join(fmt(x) for x in info['tau_max'])} N m."]
        for sc in plan.scenarios:
            ranked = ranks.get((arm, sc))
            lines += ["", f"### {arm} / {sc}", ""]
            setup = info.get("setups", {}).get(sc)
            if setup:
                lines += ["Setup: " + ", ".join(f"{k} = {v}" for k, v in setup.items()), ""]
            if ranked:
                lines += _cell_table(ranked)
            na = [n for n in plan.not_applicable if n["arm"] == arm and n["scenario"] == sc
                  and not n.get("same_as")]
            if na:
                lines += [""] + [f"Not applicable: `{n['controller']}`: {n['reason']}"
                                 for n in _dedupe(na)]
    if figures:
        lines += ["", "## Figures", ""]
        lines += [f"- [{f}]({f}): {caption}" for f, caption in figures]
    return "\n".join(lines) + "\n"


def _dedupe(na: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Not-applicable entries; one line for a reason shared by every controller."""
    reasons = {n["reason"] for n in na}
    if len(reasons) == 1 and len(na) > 1:
        return [{"controller": "every controller", "reason": na[0]["reason"]}]
    return na


BEGIN = "<!-- leaderboard: begin (generated; do not edit by hand) -->"
END = "<!-- leaderboard: end -->"


def insert_leaderboard(leaderboard: str, doc: str) -> str:
    """``doc`` with the text between its :data:`BEGIN` and :data:`END` markers replaced
    by ``leaderboard``: its headings one level down, without its list of figures (links
    into the suite's output folder)."""
    if BEGIN not in doc or END not in doc:
        raise ValueError(f"the document has no {BEGIN!r} ... {END!r} block")
    text = leaderboard.strip().split("\n## Figures\n")[0].strip()
    body = "\n".join("#" + line if line.startswith("#") else line
                     for line in text.splitlines())
    head, rest = doc.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{body}\n{END}{tail}"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m nsmc.experiments.suite_report LEADERBOARD.md DOC.md``: put the
    leaderboard into the document's generated block."""
    import sys
    from pathlib import Path

    from ..io import atomic_write_text

    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 2:
        print("usage: python -m nsmc.experiments.suite_report LEADERBOARD.md DOC.md",
              file=sys.stderr)
        return 2
    board, doc = Path(args[0]), Path(args[1])
    atomic_write_text(doc, insert_leaderboard(board.read_text("utf-8"),
                                              doc.read_text("utf-8")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
