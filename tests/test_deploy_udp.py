"""The fixed-rate runner and the UDP robot bridge (nsmc.deploy), on loopback.

Contract checked here:

* packets: encode/decode round trips (functions and preallocated buffers agree byte
  for byte); refusals by size, magic, version and joint count; sequence order modulo
  2^32;
* ``nsmc robot-sim`` + ``nsmc serve`` (two processes) track the paper arm within 2x of
  ``simulate()`` on the same scenario, and write the run in the result format plus
  ``rt_stats.json`` with its percentiles;
* faults: the robot killed -> serve stops on its watchdog with one line and keeps its
  log; serve killed -> the robot brakes within 3 periods of the last command; 1000
  garbage packets are counted by reason, nothing crashes and tracking is as good; a
  NaN or out-of-envelope state -> zero torque with STOP, and the runner stops;
* ``--engine c`` gives the same torques as the Python step (where a C compiler is).

Runs are short (a few seconds of robot time) and bounded (every wait has a timeout).
The machine may be loaded, so assertions are about behaviour (counts, flags, order of
events, tracking), never about how fast anything ran.
"""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from nsmc import metrics
from nsmc.cli import main
from nsmc.deploy import packets as pk
from nsmc.deploy.serve import ServeOptions, serve
from nsmc.deploy.udp_bridge import UdpRobot
from nsmc.scenario.config import load_config
from nsmc.sim import SimulationResult

TS = 0.002
DURATION = 3.0
WINDOW = (1.0, 3.0)
CONFIG = """\
[plant]
kind = "two_link"
[controller]
kind = "nsmc_recommended"
[reference]
kind = "paper"
[sim]
Ts = {Ts}
substeps = 4
[run]
duration = {duration}
initial_error = [0.1, 0.1]
"""
WAIT = 90.0  # s: the longest any process may take (start-up included) before failing


@pytest.fixture(scope="module")
def config(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("deploy") / "paper_arm.toml"
    path.write_text(CONFIG.format(Ts=TS, duration=DURATION))
    return path


@pytest.fixture(scope="module")
def simulated(config):
    """The same scenario in the simulator."""
    return load_config(config).simulate()


def _nsmc(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "nsmc.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=os.environ.copy())


def _read_line(proc: subprocess.Popen, startswith: str, timeout: float = WAIT) -> str:
    """The first stdout line of ``proc`` starting with ``startswith``."""
    deadline = time.monotonic() + timeout
    assert proc.stdout is not None
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.1)
        if ready:
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith(startswith):
                return line.strip()
    proc.kill()
    raise AssertionError(f"no line {startswith!r} from {proc.args}: {proc.stderr.read()}")


def _start_robot(config: Path, out: Path, *args: str) -> tuple[subprocess.Popen, int]:
    """robot-sim on a free port (it binds port 0 and says which)."""
    proc = _nsmc("robot-sim", str(config), "--listen", "127.0.0.1:0", "--out", str(out),
                 "--wait", str(WAIT), *args)
    line = _read_line(proc, "nsmc robot-sim: listening on ")
    return proc, int(line.rsplit(":", 1)[1])


def _finish(proc: subprocess.Popen) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=WAIT)
    return proc.returncode, out, err


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop_lines(text: str, prog: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.startswith(f"nsmc {prog}: stopped:")]


