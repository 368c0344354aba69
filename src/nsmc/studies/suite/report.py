"""The suite's leaderboard: per-run scores, per-cell statistics with bootstrap
intervals, the Pareto front of accuracy against effort, two rankings (by RMS error
alone and within an effort budget), a summary over the same cells for every
controller, and what NSMC wins and loses, every sentence computed from the numbers of
the runs.

A run's scores (from its final-cycle metrics, one number over the joints):

* ``rms``: sqrt(mean_j rms_error_j^2), rad; inf for a run that diverged (or stopped
  before its final cycle), so it ranks behind every finished run;
* ``chattering``: mean_j chattering_index_j / tau_max_j, 1/s (the torque's total
  variation per second in units of each joint's limit, comparable across joints);
* ``saturation``: mean_j saturation_fraction_j (shown as a percentage, as
  ``nsmc any-arm``);
* ``worst_cycle``: max_j worst_cycle_rms_error_j, rad (NaN with too few cycles).

A cell (arm, scenario, controller) is summarised by the median over its seeds, the
interquartile range and a bootstrap confidence interval of the median of ``rms``
(:data:`BOOTSTRAP_RESAMPLES` resamples of the seeds, percentile interval of
:data:`CONFIDENCE`, generator seeded with :data:`BOOTSTRAP_SEED`), and the medians of
the other scores.

Per (arm, scenario):

* the **Pareto front**: the controllers that no other controller beats in both median
  ``rms`` and median ``chattering`` (:func:`pareto_front`);
* the **RMS-only rank**: controllers ordered by median ``rms`` (ties by chattering);
  consecutive controllers whose interval overlaps the interval of the first of their
  group share its rank (:func:`shared_ranks`; competition ranking: 1, 1, 3);
* the **effort budget**: :attr:`Plan.effort_budget` x the median chattering of the
  smoothest *tracking* controller, one whose median ``rms`` is within
  :data:`TRACKING_FACTOR` of the cell's best; the **budgeted rank** orders the
  controllers within the budget first and those over it after them, each part as the
  RMS-only rank. The budgeted rank headlines: a controller that buys accuracy with a
  torque that varies far more than a smooth one needs (high-frequency actuator load,
  excited flexible modes, heat) is not one an engineer would deploy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ... import __version__

NSMC = "nsmc_recommended"
#: bootstrap of a cell's median RMS over its seeds: resamples, confidence, seed
BOOTSTRAP_RESAMPLES = 2000
CONFIDENCE = 0.95
BOOTSTRAP_SEED = 20000
#: a tracking controller's median RMS is within this factor of the cell's best
TRACKING_FACTOR = 10.0
#: the default effort budget: this multiple of the smoothest tracking controller's
#: chattering (Plan.effort_budget)
EFFORT_BUDGET = 10.0
#: fewer seeds than this: the intervals say little (stated in the leaderboard)
MIN_SEEDS_FOR_INTERVALS = 5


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


def bootstrap_median_interval(x: Sequence[float] | np.ndarray, resamples: int = BOOTSTRAP_RESAMPLES,
                              confidence: float = CONFIDENCE, seed: int = BOOTSTRAP_SEED
                              ) -> tuple[float, float]:
    """Percentile bootstrap interval of the median of ``x`` (inf allowed: a diverged
    run): ``resamples`` draws of len(x) values with replacement, from a generator
    seeded with ``seed``; the interval's ends are order statistics of the resampled
    medians (no interpolation, so that inf stays inf)."""
    a = np.asarray(x, float)
    if a.size == 0:
        return math.nan, math.nan
    rng = np.random.default_rng([seed, a.size])
    idx = rng.integers(0, a.size, size=(resamples, a.size))
    with np.errstate(invalid="ignore"):
        meds = np.sort(np.median(a[idx], axis=1))
    alpha = (1.0 - confidence) / 2.0
    lo = meds[int(math.floor(alpha * resamples))]
    hi = meds[min(resamples - 1, int(math.ceil((1.0 - alpha) * resamples)) - 1)]
    return float(lo), float(hi)


def cell_stats(runs: Sequence[dict[str, Any]]) -> dict[tuple[str, str, str], dict[str, Any]]:
    """Per (arm, scenario, controller): median, IQR and bootstrap interval of ``rms``
    over the seeds, median chattering, saturation and worst cycle, diverged and total
    run counts."""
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
        lo, hi = bootstrap_median_interval(rms)
        out[key] = {"median_rms": float(q50), "iqr_rms": float(q75 - q25),
                    "ci_lo": lo, "ci_hi": hi,
                    "chattering": _median([s["chattering"] for s in scores]),
                    "saturation": _median([s["saturation"] for s in scores]),
                    "worst_cycle": _median([s["worst_cycle"] for s in scores]),
                    "diverged": int(sum(s["diverged"] for s in scores)), "n": len(scores)}
    return out


Entry = tuple[str, dict[str, Any], bool]


def rankings(plan: Any, stats: dict[tuple[str, str, str], dict[str, Any]]
             ) -> dict[tuple[str, str], list[Entry]]:
    """Per (arm, scenario) with runs: [(controller, stats, borrowed)] by median RMS,
    best first (ties by chattering); ``borrowed``: a model-free controller's nominal
    cell standing for a model-only scenario."""
    same_as = {(n["arm"], n["scenario"], n["controller"]): n["same_as"]
               for n in plan.not_applicable if n.get("same_as")}
    out: dict[tuple[str, str], list[Entry]] = {}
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


def shared_ranks(ordered: Sequence[dict[str, Any]], first_rank: int = 1) -> list[int]:
    """Ranks of cells already ordered by median RMS: a cell whose interval
    [ci_lo, ci_hi] overlaps that of the first cell of the current group shares the
    group's rank; the next cell that does not starts a new group, ranked by its
    position (1, 1, 3, ...)."""
    ranks: list[int] = []
    lead: dict[str, Any] | None = None
    for i, s in enumerate(ordered):
        if lead is not None and _key(s["ci_lo"]) <= _key(lead["ci_hi"]):
            ranks.append(ranks[-1])
            continue
        lead = s
        ranks.append(first_rank + i)
    return ranks


def pareto_front(points: Sequence[tuple[str, float, float]]) -> list[str]:
    """The names of ``(name, rms, chattering)`` points that no other point beats in both
    (lower is better; at least as good in both and better in one), by chattering;
    points with a non-finite coordinate are never on it."""
    ok = [p for p in points if math.isfinite(p[1]) and math.isfinite(p[2])]
    front = []
    for n, r, ch in ok:
        if not any((r2 <= r and c2 <= ch) and (r2 < r or c2 < ch) for _, r2, c2 in ok):
            front.append((ch, r, n))
    return [n for _, _, n in sorted(front)]


@dataclass
class CellRanking:
    """One (arm, scenario): its entries by median RMS, both ranks, the front, the
    budget."""

    entries: list[Entry]
    rms_rank: dict[str, int]
    budget_rank: dict[str, int]
    budget_order: list[str]
    front: set[str]
    within: dict[str, bool]
    budget: float
    reference: str | None
    stats: dict[str, dict[str, Any]] = field(default_factory=dict)
    borrowed: dict[str, bool] = field(default_factory=dict)

    def winners(self, budgeted: bool) -> list[str]:
        r = self.budget_rank if budgeted else self.rms_rank
        return [c for c in self.budget_order if r[c] == 1] if budgeted else \
            [c for c, _, _ in self.entries if r[c] == 1]


def effort_budget(entries: Sequence[Entry], factor: float) -> tuple[float, str | None]:
    """The cell's budget (1/s) and the smoothest tracking controller it is scaled from
    (module docstring); inf and None if no tracking controller has a chattering > 0."""
    finite = [s["median_rms"] for _, s, _ in entries if math.isfinite(s["median_rms"])]
    if not finite:
        return math.inf, None
    best = min(finite)
    tracking = [(s["chattering"], c) for c, s, _ in entries
                if math.isfinite(s["median_rms"]) and s["median_rms"] <= TRACKING_FACTOR * best
                and math.isfinite(s["chattering"]) and s["chattering"] > 0]
    if not tracking:
        return math.inf, None
    ch, c = min(tracking)
    return factor * ch, c


def rank_cell(entries: list[Entry], factor: float) -> CellRanking:
    """Both ranks, the front and the budget of one cell's entries."""
    entries = sorted(entries, key=lambda e: (_key(e[1]["median_rms"]),
                                             _key(e[1]["chattering"])))
    stats = [s for _, s, _ in entries]
    rms_rank = dict(zip([c for c, _, _ in entries], shared_ranks(stats), strict=True))
    budget, ref = effort_budget(entries, factor)
    within = {c: bool(math.isfinite(s["chattering"]) and s["chattering"] <= budget)
              for c, s, _ in entries}
    inside = [e for e in entries if within[e[0]]]
    over = [e for e in entries if not within[e[0]]]
    budget_rank = dict(zip([c for c, _, _ in inside],
                           shared_ranks([s for _, s, _ in inside]), strict=True))
    budget_rank.update(zip([c for c, _, _ in over],
                           shared_ranks([s for _, s, _ in over], len(inside) + 1),
                           strict=True))
    front = set(pareto_front([(c, s["median_rms"], s["chattering"]) for c, s, _ in entries]))
    return CellRanking(entries=entries, rms_rank=rms_rank, budget_rank=budget_rank,
                       budget_order=[c for c, _, _ in inside + over], front=front,
                       within=within, budget=budget, reference=ref,
                       stats={c: s for c, s, _ in entries},
                       borrowed={c: b for c, _, b in entries})


