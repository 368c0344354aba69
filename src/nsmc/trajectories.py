"""Joint-space references t -> (q_d, q_d', q_d'').

Every reference is vectorised: ``ref.evaluate(t)`` takes a 1-D array of times (s) and
returns three arrays of shape (len(t), m) in rad, rad/s, rad/s^2. The simulator
evaluates the reference once on its sample grid before the loop.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError, real_array

FloatArray = NDArray[np.float64]


def _number(field: str, value: Any, allowed: str) -> float:
    """A finite real number as float, else ConfigError(field, value, allowed)."""
    a = real_array(field, value, allowed)
    if a.ndim != 0 or not np.isfinite(a):
        raise ConfigError(field, value, allowed)
    return float(a)


def final_cycle(period: float, t_end: float) -> tuple[float, float]:
    """The window over which a run's final metrics are taken, s.

    The last full reference cycle ``[t1 - period, t1)`` with ``t1`` the last multiple
    of ``period`` not after ``t_end``, if the reference repeats (finite ``period``) and
    a full cycle fits; otherwise the last 20 % of the run, ``[0.8 t_end, t_end)``.

    Parameters
    ----------
    period : float
        Reference period, s (``inf`` for a reference that does not repeat).
    t_end : float
        End of the run, s.
    """
    if math.isfinite(period) and 0 < period <= t_end:
        # the 1e-9 keeps t_end = k * period (up to rounding) from losing its last cycle
        t1 = math.floor(t_end / period + 1e-9) * period
        return (t1 - period, t1)
    return (0.8 * t_end, t_end)


@dataclass(frozen=True)
class ReferenceBounds:
    """Per-joint maxima of a reference's |q_d| (rad), |q_d'| (rad/s), |q_d''| (rad/s^2),
    what a controller's sizing rule may know of the task."""

    q: FloatArray
    dq: FloatArray
    ddq: FloatArray


def reference_bounds(reference: Any, horizon: float = 20.0, Ts: float = 1e-3
                     ) -> ReferenceBounds:
    """Maxima of |q_d|, |q_d'|, |q_d''| per joint over one period of ``reference`` (or
    ``horizon`` s if it does not repeat), sampled every ``Ts`` s."""
    period = float(getattr(reference, "period", float("inf")))
    span = period if math.isfinite(period) and period > 0 else horizon
    t = np.arange(int(math.ceil(span / Ts)) + 1) * Ts
    qd, dqd, ddqd = (np.abs(np.asarray(a, float)) for a in reference.evaluate(t))
    return ReferenceBounds(q=qd.max(axis=0), dq=dqd.max(axis=0), ddq=ddqd.max(axis=0))


class Reference(Protocol):
    # read-only: the frozen references expose it as a property
    @property
    def n_joints(self) -> int: ...

    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]: ...

    def to_dict(self) -> dict: ...


def _quintic_blend(s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Minimum-jerk blend b(s) = 10 s^3 - 15 s^4 + 6 s^5 on s in [0, 1], with b', b''."""
    b = s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
    db = 30.0 * s**2 * (1.0 - s) ** 2
    ddb = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)
    return b, db, ddb


