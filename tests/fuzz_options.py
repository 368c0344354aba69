"""Hypothesis strategies generated from the option tables, and the one check of an outcome.

A controller's :class:`nsmc.controllers.hyperparameters.HyperparameterTable` gives every
key, its constraint and (through the table's other rows) what a valid configuration is;
from each constraint come ``valid(row, m)`` (values inside it, its edges included) and
``invalid(row, m)`` (just outside every edge, NaN, infinities where not allowed, wrong
types, wrong shapes and lengths, ragged rows). A new row of a table is fuzzed without a
new test; a new kind of constraint fails ``test_every_constraint_has_a_strategy``.

The edges of a :class:`Real` row come from its own predicate: its acceptance is probed
on a grid and bisected (in the order of the float64 values) to the last accepted and
the first refused float of every edge, so ``0 < x <= 1`` gives 5e-324 and 1.0 inside,
0.0 and 1.0000000000000002 outside.

:data:`SIM_TABLE` describes the loop options (:class:`nsmc.sim.SimOptions`, which has no
table of its own) with the same constraint classes; a field without a row there fails
``test_every_simoptions_field_has_a_row``.

``Tally`` counts inputs tried, refusals, tracebacks (an exception of another type, or a
refusal that does not name the field, the value and what is allowed) and invalid values
silently accepted; ``NSMC_FUZZ_EXAMPLES`` sets the examples per test (the long run:
``make fuzz``), ``NSMC_FUZZ_REPORT`` a JSON file the tally is written to.
"""

from __future__ import annotations

import json
import math
import os
import struct
import traceback
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from hypothesis import strategies as st

from nsmc.controllers.hyperparameters import (
    Choice,
    Flag,
    Hyperparameter,
    Integer,
    Matrix,
    NominalModel,
    Real,
    above,
    at_least,
)
from nsmc.errors import ConfigError
from nsmc.sim.options import VELOCITY_ESTIMATORS

#: examples per property (the default suite: a small deterministic sample)
EXAMPLES = int(os.environ.get("NSMC_FUZZ_EXAMPLES", "0") or 0)
LONG = EXAMPLES > 0


def examples(default: int) -> int:
    return EXAMPLES if LONG else default


# --------------------------------------------------------------------------------------
# the edges of a Real row, from its predicate
# --------------------------------------------------------------------------------------
def _key(x: float) -> int:
    """float64 -> an integer of the same order (-inf < ... < -0.0 = 0.0 < ... < inf)."""
    (i,) = struct.unpack("<q", struct.pack("<d", x))
    return i if i >= 0 else -(i & 0x7FFFFFFFFFFFFFFF)


def _unkey(i: int) -> float:
    (x,) = struct.unpack("<d", struct.pack("<Q", i if i >= 0 else (-i) | (1 << 63)))
    return x


PROBES = sorted({s * v for s in (1.0, -1.0) for v in
                 (0.0, 5e-324, 1e-300, 1e-12, 1e-6, 1e-3, 0.1, 0.5, 0.9, 1.0, 1.5, 2.0, 10.0,
                  1e3, 1e6, 1e12, 1e300, math.inf)})


def real_accepts(c: Real, x: float) -> bool:
    """What the row declares: finite where it must be, its interval, or exactly 0."""
    if c.finite and not math.isfinite(x):
        return False
    return bool((c.zero and x == 0.0) or c.ok(x))


def real_edges(c: Real) -> tuple[list[float], list[float]]:
    """(accepted, refused): the floats on either side of every edge of the row's set,
    plus the grid points themselves."""
    inside, outside = [], []
    for a, b in zip(PROBES, PROBES[1:], strict=False):
        lo, hi = _key(a), _key(b)
        if real_accepts(c, a) == real_accepts(c, b):
            continue
        ok_lo = real_accepts(c, a)
        while hi - lo > 1:  # bisect to adjacent floats
            mid = (lo + hi) // 2
            if real_accepts(c, _unkey(mid)) == ok_lo:
                lo = mid
            else:
                hi = mid
        for x in (_unkey(lo), _unkey(hi)):
            (inside if real_accepts(c, x) else outside).append(x)
    for x in PROBES:
        (inside if real_accepts(c, x) else outside).append(x)
    return sorted(set(inside)), sorted(set(outside))


