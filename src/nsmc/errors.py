"""Errors a user can act on."""

from __future__ import annotations

from typing import Any

import numpy as np


class ConfigError(ValueError):
    """A configuration value is not allowed.

    The message names the field, the value given and what is allowed, so the CLI can
    print it as one line and exit with status 2.
    """

    def __init__(self, field: str, value: Any, allowed: str) -> None:
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r} is not allowed: {allowed}")


def real_array(field: str, value: Any, allowed: str) -> np.ndarray:
    """``value`` as a float array if it holds only real numbers (no strings, booleans or
    ragged rows), else ConfigError(field, value, allowed). Shape and finiteness are the
    caller's to check."""
    if isinstance(value, str | bytes):
        raise ConfigError(field, value, allowed)
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):  # ragged rows
        raise ConfigError(field, value, allowed) from None
    if a.dtype.kind not in "iuf" or holds_bool(value):
        raise ConfigError(field, value, allowed)
    return a.astype(float)


def holds_bool(value: Any) -> bool:
    """A true or false anywhere in nested lists or tuples (numpy would read [True, 2.0]
    as the numbers [1.0, 2.0])."""
    if isinstance(value, bool | np.bool_):
        return True
    return isinstance(value, list | tuple) and any(holds_bool(v) for v in value)
