"""The UDP packet format between a robot and the controller (version 1, little-endian).

The robot is the clock: every sample period it sends a *state* packet; the controller
answers each with a *command* packet echoing the state's sequence number. Layouts
(offsets in bytes, m joints; docs/deployment.md has the same tables)::

    state (24 + 16 m bytes)              command (16 + 8 m bytes)
    0   magic     4 bytes  b"NSST"       0   magic     4 bytes  b"NSCM"
    4   version   uint16   1             4   version   uint16   1
    6   n_joints  uint16   m             6   n_joints  uint16   m
    8   sequence  uint32                 8   sequence  uint32   (the state's, echoed)
    12  flags     uint32   STATE_*       12  flags     uint32   COMMAND_*
    16  t         float64  robot time s  16  tau       float64[m]  N m
    24  q         float64[m]  rad
    24+8m dq      float64[m]  rad/s

Decoding checks size, magic, version and joint count, in that order, and raises
:class:`PacketError` naming the first that fails (its ``reason`` is one of
:data:`REASONS`); sequence order is the receiver's to check (it knows the last one).

For a fixed-rate loop, :class:`StateBuffer` and :class:`CommandBuffer` hold one
packet each in a preallocated ``bytearray`` with numpy views of its q, dq and tau
fields: receiving into the buffer updates the views, and nothing is allocated per
packet but the header tuple.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

VERSION = 1
STATE_MAGIC = b"NSST"
COMMAND_MAGIC = b"NSCM"

#: state flags: the robot is braking (zero torque plus damping, commands ignored)
STATE_BRAKING = 1
#: state flags: the robot's last packet of the run (it stops after it)
STATE_END = 2
#: state flags: no command answered the previous state in time; the robot held the
#: torque before it over that period
STATE_MISSED = 4
#: command flags: the controller makes contact (torque ignored; starts the robot's clock)
COMMAND_HELLO = 1
#: command flags: the controller stops (torque is zero; the robot brakes now)
COMMAND_STOP = 2
#: command flags: at least one torque was clamped to its limit
COMMAND_CLAMPED = 4

_HEADER = struct.Struct("<4sHHII")  # magic, version, n_joints, sequence, flags
STATE_HEADER = struct.Struct("<4sHHIId")  # ... and robot time t
HEADER_SIZE = _HEADER.size  # 16
STATE_HEADER_SIZE = STATE_HEADER.size  # 24
MAX_JOINTS = 64
SEQUENCE_MODULUS = 2**32

#: why a packet was refused (the order in which they are checked; "sequence" and
#: "source" are the receiver's checks)
REASONS = ("size", "magic", "version", "joints", "sequence", "source")


class PacketError(ValueError):
    """A packet that is not a valid packet of this format; ``reason`` in REASONS."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        super().__init__(f"{reason}: {detail}")


def state_size(m: int) -> int:
    """Bytes of a state packet for m joints."""
    return STATE_HEADER_SIZE + 16 * m


def command_size(m: int) -> int:
    """Bytes of a command packet for m joints."""
    return HEADER_SIZE + 8 * m


def _check_joints(m: int) -> int:
    if not (isinstance(m, int | np.integer) and not isinstance(m, bool)
            and 1 <= m <= MAX_JOINTS):
        raise ValueError(f"n_joints = {m!r}: an integer 1..{MAX_JOINTS}")
    return int(m)


def _check_header(data: bytes | bytearray | memoryview, n: int, magic: bytes, size: int,
                  m: int) -> tuple[int, int]:
    """(sequence, flags) of a packet of n bytes, or PacketError."""
    if n != size:
        raise PacketError("size", f"{n} bytes, expected {size}")
    got_magic, version, joints, seq, flags = _HEADER.unpack_from(data)
    if got_magic != magic:
        raise PacketError("magic", f"{got_magic!r}, expected {magic!r}")
    if version != VERSION:
        raise PacketError("version", f"{version}, expected {VERSION}")
    if joints != m:
        raise PacketError("joints", f"{joints}, expected {m}")
    return seq, flags


@dataclass(frozen=True)
class State:
    """A decoded state packet: sequence, flags, robot time t (s), q (rad), dq (rad/s)."""

    sequence: int
    flags: int
    t: float
    q: np.ndarray
    dq: np.ndarray


@dataclass(frozen=True)
class Command:
    """A decoded command packet: echoed sequence, flags, tau (N m)."""

    sequence: int
    flags: int
    tau: np.ndarray


def encode_state(sequence: int, t: float, q: np.ndarray, dq: np.ndarray,
                 flags: int = 0) -> bytes:
    """A state packet (bytes) for positions q (rad), velocities dq (rad/s) at robot
    time t (s)."""
    q = np.asarray(q, dtype="<f8")
    dq = np.asarray(dq, dtype="<f8")
    m = _check_joints(q.size)
    if dq.shape != q.shape or q.ndim != 1:
        raise ValueError(f"q and dq must be two vectors of the same length, got shapes "
                         f"{q.shape} and {dq.shape}")
    return (STATE_HEADER.pack(STATE_MAGIC, VERSION, m, sequence % SEQUENCE_MODULUS, flags,
                              float(t)) + q.tobytes() + dq.tobytes())


