"""Performance metrics: pure functions of a :class:`~nsmc.sim.result.SimulationResult`.

Every metric is computed per joint over an optional time window ``window=(t0, t1)``
that keeps the samples with ``t0 <= t < t1`` (``None``: the whole run) and returns a
float array of shape (m,) unless stated otherwise. Nothing here simulates or plots.

The torque ``u`` of a result is held constant over each sample interval (ZOH), so
integrals of ``u`` over time are exact sums ``sum_k u_k^2 Ts``; tracking errors are
sampled values ``e_k = q_d(t_k) - q(t_k)`` and their averages are sample means.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError
from .plants.base import DynamicsModel
from .sim.result import SimulationResult

FloatArray = NDArray[np.float64]
Window = tuple[float, float] | Sequence[float] | None

SIGNALS = ("u", "u_cmd")
#: S_b for the reaching time of a controller without its own ``boundary_layer``: the
#: paper NSMC's (docs/reproduction.md)
DEFAULT_BOUNDARY_LAYER = 0.5

__all__ = [
    "DEFAULT_BOUNDARY_LAYER", "METRICS", "Metric", "MetricContext", "SIGNALS",
    "CYCLES_SKIPPED", "chattering_index", "cycle_windows", "cycles_to_settle", "evaluate",
    "metric_names", "per_cycle", "register_metric", "window_slice", "worst_after",
    "control_energy",
    "control_rms",
    "cycle_rms_error", "hf_power_ratio", "max_abs_error", "reaching_time", "rms_error",
    "rms_velocity_error", "saturation_fraction", "summary", "true_equivalent_control",
    "ueq_correlation", "ueq_relative_error",
]


# --------------------------------------------------------------------------------------
# input handling
# --------------------------------------------------------------------------------------
def _check_result(result: SimulationResult) -> int:
    t = np.asarray(result.t)
    if t.ndim != 1 or t.size == 0:
        raise ConfigError("result", f"t of shape {t.shape}", "a result with at least one sample")
    return int(t.size)


def _sample_time(result: SimulationResult) -> float:
    """Sample interval Ts (s) of the result: its ``params['Ts']`` or t[1] - t[0]."""
    Ts = result.Ts
    if not (math.isfinite(Ts) and Ts > 0):
        raise ConfigError("result.t", f"{result.t.size} sample(s)",
                          "a result with a positive sample interval (params['Ts'] or >= 2 "
                          "samples)")
    return Ts


def window_slice(result: SimulationResult, window: Window) -> slice:
    """Indices of the samples with t0 <= t < t1 (t is increasing; None: every sample),
    ConfigError for a window without samples. A new metric selects its samples with it."""
    N = _check_result(result)
    if window is None:
        return slice(0, N)
    try:
        t0, t1 = (float(x) for x in window)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ConfigError("window", window, "None or a pair (t0, t1) of times in s") from None
    if math.isnan(t0) or math.isnan(t1) or not t0 < t1:
        raise ConfigError("window", window, "a pair (t0, t1) with t0 < t1, s")
    t = np.asarray(result.t, dtype=float)
    # tolerance against rounding in t_k = t0 + k Ts, so grid-aligned bounds select exactly
    tol = max(1e-9 * result.Ts, 1e-12)
    k0 = int(np.searchsorted(t, t0 - tol, side="left"))
    k1 = int(np.searchsorted(t, t1 - tol, side="left"))
    if k1 <= k0:
        raise ConfigError("window", window,
                          f"a window containing samples (the run has t in [{t[0]:g}, {t[-1]:g}] s)")
    return slice(k0, k1)


def _per_joint(name: str, value: ArrayLike, m: int, *, positive: bool = True) -> FloatArray:
    """A scalar or (m,) array broadcast to (m,), finite and > 0 (or >= 0)."""
    try:
        a = np.broadcast_to(np.asarray(value, dtype=float), (m,)).copy()
    except (TypeError, ValueError):
        raise ConfigError(name, value, f"a number or {m} numbers") from None
    ok = np.all(a > 0) if positive else np.all(a >= 0)
    if not (np.all(np.isfinite(a)) and ok):
        raise ConfigError(name, value, f"finite number(s) {'>' if positive else '>='} 0")
    return a


def _number(name: str, value: Any, allowed: str, lower: float, *, strict: bool) -> float:
    """A finite float > lower (strict) or >= lower."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(name, value, allowed) from None
    if not (math.isfinite(x) and (x > lower if strict else x >= lower)):
        raise ConfigError(name, value, allowed)
    return x


