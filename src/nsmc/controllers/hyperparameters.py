"""A controller's hyperparameters declared once, as a table (scikit-learn's
``_parameter_constraints``, with the default, the doc and where each is packed).

Each row (:class:`Hyperparameter`) names a constructor keyword, its default, its
constraint (:class:`Integer`, :class:`Real`, :class:`Flag`, :class:`Choice`,
:class:`Matrix`, or any object with ``check``/``allowed``), a one-line doc with units and
equation numbers, and the slot of the compiled parameter vector it is packed into. The
table gives the constructor's signature (:meth:`HyperparameterTable.signature`), the
validation of every value (:meth:`HyperparameterTable.validate`, a ConfigError naming
``<controller>.<name>``, the value and what is allowed) and the rows of
docs/configuration.md (:meth:`HyperparameterTable.markdown`).
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..errors import ConfigError

#: the default of a hyperparameter that must be given (a keyword without a default)
REQUIRED = inspect.Parameter.empty


class Constraint(Protocol):
    """What a value must be: ``check`` returns it validated (floats, arrays) or raises
    ConfigError(field, value, allowed)."""

    def allowed(self, m: int) -> str: ...

    def check(self, field: str, value: Any, m: int) -> Any: ...


def _real(field: str, value: Any, allowed: str) -> float:
    """A real number (no bool, string or array), as a float; NaN passes through."""
    if isinstance(value, bool | np.bool_ | str | bytes):
        raise ConfigError(field, value, allowed)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(field, value, allowed) from None
    if np.ndim(value) != 0:
        raise ConfigError(field, value, allowed)
    return x


@dataclass(frozen=True)
class Integer:
    """An integer (not a bool) >= ``ge``."""

    ge: int

    def allowed(self, m: int) -> str:
        return f"an integer >= {self.ge}"

    def check(self, field: str, value: Any, m: int) -> int:
        if not (isinstance(value, int | np.integer) and not isinstance(value, bool)
                and value >= self.ge):
            raise ConfigError(field, value, self.allowed(m))
        return int(value)


@dataclass(frozen=True)
class Real:
    """A number within an interval (``inf`` allowed only where ``finite`` is False).

    ``ok`` is the interval as a predicate, ``text`` how the error states it; ``zero``
    also admits exactly 0 (an option's "off")."""

    ok: Callable[[float], bool]
    text: str
    finite: bool = True
    zero: bool = False

    def allowed(self, m: int) -> str:
        return self.text

    def check(self, field: str, value: Any, m: int) -> float:
        what = "a finite number" if self.finite else self.text
        x = _real(field, value, what)
        if self.finite and not math.isfinite(x):
            raise ConfigError(field, value, what)
        if not ((self.zero and x == 0.0) or self.ok(x)):
            raise ConfigError(field, x if self.finite else value, self.text)
        return x


def at_least(lo: float, text: str = "", *, finite: bool = True) -> Real:
    """x >= lo."""
    return Real(lambda x: x >= lo, text or f"a number >= {lo:g}", finite)


def above(lo: float, text: str = "", *, finite: bool = True) -> Real:
    """x > lo."""
    return Real(lambda x: x > lo, text or f"a number > {lo:g}", finite)


@dataclass(frozen=True)
class Flag:
    """True or false (a bool or numpy bool)."""

    def allowed(self, m: int) -> str:
        return "true or false"

    def check(self, field: str, value: Any, m: int) -> bool:
        if not isinstance(value, bool | np.bool_):
            raise ConfigError(field, value, self.allowed(m))
        return bool(value)


@dataclass(frozen=True)
class Choice:
    """One of a few strings."""

    options: tuple[str, ...]

    def allowed(self, m: int) -> str:
        return f"one of {self.options}"

    def check(self, field: str, value: Any, m: int) -> str:
        if not (isinstance(value, str) and value in self.options):
            raise ConfigError(field, value, self.allowed(m))
        return value


@dataclass(frozen=True)
class Matrix:
    """Finite real numbers of a shape given by the joint count m (a scalar broadcasts to
    a 1-D shape), each satisfying ``ok`` (stated by ``text``) if given."""

    shape: Callable[[int], tuple[int, ...]]
    ok: Callable[[np.ndarray], bool] | None = None
    text: str = ""

    def allowed(self, m: int) -> str:
        what = f"finite numbers of shape {self.shape(m)}"
        return f"{what}, {self.text}" if self.text else what

    def check(self, field: str, value: Any, m: int) -> np.ndarray:
        from .base import as_matrix

        a = as_matrix(field, value, self.shape(m))
        if self.ok is not None and not self.ok(a):
            raise ConfigError(field, value, self.text)
        return a


@dataclass(frozen=True)
class NominalModel:
    """A model-based controller's own model of the arm: ``mass_matrix(q)`` and
    ``bias(q, dq)`` of m joints (kept as given, not copied)."""

    def allowed(self, m: int) -> str:
        return "a nominal model with mass_matrix(q) and bias(q, dq) of n_joints joints"

    def check(self, field: str, value: Any, m: int) -> Any:
        from .base import check_nominal

        check_nominal(field.rsplit(".", 1)[0], value, m)
        return value


@dataclass(frozen=True)
class Hyperparameter:
    """One row of a controller's table.

    Attributes
    ----------
    name : str
        The constructor keyword (and attribute) name.
    default : object
        The constructor's default.
    constraint : Constraint
        What a value must be.
    doc : str
        One line, with units and equation numbers.
    slot : str or None
        The slot or block of the compiled parameter vector it is packed into (None:
        it sets the initial learned state, or only shapes the others).
    """

    name: str
    default: Any
    constraint: Constraint
    doc: str
    slot: str | None = None


@dataclass(frozen=True)
class HyperparameterTable:
    """The rows of one controller, in constructor order; ``joints`` names the row that
    gives the joint count m the other shapes depend on."""

    controller: str
    rows: Sequence[Hyperparameter]
    joints: str = "n_joints"
    _by_name: dict[str, Hyperparameter] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_name", {r.name: r for r in self.rows})
        if len(self._by_name) != len(self.rows):
            raise ValueError(f"{self.controller}: a hyperparameter is declared twice")

    def __iter__(self) -> Iterator[Hyperparameter]:
        return iter(self.rows)

    def __getitem__(self, name: str) -> Hyperparameter:
        return self._by_name[name]

    @property
    def names(self) -> list[str]:
        return [r.name for r in self.rows]

    def defaults(self) -> dict[str, Any]:
        """The defaults of the rows that have one."""
        return {r.name: r.default for r in self.rows if r.default is not REQUIRED}

    def signature(self) -> inspect.Signature:
        """``(self, *, name=default, ...)``: the constructor's signature."""
        kw = inspect.Parameter.KEYWORD_ONLY
        return inspect.Signature(
            [inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD),
             *(inspect.Parameter(r.name, kw, default=r.default) for r in self.rows)],
            return_annotation=None)

    def given(self, kwargs: Mapping[str, Any]) -> dict[str, Any]:
        """The constructor's keywords completed with the defaults (TypeError on an
        unknown one, as for any Python keyword)."""
        unknown = [k for k in kwargs if k not in self._by_name]
        if unknown:
            raise TypeError(f"{self.controller}() got an unexpected keyword argument "
                            f"{unknown[0]!r}")
        missing = [r.name for r in self.rows if r.default is REQUIRED and r.name not in kwargs]
        if missing:
            raise TypeError(f"{self.controller}() missing a required keyword-only "
                            f"argument: {missing[0]!r}")
        return {r.name: kwargs.get(r.name, r.default) for r in self.rows}

    def validate(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """Every value checked by its row's constraint (joint count first); the checked
        values (floats, arrays, ints, bools, strings) by name."""
        m = self[self.joints].constraint.check(f"{self.controller}.{self.joints}",
                                               values[self.joints], 0)
        out: dict[str, Any] = {self.joints: m}
        for r in self.rows:
            if r.name != self.joints:
                out[r.name] = r.constraint.check(f"{self.controller}.{r.name}",
                                                 values[r.name], m)
        return out

    def markdown(self, m: int = 2) -> list[str]:
        """The table as markdown rows: key, default, allowed (for m joints), slot, doc."""
        lines = ["| key | default | allowed | slot of p | what |", "|---|---|---|---|---|"]
        for r in self.rows:
            default = "(required)" if r.default is REQUIRED else repr(r.default)
            if len(default) > 40:
                default = default[:37] + "..."
            allowed = r.constraint.allowed(m).replace("|", "\\|")
            lines.append(f"| `{r.name}` | {default} | {allowed} | {r.slot or '-'} | "
                         f"{r.doc.replace('|', chr(92) + '|')} |")
        return lines