# --- packets ----------------------------------------------------------------------------
def test_state_and_command_round_trip_through_functions_and_buffers():
    rng = np.random.default_rng(1)
    for m in (1, 2, 7):
        q, dq, tau = rng.normal(size=m), rng.normal(size=m), rng.normal(size=m) * 100
        data = pk.encode_state(2**32 + 5, 1.25, q, dq, pk.STATE_BRAKING)
        assert len(data) == pk.state_size(m) == 24 + 16 * m
        s = pk.decode_state(data, m)
        assert (s.sequence, s.flags, s.t) == (5, pk.STATE_BRAKING, 1.25)  # modulo 2^32
        np.testing.assert_array_equal(s.q, q)
        np.testing.assert_array_equal(s.dq, dq)
        buf = pk.StateBuffer(m)
        buf.q[:], buf.dq[:] = q, dq
        assert bytes(buf.pack(5, 1.25, pk.STATE_BRAKING)) == data
        buf2 = pk.StateBuffer(m)
        buf2.buffer[:len(data)] = data
        buf2.parse(len(data))
        assert (buf2.sequence, buf2.flags, buf2.t) == (5, pk.STATE_BRAKING, 1.25)
        np.testing.assert_array_equal(buf2.q, q)

        c = pk.encode_command(7, tau, pk.COMMAND_CLAMPED)
        assert len(c) == pk.command_size(m) == 16 + 8 * m
        d = pk.decode_command(c, m)
        assert (d.sequence, d.flags) == (7, pk.COMMAND_CLAMPED)
        np.testing.assert_array_equal(d.tau, tau)
        cb = pk.CommandBuffer(m)
        cb.tau[:] = tau
        assert bytes(cb.pack(7, pk.COMMAND_CLAMPED)) == c


def test_layout_is_little_endian_at_the_documented_offsets():
    data = pk.encode_state(0x01020304, 2.5, [1.0, 2.0], [3.0, 4.0], flags=6)
    assert data[0:4] == b"NSST"
    assert data[4:6] == (1).to_bytes(2, "little")  # version
    assert data[6:8] == (2).to_bytes(2, "little")  # joints
    assert data[8:12] == bytes([4, 3, 2, 1])  # sequence, little-endian
    assert data[12:16] == (6).to_bytes(4, "little")
    assert np.frombuffer(data[16:24], "<f8")[0] == 2.5
    np.testing.assert_array_equal(np.frombuffer(data[24:], "<f8"), [1.0, 2.0, 3.0, 4.0])
    c = pk.encode_command(9, [5.0, 6.0])
    assert c[0:4] == b"NSCM" and c[8:12] == (9).to_bytes(4, "little")
    np.testing.assert_array_equal(np.frombuffer(c[16:], "<f8"), [5.0, 6.0])


GOOD_STATE = pk.encode_state(3, 0.5, [0.1, 0.2], [0.3, 0.4])
GOOD_COMMAND = pk.encode_command(3, [1.0, 2.0])


@pytest.mark.parametrize("data, reason", [
    (GOOD_STATE[:-1], "size"),
    (GOOD_STATE + b"\0", "size"),
    (b"", "size"),
    (b"XXST" + GOOD_STATE[4:], "magic"),
    (GOOD_COMMAND + bytes(24), "magic"),  # a command of a state's size
    (GOOD_STATE[:4] + (2).to_bytes(2, "little") + GOOD_STATE[6:], "version"),
    (pk.encode_state(3, 0.5, [0.1, 0.2, 0.3], [0.1, 0.2, 0.3])[:-16], "joints"),
], ids=["short", "long", "empty", "magic", "command", "version", "joints"])
def test_state_refusals_name_the_reason(data, reason):
    with pytest.raises(pk.PacketError) as err:
        pk.decode_state(data, 2)
    assert err.value.reason == reason
    buf = pk.StateBuffer(2)
    n = min(len(data), len(buf.buffer))
    buf.buffer[:n] = data[:n]
    with pytest.raises(pk.PacketError) as err2:
        buf.parse(len(data))
    assert err2.value.reason == reason


@pytest.mark.parametrize("data, reason", [
    (GOOD_COMMAND[:-8], "size"),
    (GOOD_STATE[:32], "magic"),
    (GOOD_COMMAND[:4] + (0).to_bytes(2, "little") + GOOD_COMMAND[6:], "version"),
    (GOOD_COMMAND[:6] + (3).to_bytes(2, "little") + GOOD_COMMAND[8:], "joints"),
], ids=["short", "state", "version", "joints"])
def test_command_refusals_name_the_reason(data, reason):
    with pytest.raises(pk.PacketError) as err:
        pk.decode_command(data, 2)
    assert err.value.reason == reason


