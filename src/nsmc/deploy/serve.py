"""``nsmc serve CONFIG --robot HOST:PORT``: the config's controller at the robot's rate.

Each state packet from the robot (:class:`~nsmc.deploy.interface.RobotInterface`; the
UDP bridge here) is answered with one command: the controller's step on the measured
q, q' and the reference evaluated at the *robot's* time, clamped to the plant's
torque limits. The loop allocates no arrays (buffers, the reference on the robot's
sample grid and the records are prepared before it; a robot time off that grid is
evaluated on the spot), and the garbage collector is paused inside it.

It stops, sending zero torque with the STOP flag where the robot may still listen, on
the first of:

* the robot time reaching the run's end (``duration`` after the first state): the one
  clean stop, exit status 0;
* a non-finite state, or a state outside the envelope: q within the reference's range
  (over the run and at least one period) widened by ``position_margin`` rad,
  |q'| <= ``velocity_limit`` rad/s (default twice the reference's peak speed plus
  1 rad/s); a non-finite torque from the controller;
* the watchdog: no valid state for ``watchdog_periods`` periods (the robot gone);
* the robot braking or ending its run; an interrupt (Ctrl-C, SIGTERM).

Malformed packets (size, magic, version, joint count, an old sequence number, another
sender) are counted and ignored; skipped sequence numbers are lost packets. A cycle
misses its deadline when its command leaves more than one period Ts after the state
arrived (kernel arrival time where available: time waited in the socket counts).

It writes, each file atomically, ``runs/<name>.npz`` in the project's result format
(t = robot time; q, q' = the measured state, which is all the controller has; u = the
torque sent, u_cmd the controller's before clamping; the controller's diagnostics),
``metrics.json``, ``metrics.csv`` and ``report.md`` through the experiment pipeline's
formatters, and ``rt_stats.json`` (rate_hz, cycles, deadline_misses, lost_packets,
bad_packets, watchdog_trips, latency_us and compute_us with p50/p99/p999/max, the stop
reason).
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..compiled import kernel
from ..controllers.base import n_diag, split_diagnostics
from ..errors import ConfigError
from ..io import atomic_write_text, to_jsonable, write_json
from ..report import metrics_csv, metrics_json, report_markdown
from ..scenario import Scenario
from ..scenario.document import Experiment, document
from ..sim import SimulationResult
from ..sim.simulator import joint_names
from .interface import RobotInterface
from .packets import COMMAND_CLAMPED, COMMAND_STOP, STATE_BRAKING, STATE_END
from .realtime import fine_timer_slack, paused_gc
from .rt_stats import describe_stats, fraction, summary_us

ENGINES = ("python", "c")
DURATION_REACHED = "duration reached"

STATE_OK = 0
STATE_NONFINITE = 1
STATE_OUTSIDE = 2


@kernel
def check_state(q, dq, q_low, q_high, dq_limit):
    """STATE_OK, STATE_NONFINITE or STATE_OUTSIDE (the envelope) for a measured state."""
    m = q.shape[0]
    for i in range(m):
        if not (math.isfinite(q[i]) and math.isfinite(dq[i])):
            return STATE_NONFINITE
    for i in range(m):
        if q[i] < q_low[i] or q[i] > q_high[i] or abs(dq[i]) > dq_limit[i]:
            return STATE_OUTSIDE
    return STATE_OK


@kernel
def clamp_torque(tau, tau_max, out):
    """out = tau clipped to +-tau_max; -1 if tau is not finite (out zero), else the
    number of joints clamped."""
    m = tau.shape[0]
    clamped = 0
    for i in range(m):
        v = tau[i]
        if not math.isfinite(v):
            for j in range(m):
                out[j] = 0.0
            return -1
        lim = tau_max[i]
        if v > lim:
            v = lim
            clamped += 1
        elif v < -lim:
            v = -lim
            clamped += 1
        out[i] = v
    return clamped


@kernel
def record_cycle(n, t, q, dq, qd, dqd, ddqd, u, tau, diag, out_t, out_q, out_dq, out_qd,
                 out_dqd, out_ddqd, out_u, out_ucmd, out_diag):
    """Store cycle n in the preallocated records."""
    out_t[n] = t
    for i in range(q.shape[0]):
        out_q[n, i] = q[i]
        out_dq[n, i] = dq[i]
        out_qd[n, i] = qd[i]
        out_dqd[n, i] = dqd[i]
        out_ddqd[n, i] = ddqd[i]
        out_u[n, i] = u[i]
        out_ucmd[n, i] = tau[i]
    for j in range(diag.shape[0]):
        out_diag[n, j] = diag[j]


@dataclass(frozen=True)
class ServeOptions:
    """How the runner guards the robot.

    Parameters
    ----------
    engine : {"python", "c"}
        The controller's step: ``Controller.step``, or its exported C step
        (``nsmc.deploy.export_c.load_compiled``).
    watchdog_periods : int
        Periods without a valid state after which the runner stops.
    position_margin : float
        How far q may leave the reference's range (per joint), rad.
    velocity_limit : float or None
        Bound on |q'|, rad/s (None: twice the reference's peak speed plus 1 rad/s).
    connect_timeout : float
        Wall time to wait for the robot's first state, s.
    mcap : bool
        Also write the run as MCAP (``runs/<name>.mcap``, :mod:`nsmc.deploy.mcap_log`).
    """

    engine: str = "python"
    watchdog_periods: int = 3
    position_margin: float = 0.5
    velocity_limit: float | None = None
    connect_timeout: float = 30.0
    mcap: bool = False

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise ConfigError("--engine", self.engine, f"one of {ENGINES}")
        if not (isinstance(self.watchdog_periods, int)
                and not isinstance(self.watchdog_periods, bool) and self.watchdog_periods >= 1):
            raise ConfigError("--watchdog", self.watchdog_periods, "an integer >= 1 (periods)")
        if not (_real(self.position_margin) and self.position_margin >= 0):
            raise ConfigError("--position-margin", self.position_margin, "a margin >= 0 (rad)")
        if self.velocity_limit is not None and not (
                _real(self.velocity_limit) and self.velocity_limit > 0):
            raise ConfigError("--velocity-limit", self.velocity_limit, "a speed > 0 (rad/s)")
        if not (_real(self.connect_timeout) and self.connect_timeout > 0):
            raise ConfigError("--connect-timeout", self.connect_timeout, "a time > 0 (s)")


def _real(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


class _PythonStep:
    """Controller.step with the controller's own diagnostics."""

    def __init__(self, controller: Any, seed: int) -> None:
        self.controller = controller
        self.seed = seed
        self.diag = np.zeros(n_diag(int(controller.n_joints)))
        self.capabilities = controller.capabilities.to_dict()

    def reset(self) -> None:
        self.controller.reset(self.seed)
        self.diag = self.controller.diagnostics_buffer

    def step(self, t: float, q: np.ndarray, dq: np.ndarray, qd: np.ndarray,
             dqd: np.ndarray, ddqd: np.ndarray) -> np.ndarray:
        return self.controller.step(t, q, dq, qd, dqd, ddqd)


