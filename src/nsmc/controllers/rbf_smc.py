"""Adaptive RBF-network sliding mode control (Ge, Lee & Harris 1998; J. Liu 2013).

A Gaussian RBF network estimates the unknown part of the dynamics along the surface
S = G E (G = [Lambda I], E = X_d - X), i.e. the equivalent control
f = M (q_d'' + Lambda e') + C q' + f_c + g, inside an SMC with a PD-like term and a
boundary-layer switching term:

    tau = W_hat' Phi(z) + K_D S + K sat(S / phi_b),
    W_hat' = Gamma (Phi(z) S' - sigma ||S|| W_hat)      (e-modification), or
    W_hat' = Gamma (Phi(z) S' - sigma W_hat)            (sigma-modification).

The network's inputs are the desired signals z_i = [q_d,i, q_d,i', q_d,i''] of every
joint (the desired-trajectory network of Ge, Lee & Harris: its inputs are known and
bounded before the run, so its centres can be laid on the reference's range). Each
joint i has a grid of L^3 Gaussians on its own inputs (centres uniform over the
reference's range, widths = the centre spacing, evaluated as products of L one-
dimensional Gaussians per input); every output j is a linear combination of the
m L^3 features of all joints, so coupling terms that are sums of functions of single
joints (M_ij(q_j) q_d,j'') are representable. W_hat has shape (m L^3, m), stored
transposed (row j: output j's weights): for seven joints and L = 5, 875 features and
6125 weights.

docs/baselines/rbf_smc.md gives the equations, the source's conditions, the sizing rule
and the measurements.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..compiled import kernel
from ..errors import ConfigError
from ..trajectories import reference_bounds
from .base import Capabilities, Controller, as_matrix, joint_count
from .layout import StateLayout
from .registry import register_controller

MODIFICATIONS = {"e": 0, "sigma": 1}
#: sum over a 1-D grid of exp(-(z - c_l)^2 / w^2) inside the range, w = spacing: sqrt(pi)
_PHI_SQ_PER_DIM = math.sqrt(math.pi)
N_INPUTS = 3  # q_d, q_d', q_d'' of each joint

#: the sizing rule's structural constants (docs/baselines/rbf_smc.md)
RULE_LAMBDA = 20.0  # 1/s
RULE_KD = 0.2  # K_D = 0.2 tau_max per rad/s of S
RULE_K = 0.2  # K = 0.2 tau_max
RULE_PHI_B = 1.0  # rad/s
RULE_RATE = 20.0  # 1/s: Gamma ||Phi||^2 = RULE_RATE K_D
RULE_OUTPUT_BOUND = 10.0  # the e-modification bounds the output near 10 tau_max
RULE_LEVELS = 5
#: with an identification, the e-modification bounds the network's output near this
#: multiple of the identified equivalent-control peak (within [RULE_OUTPUT_FLOOR,
#: RULE_OUTPUT_BOUND] tau_max) instead of 10 tau_max. On the generated arms (population
#: seeds 1-4, 80 arms, 8 cycles, Gamma lowered with K_D) saturation after the 3rd cycle
#: stays <= 5 % on 77 / 75 / 69 / 65 of 80 at 1 / 2 / 3 / 5 x the peak, 52 at 10 tau_max:
#: a network free to reach 10 tau_max winds up on a joint the limits cannot serve
IDENTIFIED_OUTPUT_BOUND = 2.0
#: the lowest output bound, in tau_max (a joint whose identified peak is ~0)
RULE_OUTPUT_FLOOR = 0.1

# scalar slots of p
RP_M, RP_L, RP_TS, RP_PHI, RP_MOD = 0, 1, 2, 3, 4
RP_HEADER = 5


@kernel(inline=True)
def rbf_p_offsets(m):
    """Offsets in p of G (m x 2m), K_D, K, Gamma, sigma (m each), low, spacing (m x 3)."""
    o_g = RP_HEADER
    o_kd = o_g + 2 * m * m
    o_k = o_kd + m
    o_gam = o_k + m
    o_sig = o_gam + m
    o_low = o_sig + m
    o_dz = o_low + 3 * m
    end = o_dz + 3 * m
    return o_g, o_kd, o_k, o_gam, o_sig, o_low, o_dz, end


@kernel
def rbf_smc_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    """tau = W' Phi(z_d) + K_D S + K sat(S/phi_b); then W += Ts Gamma (Phi S' - leak)."""
    m = int(p[RP_M])
    L = int(p[RP_L])
    Ts = p[RP_TS]
    phi_b = p[RP_PHI]
    o_g, o_kd, o_k, o_gam, o_sig, o_low, o_dz, _ = rbf_p_offsets(m)
    n = 2 * m
    nb = L * L * L  # features per joint
    nf = m * nb
    o_phi = nf * m  # s: W (m x nf), Phi (nf), 1-D Gaussians (m x 3 x L), rates (2m)
    o_g1 = o_phi + nf
    # ---- S = G E
    for j in range(m):
        S = 0.0
        for i in range(m):
            S += p[o_g + j * n + i] * (qd[i] - q[i]) + p[o_g + j * n + m + i] * (dqd[i] - dq[i])
        diag[j] = S
    # ---- features: products of 1-D Gaussians on each joint's [q_d, q_d', q_d'']
    for i in range(m):
        for d in range(3):
            if d == 0:
                z = qd[i]
            elif d == 1:
                z = dqd[i]
            else:
                z = ddqd[i]
            w = p[o_dz + 3 * i + d]
            x0 = (z - p[o_low + 3 * i + d]) / w  # in units of the spacing
            for k in range(L):
                r = x0 - k
                s[o_g1 + (3 * i + d) * L + k] = math.exp(-0.5 * r * r)
        b = o_g1 + 3 * i * L
        f = o_phi + i * nb
        for a in range(L):
            ga = s[b + a]
            for c in range(L):
                gac = ga * s[b + L + c]
                for e in range(L):
                    s[f] = gac * s[b + 2 * L + e]
                    f += 1
    # ---- network output (U_eq slot), robust terms (U_c slot), torque
    S2 = 0.0
    for j in range(m):
        S2 += diag[j] * diag[j]
    for j in range(m):  # W stored (m, nf): output j's weights are contiguous
        u = 0.0
        w0 = j * nf
        for k in range(nf):
            u += s[w0 + k] * s[o_phi + k]
        diag[m + j] = u
    for j in range(m):
        v = diag[j] / phi_b
        sat = 1.0 if v > 1.0 else (-1.0 if v < -1.0 else v)
        uc = p[o_kd + j] * diag[j] + p[o_k + j] * sat
        diag[2 * m + j] = uc
        tau[j] = diag[m + j] + uc
    # ---- diagnostics: G and diag(K)
    for i in range(m * n):
        diag[3 * m + i] = p[o_g + i]
    kd = 3 * m + m * n
    for i in range(m * m):
        diag[kd + i] = 0.0
    for j in range(m):
        diag[kd + j * m + j] = p[o_k + j]
    # ---- adaptation, explicit Euler: W += Ts Gamma (Phi S' - sigma (||S|| or 1) W)
    # (the per-output factors are kept in scratch after the 1-D Gaussians)
    lk = math.sqrt(S2) if p[RP_MOD] == 0.0 else 1.0
    o_keep = o_g1 + 3 * m * L
    for j in range(m):
        g = Ts * p[o_gam + j]
        s[o_keep + j] = 1.0 - g * p[o_sig + j] * lk
        s[o_keep + m + j] = g * diag[j]
    for j in range(m):
        keep = s[o_keep + j]
        gs = s[o_keep + m + j]
        w0 = j * nf
        for k in range(nf):
            s[w0 + k] = keep * s[w0 + k] + gs * s[o_phi + k]


@register_controller("rbf_smc", kernel=rbf_smc_step)
class RBFSMC(Controller):
    """Adaptive RBF-network SMC (Ge, Lee & Harris 1998; Liu 2013):
    tau = W_hat' Phi(z_d) + K_D S + K sat(S/phi_b), S = G E, with e-/sigma-modified
    weight adaptation.

    Parameters
    ----------
    n_joints : int
        Number of joints m.
    Ts : float
        Sample time, s (the adaptation's Euler step).
    G : array (m, 2m)
        Sliding-surface slopes [Lambda, G_v], G_v diagonal positive.
    K_D : array (m,)
        Gain on S, N m s/rad.
    K : array (m,)
        Switching gains, N m.
    boundary_layer : float
        Width phi_b of the saturation, units of S (rad/s).
    gamma : array (m,)
        Adaptation rates Gamma_j of output j's weights, N m s/rad per second.
    sigma : array (m,)
        Modification coefficients (>= 0; 0: no modification): e-modification
        W' = Gamma (Phi S' - sigma ||S|| W), sigma in 1/(N m); sigma-modification
        W' = Gamma (Phi S' - sigma W), sigma in (rad/s)/(N m).
    modification : {"e", "sigma"}
        Which robust modification bounds the weights.
    levels : int
        Centres per input (>= 2): each joint has levels^3 Gaussians.
    input_low, input_high : array (m, 3)
        Range of [q_d, q_d', q_d''] per joint (rad, rad/s, rad/s^2) on which the
        centres are laid (high > low).
    """

    name = "rbf_smc"
    Ts: float
    G: Any
    K_D: Any
    K: Any
    boundary_layer: Any
    gamma: Any
    sigma: Any
    modification: str
    levels: Any
    input_low: Any
    input_high: Any

    def __init__(self, *, n_joints: int = 2, Ts: float = 0.002,
                 G: Any = ((20.0, 0.0, 1.0, 0.0), (0.0, 20.0, 0.0, 1.0)),
                 K_D: Any = (100.0, 40.0), K: Any = (100.0, 40.0),
                 boundary_layer: float = RULE_PHI_B, gamma: Any = (180.0, 72.0),
                 sigma: Any = (0.0022, 0.0056), modification: str = "e",
                 levels: int = RULE_LEVELS, input_low: Any = ((-1.5, -3.0, -10.0),) * 2,
                 input_high: Any = ((1.5, 3.0, 10.0),) * 2) -> None:
        self._store(n_joints=n_joints, Ts=Ts, G=G, K_D=K_D, K=K,
                    boundary_layer=boundary_layer, gamma=gamma, sigma=sigma,
                    modification=modification, levels=levels, input_low=input_low,
                    input_high=input_high)

    @classmethod
    def build_for(cls, plant: Any, Ts: float, /, *, reference: Any = None,
                  nominal_scale: float = 1.0, **hyper: Any) -> RBFSMC:
        """The sizing rule (docs/baselines/rbf_smc.md), from the torque limits, the
        reference's range and the sample time; keys in ``hyper`` win:

        * G = [20 I, I]; K_D,i = 0.2 tau_max,i per rad/s, K_i = 0.2 tau_max,i,
          phi_b = 1 rad/s (together the paper's K h(S) slope at S = 0, 0.4 tau_max,i);
        * centres: 5 per input, uniform over the reference's range of q_d, q_d', q_d''
          per joint (its minimum to maximum over a period; without a reference
          +-pi rad, +-2 rad/s, +-10 rad/s^2), each range widened to at least 0.2 of its
          unit;
        * Gamma_j = 20 K_D,j / ||Phi||^2 (the network's output integrates S at 20 1/s
          where the features cover z), ||Phi||^2 = m pi^(3/2) (interior of the grids);
        * e-modification, sigma_j = ||Phi||^2 / (10 tau_max,j): the modification bounds
          the network's output near 10 tau_max,j.
        """
        m = int(plant.n_joints)
        kw: dict[str, Any] = dict(hyper)
        kw.setdefault("n_joints", m)
        kw.setdefault("Ts", Ts)
        tau_max = np.asarray(getattr(plant, "tau_max", np.full(m, np.inf)), dtype=float)
        sized = ("K_D", "K", "gamma", "sigma")
        if any(k not in kw for k in sized) and not (
                tau_max.shape == (m,) and np.all(np.isfinite(tau_max)) and np.all(tau_max > 0)):
            missing = [k for k in sized if k not in kw]
            raise ConfigError(f"controller.{missing[0]}", "sized from plant.tau_max",
                              f"finite torque limits on the plant ({tau_max.tolist()}), or "
                              f"give {', '.join(missing)} (one per joint)")
        eye = np.eye(m)
        kw.setdefault("G", np.hstack([RULE_LAMBDA * eye, eye]))
        kw.setdefault("levels", RULE_LEVELS)
        if "input_low" not in kw or "input_high" not in kw:
            lo, hi = reference_range(reference, m)
            kw.setdefault("input_low", lo)
            kw.setdefault("input_high", hi)
        phi_sq = m * _PHI_SQ_PER_DIM ** N_INPUTS
        kw.setdefault("K_D", RULE_KD * tau_max)
        kw.setdefault("K", RULE_K * tau_max)
        kw.setdefault("boundary_layer", RULE_PHI_B)
        if "gamma" not in kw:
            kd = as_matrix("rbf_smc.K_D", kw["K_D"], (m,))
            kw["gamma"] = RULE_RATE * kd / phi_sq
        kw.setdefault("sigma", phi_sq / (RULE_OUTPUT_BOUND * tau_max))
        kw.setdefault("modification", "e")
        return cls(**kw)

    @property
    def capabilities(self) -> Capabilities:
        return Capabilities(needs_model=False, sliding_variable=True, equivalent_control=True,
                            learns=True)

    def _n_features(self) -> int:
        L = int(self.levels)
        return int(self.n_joints) * L ** N_INPUTS

    def state_layout(self) -> StateLayout:
        """W (m x features: row j is output j's weights) learned; scratch: the features
        Phi, the 1-D Gaussians and the adaptation's per-output factors."""
        m = int(self.n_joints)
        L = int(self.levels)
        nf = self._n_features()
        return StateLayout([("W", (m, nf)), ("Phi", (nf,)), ("g", (m * N_INPUTS * L,)),
                            ("rates", (2 * m,))], n_learned=1)

    def sized_to(self, identification: Any, Ts: float) -> dict[str, Any]:
        """K_D and K held together to the sampled loop gain G_v (K_D + K / phi_b) b_max Ts
        <= LOOP_GAIN of an identification (:func:`nsmc.controllers.sizing.slope_factor`),
        gamma lowered with them; the e-modification's sigma = ||Phi||^2 / bound, bound =
        IDENTIFIED_OUTPUT_BOUND x the identified equivalent-control peak within
        [RULE_OUTPUT_FLOOR, RULE_OUTPUT_BOUND] tau_max (e-modification only)."""
        from .sizing import slope_factor

        m = int(self.n_joints)
        K_D = np.broadcast_to(np.asarray(self.K_D, float), (m,))
        K = np.broadcast_to(np.asarray(self.K, float), (m,))
        Gv = np.diag(np.asarray(self.G, float)[:, m:])
        f = slope_factor(Gv * (K_D + K / float(self.boundary_layer)), identification, Ts)
        gamma = np.broadcast_to(np.asarray(self.gamma, float), (m,))
        # gamma with K_D, so Gamma ||Phi||^2 = RULE_RATE K_D still holds
        out: dict[str, Any] = {"K_D": K_D * f, "K": K * f, "gamma": gamma * f}
        if self.modification == "e":  # sigma-modification: its sigma bounds W, not this
            bound = np.clip(IDENTIFIED_OUTPUT_BOUND
                            * np.asarray(identification.ueq_peak, float),
                            RULE_OUTPUT_FLOOR * np.asarray(identification.tau_max, float),
                            RULE_OUTPUT_BOUND * np.asarray(identification.tau_max, float))
            sigma = np.broadcast_to(np.asarray(self.sigma, float), (m,))
            with np.errstate(divide="ignore"):
                out["sigma"] = np.where(np.isfinite(bound) & (bound > 0),
                                        m * _PHI_SQ_PER_DIM ** N_INPUTS / bound, sigma)
        return out

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        name = "rbf_smc"
        m = joint_count(name, self.n_joints)
        L = self.levels
        if not (isinstance(L, int | np.integer) and not isinstance(L, bool) and 2 <= L <= 12):
            raise ConfigError(f"{name}.levels", L, "an integer in [2, 12]")
        L = int(L)
        G = as_matrix(f"{name}.G", self.G, (m, 2 * m))
        Gv = G[:, m:]
        if not np.allclose(Gv, np.diag(np.diag(Gv))) or np.any(np.diag(Gv) <= 0):
            raise ConfigError(f"{name}.G", G.tolist(),
                              "velocity block G[:, m:] diagonal with positive entries")
        vec = {}
        for key in ("K_D", "K", "gamma", "sigma"):
            a = as_matrix(f"{name}.{key}", getattr(self, key), (m,))
            if np.any(a < 0):
                raise ConfigError(f"{name}.{key}", getattr(self, key), "numbers >= 0")
            vec[key] = a
        Ts = float(as_matrix(f"{name}.Ts", self.Ts, ()))
        if not Ts > 0:
            raise ConfigError(f"{name}.Ts", self.Ts, "a number > 0 (s)")
        phi = float(as_matrix(f"{name}.boundary_layer", self.boundary_layer, ()))
        if not phi > 0:
            raise ConfigError(f"{name}.boundary_layer", self.boundary_layer,
                              "a number > 0 (rad/s)")
        if not (isinstance(self.modification, str) and self.modification in MODIFICATIONS):
            raise ConfigError(f"{name}.modification", self.modification,
                              f"one of {tuple(MODIFICATIONS)}")
        lo = _range(f"{name}.input_low", self.input_low, m)
        hi = _range(f"{name}.input_high", self.input_high, m)
        if np.any(hi <= lo):
            raise ConfigError(f"{name}.input_high", self.input_high,
                              "above input_low elementwise")
        lk = MODIFICATIONS[self.modification]
        keep = Ts * vec["gamma"] * vec["sigma"]
        if lk == 1 and np.any(keep >= 1.0):
            raise ConfigError(f"{name}.sigma", self.sigma, "Ts gamma sigma < 1 (a stable leak)")
        spacing = (hi - lo) / (L - 1)
        p = np.concatenate([[m, L, Ts, phi, lk], G.ravel(), vec["K_D"], vec["K"],
                            vec["gamma"], vec["sigma"], lo.ravel(), spacing.ravel()])
        return p, np.zeros(self.state_layout().size)


def _range(name: str, value: Any, m: int) -> np.ndarray:
    """An (m, 3) range, or 3 numbers used for every joint."""
    try:
        a = as_matrix(name, value, (3,))
        return np.tile(a, (m, 1))
    except ConfigError:
        pass
    try:
        return as_matrix(name, value, (m, 3))
    except ConfigError:
        raise ConfigError(name, value, f"3 numbers or {m} rows of 3 (q_d, q_d', q_d'')"
                          ) from None


def reference_range(reference: Any, m: int) -> tuple[np.ndarray, np.ndarray]:
    """(low, high), each (m, 3): the range of [q_d, q_d', q_d''] per joint over one
    period of ``reference`` (the sampling of :func:`nsmc.trajectories.reference_bounds`),
    each range at least 0.2 wide around its middle; without a reference +-pi rad,
    +-2 rad/s, +-10 rad/s^2."""
    if reference is None:
        hi = np.tile([math.pi, 2.0, 10.0], (m, 1))
        return -hi, hi
    b = reference_bounds(reference)
    # velocity and acceleration change sign over a cycle: +- their maxima; the position
    # range is taken from the samples themselves (a pose offset from 0 is common)
    period = float(getattr(reference, "period", float("inf")))
    span = period if math.isfinite(period) and period > 0 else 20.0
    t = np.linspace(0.0, span, 2001)
    qd = np.asarray(reference.evaluate(t)[0], dtype=float).reshape(t.size, m)
    lo = np.stack([qd.min(axis=0), -b.dq, -b.ddq], axis=1)
    hi = np.stack([qd.max(axis=0), b.dq, b.ddq], axis=1)
    mid, half = 0.5 * (lo + hi), np.maximum(0.5 * (hi - lo), 0.1)
    return mid - half, mid + half
