"""leaderboard.html in a real browser (Debian's headless Chromium): the page loads
with no console error or uncaught exception, its tables sort on a click of a heading
(and back on a second), and a screenshot is written (tests/output/ if asked for with
NSMC_SCREENSHOT_DIR, else the test's temporary folder). Skipped without chromium."""

from __future__ import annotations

import math
import os
import struct
import zlib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from headless_chromium import Page, chromium_binary

BINARY = chromium_binary()
pytestmark = pytest.mark.skipif(BINARY is None, reason="chromium is not installed "
                                "(Debian: apt-get install chromium)")

CONTROLLERS = ["pd", "nsmc_recommended", "super_twisting_model", "smc"]


def _png(width: int, height: int, rgb: tuple[int, int, int]) -> bytes:
    """A plain PNG image of one colour with a dark diagonal."""
    rows = bytearray()
    for y in range(height):
        rows.append(0)  # no filter
        for x in range(width):
            rows += bytes((0, 0, 0)) if abs(x * height - y * width) < width else bytes(rgb)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n"
            + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(bytes(rows))) + chunk(b"IEND", b""))


def _synthetic(tmp: Path):
    """A plan and runs shaped as the suite's (two arms, two scenarios, four
    controllers, five seeds), with the figures drawn from them."""

    rng = np.random.default_rng(0)
    arms = {a: {"title": f"arm {a}", "source": "test", "Ts": 0.002, "period": 1.0,
                "duration": 5.0, "n_joints": 2, "tau_max": [100.0, 50.0],
                "peak_torque": [40.0, 20.0], "engine": "compiled", "group": "standard",
                "joint_names": ["j1", "j2"], "setups": {}} for a in ("alpha", "beta")}
    scenarios = {"nominal": {"description": "nothing", "model_only": False},
                 "step_disturbance": {"description": "a step", "model_only": False}}
    level = {"pd": 3e-3, "nsmc_recommended": 5e-4, "super_twisting_model": 1e-4,
             "smc": 6e-4}
    chat = {"pd": 0.05, "nsmc_recommended": 0.07, "super_twisting_model": 12.0, "smc": 0.3}
    runs = []
    for a in arms:
        for sc in scenarios:
            for c in CONTROLLERS:
                for seed in range(5):
                    e = level[c] * rng.lognormal(0, 0.2, 2)
                    runs.append({
                        "id": f"{a}.{sc}.{c}.s{seed}", "arm": a, "scenario": sc,
                        "controller": c, "seed": seed, "success": True, "message": "",
                        "joint_names": ["j1", "j2"], "tau_max": [100.0, 50.0],
                        "cycle_rms": (np.outer(np.geomspace(10, 1, 5), e)).tolist(),
                        "metrics": {"rms_error": e.tolist(),
                                    "worst_cycle_rms_error": (1.2 * e).tolist(),
                                    "chattering_index": [chat[c] * 100, chat[c] * 50],
                                    "saturation_fraction": [0.0, 0.01]}})
    plan = SimpleNamespace(arms=arms, scenarios=scenarios, controllers=CONTROLLERS,
                           not_applicable=[], mode=SimpleNamespace(name="test", seeds=5),
                           effort_budget=10.0)
    # stand-in figures (the suite's own are drawn in test_suite.py; the page embeds
    # whatever figures were drawn alike)
    drawn = []
    (tmp / "figures").mkdir()
    for i, a in enumerate(arms):
        rel = f"figures/{a}_suite_pareto.png"
        (tmp / rel).write_bytes(_png(320, 200, (40 + 120 * i, 90, 160)))
        drawn.append((rel, f"{a}: accuracy against chattering"))
    return plan, runs, drawn


def test_the_leaderboard_page_loads_sorts_and_renders(tmp_path):
    from nsmc.studies.suite.html_page import leaderboard_html

    plan, runs, drawn = _synthetic(tmp_path)
    page = tmp_path / "leaderboard.html"
    page.write_text(leaderboard_html(plan, runs, tmp_path, figures=drawn), "utf-8")
    shots = Path(os.environ.get("NSMC_SCREENSHOT_DIR", tmp_path))
    shots.mkdir(parents=True, exist_ok=True)
    with Page(BINARY) as p:
        p.open(page)
        assert p.evaluate("document.body.getAttribute('data-ready')") == "1"
        n_tables = p.evaluate("document.querySelectorAll('table.sortable').length")
        assert n_tables == page.read_text().count('<table class="sortable"') > 4
        images = p.evaluate("Array.from(document.images).map(i => i.naturalWidth)")
        assert images == [320] * len(drawn)
        # the first cell table (alpha / nominal): sort by median RMS (column 5), then back
        js_col = """(function(col, clicks){
            var t = document.querySelector('#alpha-nominal ~ table.sortable');
            for (var i = 0; i < clicks; i++) { t.tHead.rows[0].cells[col].click(); }
            return Array.from(t.tBodies[0].rows).map(r => [r.cells[2].textContent,
                parseFloat(r.cells[col].getAttribute('data-v'))]);
        })"""
        before = p.evaluate(js_col + "(4, 0)")
        up = p.evaluate(js_col + "(4, 1)")
        down = p.evaluate(js_col + "(4, 1)")
        vals = [v for _, v in up]
        assert vals == sorted(vals) and [v for _, v in down] == sorted(vals, reverse=True)
        assert {c for c, _ in up} == {c for c, _ in before} == set(CONTROLLERS)
        # the budgeted order differs from the RMS order: the chattering controller is
        # first by RMS, last within the budget
        assert before[-1][0] == "super_twisting_model" and up[0][0] == "super_twisting_model"
        # a text column sorts alphabetically
        names = [r[0] for r in p.evaluate(js_col + "(2, 1)")]
        assert names == sorted(names)
        p.evaluate("window.scrollTo(0, 0)")
        shot = p.screenshot(shots / "leaderboard_top.png")
        p.evaluate("document.getElementById('alpha-arm-alpha').scrollIntoView()")
        shot2 = p.screenshot(shots / "leaderboard_arm.png")
        assert p.errors == []
    for s in (shot, shot2):
        assert s.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and s.stat().st_size > 10_000
    assert not math.isnan(sum(vals))
