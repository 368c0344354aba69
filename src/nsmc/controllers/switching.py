"""Switching functions of sliding mode control, compiled: sign (11), saturation, and
the shifted sigmoid h (18) that NSMC uses for U_c and inside its networks."""

from __future__ import annotations

import math

from ..compiled import kernel

SWITCH_SIGN = 0
SWITCH_SAT = 1
SWITCH_SIGMOID = 2
#: config names of the switching functions, as their kernel codes
SWITCHINGS = {"sign": SWITCH_SIGN, "sat": SWITCH_SAT, "sigmoid": SWITCH_SIGMOID}


@kernel(inline=True)
def shifted_sigmoid(x):
    """h(x) = 2 / (1 + exp(-x)) - 1 = tanh(x / 2)   (18); tanh is the overflow-safe form."""
    return math.tanh(0.5 * x)


@kernel
def switch(kind, S, phi):
    """sign(S) (11): +1 if S > 0, -1 otherwise; sat(S / phi); or h(S) (18)."""
    if kind == SWITCH_SIGN:
        return 1.0 if S > 0.0 else -1.0
    if kind == SWITCH_SAT:
        v = S / phi
        return 1.0 if v > 1.0 else (-1.0 if v < -1.0 else v)
    return shifted_sigmoid(S)


@kernel
def sign0(x):
    """sign(x) with sign(0) = 0."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)