def real_bounds(c: Real) -> list[float]:
    """The edges as a person writes them: of the two floats at an edge, the shorter."""
    out = []
    inside, outside = real_edges(c)
    for a in inside:
        for b in outside:
            if abs(_key(a) - _key(b)) == 1:
                out.append(min((a, b), key=lambda v: len(repr(v))))
    return sorted(set(out))


# --------------------------------------------------------------------------------------
# test-side constraints (the loop options have no table of their own)
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class NoneOr:
    """None, or a value of ``inner``."""

    inner: Any


@dataclass(frozen=True)
class OneOrPerJoint:
    """A value of ``inner``, or a non-empty list of them (one per joint at run time)."""

    inner: Any


@dataclass(frozen=True)
class Callback:
    """None or a callable (not fuzzed beyond its type)."""


SIM_TABLE: list[Hyperparameter] = [
    Hyperparameter("Ts", 0.002, above(0.0), "sample time, s"),
    Hyperparameter("substeps", 4, Integer(1), "RK4 steps per sample"),
    Hyperparameter("delay", False, Flag(), "one-sample delay"),
    Hyperparameter("encoder_counts", None, NoneOr(Integer(2)), "counts per revolution"),
    Hyperparameter("velocity_from_position", False, Flag(), "backward difference"),
    Hyperparameter("velocity_estimator", None, NoneOr(Choice(VELOCITY_ESTIMATORS)),
                   "how the velocity is obtained"),
    Hyperparameter("levant_lipschitz", 100.0, OneOrPerJoint(above(0.0)), "L, rad/s^2"),
    Hyperparameter("noise_q", 0.0, at_least(0.0), "position noise, rad"),
    Hyperparameter("noise_dq", 0.0, at_least(0.0), "velocity noise, rad/s"),
    Hyperparameter("noise_seed", 0, Integer(0), "noise seed"),
    Hyperparameter("saturate", True, Flag(), "clip to tau_max"),
    Hyperparameter("disturbance", None, Callback(), "d(t)"),
    Hyperparameter("change_time", None, NoneOr(Real(lambda x: True, "None or a time in s")),
                   "with change_plant"),
    Hyperparameter("change_plant", None, Callback(), "with change_time"),
    Hyperparameter("max_position", 100.0, above(0.0, finite=False), "bound on |q|"),
    Hyperparameter("max_velocity", 1000.0, above(0.0, finite=False), "bound on |q'|"),
]
#: options a config's [sim] section cannot hold (callables, a plant)
SIM_NOT_IN_TOML = ("disturbance", "change_time", "change_plant")


# --------------------------------------------------------------------------------------
# valid values of a constraint
# --------------------------------------------------------------------------------------
def _shapes(c: Any, m: int) -> list[tuple[int, ...]]:
    if isinstance(c, Matrix):
        return [c.shape(m)]
    if type(c).__name__ == "InputMaxima":  # nsmc.controllers.nsmc: a pair or all 4m
        return [(2,), (4 * m,)]
    raise TypeError(type(c).__name__)


def _elementwise_ok(c: Any) -> Callable[[np.ndarray], bool]:
    if isinstance(c, Matrix):
        return c.ok or (lambda a: True)
    return lambda a: bool(np.all(a > 0))  # InputMaxima: every entry > 0


def _as_given(a: np.ndarray) -> st.SearchStrategy[Any]:
    """An array as a user gives it: nested lists, tuples, the array itself, or (1-D,
    all equal) one number."""
    forms: list[Any] = [a.tolist(), a, tuple(map(tuple, a)) if a.ndim == 2 else tuple(a)]
    if a.size and np.all(a == np.round(a)) and np.all(np.abs(a) < 2**53):
        forms.append(a.astype(int).tolist())
    return st.sampled_from(forms)


