"""A Franka arm (FR3, Panda) as a :class:`~nsmc.deploy.interface.RobotInterface`:
libfranka's 1 kHz torque-control loop through its official Python binding,
``pylibfranka`` (``pip install nsmc[franka]``).

``nsmc serve CONFIG --robot franka://HOST`` and ``nsmc identify CONFIG --robot
franka://HOST`` open a :class:`FrankaRobot`. libfranka's own loop (``Robot.control``
with a callback) is not used: its callback would call Python from C++ each period
with no way to stop on our watchdog, envelope or NaN checks except by raising through
it; ``start_torque_control`` with ``readOnce``/``writeOnce`` keeps the runner the
same loop as for every other robot, the robot still the clock (``readOnce`` waits for
its next state, 1 ms after the last).

**Gravity.** In torque mode the robot adds its own gravity compensation (from its
model and the configured load) to the commanded torque, so what the controller drives
is the arm *without* gravity: the torque sent is ``tau_J_d``, the torque on top of
gravity. The plant of a config for a Franka arm is therefore its model with gravity
off (:func:`write_sim_model` writes the FR3 model of ``franky-sim`` that way), an
identification through the robot sees no static torque beyond the compensation's
error, and the torque clamp is applied to ``tau_J_d``, inside the joint torque limits
that the robot checks on the sum.

**Timing.** Each state's robot time (libfranka's ``RobotState.time``, 1 ms steps) is
the sample time, and its arrival is when ``readOnce`` returned (libfranka gives no
kernel timestamp, so time a state waited in the socket is not in the latency); a step
of more than 1 ms means states the robot sent and this side did not read in time
(counted as lost). The robot's own figure for the command link,
``control_command_success_rate`` (the share of the last 100 commands that reached it
in time), is recorded every cycle and summarised in ``rt_stats.json``.

**Watchdog.** ``readOnce`` blocks until a state arrives or libfranka's UDP receive
timeout (1 s in libfranka 0.21, not settable from pylibfranka) passes; the binding
gives no shorter wait. So the runner's watchdog on a Franka arm is that timeout
(:attr:`FrankaRobot.min_watchdog_s`); the robot, for its part, stops with its
``communication_constraints_violation`` reflex when commands stop coming.

**Reflexes.** A reflex of the robot (a collision threshold, a joint limit, a torque
discontinuity, the command link) ends libfranka's torque mode with a
``ControlException``; the next state then carries ``STATE_BRAKING`` and the error
text is kept in :attr:`FrankaRobot.robot_error` and the stats.

Allocation: the binding takes and returns Python lists (``Torques.tau_J``,
``RobotState.q``), so each cycle allocates a few small lists there; everything this
side keeps per cycle is preallocated.

Limits and joint names: the binding exposes neither, so they are the FR3's published
values (:data:`FR3_JOINT_NAMES`, :data:`FR3_TAU_MAX`, :data:`FR3_Q_MIN`, ...); a
config whose ``tau_max`` exceeds :data:`FR3_TAU_MAX` is refused.
"""

from __future__ import annotations

import importlib
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..io import atomic_write_text
from .packets import COMMAND_STOP, STATE_BRAKING, StateBuffer
from .udp_bridge import LinkCounters

SCHEME = "franka://"
#: libfranka's torque loop period, s
PERIOD = 0.001
#: libfranka's UDP receive timeout, s: readOnce cannot wait less
LIBFRANKA_TIMEOUT = 1.0
FR3_JOINT_NAMES = tuple(f"fr3_joint{i}" for i in range(1, 8))
#: the FR3's joint torque limits (the same as the Panda's), N m
FR3_TAU_MAX = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
#: the FR3's joint position limits, rad
FR3_Q_MIN = (-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159)
FR3_Q_MAX = (2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159)
#: the FR3's joint speed limits, rad/s
FR3_DQ_MAX = (2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26)


def _pylibfranka() -> Any:
    try:
        return importlib.import_module("pylibfranka")
    except ModuleNotFoundError as exc:
        if exc.name != "pylibfranka":
            raise
        raise ConfigError("--robot", SCHEME + "...",
                          "a robot whose driver is installed: pip install nsmc[franka] "
                          "(pylibfranka)") from None


