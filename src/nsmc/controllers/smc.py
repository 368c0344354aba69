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
from .base import Capabilities, Controller, nominal_model
from .hyperparameters import (
    REQUIRED,
    Choice,
    Hyperparameter,
    HyperparameterTable,
    Integer,
    Matrix,
    NominalModel,
    above,
)
from .layout import ParamLayout, Slot
from .paper_values import PAPER_G_INIT, PAPER_K_INIT
from .registry import register_controller, register_preset
from .sliding import equivalent_control_into, surface_into
from .switching import SWITCHINGS, switch

#: SMC's hyperparameters, in constructor order (the same convention as NSMC's table)
HYPERPARAMETERS = HyperparameterTable("smc", [
    Hyperparameter("nominal", REQUIRED, NominalModel(),
                   "the controller's own model of the arm, for U_eq (15)"),
    Hyperparameter("n_joints", 2, Integer(1), "number of joints m", "n_joints"),
    Hyperparameter("G", PAPER_G_INIT, Matrix(lambda m: (m, 2 * m)),
                   "sliding-surface slopes [Lambda, G_v] (m, 2m), G_v diagonal positive; "
                   "S = G E", "G"),
    Hyperparameter("K", PAPER_K_INIT, Matrix(lambda m: (m, m)), "switching gain, N m", "K"),
    Hyperparameter("switching", "sigmoid", Choice(tuple(SWITCHINGS)),
                   "U_c's function of S: sign (16), sat(S / phi), or h (17)-(18)",
                   "switching"),
    Hyperparameter("phi", 0.5, above(0.0), "boundary-layer width of 'sat'", "phi"),
])
#: p: the scalar slots, then G (m x 2m) and K (m x m) from P_HEADER
PARAMS = ParamLayout([Slot("n_joints"),
                      Slot("switching", pack=lambda v: float(SWITCHINGS[v["switching"]])),
                      Slot("phi")], header=3)
P = PARAMS.index
P_HEADER = PARAMS.header


@kernel(inline=True)
def smc_p_offsets(m):
    """Offsets in p of G and K, then the total length."""
    o_g = P_HEADER
    o_k = o_g + 2 * m * m
    return o_g, o_k, o_k + m * m


def param_layout(m: int) -> ParamLayout:
    """:data:`PARAMS` with its blocks G and K for m joints."""
    return PARAMS.with_blocks([("G", (m, 2 * m), None), ("K", (m, m), None)])


@kernel
def smc_step(p, s, t, q, dq, qd, dqd, ddqd, M_hat, h_hat, tau, diag):
    """U = U_eq + K sw(S), U_eq = M_hat (q_d'' + G_v^-1 G_p e') + h_hat  (15),(19)-(21).

    G = [G_p G_v] with G_v diagonal (checked at construction), S = G_p e + G_v e'.
    """
    m = int(p[P.n_joints])
    n = 2 * m
    sw = int(p[P.switching])
    phi = p[P.phi]
    g0, k0, _ = smc_p_offsets(m)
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

    Every keyword is a row of :data:`HYPERPARAMETERS` (default, what it allows, its
    meaning with units); they are stored as given and checked at :meth:`reset`.
    """

    needs_model = True
    name = "smc"
    hyperparameters = HYPERPARAMETERS
    nominal: Any

    def __init__(self, **hyperparameters: Any) -> None:
        self._store(**HYPERPARAMETERS.given(hyperparameters))

    __init__.__signature__ = HYPERPARAMETERS.signature()  # type: ignore[attr-defined]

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

        h = self.get_params()
        if h["switching"] not in ("sigmoid", "sat"):
            return {}
        m = int(self.n_joints)
        G = np.asarray(h["G"], float).reshape(m, 2 * m)
        K = np.array(h["K"], dtype=float).reshape(m, m)
        h0 = 0.5 if h["switching"] == "sigmoid" else 1.0 / float(h["phi"])
        f = slope_factor(np.diag(G[:, m:]) * np.diag(K) * h0, identification, Ts)
        return {"K": K * f[:, None]}

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        v = HYPERPARAMETERS.validate(self.get_params())
        m = v["n_joints"]
        Gv = v["G"][:, m:]
        if not np.allclose(Gv, np.diag(np.diag(Gv))) or np.any(np.diag(Gv) <= 0):
            raise ConfigError("smc.G", v["G"].tolist(),
                              "velocity block G[:, m:] diagonal with positive entries")
        return param_layout(m).pack(v), np.zeros(1)


# --------------------------------------------------------------------------------------
# Presets: "smc" (the class's kind, h switching unless given) and one per switching
# function, the names nsmc reproduce gives its classical SMC baselines
# --------------------------------------------------------------------------------------
register_preset("smc", SMC, SMC.build_for,
                description="Classical SMC (14)-(18): U = U_eq + K sw(S) with the "
                            "nominal-model U_eq (15), S = G E; sw = h (17)-(18) "
                            "(switching = \"sigmoid\") unless `switching` is given: "
                            "\"sign\" (16) or \"sat\" (sat(S/phi))")


def _with_switching(switching: str) -> Any:
    def build(plant: Any, Ts: float, /, *, reference: Any = None,
              nominal_scale: float = 1.0, **hyper: Any) -> SMC:
        given = hyper.pop("switching", switching)
        if given != switching:
            raise ConfigError("controller.switching", given,
                              f"left out: kind 'smc_{switching}' sets it (switching = "
                              f"{switching!r}; kind = \"smc\" takes any of "
                              f"{tuple(SWITCHINGS)})")
        return SMC.build_for(plant, Ts, reference=reference, nominal_scale=nominal_scale,
                             switching=switching, **hyper)
    return build


_U_C = {"sign": "K sign(S) (16)", "sat": "K sat(S/phi)", "sigmoid": "K h(S) (17)-(18)"}
for _sw in SWITCHINGS:
    register_preset(f"smc_{_sw}", SMC, _with_switching(_sw), variant_of="smc",
                    description=f"Classical SMC with U_c = {_U_C[_sw]}: smc with "
                                f"switching = \"{_sw}\", sized the same (nsmc "
                                f"reproduce's name for it)")
