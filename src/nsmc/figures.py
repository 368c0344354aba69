"""The figure registry: a figure is a name, a caption and a function of the runs.

A module adds a figure with :func:`register_figure`; an experiment names the figures it
wants (or a whole group) and the pipeline (:mod:`nsmc.experiments.pipeline`) draws
each one that applies, writes it as a PNG and embeds it in the report with its caption.
Figure functions return a :class:`matplotlib.figure.Figure`, or None when the runs
lack what the figure shows (no NSMC run, no adapted gains); they never simulate.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from .sim.result import SimulationResult


@dataclass(frozen=True)
class FigureContext:
    """What a figure function may use.

    Attributes
    ----------
    runs : dict of str to SimulationResult
        The nominal runs by label, in the experiment's order.
    variants : dict of str to dict of str to SimulationResult
        Further runs of a label under a named variant (e.g. ``"payload"``).
    primary : str or None
        The run that single-run figures show.
    final, initial : (float, float)
        The final and first evaluation windows, s.
    reference : Reference
        The reference the runs track.
    plant : Plant or None
        The simulated plant (for figures that compare with its true dynamics).
    period : float
        Reference period, s (inf if it does not repeat).
    title : str
        A title prefix for the figures.
    tables : dict
        Tabular results for figures drawn from many runs' numbers rather than their
        trajectories (e.g. the suite's per-run records).
    """

    runs: Mapping[str, SimulationResult]
    final: tuple[float, float]
    initial: tuple[float, float]
    reference: Any = None
    plant: Any = None
    primary: str | None = None
    period: float = float("inf")
    title: str = ""
    variants: Mapping[str, Mapping[str, SimulationResult]] = field(default_factory=dict)
    tables: Mapping[str, Any] = field(default_factory=dict)

    @property
    def main(self) -> SimulationResult | None:
        """The primary run, if any."""
        return self.runs.get(self.primary) if self.primary is not None else None


@dataclass(frozen=True)
class FigureSpec:
    """A registered figure: file name, caption, groups it belongs to, and its maker."""

    name: str
    caption: str
    make: Callable[[FigureContext], Any]
    groups: tuple[str, ...] = ()


FIGURES: dict[str, FigureSpec] = {}


def register_figure(name: str, caption: str, groups: Sequence[str] = ()
                    ) -> Callable[[Callable[[FigureContext], Any]], Callable[[FigureContext], Any]]:
    """Decorator registering ``make(ctx) -> Figure | None`` as figure ``name`` (the PNG
    file name) with ``caption``, in ``groups``."""
    if not name.endswith(".png"):
        raise ValueError(f"figure name {name!r} must be a .png file name")

    def decorate(fn: Callable[[FigureContext], Any]) -> Callable[[FigureContext], Any]:
        FIGURES[name] = FigureSpec(name, caption, fn, tuple(groups))
        return fn

    return decorate


def figure_group(group: str) -> list[str]:
    """Names of the figures in ``group``, in registration order."""
    return [n for n, f in FIGURES.items() if group in f.groups]