def decode_state(data: bytes | bytearray | memoryview, n_joints: int) -> State:
    """Decode a state packet of ``n_joints`` joints; PacketError if it is not one."""
    m = _check_joints(n_joints)
    seq, flags = _check_header(data, len(data), STATE_MAGIC, state_size(m), m)
    t = STATE_HEADER.unpack_from(data)[5]
    body = np.frombuffer(data, dtype="<f8", count=2 * m, offset=STATE_HEADER_SIZE)
    return State(seq, flags, float(t), body[:m].astype(float), body[m:].astype(float))


def encode_command(sequence: int, tau: np.ndarray, flags: int = 0) -> bytes:
    """A command packet (bytes) answering state ``sequence`` with torques tau (N m)."""
    tau = np.asarray(tau, dtype="<f8")
    m = _check_joints(tau.size)
    if tau.ndim != 1:
        raise ValueError(f"tau must be a vector, got shape {tau.shape}")
    return _HEADER.pack(COMMAND_MAGIC, VERSION, m, sequence % SEQUENCE_MODULUS,
                        flags) + tau.tobytes()


def decode_command(data: bytes | bytearray | memoryview, n_joints: int) -> Command:
    """Decode a command packet of ``n_joints`` joints; PacketError if it is not one."""
    m = _check_joints(n_joints)
    seq, flags = _check_header(data, len(data), COMMAND_MAGIC, command_size(m), m)
    tau = np.frombuffer(data, dtype="<f8", count=m, offset=HEADER_SIZE).astype(float)
    return Command(seq, flags, tau)


def sequence_after(seq: int, last: int) -> int:
    """How many sequence numbers ``seq`` lies after ``last`` (modulo 2^32, as a signed
    distance: <= 0 is a repeated or older packet)."""
    d = (seq - last) % SEQUENCE_MODULUS
    return d - SEQUENCE_MODULUS if d >= SEQUENCE_MODULUS // 2 else d


class StateBuffer:
    """One state packet in a preallocated buffer, with views of its fields.

    ``buffer`` is received into (``socket.recv_into``); :meth:`parse` checks the header
    and sets ``sequence``, ``flags`` and ``t``; ``q`` and ``dq`` are views of the buffer
    (float64, valid until the next receive into it).
    """

    def __init__(self, n_joints: int) -> None:
        m = _check_joints(n_joints)
        self.n_joints = m
        self.size = state_size(m)
        # one byte more than a packet, so that a longer datagram shows as too long
        self.buffer = bytearray(self.size + 1)
        body = np.frombuffer(self.buffer, dtype="<f8", count=2 * m, offset=STATE_HEADER_SIZE)
        self.q = body[:m]
        self.dq = body[m:]
        self.sequence = 0
        self.flags = 0
        self.t = 0.0
        self.arrival_ns = 0  # set by the receiver: when the packet arrived (time.time_ns)

    def parse(self, n: int) -> None:
        """Check the n bytes received and read the header; PacketError if invalid."""
        self.sequence, self.flags = _check_header(self.buffer, n, STATE_MAGIC, self.size,
                                                  self.n_joints)
        self.t = STATE_HEADER.unpack_from(self.buffer)[5]

    def pack(self, sequence: int, t: float, flags: int = 0) -> memoryview:
        """Write the header (q and dq are written through the views); the packet."""
        STATE_HEADER.pack_into(self.buffer, 0, STATE_MAGIC, VERSION, self.n_joints,
                               sequence % SEQUENCE_MODULUS, flags, t)
        return memoryview(self.buffer)[:self.size]


class CommandBuffer:
    """One command packet in a preallocated buffer; ``tau`` is a view of its torques."""

    def __init__(self, n_joints: int) -> None:
        m = _check_joints(n_joints)
        self.n_joints = m
        self.size = command_size(m)
        self.buffer = bytearray(self.size + 1)
        self.tau = np.frombuffer(self.buffer, dtype="<f8", count=m, offset=HEADER_SIZE)
        self.sequence = 0
        self.flags = 0

    def pack(self, sequence: int, flags: int = 0) -> memoryview:
        """Write the header (tau is written through the view); the packet."""
        _HEADER.pack_into(self.buffer, 0, COMMAND_MAGIC, VERSION, self.n_joints,
                          sequence % SEQUENCE_MODULUS, flags)
        return memoryview(self.buffer)[:self.size]

    def parse(self, n: int) -> None:
        """Check the n bytes received and read the header; PacketError if invalid."""
        self.sequence, self.flags = _check_header(self.buffer, n, COMMAND_MAGIC, self.size,
                                                  self.n_joints)
