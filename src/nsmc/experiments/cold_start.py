"""One line on stderr before a run compiles its kernels (a cold numba cache).

A first run spends seconds compiling the closed loop and the controller's step before
its first sample; without a word it looks hung. :func:`say_if_compiling` reads numba's
cache index of the kernels the runs will use (no compilation, a file read each) and
says so once if any is missing; with a warm cache it prints nothing.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from typing import Any, TextIO

from ..compiled import is_cached
from ..controllers.registry import spec_of
from ..plants import TwoLinkArm
from ..plants.rigid_body import rigid_body_model
from ..sim.loop import arm_closed_loop, loop_ref
from ..sim.rigid_loop import rigid_closed_loop, rigid_loop_ref

MESSAGE = "nsmc: compiling kernels (first run only)"


def kernels_needed(plant: Any, controller: Any) -> list[tuple[Any, str]]:
    """(kernel, marker) pairs a run of ``controller`` on ``plant`` compiles: the arm's
    closed loop specialised for the controller's step on the two-link arm, the
    rigid-body loop so specialised on a plant that offers ``rigid_body_model()``, else
    the step itself (nothing for a controller with no registered kernel)."""
    spec = spec_of(type(controller))
    if spec is None:
        return []
    if type(plant) is TwoLinkArm:
        return [(arm_closed_loop, loop_ref(spec).key)]
    if rigid_body_model(plant) is not None:
        return [(rigid_closed_loop, rigid_loop_ref(spec).key)]
    return [(spec.kernel, "")]


def say_if_compiling(runs: Iterable[tuple[Any, Any]], stream: TextIO | None = None) -> bool:
    """Print :data:`MESSAGE` on ``stream`` (stderr) if a kernel some (plant,
    controller) run needs is not in numba's on-disk cache; True if it did."""
    seen: set[tuple[int, str]] = set()
    for plant, controller in runs:
        for fn, marker in kernels_needed(plant, controller):
            if (id(fn), marker) in seen:
                continue
            seen.add((id(fn), marker))
            if is_cached(fn, marker) is False:  # None: not known, say nothing
                print(MESSAGE, file=stream if stream is not None else sys.stderr,
                      flush=True)
                return True
    return False