def cell_rankings(plan: Any, stats: dict[tuple[str, str, str], dict[str, Any]]
                  ) -> dict[tuple[str, str], CellRanking]:
    """:func:`rank_cell` of every (arm, scenario) with runs, at the plan's budget."""
    factor = float(getattr(plan, "effort_budget", EFFORT_BUDGET))
    return {k: rank_cell(e, factor) for k, e in rankings(plan, stats).items()}


def fmt(x: float, digits: int = 3) -> str:
    """A number for a table: 3 significant digits, "diverged" for inf, "-" for NaN."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if math.isinf(x):
        return "diverged"
    return f"{x:.{digits}g}"


def pct(x: float) -> str:
    """A fraction as a percentage (2 significant digits), "-" for NaN."""
    if x is None or math.isnan(x):
        return "-"
    return f"{100 * x:.2g} %"


def interval(s: dict[str, Any]) -> str:
    """A cell's bootstrap interval of the median RMS, "[lo, hi]"."""
    return f"[{fmt(s['ci_lo'])}, {fmt(s['ci_hi'])}]"


def _cell_table(cr: CellRanking) -> list[str]:
    lines = ["| budgeted rank | RMS-only rank | controller | Pareto | median RMS e (rad) | "
             f"{100 * CONFIDENCE:g} % interval (rad) | IQR (rad) | chattering (1/s) | "
             "within budget | saturated | worst cycle (rad) | diverged |",
             "|---:|---:|---|:-:|---:|---|---:|---:|:-:|---:|---:|---:|"]
    for c in cr.budget_order:
        s, borrowed = cr.stats[c], cr.borrowed[c]
        name = f"`{c}`" + (" (its nominal run)" if borrowed else "")
        if c == NSMC:
            name = f"**{name}**"
        lines.append(f"| {cr.budget_rank[c]} | {cr.rms_rank[c]} | {name} | "
                     f"{'◆' if c in cr.front else ''} | {fmt(s['median_rms'])} | "
                     f"{interval(s)} | {fmt(s['iqr_rms'], 2)} | {fmt(s['chattering'], 2)} | "
                     f"{'yes' if cr.within[c] else 'no'} | {pct(s['saturation'])} | "
                     f"{fmt(s['worst_cycle'])} | {s['diverged']}/{s['n']} |")
    return lines


