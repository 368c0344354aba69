"""Figures from simulation results, named after the paper's (Figs. 7-18) plus comparisons.

Every function takes results (and, where needed, the true equivalent control computed
by :func:`nsmc.metrics.true_equivalent_control`) and returns a matplotlib Figure; it
never simulates and never calls ``plt.show()``. :func:`save_figure` writes a PNG
atomically (temp file in the target folder, then rename).

Figures are built with :class:`matplotlib.figure.Figure` directly, not through pyplot:
no GUI backend is touched, nothing is registered globally, so it is safe in scripts,
servers and threads.

Conventions, as in the paper: base joint solid, elbow joint dashed; axes carry units.
Long runs are drawn through a min/max envelope per pixel column so that chattering is
shown at its true amplitude without plotting every sample; time-series figures have a
second panel zoomed on one reference cycle (the final one, or the first for the
initial adaptation) so that the initial transient does not hide the steady state.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator, ScalarFormatter

from .figures import FigureContext, register_figure
from .io import atomic_path
from .metrics import chattering_index, cycle_rms_error
from .sim.result import SimulationResult

STYLE = ({"linestyle": "-", "color": "C0"}, {"linestyle": "--", "color": "C3"})
DPI = 110




def _figure(nrows: int = 1, ncols: int = 1, figsize: tuple[float, float] = (8, 5),
            **kw: Any) -> tuple[Figure, Any]:
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(nrows, ncols, **kw)


def _tidy(ax: Any, n_ticks: int = 7) -> None:
    """Readable ticks: at most ``n_ticks``, no offset, powers of ten factored out of
    small or large numbers. An axis with ticks of its own (labels set by the figure)
    is left as it is."""
    for name, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
        if axis.get_scale() != "linear" or not isinstance(axis.get_major_formatter(),
                                                          ScalarFormatter):
            continue
        axis.set_major_locator(MaxNLocator(n_ticks, steps=[1, 2, 2.5, 5, 10]))
        ax.ticklabel_format(axis=name, style="sci", scilimits=(-2, 4), useOffset=False,
                            useMathText=False)


def _tidy_all(fig: Figure) -> Figure:
    for ax in fig.axes:
        _tidy(ax)
    return fig


def _joint_label(names: Sequence[str] | None, i: int) -> str:
    """Joint i's name (as the plant names it, recorded in the result)."""
    return str(names[i]) if names is not None and i < len(names) else f"joint {i + 1}"


def _palette(n: int, total: int) -> Any:
    """Colour of curve n of ``total``: matplotlib's default cycle up to 10 curves, else
    the 20 colours of tab20 (dark shades first), so no two controllers share one."""
    if total <= 10:
        return f"C{n % 10}"
    colors = matplotlib.colormaps["tab20"].colors  # type: ignore[attr-defined]  # a ListedColormap
    order = list(range(0, 20, 2)) + list(range(1, 20, 2))
    return colors[order[n % 20]]


