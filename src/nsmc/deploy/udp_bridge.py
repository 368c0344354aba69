"""The UDP bridge: :class:`UdpRobot`, a :class:`~nsmc.deploy.interface.RobotInterface`
over the packet format of :mod:`nsmc.deploy.packets`, and the socket helpers the
simulated robot shares with it.

Arrival times come from the kernel (``SO_TIMESTAMPNS`` on Linux: when the datagram
reached the socket), so a latency measured from them includes the time a packet
waited while the receiving process was not running; elsewhere they are read after the
receive returns.
"""

from __future__ import annotations

import select
import socket
import struct
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from .packets import (
    COMMAND_HELLO,
    REASONS,
    CommandBuffer,
    PacketError,
    StateBuffer,
    sequence_after,
)

# Linux's SO_TIMESTAMPNS (the control message has the same number); not exposed by the
# socket module
_SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35 if sys.platform.startswith("linux")
                          else None)
_TIMESPEC = struct.Struct("@qq")
_ANC_SIZE = socket.CMSG_SPACE(_TIMESPEC.size)


def parse_address(field_name: str, text: str) -> tuple[str, int]:
    """``"HOST:PORT"`` as (IPv4 address, port); ConfigError naming ``field_name``."""
    allowed = "HOST:PORT with an IPv4 host (e.g. 127.0.0.1:5005) and a port 0..65535"
    host, sep, port = str(text).rpartition(":")
    if not sep or not host or not port.isdigit() or int(port) > 65535:
        raise ConfigError(field_name, text, allowed)
    try:
        ip = socket.getaddrinfo(host, None, socket.AF_INET, socket.SOCK_DGRAM)[0][4][0]
    except (socket.gaierror, IndexError):
        raise ConfigError(field_name, text, allowed) from None
    return str(ip), int(port)


def open_socket(bind: tuple[str, int]) -> socket.socket:
    """A non-blocking UDP socket bound to ``bind``, with kernel receive timestamps
    where available."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    try:
        sock.bind(bind)
    except OSError as exc:
        sock.close()
        raise ConfigError("address", f"{bind[0]}:{bind[1]}",
                          f"a free local address ({exc.strerror})") from None
    if _SO_TIMESTAMPNS is not None:
        try:
            sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
        except OSError:
            pass
    return sock


def wait_readable(sock: socket.socket, timeout: float) -> bool:
    """True once ``sock`` has a datagram, False after ``timeout`` s.

    ``select`` takes its timeout in microseconds; a socket timeout (and poll, epoll)
    in whole milliseconds, rounded up, which would wake a 1 kHz loop up to a period
    late.
    """
    readable, _, _ = select.select([sock], [], [], max(timeout, 0.0))
    return bool(readable)


def receive(sock: socket.socket, buffer: bytearray) -> tuple[int, tuple[str, int], int]:
    """One datagram into ``buffer`` from a non-blocking socket: (bytes, sender, arrival
    time in ns of ``time.time_ns()``'s clock); BlockingIOError if none is waiting. A
    datagram longer than the buffer is cut to its size (the caller sees a wrong
    size)."""
    n, anc, _flags, addr = sock.recvmsg_into([buffer], _ANC_SIZE)
    for level, kind, data in anc:
        if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS and len(data) >= 16:
            sec, nsec = _TIMESPEC.unpack_from(data)
            return n, addr, sec * 1_000_000_000 + nsec
    return n, addr, time.time_ns()


@dataclass
class LinkCounters:
    """What a receiver counts: packets refused by reason (``packets.REASONS``), and
    sequence numbers skipped (packets lost on the way or dropped by a full socket)."""

    bad: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REASONS, 0))
    lost: int = 0
    received: int = 0

    @property
    def bad_total(self) -> int:
        return sum(self.bad.values())

    def to_dict(self) -> dict[str, object]:
        return {"received": self.received, "lost_packets": self.lost,
                "bad_packets": self.bad_total, "bad_by_reason": dict(self.bad)}


class UdpRobot:
    """A robot reached over UDP (``nsmc robot-sim`` or a robot speaking the format).

    Parameters
    ----------
    robot : (str, int)
        The robot's address; packets from any other sender are refused ("source").
    n_joints : int
        Joints of the robot (packets of another count are refused, "joints").
    bind : (str, int)
        This side's address (port 0: any free port).
    """

    def __init__(self, robot: tuple[str, int], n_joints: int,
                 bind: tuple[str, int] = ("127.0.0.1", 0)) -> None:
        self.robot = robot
        self.n_joints = int(n_joints)
        self.state = StateBuffer(self.n_joints)
        self.command = CommandBuffer(self.n_joints)
        self.counters = LinkCounters()
        self.sock: socket.socket | None = open_socket(bind)
        self.address = self.sock.getsockname()
        self._last: int | None = None
        self._pending = False

    def connect(self, timeout: float) -> None:
        """Send HELLO every 50 ms until the robot's first state arrives (kept for the
        next :meth:`read_state`); TimeoutError after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        hello = self.command
        hello.tau[:] = 0.0
        while time.monotonic() < deadline:
            assert self.sock is not None
            self.sock.sendto(hello.pack(0, COMMAND_HELLO), self.robot)
            if self.read_state(min(0.05, max(deadline - time.monotonic(), 0.0))) is not None:
                self._pending = True
                return
        raise TimeoutError(f"no state from the robot at {self.robot[0]}:{self.robot[1]} "
                           f"within {timeout:g} s")

    def read_state(self, timeout: float) -> StateBuffer | None:
        """The next valid, newer state within ``timeout`` s, else None (see
        :class:`~nsmc.deploy.interface.RobotInterface`)."""
        if self._pending:
            self._pending = False
            return self.state
        sock = self.sock
        assert sock is not None
        st = self.state
        c = self.counters
        deadline = time.monotonic() + timeout
        while True:
            # past the deadline, what is already waiting is still read: a process
            # descheduled for a while must not take its own pause for the robot's
            remaining = deadline - time.monotonic()
            if not wait_readable(sock, remaining):
                return None
            try:
                n, addr, arrival = receive(sock, st.buffer)
            except (BlockingIOError, ConnectionRefusedError):  # the latter: an ICMP error
                continue  # from an earlier send
            try:
                st.parse(n)
            except PacketError as exc:
                c.bad[exc.reason] += 1
                continue
            if addr != self.robot:
                c.bad["source"] += 1
                continue
            if self._last is not None:
                ahead = sequence_after(st.sequence, self._last)
                if ahead <= 0:
                    c.bad["sequence"] += 1
                    continue
                c.lost += ahead - 1
            self._last = st.sequence
            c.received += 1
            st.arrival_ns = arrival
            return st

    def write_command(self, sequence: int, tau: np.ndarray, flags: int = 0) -> None:
        """Send tau (N m) answering state ``sequence``."""
        cmd = self.command
        if tau is not cmd.tau:
            cmd.tau[:] = tau
        assert self.sock is not None
        try:
            self.sock.sendto(cmd.pack(sequence, flags), self.robot)
        except ConnectionRefusedError:  # the robot's port closed: the watchdog decides
            pass

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None