def _signal(result: SimulationResult, signal: str) -> FloatArray:
    if signal == "u":
        return np.asarray(result.u, dtype=float)
    if signal == "u_cmd":
        if "u_cmd" not in result.diagnostics:
            raise ConfigError("signal", signal, "'u' (this result has no 'u_cmd' diagnostics)")
        return np.asarray(result.diagnostics["u_cmd"], dtype=float)
    raise ConfigError("signal", signal, f"one of {SIGNALS}")


def _rms(x: FloatArray) -> FloatArray:
    return np.sqrt(np.mean(np.square(x), axis=0))


# --------------------------------------------------------------------------------------
# tracking
# --------------------------------------------------------------------------------------
def rms_error(result: SimulationResult, window: Window = None) -> FloatArray:
    """RMS position error per joint: sqrt(mean_k (q_d,k - q_k)^2).

    Parameters
    ----------
    result : SimulationResult
        The run.
    window : (float, float), optional
        Keep samples with t0 <= t < t1, s. None: the whole run.

    Returns
    -------
    ndarray (m,)
        RMS of e = q_d - q, rad.
    """
    sl = window_slice(result, window)
    return _rms(result.q_d[sl] - result.q[sl])


def max_abs_error(result: SimulationResult, window: Window = None) -> FloatArray:
    """Largest absolute position error per joint: max_k |q_d,k - q_k|.

    Parameters
    ----------
    result : SimulationResult
        The run.
    window : (float, float), optional
        Keep samples with t0 <= t < t1, s. None: the whole run.

    Returns
    -------
    ndarray (m,)
        max |e|, rad.
    """
    sl = window_slice(result, window)
    return np.max(np.abs(result.q_d[sl] - result.q[sl]), axis=0)


def rms_velocity_error(result: SimulationResult, window: Window = None) -> FloatArray:
    """RMS velocity error per joint: sqrt(mean_k (q_d',k - q'_k)^2).

    Parameters
    ----------
    result : SimulationResult
        The run.
    window : (float, float), optional
        Keep samples with t0 <= t < t1, s. None: the whole run.

    Returns
    -------
    ndarray (m,)
        RMS of e' = q_d' - q', rad/s.
    """
    sl = window_slice(result, window)
    return _rms(result.dq_d[sl] - result.dq[sl])


def cycle_rms_error(result: SimulationResult, period: float) -> FloatArray:
    """RMS position error over each complete reference cycle (a learning curve).

    Cycle c holds the samples with c P <= t - t_first < (c + 1) P, where t_first is the
    run's first sample time; only cycles the run covers completely (N Ts >= (c + 1) P)
    are returned.

    Parameters
    ----------
    result : SimulationResult
        The run.
    period : float
        Reference period P, s (e.g. 4.0 for :func:`~nsmc.trajectories.paper_reference`).

    Returns
    -------
    ndarray (n_cycles, m)
        sqrt(mean_{k in cycle c} e_k^2), rad.
    """
    N = _check_result(result)
    Ts = _sample_time(result)
    P = _number("period", period, f"a number of seconds >= the sample interval {Ts:g}",
                Ts * (1.0 - 1e-9), strict=False)
    covered = N * Ts
    n_cycles = int(math.floor(covered / P + 1e-9))
    if n_cycles < 1:
        raise ConfigError("period", period,
                          f"a period no longer than the run ({covered:g} s)")
    # cycle index of each sample; the tolerance keeps grid-aligned boundaries exact
    c = np.floor((result.t - result.t[0]) / P + 1e-9 * Ts / P).astype(np.int64)
    keep = c < n_cycles
    e2 = np.square(result.q_d[keep] - result.q[keep])
    counts = np.bincount(c[keep], minlength=n_cycles).astype(float)
    m = result.n_joints
    out = np.empty((n_cycles, m))
    for j in range(m):
        out[:, j] = np.bincount(c[keep], weights=e2[:, j], minlength=n_cycles)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt(out / counts[:, None])


