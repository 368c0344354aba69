"""The suite's figures, registered in the figure registry (group ``suite``) and drawn
once per arm from the runs' records (``FigureContext.tables``: ``arm``, ``runs``,
``plan``): box plots of RMS error across seeds, a controller x scenario heatmap of
normalised RMS, RMS-vs-chattering Pareto plots and learning curves."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.colors import TwoSlopeNorm
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator, NullFormatter

from ...figures import FIGURES, FigureContext, figure_group, register_figure
from ...io import atomic_path
from .report import NSMC, cell_rankings, cell_stats, rankings, run_scores

DPI = 110


def _colour(i: int, n: int) -> Any:
    """Colour i of n: the default cycle up to 10, else tab20 (dark shades first)."""
    if n <= 10:
        return f"C{i % 10}"
    colors = matplotlib.colormaps["tab20"].colors  # type: ignore[attr-defined]
    order = list(range(0, 20, 2)) + list(range(1, 20, 2))
    return colors[order[i % 20]]


_MARKERS = ("o", "s", "D", "^", "v", "P", "X", "*")


def _arm_runs(ctx: FigureContext) -> tuple[str, list[dict[str, Any]], Any]:
    arm = ctx.tables["arm"]
    return arm, [r for r in ctx.tables["runs"] if r["arm"] == arm], ctx.tables["plan"]


def _ran(plan: Any, runs: Sequence[dict[str, Any]]) -> list[str]:
    have = {r["controller"] for r in runs}
    return [c for c in plan.controllers if c in have]


@register_figure("suite_box.png", "Final-cycle RMS error of every Monte Carlo run, per "
                 "controller (boxes: quartiles, whiskers: 1.5 IQR) and scenario (model-error "
                 "panels: the model-based controllers); x: runs that diverged.",
                 groups=("suite",))
def fig_box(ctx: FigureContext) -> Figure | None:
    arm, runs, plan = _arm_runs(ctx)
    controllers = _ran(plan, runs)
    scenarios = [s for s in plan.scenarios if any(r["scenario"] == s for r in runs)]
    if not controllers or not scenarios:
        return None
    ncols = min(4, len(scenarios))
    nrows = math.ceil(len(scenarios) / ncols)
    fig = Figure(figsize=(4.2 * ncols + 1.8, 0.23 * len(controllers) * nrows + 1.6 * nrows),
                 layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, sharey=True, squeeze=False)).ravel()
    finite = [run_scores(r)["rms"] for r in runs]
    finite = [x for x in finite if math.isfinite(x) and x > 0]
    lo = min(finite) / 2 if finite else 1e-4
    hi = max(finite) * 2 if finite else 1.0
    for ax, sc in zip(axes, scenarios, strict=False):
        for i, c in enumerate(controllers):
            vals = [run_scores(r)["rms"] for r in runs
                    if r["scenario"] == sc and r["controller"] == c]
            ok = [v for v in vals if math.isfinite(v)]
            if ok:
                ax.boxplot([ok], positions=[i], orientation="horizontal", widths=0.6,
                           patch_artist=True, showfliers=True,
                           boxprops={"facecolor": _colour(i, len(controllers)), "alpha": 0.7},
                           medianprops={"color": "k"}, flierprops={"markersize": 3})
            if len(ok) < len(vals):
                ax.plot([hi] * (len(vals) - len(ok)), [i] * (len(vals) - len(ok)), "x",
                        color="C3", markersize=6, clip_on=False)
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlim(lo, hi * 1.3)
        ax.set_title(sc, fontsize=10)
        ax.grid(True, axis="x", which="major", alpha=0.3)
        ax.set_xlabel("RMS e (rad)", fontsize=8)
        ax.tick_params(labelsize=8)
    for ax in axes[len(scenarios):]:
        ax.set_visible(False)
    axes[0].set_yticks(range(len(controllers)), controllers)
    axes[0].invert_yaxis()
    fig.suptitle(f"{arm}: final-cycle RMS error across seeds")
    return fig


@register_figure("suite_heatmap.png", "Median final-cycle RMS error of each controller and "
                 "scenario divided by the best controller's in that scenario (1 = best); "
                 "n/a: not applicable.", groups=("suite",))
def fig_heatmap(ctx: FigureContext) -> Figure | None:
    arm, runs, plan = _arm_runs(ctx)
    ranks = rankings(plan, cell_stats(runs))
    scenarios = [s for s in plan.scenarios if (arm, s) in ranks]
    controllers = _ran(plan, runs)
    if not scenarios or not controllers:
        return None
    ratio = np.full((len(controllers), len(scenarios)), np.nan)
    label = [["n/a"] * len(scenarios) for _ in controllers]
    for j, sc in enumerate(scenarios):
        entries = ranks[(arm, sc)]
        best = entries[0][1]["median_rms"]
        for c, s, borrowed in entries:
            i = controllers.index(c)
            v = s["median_rms"] / best if best > 0 else math.nan
            if math.isinf(v):
                label[i][j] = "div."
                ratio[i, j] = 1e3
            elif not math.isnan(v):
                ratio[i, j] = v
                label[i][j] = f"{v:.2g}" + ("*" if borrowed else "")
    fig = Figure(figsize=(1.0 * len(scenarios) + 3.5, 0.38 * len(controllers) + 2.2),
                 layout="constrained")
    ax = fig.subplots()
    logr = np.log10(np.clip(ratio, 1.0, 1e3))
    cmap = matplotlib.colormaps["RdYlGn_r"].with_extremes(bad="0.85")
    im = ax.imshow(np.ma.masked_invalid(logr), cmap=cmap, aspect="auto",
                   norm=TwoSlopeNorm(vmin=0.0, vcenter=1.0, vmax=3.0))
    for i in range(len(controllers)):
        for j in range(len(scenarios)):
            ax.text(j, i, label[i][j], ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(scenarios)), scenarios, rotation=35, ha="right", fontsize=8)
    ax.set_yticks(range(len(controllers)), [f"{c} *" if c == NSMC else c
                                            for c in controllers], fontsize=8)
    cb = fig.colorbar(im, ax=ax, shrink=0.8)
    cb.set_label("log10(median RMS / best)")
    ax.set_title(f"{arm}: median final-cycle RMS / best per scenario (x* = the controller's "
                 f"nominal run)", fontsize=10)
    return fig


@register_figure("suite_pareto.png", "Median final-cycle RMS error against median "
                 "chattering (torque variation per second / limit) per controller: the "
                 "nominal scenario and every scenario; the line joins the cell's Pareto "
                 "front (the leaderboard's), the dashed line is its effort budget.",
                 groups=("suite",))
def fig_pareto(ctx: FigureContext) -> Figure | None:
    arm, runs, plan = _arm_runs(ctx)
    stats = cell_stats(runs)
    ranks = cell_rankings(plan, stats)
    controllers = _ran(plan, runs)
    if not controllers:
        return None
    fig = Figure(figsize=(13, 5.8), layout="constrained")
    ax_nom, ax_all = fig.subplots(1, 2)
    first = "nominal" if "nominal" in plan.scenarios else next(iter(plan.scenarios))
    points = []
    for i, c in enumerate(controllers):
        s = stats.get((arm, first, c))
        col = _colour(i, len(controllers))
        if s and math.isfinite(s["median_rms"]) and s["chattering"] > 0:
            x, y = s["chattering"], s["median_rms"]
            points.append((x, y, c))
            # markers and colours name the controllers (labels at the points overlap where
            # controllers score alike); NSMC's marker has a black edge
            ax_nom.plot(x, y, _MARKERS[i % len(_MARKERS)], color=col, markersize=8,
                        alpha=0.85, markeredgecolor="k" if c == NSMC else col)
        xs, ys = [], []
        for sc in plan.scenarios:
            s2 = stats.get((arm, sc, c))
            if s2 and math.isfinite(s2["median_rms"]) and s2["chattering"] > 0:
                xs.append(s2["chattering"])
                ys.append(s2["median_rms"])
        ax_all.plot(xs, ys, _MARKERS[i % len(_MARKERS)], color=col, markersize=5, alpha=0.8,
                    label=c, markeredgecolor="k" if c == NSMC else col)
    if not points:
        return None
    cr = ranks.get((arm, first))
    # the leaderboard's front and budget, so that the figure and the ranks agree
    names = cr.front if cr is not None else {p[2] for p in _pareto(points)}
    front = sorted(p for p in points if p[2] in names)
    if front:
        ax_nom.plot([p[0] for p in front], [p[1] for p in front], "-", color="0.5",
                    zorder=0)
        ax_nom.text(0.98, 0.98, "line: Pareto front\n" + "\n".join(p[2] for p in front),
                    transform=ax_nom.transAxes, fontsize=7, color="0.3", ha="right",
                    va="top")
    if cr is not None and math.isfinite(cr.budget):
        ax_nom.axvline(cr.budget, color="C3", linestyle="--", linewidth=1, zorder=0)
        ax_nom.text(cr.budget, 0.02, f" effort budget {cr.budget:.2g} 1/s",
                    transform=ax_nom.get_xaxis_transform(), fontsize=7, color="C3",
                    rotation=90, ha="right", va="bottom")
    for ax, title in ((ax_nom, f"{first} scenario"), (ax_all, "every scenario (cell medians)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        _major_labels_only(ax)
        ax.set_xlabel("chattering: total variation of u / tau_max (1/s)")
        ax.set_ylabel("median RMS e (rad)")
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="major", alpha=0.3)
    ax_all.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.suptitle(f"{arm}: accuracy against chattering")
    return fig


def _major_labels_only(ax: Any) -> None:
    """No labels on a log axis' minor ticks (they overlap on short decades)."""
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())