def parse_host(field_name: str, text: str) -> str | None:
    """The host of ``franka://HOST`` (None if ``text`` is not a Franka address);
    ConfigError naming ``field_name`` for an empty host or a port (libfranka's ports
    are fixed)."""
    if not str(text).startswith(SCHEME):
        return None
    host = str(text)[len(SCHEME):]
    if not host or ":" in host or "/" in host:
        raise ConfigError(field_name, text, "franka://HOST with the robot's IP address or "
                                            "host name, no port (e.g. franka://172.16.0.2)")
    return host


class FrankaRobot:
    """A Franka arm in libfranka's torque-control mode.

    Parameters
    ----------
    host : str
        The robot's (or a libfranka-protocol simulator's) address.
    n_joints : int
        Must be 7.
    tau_max : array (7,), optional
        The clamp the runner will apply, N m: checked against :data:`FR3_TAU_MAX`.
    start_pose : array (7,), optional
        If given, :meth:`connect` first moves the arm there (rad) with the robot's own
        joint-position interface, along a quintic of peak speed ``move_speed``, then
        waits ``settle`` s, and only then starts torque control.
    move_speed : float
        Peak joint speed of that move, rad/s.
    settle : float
        Seconds held at the start pose before torque control.
    """

    n_joints = 7
    period = PERIOD
    min_watchdog_s = LIBFRANKA_TIMEOUT
    joint_names = FR3_JOINT_NAMES
    # the runner's envelope stays inside the robot's own joint limits
    q_min, q_max, dq_max = FR3_Q_MIN, FR3_Q_MAX, FR3_DQ_MAX

    def __init__(self, host: str, n_joints: int = 7, tau_max: Any = None,
                 start_pose: Any = None, move_speed: float = 0.3, settle: float = 0.3) -> None:
        if int(n_joints) != 7:
            raise ConfigError("plant.n_joints", n_joints, "7 (a Franka arm)")
        if tau_max is not None:
            tau = np.broadcast_to(np.asarray(tau_max, float), (7,))
            over = np.flatnonzero(~(tau <= np.asarray(FR3_TAU_MAX)))
            if over.size:
                raise ConfigError("plant.tau_max", tau.tolist(),
                                  f"within the FR3's joint torque limits {list(FR3_TAU_MAX)} "
                                  "N m")
        self.host = host
        self.start_pose = (None if start_pose is None
                           else np.broadcast_to(np.asarray(start_pose, float), (7,)).copy())
        if self.start_pose is not None and not (
                np.all(self.start_pose >= FR3_Q_MIN) and np.all(self.start_pose <= FR3_Q_MAX)):
            raise ConfigError("reference start pose", self.start_pose.tolist(),
                              f"within the FR3's joint limits {list(FR3_Q_MIN)} .. "
                              f"{list(FR3_Q_MAX)} rad")
        if not (isinstance(move_speed, int | float) and 0 < move_speed <= 1.0):
            raise ConfigError("move_speed", move_speed, "a speed in (0, 1] rad/s")
        self.move_speed = float(move_speed)
        self.settle = float(settle)
        self.move_time: float | None = None
        self.state = StateBuffer(7)
        self.counters = LinkCounters()
        self.robot_error = ""
        self._fr = _pylibfranka()
        self._robot: Any = None
        self._control: Any = None
        self._torques: Any = None
        self._finished = False
        self._pending = False
        self._t0 = 0.0
        self._k0 = 0
        self._k_last: int | None = None
        # the success rate of every cycle, in a buffer doubled when full (rarely)
        self._rates = np.empty(1 << 16)
        self._n_rates = 0
        self._lost_by_gap = 0

    # --- RobotInterface ---------------------------------------------------------------
    def connect(self, timeout: float) -> None:
        """Connect (libfranka's handshake and version check), start torque control and
        keep the first state for the next :meth:`read_state`. TimeoutError if the robot
        cannot be reached (libfranka's own connection timeout applies)."""
        fr = self._fr
        try:
            self._robot = fr.Robot(self.host, fr.RealtimeConfig.kIgnore)
            if self.start_pose is not None:
                self._move_to(self.start_pose)
            self._control = self._robot.start_torque_control()
        except fr.NetworkException as exc:
            self.close()
            raise TimeoutError(f"no Franka robot at {self.host} ({exc})") from None
        except fr.ControlException as exc:  # a reflex during the move to the start
            self.close()
            raise TimeoutError(f"the Franka robot at {self.host} stopped its move to the "
                               f"start pose ({exc})") from None
        except fr.FrankaException as exc:  # e.g. a server version libfranka does not speak
            self.close()
            raise TimeoutError(f"the Franka robot at {self.host} refused libfranka "
                               f"{getattr(fr, '__version__', '?')} ({exc})") from None
        self._torques = fr.Torques([0.0] * 7)
        if self._read(first=True) is None:
            self.close()
            raise TimeoutError(f"no state from the Franka robot at {self.host} within "
                               f"{LIBFRANKA_TIMEOUT:g} s")
        self._pending = True

    def read_state(self, timeout: float) -> StateBuffer | None:
        """The robot's next state (None after libfranka's receive timeout, whatever
        ``timeout``: see the module's note on the watchdog)."""
        if self._pending:
            self._pending = False
            return self.state
        return self._read(first=False)

    def write_command(self, sequence: int, tau: np.ndarray, flags: int = 0) -> None:
        """Send tau (N m, on top of the robot's gravity compensation); with STOP, zero
        torque and the end of the torque motion (the robot then holds its pose)."""
        if self._control is None or self._finished:
            return
        cmd = self._torques
        fr = self._fr
        try:
            if flags & COMMAND_STOP:
                cmd.tau_J = [0.0] * 7
                cmd.motion_finished = True
                self._finished = True
            else:
                cmd.tau_J = tau.tolist()
            self._control.writeOnce(cmd)
        except fr.ControlException as exc:  # a reflex ended the motion
            self.robot_error = str(exc)
            self._finished = True
        except fr.NetworkException as exc:
            self.robot_error = str(exc)
            self._finished = True

    def close(self) -> None:
        """End the torque motion if still running and drop the connection."""
        if self._control is not None and not self._finished:
            try:
                self.write_command(0, np.zeros(7), COMMAND_STOP)
            except Exception:  # noqa: BLE001 - closing must not raise on a dead link
                pass
        self._control = None
        if self._robot is not None:
            try:
                self._robot.stop()
            except Exception:  # noqa: BLE001
                pass
        self._robot = None

    # --- what the stats report --------------------------------------------------------
    def link_stats(self) -> dict[str, Any]:
        """libfranka's figures: the command success rate over the run (min, p1, median,
        last), states skipped (robot-time gaps), the robot error."""
        r = self._rates[:self._n_rates]
        rate = ({"min": float(r.min()), "p1": float(np.percentile(r, 1)),
                 "median": float(np.median(r)), "last": float(r[-1])} if r.size else None)
        return {"driver": f"pylibfranka {getattr(self._fr, '__version__', '?')}",
                "host": self.host,
                "move_to_start_s": self.move_time,
                "control_command_success_rate": rate, "states_skipped": self._lost_by_gap,
                "robot_error": self.robot_error or None}

    # --- internals --------------------------------------------------------------------
    def _move_to(self, goal: np.ndarray) -> None:
        """A quintic in joint space from the current pose to ``goal`` through the
        robot's joint-position interface (its own servo), then ``settle`` s held."""
        fr = self._fr
        ctl = self._robot.start_joint_position_control(fr.ControllerMode.JointImpedance)
        s, _ = ctl.readOnce()
        q0 = np.asarray(s.q, float)
        span = float(np.abs(goal - q0).max())
        T = max(1.875 * span / self.move_speed, 0.05)  # quintic peak speed 1.875 span / T
        t = 0.0
        while True:
            s, d = ctl.readOnce()
            t += float(d.to_sec())
            x = min(t / T, 1.0)
            cmd = fr.JointPositions((q0 + (goal - q0) * (10 * x**3 - 15 * x**4 + 6 * x**5))
                                    .tolist())
            if t >= T + self.settle:
                cmd.motion_finished = True
                ctl.writeOnce(cmd)
                break
            ctl.writeOnce(cmd)
        self.move_time = t
    def _read(self, first: bool) -> StateBuffer | None:
        fr = self._fr
        st = self.state
        if self._control is None:
            return None
        if self._finished:  # after a reflex: one state saying so, then silence
            if st.flags & STATE_BRAKING:
                return None
            st.flags = STATE_BRAKING
            st.arrival_ns = time.time_ns()
            return st
        try:
            s, _ = self._control.readOnce()
        except fr.ControlException as exc:
            self.robot_error = str(exc)
            self._finished = True
            st.flags = STATE_BRAKING
            st.arrival_ns = time.time_ns()
            return st
        except fr.NetworkException as exc:
            self.robot_error = str(exc)
            return None
        st.arrival_ns = time.time_ns()
        t = float(s.time.to_sec())
        k = int(round(t / PERIOD))
        if first:
            self._t0, self._k0 = t, k
        if self._k_last is not None:
            gap = k - self._k_last
            if gap > 1:
                self._lost_by_gap += gap - 1
                self.counters.lost += gap - 1
        self._k_last = k
        st.q[:] = s.q
        st.dq[:] = s.dq
        st.t = t - self._t0
        st.sequence = (k - self._k0) & 0xFFFFFFFF
        st.flags = 0
        if self._n_rates == self._rates.size:
            self._rates = np.concatenate([self._rates, np.empty(self._rates.size)])
        self._rates[self._n_rates] = s.control_command_success_rate
        self._n_rates += 1
        if s.current_errors:
            self.robot_error = str(s.current_errors)
            st.flags = STATE_BRAKING
        self.counters.received += 1
        return st


