"""Process settings for a fixed-rate loop: the garbage collector paused, fine timers.

Neither raises the process's scheduling priority: on a shared machine a runaway
real-time process could starve everything else, and this package runs with a user's
ordinary rights.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import sys
from collections.abc import Iterator
from contextlib import contextmanager

_PR_SET_TIMERSLACK = 29


@contextmanager
def paused_gc() -> Iterator[None]:
    """Collect once, then keep the cyclic garbage collector off inside the block (a
    collection in the loop would stall it for milliseconds); on again after."""
    was_on = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        yield
    finally:
        if was_on:
            gc.enable()


def fine_timer_slack(ns: int = 1000) -> bool:
    """Ask Linux to wake this process's timed waits within ``ns`` of their deadline
    (the default slack is 50 us, a large part of a 1 ms period). True if it applied."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return int(libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False