def test_encoding_refuses_what_is_not_a_packet():
    with pytest.raises(ValueError, match="same length"):
        pk.encode_state(0, 0.0, [1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="n_joints"):
        pk.encode_command(0, np.zeros(pk.MAX_JOINTS + 1))
    with pytest.raises(ValueError, match="n_joints"):
        pk.StateBuffer(0)


def test_sequence_order_wraps_modulo_2_32():
    assert pk.sequence_after(5, 4) == 1
    assert pk.sequence_after(4, 4) == 0
    assert pk.sequence_after(3, 4) == -1
    assert pk.sequence_after(0, 2**32 - 1) == 1  # wrapped
    assert pk.sequence_after(2**32 - 1, 0) == -1


# --- robot-sim + serve end to end ----------------------------------------------------------
def _served_run(config: Path, out: Path, garbage: int = 0) -> dict:
    """robot-sim and serve as two processes, tolerant of a loaded machine (generous
    watchdog and braking: 1 s; with two test workers compiling beside them a process
    was seen to go 200 ms without the CPU), optionally with garbage sent to serve's
    port meanwhile."""
    robot, port = _start_robot(config, out / "robot", "--brake-after", "500")
    serve_port = _free_port()
    server = _nsmc("serve", str(config), "--robot", f"127.0.0.1:{port}", "--duration",
                   str(DURATION), "--out", str(out / "serve"), "--watchdog", "500",
                   "--bind", f"127.0.0.1:{serve_port}")
    _read_line(robot, "nsmc robot-sim: controller at ")
    sent = _send_garbage(serve_port, garbage) if garbage else 0
    code, text, err = _finish(server)
    rcode, rtext, rerr = _finish(robot)
    return {"code": code, "out": text, "err": err, "robot_code": rcode, "robot_out": rtext,
            "sent": sent, "dir": out}


def _send_garbage(port: int, count: int) -> int:
    """``count`` malformed packets, one every 1 ms: random bytes, and valid-looking ones
    with a wrong size, magic, version or joint count, or from another sender."""
    rng = np.random.default_rng(0)
    good = pk.encode_state(0, 0.0, [0.0, 0.0], [0.0, 0.0])
    kinds = [
        lambda: rng.bytes(int(rng.integers(0, 100))),
        lambda: good[:-3],
        lambda: b"NSXX" + good[4:],
        lambda: good[:4] + (9).to_bytes(2, "little") + good[6:],
        lambda: good[:6] + (3).to_bytes(2, "little") + good[8:],
        lambda: pk.encode_state(10**6, 0.5, [0.0, 0.0], [0.0, 0.0]),  # valid, wrong sender
    ]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for i in range(count):
            s.sendto(kinds[i % len(kinds)](), ("127.0.0.1", port))
            time.sleep(0.001)
    return count


def _rms(r: SimulationResult) -> np.ndarray:
    return metrics.rms_error(r, WINDOW)


@pytest.fixture(scope="module")
def clean_run(config, tmp_path_factory):
    return _served_run(config, tmp_path_factory.mktemp("served"))


def test_served_run_tracks_within_2x_of_the_simulator(clean_run, simulated):
    run = clean_run
    assert run["code"] == 0, run["out"] + run["err"]
    assert run["robot_code"] == 0, run["robot_out"]
    lines = _stop_lines(run["out"], "serve")
    assert len(lines) == 1 and "duration reached" in lines[0]
    robot = SimulationResult.load(run["dir"] / "robot" / "robot.npz")  # the true state
    served = SimulationResult.load(run["dir"] / "serve" / "runs" / "paper_arm.npz")
    assert robot.t[-1] == pytest.approx(DURATION)
    rms_sim = _rms(simulated)
    assert np.all(_rms(robot) <= 2.0 * rms_sim), (_rms(robot), rms_sim)
    # what the controller saw is what the robot sent
    n = served.t.size
    np.testing.assert_array_equal(served.t, robot.t[:n])
    np.testing.assert_array_equal(served.q, robot.q_meas[:n])
    assert served.success and served.diagnostics["S"].shape == (n, 2)


def test_served_run_writes_rt_stats_and_the_result_format(clean_run):
    out = clean_run["dir"] / "serve"
    stats = json.loads((out / "rt_stats.json").read_text())
    for key in ("rate_hz", "cycles", "deadline_misses", "lost_packets", "bad_packets",
                "watchdog_trips"):
        assert isinstance(stats[key], int | float), key
    assert stats["rate_hz"] == pytest.approx(1 / TS)
    assert stats["cycles"] + stats["lost_packets"] == round(DURATION / TS)
    assert stats["bad_packets"] == 0 and stats["watchdog_trips"] == 0
    for key in ("latency_us", "compute_us"):
        s = stats[key]
        assert 0 < s["p50"] <= s["p99"] <= s["p999"] <= s["max"], s
    served = SimulationResult.load(out / "runs" / "paper_arm.npz")
    lat = served.diagnostics["latency_us"]
    assert stats["latency_us"]["max"] == pytest.approx(lat.max())
    assert stats["deadline_misses"] == int(np.sum(lat > TS * 1e6))
    doc = json.loads((out / "metrics.json").read_text())
    entry = doc["controllers"]["nsmc_recommended"]
    np.testing.assert_allclose(entry["rms_error"], metrics.rms_error(served, doc["window"]
                                                                      ["final"]))
    assert (out / "report.md").is_file() and (out / "metrics.csv").is_file()
    robot_stats = json.loads((clean_run["dir"] / "robot" / "robot_stats.json").read_text())
    assert robot_stats["periods"] == round(DURATION / TS)
    assert robot_stats["commands_on_time"] + robot_stats["missed_periods"] == \
        robot_stats["periods"]


def test_garbage_packets_are_counted_and_tracking_is_as_good(config, tmp_path, simulated,
                                                             clean_run):
    run = _served_run(config, tmp_path, garbage=1000)
    assert run["code"] == 0, run["out"] + run["err"]
    stats = json.loads((tmp_path / "serve" / "rt_stats.json").read_text())
    assert stats["bad_packets"] == 1000, stats["bad_by_reason"]
    by = stats["bad_by_reason"]
    assert by["size"] > 0 and by["magic"] > 0 and by["version"] > 0 and by["joints"] > 0
    assert by["source"] == 1000 // 6 + (1000 % 6 > 5)
    robot = SimulationResult.load(tmp_path / "robot" / "robot.npz")
    assert np.all(_rms(robot) <= 2.0 * _rms(simulated))


def _hold(plant, x, tau, span, substeps):
    """x after ``tau`` held for ``span`` s, in the fewest equal steps of at most
    Ts / substeps (an independent transcription of what the robot documents)."""
    m = plant.n_joints
    if span <= 0.0:
        return x
    n = max(1, int(np.ceil(span / (TS / substeps) - 1e-9)))
    q, dq = x[:m].copy(), x[m:].copy()
    for _ in range(n):
        q, dq = plant.advance(q, dq, np.asarray(tau, float), span / n)
    return np.concatenate([q, dq])


def _replay(log: SimulationResult, plant, substeps: int, delay: bool) -> float:
    """Largest gap between the robot's logged states and the plant integrated from the
    log's own torques and round trips, over the periods before any braking."""
    x = np.hstack([log.q, log.dq])
    u, on_time = log.u, log.diagnostics["on_time"]
    stop = int(np.argmax(log.diagnostics["braking"])) if log.diagnostics["braking"].any() \
        else len(x) - 1
    gap = 0.0
    for k in range(stop):
        if delay or not on_time[k]:  # one torque over the whole period
            nxt = _hold(plant, x[k], u[k], TS, substeps)
        else:  # the previous torque until the command arrived, then the new one
            delta = min(max(log.diagnostics["rtt_us"][k] * 1e-6, 0.0), TS)
            before = u[k - 1] if k else np.zeros(plant.n_joints)
            nxt = _hold(plant, _hold(plant, x[k], before, delta, substeps), u[k], TS - delta,
                        substeps)
        gap = max(gap, float(np.abs(nxt - x[k + 1]).max()))
    return gap


def test_robot_integrates_the_plant_between_ticks_with_commands_on_arrival(clean_run,
                                                                          config):
    log = SimulationResult.load(clean_run["dir"] / "robot" / "robot.npz")
    sc = load_config(config)
    assert log.diagnostics["on_time"].sum() > 0.9 * log.t.size
    assert _replay(log, sc.plant, sc.options.substeps, delay=False) <= 1e-9


def _robot_thread(config_text: str, duration: float, out: Path, brake_after: int
                  ) -> tuple[threading.Thread, Any, Any]:
    """robot-sim in a thread of this process on a free port: (thread, scenario, its
    address) once it listens."""
    from nsmc.deploy.robot_sim import RobotOptions, run_robot

    cfg = out / "robot.toml"
    cfg.write_text(config_text)
    sc = load_config(cfg)
    ready = threading.Event()
    where: dict = {}

    def on_ready(address):
        where["address"] = address
        ready.set()

    robot = threading.Thread(target=run_robot, args=(sc, ("127.0.0.1", 0), duration, out),
                             kwargs={"options": RobotOptions(brake_after=brake_after,
                                                             wait=WAIT),
                                     "on_ready": on_ready}, daemon=True)
    robot.start()
    assert ready.wait(WAIT)
    return robot, sc, where["address"]


def test_robot_with_delay_applies_each_command_from_the_next_tick(tmp_path):
    """sim.delay = true: command k is in effect over period k+1 (whatever the timing)."""
    text = CONFIG.format(Ts=TS, duration=0.4).replace("substeps = 4\n",
                                                      "substeps = 4\ndelay = true\n")
    robot, sc, address = _robot_thread(text, 0.4, tmp_path, 10**6)
    bridge = UdpRobot(address, 2)
    bridge.connect(WAIT)
    sent = {}
    while True:
        st = bridge.read_state(WAIT)
        if st is None or st.flags & pk.STATE_END:
            break
        sent[st.sequence] = tau = np.array([20.0 * np.sin(5 * st.t), -5.0])
        bridge.write_command(st.sequence, tau)
    bridge.close()
    robot.join(WAIT)
    log = SimulationResult.load(tmp_path / "robot.npz")
    on_time = log.diagnostics["on_time"]
    for k in range(1, log.t.size - 1):
        if on_time[k - 1]:
            np.testing.assert_array_equal(log.u[k], sent[k - 1])
    np.testing.assert_array_equal(log.u[0], 0.0)
    assert _replay(log, sc.plant, sc.options.substeps, delay=True) <= 1e-12


def test_a_controller_slow_to_start_does_not_trip_the_brake(tmp_path):
    """Missed periods before the first command in time do not count towards braking;
    once commands come, two missed in a row do (brake_after = 2)."""
    robot, _, address = _robot_thread(CONFIG.format(Ts=TS, duration=0.3), 0.3, tmp_path, 2)
    bridge = UdpRobot(address, 2)
    bridge.connect(WAIT)
    skipped, answered = 0, 0
    while True:
        st = bridge.read_state(WAIT)
        if st is None or st.flags & (pk.STATE_END | pk.STATE_BRAKING):
            break
        if st.sequence < 10:  # still starting: ten periods without a command
            skipped += 1
            continue
        if answered == 20:  # then stops answering
            continue
        bridge.write_command(st.sequence, np.zeros(2))
        answered += 1
    bridge.close()
    robot.join(WAIT)
    stats = json.loads((tmp_path / "robot_stats.json").read_text())
    assert skipped == 10 and answered == 20
    assert stats["missed_periods"] >= 10  # counted, but they did not brake
    assert stats["braked"] and stats["brake_t"] >= 30 * TS - 1e-9


# --- faults ---------------------------------------------------------------------------------
def test_robot_killed_serve_stops_on_its_watchdog_and_keeps_its_log(config, tmp_path):
    robot, port = _start_robot(config, tmp_path / "robot", "--duration", "60",
                               "--brake-after", "1000")
    server = _nsmc("serve", str(config), "--robot", f"127.0.0.1:{port}", "--duration", "60",
                   "--out", str(tmp_path / "serve"))
    _read_line(robot, "nsmc robot-sim: controller at ")
    time.sleep(1.0)
    robot.send_signal(signal.SIGKILL)
    robot.wait(timeout=WAIT)
    code, out, err = _finish(server)
    assert code == 1
    lines = _stop_lines(out, "serve")
    assert len(lines) == 1 and "watchdog" in lines[0] and "3 periods" in lines[0], out + err
    stats = json.loads((tmp_path / "serve" / "rt_stats.json").read_text())
    assert stats["watchdog_trips"] == 1 and stats["watchdog_periods"] == 3
    assert stats["watchdog_silence_ms"] >= 3 * TS * 1e3  # it waited its 3 periods
    served = SimulationResult.load(tmp_path / "serve" / "runs" / "paper_arm.npz")
    assert served.t.size == stats["cycles"] > 0
    assert not served.success and "watchdog" in served.message


def test_serve_killed_robot_brakes_within_3_periods(config, tmp_path):
    robot, port = _start_robot(config, tmp_path / "robot", "--duration", "60",
                               "--hold-after-brake", "0.3")
    server = _nsmc("serve", str(config), "--robot", f"127.0.0.1:{port}", "--duration", "60",
                   "--out", str(tmp_path / "serve"), "--watchdog", "1000")
    _read_line(robot, "nsmc robot-sim: controller at ")
    time.sleep(1.0)
    server.send_signal(signal.SIGKILL)
    server.wait(timeout=WAIT)
    code, out, err = _finish(robot)
    assert code == 1
    lines = _stop_lines(out, "robot-sim")
    assert len(lines) == 1 and "periods without a command" in lines[0], out + err
    log = SimulationResult.load(tmp_path / "robot" / "robot.npz")
    braking = log.diagnostics["braking"]
    on_time = log.diagnostics["on_time"]
    first = int(np.argmax(braking))
    assert braking[first] and braking[first:-1].all()  # latched
    last_command = int(np.flatnonzero(on_time[:first])[-1])
    assert first - last_command <= 3
    assert not on_time[last_command + 1:first].any()
    # braking is zero command torque plus damping: the arm slows down
    assert np.all(log.u[first:-1] == 0.0)
    speed = np.abs(log.dq).max(axis=1)
    assert speed[-1] < max(speed[first], 1e-3)
    stats = json.loads((tmp_path / "robot" / "robot_stats.json").read_text())
    assert stats["braked"] and stats["brake_t"] == pytest.approx(log.t[first])


def test_serve_terminated_stops_cleanly_and_the_robot_brakes_on_its_stop(config, tmp_path):
    robot, port = _start_robot(config, tmp_path / "robot", "--duration", "60",
                               "--hold-after-brake", "0.2", "--brake-after", "1000")
    server = _nsmc("serve", str(config), "--robot", f"127.0.0.1:{port}", "--duration", "60",
                   "--out", str(tmp_path / "serve"), "--watchdog", "1000")
    _read_line(robot, "nsmc robot-sim: controller at ")
    time.sleep(1.0)
    server.send_signal(signal.SIGTERM)
    code, out, err = _finish(server)
    assert code == 1
    lines = _stop_lines(out, "serve")
    assert len(lines) == 1 and "interrupted" in lines[0], out + err
    served = SimulationResult.load(tmp_path / "serve" / "runs" / "paper_arm.npz")
    assert served.t.size > 0 and served.message == "interrupted"
    rcode, rout, rerr = _finish(robot)
    assert rcode == 0, rout + rerr  # braking on the controller's STOP is a planned end
    assert "the controller sent STOP" in _stop_lines(rout, "robot-sim")[0]
    log = SimulationResult.load(tmp_path / "robot" / "robot.npz")
    assert log.diagnostics["braking"][-2]


class FakeRobot:
    """A robot played by the test: it sends the states it is told to, one at a time."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(WAIT)
        self.address = self.sock.getsockname()
        self.peer = None

    def wait_hello(self) -> None:
        while True:
            data, addr = self.sock.recvfrom(1024)
            if pk.decode_command(data, 2).flags & pk.COMMAND_HELLO:
                self.peer = addr
                return

    def exchange(self, seq: int, t: float, q, dq) -> pk.Command:
        self.sock.sendto(pk.encode_state(seq, t, q, dq), self.peer)
        while True:
            c = pk.decode_command(self.sock.recvfrom(1024)[0], 2)
            if not c.flags & pk.COMMAND_HELLO:
                return c


def _serve_in_thread(config: Path, robot: FakeRobot, out: Path, engine: str = "python"):
    sc = load_config(config)
    bridge = UdpRobot(robot.address, 2)
    result: dict = {}

    def run() -> None:
        result.update(serve(sc, bridge, DURATION, out, ServeOptions(
            engine=engine, watchdog_periods=10**6, connect_timeout=WAIT)))

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return sc, thread, result


@pytest.mark.parametrize("bad", ["nan", "outside"])
def test_nan_or_outside_state_gets_zero_torque_and_stops(config, tmp_path, bad):
    robot = FakeRobot()
    sc, thread, result = _serve_in_thread(config, robot, tmp_path)
    robot.wait_hello()
    t = np.arange(10) * TS
    qd, dqd, _ = sc.reference.evaluate(t)
    for k in range(10):
        c = robot.exchange(k, t[k], qd[k] - 0.05, dqd[k])
        assert c.sequence == k and c.flags & pk.COMMAND_STOP == 0
        assert np.all(np.isfinite(c.tau)) and np.any(c.tau != 0)
    q_bad = np.array([np.nan, 0.0]) if bad == "nan" else np.array([0.0, -3.0])
    c = robot.exchange(10, 10 * TS, q_bad, [0.0, 0.0])
    assert c.sequence == 10 and c.flags & pk.COMMAND_STOP
    np.testing.assert_array_equal(c.tau, 0.0)
    thread.join(WAIT)
    assert not thread.is_alive()
    expected = "non-finite state" if bad == "nan" else "outside the envelope"
    assert expected in result["stop_reason"] and result["cycles"] == 10
    served = SimulationResult.load(tmp_path / "runs" / "paper_arm.npz")
    assert served.t.size == 10 and not served.success


def test_c_engine_gives_the_python_torques(config, tmp_path):
    export_c = pytest.importorskip("nsmc.deploy.export_c")
    try:
        export_c.find_compiler("cc")
    except Exception as exc:  # no C compiler on this machine
        pytest.skip(str(exc))
    torques = {}
    for engine in ("python", "c"):
        robot = FakeRobot()
        sc, thread, _ = _serve_in_thread(config, robot, tmp_path / engine, engine)
        robot.wait_hello()
        t = np.arange(50) * TS
        qd, dqd, _ = sc.reference.evaluate(t)
        torques[engine] = np.array([robot.exchange(k, t[k], qd[k] - 0.05, dqd[k]).tau
                                    for k in range(50)])
        robot.exchange(50, 50 * TS, [np.nan, 0.0], [0.0, 0.0])  # stops it
        thread.join(WAIT)
    scale = np.maximum(1.0, np.abs(torques["python"]))
    assert np.max(np.abs(torques["c"] - torques["python"]) / scale) <= 1e-12


def test_bad_addresses_and_options_are_one_line_exit_2(config, capsys):
    for argv in (["serve", str(config), "--robot", "nohost", "--duration", "1", "--out", "x"],
                 ["serve", str(config), "--robot", "127.0.0.1:70000", "--duration", "1",
                  "--out", "x"],
                 ["serve", str(config), "--robot", "127.0.0.1:5000", "--duration", "1",
                  "--out", "x", "--watchdog", "0"],
                 ["robot-sim", str(config), "--listen", "127.0.0.1:x"],
                 ["robot-sim", str(config), "--listen", "127.0.0.1:0", "--brake-after", "0"]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "is not allowed" in err[0], err


def test_no_robot_is_one_line_and_writes_nothing(config, tmp_path, capsys):
    out = tmp_path / "serve"
    code = main(["serve", str(config), "--robot", f"127.0.0.1:{_free_port()}", "--duration",
                 "1", "--out", str(out), "--connect-timeout", "0.3"])
    assert code == 1
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1 and "no state from the robot" in lines[0], lines
    assert not out.exists()