def _pareto(points: list[tuple[float, float, str]]) -> list[tuple[float, float, str]]:
    """The points no other point beats in both coordinates (lower is better), by x."""
    front = []
    best_y = math.inf
    for p in sorted(points):
        if p[1] < best_y:
            front.append(p)
            best_y = p[1]
    return front


@register_figure("suite_learning.png", "Learning curves: RMS error per reference cycle "
                 "(sqrt of the mean over joints of the squared per-joint cycle RMS), median "
                 "over the seeds, nominal scenario.", groups=("suite",))
def fig_learning(ctx: FigureContext) -> Figure | None:
    arm, runs, plan = _arm_runs(ctx)
    first = "nominal" if "nominal" in plan.scenarios else next(iter(plan.scenarios))
    controllers = _ran(plan, runs)
    fig = Figure(figsize=(10, 5.5), layout="constrained")
    ax = fig.subplots()
    drawn = 0
    for i, c in enumerate(controllers):
        curves = [np.asarray(r["cycle_rms"], float) for r in runs
                  if r["scenario"] == first and r["controller"] == c and r["success"]
                  and len(r["cycle_rms"])]
        if not curves:
            continue
        n = min(len(cv) for cv in curves)
        per_run = np.stack([np.sqrt(np.mean(cv[:n] ** 2, axis=1)) for cv in curves])
        med = np.median(per_run, axis=0)
        ax.plot(np.arange(1, n + 1), med, "o-", color=_colour(i, len(controllers)),
                linewidth=2.2 if c == NSMC else 1.2, markersize=3, label=c)
        drawn += 1
    if not drawn:
        return None
    ax.set_yscale("log")
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("reference cycle")
    ax.set_ylabel("cycle RMS e (rad)")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    ax.set_title(f"{arm}: learning curves ({first} scenario, median over seeds)")
    return fig


def draw_suite_figures(plan: Any, runs: Sequence[dict[str, Any]], out: Path
                       ) -> list[tuple[str, str]]:
    """Every figure of the ``suite`` group for each arm, as ``figures/<arm>_<name>``;
    returns (relative path, caption) of those drawn."""
    drawn = []
    for arm in plan.arms:
        ctx = FigureContext(runs={}, final=(0.0, 0.0), initial=(0.0, 0.0),
                            tables={"arm": arm, "runs": runs, "plan": plan})
        for name in figure_group("suite"):
            spec = FIGURES[name]
            fig = spec.make(ctx)
            if fig is None:
                continue
            rel = f"figures/{arm}_{name}"
            # not plots.save_figure: its tick tidying would replace categorical ticks
            with atomic_path(out / rel) as tmp:
                fig.savefig(tmp, dpi=DPI, format="png")
            drawn.append((rel, f"{arm}: {spec.caption}"))
    return drawn