def _style(i: int) -> dict[str, Any]:
    return dict(STYLE[i]) if i < len(STYLE) else {"linestyle": ":", "color": f"C{i + 4}"}


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = 4000
             ) -> tuple[np.ndarray, np.ndarray]:
    """Thin a long signal to at most ``max_points`` points keeping each bucket's min and max.

    Parameters
    ----------
    t : ndarray (N,)
        Time, s.
    y : ndarray (N,)
        Signal (any unit).
    max_points : int
        Points kept (pairs of min and max per bucket).
    """
    n = t.size
    if n <= max_points:
        return t, y
    b = max(1, max_points // 2)
    starts = np.linspace(0, n, b + 1).astype(int)[:-1]
    lo = np.minimum.reduceat(y, starts)
    hi = np.maximum.reduceat(y, starts)
    mid = np.append(starts[1:], n) - 1
    return np.column_stack([t[starts], t[mid]]).ravel(), np.column_stack([lo, hi]).ravel()


def save_figure(fig: Figure, path: str | os.PathLike) -> Path:
    """Write ``fig`` as a PNG at ``path`` atomically; returns the path."""
    _tidy_all(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI, format="png")
    return Path(path)


def _mask(t: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    if window is None:
        return np.ones(t.size, bool)
    return (t >= window[0] - 1e-12) & (t < window[1] - 1e-12)


def _series(ax: Any, t: np.ndarray, Y: np.ndarray, labels: Sequence[str],
            window: tuple[float, float] | None = None, **kw: Any) -> None:
    k = _mask(t, window)
    for i in range(Y.shape[1]):
        tt, yy = envelope(t[k], Y[k, i])
        ax.plot(tt, yy, label=labels[i], linewidth=kw.get("linewidth", 1.0),
                **{**_style(i), **{a: b for a, b in kw.items() if a != "linewidth"}})


def _two_panel(title: str, ylabel: str) -> tuple[Figure, Any, Any]:
    fig, (a, b) = _figure(2, 1, figsize=(8, 6.4))
    fig.suptitle(title)
    for ax in (a, b):
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    return fig, a, b


def _window_text(w: tuple[float, float]) -> str:
    return f"{w[0]:g}-{w[1]:g} s"


def _time_figure(r: SimulationResult, Y: np.ndarray, title: str, ylabel: str,
                 labels: Sequence[str], zoom: tuple[float, float],
                 zoom_name: str) -> Figure:
    fig, a, b = _two_panel(title, ylabel)
    _series(a, r.t, Y, labels)
    a.set_title("whole run", fontsize=10)
    a.legend(loc="best", fontsize=8)
    _series(b, r.t, Y, labels, zoom)
    b.set_title(f"{zoom_name} ({_window_text(zoom)})", fontsize=10)
    b.set_xlim(*zoom)
    return fig


# --- the paper's figures -----------------------------------------------------------------
def fig_reference(reference: Any, duration: float, Ts: float = 0.002,
                  joint_names: Sequence[str] | None = None) -> Figure:
    """Fig. 7: the reference joint positions over (up to) two periods."""
    period = float(getattr(reference, "period", duration))
    t_end = min(duration, 2 * period) if np.isfinite(period) else duration
    t = np.arange(0.0, t_end + Ts / 2, Ts)
    qd, dqd, _ = reference.evaluate(t)
    fig, (a, b) = _figure(2, 1, figsize=(8, 5.6), sharex=True)
    fig.suptitle(f"Fig. 7: reference joint positions (period {period:g} s)")
    for i in range(qd.shape[1]):
        a.plot(t, qd[:, i], label=_joint_label(joint_names, i), **_style(i))
        b.plot(t, dqd[:, i], label=_joint_label(joint_names, i), **_style(i))
    a.set_ylabel("q_d (rad)")
    b.set_ylabel("q_d' (rad/s)")
    b.set_xlabel("time (s)")
    for ax in (a, b):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    return fig


def fig_errors(r: SimulationResult, label: str, final: tuple[float, float]) -> Figure:
    """Fig. 8: angular errors e = q_d - q."""
    labels = [f"e{i + 1} ({_joint_label(r.joint_names, i)})" for i in range(r.n_joints)]
    return _time_figure(r, r.e, f"Fig. 8: angular errors, {label}", "e (rad)", labels,
                        final, "final cycle")


def fig_phase(r: SimulationResult, joint: int, label: str, final: tuple[float, float],
              G: np.ndarray | None = None) -> Figure:
    """Figs. 9-10: phase plane (e vs e') of one joint, whole run and final cycle."""
    fig, (a, b) = _figure(1, 2, figsize=(10, 4.6))
    num = 9 + joint
    fig.suptitle(f"Fig. {num}: phase plane, {_joint_label(r.joint_names, joint)} joint, "
                 f"{label}")
    e, de = r.e[:, joint], r.de[:, joint]
    k = _mask(r.t, final)
    st = _style(joint)
    # a path, not a time series: thin by striding, but keep the fast initial transient
    n_full = 5000
    stride = max(1, (e.size - n_full) // 20000)
    idx = np.concatenate([np.arange(min(e.size, n_full)),
                          np.arange(n_full, e.size, stride), [e.size - 1]])
    a.plot(e[idx], de[idx], linewidth=0.6, color=st["color"], linestyle=st["linestyle"])
    a.plot(e[:1], de[:1], "o", color="k", label="start")
    a.set_title("whole run", fontsize=10)
    b.plot(e[k], de[k], linewidth=0.9, color=st["color"], linestyle=st["linestyle"])
    b.set_title(f"final cycle ({_window_text(final)})", fontsize=10)
    for ax in (a, b):
        ax.set_xlabel(f"e{joint + 1} (rad)")
        ax.set_ylabel(f"e{joint + 1}' (rad/s)")
        ax.grid(True, alpha=0.3)
        ax.axhline(0, color="0.6", linewidth=0.5)
        ax.axvline(0, color="0.6", linewidth=0.5)
    if G is not None:
        # the sliding line S = lambda e + c e' = 0 with the final gains
        lam, c = G[joint, joint], G[joint, r.n_joints + joint]
        for ax in (a, b):
            xl = np.array(ax.get_xlim())
            yl = ax.get_ylim()
            ax.plot(xl, -lam / c * xl, color="0.3", linewidth=0.8, linestyle=":",
                    label=f"S = 0 (final slope {lam / c:.3g} 1/s)")
            ax.set_xlim(*xl)
            ax.set_ylim(*yl)
    a.legend(loc="best", fontsize=8)
    return fig


def fig_gains(r: SimulationResult, which: str, entries: Sequence[tuple[int, int]],
              num: int, title: str, ylabel: str, label: str,
              initial: tuple[float, float]) -> Figure:
    """Figs. 11-14: entries of the adapted G or K over the run and the first cycle.

    One row per entry (their scales differ by orders of magnitude), the whole run on
    the left and the initial stage (first cycle) on the right; entry i is drawn in
    joint i's style (base solid, elbow dashed).
    """
    X = r.diagnostics[which]
    fig, axes = _figure(len(entries), 2, figsize=(10, 2.6 * len(entries) + 0.8),
                        squeeze=False)
    fig.suptitle(f"Fig. {num}: {title}, {label}")
    k0 = _mask(r.t, initial)
    for row, (i, j) in enumerate(entries):
        name = f"{which}{i + 1}{j + 1}"
        y = X[:, i, j]
        st = _style(row)
        a, b = axes[row]
        tt, yy = envelope(r.t, y)
        a.plot(tt, yy, linewidth=1.0, label=name, **st)
        b.plot(r.t[k0], y[k0], linewidth=1.0, label=name, **st)
        b.set_xlim(*initial)
        for ax, wname in ((a, "whole run"), (b, f"initial stage ({_window_text(initial)})")):
            ax.set_title(f"{name}, {wname}", fontsize=10)
            ax.set_xlabel("time (s)")
            ax.set_ylabel(f"{name} ({ylabel})")
            ax.grid(True, alpha=0.3)
            lo, hi = float(np.min(y)), float(np.max(y))
            if hi - lo < 1e-9 * max(1.0, abs(hi)):  # constant: a visible band around it
                pad = 0.05 * max(abs(hi), 1e-3)
                ax.set_ylim(lo - pad, hi + pad)
    return fig


def _shade_boundary_layer(ax: Any, t: np.ndarray, S: np.ndarray, Sb: float) -> None:
    inside = np.abs(S) < Sb
    ax.fill_between(t, 0, 1, where=inside, transform=ax.get_xaxis_transform(),
                    color="0.85", linewidth=0, label=f"|S1| < S_b = {Sb:g}")


def _initial_span(r: SimulationResult, initial: tuple[float, float], Sb: float
                  ) -> tuple[float, float]:
    """From the start to a little after S1 first settles in the boundary layer."""
    k = _mask(r.t, initial)
    t, S = r.t[k], r.diagnostics["S"][k, 0]
    out = np.flatnonzero(np.abs(S) >= Sb)
    if out.size == 0:
        return initial
    t_last = t[out[-1]]
    return (initial[0], float(min(initial[1], max(0.3, 2.5 * (t_last - initial[0])))
                              + initial[0]))


def fig_slope_S_e(r: SimulationResult, label: str, initial: tuple[float, float],
                  Sb: float) -> Figure:
    """Fig. 15: slope1 = G11/G13, S1 and e1 at the start, each scaled to [-1, 1]."""
    span = _initial_span(r, initial, Sb)
    k = _mask(r.t, span)
    t = r.t[k]
    G = r.diagnostics["G"][k]
    slope = G[:, 0, 0] / G[:, 0, 2]
    S1 = r.diagnostics["S"][k, 0]
    e1 = r.e[k, 0]
    fig, ax = _figure(figsize=(8, 4.8))
    fig.suptitle(f"Fig. 15: slope1 = G11/G13, S1 and e1 at the start, {label}")
    _shade_boundary_layer(ax, t, S1, Sb)
    ds = slope - slope[0]
    s_sl = float(np.max(np.abs(ds))) or 1.0
    s_S = float(np.max(np.abs(S1))) or 1.0
    s_e = float(np.max(np.abs(e1))) or 1.0
    ax.plot(t, ds / s_sl, color="C2", linewidth=1.4,
            label=f"(slope1 - {slope[0]:.3g}) / {s_sl:.3g}   [slope1 in 1/s]")
    ax.plot(t, S1 / s_S, color="C0", linewidth=1.0, label=f"S1 / {s_S:.3g}   [S1 in rad/s]")
    ax.plot(t, e1 / s_e, color="C3", linestyle="--", linewidth=1.0,
            label=f"e1 / {s_e:.3g} rad")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("scaled (dimensionless)")
    ax.set_title("each curve shifted/scaled to [-1, 1] for clarity (as in the paper)",
                 fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    return fig


def fig_K11_S1(r: SimulationResult, label: str, initial: tuple[float, float],
               Sb: float) -> Figure:
    """Fig. 16: K11 (left axis) and S1 (right axis) at the start."""
    span = _initial_span(r, initial, Sb)
    k = _mask(r.t, span)
    t = r.t[k]
    K11 = r.diagnostics["K"][k, 0, 0]
    S1 = r.diagnostics["S"][k, 0]
    fig, ax = _figure(figsize=(8, 4.8))
    fig.suptitle(f"Fig. 16: K11 and S1 at the start, {label}")
    _shade_boundary_layer(ax, t, S1, Sb)
    ax.plot(t, K11, color="C2", linewidth=1.4, label="K11 (N m)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("K11 (N m)")
    ax.grid(True, alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(t, S1, color="C0", linewidth=1.0, label="S1 (rad/s)")
    for s in (-Sb, Sb):
        ax2.axhline(s, color="C0", linewidth=0.6, linestyle=":")
    ax2.set_ylabel("S1 (rad/s)")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="best", fontsize=8)
    return fig


def fig_control(r: SimulationResult, label: str, final: tuple[float, float]) -> Figure:
    """Fig. 17: the controller outputs (applied torques)."""
    labels = [f"u{i + 1} ({_joint_label(r.joint_names, i)})" for i in range(r.n_joints)]
    return _time_figure(r, r.u, f"Fig. 17: control torques, {label}", "u (N m)", labels,
                        final, "final cycle")


def fig_equivalent_control(r: SimulationResult, label: str, final: tuple[float, float],
                           true_ueq: np.ndarray | None = None) -> Figure:
    """Fig. 18: NN1's U_eq_hat, with the true U_eq (dashed, light) for comparison."""
    U = r.diagnostics["U_eq"]
    labels = [f"U_eq_hat{i + 1} ({_joint_label(r.joint_names, i)})"
              for i in range(r.n_joints)]
    fig, a, b = _two_panel(f"Fig. 18: estimated equivalent control, {label}", "U_eq (N m)")
    if true_ueq is not None:
        for ax, w in ((a, None), (b, final)):
            k = _mask(r.t, w)
            for i in range(r.n_joints):
                tt, yy = envelope(r.t[k], true_ueq[k, i])
                ax.plot(tt, yy, color=_style(i)["color"], alpha=0.35, linestyle=(0, (3, 2)),
                        linewidth=1.6, label=f"true U_eq{i + 1}" if w is None else None)
    _series(a, r.t, U, labels)
    _series(b, r.t, U, labels, final)
    a.set_title("whole run", fontsize=10)
    b.set_title(f"final cycle ({_window_text(final)})", fontsize=10)
    b.set_xlim(*final)
    a.legend(loc="best", fontsize=8, ncol=2)
    return fig


# --- comparisons -------------------------------------------------------------------------
def chattering_names(results: dict[str, SimulationResult], window: tuple[float, float],
                     joint: int, factor: float = 20.0) -> list[str]:
    """Controllers whose torque on ``joint`` varies ``factor`` times faster (total
    variation per second over ``window``) than the median controller's."""
    tv = {n: float(chattering_index(r, window)[joint]) for n, r in results.items()}
    med = float(np.median(list(tv.values()))) if tv else 0.0
    return [n for n, v in tv.items() if med > 0 and v > factor * med]


def _compare(results: dict[str, SimulationResult], signal: str, ylabel: str, title: str,
             windows: Sequence[tuple[str, tuple[float, float]]],
             linthresh: float | None = None) -> Figure:
    """Panels joint x window; switching (chattering) torques drawn as light bands and
    left out of the axis scaling so that the smooth controllers stay readable."""
    first = next(iter(results.values()))
    m, names = first.n_joints, first.joint_names
    fig, axes = _figure(m, len(windows), figsize=(6.4 * len(windows), 3.6 * m),
                        squeeze=False)
    fig.suptitle(title)
    for c, (wname, w) in enumerate(windows):
        for j in range(m):
            ax = axes[j, c]
            banded = chattering_names(results, w, j) if signal == "u" else []
            lim = 0.0
            for n, (name, r) in enumerate(results.items()):
                Y = r.e if signal == "e" else r.u
                k = _mask(r.t, w)
                if not k.any():
                    continue
                tt, yy = envelope(r.t[k], Y[k, j], 3000)
                color = _palette(n, len(results))
                if name in banded:
                    # min/max band of the switching torque, drawn behind the others
                    ax.fill_between(tt[0::2], yy[0::2], yy[1::2], color=color, alpha=0.12,
                                    linewidth=0, label=f"{name} (switching: min/max band)",
                                    zorder=1)
                    continue
                lim = max(lim, float(np.max(np.abs(Y[k, j]))))
                ax.plot(tt, yy, color=color, linewidth=1.0, linestyle=_style(j)["linestyle"],
                        label=name, zorder=2)
            ax.set_title(f"{_joint_label(names, j)} joint, {wname} ({_window_text(w)})",
                         fontsize=10)
            ax.set_xlabel("time (s)")
            ax.set_ylabel(ylabel.format(j=j + 1))
            ax.set_xlim(*w)
            if linthresh is not None:
                ax.set_yscale("symlog", linthresh=linthresh)
            elif banded and lim > 0:
                ax.set_ylim(-1.15 * lim, 1.15 * lim)
            ax.grid(True, alpha=0.3)
    handles, labels = [], []
    for ax in axes.ravel():  # one legend with every controller (bands may differ by panel)
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 6),
               fontsize=8)
    return fig


def fig_compare_errors(results: dict[str, SimulationResult], initial: tuple[float, float],
                       final: tuple[float, float], linthresh: float = 1e-4,
                       ncols: int = 5) -> Figure:
    """Position errors, one small panel per controller (all on one symmetric log scale,
    linear within +-``linthresh`` rad): the first reference cycle, then after a break the
    final one, every joint in its own line style; the title gives the final cycle's RMS
    error per joint. Fifteen controllers drawn over each other are unreadable; side by
    side on shared axes they compare at a glance."""
    names = list(results)
    first = results[names[0]]
    m, joint_names = first.n_joints, first.joint_names
    ncols = max(1, min(ncols, len(names)))
    nrows = -(-len(names) // ncols)
    fig, axes = _figure(nrows, ncols, figsize=(3.2 * ncols, 2.5 * nrows + 0.9),
                        squeeze=False, sharex=True, sharey=True)
    fig.suptitle("Position errors per controller: first cycle | final cycle (symmetric "
                 f"log scale, linear within +-{linthresh:g} rad)")
    span0, span1 = initial[1] - initial[0], final[1] - final[0]
    gap = 0.08 * (span0 + span1)
    shift = initial[0] + span0 + gap - final[0]  # the final window drawn after the first
    styles = _joint_styles(m)
    for n, name in enumerate(names):
        ax = axes[n // ncols, n % ncols]
        r = results[name]
        for j in range(m):
            for w, dt in ((initial, 0.0), (final, shift)):
                k = _mask(r.t, w)
                if k.any():
                    tt, yy = envelope(r.t[k], r.e[k, j], 1500)
                    ax.plot(tt + dt, yy, linewidth=0.9, label=_joint_label(joint_names, j)
                            if w is initial else None, **styles[j])
        ax.axvspan(initial[1], initial[1] + gap, color="0.85", linewidth=0)
        k = _mask(r.t, final)
        rms = np.sqrt(np.mean(r.e[k] ** 2, axis=0)) if k.any() else np.full(m, np.nan)
        ax.set_title(f"{name}\nfinal RMS " + " / ".join(f"{v:.2g}" for v in rms) + " rad",
                     fontsize=8.5)
        ax.set_yscale("symlog", linthresh=linthresh)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=7.5)
    for n in range(len(names), nrows * ncols):
        axes[n // ncols, n % ncols].set_visible(False)
    ticks = [initial[0], initial[0] + span0 / 2, initial[1],
             final[0] + shift, final[0] + span1 / 2 + shift, final[1] + shift]
    labels = [f"{v:g}" for v in (initial[0], initial[0] + span0 / 2, initial[1],
                                 final[0], final[0] + span1 / 2, final[1])]
    for ax in axes[-1]:
        ax.set_xticks(ticks, labels)
        ax.set_xlabel("time (s)", fontsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("e (rad)", fontsize=8)
    h, lab = axes[0, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncol=max(1, len(lab)), fontsize=8)
    return fig


def fig_compare_control(results: dict[str, SimulationResult], initial: tuple[float, float],
                        final: tuple[float, float]) -> Figure:
    """Applied torques of every controller over the first and the final reference cycle."""
    windows = [("first cycle", initial), ("final cycle", final)]
    return _compare(results, "u", "u{j} (N m)", "Control torques, all controllers "
                    "(switching torques as light min/max bands, outside the axis scaling)",
                    windows)


def fig_learning_curves(curves: dict[str, np.ndarray], period: float,
                        joint_names: Sequence[str] | None = None) -> Figure:
    """Per-cycle RMS position error of every controller (log scale)."""
    m = next(iter(curves.values())).shape[1]
    fig, axes = _figure(1, m, figsize=(6 * m, 4.2), squeeze=False)
    fig.suptitle("RMS position error per reference cycle, all controllers")
    for j in range(m):
        ax = axes[0, j]
        for n, (name, c) in enumerate(curves.items()):
            t = (np.arange(c.shape[0]) + 1) * period
            ax.semilogy(t, c[:, j], marker="." if c.shape[0] < 30 else None,
                        color=_palette(n, len(curves)), linestyle=_style(j)["linestyle"],
                        label=name)
        ax.set_title(f"{_joint_label(joint_names, j)} joint", fontsize=10)
        ax.set_xlabel("end of cycle (s)")
        ax.set_ylabel(f"RMS e{j + 1} over the cycle (rad)")
        ax.grid(True, which="both", alpha=0.3)
    h, lab = axes[0, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncol=min(len(lab), 8), fontsize=8)
    return fig


# --------------------------------------------------------------------------------------
# Any-manipulator figures (``nsmc run``): one curve per joint
# --------------------------------------------------------------------------------------
def _joint_styles(m: int) -> list[dict[str, Any]]:
    """The paper's base solid / elbow dashed for two joints; one colour each otherwise."""
    if m <= 2:
        return [_style(i) for i in range(m)]
    return [{"linestyle": "-", "color": f"C{i % 10}"} for i in range(m)]


def fig_joint_signals(r: SimulationResult, Y: np.ndarray, title: str, ylabel: str,
                      final: tuple[float, float]) -> Figure:
    """Every joint's signal ``Y`` (N, m): whole run and the final window."""
    m = Y.shape[1]
    styles = _joint_styles(m)
    names = [_joint_label(r.joint_names, i) for i in range(m)]
    fig, (a, b) = _figure(2, 1, figsize=(8, 6.4))
    fig.suptitle(title)
    for ax, window, sub in ((a, None, "whole run"), (b, final, _window_text(final))):
        k = _mask(r.t, window)
        for i in range(m):
            tt, yy = envelope(r.t[k], Y[k, i])
            ax.plot(tt, yy, linewidth=1.0, label=names[i], **styles[i])
        ax.set_title(sub, fontsize=10)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    a.legend(fontsize=8, ncol=min(m, 4))
    return fig


# --------------------------------------------------------------------------------------
# Registered figures (nsmc.figures): one run's signals, and comparisons of runs
# --------------------------------------------------------------------------------------
def _title(ctx: FigureContext) -> str:
    return f"{ctx.title}: {ctx.primary}" if ctx.title else str(ctx.primary)


@register_figure("errors.png", "Position errors e = q_d - q of every joint: whole run and "
                 "the final window.", groups=("run",))
def _run_errors(ctx: FigureContext) -> Figure | None:
    r = ctx.main
    if r is None or not r.t.size:
        return None
    return fig_joint_signals(r, r.e, f"{_title(ctx)}: position errors", "e = q_d - q (rad)",
                             ctx.final)


@register_figure("control.png", "Applied torques of every joint: whole run and the final "
                 "window.", groups=("run",))
def _run_control(ctx: FigureContext) -> Figure | None:
    r = ctx.main
    if r is None or not r.t.size:
        return None
    return fig_joint_signals(r, r.u, f"{_title(ctx)}: applied torques", "u (N m)", ctx.final)


@register_figure("equivalent_control.png", "The controller's equivalent-control term U_eq "
                 "(its model's, or NN1's estimate) per joint.", groups=("run",))
def _run_ueq(ctx: FigureContext) -> Figure | None:
    r = ctx.main
    if r is None or not r.t.size or not r.capabilities.get("equivalent_control"):
        return None
    return fig_joint_signals(r, r.diagnostics["U_eq"],
                             f"{_title(ctx)}: equivalent control (controller's)",
                             "U_eq (N m)", ctx.final)


def _adapts_gains(r: SimulationResult | None) -> bool:
    return (r is not None and bool(r.t.size) and bool(r.capabilities.get("sliding_variable"))
            and bool(r.capabilities.get("learns")))


@register_figure("gains_K.png", "Adapted diagonal gains K_jj (NN2's weights).",
                 groups=("run",))
def _run_gains_K(ctx: FigureContext) -> Figure | None:
    r = ctx.main
    if not _adapts_gains(r):
        return None
    assert r is not None
    idx = np.arange(r.n_joints)
    return fig_joint_signals(r, r.diagnostics["K"][:, idx, idx],
                             f"{_title(ctx)}: diagonal gains K_jj", "K_jj (N m)", ctx.final)


@register_figure("gains_slope.png", "Adapted sliding-surface slopes G_jj / G_j,m+j.",
                 groups=("run",))
def _run_gains_slope(ctx: FigureContext) -> Figure | None:
    r = ctx.main
    if not _adapts_gains(r):
        return None
    assert r is not None
    m = r.n_joints
    idx = np.arange(m)
    G = r.diagnostics["G"]
    return fig_joint_signals(r, G[:, idx, idx] / G[:, idx, m + idx],
                             f"{_title(ctx)}: surface slopes G_jj / G_j,m+j",
                             "slope (1/s)", ctx.final)


@register_figure("compare_errors.png", "Position errors over the first and the final "
                 "reference cycle, one panel per controller on shared axes.",
                 groups=("compare",))
def _compare_errors(ctx: FigureContext) -> Figure | None:
    runs = {n: r for n, r in ctx.runs.items() if r.t.size}
    return fig_compare_errors(runs, ctx.initial, ctx.final) if runs else None


@register_figure("compare_control.png", "Applied torques of all controllers over the first "
                 "and the final reference cycle.", groups=("compare",))
def _compare_control(ctx: FigureContext) -> Figure | None:
    runs = {n: r for n, r in ctx.runs.items() if r.t.size}
    return fig_compare_control(runs, ctx.initial, ctx.final) if runs else None


@register_figure("compare_cycles.png", "RMS position error per reference cycle, all "
                 "controllers.", groups=("compare",))
def _compare_cycles(ctx: FigureContext) -> Figure | None:
    if not np.isfinite(ctx.period):
        return None
    curves = {n: cycle_rms_error(r, ctx.period) for n, r in ctx.runs.items() if r.t.size}
    curves = {n: c for n, c in curves.items() if c.shape[0]}
    if not curves:
        return None
    names = next(iter(ctx.runs.values())).joint_names
    return fig_learning_curves(curves, ctx.period, names)