@dataclass(frozen=True)
class QuinticPointToPoint:
    """Repeating quintic point-to-point moves through waypoints, with dwell.

    The reference rests ``dwell`` s at waypoint i, then moves to waypoint i+1 in
    ``move_time`` s along a quintic with zero velocity and acceleration at both ends,
    and cycles back to the first waypoint. Period = len(waypoints) * (dwell + move_time).

    Parameters
    ----------
    waypoints : sequence of sequences, shape (K, m)
        Joint positions, rad (K >= 2).
    move_time : float
        Duration of each move, s.
    dwell : float
        Rest at each waypoint, s.
    """

    waypoints: tuple[tuple[float, ...], ...]
    move_time: float = 1.0
    dwell: float = 1.0

    def __post_init__(self) -> None:
        allowed = "a list of >= 2 finite joint vectors of equal length"
        w = real_array("reference.waypoints", self.waypoints, allowed)
        if w.ndim != 2 or w.shape[0] < 2 or w.shape[1] < 1 or not np.all(np.isfinite(w)):
            raise ConfigError("reference.waypoints", self.waypoints, allowed)
        move_time = _number("reference.move_time", self.move_time, "a number > 0 (s)")
        if not move_time > 0:
            raise ConfigError("reference.move_time", self.move_time, "a number > 0 (s)")
        dwell = _number("reference.dwell", self.dwell, "a number >= 0 (s)")
        if not dwell >= 0:
            raise ConfigError("reference.dwell", self.dwell, "a number >= 0 (s)")
        object.__setattr__(self, "waypoints", tuple(tuple(float(x) for x in r) for r in w))
        object.__setattr__(self, "move_time", move_time)
        object.__setattr__(self, "dwell", dwell)

    @property
    def n_joints(self) -> int:
        return len(self.waypoints[0])

    @property
    def period(self) -> float:
        return len(self.waypoints) * (self.dwell + self.move_time)

    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w = np.asarray(self.waypoints)
        K = w.shape[0]
        seg = self.dwell + self.move_time
        tc = np.mod(t, self.period)
        i = np.minimum((tc // seg).astype(int), K - 1)
        tau = tc - i * seg - self.dwell  # time into the move (negative while dwelling)
        s = np.clip(tau / self.move_time, 0.0, 1.0)
        b, db, ddb = _quintic_blend(s)
        start = w[i]
        delta = w[(i + 1) % K] - start
        moving = (tau > 0.0) & (tau < self.move_time)
        q = start + delta * b[:, None]
        dq = delta * (db * moving / self.move_time)[:, None]
        ddq = delta * (ddb * moving / self.move_time**2)[:, None]
        return q, dq, ddq

    def to_dict(self) -> dict:
        return {"kind": "quintic", "waypoints": [list(r) for r in self.waypoints],
                "move_time": self.move_time, "dwell": self.dwell}


@dataclass(frozen=True)
class Sinusoid:
    """q_d,i(t) = offset_i + amplitude_i sin(2 pi frequency_i t + phase_i).

    Parameters
    ----------
    amplitude : sequence of float
        rad, one per joint.
    frequency : sequence of float
        Hz, one per joint.
    phase : sequence of float, optional
        rad; default zeros.
    offset : sequence of float, optional
        rad; default zeros.
    """

    amplitude: tuple[float, ...]
    frequency: tuple[float, ...]
    phase: tuple[float, ...] | None = None
    offset: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        amp = real_array("reference.amplitude", self.amplitude, "a list of numbers (rad)")
        if amp.ndim != 1 or amp.size < 1:
            raise ConfigError("reference.amplitude", self.amplitude,
                              "a list of numbers (rad), one per joint")
        m = amp.size
        for name in ("amplitude", "frequency", "phase", "offset"):
            v = getattr(self, name)
            if v is None:
                object.__setattr__(self, name, (0.0,) * m)
                continue
            a = real_array(f"reference.{name}", v, f"{m} numbers (one per joint)")
            if a.shape != (m,):
                raise ConfigError(f"reference.{name}", v, f"{m} values (one per joint)")
            if not np.all(np.isfinite(a)):
                raise ConfigError(f"reference.{name}", v, "finite numbers")
            object.__setattr__(self, name, tuple(float(x) for x in a))

    @property
    def n_joints(self) -> int:
        return len(self.amplitude)

    @property
    def period(self) -> float:
        f = [x for x in self.frequency if x > 0]
        return 1.0 / min(f) if f else np.inf

    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
        a, w = np.asarray(self.amplitude), 2 * np.pi * np.asarray(self.frequency)
        arg = w * t + np.asarray(self.phase)
        q = np.asarray(self.offset) + a * np.sin(arg)
        return q, a * w * np.cos(arg), -a * w**2 * np.sin(arg)

    def to_dict(self) -> dict:
        return {"kind": "sinusoid", "amplitude": list(self.amplitude),
                "frequency": list(self.frequency), "phase": list(self.phase or ()),
                "offset": list(self.offset or ())}


class TableReference:
    """A reference given as a table of (t, q_d), interpolated by a C2 cubic spline.

    Velocity and acceleration are the spline's first and second derivatives, so the
    three signals are consistent. Outside the table the end values are held (zero
    velocity and acceleration) unless ``periodic`` (the table then repeats; its last
    row must equal its first).

    Parameters
    ----------
    t : array, shape (N,)
        Strictly increasing times, s.
    q : array, shape (N, m)
        Joint positions, rad.
    periodic : bool
        Repeat the table with period t[-1] - t[0].
    """

    def __init__(self, t: ArrayLike, q: ArrayLike, periodic: bool = False) -> None:
        from scipy.interpolate import CubicSpline

        t = real_array("reference.table.t", t, "numbers: times in s")
        q = real_array("reference.table.q", q, "numbers: positions in rad")
        if q.ndim == 1:
            q = q[:, None]
        if t.ndim != 1 or t.size < 2 or q.ndim != 2 or q.shape[0] != t.size or q.shape[1] < 1:
            raise ConfigError("reference.table", f"t {t.shape}, q {q.shape}",
                              "N >= 2 rows of (t, q_1..q_m)")
        if not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
            raise ConfigError("reference.table.t", "not increasing", "strictly increasing times")
        if not np.all(np.isfinite(q)):
            raise ConfigError("reference.table.q", "non-finite", "finite positions (rad)")
        if periodic and not np.allclose(q[0], q[-1]):
            raise ConfigError("reference.table", "first row != last row",
                              "a periodic table that ends where it starts")
        if periodic:
            # scipy's periodic spline wants the end rows identical to machine precision
            q = q.copy()
            q[-1] = q[0]
        self.t, self.q, self.periodic = t, q, periodic
        self._spline = CubicSpline(t, q, axis=0, bc_type="periodic" if periodic else "not-a-knot")
        self.n_joints = q.shape[1]

    @classmethod
    def from_csv(cls, path: str | Path, periodic: bool = False) -> TableReference:
        """Read a UTF-8 CSV whose columns are t, q_1, ..., q_m: at most one header row,
        then numbers only (``#`` lines are comments)."""
        rows: list[list[float]] = []
        header: int | None = None
        try:
            with open(path, newline="", encoding="utf-8") as fh:
                reader = csv.reader(fh)
                for row in reader:
                    if not row or row[0].strip().startswith("#"):
                        continue
                    try:
                        rows.append([float(x) for x in row])
                    except ValueError:
                        if rows or header is not None:
                            what = "a second header row" if not rows else "a row of text"
                            raise ConfigError(
                                "reference.csv", str(path),
                                f"one header row at most, then rows of numbers t, q_1, ..., "
                                f"q_m (line {reader.line_num} is {what}: "
                                f"{_clip(','.join(row))})") from None
                        header = reader.line_num
        except UnicodeDecodeError:
            raise ConfigError("reference.csv", str(path), "a UTF-8 text CSV file (this one "
                                                          "is not text)") from None
        except csv.Error as exc:  # NUL bytes, a broken quote
            raise ConfigError("reference.csv", str(path), f"a CSV text file ({exc})") from None
        except OSError as exc:
            raise ConfigError("reference.csv", str(path),
                              f"a readable CSV file ({exc.strerror or exc})") from None
        if len(rows) < 2:
            raise ConfigError("reference.csv", str(path),
                              f"at least 2 rows of numbers t, q_1, ..., q_m (found {len(rows)})")
        if len({len(r) for r in rows}) != 1 or len(rows[0]) < 2:
            raise ConfigError("reference.csv", str(path),
                              "the same number (>= 2) of columns t, q_1, ..., q_m on every row")
        a = np.asarray(rows)
        try:
            return cls(a[:, 0], a[:, 1:], periodic=periodic)
        except ConfigError as exc:  # the table's check, told of the file
            raise ConfigError("reference.csv", str(path), f"{exc.allowed} ({exc.field})") \
                from None

    @property
    def period(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.periodic else np.inf

    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.periodic:
            tt = self.t[0] + np.mod(t - self.t[0], self.t[-1] - self.t[0])
            inside = np.ones_like(t, dtype=bool)
        else:
            tt = np.clip(t, self.t[0], self.t[-1])
            inside = (t >= self.t[0]) & (t <= self.t[-1])
        q = self._spline(tt)
        dq = self._spline(tt, 1) * inside[:, None]
        ddq = self._spline(tt, 2) * inside[:, None]
        return q, dq, ddq

    def to_dict(self) -> dict:
        return {"kind": "table", "t": self.t.tolist(), "q": self.q.tolist(),
                "periodic": self.periodic}


def paper_reference() -> QuinticPointToPoint:
    """Stand-in for the paper's Fig. 7 reference (only its plot is published).

    Both joints move together between rest positions with quintic (minimum-jerk)
    profiles: base 0 -> 1.0 -> 0 rad, elbow 0 -> -1.5 -> 0 rad, 1 s moves and 1 s
    dwells, period 4 s, repeated so that learning over cycles can be seen. Peak
    speeds 1.9 and 2.8 rad/s, peak accelerations 5.8 and 8.7 rad/s^2.
    """
    return QuinticPointToPoint(waypoints=((0.0, 0.0), (1.0, -1.5)), move_time=1.0, dwell=1.0)


#: the keys of each reference kind (besides ``kind``) in configs and ``to_dict`` forms
REFERENCE_KEYS: dict[str, tuple[str, ...]] = {
    "paper": (),
    "quintic": ("waypoints", "move_time", "dwell"),
    "sinusoid": ("amplitude", "frequency", "phase", "offset"),
    "table": ("csv", "t", "q", "periodic"),
}


def _clip(text: str, n: int = 40) -> str:
    """``text`` shortened to ``n`` characters for a one-line message."""
    text = " ".join(text.split())
    return repr(text if len(text) <= n else text[:n - 3] + "...")


def reference_from_dict(d: dict, n_joints: int | None = None) -> Reference:
    """Build a reference from its ``to_dict`` form (used by results and configs).

    Parameters
    ----------
    d : dict
        ``kind`` and that kind's fields.
    n_joints : int, optional
        The plant's joint count: a field of another length is named as the wrong one
        (e.g. ``reference.amplitude``), instead of the reference as a whole.

    Raises
    ------
    ConfigError
        Naming the field (``reference.<key>``) for an unknown kind or key or a bad
        value, or ``reference`` for a missing one.
    """
    kind = d.get("kind")
    if not (isinstance(kind, str) and kind in REFERENCE_KEYS):
        raise ConfigError("reference.kind", kind, f"one of {', '.join(map(repr, REFERENCE_KEYS))}")
    args = {k: v for k, v in d.items() if k != "kind"}
    for k, v in args.items():
        if k not in REFERENCE_KEYS[kind]:
            raise ConfigError(f"reference.{k}", v, f"a key of a {kind!r} reference: "
                                                   f"{', '.join(REFERENCE_KEYS[kind]) or 'none'}")
    if kind == "sinusoid" and n_joints is not None:
        for k in REFERENCE_KEYS["sinusoid"]:  # amplitude first: it sets the joint count
            v = args.get(k)
            if isinstance(v, list | tuple) and v and len(v) != n_joints:
                raise ConfigError(f"reference.{k}", v,
                                  f"{n_joints} values (one per joint of the plant)")
    ref = _reference_of_kind(kind, args, d)
    if n_joints is not None and int(ref.n_joints) != n_joints:
        field = {"quintic": "waypoints", "table": "csv" if "csv" in args else "q"}.get(kind,
                                                                                       "kind")
        raise ConfigError(f"reference.{field}", d.get(field, kind),
                          f"a reference for the plant's {n_joints} joints (this one has "
                          f"{ref.n_joints})")
    return ref


def _reference_of_kind(kind: str, args: dict, d: dict) -> Reference:
    try:
        if kind == "quintic":
            return QuinticPointToPoint(waypoints=args["waypoints"],
                                       move_time=args.get("move_time", 1.0),
                                       dwell=args.get("dwell", 1.0))
        if kind == "sinusoid":
            fields: dict[str, Any] = {k: None if isinstance(v, list | tuple) and not v else v
                                      for k, v in args.items()}
            return Sinusoid(**fields)
        if kind == "table":
            periodic = args.get("periodic", False)
            if not isinstance(periodic, bool | np.bool_):
                raise ConfigError("reference.periodic", periodic, "true or false")
            if "csv" in args:
                if not isinstance(args["csv"], str | Path):
                    raise ConfigError("reference.csv", args["csv"], "a CSV file path")
                return TableReference.from_csv(args["csv"], periodic=bool(periodic))
            return TableReference(args["t"], args["q"], periodic=bool(periodic))
        return paper_reference()
    except ConfigError:
        raise
    except KeyError as exc:  # a required field missing
        raise ConfigError(f"reference.{exc.args[0]}", None,
                          f"a value: kind {kind!r} needs it") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError("reference", d, f"complete fields for kind {kind!r} ({exc})") from None
