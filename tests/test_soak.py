"""Soak (opt-in, ``--runslow``): 10 minutes of ``serve`` against ``nsmc robot-sim`` at
500 Hz and against franky-sim through libfranka.

Contract checked here, for each robot:

* the run reaches its duration (10 min of robot time) with no watchdog trip;
* the runner's memory does not grow beyond what its preallocated records take as the
  loop fills them (resident set sampled every 10 s in this process: its growth over
  the loop less the bytes of records written stays under 64 MiB);
* latency does not drift: the last minute's p99 is within 2x the first minute's plus
  0.5 ms (the machine is shared, so a bound on drift, not on speed).

Each test prints the per-minute p99 latency, the misses, the memory at start and end.
The UDP run uses relaxed safety (``--brake-after 1000``, ``--watchdog 1000``), as the
relaxed runs of docs/deployment.md, so that one stall of the shared machine does not
end it.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from nsmc.deploy.serve import ServeOptions, serve
from nsmc.scenario.config import load_config
from nsmc.sim import SimulationResult

SOAK = 600.0  # s of robot time
PAPER_ARM = """\
[plant]
kind = "two_link"
[controller]
kind = "nsmc_recommended"
[reference]
kind = "paper"
[sim]
Ts = 0.002
substeps = 4
[run]
duration = {duration}
initial_error = [0.1, 0.1]
"""


def _rss_bytes() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise AssertionError("no VmRSS")


class _Sampler:
    def __init__(self, period: float = 10.0) -> None:
        self.samples: list[tuple[float, int]] = []
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, args=(period,), daemon=True)

    def _run(self, period: float) -> None:
        while not self._stop.is_set():
            self.samples.append((time.monotonic(), _rss_bytes()))
            self._stop.wait(period)

    def __enter__(self) -> _Sampler:
        self._th.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._th.join()
        self.samples.append((time.monotonic(), _rss_bytes()))


def _check(stats: dict, run: SimulationResult, sampler: _Sampler, label: str) -> None:
    lat = run.diagnostics["latency_us"]
    minute = (run.t // 60.0).astype(int)
    p99 = [float(np.percentile(lat[minute == k], 99)) for k in range(int(minute.max()) + 1)]
    m = run.q.shape[1]
    n = run.t.size
    nd = sum(v.size // n for k, v in run.diagnostics.items()
             if k not in ("latency_us", "compute_us", "u_cmd"))
    # serve's records per cycle: 7 (m,) arrays, t, the diagnostics, two int64 timings
    per_cycle = 8 * (7 * m + 1 + nd + 2)
    rate = stats["measured_rate_hz"]
    # inside the loop only: drop the samples of set-up and of writing the result
    mid = sampler.samples[2:-3]
    (t0, rss0), (t1, rss1) = mid[0], mid[-1]
    written = per_cycle * rate * (t1 - t0)
    print(f"{label}: {stats['cycles']} cycles, {stats['deadline_misses']} deadline misses, "
          f"{stats['watchdog_trips']} watchdog trips, stop: {stats['stop_reason']}; RSS "
          f"{rss0 / 2**20:.1f} -> {rss1 / 2**20:.1f} MiB over {t1 - t0:.0f} s (records "
          f"written meanwhile {written / 2**20:.1f} MiB); p99 latency per minute (us): "
          f"{[round(x) for x in p99]}")
    assert stats["stop_reason"] == "duration reached" and stats["watchdog_trips"] == 0
    assert rss1 - rss0 - written < 64 * 2**20
    assert p99[-1] <= 2.0 * p99[0] + 500.0, p99


@pytest.mark.slow
def test_soak_against_robot_sim_at_500_hz(tmp_path):
    cfg = tmp_path / "paper_arm.toml"
    cfg.write_text(PAPER_ARM.format(duration=SOAK))
    robot = subprocess.Popen([sys.executable, "-m", "nsmc.cli", "robot-sim", str(cfg), "--listen",
                              "127.0.0.1:0", "--out", str(tmp_path / "robot"), "--wait", "120",
                              "--brake-after", "1000"], stdout=subprocess.PIPE, text=True)
    try:
        assert robot.stdout is not None
        line = robot.stdout.readline()
        while not line.startswith("nsmc robot-sim: listening on "):
            line = robot.stdout.readline()
            assert line, "robot-sim ended before listening"
        port = int(line.strip().rsplit(":", 1)[1])
        from nsmc.deploy.udp_bridge import UdpRobot

        sc = load_config(cfg)
        with _Sampler() as sampler:
            stats = serve(sc, UdpRobot(("127.0.0.1", port), 2), SOAK, tmp_path / "serve",
                          ServeOptions(watchdog_periods=1000))
        run = SimulationResult.load(Path(tmp_path / "serve" / "runs" / "paper_arm.npz"))
        _check(stats, run, sampler, "robot-sim 500 Hz")
    finally:
        robot.kill()
        robot.wait()


@pytest.mark.slow
def test_soak_against_the_franka_simulator(tmp_path):
    pytest.importorskip("pylibfranka")
    from test_franka import _config, _drain, _start_sim, _stop

    from nsmc.deploy.franka import FrankaRobot

    proc, host = _start_sim()
    _drain(proc)
    try:
        cfg = _config(tmp_path, SOAK)
        sc = load_config(cfg)
        start = np.asarray(sc.reference.evaluate(np.zeros(1))[0], float)[0]
        with _Sampler() as sampler:
            stats = serve(sc, FrankaRobot(host, 7, tau_max=sc.plant.tau_max, start_pose=start),
                          SOAK, tmp_path / "serve")
        run = SimulationResult.load(Path(tmp_path / "serve" / "runs" / "fr3.npz"))
        _check(stats, run, sampler, "franky-sim 1 kHz")
        assert stats["robot"]["robot_error"] is None
    finally:
        _stop(proc)
