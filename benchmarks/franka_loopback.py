"""NSMC on a Franka arm through libfranka, against franky-sim on loopback: the figures of
docs/deployment.md, "On a Franka arm".

    python benchmarks/franka_loopback.py --out results/franka [--duration 10] [--poses 5]

In one run, on a loopback address of its own (franky-sim's ports are fixed):

1. ``bare``: franky-sim and a pylibfranka loop that only answers each state with zero
   torque (2000 cycles): the rate the simulator gives with nothing else to do, the
   reference for the controller's rate below;
2. ``identify``: ``nsmc identify --robot franka://HOST --move-to-start`` against
   ``--from-model`` on the simulator's model (``write_sim_model``): b = (M^-1)_jj and
   the static torque per pose and joint;
3. ``serve``: ``nsmc serve --robot franka://HOST --move-to-start --mcap`` of the
   recommended NSMC sized from that identification on the quintic task (rt_stats.json),
   its final-second RMS tracking error per joint next to ``simulate()`` of the same
   config, and the MCAP file's topics and message counts read back with ``mcap``;
4. ``faults``: the simulator killed mid-run (time from the kill to serve's stop, its
   line), and serve killed mid-run (time to the simulator's robot idle, its drift
   over 0.5 s after);
5. ``gravity_residual``: what franky-sim leaves of gravity at the start pose (MuJoCo's
   gravity on its model less its Pinocchio compensation), which the plant omits.

Writes the runs into ``--out`` and ``franka_loopback.json`` there; prints a summary.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from nsmc.deploy import franky_sim as sim


def _config(folder: Path, duration: float, ident: str | None, name: str) -> Path:
    return sim.write_task(folder, duration, ident, name)


def _nsmc(*argv: str) -> tuple[int, str]:
    p = subprocess.run([sys.executable, "-m", "nsmc.cli", *argv], capture_output=True,
                       text=True, timeout=600)
    return p.returncode, (p.stdout + p.stderr).strip()


def bare(host: str, cycles: int = 2000) -> dict[str, Any]:
    import pylibfranka as fr

    r = fr.Robot(host, fr.RealtimeConfig.kIgnore)
    ctl = r.start_torque_control()
    tq = fr.Torques([0.0] * 7)
    t_robot = []
    t0 = time.perf_counter()
    for _ in range(cycles):
        s, _d = ctl.readOnce()
        t_robot.append(s.time.to_sec())
        ctl.writeOnce(tq)
    wall = time.perf_counter() - t0
    tq.motion_finished = True
    ctl.writeOnce(tq)
    steps = np.diff(np.round(np.asarray(t_robot) * 1000)).astype(int)
    return {"cycles": cycles, "wall_s": wall, "rate_hz": cycles / wall,
            "robot_time_s": float(t_robot[-1] - t_robot[0]),
            "states_skipped": int(np.sum(steps - 1))}


def faults(out: Path) -> dict[str, Any]:
    import pylibfranka as fr

    res: dict[str, Any] = {}
    # the simulator killed mid-run
    proc, host = sim.start(verbose=True)
    cfg = _config(out, 10.0, None, "fault")
    serve = subprocess.Popen([sys.executable, "-m", "nsmc.cli", "serve", str(cfg), "--robot",
                              f"franka://{host}", "--duration", "10", "--move-to-start",
                              "--out", str(out / "fault_sim_killed")],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert sim.wait_line(proc, sim.MOTION, 120)
    sim.drain(proc)
    time.sleep(2.0)
    proc.kill()
    t_kill = time.monotonic()
    stdout, _ = serve.communicate(timeout=60)
    res["sim_killed"] = {"stop_after_s": time.monotonic() - t_kill, "exit": serve.returncode,
                         "line": stdout.strip()}
    proc.wait()
    # serve killed mid-run
    proc, host = sim.start(verbose=True)
    serve = subprocess.Popen([sys.executable, "-m", "nsmc.cli", "serve", str(cfg), "--robot",
                              f"franka://{host}", "--duration", "10", "--move-to-start",
                              "--out", str(out / "fault_serve_killed")],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert sim.wait_line(proc, sim.MOTION, 120)  # the move to the start
    assert sim.wait_line(proc, sim.MOTION, 120)  # torque control
    sim.drain(proc)
    time.sleep(0.8)
    serve.kill()
    t_kill = time.monotonic()
    serve.wait()
    r = fr.Robot(host, fr.RealtimeConfig.kIgnore)
    s = r.read_once()
    t_idle = time.monotonic() - t_kill
    q0 = np.array(s.q)
    drift = 0.0
    for _ in range(5):
        time.sleep(0.1)
        s = r.read_once()
        drift = max(drift, float(np.abs(np.array(s.q) - q0).max()))
    res["serve_killed"] = {"idle_after_s": t_idle, "mode": str(s.robot_mode),
                           "drift_rad_over_0.5s": drift}
    del r
    proc.kill()
    proc.wait()
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--poses", type=int, default=5)
    ap.add_argument("--no-faults", action="store_true")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from nsmc.deploy.franka import gravity_residual
    from nsmc.deploy.mcap_log import read_mcap
    from nsmc.scenario.config import load_config
    from nsmc.sim import SimulationResult

    doc: dict[str, Any] = {"load_average_at_start": os.getloadavg()}
    proc, host = sim.start()
    sim.drain(proc)
    try:
        doc["bare"] = bare(host)
        cfg = _config(out, args.duration, None, "fr3")
        code, text = _nsmc("identify", str(cfg), "--robot", f"franka://{host}", "--out",
                           str(out / "ident.json"), "--poses", str(args.poses), "--quiet",
                           "--move-to-start")
        assert code == 0, text
        code, text = _nsmc("identify", str(cfg), "--from-model", "--out",
                           str(out / "ident_model.json"), "--poses", str(args.poses), "--quiet")
        assert code == 0, text
        a = json.loads((out / "ident.json").read_text())
        b = json.loads((out / "ident_model.json").read_text())
        b_exp = np.array([np.diag(x) for x in a["inverse_mass"]])
        b_mod = np.array([np.diag(x) for x in b["inverse_mass"]])
        doc["identify"] = {"b_experiment": b_exp.tolist(), "b_model": b_mod.tolist(),
                           "ratio": (b_exp / b_mod).tolist(),
                           "static_torque": a["static_torque"],
                           "friction_viscous": a["friction_viscous"],
                           "friction_coulomb": a["friction_coulomb"],
                           "model_friction_viscous": b["friction_viscous"],
                           "model_friction_coulomb": b["friction_coulomb"]}
        sized = _config(out, args.duration, "ident.json", "fr3_sized")
        code, text = _nsmc("serve", str(sized), "--robot", f"franka://{host}", "--duration",
                           str(args.duration), "--out", str(out / "serve"), "--mcap",
                           "--move-to-start")
        doc["serve_line"] = text
        stats = json.loads((out / "serve" / "rt_stats.json").read_text())
        doc["serve"] = {k: stats[k] for k in ("cycles", "measured_rate_hz", "deadline_misses",
                                              "lost_packets", "watchdog_trips", "latency_us",
                                              "compute_us", "robot", "stop_reason")}
        served = SimulationResult.load(out / "serve" / "runs" / "fr3_sized.npz")
        simulated = load_config(sized).simulate()
        w = (args.duration - 1.0, args.duration)

        def rms(r: SimulationResult) -> list[float]:
            m = (r.t >= w[0]) & (r.t < w[1])
            return np.sqrt(np.mean((r.q[m] - r.q_d[m]) ** 2, axis=0)).tolist()
        doc["tracking"] = {"window": w, "rms_served": rms(served), "rms_simulated": rms(simulated)}
        log = read_mcap(out / "serve" / "runs" / "fr3_sized.mcap")
        doc["mcap"] = {t: int(v["t"].size) for t, v in log["topics"].items()}
    finally:
        sim.stop(proc)
    doc["gravity_residual_at_start"] = gravity_residual(sim.START).tolist()
    if not args.no_faults:
        doc["faults"] = faults(out)
    (out / "franka_loopback.json").write_text(json.dumps(doc, indent=1))
    print(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