def cycle_windows(result: SimulationResult, period: float) -> list[tuple[float, float]]:
    """The complete reference cycles of the run, [t_first + c P, t_first + (c + 1) P), s
    (the cycles of :func:`cycle_rms_error`); empty if none fits."""
    N = _check_result(result)
    Ts = _sample_time(result)
    if not (math.isfinite(period) and period >= Ts * (1.0 - 1e-9)):
        return []
    n_cycles = int(math.floor(N * Ts / period + 1e-9))
    t0 = float(result.t[0])
    return [(t0 + c * period, t0 + (c + 1) * period) for c in range(n_cycles)]


def per_cycle(result: SimulationResult, period: float,
              metric: Callable[[SimulationResult, Window], FloatArray]) -> FloatArray:
    """``metric(result, window)`` over each complete reference cycle: (n_cycles, m)."""
    windows = cycle_windows(result, period)
    if not windows:
        return np.zeros((0, result.n_joints))
    return np.stack([metric(result, w) for w in windows])


def worst_after(values: FloatArray, skip: int) -> FloatArray:
    """Per joint, the largest of a per-cycle series after its first ``skip`` cycles
    (NaN if the run has no cycle after them)."""
    rest = values[skip:]
    if rest.shape[0] == 0:
        return np.full(values.shape[1], np.nan)
    return np.max(rest, axis=0)


def cycles_to_settle(result: SimulationResult, period: float, factor: float = 2.0
                     ) -> FloatArray:
    """Per joint, the number of cycles after which every cycle's RMS error stays within
    ``factor`` times the final cycle's (1: from the first cycle on; NaN without a full
    cycle)."""
    curve = per_cycle(result, period, rms_error)
    if curve.shape[0] == 0:
        return np.full(result.n_joints, np.nan)
    out = np.empty(curve.shape[1])
    for j in range(curve.shape[1]):
        above = np.flatnonzero(curve[:, j] > factor * curve[-1, j])
        out[j] = 1.0 if above.size == 0 else float(above[-1] + 2)
    return out


# --------------------------------------------------------------------------------------
# control effort and chattering
# --------------------------------------------------------------------------------------
def chattering_index(result: SimulationResult, window: Window = None,
                     signal: str = "u") -> FloatArray:
    """Total variation of the torque per second: sum_k |u_k - u_{k-1}| / T.

    The sum runs over the samples k in the window; the jump into the window's first
    sample from the sample before it is included when the run has one, so that the
    index is the total variation of the held (ZOH) torque over the window and is
    additive over adjacent windows. T = N_w Ts is the time the window's N_w samples
    cover (t1 - t0 for a window aligned with the sample grid and inside the run).
    For a whole run of N samples the sum has N - 1 terms.

    Parameters
    ----------
    result : SimulationResult
        The run.
    window : (float, float), optional
        Keep samples with t0 <= t < t1, s. None: the whole run.
    signal : {"u", "u_cmd"}
        "u": the torque applied to the plant; "u_cmd": the controller's output before
        delay and saturation (``diagnostics["u_cmd"]``).

    Returns
    -------
    ndarray (m,)
        Total variation per second, N m/s.
    """
    sl = window_slice(result, window)
    u = _signal(result, signal)
    Ts = _sample_time(result)
    start = max(sl.start - 1, 0)
    tv = np.sum(np.abs(np.diff(u[start:sl.stop], axis=0)), axis=0)
    return tv / ((sl.stop - sl.start) * Ts)


