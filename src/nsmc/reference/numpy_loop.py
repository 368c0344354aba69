"""A plain numpy implementation of the closed loop, kept as an independent reference.

This is the form most published control code takes: state vectors as numpy arrays,
``np.linalg.solve`` for M^-1, vectorised ``np.tanh``, matrix products for the
networks, and a Python ``for`` loop over samples and RK4 substeps. It shares no code
with the compiled kernels (the controllers' modules, :mod:`nsmc.sim.loop`,
:mod:`nsmc.plants.two_link`): it reads the plant's physical parameters, the
controller's hyperparameters (``get_params()``) and its initial learned state
(``get_state()``) and re-implements the equations from the paper. Tests compare the
compiled path against it; benchmarks time it.

Timing is the simulator's default (:class:`nsmc.sim.SimOptions`): at t_k = t0 + k Ts
the controller sees the exact state and computes u_k; u_k, clipped to the torque
limits, is held over ``substeps`` RK4 steps of Ts / substeps. No delay, sensor noise,
quantisation, disturbance or plant change.

Supported: the two-link arm (:class:`~nsmc.plants.TwoLinkArm`, both friction forms),
:class:`~nsmc.controllers.NSMC` (the printed method and its options, per-joint hidden
groups, NN1's dead zone, weight bound and desired-only inputs, the sample-rate guard;
the normalised and sliding-rate steps and NN1's leak are refused by name) and
:class:`~nsmc.controllers.SMC`
(every switching function; a nominal two-link arm is re-implemented here, any other
nominal model is called through its ``mass_matrix``/``bias``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError

FloatArray = np.ndarray


def h_sigmoid(x: FloatArray) -> FloatArray:
    """h(x) = 2 / (1 + exp(-x)) - 1, written as tanh(x / 2) to avoid overflow   (18)."""
    return np.tanh(0.5 * x)


# --------------------------------------------------------------------------------------
# Plant: the two-link direct-drive arm (43)
# --------------------------------------------------------------------------------------
class ArmModel:
    """M(q) q'' + C(q, q') q' + f(q') = tau for the horizontal two-link arm, in numpy.

    Parameters
    ----------
    params : TwoLinkArmParams
        Physical parameters (p1..p3 in kg m^2, friction in N m s/rad and N m, torque
        limits in N m, friction form and its velocity scales in rad/s).
    """

    def __init__(self, params: Any) -> None:
        self.p1, self.p2, self.p3 = float(params.p1), float(params.p2), float(params.p3)
        self.F_v = np.asarray(params.viscous, dtype=float)
        self.F_c = np.asarray(params.coulomb, dtype=float)
        self.tau_max = np.asarray(params.tau_max, dtype=float)
        self.friction_model = str(params.friction_model)
        self.v_stiction = float(params.stiction_velocity)
        self.v_smooth = float(params.smooth_velocity)

    def mass_matrix(self, q: FloatArray) -> FloatArray:
        """M(q), kg m^2."""
        c2 = np.cos(q[1])
        m12 = self.p2 + self.p3 * c2
        return np.array([[self.p1 + 2.0 * self.p3 * c2, m12], [m12, self.p2]])

    def coriolis(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """C(q, q') in Christoffel form, N m s/rad."""
        s = self.p3 * np.sin(q[1])
        return np.array([[-s * dq[1], -s * (dq[0] + dq[1])], [s * dq[0], 0.0]])

    def coulomb_kinetic(self, dq: FloatArray) -> FloatArray:
        """Coulomb torque at velocity dq (N m): F_c sgn(q') or F_c tanh(q' / v_s)."""
        if self.friction_model == "smooth":
            return self.F_c * np.tanh(dq / self.v_smooth)
        return self.F_c * np.sign(dq)

    def bias(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """C(q, q') q' + F_v q' + Coulomb (kinetic), N m; the arm has no gravity."""
        return self.coriolis(q, dq) @ dq + self.F_v * dq + self.coulomb_kinetic(dq)

    def forward_dynamics(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        """q'' = M^-1 (tau - C q' - f), rad/s^2; Karnopp stiction inside its band."""
        net = tau - self.coriolis(q, dq) @ dq
        f_v = self.F_v * dq
        f_c = self.coulomb_kinetic(dq)
        if self.friction_model == "karnopp":
            # a joint inside the band is held by up to F_c against the torque on it
            stuck = np.abs(dq) <= self.v_stiction
            f_c = np.where(stuck, np.clip(net - f_v, -self.F_c, self.F_c), f_c)
        return np.linalg.solve(self.mass_matrix(q), net - f_v - f_c)

    def rk4(self, x: FloatArray, tau: FloatArray, h: float) -> FloatArray:
        """One classical RK4 step of X' = [q'; q''] with tau held (x = [q, q'])."""

        def f(y: FloatArray) -> FloatArray:
            return np.concatenate([y[2:], self.forward_dynamics(y[:2], y[2:], tau)])

        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


# --------------------------------------------------------------------------------------
# Controllers
# --------------------------------------------------------------------------------------
class NSMCReference:
    """NSMC (22)-(42) in numpy, from an :class:`~nsmc.controllers.NSMC`'s hyperparameters.

    Parameters
    ----------
    hyper : dict
        ``NSMC.get_params()``.
    state : dict
        ``NSMC.get_state()`` right after ``reset(seed)``: W_z, W_y, G, K, int_h,
        h_prev, S_prev, count.
    """

    def __init__(self, hyper: dict[str, Any], state: dict[str, FloatArray]) -> None:
        m = int(hyper["n_joints"])
        n = 2 * m
        self.m, self.n = m, n
        self.Ts = float(hyper["Ts"])
        self.mu = float(hyper["mu"])
        self.g1, self.g2, self.g3, self.g4 = (float(g) for g in hyper["gammas"])
        self.U_max = np.broadcast_to(np.asarray(hyper["U_max"], float), (m,)).copy()
        z_max = np.asarray(hyper["input_max"], dtype=float)
        if z_max.shape == (2,):  # (position max, velocity max) for every joint
            z_max = np.concatenate([np.full(m, z_max[0]), np.full(m, z_max[1])] * 2)
        self.Z_max = z_max
        self.G_min = np.asarray(hyper["G_min"], float)
        self.G_max = np.asarray(hyper["G_max"], float)
        self.K_min = np.asarray(hyper["K_min"], float)
        self.K_max = np.asarray(hyper["K_max"], float)
        self.G_adapts = self.G_min != self.G_max
        self.K_adapts = self.K_min != self.K_max
        self.S_b = float(hyper["boundary_layer"])
        self.scale = 1.0 if hyper["nn2_increments"] == "per_sample" else self.Ts
        self.trapezoid = hyper["integral"] == "trapezoid"
        self.leak = float(hyper["integral_leak"])
        self.reset_int = bool(hyper["integral_reset"])
        self.hidden_factor = 1.0 if hyper["nn1_derivative"] == "printed" else 0.5
        self.bias = bool(hyper["nn1_bias"])
        self.stop_error = float(hyper["adapt_stop_error"])
        self.bl_rule = bool(hyper["boundary_layer_rule"])
        self.use_nn1 = bool(hyper["use_nn1"])
        self.learn_nn1 = bool(hyper["learn_nn1"])
        self.adapt_nn2 = bool(hyper["adapt_nn2"])
        self.desired_only = hyper["nn1_inputs"] == "desired"
        self.dead_zone = float(hyper["nn1_dead_zone"])
        self.weight_max = float(hyper["nn1_weight_max"])
        # the sample-rate guard: a sign change of S_j beyond +-level in one sample
        self.backoff = float(hyper["gain_backoff"])
        self.backoff_floor = float(hyper["gain_backoff_floor"])
        self.backoff_level = float(hyper["gain_backoff_level"])
        # per-joint hidden groups: output j reads (and trains) only its own block of
        # hidden units and the bias unit; the other weights start at 0 and stay 0
        self.out_mask: FloatArray | None = None
        for name, plain in (("nn1_step", "plain"), ("nn1_leak", 0.0)):
            if hyper[name] != plain:
                raise ConfigError(f"reference.{name}", hyper[name],
                                  f"{plain!r} (the numpy reference implements the plain "
                                  "backpropagation step without a leak)")
        # without bias inputs the bias columns multiply zero and never change: drop them
        W_z = np.array(state["W_z"], dtype=float)
        W_y = np.array(state["W_y"], dtype=float)
        self.W_z = W_z if self.bias else W_z[:, : 2 * n].copy()
        self.W_y = W_y if self.bias else W_y[:, : 4 * n].copy()
        if hyper["nn1_hidden"] == "per_joint":
            per = 4 * n // m  # hidden units per joint
            mask = np.zeros_like(self.W_y)
            for j in range(m):
                mask[j, j * per:(j + 1) * per] = 1.0
            if self.bias:
                mask[:, 4 * n] = 1.0
            if np.any(self.W_y * (1.0 - mask) != 0.0):
                raise ConfigError("reference.W_y", "weights outside the joint's group",
                                  "a per-joint NN1 state (other groups' weights 0)")
            self.out_mask = mask
        self.G = np.array(state["G"], dtype=float)
        self.K = np.array(state["K"], dtype=float)
        self.I_h = np.array(state["int_h"], dtype=float)
        self.h_prev = np.array(state["h_prev"], dtype=float)
        self.S_prev = np.array(state["S_prev"], dtype=float)
        self.count = int(np.asarray(state["count"]).ravel()[0])

    def __call__(self, q: FloatArray, dq: FloatArray, qd: FloatArray, dqd: FloatArray,
                 ddqd: FloatArray) -> tuple[FloatArray, dict[str, FloatArray]]:
        """Torque (N m) for one sample and the diagnostics S, U_eq, U_c, G, K."""
        m, n = self.m, self.n
        E = np.concatenate([qd - q, dqd - dq])  # (5)
        S = self.G @ E  # (6)
        if self.backoff:
            # S_j crossed the whole layer in one sample: joint j's K_jj (not below the
            # floor x K_max,jj) and its NN1 output weights are scaled down
            L = self.backoff_level
            jumped = (S * self.S_prev < 0.0) & (np.abs(self.S_prev) >= L) & (np.abs(S) >= L)
            for j in np.flatnonzero(jumped):
                self.K[j, j] = max(self.backoff * self.K[j, j],
                                   self.backoff_floor * self.K_max[j, j])
                self.W_y[j] *= self.backoff
        hS = h_sigmoid(S)
        U_c = self.K @ hS  # (17)
        diag = {"S": S, "U_c": U_c, "G": self.G.copy(), "K": self.K.copy()}

        # NN1 (22)-(23); with nn1_inputs = "desired" the X inputs are held at 0
        X_in = np.zeros(n) if self.desired_only else np.concatenate([q, dq])
        Z = np.concatenate([qd, dqd, X_in]) / self.Z_max
        if self.bias:
            Z = np.append(Z, 1.0)
        Y = h_sigmoid(self.W_z @ Z)
        Y_in = np.append(Y, 1.0) if self.bias else Y
        if self.use_nn1:
            g = h_sigmoid(self.W_y @ Y_in)
            U_eq = self.U_max * g
            dy = U_c / self.U_max * 0.5 * (1.0 - g**2)  # (26)-(28), U_c as the error (27)
        else:
            U_eq = np.zeros(m)
            dy = np.zeros(m)
        diag["U_eq"] = U_eq
        tau = U_eq + U_c  # (14)

        if self.use_nn1 and self.learn_nn1:
            if self.dead_zone:  # no learning from an output whose U_c is small
                dy = np.where(np.abs(U_c) < self.dead_zone * self.U_max, 0.0, dy)
            dz = (self.W_y[:, : 4 * n].T @ dy) * (1.0 - Y**2) * self.hidden_factor  # (30)
            self.W_z += self.mu * np.outer(dz, Z)  # (29)
            dW_y = self.mu * np.outer(dy, Y_in)  # (25)
            self.W_y += dW_y if self.out_mask is None else dW_y * self.out_mask
            if np.isfinite(self.weight_max):  # projection onto [-w, w]
                np.clip(self.W_z, -self.weight_max, self.weight_max, out=self.W_z)
                np.clip(self.W_y, -self.weight_max, self.weight_max, out=self.W_y)

        # Int h(S_i) dt of (37)
        if self.reset_int:
            entered = (np.abs(self.S_prev) >= self.S_b) & (np.abs(S) < self.S_b)
            self.I_h = np.where(entered, 0.0, self.I_h)
        if self.leak:
            self.I_h = self.I_h * (1.0 - self.leak * self.Ts)
        if self.trapezoid and self.count > 0:
            self.I_h = self.I_h + 0.5 * self.Ts * (hS + self.h_prev)
        else:
            self.I_h = self.I_h + self.Ts * hS
        self.h_prev = hS
        self.S_prev = S
        self.count += 1

        # NN2 (38), (42): the U_c-minimising terms only inside the boundary layer
        adapt = self.adapt_nn2
        if adapt and self.stop_error > 0.0 and np.all(np.abs(E[:m]) < self.stop_error):
            adapt = False
        if adapt:
            inside = (np.abs(S) < self.S_b) if self.bl_rule else np.ones(m, dtype=bool)
            back = self.K.T @ U_c  # sum_k U_c,k K[k, j]
            dG = (-self.g3 * np.outer(S, E)
                  - np.outer(np.where(inside, self.g4 * (1.0 - hS**2) * back, 0.0), E))  # (41)
            dK = (self.g1 * np.outer(S, self.I_h)
                  - np.outer(np.where(inside, self.g2 * U_c, 0.0), hS))  # (37)
            G_new = np.clip(self.G + self.scale * dG, self.G_min, self.G_max)
            K_new = np.clip(self.K + self.scale * dK, self.K_min, self.K_max)
            self.G = np.where(self.G_adapts, G_new, self.G)
            self.K = np.where(self.K_adapts, K_new, self.K)
        return tau, diag


class SMCReference:
    """Classical SMC (14)-(18) in numpy: U = M_hat (q_d'' + G_v^-1 G_p e') + h_hat + K sw(S).

    Parameters
    ----------
    hyper : dict
        ``SMC.get_params()`` (with its ``nominal`` model).
    """

    def __init__(self, hyper: dict[str, Any]) -> None:
        from ..plants.two_link import TwoLinkArm

        self.m = int(hyper["n_joints"])
        self.G = np.asarray(hyper["G"], dtype=float)
        self.K = np.asarray(hyper["K"], dtype=float)
        self.switching = hyper["switching"]
        self.phi = float(hyper["phi"])
        nominal = hyper["nominal"]
        self.model = ArmModel(nominal.params) if type(nominal) is TwoLinkArm else nominal

    def _sw(self, S: FloatArray) -> FloatArray:
        if self.switching == "sign":
            return np.where(S > 0.0, 1.0, -1.0)
        if self.switching == "sat":
            return np.clip(S / self.phi, -1.0, 1.0)
        return h_sigmoid(S)

    def __call__(self, q: FloatArray, dq: FloatArray, qd: FloatArray, dqd: FloatArray,
                 ddqd: FloatArray) -> tuple[FloatArray, dict[str, FloatArray]]:
        m = self.m
        e, de = qd - q, dqd - dq
        S = self.G @ np.concatenate([e, de])
        # along S = 0: e'' = -G_v^-1 G_p e', so q'' = q_d'' + G_v^-1 G_p e'   (19)-(21)
        v = ddqd + (self.G[:, :m] @ de) / np.diag(self.G[:, m:])
        U_eq = np.asarray(self.model.mass_matrix(q)) @ v + np.asarray(self.model.bias(q, dq))
        U_c = self.K @ self._sw(S)
        tau = U_eq + U_c
        return tau, {"S": S, "U_eq": U_eq, "U_c": tau - U_eq, "G": self.G.copy(),
                     "K": self.K.copy()}


# --------------------------------------------------------------------------------------
# The loop
# --------------------------------------------------------------------------------------
@dataclass
class ReferenceRun:
    """Arrays of a reference run, named as in :class:`nsmc.sim.SimulationResult`.

    ``t`` (N,) s; ``q``, ``dq`` (N, 2) true state at t_k (rad, rad/s); ``q_d``
    (N, 2) rad; ``u`` (N, 2) applied torque and ``u_cmd`` (N, 2) commanded torque,
    N m; ``diagnostics`` S, U_eq, U_c (N, 2), G (N, 2, 4), K (N, 2, 2);
    ``x_final`` the state after the last hold.
    """

    t: FloatArray
    q: FloatArray
    dq: FloatArray
    q_d: FloatArray
    u: FloatArray
    u_cmd: FloatArray
    diagnostics: dict[str, FloatArray] = field(default_factory=dict)
    x_final: FloatArray = field(default_factory=lambda: np.zeros(0))
    success: bool = True
    message: str = ""


#: numpy counterparts by controller kind: kind -> builder(controller, seed)
REFERENCES: dict[str, Any] = {
    # an NSMC is reset with ``seed`` to read its initial learned state (NN1 weights)
    "nsmc": lambda c, seed: NSMCReference(c.reset(seed).get_params(), c.get_state()),
    "smc": lambda c, seed: SMCReference(c.get_params()),
}


def make_controller(controller: Any, seed: int | None = 0) -> NSMCReference | SMCReference:
    """The numpy counterpart of a library controller, by its registered kind (those in
    :data:`REFERENCES`)."""
    build = REFERENCES.get(str(getattr(controller, "kind", "")))
    if build is None:
        raise ConfigError("reference.controller", type(controller).__name__,
                          f"a controller of kind {' or '.join(REFERENCES)}")
    return build(controller, seed)


def simulate_reference(
    plant: Any,
    controller: Any,
    reference: Any,
    duration: float,
    *,
    Ts: float = 0.002,
    substeps: int = 4,
    saturate: bool = True,
    initial_error: Any = None,
    t0: float = 0.0,
    seed: int | None = 0,
    max_position: float = 100.0,
    max_velocity: float = 1000.0,
) -> ReferenceRun:
    """Run the closed loop in plain numpy (see the module docstring for the timing).

    Parameters
    ----------
    plant : TwoLinkArm
        The simulated arm (its ``params`` are read; its kernels are not used).
    controller : NSMC or SMC
        The library controller whose hyperparameters are re-implemented here.
    reference : Reference
        Evaluated on the sample grid t_k = t0 + k Ts.
    duration : float
        Simulated time, s (N = round(duration / Ts) samples).
    Ts : float
        Sample time, s.
    substeps : int
        RK4 steps per sample (plant step Ts / substeps, s).
    saturate : bool
        Clip the applied torque to the plant's limits, N m.
    initial_error : array (2,), optional
        e(t0) = q_d(t0) - q(t0), rad; the initial velocity is q_d'(t0).
    t0 : float
        Time of the first sample, s.
    seed : int
        Seed for the controller's initial learned state.
    max_position, max_velocity : float
        Divergence bounds on |q| (rad) and |q'| (rad/s).
    """
    plant_model = ArmModel(plant.params)
    ctrl = make_controller(controller, seed)
    N = int(round(duration / Ts))
    if N < 1:
        raise ConfigError("duration", duration, f"a duration >= Ts = {Ts} s")
    t = t0 + np.arange(N) * Ts
    qd, dqd, ddqd = (np.asarray(a, dtype=float) for a in reference.evaluate(t))
    m = qd.shape[1]
    e0 = np.zeros(m) if initial_error is None else np.broadcast_to(
        np.asarray(initial_error, float), (m,))
    x = np.concatenate([qd[0] - e0, dqd[0]])
    h = Ts / substeps
    q_log, dq_log = np.zeros((N, m)), np.zeros((N, m))
    u_log, ucmd_log = np.zeros((N, m)), np.zeros((N, m))
    diag_log: dict[str, list[FloatArray]] = {k: [] for k in ("S", "U_eq", "U_c", "G", "K")}
    success, message, n_run = True, "", N
    for k in range(N):
        q, dq = x[:m].copy(), x[m:].copy()
        tau_cmd, diag = ctrl(q, dq, qd[k], dqd[k], ddqd[k])
        u = np.clip(tau_cmd, -plant_model.tau_max, plant_model.tau_max) if saturate else tau_cmd
        q_log[k], dq_log[k], u_log[k], ucmd_log[k] = q, dq, u, tau_cmd
        for name, value in diag.items():
            diag_log[name].append(value)
        if not np.all(np.isfinite(tau_cmd)):
            success, message, n_run = False, f"non-finite torque at t = {t[k]:.4f} s", k + 1
            break
        for _ in range(substeps):  # zero-order hold over the sample
            x = plant_model.rk4(x, u, h)
        if (not np.all(np.isfinite(x)) or np.any(np.abs(x[:m]) > max_position)
                or np.any(np.abs(x[m:]) > max_velocity)):
            success, message, n_run = False, f"diverged at t = {t[k] + Ts:.4f} s", k + 1
            break
    sl = slice(0, n_run)
    return ReferenceRun(
        t=t[sl], q=q_log[sl], dq=dq_log[sl], q_d=qd[sl], u=u_log[sl], u_cmd=ucmd_log[sl],
        diagnostics={k: np.array(v) for k, v in diag_log.items()}, x_final=x,
        success=success, message=message)