class _CStep:
    """The exported C step, with the export's diagnostics where it has them (else
    zeros, and the result's capabilities say there are none)."""

    def __init__(self, controller: Any, seed: int, work_dir: Path) -> None:
        try:
            export_c = importlib.import_module("nsmc.deploy.export_c")
        except ModuleNotFoundError as exc:
            if exc.name != "nsmc.deploy.export_c":
                raise
            raise ConfigError("--engine", "c", "python (the C export, nsmc.deploy.export_c, "
                                               "is not part of this build)") from None
        self.compiled = export_c.load_compiled(controller, work_dir, seed=seed)
        m = int(controller.n_joints)
        self.tau = np.zeros(m)
        self.capabilities = controller.capabilities.to_dict()
        diag = getattr(self.compiled, "diagnostics_buffer", None)
        if diag is None:
            diag = np.zeros(n_diag(m))
            self.capabilities.update(sliding_variable=False, equivalent_control=False)
        self.diag = diag

    def reset(self) -> None:
        self.compiled.reset()

    def step(self, t: float, q: np.ndarray, dq: np.ndarray, qd: np.ndarray,
             dqd: np.ndarray, ddqd: np.ndarray) -> np.ndarray:
        self.compiled.step(t, q, dq, qd, dqd, ddqd, self.tau)
        return self.tau


