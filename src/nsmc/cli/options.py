"""Options that several commands share: the Dask runner's and the any-arm studies'."""

from __future__ import annotations

import argparse
from typing import Any


def add_scheduler_arguments(p: Any) -> None:
    """The ``--scheduler`` and ``--workers`` options of the commands that run on Dask."""
    p.add_argument("--scheduler", metavar="NAME", default="processes",
                   help="processes | threads | synchronous | tcp://host:port "
                        "(default %(default)s)")
    p.add_argument("--workers", metavar="N", type=int, default=None,
                   help="local worker processes (default: all cores)")


def add_arm_arguments(p: argparse.ArgumentParser) -> None:
    """--arms and --cycles, as nsmc any-arm and nsmc any-arm-study read them."""
    p.add_argument("--arms", default=None, help="comma-separated arm names (default: all)")
    p.add_argument("--cycles", type=int, default=10, help="reference cycles per run "
                   "(default %(default)s)")