def _finite_floats(lo: float = -1e6, hi: float = 1e6) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def valid(row: Hyperparameter, m: int, default: Any = None) -> st.SearchStrategy[Any]:
    """Values inside the row's constraint for m joints (for a matrix: any finite array of
    its shape whose entries satisfy the row, around ``default`` if given)."""
    c = row.constraint
    if isinstance(c, Real):
        inside, _ = real_edges(c)
        body = st.floats(allow_nan=False, allow_infinity=not c.finite).filter(
            lambda x: real_accepts(c, x))
        ints = st.integers(-10**6, 10**6).filter(lambda i: real_accepts(c, float(i)))
        return st.one_of(st.sampled_from(inside), body, ints)
    if isinstance(c, Integer):
        return st.integers(c.ge, c.ge + 1000) | st.sampled_from([c.ge, np.int64(c.ge + 1)])
    if isinstance(c, Flag):
        return st.sampled_from([True, False, np.bool_(True), np.bool_(False)])
    if isinstance(c, Choice):
        return st.sampled_from(c.options)
    if isinstance(c, NoneOr):
        return st.none() | valid(Hyperparameter(row.name, None, c.inner, ""), m)
    if isinstance(c, OneOrPerJoint):
        one = valid(Hyperparameter(row.name, None, c.inner, ""), m)
        return one | st.lists(one, min_size=1, max_size=4)
    if isinstance(c, Matrix) or type(c).__name__ == "InputMaxima":
        ok = _elementwise_ok(c)

        def arrays(shape: tuple[int, ...]) -> st.SearchStrategy[np.ndarray]:
            n = int(np.prod(shape))
            if default is not None and np.shape(default) == shape:
                base = np.asarray(default, float)
                scaled = st.floats(0.25, 4.0).map(lambda f: base * f)
                return st.one_of(st.just(base), scaled).filter(ok)
            return st.lists(_finite_floats(), min_size=n, max_size=n).map(
                lambda v: np.asarray(v, float).reshape(shape)).filter(ok)

        return st.sampled_from(_shapes(c, m)).flatmap(arrays).flatmap(_as_given)
    raise TypeError(f"no valid-value strategy for {type(c).__name__} ({row.name})")


# --------------------------------------------------------------------------------------
# invalid values of a constraint
# --------------------------------------------------------------------------------------
WRONG_TYPES: list[Any] = ["x", "", None, {"a": 1.0}, [], b"1"]


def invalid(row: Hyperparameter, m: int, default: Any = None) -> st.SearchStrategy[Any]:
    """Values just outside the row's constraint for m joints, or of the wrong type or
    shape."""
    c = row.constraint
    if isinstance(c, Real):
        _, outside = real_edges(c)
        specials = [v for v in (math.nan, math.inf, -math.inf) if not real_accepts(c, v)]
        return st.sampled_from(outside + specials + WRONG_TYPES + [True, False, [1.0],
                                                                    np.array([0.5, 0.5])])
    if isinstance(c, Integer):
        return st.sampled_from([c.ge - 1, c.ge - 100, float(c.ge), c.ge + 0.5, True, False,
                                math.nan, str(c.ge), [c.ge], *WRONG_TYPES]) | \
            st.integers(max_value=c.ge - 1)
    if isinstance(c, Flag):
        return st.sampled_from([0, 1, 1.0, "true", "false", [True], math.nan, *WRONG_TYPES])
    if isinstance(c, Choice):
        return st.one_of(
            st.text(max_size=12).filter(lambda s: s not in c.options),
            st.sampled_from([o.upper() for o in c.options if o.upper() != o]
                            + [f" {o}" for o in c.options] + [[o] for o in c.options]
                            + [0, 1.0, True, None]))
    if isinstance(c, NoneOr):
        inner = invalid(Hyperparameter(row.name, None, c.inner, ""), m)
        return inner.filter(lambda v: v is not None)
    if isinstance(c, OneOrPerJoint):
        # the inner constraint's wrong values that are not sequences: a sequence of valid
        # numbers (e.g. the array a scalar row counts as wrong) is per joint, valid here
        one = invalid(Hyperparameter(row.name, None, c.inner, ""), m).filter(
            lambda v: not isinstance(v, list | tuple | np.ndarray))
        good = valid(Hyperparameter(row.name, None, c.inner, ""), m)
        bad_list = st.tuples(st.lists(good, max_size=3), one).map(lambda t: [*t[0], t[1]])
        return one | bad_list | st.just([])
    if isinstance(c, Matrix) or type(c).__name__ == "InputMaxima":
        return _invalid_array(c, m, default)
    if isinstance(c, NominalModel):
        from nsmc.plants import TwoLinkArm

        return st.sampled_from([None, "arm", 3.0, object(), TwoLinkArm.paper().params])
    if isinstance(c, Callback):
        return st.sampled_from([1.0, "d", [1.0, 2.0]])
    raise TypeError(f"no invalid-value strategy for {type(c).__name__} ({row.name})")


