"""``nsmc robot-sim CONFIG --listen HOST:PORT``: a plant of the project as a real-time
robot on UDP (:mod:`nsmc.deploy.packets`).

The robot is the clock. After a controller's HELLO it sends a state packet every Ts
(sequence k, robot time t_k = k Ts, the measured q and q' after the config's sensor
model) and integrates the plant between ticks with the plant's own ``advance`` in
``sim.substeps`` steps, the config's disturbance added and its plant change applied,
as the simulator does. Commands:

* with ``sim.delay = false`` the command answering state k is applied from the
  moment it arrives (its round-trip time after t_k, measured) until the next command;
  before it, the previous command is held, so the latency acts on the plant as it
  would on a robot whose drives apply a torque on arrival;
* with ``sim.delay = true`` it is applied from tick k+1 over the whole period (a
  robot that latches commands at its tick, as Franka's FCI and UR's RTDE do);
* a command that arrives after tick k+1 is *late*: counted, not applied (it answers
  an old state); a period with no command by its end is *missed* (the next state
  packet carries ``STATE_MISSED``); the round trip (state sent -> its command
  received, kernel arrival time) is logged for every command, late ones included;
* if this process itself wakes more than half a period after a tick (descheduled on
  a busy machine), the schedule restarts from that moment (counted as
  ``robot_overruns``) instead of sending a burst of states whose deadlines have
  passed, which a real robot's clock would not do;
* after ``brake_after`` missed periods in a row (counted from the first command that
  came in time: until then the controller is still entering its loop and zero torque
  is held), or a STOP command, the robot
  *brakes*: zero torque plus viscous damping (torque -D q', D = 0.1 s x tau_max per
  joint, 10 N m s/rad where tau_max is infinite), clipped to tau_max; its state
  packets carry ``STATE_BRAKING``. Braking latches until the run ends.

The run ends by itself: after ``duration`` s of robot time, ``hold_after_brake`` s
after braking began, when the plant diverges, or when no HELLO came within ``wait``
s (or on Ctrl-C / SIGTERM). Its last state packet carries ``STATE_END``. It then
writes, each file atomically, ``robot.npz`` (a :class:`~nsmc.sim.SimulationResult`:
the true q, q' at every tick, what it sent as q_meas, dq_meas, the torque in effect at
the end of each period as u, and in ``diagnostics`` the command received (NaN if
none), its round-trip time, braking and on-time flags, how late each tick was) and
``robot_stats.json``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..io import write_json
from ..scenario import Scenario
from ..sim import SimulationResult
from ..sim.loop import STATUS_OK, sense, state_status
from ..sim.simulator import joint_names
from .packets import (
    COMMAND_HELLO,
    COMMAND_STOP,
    STATE_BRAKING,
    STATE_END,
    STATE_MISSED,
    CommandBuffer,
    PacketError,
    StateBuffer,
    sequence_after,
)
from .realtime import fine_timer_slack, paused_gc
from .rt_stats import fraction, summary_us
from .udp_bridge import LinkCounters, open_socket, receive, wait_readable

#: seconds of damping per unit of torque limit: D = BRAKE_TIME * tau_max (N m s/rad)
BRAKE_TIME = 0.1
#: the damping where a joint has no torque limit, N m s/rad
BRAKE_DAMPING_UNLIMITED = 10.0
STOP_REASON = "the controller sent STOP"


@dataclass(frozen=True)
class RobotOptions:
    """How the simulated robot treats its controller.

    Parameters
    ----------
    brake_after : int
        Missed periods in a row after which the robot brakes.
    hold_after_brake : float
        Robot time it keeps running (braked, sending states) after braking began, s.
    wait : float
        Wall time it waits for a controller's HELLO, s.
    """

    brake_after: int = 2
    hold_after_brake: float = 0.5
    wait: float = 30.0

    def __post_init__(self) -> None:
        if not (isinstance(self.brake_after, int) and not isinstance(self.brake_after, bool)
                and self.brake_after >= 1):
            raise ConfigError("--brake-after", self.brake_after, "an integer >= 1 (periods)")
        for name, flag in (("hold_after_brake", "--hold-after-brake"), ("wait", "--wait")):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(flag, v, "a time >= 0 (s)")


def brake_damping(tau_max: np.ndarray) -> np.ndarray:
    """Damping D per joint, N m s/rad (see module doc)."""
    tau_max = np.asarray(tau_max, float)
    return np.where(np.isfinite(tau_max), BRAKE_TIME * tau_max, BRAKE_DAMPING_UNLIMITED)


class _Plant:
    """The plant in real time: its state and the integration of one period."""

    def __init__(self, sc: Scenario) -> None:
        opts = sc.options
        self.sc = sc
        self.plant = sc.plant
        self.m = int(sc.plant.n_joints)
        self.Ts = float(opts.Ts)
        self.substeps = int(opts.substeps)
        self.h = self.Ts / self.substeps
        self.disturbance = opts.disturbance
        self.saturate = bool(opts.saturate)
        self._set_limits(sc.plant)

    def _set_limits(self, plant: Any) -> None:
        self.tau_max = np.asarray(plant.tau_max, float)
        self.damping = brake_damping(self.tau_max)

    def change(self, plant: Any) -> None:
        self.plant = plant
        self._set_limits(plant)

    def clip(self, tau: np.ndarray, out: np.ndarray) -> np.ndarray:
        if self.saturate:
            np.clip(tau, -self.tau_max, self.tau_max, out=out)
        elif out is not tau:
            out[:] = tau
        return out

    def hold(self, x: np.ndarray, tau: np.ndarray, t0: float, span: float,
             braking: bool) -> None:
        """Integrate x = [q, q'] in place over [t0, t0 + span) with tau held (or the
        brake's damping torque), in steps of at most Ts / substeps."""
        if span <= 0.0:
            return
        m = self.m
        n = max(1, math.ceil(span / self.h - 1e-9))
        h = span / n
        q, dq = x[:m].copy(), x[m:].copy()
        advance = self.plant.advance
        for j in range(n):
            if braking:
                torque = np.clip(-self.damping * dq, -self.tau_max, self.tau_max)
            else:
                torque = tau
            if self.disturbance is not None:
                torque = torque + np.broadcast_to(
                    np.asarray(self.disturbance(t0 + j * h), float), (m,))
            q, dq = advance(q, dq, torque, h)
        x[:m] = q
        x[m:] = dq


def _initial_state(sc: Scenario) -> np.ndarray:
    """[q0, q0'] as the simulator starts the scenario: the reference at t = 0 minus the
    initial error."""
    qd0, dqd0, _ = sc.reference.evaluate(np.array([0.0]))
    q = qd0[0].copy()
    if sc.initial_error is not None:
        q = q - np.broadcast_to(np.asarray(sc.initial_error, float), q.shape)
    return np.concatenate([q, dqd0[0]])


def _noise(sc: Scenario, N: int, m: int) -> np.ndarray:
    """The sensor noise of every sample, as the simulator draws it."""
    opts = sc.options
    if opts.noise_q == 0.0 and opts.noise_dq == 0.0:
        return np.zeros((1, 2 * m))
    z = np.random.default_rng(opts.noise_seed).standard_normal((N, 2 * m))
    z[:, :m] *= opts.noise_q
    z[:, m:] *= opts.noise_dq
    return z


def run_robot(sc: Scenario, listen: tuple[str, int], duration: float, out_dir: str | Path,
              options: RobotOptions | None = None, on_ready: Any = None,
              on_contact: Any = None) -> dict[str, Any]:
    """Run ``sc``'s plant as a real-time robot on UDP at ``listen``; write ``robot.npz``
    and ``robot_stats.json`` into ``out_dir``; return the stats.

    ``on_ready(address)`` is called with the bound address once the robot waits for a
    controller (port 0 binds any free port), ``on_contact(address)`` with the
    controller's when its HELLO came, just before the clock starts.
    """
    opts = options or RobotOptions()
    so = sc.options
    m = int(sc.plant.n_joints)
    Ts = float(so.Ts)
    if not (isinstance(duration, int | float) and math.isfinite(duration)
            and duration >= Ts):
        raise ConfigError("--duration", duration, f"a duration >= Ts = {Ts} s")
    N = int(round(duration / Ts))
    plant = _Plant(sc)
    k_change = N + 1
    if so.change_time is not None:
        k_change = int(math.ceil(so.change_time / Ts - 1e-9))
    noise = _noise(sc, N + 1, m)
    use_noise = noise.shape[0] > 1
    quant, vel_mode, lev_L = so.quant_step, so.velocity_mode, so.levant_bounds(m)
    x = _initial_state(sc)
    qm_prev = np.zeros(m)
    est = np.zeros(2 * m)
    state = StateBuffer(m)
    cmd = CommandBuffer(m)
    counters = LinkCounters()

    rows = N + 1
    log = {k: np.zeros((rows, m)) for k in ("q", "dq", "q_meas", "dq_meas", "u")}
    u_cmd = np.full((rows, m), np.nan)
    rtt_ns = np.full(rows, -1, dtype=np.int64)  # state sent -> its command received
    sent_at = np.zeros(rows, dtype=np.int64)
    on_time = np.zeros(rows, dtype=bool)
    braked = np.zeros(rows, dtype=bool)
    tick_late_ns = np.zeros(rows, dtype=np.int64)
    held = np.zeros(m)  # the command in effect
    pending = np.zeros(m)  # with delay: the command applied from the next tick
    fresh = np.zeros(m)
    late = missed = in_row = overruns = 0
    answering = False  # a command has come in time
    missed_last = False  # period k - 1 had no command in time (STATE_MISSED)
    braking = False
    k_brake: int | None = None
    brake_reason = ""
    reason = ""
    # warm the compiled parts before the clock starts
    sense(0, x.copy(), m, quant, vel_mode, Ts, noise[0], use_noise, np.zeros(m),
          np.zeros(m), np.zeros(m), lev_L, np.zeros(2 * m))
    sc.plant.advance(x[:m].copy(), x[m:].copy(), np.zeros(m), plant.h)
    state_status(x, so.max_position, so.max_velocity)

    sock = open_socket(listen)
    address = sock.getsockname()
    fine_timer_slack()
    k = 0
    started = False
    try:
        with paused_gc():  # before contact: the first collection takes milliseconds
            if on_ready is not None:
                on_ready(address)
            peer = _wait_hello(sock, cmd, counters, opts.wait)
            if peer is None:
                reason = f"no controller said HELLO within {opts.wait:g} s"
                N = 0
            elif on_contact is not None:
                on_contact(peer)
            start = time.perf_counter_ns()
            started = peer is not None
            to_wall_ns = time.time_ns() - time.perf_counter_ns()
            period_ns = int(round(Ts * 1e9))
            while True:
                t_k = k * Ts
                if k == k_change:
                    plant.change(so.change_plant)
                sense(k, x, m, quant, vel_mode, Ts, noise[k if use_noise else 0], use_noise,
                      qm_prev, state.q, state.dq, lev_L, est)
                end = (k >= N or state_status(x, so.max_position, so.max_velocity)
                       != STATUS_OK or (k_brake is not None
                                        and (k - k_brake) * Ts >= opts.hold_after_brake - 1e-9))
                if k < rows:
                    log["q"][k] = x[:m]
                    log["dq"][k] = x[m:]
                    log["q_meas"][k] = state.q
                    log["dq_meas"][k] = state.dq
                flags = ((STATE_BRAKING if braking else 0) | (STATE_END if end else 0)
                         | (STATE_MISSED if missed_last else 0))
                packet = state.pack(k, t_k, flags)
                late_ns = time.perf_counter_ns() - (start + k * period_ns)
                tick_late_ns[min(k, rows - 1)] = late_ns
                if late_ns > period_ns // 2:
                    # this process, not the controller, ran late (descheduled): a real
                    # robot keeps its clock, so the schedule restarts from now instead
                    # of sending a burst of states whose deadlines have passed
                    start += late_ns
                    overruns += 1
                # read before sending: on loopback the answer can arrive before sendto
                # returns to this process
                sent_at[min(k, rows - 1)] = time.time_ns()
                if peer is not None:
                    sock.sendto(packet, peer)
                if end:
                    if not reason:
                        reason = _end_reason(k, N, k_brake, x, so, brake_reason)
                    break
                # wait for the command answering state k until tick k + 1
                tick_next = start + (k + 1) * period_ns
                deadline_ns = tick_next + to_wall_ns  # on the arrival times' clock
                got = False
                integrated = False
                while True:
                    # after the tick, what is already waiting is read too: its arrival
                    # time says whether it was in time
                    remaining = (tick_next - time.perf_counter_ns()) / 1e9
                    if not wait_readable(sock, remaining):
                        break
                    try:
                        n, addr, arrival = receive(sock, cmd.buffer)
                    except (BlockingIOError, ConnectionRefusedError):  # the latter: the
                        continue  # controller's port closed
                    try:
                        cmd.parse(n)
                    except PacketError as exc:
                        counters.bad[exc.reason] += 1
                        continue
                    if addr != peer:
                        counters.bad["source"] += 1
                        continue
                    if cmd.flags & COMMAND_HELLO:
                        continue  # a repeated HELLO
                    ahead = sequence_after(cmd.sequence, k)
                    if ahead > 0:
                        counters.bad["sequence"] += 1
                        continue
                    counters.received += 1
                    if cmd.flags & COMMAND_STOP and not braking:  # whatever it answers
                        braking, k_brake, brake_reason = True, k, STOP_REASON
                    answered = k + ahead
                    if 0 <= answered < rows and rtt_ns[answered] < 0:  # late ones too
                        rtt_ns[answered] = arrival - sent_at[answered]
                    if ahead < 0 or arrival > deadline_ns:  # answers an old state, or
                        late += 1  # came after its tick
                        continue
                    if got:  # a duplicate
                        continue
                    got = True
                    on_time[k] = True
                    u_cmd[k] = cmd.tau
                    if braking:
                        continue
                    plant.clip(cmd.tau, fresh)
                    if so.delay:
                        pending[:] = fresh
                    else:  # the previous command until it arrived, then this one
                        delta = min(max(rtt_ns[k] / 1e9, 0.0), Ts)
                        plant.hold(x, held, t_k, delta, False)
                        plant.hold(x, fresh, t_k + delta, Ts - delta, False)
                        held[:] = fresh
                        integrated = True
                missed_last = not got
                if got:
                    in_row = 0
                    answering = True
                else:
                    missed += 1
                    # braking protects against a controller that stops answering; before
                    # its first command (it is still entering its loop) zero torque holds
                    if answering:
                        in_row += 1
                if not integrated:
                    plant.hold(x, held, t_k, Ts, braking)
                log["u"][k] = 0.0 if braking else held
                braked[k] = braking
                if so.delay and got and not braking:
                    held[:] = pending
                if not braking and in_row >= opts.brake_after:
                    braking, k_brake = True, k + 1
                    brake_reason = f"{in_row} periods without a command"
                    held[:] = 0.0
                k += 1
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM through the command: keep the log
        reason = "interrupted"
    finally:
        sock.close()
    n_log = min(k + 1, rows) if started and N > 0 else 0
    stats = _stats(sc, duration, N, n_log, reason, counters, late, missed, on_time, rtt_ns,
                   tick_late_ns, overruns, k_brake, brake_reason, address)
    result = _result(sc, n_log, log, u_cmd, rtt_ns, on_time, braked, tick_late_ns, x, reason,
                     stats)
    out = Path(out_dir)
    result.save(out / "robot.npz")
    write_json(out / "robot_stats.json", stats)
    return stats


def _wait_hello(sock: Any, cmd: CommandBuffer, counters: LinkCounters,
                wait: float) -> tuple[str, int] | None:
    """The address of the first controller that sends HELLO within ``wait`` s."""
    deadline = time.monotonic() + wait
    while (remaining := deadline - time.monotonic()) > 0:
        if not wait_readable(sock, remaining):
            return None
        try:
            n, addr, _ = receive(sock, cmd.buffer)
        except (BlockingIOError, ConnectionRefusedError):
            continue
        try:
            cmd.parse(n)
        except PacketError as exc:
            counters.bad[exc.reason] += 1
            continue
        if cmd.flags & COMMAND_HELLO:
            return addr
    return None


def _end_reason(k: int, N: int, k_brake: int | None, x: np.ndarray, so: Any,
                brake_reason: str) -> str:
    if state_status(x, so.max_position, so.max_velocity) != STATUS_OK:
        return (f"the plant diverged at t = {k * so.Ts:.4f} s (non-finite state or beyond "
                f"|q| <= {so.max_position} rad, |q'| <= {so.max_velocity} rad/s)")
    if k_brake is not None:
        return f"braked at t = {k_brake * so.Ts:.4f} s ({brake_reason})"
    return "duration reached"


def _stats(sc: Scenario, duration: float, N: int, n_log: int, reason: str,
           counters: LinkCounters, late: int, missed: int, on_time: np.ndarray,
           rtt_ns: np.ndarray, tick_late_ns: np.ndarray, overruns: int,
           k_brake: int | None, brake_reason: str, address: Any) -> dict[str, Any]:
    periods = max(n_log - 1, 0)  # the last tick sends the end state only
    rtt = rtt_ns[:periods][rtt_ns[:periods] >= 0]
    return {
        "role": "robot", "config": sc.name, "address": f"{address[0]}:{address[1]}",
        "rate_hz": 1.0 / sc.options.Ts, "Ts": sc.options.Ts, "duration": duration,
        "periods": periods, "commands_on_time": int(on_time[:periods].sum()),
        "missed_periods": missed, "missed_fraction": fraction(missed, periods),
        "late_commands": late,
        # a command that never came is a missed period: no lost count on this side
        **{k: v for k, v in counters.to_dict().items() if k != "lost_packets"},
        "braked": k_brake is not None,
        "brake_t": None if k_brake is None else k_brake * sc.options.Ts,
        "brake_reason": brake_reason,
        "rtt_us": summary_us(rtt), "tick_late_us": summary_us(tick_late_ns[:n_log]),
        "robot_overruns": overruns,
        "delay": bool(sc.options.delay),
        "stop_reason": reason,
        # a run that ended as planned: its duration, or braking on the controller's STOP
        "clean": reason == "duration reached" or brake_reason == STOP_REASON,
    }


def _result(sc: Scenario, n: int, log: dict[str, np.ndarray], u_cmd: np.ndarray,
            rtt_ns: np.ndarray, on_time: np.ndarray, braked: np.ndarray,
            tick_late_ns: np.ndarray, x: np.ndarray, reason: str,
            stats: dict[str, Any]) -> SimulationResult:
    Ts = sc.options.Ts
    t = np.arange(n) * Ts
    qd, dqd, ddqd = (np.ascontiguousarray(a) for a in sc.reference.evaluate(t)) if n else (
        np.zeros((0, log["q"].shape[1])),) * 3
    params = {"Ts": Ts, "duration": stats["duration"], "t0": 0.0, "seed": sc.seed,
              "engine": "robot-sim", "joint_names": list(joint_names(sc.plant)),
              "plant": type(sc.plant).__name__,
              "controller": {"name": "remote", "kind": "remote", "class": "remote",
                             "capabilities": {"needs_model": False, "sliding_variable": False,
                                              "equivalent_control": False, "learns": False},
                             "params": {}},
              "reference": sc.reference.to_dict(), "options": sc.options.to_dict(),
              "robot_stats": stats}
    ok = bool(stats["clean"])
    rtt_us = np.where(rtt_ns[:n] >= 0, rtt_ns[:n] / 1e3, np.nan)
    return SimulationResult(
        t=t, q=log["q"][:n], dq=log["dq"][:n], q_d=qd, dq_d=dqd, ddq_d=ddqd, u=log["u"][:n],
        q_meas=log["q_meas"][:n], dq_meas=log["dq_meas"][:n],
        diagnostics={"u_cmd": u_cmd[:n], "rtt_us": rtt_us, "on_time": on_time[:n],
                     "braking": braked[:n], "tick_late_us": tick_late_ns[:n] / 1e3},
        x_final=x.copy(), success=ok, message="" if ok else reason, params=params)


DESCRIPTION = """\
A config's plant as a real-time robot on UDP (packet format: docs/deployment.md).

After a controller's HELLO the robot sends its state every Ts (sim.Ts of the config)
and integrates the plant between ticks with the config's substeps, disturbance and
plant change. A command is applied on arrival (sim.delay = false) or from the next
tick (sim.delay = true); one that comes after the next tick is late and not applied.
After --brake-after missed periods in a row, or a STOP command, the robot brakes (zero
torque plus damping) until the end. It stops by itself after --duration s of robot
time, --hold-after-brake s after braking, or when no controller came within --wait s,
and writes robot.npz (its log, in the result format) and robot_stats.json.

Exit status: 0 for a run that ended as planned (its duration, or the controller's
STOP); 1 if it braked on missed commands, diverged or saw no controller; 2 for bad
input.
"""