# --- the simulator's model ----------------------------------------------------------------
def _franky_sim_assets() -> Path:
    try:
        mod = importlib.import_module("franky_sim")
    except ModuleNotFoundError as exc:
        if exc.name != "franky_sim":
            raise
        raise ConfigError("franky_sim", "not installed",
                          "pip install nsmc[franka] (franky-sim)") from None
    return Path(str(mod.__file__)).parent / "assets"


def write_sim_model(path: str | Path) -> Path:
    """Write the FR3 model of ``franky-sim`` (its MJCF, with its inertias, armature,
    damping and dry friction) as a 7-joint plant for ``[plant] kind = "mujoco"``:
    gravity off (the robot compensates it), the hand's fingers welded at their
    initial opening (the simulator holds them there with a stiff servo), meshes and
    actuators dropped (the inertias are given in the file). Returns the path."""
    root = ET.parse(_franky_sim_assets() / "fr3.xml").getroot()
    for tag in ("actuator", "tendon", "equality", "contact", "asset", "keyframe"):
        for el in root.findall(tag):
            root.remove(el)
    for comp in root.findall("compiler"):
        comp.attrib.pop("meshdir", None)
    option = root.find("option")
    if option is None:
        option = ET.SubElement(root, "option")
    option.set("gravity", "0 0 0")
    option.set("timestep", f"{PERIOD:g}")
    for parent in root.iter():
        for child in list(parent):
            if child.tag == "geom" and (child.get("type") == "mesh" or child.get("mesh")
                                        or child.get("class") in ("visual", "collision")):
                parent.remove(child)
            elif child.tag == "joint" and child.get("class") == "finger":
                parent.remove(child)
            elif child.tag == "geom" and str(child.get("class", "")).startswith("fingertip"):
                parent.remove(child)
    text = ET.tostring(root, encoding="unicode")
    return atomic_write_text(Path(path), "<!-- the FR3 of franky-sim, gravity-free, as the "
                                         "controller sees it through libfranka's torque "
                                         "interface (nsmc.deploy.franka.write_sim_model) "
                                         "-->\n" + text + "\n")