def _invalid_array(c: Any, m: int, default: Any) -> st.SearchStrategy[Any]:
    shapes = _shapes(c, m)
    ok = _elementwise_ok(c)
    base_shape = shapes[-1]
    base = (np.asarray(default, float) if default is not None
            and np.shape(default) == base_shape else np.ones(base_shape))
    cases: list[Any] = [*WRONG_TYPES, True]  # (one number for a 1-D shape is every entry)
    # a shape off by one in every dimension, a 0-d value for a 2-D shape, the transposed
    for shape in {(s + 1,) + base_shape[1:] for s in base_shape[:1]} | \
            {base_shape[:-1] + (base_shape[-1] - 1,)} | {(int(np.prod(base_shape)),)}:
        if shape not in shapes and all(d > 0 for d in shape):
            cases.append(np.ones(shape).tolist())
    if len(base_shape) == 2:
        cases.append(2.0)  # one number for a matrix
        rows = base.tolist()
        cases.append([rows[0], rows[0][:-1]] if len(rows) > 1 else [rows[0], []])  # ragged
    for bad in (math.nan, math.inf, -math.inf, "x", True, None):
        a = base.astype(object)
        a.flat[0] = bad
        cases.append(a.tolist())
    # entries the row itself refuses (a negative rate, a zero torque scale)
    for bad in (-1.0, 0.0, -1e-300):
        a = base.copy()
        a.flat[-1] = bad
        if not ok(a):
            cases.append(a.tolist())
    if shapes == [base_shape] and len(base_shape) == 1 and base_shape[0] != 1:
        cases.append([])
    return st.sampled_from(cases)


def unknown_keys(known: Iterable[str]) -> st.SearchStrategy[str]:
    names = set(known)
    return st.from_regex(r"[a-z][a-z0-9_]{0,10}", fullmatch=True).filter(
        lambda k: k not in names and k not in ("kind", "python", "identification",
                                                "nominal_scale"))


# --------------------------------------------------------------------------------------
# TOML text of a value
# --------------------------------------------------------------------------------------
class NotToml(Exception):
    """The value has no TOML form (None, an object, bytes)."""


def toml_value(v: Any) -> str:
    if isinstance(v, bool | np.bool_):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        x = float(v)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    if isinstance(v, str):  # (JSON's escapes, but no surrogate pairs: TOML has \U)
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(v, np.ndarray):
        return toml_value(v.tolist())
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise NotToml(repr(v))


