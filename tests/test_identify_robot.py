"""The identification experiment through the UDP bridge against ``nsmc robot-sim`` (a
real-time robot on loopback): the same estimates as the model's, within tolerances
that allow for the loop's timing jitter."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from nsmc.deploy.udp_bridge import UdpRobot
from nsmc.identify import ExperimentSettings, Program, from_model, identify_robot
from nsmc.scenario.config import load_config

CONFIG = """\
[plant]
kind = "two_link"
[controller]
kind = "nsmc_recommended"
[reference]
kind = "quintic"
waypoints = [[0.0, 0.0], [1.0, 1.5]]
move_time = 1.0
dwell = 0.5
[sim]
Ts = 0.002
substeps = 4
[run]
duration = 10.0
"""
WAIT = 90.0


@pytest.mark.long
def test_identify_through_the_udp_bridge(tmp_path):
    """robot-sim in its own process (the robot's clock must not share this process's
    interpreter lock with the experiment), braking only after 50 missed periods in a
    row (a loaded CI machine misses some; each is counted in its stats). b within 25 %:
    a command is applied on arrival, up to a period late; a missed one holds the
    previous torque, which the robot's next state flags (STATE_MISSED) and the
    experiment's log then takes. On the 2-core machine with three busy processes
    beside it, 9-11 % of periods missed and b came within 4.3-5.3 % of the model
    (before the flag was read, 5-22 % low, and once 50 % low on one joint; in the
    simulator, without the real-time loop, within 6 % on this arm:
    tests/test_identify.py)."""
    cfg = tmp_path / "robot.toml"
    cfg.write_text(CONFIG)
    sc = load_config(cfg)
    settings = ExperimentSettings(poses=2)
    duration = Program(sc.reference, sc.plant.tau_max, 0.002, settings).duration + 1.0
    proc = subprocess.Popen(
        [sys.executable, "-m", "nsmc.cli", "robot-sim", str(cfg), "--listen", "127.0.0.1:0",
         "--out", str(tmp_path), "--wait", str(WAIT), "--duration", f"{duration:g}",
         "--brake-after", "50"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=os.environ.copy())
    try:
        port = None
        deadline = time.monotonic() + WAIT
        while port is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if line.startswith("nsmc robot-sim: listening on "):
                port = int(line.strip().rsplit(":", 1)[1])
        assert port is not None, proc.stderr.read()
        link = UdpRobot(("127.0.0.1", port), 2)
        ident = identify_robot(link, sc.reference, Ts=0.002, tau_max=sc.plant.tau_max,
                               settings=settings, timeout=5.0)
        proc.communicate(timeout=WAIT)
    finally:
        proc.kill()
    model = from_model(sc.plant, sc.reference, 0.002, poses=2)
    assert ident.source == "experiment"
    np.testing.assert_allclose(ident.b, model.b, rtol=0.25)
    tau = np.asarray(sc.plant.tau_max)
    assert np.all(np.abs(np.asarray(ident.static_torque) - model.static_torque) <= 0.02 * tau)
    stats = json.loads((tmp_path / "robot_stats.json").read_text())
    assert stats["periods"] > 0.9 * Program(sc.reference, tau, 0.002, settings).n_samples