def gravity_residual(q: Any) -> np.ndarray:
    """What the simulator leaves of gravity at q, N m: MuJoCo's gravity torque on its
    FR3 model less the compensation the simulator adds (Pinocchio's on its URDF with the
    default end effector). The plant of :func:`write_sim_model` omits it."""
    import mujoco
    import pinocchio as pin

    assets = _franky_sim_assets()
    fs = importlib.import_module("franky_sim.mujoco_simulator")
    with fs.MujocoSimulator() as sim:
        sim.add_robot()
        sim.start()
        model, data = sim.model, sim.data
        robot = sim.robots[0]
        for a, v in zip(robot._qpos_addrs, q, strict=True):
            data.qpos[a] = v
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        g_mj = np.array([data.qfrc_bias[a] for a in robot._dof_addrs])
    pm = pin.buildModelFromUrdf(str(assets / "fr3_clean.urdf"))
    params = importlib.import_module("franky_sim.base_simulator").RobotParameters()
    frame = pm.frames[pm.getFrameId("link8")]
    pm.inertias[frame.parentJoint] += frame.placement.act(pin.Inertia(
        params.ee_mass, np.array(params.ee_com),
        np.array(params.ee_inertia).reshape((3, 3), order="F")))
    pd = pm.createData()
    g_pin = np.asarray(pin.computeGeneralizedGravity(pm, pd, np.asarray(q, float)))
    return g_mj - g_pin