def toml_text(sections: dict[str, dict[str, Any]]) -> str:
    out = []
    for name, table in sections.items():
        out.append(f"[{name}]")
        out += [f"{k} = {toml_value(v)}" for k, v in table.items()]
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------------------
# the outcome of one input
# --------------------------------------------------------------------------------------
def same_value(given: Any, shown: Any) -> bool:
    """``shown`` (the refusal's value) is ``given`` in some form (a list for an array, a
    float for an int, the value itself)."""
    if given is shown:
        return True
    try:
        a = np.asarray(given, dtype=float)
        b = np.asarray(shown, dtype=float)
        if a.shape == b.shape and np.array_equal(a, b, equal_nan=True):
            return True
    except (TypeError, ValueError):
        pass
    try:
        return bool(given == shown) or repr(given) == repr(shown)
    except Exception:  # an array compared with a list
        return repr(given) == repr(shown)


class Violation(AssertionError):
    """An input handled otherwise than the project's rule says."""


@dataclass
class Tally:
    """What a run of the properties saw."""

    counts: Counter[str]
    examples: dict[str, list[str]]

    def add(self, what: str, detail: str = "") -> None:
        self.counts[what] += 1
        if detail and len(self.examples.setdefault(what, [])) < 20:
            self.examples[what].append(detail)

    def write(self, path: str) -> None:
        with open(path, "w", encoding="utf-8") as f:
            json.dump({"counts": dict(self.counts), "examples": self.examples}, f, indent=1)


TALLY = Tally(Counter(), {})


def check_refusal(exc: BaseException, field: str | tuple[str, ...], value: Any,
                  where: str) -> None:
    """``exc`` is a ConfigError naming ``field`` (or one of them), ``value`` and what is
    allowed, in one line."""
    names = (field,) if isinstance(field, str) else field
    if isinstance(exc, ConfigError) and exc.field in names:
        field = exc.field
    if not isinstance(exc, ConfigError):
        raise Violation(f"{where}: {type(exc).__name__} instead of a ConfigError for "
                        f"{field} = {value!r}: {exc}")
    msg = str(exc)
    if exc.field != field:
        raise Violation(f"{where}: the refusal of {field} = {value!r} names {exc.field!r}: "
                        f"{msg}")
    if not msg.startswith(f"{field} = ") or "is not allowed: " not in msg or "\n" in msg:
        raise Violation(f"{where}: malformed message for {field}: {msg!r}")
    if not str(exc.allowed).strip():
        raise Violation(f"{where}: {field}: the message says nothing of what is allowed")
    if not same_value(value, exc.value):
        raise Violation(f"{where}: {field} = {value!r} refused showing another value "
                        f"{exc.value!r}")


def outcome(call: Callable[[], Any], *, valid_input: bool, field: Any, value: Any,
            where: str, allow: Callable[[ConfigError], bool] = lambda e: False) -> Any:
    """Run ``call`` on one input and check what happened; tally it. A valid input must be
    accepted (or refused as ``allow`` permits: a relation between rows); an invalid one
    refused by a ConfigError about ``field``. Returns the call's result (None if
    refused)."""
    TALLY.add("inputs")
    try:
        result = call()
    except ConfigError as exc:
        TALLY.add("refusals")
        if valid_input:
            if allow(exc):
                TALLY.add("refusals by a relation between options")
                return None
            TALLY.add("valid inputs refused", f"{where}: {exc}")
            raise Violation(f"{where}: a valid input refused: {exc}") from exc
        try:
            check_refusal(exc, field or "", value, where)
        except Violation as v:
            TALLY.add("tracebacks", str(v))
            raise
        return None
    except Violation:
        raise
    except Exception as exc:
        TALLY.add("tracebacks", f"{where}: {field} = {value!r}: "
                  + "".join(traceback.format_exception_only(exc)).strip())
        raise Violation(f"{where}: {type(exc).__name__} for {field} = {value!r}: {exc}") \
            from exc
    if not valid_input:
        TALLY.add("invalid accepted", f"{where}: {field} = {value!r}")
        raise Violation(f"{where}: the invalid {field} = {value!r} was accepted")
    TALLY.add("accepted")
    return result
