"""References t -> (q_d, q_d', q_d''): consistency of the three signals, periodicity,
tables from CSV, and input validation."""

from __future__ import annotations

import re

import numpy as np
import pytest

from nsmc.errors import ConfigError
from nsmc.trajectories import (
    QuinticPointToPoint,
    Sinusoid,
    TableReference,
    paper_reference,
    reference_from_dict,
)

WAYPOINTS = ((0.0, 0.5), (1.2, -1.0), (-0.4, 0.2))
QUINTIC = QuinticPointToPoint(waypoints=WAYPOINTS, move_time=0.7, dwell=0.3)


def _central(f, t, h):
    """Central difference of each of f's three outputs (q, dq, ddq) at t, step h."""
    plus, minus = f(t + h), f(t - h)
    return [(a - b) / (2 * h) for a, b in zip(plus, minus, strict=True)]


# --- quintic point-to-point ----------------------------------------------------------
def test_quintic_rests_at_waypoints_with_zero_velocity_and_acceleration():
    ref = QUINTIC
    seg = ref.dwell + ref.move_time
    w = np.asarray(WAYPOINTS)
    K = len(WAYPOINTS)
    for cycle in range(2):
        for i in range(K):
            t_start = cycle * ref.period + i * seg + ref.dwell  # the move i -> i+1 begins
            t_end = cycle * ref.period + (i + 1) * seg  # and ends
            for t, wp in ((t_start, w[i]), (t_end, w[(i + 1) % K])):
                q, dq, ddq = ref.evaluate([t])
                np.testing.assert_allclose(q[0], wp, rtol=0, atol=1e-12)
                np.testing.assert_allclose(dq[0], 0.0, atol=1e-12)
                np.testing.assert_allclose(ddq[0], 0.0, atol=1e-9)
            # dwell: at rest on the waypoint
            td = cycle * ref.period + i * seg + np.linspace(0.0, ref.dwell, 7)[:-1]
            q, dq, ddq = ref.evaluate(td)
            np.testing.assert_allclose(q, np.broadcast_to(w[i], q.shape), rtol=0, atol=1e-12)
            assert np.all(dq == 0.0) and np.all(ddq == 0.0)
            # mid-move: halfway there, at peak speed 15/8 delta / T (minimum-jerk blend)
            q, dq, _ = ref.evaluate([t_start + 0.5 * ref.move_time])
            delta = w[(i + 1) % K] - w[i]
            np.testing.assert_allclose(q[0], w[i] + 0.5 * delta, rtol=0, atol=1e-12)
            np.testing.assert_allclose(dq[0], 15 / 8 * delta / ref.move_time, rtol=1e-12)


def test_quintic_derivatives_match_finite_differences():
    ref = QUINTIC
    rng = np.random.default_rng(1)
    t = rng.uniform(-1.0, 2 * ref.period, 4000)
    h = 1e-5
    # keep clear of the segment joints, where q''' jumps (central differences of dq
    # straddling a jump are only first-order accurate)
    seg = ref.dwell + ref.move_time
    joints = np.concatenate([np.arange(-2, 8) * seg, np.arange(-2, 8) * seg + ref.dwell])
    t = t[np.min(np.abs(t[:, None] - joints[None, :]), axis=1) > 4 * h]
    q, dq, ddq = ref.evaluate(t)
    dq_fd, ddq_fd, _ = _central(ref.evaluate, t, h)
    # truncation h^2/6 max|q'''| ~ 5e-9 rad/s; h^2/6 max|q''''| ~ 4e-8 rad/s^2
    np.testing.assert_allclose(dq, dq_fd, rtol=0, atol=1e-7)
    np.testing.assert_allclose(ddq, ddq_fd, rtol=0, atol=1e-6)
    assert np.abs(dq).max() > 1.0 and np.abs(ddq).max() > 5.0  # not a trivial signal


def test_quintic_period_repeats():
    ref = QUINTIC
    assert ref.period == 3.0
    # dyadic sample times: t + n T is exact in floating point, so the repeat is exact
    t = np.arange(-24, 48) / 8.0
    base = ref.evaluate(t)
    for n in (1, 2, -1):
        for a, b in zip(base, ref.evaluate(t + n * ref.period), strict=True):
            assert np.array_equal(a, b)
    # arbitrary times: equal up to the rounding of t + n T
    t = np.random.default_rng(2).uniform(0, ref.period, 500)
    for a, b in zip(ref.evaluate(t), ref.evaluate(t + 5 * ref.period), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-11)