def _envelope(reference: Any, duration: float, Ts: float, options: ServeOptions,
              robot: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q low, q high, |q'| bound) per joint from the reference over the run and at
    least one of its periods (a run shorter than a period may see only a dwell),
    within the robot's own joint limits where it states them (``q_min``, ``q_max``,
    ``dq_max``)."""
    period = float(getattr(reference, "period", math.inf))
    span = max(duration, period if math.isfinite(period) else 0.0)
    t = np.arange(int(math.ceil(span / Ts)) + 1) * Ts
    qd, dqd, _ = (np.asarray(a, float) for a in reference.evaluate(t))
    low = qd.min(axis=0) - options.position_margin
    high = qd.max(axis=0) + options.position_margin
    vmax = (2.0 * np.abs(dqd).max(axis=0) + 1.0 if options.velocity_limit is None
            else np.full(qd.shape[1], float(options.velocity_limit)))
    for name, bound, pick in (("q_min", low, np.maximum), ("q_max", high, np.minimum),
                              ("dq_max", vmax, np.minimum)):
        limit = getattr(robot, name, None)
        if limit is not None:
            bound[:] = pick(bound, np.asarray(limit, float))
    return low, high, vmax


def serve(sc: Scenario, robot: RobotInterface, duration: float, out_dir: str | Path,
          options: ServeOptions | None = None) -> dict[str, Any]:
    """Run ``sc``'s controller against ``robot`` for ``duration`` s of robot time; write
    the run, its metrics and ``rt_stats.json`` into ``out_dir``; return the stats (with
    ``"files"``)."""
    opts = options or ServeOptions()
    Ts = float(sc.options.Ts)
    if not (_real(duration) and duration >= Ts):
        raise ConfigError("--duration", duration, f"a duration >= Ts = {Ts} s")
    m = int(sc.plant.n_joints)
    if int(robot.n_joints) != m:
        raise ConfigError("robot.n_joints", robot.n_joints, f"{m} (the config's plant)")
    period = getattr(robot, "period", None)
    if period is not None and not math.isclose(Ts, float(period), rel_tol=1e-9):
        raise ConfigError("sim.Ts", Ts, f"{float(period):g} s (the robot's period)")
    out = Path(out_dir)
    N = int(round(duration / Ts))
    grid = np.arange(N + 1) * Ts
    qd_tab, dqd_tab, ddqd_tab = (np.ascontiguousarray(a, dtype=float)
                                 for a in sc.reference.evaluate(grid))
    q_low, q_high, dq_limit = _envelope(sc.reference, duration, Ts, opts, robot)
    tau_max = np.asarray(sc.plant.tau_max, float)
    ctrl = (_CStep(sc.controller, sc.seed, out / "c_build") if opts.engine == "c"
            else _PythonStep(sc.controller, sc.seed))
    # compile and warm every call of the loop, then start from the seed's state
    u = np.zeros(m)
    ctrl.reset()
    tau = ctrl.step(0.0, qd_tab[0], dqd_tab[0], qd_tab[0], dqd_tab[0], ddqd_tab[0])
    clamp_torque(tau, tau_max, u)
    check_state(qd_tab[0], dqd_tab[0], q_low, q_high, dq_limit)
    ctrl.reset()
    nd = ctrl.diag.size
    rec = {k: np.zeros((N, m)) for k in ("q", "dq", "q_d", "dq_d", "ddq_d", "u", "u_cmd")}
    rec_t = np.zeros(N)
    rec_diag = np.zeros((N, nd))
    record_cycle(0, 0.0, u, u, u, u, u, u, u, ctrl.diag, rec_t, rec["q"], rec["dq"],
                 rec["q_d"], rec["dq_d"], rec["ddq_d"], rec["u"], rec["u_cmd"], rec_diag)
    latency = np.zeros(N, dtype=np.int64)
    compute = np.zeros(N, dtype=np.int64)
    period_ns = int(round(Ts * 1e9))
    # a driver that cannot wait less than its own timeout sets the floor
    watchdog_s = max(opts.watchdog_periods * Ts, float(getattr(robot, "min_watchdog_s", 0.0)))
    watchdog_ns = int(round(watchdog_s * 1e9))
    misses = trips = last_sequence = last_arrival = silence_ns = 0
    n = 0
    reason = ""
    x_last = np.zeros(2 * m)
    fine_timer_slack()
    t_end = math.inf
    wall0 = time.perf_counter()
    try:
        with paused_gc():  # before contact: the first collection takes milliseconds
            robot.connect(opts.connect_timeout)
            wall0 = time.perf_counter()
            while True:
                # silence counted from the last state's arrival, not from this wait
                wait = (watchdog_s if not last_arrival else
                        (last_arrival + watchdog_ns - time.time_ns()) / 1e9)
                st = robot.read_state(max(wait, 0.0))
                if st is None:
                    trips += 1
                    silence_ns = time.time_ns() - last_arrival
                    reason = (f"watchdog: no state from the robot for "
                              f"{watchdog_s / Ts:g} periods ({watchdog_s * 1e3:g} ms)")
                    break
                t = st.t
                if n == 0:
                    t_end = t + duration - 0.5 * Ts
                if t >= t_end or n >= N:
                    reason = DURATION_REACHED
                    _stop(robot, st.sequence, u)
                    break
                if st.flags & STATE_END:
                    reason = f"the robot ended its run at t = {t:.4f} s"
                    break
                if st.flags & STATE_BRAKING:
                    reason = f"the robot is braking (t = {t:.4f} s)"
                    _stop(robot, st.sequence, u)
                    break
                q, dq = st.q, st.dq
                status = check_state(q, dq, q_low, q_high, dq_limit)
                if status != STATE_OK:
                    _stop(robot, st.sequence, u)
                    reason = (f"non-finite state at t = {t:.4f} s" if status == STATE_NONFINITE
                              else f"state outside the envelope at t = {t:.4f} s "
                                   f"(q = {q.tolist()} rad, q' = {dq.tolist()} rad/s)")
                    break
                k = int(round(t / Ts))
                if 0 <= k <= N and abs(k * Ts - t) <= 1e-6 * Ts:
                    qd, dqd, ddqd = qd_tab[k], dqd_tab[k], ddqd_tab[k]
                else:  # off the grid: evaluate here (allocates)
                    a, b, c = sc.reference.evaluate(np.array([t]))
                    qd, dqd, ddqd = a[0], b[0], c[0]
                c0 = time.perf_counter_ns()
                tau = ctrl.step(t, q, dq, qd, dqd, ddqd)
                c1 = time.perf_counter_ns()
                clamped = clamp_torque(tau, tau_max, u)
                if clamped < 0:
                    _stop(robot, st.sequence, u)
                    reason = f"the controller returned a non-finite torque at t = {t:.4f} s"
                    break
                robot.write_command(st.sequence, u, COMMAND_CLAMPED if clamped else 0)
                lat = time.time_ns() - st.arrival_ns
                latency[n] = lat
                compute[n] = c1 - c0
                if lat > period_ns:
                    misses += 1
                record_cycle(n, t, q, dq, qd, dqd, ddqd, u, tau, ctrl.diag, rec_t, rec["q"],
                             rec["dq"], rec["q_d"], rec["dq_d"], rec["ddq_d"], rec["u"],
                             rec["u_cmd"], rec_diag)
                x_last[:m] = q
                x_last[m:] = dq
                last_sequence = st.sequence
                last_arrival = st.arrival_ns
                n += 1
    except KeyboardInterrupt:
        reason = "interrupted"
        if n:
            _stop(robot, last_sequence, u)
    except TimeoutError:  # no contact: nothing ran, nothing to write
        robot.close()
        raise
    finally:
        wall = time.perf_counter() - wall0
        counters = getattr(robot, "counters", None)
        robot.close()
    link = counters.to_dict() if counters is not None else {
        "received": n, "lost_packets": 0, "bad_packets": 0, "bad_by_reason": {}}
    stats = {
        "role": "controller", "config": sc.name, "engine": opts.engine,
        "rate_hz": 1.0 / Ts, "Ts": Ts, "duration": duration, "cycles": n,
        "measured_rate_hz": n / wall if wall > 0 else None,
        "deadline_us": period_ns / 1e3, "deadline_misses": misses,
        "deadline_miss_fraction": fraction(misses, n),
        "lost_packets": link["lost_packets"], "bad_packets": link["bad_packets"],
        "bad_by_reason": link["bad_by_reason"], "watchdog_trips": trips,
        "watchdog_periods": watchdog_s / Ts,
        # from the last state's arrival to the watchdog's stop
        "watchdog_silence_ms": silence_ns / 1e6 if trips and last_arrival else None,
        "latency_us": summary_us(latency[:n]), "compute_us": summary_us(compute[:n]),
        "envelope": {"q_low": q_low, "q_high": q_high, "dq_limit": dq_limit},
        "stop_reason": reason,
    }
    link_stats = getattr(robot, "link_stats", None)
    if callable(link_stats):  # the driver's own figures (libfranka's success rate, ...)
        stats["robot"] = link_stats()
    stats = to_jsonable(stats)
    result = _result(sc, ctrl.capabilities, duration, n, rec_t, rec, rec_diag, latency,
                     compute, x_last, reason, opts, stats)
    files = _write(sc, duration, result, stats, out, opts.mcap)
    return {**stats, "files": [str(p) for p in files]}


def _stop(robot: RobotInterface, sequence: int, u: np.ndarray) -> None:
    u[:] = 0.0
    robot.write_command(sequence, u, COMMAND_STOP)


def _result(sc: Scenario, capabilities: dict[str, bool], duration: float, n: int,
            t: np.ndarray, rec: dict[str, np.ndarray], diag: np.ndarray,
            latency: np.ndarray, compute: np.ndarray, x: np.ndarray, reason: str,
            opts: ServeOptions, stats: dict[str, Any]) -> SimulationResult:
    m = int(sc.plant.n_joints)
    c = sc.controller
    d = {k: v[:n].copy() for k, v in split_diagnostics(diag, m).items()}
    d["u_cmd"] = rec["u_cmd"][:n]
    d["latency_us"] = latency[:n] / 1e3
    d["compute_us"] = compute[:n] / 1e3
    ok = reason == DURATION_REACHED
    params = {
        "Ts": sc.options.Ts, "duration": duration, "t0": float(t[0]) if n else 0.0,
        "seed": sc.seed, "engine": f"serve-{opts.engine}",
        "plant": type(sc.plant).__name__, "joint_names": list(joint_names(sc.plant)),
        "controller": {"name": c.name, "kind": c.kind, "class": type(c).__name__,
                       "capabilities": capabilities, "params": to_jsonable(c.get_params())},
        "reference": to_jsonable(sc.reference.to_dict()),
        "options": sc.options.to_dict(), "rt_stats": stats,
    }
    return SimulationResult(
        t=t[:n].copy(), q=rec["q"][:n], dq=rec["dq"][:n], q_d=rec["q_d"][:n],
        dq_d=rec["dq_d"][:n], ddq_d=rec["ddq_d"][:n], u=rec["u"][:n], q_meas=rec["q"][:n],
        dq_meas=rec["dq"][:n], diagnostics=d, x_final=x.copy(), success=ok,
        message="" if ok else reason, params=params)


def _write(sc: Scenario, duration: float, result: SimulationResult, stats: dict[str, Any],
           out: Path, mcap: bool = False) -> list[Path]:
    run = dataclasses.replace(sc, duration=duration)
    files = [result.save(out / "runs" / f"{sc.name}.npz"),
             write_json(out / "rt_stats.json", stats)]
    if mcap:
        from .mcap_log import write_mcap

        files.append(write_mcap(result, out / "runs" / f"{sc.name}.mcap"))
    experiment = Experiment(
        title=f"{sc.name} on a robot (nsmc serve)",
        describe={**sc.config, "name": sc.name, "duration": duration, "served": True},
        primary=run.key)
    doc = document([run], {sc.name: result}, experiment)
    intro = [f"Controller `{run.key}` served {stats['cycles']} cycles at "
             f"{stats['rate_hz']:g} Hz; {describe_stats(stats)}.", "",
             f"Stopped: {stats['stop_reason']}."]
    files.append(atomic_write_text(out / "metrics.json", metrics_json(doc)))
    files.append(atomic_write_text(out / "metrics.csv", metrics_csv(doc)))
    files.append(atomic_write_text(out / "report.md", report_markdown(
        doc, title=experiment.title, intro=intro, figures=[], claims=[])))
    return files


DESCRIPTION = """\
The config's controller at the robot's rate: over UDP (--robot HOST:PORT, packet
format: docs/deployment.md) or on a Franka arm in libfranka's 1 kHz torque loop
(--robot franka://HOST; pip install nsmc[franka]).

Each state from the robot is answered with the controller's step (--engine python) or
its exported C step (--engine c) on the measured state and the reference at the
robot's time, clamped to the plant's torque limits. It stops, sending zero torque with
the STOP flag, when --duration s of robot time have passed; on a non-finite state or
one outside the envelope (q within the reference's range widened by
--position-margin, |q'| <= --velocity-limit); on a non-finite torque; after --watchdog
periods without a state (on a Franka arm at least libfranka's 1 s receive timeout);
when the robot brakes (a Franka reflex) or ends; on Ctrl-C or SIGTERM.
Malformed packets are counted and ignored.

Writes runs/NAME.npz (the run in the result format; with --mcap also
runs/NAME.mcap), metrics.json, metrics.csv,
report.md and rt_stats.json (rate, cycles, deadline misses, lost and bad packets,
watchdog trips, latency and compute time percentiles), and one line saying why it
stopped.

Exit status: 0 if the duration was reached; 1 if it stopped for any other reason; 2
for bad input.
"""