def hf_power_ratio(result: SimulationResult, window: Window = None, cutoff: float = 50.0,
                   signal: str = "u") -> FloatArray:
    """Share of the torque's power above ``cutoff`` Hz, in [0, 1].

    With x = u - mean(u) over the window's N samples and X_k its DFT, the one-sided
    periodogram P_k = w_k |X_k|^2 at f_k = k / (N Ts), k = 0..floor(N/2) (w_k = 2, except
    w = 1 at f = 0 and at the Nyquist frequency for even N) gives

        ratio = sum_{f_k > cutoff} P_k / sum_k P_k.

    A single rectangular-window periodogram is used rather than Welch's method: by
    Parseval its bins partition the sample variance of u exactly, so the ratio is a
    true share of the power with no segment length to choose, and bursts of ringing at
    the edges of the window (e.g. the initial transient) are not tapered away as a Hann
    window would. Welch's averaging lowers the variance of a spectral *density*
    estimate, which the integral over a band does not need. The cost is leakage for
    tones between frequency bins (resolution 1/(N Ts)), which matters only for tones
    within a few bins of the cutoff.

    Parameters
    ----------
    result : SimulationResult
        The run.
    window : (float, float), optional
        Keep samples with t0 <= t < t1, s. None: the whole run.
    cutoff : float
        Frequency above which power counts as high-frequency, Hz (> 0). A cutoff at or
        above the Nyquist frequency 1/(2 Ts) gives 0: nothing is observable there.
    signal : {"u", "u_cmd"}
        Applied or commanded torque (see :func:`chattering_index`).

    Returns
    -------
    ndarray (m,)
        Power share above the cutoff (dimensionless); NaN for a joint whose torque is
        constant over the window (no power to share).
    """
    sl = window_slice(result, window)
    u = _signal(result, signal)[sl]
    Ts = _sample_time(result)
    fc = _number("cutoff", cutoff, "a frequency > 0, Hz", 0.0, strict=True)
    N = u.shape[0]
    x = u - np.mean(u, axis=0)
    P = np.square(np.abs(np.fft.rfft(x, axis=0)))
    f = np.fft.rfftfreq(N, Ts)
    w = np.full(f.size, 2.0)
    w[0] = 1.0
    if N % 2 == 0:
        w[-1] = 1.0
    P *= w[:, None]
    total = np.sum(P, axis=0)
    high = np.sum(P[f > fc], axis=0)
    constant = np.ptp(u, axis=0) == 0
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.clip(high / total, 0.0, 1.0)
    ratio[constant] = np.nan
    return ratio


def control_rms(result: SimulationResult, window: Window = None) -> FloatArray:
    """RMS applied torque per joint: sqrt(mean_k u_k^2).

    Parameters
    ----------
    result : SimulationResult
        The run.
    window : (float, float), optional
        Keep samples with t0 <= t < t1, s. None: the whole run.

    Returns
    -------
    ndarray (m,)
        RMS torque, N m.
    """
    sl = window_slice(result, window)
    return _rms(np.asarray(result.u[sl], dtype=float))


def control_energy(result: SimulationResult, window: Window = None) -> FloatArray:
    """Integral of the squared applied torque: int u^2 dt = sum_k u_k^2 Ts (exact for ZOH).

    Parameters
    ----------
    result : SimulationResult
        The run.
    window : (float, float), optional
        Keep samples with t0 <= t < t1, s. None: the whole run.

    Returns
    -------
    ndarray (m,)
        Control energy, N^2 m^2 s.
    """
    sl = window_slice(result, window)
    Ts = _sample_time(result)
    return np.sum(np.square(np.asarray(result.u[sl], dtype=float)), axis=0) * Ts