def test_paper_reference_peaks_are_the_quintic_closed_forms():
    """A move of Delta in T peaks at |q'| = 15/8 |Delta|/T (s = 1/2) and at
    |q''| = 10/sqrt(3) |Delta|/T^2 (s = 1/2 -+ sqrt(3)/6), from b = 10 s^3 - 15 s^4 + 6 s^5."""
    ref = paper_reference()
    w = np.asarray(ref.waypoints)
    T, seg = ref.move_time, ref.dwell + ref.move_time
    size = np.abs(w[1] - w[0])  # |Delta| of both moves (0 -> w1 and back), rad
    peak_dq = 15 / 8 * size / T
    peak_ddq = 10 / np.sqrt(3) * size / T**2
    # exactly at the analytic argmax points of both moves, with their signs
    r3 = np.sqrt(3) / 6
    for i in range(len(w)):
        delta = w[(i + 1) % len(w)] - w[i]
        t_start = i * seg + ref.dwell
        _, dq, _ = ref.evaluate([t_start + 0.5 * T])
        np.testing.assert_allclose(dq[0], 15 / 8 * delta / T, rtol=1e-12)
        _, _, ddq = ref.evaluate(t_start + np.array([0.5 - r3, 0.5 + r3]) * T)
        np.testing.assert_allclose(ddq, 10 / np.sqrt(3) * np.array([delta, -delta]) / T**2,
                                   rtol=1e-12)
    # and they are the maxima over the whole cycle: on a grid of spacing h no sample
    # exceeds the peak, and the sample nearest the argmax (at most h/2 from it, where the
    # slope of q' or q'' is zero) falls short by at most max|next derivative| (h/2)^2 / 2,
    # with max |b'''| = 60 and max |b''''| = 360 on [0, 1]
    t, h = np.linspace(0.0, ref.period, 400001, retstep=True)
    _, dq, ddq = ref.evaluate(t)
    slack_dq = 60 * size / T**3 * (h / 2) ** 2 / 2  # ~1e-9 rad/s
    slack_ddq = 360 * size / T**4 * (h / 2) ** 2 / 2  # ~7e-9 rad/s^2
    for got, peak, slack in ((np.abs(dq).max(axis=0), peak_dq, slack_dq),
                             (np.abs(ddq).max(axis=0), peak_ddq, slack_ddq)):
        assert np.all(got <= peak * (1 + 1e-12)), (got, peak)
        assert np.all(got >= peak - slack), (got, peak, slack)
    # the docstring quotes these peaks to one decimal
    found = re.search(r"Peak\s+speeds\s+([\d.]+)\s+and\s+([\d.]+)\s+rad/s,\s+peak\s+"
                      r"accelerations\s+([\d.]+)\s+and\s+([\d.]+)", paper_reference.__doc__)
    assert found is not None
    quoted = np.array([float(x) for x in found.groups()])
    np.testing.assert_allclose(quoted, np.round(np.concatenate([peak_dq, peak_ddq]), 1),
                               rtol=0, atol=1e-12)
    q0, dq0, _ = ref.evaluate([0.0])
    assert np.array_equal(q0[0], [0.0, 0.0]) and np.array_equal(dq0[0], [0.0, 0.0])


