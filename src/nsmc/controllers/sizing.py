"""What the baselines' sizing rules share: the default surface, validation of gains and
limits, the plant's torque limits (refused when infinite, naming the gains to give) and
the reference's scales. Each rule uses only what a user knows: torque limits, the
reference's maxima, the sample time.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..trajectories import reference_bounds
from .base import as_matrix

#: the surface of the NSMC default for every joint: S_i = 20 e_i + e_i'
SURFACE_SLOPE = 20.0
#: reference time scale used when a sizing rule is given no reference: omega = pi rad/s
DEFAULT_OMEGA = math.pi


def default_surface(m: int) -> np.ndarray:
    """G = [20 I, I]: S_i = 20 e_i + e_i' (the NSMC default surface)."""
    eye = np.eye(m)
    return np.hstack([SURFACE_SLOPE * eye, eye])


def check_surface(name: str, G: Any, m: int) -> np.ndarray:
    """G as an (m, 2m) array whose velocity block is diagonal with positive entries
    (None: :func:`default_surface`)."""
    if G is None:
        return default_surface(m)
    a = as_matrix(f"{name}.G", G, (m, 2 * m))
    Gv = a[:, m:]
    if not np.array_equal(Gv, np.diag(np.diag(Gv))) or np.any(np.diag(Gv) <= 0):
        raise ConfigError(f"{name}.G", a.tolist(),
                          "velocity block G[:, m:] diagonal with positive entries")
    return a


def positive(name: str, value: Any, m: int, allow_zero: bool = False) -> np.ndarray:
    """An (m,) array of finite numbers > 0 (>= 0 with ``allow_zero``); a scalar is
    broadcast."""
    a = as_matrix(name, value, (m,))
    if np.any(a < 0) or (not allow_zero and np.any(a == 0)):
        raise ConfigError(name, value, f"numbers {'>=' if allow_zero else '>'} 0")
    return a


def optional_limit(name: str, value: Any, m: int) -> np.ndarray:
    """None (no limit: inf) or an (m,) array of numbers > 0."""
    if value is None:
        return np.full(m, np.inf)
    return positive(name, value, m)


def torque_limits(plant: Any, kind: str, gains: tuple[str, ...]) -> np.ndarray:
    """The plant's finite, positive torque limits (m,), or ConfigError naming the
    config keys (``controller.<gain>``) to give instead."""
    a = finite_limits(plant)
    if a is None:
        tau = getattr(plant, "tau_max", None)
        keys = ", ".join(f"controller.{g}" for g in gains)
        raise ConfigError("plant.tau_max", tau if tau is None else np.asarray(tau).tolist(),
                          f"finite torque limits > 0 for the {kind} sizing rule, or give "
                          f"{keys}")
    return a


def finite_limits(plant: Any) -> np.ndarray | None:
    """The plant's torque limits if all are finite and > 0, else None."""
    try:
        a = np.broadcast_to(np.asarray(getattr(plant, "tau_max", None), dtype=float),
                            (int(plant.n_joints),)).copy()
    except (TypeError, ValueError):
        return None
    return a if bool(np.all(np.isfinite(a)) and np.all(a > 0)) else None


def reference_scales(reference: Any, m: int) -> tuple[np.ndarray, np.ndarray]:
    """(v, omega) per joint: the reference's peak velocity (rad/s) and its time scale
    omega = max|q_d''| / max|q_d'| (rad/s); without a reference (or a joint at rest)
    v = 1 rad/s and omega = DEFAULT_OMEGA."""
    v = np.ones(m)
    w = np.full(m, DEFAULT_OMEGA)
    if reference is not None:
        b = reference_bounds(reference)
        dq = np.broadcast_to(np.asarray(b.dq, float), (m,))
        ddq = np.broadcast_to(np.asarray(b.ddq, float), (m,))
        moving = (dq > 1e-9) & (ddq > 1e-9)
        v = np.where(moving, dq, v)
        w = np.where(moving, ddq / np.where(moving, dq, 1.0), w)
    return v, w


# --------------------------------------------------------------------------------------
# Sizing that sees the arm: the sampled loop's gain per sample from an identification
# --------------------------------------------------------------------------------------
#: the sampled loop gain per sample, slope b_max Ts, a rule's initial gains are held
#: at when an identification shows the torque-sized gains would exceed it. The bound
#: of stability is 2 (a one-sample loop S_k+1 = (1 - g) S_k); at 0.5 an error is
#: halved each sample with a 4x margin for b's change over the workspace and its
#: estimate, and the paper arm's base joint (0.13) is untouched. Chosen on the
#: population seeds 1 and 2 and the standard arms (docs/any_manipulator.md).
LOOP_GAIN = 0.5
#: the same figure at the upper limits an adaptation may drive the gains to
LOOP_GAIN_LIMIT = 1.5
#: NO_IDENTIFICATION_NOTE is printed once where a rule sizes without one
NO_IDENTIFICATION_NOTE = ("sized from the torque limits alone: without an identification "
                          "(nsmc identify) the rule cannot see the sampled loop's gain "
                          "K b Ts, which spans four decades across arms")


def slope_factor(slope: Any, identification: Any, Ts: float,
                 loop_gain: float = LOOP_GAIN) -> np.ndarray:
    """Per joint, the factor in (0, 1] that brings a feedback slope (N m per rad/s of
    velocity error at small errors) to a sampled loop gain slope b_max Ts of at most
    ``loop_gain``; 1 without an identification or where the slope already is."""
    s = np.asarray(slope, float)
    if identification is None:
        return np.ones_like(s)
    g = identification.loop_gain(s, Ts)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(g > loop_gain, loop_gain / g, 1.0)
    return f
