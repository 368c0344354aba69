"""The identification experiment: a short, bounded run on the arm, from its start pose.

:class:`Program` is a torque program that sees only what a robot gives (t, measured q,
q') and returns a torque, so the same program runs on the simulated plant (through
the simulator, its sensor model included: :func:`identify`) and on a robot through a
:class:`~nsmc.deploy.interface.RobotInterface` (:func:`identify_robot`). Its phases:

1. **probe** (the start pose; nothing is known yet): open loop, a pseudo-random
   binary torque per joint whose amplitude starts at 1e-4 tau_max and doubles every
   four samples until the joint visibly answers (its velocity increment changes by
   ``visible`` rad/s in one sample, which a steady drift such as gravity does not do,
   and by 3x what the first samples' noise did) or PROBE_MAX (5 %) of tau_max; it ends
   early once any joint has moved ``probe_travel`` rad. Least squares of the velocity
   increments on the torques gives
   a first M^-1 (from above: its estimate plus three standard errors, so the servo
   below is sized on the safe side) and the drift at rest (gravity).
2. **excite** (each pose): a slow PD + integral servo sized from that estimate (its
   sampled loop gain per sample ``servo_gain``, 0.2 on an upper bound of b: 10x inside
   the stability bound of 2) holds the pose and swings every joint slowly about it
   (``swing`` rad) while the binary excitation, sized above the measured velocity
   noise and inside the
   envelope, is added. Instrumental-variable regression (the excitation is the
   instrument, so the servo's response to sensor noise does not bias the estimate) of
   the velocity increments and of the position second differences on three lags of
   the torque (so a sensed velocity, a differenced one and a one-sample delay are all
   fitted), a constant and the friction terms gives per pose: M^-1 (the lags summed),
   the static torque -M c, F_v and F_c, and from the residuals the noise of q and q'.
3. **move**: a quintic to the next pose under the same servo (with the estimated
   static torque and M as feed-forward).

Every sample the envelope is checked: |q - target| <= ``envelope`` rad and |q'| <=
``max_velocity`` rad/s; the commanded torque never exceeds ``torque_fraction``
tau_max. A breach stops the program (zero torque) and :func:`identify` raises
:class:`IdentificationError` naming the joint, the pose and the figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from .model import reference_poses, reference_samples, sensor_noise  # noqa: F401
from .result import Identification

#: torque lags in the regression: the response of a sensed velocity (lag 0), a
#: differenced one (lags 0, 1) and of either with a one-sample delay (lags 1, 2)
LAGS = 3
#: the probe's first samples, at its tiny first amplitude, measure what sensor noise
#: alone does to the velocity's second difference (a joint answers only above 3x that)
NOISE_SAMPLES = 12
#: the probe's largest amplitude, as a fraction of tau_max
PROBE_MAX = 0.05


class IdentificationError(Exception):
    """The experiment left its envelope or could not estimate (message says which)."""


@dataclass(frozen=True)
class ExperimentSettings:
    """The experiment's bounds and durations (defaults for a 1-5 ms loop).

    Attributes
    ----------
    poses : int
        Poses of the reference visited (the first is its start).
    probe_time, excite_time, move_time : float
        Seconds of the probe, of the excitation at each pose, of each move (at least).
    move_speed : float
        Peak speed of a move between poses, rad/s (a longer move where needed).
    probe_travel : float
        The probe ends once a joint has moved this far, rad.
    visible : float
        A joint answers the probe once its velocity has moved this much, rad/s.
    envelope : float
        Largest |q - target| allowed, rad.
    max_velocity : float
        Largest |q'| allowed, rad/s.
    torque_fraction : float
        Largest |tau| commanded, as a fraction of tau_max.
    servo_gain : float
        The servo's sampled loop gain per sample, kd b Ts.
    swing : float
        Amplitude of the slow swing about each pose, rad.
    excite_travel : float
        The excitation is sized to move a joint about this much under the servo, rad.
    seed : int
        Seed of the binary excitation.
    """

    poses: int = 5
    probe_time: float = 0.3
    excite_time: float = 1.2
    move_time: float = 0.8
    move_speed: float = 0.5
    probe_travel: float = 0.08
    visible: float = 0.02
    envelope: float = 0.25
    max_velocity: float = 20.0
    torque_fraction: float = 0.8
    servo_gain: float = 0.2
    swing: float = 0.03
    excite_travel: float = 0.005
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("probe_time", "excite_time", "move_time", "move_speed", "probe_travel",
                     "visible", "envelope", "max_velocity", "servo_gain", "excite_travel"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"identify.{name}", v, "a finite number > 0")
        if not (isinstance(self.swing, int | float) and 0 <= self.swing < self.envelope):
            raise ConfigError("identify.swing", self.swing, "a number in [0, envelope)")
        if not (0 < self.torque_fraction <= 1):
            raise ConfigError("identify.torque_fraction", self.torque_fraction,
                              "a fraction in (0, 1]")
        if not (0 < self.servo_gain <= 0.5):
            raise ConfigError("identify.servo_gain", self.servo_gain,
                              "a loop gain per sample in (0, 0.5]")
        if isinstance(self.poses, bool) or not isinstance(self.poses, int) or self.poses < 1:
            raise ConfigError("identify.poses", self.poses, "an integer >= 1")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError("identify.seed", self.seed, "an integer >= 0")


def _iv_fit(X: np.ndarray, Z: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray]:
    """Instrumental-variable fit y ~ X b with instruments Z (as many columns): b, its
    standard errors and the residuals."""
    ZX = Z.T @ X
    b = np.linalg.lstsq(ZX, Z.T @ y, rcond=None)[0]
    r = y - X @ b
    s2 = float(r @ r) / max(len(y) - X.shape[1], 1)
    try:
        Zi = np.linalg.pinv(ZX)
        cov = s2 * Zi @ (Z.T @ Z) @ Zi.T
        se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        se = np.full(X.shape[1], np.inf)
    return b, se, r


class Program:
    """The experiment as a torque program: ``step(t, q, dq) -> tau`` once per sample.

    Parameters
    ----------
    reference : Reference
        The task; its poses are visited (:func:`~nsmc.identify.model.reference_poses`).
    tau_max : array (m,)
        Torque limits, N m (finite).
    Ts : float
        Sample time, s.
    settings : ExperimentSettings
    """

    def __init__(self, reference: Any, tau_max: Any, Ts: float,
                 settings: ExperimentSettings | None = None) -> None:
        self.settings = st = settings or ExperimentSettings()
        self.poses = reference_poses(reference, st.poses)
        m = self.poses.shape[1]
        self.m = m
        tau = np.broadcast_to(np.asarray(tau_max, dtype=float), (m,)).copy()
        if not (np.all(np.isfinite(tau)) and np.all(tau > 0)):
            raise ConfigError("plant.tau_max", tau.tolist(),
                              "finite torque limits > 0 (the experiment stays inside "
                              "a fraction of them)")
        self.tau_max = tau
        self.Ts = float(Ts)
        self.rng = np.random.default_rng(st.seed)
        n_probe = max(int(round(st.probe_time / Ts)), 12)
        n_exc = max(int(round(st.excite_time / Ts)), 6 * (LAGS * m + 4))
        n_move = max(int(round(st.move_time / Ts)), 2)
        # the timeline: probe, then per pose excite (and a move to the next)
        self.phases: list[tuple[str, int, int]] = [("probe", 0, n_probe)]
        k = n_probe
        for i in range(len(self.poses)):
            if i > 0:  # a move slow enough for the servo: peak speed <= move_speed
                span = float(np.abs(self.poses[i] - self.poses[i - 1]).max())
                n_i = max(n_move, int(round(1.875 * span / st.move_speed / Ts)))
                self.phases.append(("move", i, n_i))
                k += n_i
            self.phases.append(("excite", i, n_exc))
            k += n_exc
        self.n_samples = k
        self.log_q = np.zeros((k, m))
        self.log_dq = np.zeros((k, m))
        self.log_tau = np.zeros((k, m))
        self.log_exc = np.zeros((k, m))
        self.k = 0
        self.breach: str | None = None
        self.fits: list[dict[str, Any]] = []
        self._tau = np.zeros(m)
        self._integral = np.zeros(m)
        self._amp = 1e-4 * tau
        self._answered = np.zeros(m, dtype=bool)
        self._d2_noise = np.zeros(m)
        self.A_servo: np.ndarray | None = None
        self.g_servo = np.zeros(m)
        self.noise_dq = np.zeros(m)
        self._phase_at = np.empty(k, dtype=np.int64)
        j = 0
        for idx, (_, _, n) in enumerate(self.phases):
            self._phase_at[j:j + n] = idx
            j += n
        self._start = np.cumsum([0] + [n for _, _, n in self.phases])

    @property
    def duration(self) -> float:
        """The program's length, s."""
        return self.n_samples * self.Ts

    @property
    def done(self) -> bool:
        return self.k >= self.n_samples or self.breach is not None

    # --- targets --------------------------------------------------------------------
    def _target(self, idx: int, kk: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        kind, pose, n = self.phases[idx]
        Ts = self.Ts
        if kind == "probe":
            return self.poses[0], np.zeros(self.m), np.zeros(self.m)
        if kind == "move":
            a, b = self._hold_pose, self.poses[pose]
            T = n * Ts
            s = min(kk * Ts / T, 1.0)
            d = b - a
            p = 10 * s**3 - 15 * s**4 + 6 * s**5
            v = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
            acc = (60 * s - 180 * s**2 + 120 * s**3) / T**2
            return a + d * p, d * v, d * acc
        # excite: a slow swing about the pose, each joint at its own frequency
        st = self.settings
        tt = kk * Ts
        w = self._swing_w
        ramp = min(tt / 0.2, 1.0)
        return (self.poses[pose] + ramp * st.swing * np.sin(w * tt),
                ramp * st.swing * w * np.cos(w * tt), -ramp * st.swing * w * w * np.sin(w * tt))

    # --- the step -------------------------------------------------------------------
    def previous_command_missed(self) -> None:
        """The robot says the last command did not reach it in time and it held the
        torque before it over that period (a state flag): the log takes the torque that
        acted, so the fits regress on what the plant received."""
        k = self.k - 1
        if 0 <= k < self.n_samples:
            if k == 0:
                self.log_tau[k] = 0.0
                self.log_exc[k] = 0.0
            else:
                self.log_tau[k] = self.log_tau[k - 1]
                self.log_exc[k] = self.log_exc[k - 1]

    def step(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        k = self.k
        tau = self._tau
        if self.done:
            tau[:] = 0.0
            return tau
        self.log_q[k] = q
        self.log_dq[k] = dq
        idx = int(self._phase_at[k])
        kind, pose, n = self.phases[idx]
        kk = k - int(self._start[idx])
        if kk == 0:
            self._enter(idx)
        qt, dqt, ddqt = self._target(idx, kk)
        st = self.settings
        err = np.abs(q - qt)
        if np.any(err > st.envelope) or np.any(np.abs(dq) > st.max_velocity):
            j = int(np.argmax(np.maximum(err / st.envelope, np.abs(dq) / st.max_velocity)))
            self.breach = (f"joint {j + 1} left the envelope in the {kind} phase at pose "
                           f"{pose} (t = {t:.3f} s): |q - target| = {err[j]:.3g} rad "
                           f"(<= {st.envelope:g}), |q'| = {abs(dq[j]):.3g} rad/s "
                           f"(<= {st.max_velocity:g})")
            tau[:] = 0.0
            self.k += 1
            return tau
        exc = np.zeros(self.m)
        if kind == "probe":
            if self.A_servo is None:
                if kk >= 2:  # the change of the velocity increment: a steady drift
                    # (gravity) has none, a torque flip gives about 2 b amp Ts
                    d2 = dq - 2 * self.log_dq[k - 1] + self.log_dq[k - 2]
                    if kk < NOISE_SAMPLES:  # the tiny first amplitude: what noise does
                        self._d2_noise = np.maximum(self._d2_noise, np.abs(d2))
                    else:
                        self._answered |= np.abs(d2) > np.maximum(
                            st.visible, 3.0 * self._d2_noise)
                if kk > 0 and kk % 4 == 0:
                    grow = ~self._answered
                    self._amp[grow] = np.minimum(2 * self._amp[grow],
                                                 PROBE_MAX * self.tau_max[grow])
                exc = self._amp * self.rng.choice([-1.0, 1.0], size=self.m)
                tau[:] = exc
                if np.any(np.abs(q - self.poses[0]) > st.probe_travel) or kk == n - 1:
                    self._fit_probe(k + 1)
            else:  # the probe ended early: hold the start pose for the rest of its slot
                tau[:] = self._servo(q, dq, qt, dqt, ddqt)
        else:
            tau[:] = self._servo(q, dq, qt, dqt, ddqt)
            if kind == "excite":
                exc = self._exc_amp * self.rng.choice([-1.0, 1.0], size=self.m)
                tau += exc
                if kk == n - 1:
                    self._fit_pose(pose, int(self._start[idx]), k + 1)
        lim = st.torque_fraction * self.tau_max
        if kind == "excite":  # the excitation that was applied: what the clip left of it
            base = np.clip(tau - exc, -lim, lim)
            np.clip(tau, -lim, lim, out=tau)
            exc = tau - base
        np.clip(tau, -lim, lim, out=tau)
        self.log_tau[k] = tau
        self.log_exc[k] = exc
        self.k += 1
        return tau

    def _enter(self, idx: int) -> None:
        kind, pose, _ = self.phases[idx]
        if kind == "move":
            self._hold_pose = self.poses[pose - 1]
        if kind == "excite":
            # swing frequencies well below the servo's, distinct per joint
            lam = self.settings.servo_gain / self.Ts
            base = min(0.05 * lam, 2 * math.pi * 0.5)
            self._swing_w = base * (1.0 + 0.17 * np.arange(self.m))
            A = self.A_servo
            assert A is not None
            # excitation: about excite_travel of motion under the servo, and at least a
            # velocity step per sample 3x the velocity noise
            b = np.diag(A)
            rho = self.settings.servo_gain
            by_noise = 3.0 * np.maximum(self.noise_dq, 1e-4) / (b * self.Ts)
            by_travel = self.settings.excite_travel * rho * rho / (b * self.Ts ** 2)
            self._exc_amp = np.clip(np.maximum(by_noise, by_travel), 1e-4 * self.tau_max,
                                    0.1 * self.tau_max)

    def _servo(self, q: np.ndarray, dq: np.ndarray, qt: np.ndarray, dqt: np.ndarray,
               ddqt: np.ndarray) -> np.ndarray:
        """PD + integral about the target with the estimated M and static torque."""
        A = self.A_servo
        assert A is not None
        Ts, rho = self.Ts, self.settings.servo_gain
        b = np.diag(A)
        kd = rho / (b * Ts)  # the velocity loop: kd b Ts = rho per sample
        lam = rho / Ts
        kp = kd * lam / 4.0  # with kd b = lam: a double pole at lam / 2 (critical damping)
        ki = kp * lam / 16.0
        e = qt - q
        self._integral += Ts * e
        imax = 0.8 * self.tau_max / np.maximum(ki, 1e-300)
        np.clip(self._integral, -imax, imax, out=self._integral)
        M = self._M_servo
        tau = self.g_servo + M @ ddqt + kp * e + kd * (dqt - dq) + ki * self._integral
        # anti-windup: a joint at its torque bound stops integrating
        sat = np.abs(tau) >= self.settings.torque_fraction * self.tau_max
        self._integral[sat] -= Ts * e[sat]
        return tau

    # --- fits -----------------------------------------------------------------------
    def _rows(self, a: int, b: int, lags: int) -> tuple[np.ndarray, ...]:
        """Sample indices k in [a + lags, b - 1) with their lagged torques."""
        ks = np.arange(a + lags, b - 1)
        T = np.hstack([self.log_tau[ks - l] for l in range(lags)])
        E = np.hstack([self.log_exc[ks - l] for l in range(lags)])
        return ks, T, E

    def _fit_probe(self, end: int) -> None:
        """First M^-1 and drift from the open-loop probe (from above: + 3 s.e.)."""
        m, Ts = self.m, self.Ts
        lags = 2
        ks, T, _ = self._rows(0, end, lags)
        A = np.zeros((m, m))
        c = np.zeros(m)
        b_fit = np.zeros(m)
        noise = np.zeros(m)
        if len(ks) >= lags * m + 4:
            X = np.hstack([T, np.ones((len(ks), 1))])
            for i in range(m):
                y = (self.log_dq[ks + 1, i] - self.log_dq[ks, i]) / Ts
                beta, se, r = _iv_fit(X, X, y)
                coef = beta[:lags * m].reshape(lags, m).sum(axis=0)
                se_ii = math.sqrt(sum(se[l * m + i] ** 2 for l in range(lags)))
                A[i] = coef
                b_fit[i] = coef[i]
                A[i, i] = abs(coef[i]) + 3.0 * se_ii
                c[i] = beta[-1]
                noise[i] = Ts * float(np.std(r)) / math.sqrt(2.0)
        b_floor = self._b_floor(end)
        for i in range(m):
            if not (A[i, i] > b_floor[i]):
                A[i, i] = b_floor[i]
        A = np.diag(np.diag(A))  # the servo needs only a diagonal upper bound
        self.A_servo = A
        self._M_servo: np.ndarray = np.diag(1.0 / np.diag(A))
        # the drift at rest is -M^-1 g: g from the fitted b (the bound would shrink it)
        b_g = np.where(b_fit > 0, b_fit, np.diag(A))
        self.g_servo = -c / b_g
        self.noise_dq = noise
        self.fits.append({"phase": "probe", "samples": int(end), "b_servo": np.diag(A).tolist(),
                          "amplitude": self._amp.tolist()})

    def _b_floor(self, end: int) -> np.ndarray:
        """A lower bound of b from the probe's largest velocity change per torque: no
        joint is taken as slower than its own data show."""
        d2 = np.abs(np.diff(self.log_dq[:end], n=2, axis=0)).max(axis=0) / self.Ts
        amp = np.maximum(np.abs(np.diff(self.log_tau[:end], axis=0)).max(axis=0), 1e-12)
        return np.maximum(0.25 * d2 / amp, 1e-9)

    def _fit_pose(self, pose: int, a: int, b: int) -> None:
        m, Ts = self.m, self.Ts
        ks, T, E = self._rows(a + int(0.2 / Ts), b, LAGS)
        n = len(ks)
        one = np.ones((n, 1))
        A = np.zeros((m, m))
        A_se = np.zeros(m)
        c = np.zeros(m)
        fv = np.zeros(m)
        fc = np.zeros(m)
        nq = np.zeros(m)
        ndq = np.zeros(m)
        for i in range(m):
            v_prev = self.log_dq[ks - 1, i]
            fr = np.column_stack([v_prev, np.sign(v_prev)])
            X = np.hstack([T, one, fr])
            Z = np.hstack([E, one, fr])
            best = None
            for target in ("velocity", "position"):
                if target == "velocity":
                    y = (self.log_dq[ks + 1, i] - self.log_dq[ks, i]) / Ts
                else:
                    y = (self.log_q[ks + 1, i] - 2 * self.log_q[ks, i]
                         + self.log_q[ks - 1, i]) / Ts ** 2
                beta, se, r = _iv_fit(X, Z, y)
                coef = beta[:LAGS * m].reshape(LAGS, m).sum(axis=0)
                se_ii = math.sqrt(sum(se[l * m + i] ** 2 for l in range(LAGS)))
                if target == "velocity":
                    ndq[i] = Ts * float(np.std(r)) / math.sqrt(2.0)
                else:
                    nq[i] = Ts ** 2 * float(np.std(r)) / math.sqrt(6.0)
                if best is None or se_ii < best[1]:
                    best = (coef, se_ii, beta)
            assert best is not None
            coef, se_ii, beta = best
            A[i] = coef
            A_se[i] = se_ii
            c[i] = beta[LAGS * m]
            bii = coef[i] if coef[i] > 0 else np.nan
            fv[i] = -beta[LAGS * m + 1] / bii
            fc[i] = -beta[LAGS * m + 2] / bii
        A = 0.5 * (A + A.T)
        self.fits.append({"phase": "excite", "pose": pose, "A": A.tolist(),
                          "A_se": A_se.tolist(), "c": c.tolist(), "F_v": fv.tolist(),
                          "F_c": fc.tolist(), "noise_q": nq.tolist(),
                          "noise_dq": ndq.tolist(), "samples": int(n),
                          "amplitude": self._exc_amp.tolist()})
        d = np.diag(A)
        if np.all(d > 0) and np.all(np.isfinite(A)):
            # the next pose's servo from this pose's estimate (an upper bound of b)
            # (x 1.5 for the change of b between poses)
            self.A_servo = np.diag(1.5 * (d + 3.0 * A_se)).astype(float)
            try:
                M = np.linalg.inv(A)
            except np.linalg.LinAlgError:
                M = np.diag(1.0 / d)
            self._M_servo = np.asarray(M, dtype=float)
            self.g_servo = -M @ c
            self.noise_dq = np.maximum(ndq, 0.0)

    # --- the result -----------------------------------------------------------------
    def result(self, reference: Any, joint_names: Any = ()) -> Identification:
        """The :class:`Identification` of the fits (IdentificationError if the program
        breached its envelope or a pose gave no usable estimate)."""
        if self.breach is not None:
            raise IdentificationError(f"identification stopped: {self.breach}")
        fits = [f for f in self.fits if f["phase"] == "excite"]
        if len(fits) != len(self.poses):
            raise IdentificationError(f"identification incomplete: {len(fits)} of "
                                      f"{len(self.poses)} poses measured")
        m = self.m
        A = np.array([f["A"] for f in fits])
        bad = [(f["pose"], j) for f in fits for j in range(m) if not f["A"][j][j] > 0]
        if bad:
            p, j = bad[0]
            raise IdentificationError(
                f"identification failed: joint {j + 1} at pose {p} shows no positive "
                f"control effectiveness (b = {fits[p]['A'][j][j]:.3g}); too little "
                "excitation for the sensor noise, or the joint is blocked")
        M = [np.linalg.inv(a) for a in A]
        g = [-Mi @ np.asarray(f["c"]) for Mi, f in zip(M, fits, strict=True)]
        # friction: the poses' median (robust to one pose's poor fit)
        fv = np.nanmedian(np.array([f["F_v"] for f in fits]), axis=0)
        fc = np.nanmedian(np.array([f["F_c"] for f in fits]), axis=0)
        fv = np.where(np.isfinite(fv), np.maximum(fv, 0.0), 0.0)
        fc = np.where(np.isfinite(fc), np.maximum(fc, 0.0), 0.0)
        nq = np.median(np.array([f["noise_q"] for f in fits]), axis=0)
        ndq = np.median(np.array([f["noise_dq"] for f in fits]), axis=0)
        # the equivalent control along the reference from the nearest pose's M and
        # static torque, and the friction (Coriolis terms are not identified)
        qd, dqd, ddqd = reference_samples(reference)
        P = self.poses
        near = np.argmin(((qd[:, None, :] - P[None, :, :]) ** 2).sum(axis=2), axis=1)
        ueq = np.array([M[near[k]] @ ddqd[k] + g[near[k]] + fv * dqd[k] + fc * np.sign(dqd[k])
                        for k in range(qd.shape[0])])
        return Identification(
            source="experiment", n_joints=m, Ts=self.Ts, tau_max=self.tau_max.tolist(),
            poses=P.tolist(), inverse_mass=A.tolist(), static_torque=[x.tolist() for x in g],
            friction_viscous=fv.tolist(), friction_coulomb=fc.tolist(),
            noise_q=nq.tolist(), noise_dq=ndq.tolist(),
            ueq_peak=np.abs(ueq).max(axis=0).tolist(),
            joint_names=[str(n) for n in joint_names],
            details={"duration": self.duration, "samples": int(self.k),
                     "settings": {k: getattr(self.settings, k)
                                  for k in self.settings.__dataclass_fields__},
                     "fits": self.fits})