def saturation_fraction(result: SimulationResult, tau_max: ArrayLike, window: Window = None,
                        tol: float = 1e-9) -> FloatArray:
    """Fraction of samples at the torque limit: mean_k [ |u_i,k| >= tau_max,i - tol ].

    Parameters
    ----------
    result : SimulationResult
        The run.
    tau_max : float or array (m,)
        Actuator torque limits, N m (> 0).
    window : (float, float), optional
        Keep samples with t0 <= t < t1, s. None: the whole run.
    tol : float
        Slack below the limit that still counts as saturated, N m (>= 0).

    Returns
    -------
    ndarray (m,)
        Fraction of samples in [0, 1].
    """
    sl = window_slice(result, window)
    lim = _per_joint("tau_max", tau_max, result.n_joints)
    tol_ = _number("tol", tol, "a number >= 0, N m", 0.0, strict=False)
    u = np.abs(np.asarray(result.u[sl], dtype=float))
    return np.mean(u >= lim - tol_, axis=0)


# --------------------------------------------------------------------------------------
# sliding mode
# --------------------------------------------------------------------------------------
def reaching_time(result: SimulationResult, boundary_layer: ArrayLike,
                  dwell: float = 0.1) -> FloatArray:
    """Time at which each sliding variable first enters the boundary layer and stays
    there for at least ``dwell`` (it may leave later).

    For joint j: the first sample time t_k (measured from the run's first sample) such
    that |S_j| <= boundary_layer_j at every sample from t_k to at least t_k + dwell,
    i.e. the run of samples inside the layer that starts at t_k lasts until a sample at
    or after t_k + dwell. A stay that is cut short by the end of the run is not
    confirmed. Uses ``diagnostics["S"]``.

    Parameters
    ----------
    result : SimulationResult
        The run.
    boundary_layer : float or array (m,)
        Half-width of the layer around S = 0 (> 0), in the units of S (rad/s for
        G = [Lambda I]).
    dwell : float
        How long S must stay in the layer, s (>= 0; 0: the first sample inside).

    Returns
    -------
    ndarray (m,)
        Reaching time, s; NaN for a joint that never settles in the layer, and for
        every joint if the result has no S diagnostics.
    """
    N = _check_result(result)
    m = result.n_joints
    b = _per_joint("boundary_layer", boundary_layer, m)
    dw = _number("dwell", dwell, "a number of seconds >= 0", 0.0, strict=False)
    out = np.full(m, np.nan)
    S = result.diagnostics.get("S")
    if S is None or np.asarray(S).shape != (N, m):
        return out
    t = np.asarray(result.t, dtype=float)
    tol = 1e-9 * result.Ts if N > 1 else 0.0
    inside = np.abs(np.asarray(S, dtype=float)) <= b  # NaN compares False
    for j in range(m):
        edges = np.diff(inside[:, j].astype(np.int8), prepend=0, append=0)
        starts = np.flatnonzero(edges == 1)
        ends = np.flatnonzero(edges == -1) - 1
        ok = np.flatnonzero(t[ends] - t[starts] >= dw - tol)
        if ok.size:
            out[j] = t[starts[ok[0]]] - t[0]
    return out


def _gains(result: SimulationResult, sl: slice, plant: Any) -> FloatArray:
    N = _check_result(result)
    m = result.n_joints
    G = result.diagnostics.get("G")
    if G is None or np.asarray(G).shape != (N, m, 2 * m):
        raise ConfigError("result.diagnostics", sorted(result.diagnostics),
                          f"a result with 'G' diagnostics of shape ({N}, {m}, {2 * m})")
    if not isinstance(plant, DynamicsModel):
        raise ConfigError("plant", plant, "a model with mass_matrix(q) and bias(q, dq)")
    if int(getattr(plant, "n_joints", m)) != m:
        raise ConfigError("plant", plant, f"a model with {m} joints (the result's)")
    return np.asarray(G, dtype=float)[sl]


