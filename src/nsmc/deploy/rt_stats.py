"""Timing statistics of a fixed-rate loop, as written to ``rt_stats.json``."""

from __future__ import annotations

from typing import Any

import numpy as np

PERCENTILES = (("p50", 50.0), ("p99", 99.0), ("p999", 99.9))


def summary_us(samples_ns: np.ndarray) -> dict[str, float | None]:
    """p50, p99, p999 and max of durations given in ns, in us (None if no sample)."""
    if samples_ns.size == 0:
        return {**{k: None for k, _ in PERCENTILES}, "max": None}
    us = np.asarray(samples_ns, float) / 1e3
    out: dict[str, float | None] = {k: float(np.percentile(us, p)) for k, p in PERCENTILES}
    out["max"] = float(us.max())
    return out


def fraction(count: int, total: int) -> float:
    """count / total (0 when total is 0)."""
    return count / total if total else 0.0


def describe_stats(stats: dict[str, Any]) -> str:
    """The short summary printed on stop: cycles, misses, p99 latency."""
    lat = stats.get("latency_us", {}).get("p99")
    lat_text = f"{lat:.0f} us" if isinstance(lat, float) else "n/a"
    return (f"{stats['cycles']} cycles at {stats['rate_hz']:g} Hz, "
            f"{stats['deadline_misses']} deadline misses, {stats['lost_packets']} lost, "
            f"{stats['bad_packets']} bad packets, p99 latency {lat_text}")
