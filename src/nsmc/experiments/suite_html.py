"""leaderboard.html (placeholder while being written)."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def leaderboard_html(plan: Any, runs: Any, out: Path, figures: Any = ()) -> str:
    return "<!doctype html><title>nsmc</title>"
