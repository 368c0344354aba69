"""Options of the C export for a firmware loop: a symbol prefix, the floating-point type,
a torque clamp and a guard against non-finite inputs.

Each option is checked here (a ConfigError naming it) and turned into C text here; with
none given the export is the default one, unchanged (``nsmc_step``, double, no clamp,
no guard).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError

DEFAULT_PREFIX = "nsmc"
REALS = ("double", "float")
#: the C99 <math.h> functions the ports call, and their float versions
MATH_FUNCTIONS = ("tanh", "exp", "sin", "cos", "pow", "fabs", "sqrt")
_PREFIX = re.compile(r"[a-z][a-z0-9_]{0,30}")
# a decimal floating constant: digits with a point and/or an exponent, not inside a name
_FLOAT_LITERAL = re.compile(r"(?<![\w.])(\d+\.\d*(?:[eE][-+]?\d+)?|\d+[eE][-+]?\d+)(?![\w.])")

#: nsmc_step's return values with the guard on
STEP_OK, STEP_BAD_INPUT, STEP_BAD_OUTPUT = 0, 1, 2


@dataclass(frozen=True)
class ExportOptions:
    """What the export adds around the ported step (checked by :func:`export_options`).

    Attributes
    ----------
    prefix : str
        Prefix of every public name: ``<prefix>_step``, ``<prefix>_reset``,
        ``<PREFIX>_N_JOINTS``, the files ``<prefix>_controller.{h,c}``.
    real : str
        ``"double"`` or ``"float"``: the type of every number of the export.
    tau_max : ndarray or None
        The clamp: tau_i is limited to [-tau_max_i, tau_max_i] after the law; None for none.
    guard : bool
        Non-finite inputs give zero torque, a status and an untouched state.
    """

    prefix: str = DEFAULT_PREFIX
    real: str = "double"
    tau_max: np.ndarray | None = None
    guard: bool = False

    @property
    def macro(self) -> str:
        return self.prefix.upper()

    @property
    def header_name(self) -> str:
        return f"{self.prefix}_controller.h"

    @property
    def source_name(self) -> str:
        return f"{self.prefix}_controller.c"

    @property
    def step_type(self) -> str:
        return "int" if self.guard else "void"


def export_options(n_joints: int, *, prefix: str = DEFAULT_PREFIX, real: str = "double",
                   tau_max: Any = None, nan_guard: bool = False) -> ExportOptions:
    """The checked options (ConfigError naming the keyword otherwise)."""
    if not isinstance(prefix, str) or not _PREFIX.fullmatch(prefix):
        raise ConfigError("prefix", prefix, "a lower-case C identifier of at most 31 "
                                            "characters (a-z first, then a-z, 0-9, _)")
    if real not in REALS:
        raise ConfigError("real", real, " or ".join(REALS))
    if not isinstance(nan_guard, bool):
        raise ConfigError("nan_guard", nan_guard, "true or false")
    limit = None
    if tau_max is not None:
        try:
            limit = np.array(tau_max, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise ConfigError("tau_max", tau_max, f"{n_joints} positive finite torques "
                                                  f"(N m)") from None
        if limit.size == 1:
            limit = np.full(n_joints, float(limit[0]))
        if limit.size != n_joints or not np.all(np.isfinite(limit)) or np.any(limit <= 0):
            raise ConfigError("tau_max", tau_max, f"{n_joints} positive finite torques "
                                                  f"(N m), one a joint")
    return ExportOptions(prefix, real, limit, nan_guard)


def as_real(source: str, real: str) -> str:
    """The C text with every number of type ``real``: for float, ``double`` becomes
    ``float``, each <math.h> call its ``f`` version and each floating constant a float
    constant, so no operation is done in double (``-Wdouble-promotion`` is clean)."""
    if real == "double":
        return source
    out = re.sub(r"\bdouble\b", "float", source)
    out = re.sub(rf"\b({'|'.join(MATH_FUNCTIONS)})\(", r"\1f(", out)
    return _FLOAT_LITERAL.sub(r"\1f", out)
