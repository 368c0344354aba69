"""The Franka back end (nsmc.deploy.franka) against franky-sim, a MuJoCo FR3 speaking
libfranka's network protocol, on loopback.

Contract checked here:

* ``nsmc identify --robot franka://HOST`` runs the identification experiment through
  pylibfranka's torque loop: per pose, b = (M^-1)_jj within 0.6 - 1.2x of the same
  quantity read off the simulator's model (``write_sim_model``, ``--from-model``), and
  a static torque below 5 % of tau_max on every joint (the robot compensates gravity);
* ``nsmc serve --robot franka://HOST`` with the controller sized from that
  identification tracks the paper-style quintic on the 7 joints within 2x of
  ``simulate()`` on the same model, writes ``rt_stats.json`` with libfranka's command
  success rate, the run, and (``--mcap``) an MCAP file whose arrays equal the run's;
  afterwards the robot is idle with no error (the torque motion was ended);
* bad addresses and a robot that is not there: one line, exit 2 / exit 1;
* (slow) ``--engine c`` tracks as well; the simulator killed mid-run: serve stops on
  libfranka's receive timeout within 3 s, one line, log kept; serve killed: the
  simulator's robot holds its pose.

The machine may be loaded, so assertions are about behaviour (counts, flags, order of
events, tracking), not about how fast anything ran; the fault tests print their stop
times.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pylibfranka", reason="the franka extra (pip install nsmc[franka])")
pytest.importorskip("franky_sim", reason="the franka extra (pip install nsmc[franka])")

from nsmc.cli import main  # noqa: E402
from nsmc.deploy import franky_sim as sim  # noqa: E402
from nsmc.deploy.franka import FR3_TAU_MAX  # noqa: E402
from nsmc.deploy.mcap_log import read_mcap  # noqa: E402
from nsmc.scenario.config import load_config  # noqa: E402
from nsmc.sim import SimulationResult  # noqa: E402

#: (poses identified, seconds served): the default run, and the full one (slow)
RUNS = [pytest.param(1, 2.0, marks=pytest.mark.long, id="1pose-2s"),
        pytest.param(5, 10.0, marks=pytest.mark.slow, id="5poses-10s")]
WAIT = 60.0  # s: the longest the simulator may take to start


def _config(folder: Path, duration: float = 2.0, ident: str | None = None) -> Path:
    return sim.write_task(folder, duration, ident, "fr3_sized" if ident else "fr3")


@pytest.fixture(scope="module")
def franka_sim():
    proc, host = sim.start(timeout=WAIT)
    sim.drain(proc)
    yield host
    sim.stop(proc)


def _rms(r: SimulationResult, window: tuple[float, float]) -> np.ndarray:
    w = (r.t >= window[0]) & (r.t < window[1])
    return np.sqrt(np.mean((r.q[w] - r.q_d[w]) ** 2, axis=0))


@pytest.mark.parametrize("poses, duration", RUNS)
def test_identify_then_serve_on_the_franka_simulator(franka_sim, tmp_path, capsys, poses,
                                                     duration):
    import pylibfranka

    robot = f"franka://{franka_sim}"
    window = (duration - 1.0, duration)
    cfg = _config(tmp_path, duration)
    # identification through libfranka's torque loop, against the simulator's model
    assert main(["identify", str(cfg), "--robot", robot, "--out", str(tmp_path / "ident.json"),
                 "--poses", str(poses), "--quiet", "--move-to-start"]) == 0
    assert main(["identify", str(cfg), "--from-model", "--out", str(tmp_path / "model.json"),
                 "--poses", str(poses), "--quiet"]) == 0
    ident = json.loads((tmp_path / "ident.json").read_text())
    model = json.loads((tmp_path / "model.json").read_text())
    b = np.array([np.diag(a) for a in ident["inverse_mass"]])
    b_model = np.array([np.diag(a) for a in model["inverse_mass"]])
    ratio = b / b_model
    print("identified b / model b per pose:", np.round(ratio, 3).tolist())
    assert np.all((ratio > 0.6) & (ratio < 1.2)), ratio
    static = np.abs(np.array(ident["static_torque"]))
    print("identified static torque (N m):", np.round(static, 3).tolist())
    assert np.all(static < 0.05 * np.asarray(FR3_TAU_MAX)), static

    # serve, sized from the identification
    sized = _config(tmp_path, duration, ident="ident.json")
    out = tmp_path / "serve"
    capsys.readouterr()
    code = main(["serve", str(sized), "--robot", robot, "--duration", str(duration),
                 "--out", str(out), "--mcap", "--move-to-start"])
    line = capsys.readouterr().out.strip().splitlines()
    assert code == 0, line
    assert len(line) == 1 and "stopped: duration reached" in line[0], line
    stats = json.loads((out / "rt_stats.json").read_text())
    print("rt_stats:", {k: stats[k] for k in ("cycles", "measured_rate_hz", "deadline_misses",
                                               "lost_packets", "latency_us", "robot")})
    assert stats["rate_hz"] == 1000.0
    # cycles answered + states the runner did not read in time = the robot's periods
    assert stats["cycles"] + stats["robot"]["states_skipped"] >= duration * 1000 - 2
    assert stats["cycles"] >= 0.8 * duration * 1000
    rate = stats["robot"]["control_command_success_rate"]
    assert 0.0 <= rate["min"] <= rate["median"] <= 1.0
    assert stats["robot"]["robot_error"] is None
    for key in ("p50", "p99", "p999", "max"):
        assert stats["latency_us"][key] > 0
    served = SimulationResult.load(out / "runs" / "fr3_sized.npz")
    simulated = load_config(sized).simulate()
    rms_served, rms_sim = _rms(served, window), _rms(simulated, window)
    print("final-window RMS served:", np.round(rms_served, 5).tolist())
    print("final-window RMS simulated:", np.round(rms_sim, 5).tolist())
    assert np.all(rms_served <= 2.0 * rms_sim + 1e-4), (rms_served, rms_sim)
    assert np.all(rms_served < 0.02)

    # the MCAP log holds the run
    log = read_mcap(out / "runs" / "fr3_sized.mcap")
    states = log["topics"]["/joint_states"]
    assert states["name"] == [f"fr3_joint{i}" for i in range(1, 8)]
    assert np.array_equal(states["position"], served.q_meas)
    assert np.array_equal(log["topics"]["/joint_commands"]["effort"], served.u)
    assert {t: v["t"].size for t, v in log["topics"].items()} == dict.fromkeys(
        ["/joint_states", "/joint_reference", "/joint_commands", "/controller/diagnostics"],
        stats["cycles"])

    # a clean stop: the torque motion ended, the robot idle, no error
    r = pylibfranka.Robot(franka_sim, pylibfranka.RealtimeConfig.kIgnore)
    s = r.read_once()
    assert s.robot_mode != pylibfranka.RobotMode.Move and not s.current_errors
    del r


def test_bad_franka_addresses_are_one_line_exit_2(tmp_path, capsys):
    cfg = _config(tmp_path)
    for address in ("franka://", "franka://127.0.0.1:1337", "franka:/x"):
        assert main(["serve", str(cfg), "--robot", address, "--duration", "1", "--out",
                     str(tmp_path / "o")]) == 2, address
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--robot" in err[0] and "franka://HOST" in err[0], err
    bad = tmp_path / "bad.toml"
    bad.write_text(cfg.read_text().replace("Ts = 0.001", "Ts = 0.002"))
    assert main(["serve", str(bad), "--robot", "franka://127.0.0.1", "--duration", "1",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sim.Ts" in err[0], err
    assert not (tmp_path / "o").exists()


def test_no_franka_robot_is_one_line_and_writes_nothing(tmp_path, capsys):
    cfg = _config(tmp_path)
    out = tmp_path / "serve"
    # a loopback address where nothing listens: libfranka's connect is refused
    code = main(["serve", str(cfg), "--robot", "franka://127.0.0.254", "--duration", "1",
                 "--out", str(out)])
    lines = capsys.readouterr().out.strip().splitlines()
    assert code == 1 and len(lines) == 1 and "no Franka robot at 127.0.0.254" in lines[0], lines
    assert not out.exists()


@pytest.mark.slow
def test_simulator_killed_serve_stops_on_the_libfranka_timeout(tmp_path, capsys):
    proc, host = sim.start(verbose=True, timeout=WAIT)
    try:
        cfg = _config(tmp_path, duration=10.0)
        out = tmp_path / "serve"
        killed: list[float] = []

        def kill_when_moving() -> None:
            if sim.wait_line(proc, sim.MOTION, WAIT) is not None:
                time.sleep(1.0)
                proc.kill()
                killed.append(time.monotonic())
        th = threading.Thread(target=kill_when_moving, daemon=True)
        th.start()
        code = main(["serve", str(cfg), "--robot", f"franka://{host}", "--duration", "10",
                     "--out", str(out), "--move-to-start"])
        stopped = time.monotonic()
        th.join(5)
        lines = capsys.readouterr().out.strip().splitlines()
        assert killed, "the simulator was not killed"
        print(f"serve stopped {stopped - killed[0]:.3f} s after the simulator was killed")
        assert code == 1 and len(lines) == 1 and "watchdog" in lines[0], lines
        assert stopped - killed[0] < 3.0
        stats = json.loads((out / "rt_stats.json").read_text())
        assert stats["watchdog_trips"] == 1 and stats["cycles"] > 0
        # libfranka's own words for the lost link
        print("robot error:", stats["robot"]["robot_error"])
        assert stats["robot"]["robot_error"]
        run = SimulationResult.load(out / "runs" / "fr3.npz")
        assert run.t.size == stats["cycles"] and not run.success
    finally:
        proc.kill()
        proc.wait()


@pytest.mark.slow
def test_serve_killed_the_simulated_robot_holds_its_pose(tmp_path):
    import pylibfranka

    proc, host = sim.start(verbose=True, timeout=WAIT)
    serve = None
    try:
        cfg = _config(tmp_path, duration=20.0)
        argv = ["serve", str(cfg), "--robot", f"franka://{host}", "--duration", "20", "--out",
                str(tmp_path / "serve"), "--move-to-start"]
        serve = subprocess.Popen([sys.executable, "-m", "nsmc.cli", *argv],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert sim.wait_line(proc, sim.MOTION, 3 * WAIT) is not None
        sim.drain(proc)
        time.sleep(0.8)  # mid-move: the quintic runs from 0 to 1 s
        serve.kill()
        t_kill = time.monotonic()
        serve.wait()
        r = pylibfranka.Robot(host, pylibfranka.RealtimeConfig.kIgnore)
        s = r.read_once()
        t_idle = time.monotonic()
        assert s.robot_mode != pylibfranka.RobotMode.Move
        q0 = np.array(s.q)
        drift = 0.0
        for _ in range(5):  # held over the next 0.5 s
            time.sleep(0.1)
            s = r.read_once()
            drift = max(drift, float(np.abs(np.array(s.q) - q0).max()))
        print(f"the simulator's robot idle {t_idle - t_kill:.3f} s after serve was killed; "
              f"moved at most {drift:.2e} rad over the next 0.5 s, "
              f"|dq| max {np.abs(np.array(s.dq)).max():.2e} rad/s at the end")
        assert s.robot_mode != pylibfranka.RobotMode.Move and drift < 0.01
        del r
    finally:
        if serve is not None and serve.poll() is None:
            serve.kill()
        proc.kill()
        proc.wait()


@pytest.mark.slow
def test_c_engine_serves_the_franka_simulator(franka_sim, tmp_path, capsys):
    import shutil

    if shutil.which("cc") is None:
        pytest.skip("no C compiler (cc)")
    cfg = _config(tmp_path)
    out = tmp_path / "serve_c"
    code = main(["serve", str(cfg), "--robot", f"franka://{franka_sim}", "--duration", "2",
                 "--out", str(out), "--engine", "c", "--move-to-start"])
    line = capsys.readouterr().out.strip().splitlines()
    assert code == 0 and "duration reached" in line[-1], line
    stats = json.loads((out / "rt_stats.json").read_text())
    assert stats["engine"] == "c" and stats["robot"]["robot_error"] is None
    served = SimulationResult.load(out / "runs" / "fr3.npz")
    simulated = load_config(cfg).simulate()
    assert np.all(_rms(served, (1.0, 2.0)) <= 2.0 * _rms(simulated, (1.0, 2.0)) + 1e-4)