def common_cells(plan: Any, ranks: dict[tuple[str, str], CellRanking],
                 arms: Sequence[str]) -> tuple[list[tuple[str, str]], list[str]]:
    """The cells of ``arms`` in which every controller that ran on them has an entry
    (its own run or, in a model-error cell, its nominal run), and those controllers."""
    keys = [k for k in ranks if k[0] in arms]
    ctrls = [c for c in plan.controllers if any(c in ranks[k].stats for k in keys)]
    return [k for k in keys if all(c in ranks[k].stats for c in ctrls)], ctrls


def rank_summary(plan: Any, ranks: dict[tuple[str, str], CellRanking],
                 arms: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """Per controller over the same cells (:func:`common_cells` of ``arms``, default
    every arm): mean budgeted and RMS-only ranks, shared firsts under each, cells on the
    Pareto front and over the budget; by mean budgeted rank."""
    cells, ctrls = common_cells(plan, ranks, list(plan.arms) if arms is None else arms)
    rows: list[dict[str, Any]] = []
    for c in ctrls:
        b = [ranks[k].budget_rank[c] for k in cells]
        r = [ranks[k].rms_rank[c] for k in cells]
        if not b:
            continue
        rows.append({"controller": c, "cells": len(cells),
                     "mean_budget_rank": float(np.mean(b)),
                     "mean_rms_rank": float(np.mean(r)),
                     "median_budget_rank": float(np.median(b)),
                     "firsts_budget": sum(x == 1 for x in b),
                     "firsts_rms": sum(x == 1 for x in r),
                     "front": sum(c in ranks[k].front for k in cells),
                     "over_budget": sum(not ranks[k].within[c] for k in cells),
                     "borrowed": sum(ranks[k].borrowed[c] for k in cells)})
    rows.sort(key=lambda x: (float(x["mean_budget_rank"]), float(x["mean_rms_rank"])))
    return rows


def _summary_table(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["| controller | cells | mean budgeted rank | mean RMS-only rank | median "
             "budgeted rank | firsts (budgeted) | firsts (RMS-only) | on Pareto front | "
             "over budget |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for row in rows:
        name = f"**`{row['controller']}`**" if row["controller"] == NSMC \
            else f"`{row['controller']}`"
        lines.append(f"| {name} | {row['cells']} | {row['mean_budget_rank']:.2f} | "
                     f"{row['mean_rms_rank']:.2f} | {row['median_budget_rank']:g} | "
                     f"{row['firsts_budget']} | {row['firsts_rms']} | {row['front']} | "
                     f"{row['over_budget']} |")
    return lines


def winner_changes(ranks: dict[tuple[str, str], CellRanking]) -> list[str]:
    """A table of the cells whose first place differs between the two rankings."""
    lines = ["| arm / scenario | RMS-only first | its chattering (1/s) | budget (1/s) | "
             "budgeted first | its chattering (1/s) |", "|---|---|---:|---:|---|---:|"]
    n = 0
    for (arm, sc), cr in ranks.items():
        a, b = cr.winners(False), cr.winners(True)
        if set(a) != set(b):
            n += 1
            lines.append(
                f"| {arm} / {sc} | {', '.join(f'`{c}`' for c in a)} | "
                f"{', '.join(fmt(cr.stats[c]['chattering'], 2) for c in a)} | "
                f"{fmt(cr.budget, 2)} | {', '.join(f'`{c}`' for c in b)} | "
                f"{', '.join(fmt(cr.stats[c]['chattering'], 2) for c in b)} |")
    head = [f"{n} of {len(ranks)} cells have another first place within the budget than "
            f"by RMS alone" + (":" if n else "."), ""]
    return head + (lines if n else [])


def nsmc_statement(plan: Any, ranks: dict[tuple[str, str], CellRanking]) -> list[str]:
    """What ``nsmc_recommended`` wins and loses, per arm and scenario, in sentences and a
    head-to-head table, from the budgeted ranks (the RMS-only ones beside)."""
    cells = [(k, cr) for k, cr in ranks.items() if NSMC in cr.stats]
    if not cells:
        return [f"`{NSMC}` was not run."]
    lines: list[str] = []
    wins, losses = [], []
    for (arm, sc), cr in cells:
        mine = cr.stats[NSMC]
        order = cr.budget_order
        if cr.budget_rank[NSMC] == 1:
            others = [c for c in order if c != NSMC]
            runner = others[0] if others else None
            shared = [c for c in others if cr.budget_rank[c] == 1]
            wins.append(f"{arm} / {sc}" + (
                f" (median RMS {fmt(mine['median_rms'])} rad vs "
                f"{fmt(cr.stats[runner]['median_rms'])} for `{runner}`"
                + (f"; first place shared with {', '.join(f'`{c}`' for c in shared)}"
                   if shared else "") + ")" if runner else ""))
        else:
            best = order[0]
            losses.append((arm, sc, cr, best, mine))
    borrowed = sum(cr.borrowed[NSMC] for _, cr in cells)
    firsts_rms = sum(cr.rms_rank[NSMC] == 1 for _, cr in cells)
    lines.append(f"**`{NSMC}` ranks first (alone or shared) in {len(wins)} of {len(cells)} "
                 f"arm x scenario cells within the effort budget**, and in {firsts_rms} by "
                 f"median final-cycle RMS error alone" + (
                     f" (in the {borrowed} model-error cells, where only the model-based "
                     f"controllers ran again, its nominal run stands)" if borrowed else "")
                 + ".")
    if wins:
        lines += ["", "It wins (budgeted): " + "; ".join(wins) + "."]
    if losses:
        lines += ["", "It loses (budgeted rank, RMS-only rank, and the budgeted winner):", ""]
        for arm, sc, cr, best, mine in losses:
            lines.append(f"- {arm} / {sc}: " + _loss(cr, best, mine))
    # head to head
    h2h: dict[str, list[int]] = {}
    for _, cr in cells:
        for c in cr.stats:
            if c == NSMC:
                continue
            w = h2h.setdefault(c, [0, 0, 0])
            a, b = cr.budget_rank[NSMC], cr.budget_rank[c]
            w[0 if a < b else (1 if a > b else 2)] += 1
    lines += ["", f"Head to head (cells where `{NSMC}`'s budgeted rank is better / worse / "
                  f"shared):", "", "| against | better | worse | shared |",
              "|---|---:|---:|---:|"]
    for c, (lo, hi, eq) in sorted(h2h.items(), key=lambda kv: -kv[1][0]):
        lines.append(f"| `{c}` | {lo} | {hi} | {eq} |")
    return lines


def _loss(cr: CellRanking, winner: str, mine: dict[str, Any]) -> str:
    """One lost cell in words: both ranks, the budgeted winner and the two medians (or
    who diverged)."""
    best = cr.stats[winner]
    n = len(cr.entries)
    ranks = f"rank {cr.budget_rank[NSMC]} of {n} (RMS-only {cr.rms_rank[NSMC]})"
    b, a = best["median_rms"], mine["median_rms"]
    if math.isinf(b):
        return "no controller finished most of its runs (every median run diverged)"
    over = "" if cr.within[NSMC] else f", over the budget of {fmt(cr.budget, 2)} 1/s"
    if math.isinf(a):
        return (f"{ranks}: diverged in {mine['diverged']} of {mine['n']} runs; "
                f"`{winner}` {fmt(b)} rad")
    return (f"{ranks}; `{winner}` {fmt(b)} rad vs {fmt(a)} rad "
            f"({fmt(a / b if b > 0 else math.inf, 2)}x), with {fmt(best['chattering'], 2)} "
            f"vs {fmt(mine['chattering'], 2)} 1/s chattering{over}")


def uncertainty_summary(plan: Any, ranks: dict[tuple[str, str], CellRanking]
                        ) -> list[str]:
    """How wide the intervals of each cell's top 3 (RMS-only order) are, relative to
    their medians, and how many ranks are shared, per arm."""
    lines = ["| arm | cells | top-3 interval width / median: median | max | cells with a "
             "shared first place (RMS-only) | (budgeted) | controllers sharing a rank with "
             "another (RMS-only) |", "|---|---:|---:|---:|---:|---:|---:|"]
    for arm in plan.arms:
        keys = [k for k in ranks if k[0] == arm]
        if not keys:
            continue
        widths = []
        shared_first = shared_first_b = tied = 0
        for k in keys:
            cr = ranks[k]
            for _, s, _ in cr.entries[:3]:
                if math.isfinite(s["ci_hi"]) and s["median_rms"] > 0:
                    widths.append((s["ci_hi"] - s["ci_lo"]) / s["median_rms"])
            shared_first += len(cr.winners(False)) > 1
            shared_first_b += len(cr.winners(True)) > 1
            counts: dict[int, int] = {}
            for r in cr.rms_rank.values():
                counts[r] = counts.get(r, 0) + 1
            tied += sum(v for v in counts.values() if v > 1)
        w = np.asarray(widths)
        med = float(np.median(w)) if w.size else math.nan
        top = float(np.max(w)) if w.size else math.nan
        lines.append(f"| {arm} | {len(keys)} | {fmt(med, 2)} | {fmt(top, 2)} | "
                     f"{shared_first} | {shared_first_b} | {tied} |")
    return lines


def _arm_groups(plan: Any) -> list[tuple[str, list[str]]]:
    groups: dict[str, list[str]] = {}
    for arm, info in plan.arms.items():
        groups.setdefault(info.get("group", "standard"), []).append(arm)
    titles = {"standard": "the standard arms", "population": "the generated arms"}
    return [(titles.get(g, g), arms) for g, arms in groups.items()]


def summary_sections(plan: Any, ranks: dict[tuple[str, str], CellRanking]
                     ) -> list[tuple[str, list[str], list[dict[str, Any]]]]:
    """(title, arms, rank_summary rows) per group of arms (standard, generated)."""
    out = []
    for title, arms in _arm_groups(plan):
        rows = rank_summary(plan, ranks, arms)
        if rows:
            out.append((title, arms, rows))
    return out


def _intro(plan: Any, runs: Sequence[dict[str, Any]]) -> str:
    mode = plan.mode
    n_div = sum(not r["success"] for r in runs)
    factor = float(getattr(plan, "effort_budget", EFFORT_BUDGET))
    if mode.seeds == 1:
        few = (" With one seed per cell there is no interval: ranks are shared only where "
               "two runs score the same.")
    elif mode.seeds < MIN_SEEDS_FOR_INTERVALS:
        few = (f" With {mode.seeds} seeds per cell an interval spans nearly the whole range "
               f"of the runs, and ranks are shared often.")
    else:
        few = ""
    return (f"{len(runs)} runs: {len(plan.arms)} arms x {len(plan.scenarios)} scenarios x "
            f"{len(plan.controllers)} controllers, {mode.seeds} Monte Carlo run(s) per cell "
            f"(seeded initial error, learned state and sensor noise); {n_div} runs "
            f"diverged. Scores over each run's final reference cycle: RMS e = sqrt(mean over "
            f"joints of the per-joint RMS error); chattering = mean over joints of the "
            f"torque's total variation per second / the joint's torque limit (1/s); "
            f"saturated = share of samples at the limit (%); worst cycle = the largest "
            f"per-cycle RMS error after the first 3 cycles (- with fewer cycles). Per cell: "
            f"the median over the seeds, its {100 * CONFIDENCE:g} % bootstrap interval "
            f"({BOOTSTRAP_RESAMPLES} resamples of the seeds) and the IQR. **Ranks**: by "
            f"median RMS e; consecutive controllers whose interval overlaps that of the "
            f"first of their group share its rank. The **budgeted rank** (the headline) puts "
            f"every controller whose median chattering exceeds the cell's effort budget, "
            f"{factor:g} x the chattering of the smoothest controller whose median RMS e is "
            f"within {TRACKING_FACTOR:g} x the cell's best, after all that meet it; the "
            f"**RMS-only rank** ignores effort. ◆: on the cell's Pareto front of (median RMS "
            f"e, median chattering). In the model-error cells the controllers that use no "
            f"model enter with their nominal run (the model's error cannot change their "
            f"runs), so every summary compares every controller over the same cells." + few)


def leaderboard_markdown(plan: Any, runs: Sequence[dict[str, Any]],
                         figures: Sequence[tuple[str, str]] = ()) -> str:
    """The whole leaderboard.md."""
    stats = cell_stats(runs)
    ranks = cell_rankings(plan, stats)
    mode = plan.mode
    lines = [f"# nsmc suite leaderboard (nsmc {__version__}, {mode.name} mode)", "",
             _intro(plan, runs), ""]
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
    for title, arms, rows in summary_sections(plan, ranks):
        cells, _ = common_cells(plan, ranks, arms)
        left = sum(1 for k in ranks if k[0] in arms) - len(cells)
        lines += ["", f"## Summary of ranks over {title}", "",
                  f"Every controller over the same {len(cells)} arm x scenario cells of "
                  f"{', '.join(arms)}" + (f" ({left} cells left out: a controller has no "
                                          f"entry there)" if left else "")
                  + "; sorted by mean budgeted rank.", ""]
        lines += _summary_table(rows)
    lines += ["", "## Where the effort budget changes the winner", ""]
    lines += winner_changes(ranks)
    lines += ["", "## Uncertainty", "",
              f"Width of the {100 * CONFIDENCE:g} % bootstrap interval of the median RMS e, "
              f"relative to the median, over the top 3 controllers (RMS-only order) of every "
              f"cell, and the ranks shared because intervals overlap:", ""]
    lines += uncertainty_summary(plan, ranks)
    lines += ["", f"## What NSMC (`{NSMC}`) wins and loses", ""]
    lines += nsmc_statement(plan, ranks)
    lines += ["", "## Rank of NSMC per arm and scenario (budgeted / RMS-only)", "",
              "| arm | " + " | ".join(plan.scenarios) + " |",
              "|---|" + "---:|" * len(plan.scenarios)]
    for arm in plan.arms:
        row = []
        for sc in plan.scenarios:
            cr = ranks.get((arm, sc))
            row.append(f"{cr.budget_rank[NSMC]} / {cr.rms_rank[NSMC]} of {len(cr.entries)}"
                       if cr is not None and NSMC in cr.stats else "-")
        lines.append(f"| {arm} | " + " | ".join(row) + " |")
    for arm, info in plan.arms.items():
        lines += ["", f"## {arm}: {info['title']}", "",
                  f"Ts = {info['Ts'] * 1e3:g} ms, reference period {info['period']:g} s, "
                  f"{info['duration']:g} s per run ({info['engine']} engine); torque limits "
                  f"{', '.join(fmt(x) for x in info['tau_max'])} N m."]
        for sc in plan.scenarios:
            cr = ranks.get((arm, sc))
            lines += ["", f"### {arm} / {sc}", ""]
            setup = info.get("setups", {}).get(sc)
            if setup:
                lines += ["Setup: " + ", ".join(f"{k} = {v}" for k, v in setup.items()), ""]
            if cr is not None:
                lines += [f"Effort budget {fmt(cr.budget, 2)} 1/s"
                          + (f" ({getattr(plan, 'effort_budget', EFFORT_BUDGET):g} x "
                             f"`{cr.reference}`'s {fmt(cr.stats[cr.reference]['chattering'], 2)}"
                             f" 1/s)" if cr.reference else " (no tracking controller)")
                          + ".", ""]
                lines += _cell_table(cr)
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
    """``python -m nsmc.studies.suite.report LEADERBOARD.md DOC.md``: put the
    leaderboard into the document's generated block."""
    import sys
    from pathlib import Path

    from ...io import atomic_write_text

    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 2:
        print("usage: python -m nsmc.studies.suite.report LEADERBOARD.md DOC.md",
              file=sys.stderr)
        return 2
    board, doc = Path(args[0]), Path(args[1])
    atomic_write_text(doc, insert_leaderboard(board.read_text("utf-8"),
                                              doc.read_text("utf-8")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
