"""Classical sliding mode control (14)-(18) with a nominal model's equivalent control.

Model-based controllers are handed a *nominal* model: any object with
``mass_matrix(q)`` and ``bias(q, dq)`` (C q' + f + gravity), e.g. a
:class:`~nsmc.plants.two_link.TwoLinkArm` built with other parameters, or a Pinocchio
model. It is a separate instance from the simulated plant.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..compiled import kernel
from ..errors import ConfigError
from .base import Capabilities, Controller, as_matrix, check_nominal, joint_count, nominal_model
from .paper_values import PAPER_G_INIT, PAPER_K_INIT
from .registry import register_controller
from .sliding import equivalent_control_into, surface_into
from .switching import SWITCHINGS, switch


# p = [m, switching, phi, G (m x 2m), K (m x m)]
@kernel
def smc_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    """U = U_eq + K sw(S), U_eq = M_hat (q_d'' + G_v^-1 G_p e') + h_hat  (15),(19)-(21).

    G = [G_p G_v] with G_v diagonal (checked at construction), S = G_p e + G_v e'.
    """
    m = int(p[0])
    n = 2 * m
    sw = int(p[1])
    phi = p[2]
    g0 = 3
    k0 = 3 + m * n
    equivalent_control_into(p, g0, m, dq, dqd, ddqd, M_hat, h_hat, diag)
    surface_into(p, g0, m, q, dq, qd, dqd, diag)
    for j in range(m):
        uc = 0.0
        for i in range(m):
            uc += p[k0 + j * m + i] * switch(sw, diag[i], phi)
        tau[j] = diag[m + j] + uc
    for j in range(m):
        diag[2 * m + j] = tau[j] - diag[m + j]
    for i in range(m * m):
        diag[3 * m + m * n + i] = p[k0 + i]


@register_controller("smc", kernel=smc_step)
class SMC(Controller):
    """Classical SMC (14)-(18): U = U_eq + U_c with the nominal-model U_eq (15) and
    U_c = K sign(S) (16), K sat(S/phi) or K h(S) (17)-(18); S = G E.

    Parameters
    ----------
    nominal : model
        The controller's own model of the arm, for U_eq.
    n_joints : int
        Number of joints m.
    G : array (m, 2m)
        Sliding-surface slopes [Lambda, G_v], G_v diagonal positive.
    K : array (m, m)
        Switching gain, N m.
    switching : {"sign", "sat", "sigmoid"}
        The corrective term's function of S.
    phi : float
        Boundary-layer width of ``"sat"``.
    """

    needs_model = True
    name = "smc"
    nominal: Any
    G: Any
    K: Any
    switching: str
    phi: float

    def __init__(self, *, nominal: Any, n_joints: int = 2, G: Any = PAPER_G_INIT,
                 K: Any = PAPER_K_INIT, switching: str = "sigmoid", phi: float = 0.5) -> None:
        self._store(nominal=nominal, n_joints=n_joints, G=G, K=K, switching=switching,
                    phi=phi)

    @classmethod
    def build_for(cls, plant: Any, Ts: float, /, *, reference: Any = None,
                  nominal_scale: float = 1.0, **hyper: Any) -> SMC:
        """For a two-joint plant the paper's G and K; for m joints each joint gets the
        paper base joint's surface (S_i = 20 e_i + e_i') and K = 0.8 diag(tau_max) (the
        paper's 400 / 500 N m), unless given."""
        m = int(plant.n_joints)
        if m != 2 and "G" not in hyper:
            eye = np.eye(m)
            hyper["G"] = np.hstack([20.0 * eye, eye])
            hyper.setdefault("K", np.diag(0.8 * np.asarray(plant.tau_max, float)))
        return cls(nominal=nominal_model(plant, nominal_scale), n_joints=m, **hyper)

    @property
    def capabilities(self) -> Capabilities:
        return Capabilities(needs_model=True, sliding_variable=True, equivalent_control=True)

    def sized_to(self, identification: Any, Ts: float) -> dict[str, Any]:
        """K's row j scaled so that the corrective term's slope at S = 0 per unit of
        velocity error, G_v,jj K_jj h'(0) (h'(0) = 1/2 for the sigmoid, 1/phi for
        sat), gives a sampled loop gain <= LOOP_GAIN of an identification
        (:func:`nsmc.controllers.sizing.slope_factor`); the sign switching has no slope
        to hold (unchanged)."""
        from .sizing import slope_factor

        if self.switching not in ("sigmoid", "sat"):
            return {}
        m = int(self.n_joints)
        G = np.asarray(self.G, float).reshape(m, 2 * m)
        K = np.array(self.K, dtype=float).reshape(m, m)
        h0 = 0.5 if self.switching == "sigmoid" else 1.0 / float(self.phi)
        f = slope_factor(np.diag(G[:, m:]) * np.diag(K) * h0, identification, Ts)
        return {"K": K * f[:, None]}

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        m = joint_count("smc", self.n_joints)
        check_nominal("smc", self.nominal, m)
        G = as_matrix("smc.G", self.G, (m, 2 * m))
        K = as_matrix("smc.K", self.K, (m, m))
        Gv = G[:, m:]
        if not np.allclose(Gv, np.diag(np.diag(Gv))) or np.any(np.diag(Gv) <= 0):
            raise ConfigError("smc.G", G.tolist(),
                              "velocity block G[:, m:] diagonal with positive entries")
        if not (isinstance(self.switching, str) and self.switching in SWITCHINGS):
            raise ConfigError("smc.switching", self.switching, f"one of {tuple(SWITCHINGS)}")
        phi = float(as_matrix("smc.phi", self.phi, ()))
        if not phi > 0:
            raise ConfigError("smc.phi", self.phi, "a number > 0")
        p = np.concatenate([[m, SWITCHINGS[self.switching], phi], G.ravel(), K.ravel()])
        return p, np.zeros(1)