def _true_ueq(result: SimulationResult, plant: Any, sl: slice) -> FloatArray:
    G = _gains(result, sl, plant)
    m = result.n_joints
    q, dq = result.q[sl], result.dq[sl]
    de = result.dq_d[sl] - dq
    # S' = G_p e' + G_v (q_d'' - q'') = 0 with M q'' + h = U  (13) gives (15):
    # U_eq = M(q) v + h(q, q'),  G_v v = G_v q_d'' + G_p e'
    Gp, Gv = G[:, :, :m], G[:, :, m:]
    rhs = np.einsum("kji,ki->kj", Gp, de)[..., None]
    try:
        w = np.linalg.solve(Gv, rhs)[..., 0]
    except np.linalg.LinAlgError:  # some sample has a singular G_v: mark it, keep the rest
        w = np.full(rhs.shape[:2], np.nan)
        for k in range(rhs.shape[0]):
            try:
                w[k] = np.linalg.solve(Gv[k], rhs[k, :, 0])
            except np.linalg.LinAlgError:
                pass
    v = result.ddq_d[sl] + w
    U = np.empty_like(v)
    for k in range(v.shape[0]):
        U[k] = np.asarray(plant.mass_matrix(q[k])) @ v[k] + np.asarray(plant.bias(q[k], dq[k]))
    return U


def true_equivalent_control(result: SimulationResult, plant: Any) -> FloatArray:
    """Equivalent control (15) of the *simulated* plant along the run, for diagnostics.

    With X = [q; q'], F = [q'; -M^-1 h], B = [0; M^-1], phi = G X_d and the sliding
    surface G = [G_p G_v] used at each sample (``diagnostics["G"]``, G_v invertible but
    not necessarily diagonal),

        U_eq = -(G B)^-1 (G F(X) - phi') = M(q) v + h(q, q'),
        G_v v = G_v q_d'' + G_p (q_d' - q'),

    the torque that keeps S' = 0 (13); h = C(q, q') q' + f(q') + g(q) is
    ``plant.bias``. It is evaluated on the true state (``result.q``, ``result.dq``), not
    on what the controller measured.

    Parameters
    ----------
    result : SimulationResult
        The run, with ``G`` diagnostics (N, m, 2m).
    plant : model
        The simulated plant (``mass_matrix(q)``, ``bias(q, dq)``); for a run with a
        plant change, pass the plant of the part of the run being examined.

    Returns
    -------
    ndarray (N, m)
        True equivalent control, N m; NaN rows at samples whose G_v is singular.
    """
    return _true_ueq(result, plant, slice(0, _check_result(result)))


def _ueq_pair(result: SimulationResult, plant: Any,
              window: Window) -> tuple[FloatArray, FloatArray]:
    sl = window_slice(result, window)
    U_hat = result.diagnostics.get("U_eq")
    if U_hat is None or np.asarray(U_hat).shape != result.q.shape:
        raise ConfigError("result.diagnostics", sorted(result.diagnostics),
                          f"a result with 'U_eq' diagnostics of shape {result.q.shape}")
    return np.asarray(U_hat, dtype=float)[sl], _true_ueq(result, plant, sl)