# --- sinusoid ------------------------------------------------------------------------
def test_sinusoid_derivatives_are_exact():
    ref = Sinusoid(amplitude=(0.8, -0.3), frequency=(0.5, 1.7), phase=(0.2, -1.0),
                   offset=(0.1, 0.4))
    w = 2 * np.pi * np.asarray(ref.frequency)
    a, off = np.asarray(ref.amplitude), np.asarray(ref.offset)
    t = np.random.default_rng(3).uniform(-5, 5, 1000)
    q, dq, ddq = ref.evaluate(t)
    # identities of a pure sinusoid: q'' = -w^2 (q - c) and (q - c)^2 + (q'/w)^2 = A^2
    np.testing.assert_allclose(ddq, -(w**2) * (q - off), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose((q - off) ** 2 + (dq / w) ** 2, np.broadcast_to(a**2, q.shape),
                               rtol=1e-12)
    dq_fd, ddq_fd, _ = _central(ref.evaluate, t, 1e-5)
    np.testing.assert_allclose(dq, dq_fd, rtol=0, atol=1e-8)
    np.testing.assert_allclose(ddq, ddq_fd, rtol=0, atol=1e-7)
    q0, _, _ = ref.evaluate([0.0])
    np.testing.assert_allclose(q0[0], off + a * np.sin(ref.phase), rtol=1e-15)
    # one period of each joint's own frequency repeats it
    for j in range(2):
        qp, _, _ = ref.evaluate(t + 1.0 / ref.frequency[j])
        np.testing.assert_allclose(qp[:, j], q[:, j], rtol=0, atol=1e-12)


def test_sinusoid_defaults_and_dict_round_trip():
    ref = Sinusoid(amplitude=(1.0, 2.0), frequency=(0.25, 0.5))
    assert ref.phase == (0.0, 0.0) and ref.offset == (0.0, 0.0)
    assert ref.period == 4.0
    back = reference_from_dict(ref.to_dict())
    t = np.linspace(0, 3, 50)
    for a, b in zip(ref.evaluate(t), back.evaluate(t), strict=True):
        assert np.array_equal(a, b)


# --- table ---------------------------------------------------------------------------
def _smooth(t):
    """q and its exact derivatives for the CSV test."""
    q = np.stack([np.sin(3 * t), 0.5 * np.cos(2 * t) + 0.1 * t**2], axis=1)
    dq = np.stack([3 * np.cos(3 * t), -np.sin(2 * t) + 0.2 * t], axis=1)
    ddq = np.stack([-9 * np.sin(3 * t), -2 * np.cos(2 * t) + 0.2 + 0 * t], axis=1)
    return q, dq, ddq


def _write_csv(path, t, q, header=True):
    lines = ["# sampled reference, rad"] + (["t,q1,q2"] if header else [])
    lines += [",".join(repr(float(v)) for v in (ti, *qi)) for ti, qi in zip(t, q, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_table_from_csv_reproduces_a_smooth_function(tmp_path):
    t_tab = np.linspace(0.0, 2.0, 201)  # 10 ms rows
    q_tab, _, _ = _smooth(t_tab)
    ref = TableReference.from_csv(_write_csv(tmp_path / "ref.csv", t_tab, q_tab))
    assert ref.n_joints == 2 and not ref.periodic
    np.testing.assert_array_equal(ref.t, t_tab)
    # at the table rows the spline passes through the data
    q, _, _ = ref.evaluate(t_tab)
    np.testing.assert_allclose(q, q_tab, rtol=0, atol=1e-14)
    # between rows (away from the not-a-knot ends) it follows the function and its
    # derivatives with the cubic spline's h^4, h^3, h^2 accuracy
    t = np.linspace(0.1, 1.9, 777)
    q, dq, ddq = ref.evaluate(t)
    q_x, dq_x, ddq_x = _smooth(t)
    np.testing.assert_allclose(q, q_x, rtol=0, atol=1e-8)
    np.testing.assert_allclose(dq, dq_x, rtol=0, atol=1e-5)
    np.testing.assert_allclose(ddq, ddq_x, rtol=0, atol=5e-3)
    # and the three signals are consistent with each other
    dq_fd, ddq_fd, _ = _central(ref.evaluate, t, 1e-6)
    np.testing.assert_allclose(dq, dq_fd, rtol=0, atol=1e-8)
    np.testing.assert_allclose(ddq, ddq_fd, rtol=0, atol=1e-4)


def test_table_holds_its_end_values_outside(tmp_path):
    t_tab = np.linspace(1.0, 2.0, 21)
    q_tab, _, _ = _smooth(t_tab)
    ref = TableReference(t_tab, q_tab)
    q, dq, ddq = ref.evaluate([0.0, 0.99, 2.01, 10.0])
    np.testing.assert_allclose(q, q_tab[[0, 0, -1, -1]], rtol=0, atol=1e-14)
    assert np.all(dq == 0.0) and np.all(ddq == 0.0)
    _, dq_in, _ = ref.evaluate([1.5])
    assert np.abs(dq_in).max() > 0.1


def test_periodic_table_wraps(tmp_path):
    T = 1.6
    t_tab = np.linspace(0.0, T, 81)
    q_tab = np.stack([np.sin(2 * np.pi * t_tab / T),
                      0.3 * np.cos(4 * np.pi * t_tab / T)], axis=1)
    ref = TableReference.from_csv(_write_csv(tmp_path / "loop.csv", t_tab, q_tab,
                                             header=False), periodic=True)
    assert ref.periodic and ref.period == pytest.approx(T)
    t = np.linspace(0.0, T, 333, endpoint=False)
    base = ref.evaluate(t)
    for n in (1, 4, -2):
        for a, b in zip(base, ref.evaluate(t + n * T), strict=True):
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-11)
    # smooth across the wrap: one-sided values at T- and 0+ agree
    eps = 1e-7
    before, after = ref.evaluate([T - eps]), ref.evaluate([T + eps])
    for a, b, tol in zip(before, after, (1e-6, 1e-5, 1e-3), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=tol)
    # follows the periodic function and its derivative
    q, dq, _ = ref.evaluate(t)
    np.testing.assert_allclose(q[:, 0], np.sin(2 * np.pi * t / T), atol=1e-6)
    np.testing.assert_allclose(dq[:, 0], 2 * np.pi / T * np.cos(2 * np.pi * t / T), atol=1e-4)


def test_periodic_table_tolerates_rounding_at_its_ends():
    t_tab = np.linspace(0.0, 1.0, 11)
    q_tab = np.sin(2 * np.pi * t_tab)
    q_tab[-1] = q_tab[0] + 1e-10  # ends equal to the table's precision, not to the bit
    ref = TableReference(t_tab, q_tab, periodic=True)
    q, _, _ = ref.evaluate([0.0, 1.0])
    assert q[0, 0] == q[1, 0]


def test_table_dict_round_trip(tmp_path):
    t_tab = np.linspace(0.0, 1.0, 11)
    q_tab, _, _ = _smooth(t_tab)
    ref = TableReference(t_tab, q_tab)
    t = np.linspace(-0.5, 1.5, 41)
    for d in (ref.to_dict(), {"kind": "table", "csv": str(_write_csv(tmp_path / "r.csv",
                                                                        t_tab, q_tab))}):
        back = reference_from_dict(d)
        for a, b in zip(ref.evaluate(t), back.evaluate(t), strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-14)


# --- invalid inputs ------------------------------------------------------------------
@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: QuinticPointToPoint(waypoints=((0.0, 0.0),)), "reference.waypoints"),
        (lambda: QuinticPointToPoint(waypoints=((0.0,), (1.0, 2.0))), "reference.waypoints"),
        (lambda: QuinticPointToPoint(waypoints=((0.0,), (np.nan,))), "reference.waypoints"),
        (lambda: QuinticPointToPoint(waypoints=((0.0,), (1.0,)), move_time=0.0),
         "reference.move_time"),
        (lambda: QuinticPointToPoint(waypoints=((0.0,), (1.0,)), dwell=-0.1),
         "reference.dwell"),
        (lambda: Sinusoid(amplitude=(1.0, 1.0), frequency=(1.0,)), "reference.frequency"),
        (lambda: Sinusoid(amplitude=(1.0,), frequency=(1.0,), phase=(0.0, 0.0)),
         "reference.phase"),
        (lambda: Sinusoid(amplitude=(np.inf,), frequency=(1.0,)), "reference.amplitude"),
        (lambda: TableReference([0.0], [[1.0]]), "reference.table"),
        (lambda: TableReference([0.0, 1.0], [[1.0], [2.0], [3.0]]), "reference.table"),
        (lambda: TableReference([0.0, 1.0], np.zeros((2, 0))), "reference.table"),
        (lambda: TableReference([0.0, 0.0, 1.0], [1.0, 2.0, 3.0]), "reference.table.t"),
        (lambda: TableReference([0.0, np.nan], [1.0, 2.0]), "reference.table.t"),
        (lambda: TableReference([0.0, 1.0], [1.0, np.nan]), "reference.table.q"),
        (lambda: TableReference([0.0, 1.0], [1.0, 2.0], periodic=True), "reference.table"),
        (lambda: reference_from_dict({"kind": "spiral"}), "reference.kind"),
        (lambda: reference_from_dict({"kind": "quintic"}), "reference.waypoints"),
    ],
)
def test_bad_references_raise_config_error(make, field):
    with pytest.raises(ConfigError) as exc:
        make()
    assert exc.value.field == field


@pytest.mark.parametrize(
    "text",
    [
        "",  # empty
        "# only a comment\nt,q1\n",  # header, no data
        "t,q1\n0,1\n1,2\nx,3\n",  # text after the data
        "0,1,2\n1,2\n",  # ragged rows
    ],
)
def test_bad_csv_raises_config_error(tmp_path, text):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        TableReference.from_csv(path)
    assert exc.value.field == "reference.csv"


def test_missing_csv_raises_config_error(tmp_path):
    with pytest.raises(ConfigError) as exc:
        TableReference.from_csv(tmp_path / "nowhere.csv")
    assert exc.value.field == "reference.csv"
