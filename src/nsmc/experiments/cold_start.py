"""One line on stderr before a run compiles its kernels (a cold numba cache), and the
missing closed loops compiled in parallel.

A first run spends seconds compiling the closed loop and the controller's step before
its first sample; without a word it looks hung. :func:`say_if_compiling` reads numba's
cache index of the kernels the runs will use (no compilation, a file read each) and
says so once if any is missing; with a warm cache it prints nothing. With
``NSMC_COMPILE_WORKERS`` set it then compiles the missing loops in worker processes
(:func:`nsmc.sim.precompile.precompile`).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from typing import Any, TextIO

from ..compiled import is_cached
from ..sim.precompile import loops_needed, precompile

MESSAGE = "nsmc: compiling kernels (first run only)"


def kernels_needed(plant: Any, controller: Any) -> list[tuple[Any, str]]:
    """(kernel, marker) pairs a run of ``controller`` on ``plant`` compiles
    (:func:`nsmc.sim.precompile.loops_needed`)."""
    return loops_needed(plant, controller)


def say_if_compiling(runs: Iterable[tuple[Any, Any]], stream: TextIO | None = None,
                     parallel: bool = True) -> bool:
    """Print :data:`MESSAGE` on ``stream`` (stderr) if a kernel some (plant,
    controller) run needs is not in numba's on-disk cache, then (``parallel``) compile
    the missing loops in worker processes if ``NSMC_COMPILE_WORKERS`` asks for them;
    True if it printed."""
    seen: set[tuple[int, str]] = set()
    todo = []
    for plant, controller in runs:
        for fn, marker in kernels_needed(plant, controller):
            if (id(fn), marker) in seen:
                continue
            seen.add((id(fn), marker))
            if is_cached(fn, marker) is False:  # None: not known, say nothing
                todo.append((plant, controller))
    if not todo:
        return False
    print(MESSAGE, file=stream if stream is not None else sys.stderr, flush=True)
    if parallel:
        precompile(todo)
    return True
