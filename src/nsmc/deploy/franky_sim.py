"""franky-sim (a MuJoCo FR3 that speaks libfranka's network protocol) as a child
process on a loopback address of its own, and the quintic task it is driven through:
what the Franka tests, ``benchmarks/franka_loopback.py`` and a user trying the Franka
back end without a robot run.

franky-sim's ports are fixed (1337, 1338), so each simulator gets its own address in
127.0.0.0/8; :func:`start` tries a few and takes the first it can bind.
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

#: franky-sim's initial pose (its constants.DEFAULT_INITIAL_JOINT_POS): the task starts
#: there, as identification and the runner expect the arm at the reference's start
START = [0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785]
#: the task: a joint-space quintic of 0.2 rad on every joint from START, the recommended
#: NSMC at libfranka's 1 kHz on the simulator's FR3 without gravity
TASK = """\
[plant]
kind = "mujoco"
xml = "fr3.xml"
[controller]
kind = "nsmc_recommended"
{identification}
[reference]
kind = "quintic"
waypoints = [{start}, {goal}]
move_time = 1.0
dwell = 0.5
[sim]
Ts = 0.001
substeps = 1
[run]
duration = {duration}
"""
#: what franky-sim prints once it listens, and when a motion starts
READY = "Connect to the server"
MOTION = "Motion started"


def write_task(folder: Path, duration: float, identification: str | None = None,
               name: str = "fr3") -> Path:
    """The simulator's model (``fr3.xml``) and the task's config ``NAME.toml`` in
    ``folder``, sized from ``identification`` (a JSON path relative to it) if given."""
    from .franka import write_sim_model

    write_sim_model(folder / "fr3.xml")
    path = folder / f"{name}.toml"
    line = f'identification = "{identification}"' if identification else ""
    path.write_text(TASK.format(identification=line, start=START,
                                goal=[q + 0.2 for q in START], duration=duration))
    return path


def wait_line(proc: subprocess.Popen, text: str, timeout: float) -> str | None:
    """The first line of ``proc``'s output containing ``text`` within ``timeout`` s;
    None on timeout or if the process ends first."""
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if select.select([proc.stdout], [], [], 0.1)[0]:
            line = proc.stdout.readline()
            if not line:
                return None
            if text in line:
                return line
    return None


def drain(proc: subprocess.Popen) -> threading.Thread:
    """Keep reading ``proc``'s output so that its pipe never fills."""
    def run() -> None:
        assert proc.stdout is not None
        for _ in proc.stdout:
            pass
    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def start(verbose: bool = False, attempts: int = 5, timeout: float = 60.0
          ) -> tuple[subprocess.Popen, str]:
    """franky-sim listening on a loopback address of its own: (process, address).
    ``verbose`` makes it print each motion's start (:data:`MOTION`). RuntimeError if
    none of ``attempts`` addresses gives a simulator within ``timeout`` s."""
    pid = os.getpid()
    for attempt in range(1, attempts + 1):
        host = f"127.{100 + pid % 100}.{(pid // 100) % 256}.{attempt}"
        args = [sys.executable, "-m", "franky_sim.run_server", "-s", "mujoco",
                "--hostname", host] + (["-v"] if verbose else [])
        proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, bufsize=1)
        if wait_line(proc, READY, timeout) is not None:
            return proc, host
        proc.kill()
        proc.wait()
    raise RuntimeError(f"franky-sim did not start on any of {attempts} loopback addresses")


def stop(proc: subprocess.Popen) -> None:
    """Stop the simulator as Ctrl-C would; kill it if it does not end within 10 s."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