def ueq_relative_error(result: SimulationResult, plant: Any,
                       window: Window = None) -> FloatArray:
    """Relative RMS error of the controller's equivalent control per joint.

        ||U_eq_hat - U_eq||_rms / ||U_eq||_rms

    with U_eq_hat = ``diagnostics["U_eq"]`` (NN1's estimate, or the nominal model's)
    and U_eq from :func:`true_equivalent_control`.

    Parameters
    ----------
    result : SimulationResult
        The run, with ``U_eq`` and ``G`` diagnostics.
    plant : model
        The simulated plant.
    window : (float, float), optional
        Keep samples with t0 <= t < t1, s. None: the whole run.

    Returns
    -------
    ndarray (m,)
        Dimensionless; NaN where the true U_eq is zero over the window.
    """
    U_hat, U = _ueq_pair(result, plant, window)
    num, den = _rms(U_hat - U), _rms(U)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def ueq_correlation(result: SimulationResult, plant: Any, window: Window = None) -> FloatArray:
    """Pearson correlation per joint of U_eq_hat (``diagnostics["U_eq"]``) and the true U_eq.

        r = sum_k a_k b_k / sqrt(sum_k a_k^2 sum_k b_k^2),  a = U_eq_hat - mean, b = U_eq - mean

    Parameters
    ----------
    result : SimulationResult
        The run, with ``U_eq`` and ``G`` diagnostics.
    plant : model
        The simulated plant.
    window : (float, float), optional
        Keep samples with t0 <= t < t1, s. None: the whole run.

    Returns
    -------
    ndarray (m,)
        r in [-1, 1] (dimensionless); NaN where either signal is constant over the window.
    """
    U_hat, U = _ueq_pair(result, plant, window)
    a = U_hat - np.mean(U_hat, axis=0)
    b = U - np.mean(U, axis=0)
    den = np.sqrt(np.sum(a * a, axis=0) * np.sum(b * b, axis=0))
    constant = (np.ptp(U_hat, axis=0) == 0) | (np.ptp(U, axis=0) == 0) | ~(den > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.clip(np.sum(a * b, axis=0) / den, -1.0, 1.0)
    r[constant] = np.nan
    return r


# --------------------------------------------------------------------------------------
# The metric registry: every table, CSV, sweep row and claim reads it
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MetricContext:
    """What a registered metric may use besides the result.

    Attributes
    ----------
    window : (float, float) or None
        The evaluation window, s (the final cycle in reports).
    tau_max : array (m,)
        Actuator torque limits, N m.
    boundary_layer : float or array (m,)
        S_b for reaching times, units of S.
    plant : model or None
        The simulated plant, for metrics that compare with its true dynamics.
    period : float
        The reference's period, s (inf if it does not repeat), for per-cycle metrics.
    """

    window: Window
    tau_max: Any
    boundary_layer: Any = DEFAULT_BOUNDARY_LAYER
    plant: Any = None
    period: float = float("inf")


@dataclass(frozen=True)
class Metric:
    """A registered per-joint metric.

    Attributes
    ----------
    name : str
        Key in metrics.json, the CSV and sweep rows.
    compute : callable
        ``compute(result, ctx) -> array (m,)``.
    unit : str
        Unit of the value (for tables and docs).
    title : str
        Column title in reports.
    needs : frozenset of str
        Capabilities of the controller it needs (``"sliding_variable"``,
        ``"equivalent_control"``), ``"plant"`` if it needs the true plant and
        ``"periodic"`` if it needs a repeating reference; where one is missing the
        metric is reported as None (not defined), never guessed.
    table : bool
        Shown in report tables (every metric goes into JSON and CSV).
    """

    name: str
    compute: Callable[[SimulationResult, MetricContext], Any]
    unit: str
    title: str
    needs: frozenset[str] = field(default_factory=frozenset)
    table: bool = True


METRICS: dict[str, Metric] = {}


def register_metric(name: str, *, unit: str, title: str, needs: Sequence[str] = (),
                    table: bool = True) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator registering ``compute(result, ctx) -> (m,)`` as metric ``name``;
    registration order is report column order."""
    allowed = {"sliding_variable", "equivalent_control", "plant", "periodic"}
    if not set(needs) <= allowed:
        raise ValueError(f"metric {name!r}: needs {sorted(needs)} not within {sorted(allowed)}")

    def decorate(fn: Callable[..., Any]) -> Callable[..., Any]:
        METRICS[name] = Metric(name, fn, unit, title, frozenset(needs), table)
        return fn

    return decorate


def metric_names(table_only: bool = False) -> list[str]:
    """Registered metric names in order (only the report-table ones if asked)."""
    return [k for k, v in METRICS.items() if v.table or not table_only]


def _applies(metric: Metric, result: SimulationResult, ctx: MetricContext) -> bool:
    caps = result.capabilities
    for need in metric.needs:
        if need == "plant":
            if ctx.plant is None:
                return False
        elif need == "periodic":
            if not math.isfinite(ctx.period):
                return False
        elif not caps.get(need, False):
            return False
    return True


def evaluate(result: SimulationResult, ctx: MetricContext,
             names: Sequence[str] | None = None) -> dict[str, list[float] | None]:
    """Every registered metric (or ``names``) of ``result``, per joint, as lists of
    floats; None where the metric is not defined for this controller or context (see
    :attr:`Metric.needs`). NaN values are kept as float NaN."""
    out: dict[str, list[float] | None] = {}
    for name in (list(METRICS) if names is None else names):
        metric = METRICS[name]
        if not _applies(metric, result, ctx):
            out[name] = None
            continue
        out[name] = [float(x) for x in np.asarray(metric.compute(result, ctx), float)]
    return out


register_metric("rms_error", unit="rad", title="RMS e (rad)")(
    lambda r, c: rms_error(r, c.window))
register_metric("max_abs_error", unit="rad", title="max abs e (rad)")(
    lambda r, c: max_abs_error(r, c.window))
register_metric("rms_velocity_error", unit="rad/s", title="RMS e' (rad/s)", table=False)(
    lambda r, c: rms_velocity_error(r, c.window))
register_metric("chattering_index", unit="N m/s", title="chattering index (N m/s)")(
    lambda r, c: chattering_index(r, c.window))
register_metric("hf_power_ratio", unit="1", title="HF power ratio")(
    lambda r, c: hf_power_ratio(r, c.window))
register_metric("control_rms", unit="N m", title="RMS u (N m)")(
    lambda r, c: control_rms(r, c.window))
register_metric("peak_control", unit="N m", title="max abs u (N m)", table=False)(
    lambda r, c: np.max(np.abs(np.asarray(r.u, float)[window_slice(r, c.window)]), axis=0))
register_metric("control_energy", unit="N^2 m^2 s", title="int u^2 dt", table=False)(
    lambda r, c: control_energy(r, c.window))
register_metric("saturation_fraction", unit="1", title="saturated fraction")(
    lambda r, c: saturation_fraction(r, c.tau_max, c.window))
# a time since the run's start: measured on the whole run, not the window
register_metric("reaching_time", unit="s", title="reaching time (s)",
                needs=("sliding_variable",))(
    lambda r, c: reaching_time(r, c.boundary_layer))
register_metric("ueq_relative_error", unit="1", title="U_eq rel. error",
                needs=("equivalent_control", "plant"))(
    lambda r, c: ueq_relative_error(r, c.plant, c.window))
register_metric("ueq_correlation", unit="1", title="U_eq corr.",
                needs=("equivalent_control", "plant"))(
    lambda r, c: ueq_correlation(r, c.plant, c.window))


# beyond the final cycle: the transient and the worst cycle, as learning can burst
#: cycles left out of the worst-cycle metrics (the initial transient)
CYCLES_SKIPPED = 3
register_metric("worst_cycle_rms_error", unit="rad",
                title=f"worst-cycle RMS e after cycle {CYCLES_SKIPPED} (rad)",
                needs=("periodic",))(
    lambda r, c: worst_after(per_cycle(r, c.period, rms_error), CYCLES_SKIPPED))
register_metric("worst_cycle_chattering_index", unit="N m/s",
                title=f"worst-cycle chattering after cycle {CYCLES_SKIPPED} (N m/s)",
                needs=("periodic",))(
    lambda r, c: worst_after(per_cycle(r, c.period, chattering_index), CYCLES_SKIPPED))
register_metric("worst_cycle_saturation_fraction", unit="1",
                title=f"worst-cycle saturated fraction after cycle {CYCLES_SKIPPED}",
                needs=("periodic",), table=False)(
    lambda r, c: worst_after(per_cycle(
        r, c.period, lambda rr, w: saturation_fraction(rr, c.tau_max, w)), CYCLES_SKIPPED))
register_metric("cycles_to_settle", unit="cycles",
                title="cycles until within 2x of the final cycle", needs=("periodic",))(
    lambda r, c: cycles_to_settle(r, c.period))


def summary(result: SimulationResult, *, tau_max: ArrayLike, boundary_layer: ArrayLike,
            plant: Any = None, window: Window = None) -> dict[str, list[float] | None]:
    """Every registered metric over ``window`` (see :func:`evaluate`)."""
    return evaluate(result, MetricContext(window=window, tau_max=tau_max,
                                          boundary_layer=boundary_layer, plant=plant))
