"""What the fixed-rate runner needs of a robot: :class:`RobotInterface`.

``nsmc serve`` talks to a robot only through these four calls, so a different
transport or a vendor's driver plugs in by implementing them. Two are shipped: the UDP
bridge to ``nsmc robot-sim`` (:class:`nsmc.deploy.udp_bridge.UdpRobot`) and a Franka
arm through libfranka (:class:`nsmc.deploy.franka.FrankaRobot`, tested against
franky-sim, a simulator speaking libfranka's protocol). No real robot has been tested
with this package.

Optional attributes the runner reads where a driver has them: ``period`` (s; the
config's Ts must equal it), ``min_watchdog_s`` (the shortest silence the driver can
detect), ``q_min``/``q_max``/``dq_max`` (joint limits that tighten the envelope) and
``link_stats()`` (the driver's own figures, written to ``rt_stats.json`` as
``robot``).

Sketch of a driver (a vendor library whose callback gives the robot state each
period and takes a torque back; names are placeholders)::

    class MyDriver:
        def __init__(self, n_joints):
            self.state = StateBuffer(n_joints)        # nsmc.deploy.packets
            self.counters = LinkCounters()            # nsmc.deploy.udp_bridge
        def connect(self, timeout):
            vendor.open(...)                          # start the robot's torque mode
        def read_state(self, timeout):
            s = vendor.wait_state(timeout)            # None on timeout
            if s is None:
                return None
            self.state.q[:] = s.q; self.state.dq[:] = s.dq
            self.state.t, self.state.sequence = s.time, s.counter
            self.state.arrival_ns = time.time_ns()
            return self.state
        def write_command(self, sequence, tau, flags):
            vendor.send_torque(tau)                   # the robot holds it (ZOH)
        def close(self):
            vendor.close()

The robot is the clock: ``read_state`` blocks until the robot's next state, and the
runner answers each with one ``write_command``. Safety that a robot's own firmware
provides (brakes, torque and speed limits, a watchdog on the command stream) stays in
force: the runner's clamps, envelope and watchdog are a second line, not a
replacement.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class RobotState(Protocol):
    """The robot's state at one of its sample instants.

    Attributes
    ----------
    sequence : int
        The robot's counter of sample instants (uint32, wraps).
    flags : int
        ``nsmc.deploy.packets.STATE_*`` bits.
    t : float
        Robot time, s.
    q, dq : ndarray (m,)
        Measured joint positions (rad) and velocities (rad/s).
    arrival_ns : int
        When the state reached this computer (``time.time_ns()`` clock), ns.
    """

    sequence: int
    flags: int
    t: float
    q: np.ndarray
    dq: np.ndarray
    arrival_ns: int


@runtime_checkable
class RobotInterface(Protocol):
    """A robot as the fixed-rate runner sees it."""

    n_joints: int

    def connect(self, timeout: float) -> None:
        """Make contact; the robot starts sending states. Raises TimeoutError if it
        does not answer within ``timeout`` s."""
        ...

    def read_state(self, timeout: float) -> RobotState | None:
        """The next valid state, waiting at most ``timeout`` s (None if none came).

        The object returned may be reused by the next call. Malformed packets are
        counted and skipped, not returned.
        """
        ...

    def write_command(self, sequence: int, tau: np.ndarray, flags: int = 0) -> None:
        """Send torques tau (N m) answering the state ``sequence``."""
        ...

    def close(self) -> None:
        """Release the connection (idempotent)."""
        ...
