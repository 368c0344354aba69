"""Neuro sliding mode control (Ertugrul & Kaynak, Mechatronics 10 (2000) 239-263).

U = U_eq_hat + U_c  (14): NN1 estimates the equivalent control, NN2 computes the
corrective control U_c = K h(G E) (17) with the SMC gains as its weights.

NN1 (22)-(30): inputs Z = [X_d; X] / Z_max (2n = 4m), 4n hidden neurons, m outputs
scaled by U_max, activation h(x) = 2/(1+e^-x) - 1. Trained online by backpropagation
with the corrective control as the output error (feedback-error learning, (27)).

NN2 (31)-(42): gradient descent on J = (S'S + U_c'U_c)/2 for K (37)/(38) and G
(41)/(42); the U_c-minimising terms act only inside the boundary layer |S_j| < S_b;
G and K are clamped to their limits; entries whose limits coincide stay fixed.

The hyperparameters are :data:`HYPERPARAMETERS`, one table (default, constraint, doc,
slot of ``p``) from which the constructor, validation, packing, docs/configuration.md and
the C export's slot list derive. The paper leaves some points open; each is a row
(``nn2_increments``, ``integral*``, ``nn1_derivative``, ``nn1_bias``,
``boundary_layer``, ``input_max``, ``adapt_stop_error``), and so is each stabiliser
beside the printed method (``nn1_step``, ``nn1_leak*``, ``nn1_dead_zone``,
``nn1_weight_max``, ``nn1_hidden``, ``nn1_inputs``, the sample-rate guard
``gain_backoff*``). ``paper()`` sets the faithful reading, ``recommended()`` the
documented recommended preset (docs/reproduction.md gives the measured evidence).

The compiled step, stage by stage, and the layouts of ``p`` and ``s`` are in
:mod:`nsmc.controllers.nsmc_kernel`; this module holds the table, the class, its sizing
rules and its presets.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ConfigError
from .base import Capabilities, Controller, as_matrix
from .hyperparameters import (
    Choice,
    Flag,
    Hyperparameter,
    HyperparameterTable,
    Integer,
    Matrix,
    Real,
    above,
    at_least,
)
from .layout import StateLayout
from .nsmc_kernel import (
    HIDDEN_PER_JOINT,
    N_LEARNED,
    STATE_BLOCKS,
    VECTOR_BLOCKS,
    nsmc_fast_step,
    nsmc_state_shapes,
    nsmc_step,
    nsmc_step_two_joints,
    off_group_mask,
    param_layout,
)
from .paper_values import (
    PAPER_G_INIT,
    PAPER_G_MAX,
    PAPER_G_MIN,
    PAPER_GAMMAS,
    PAPER_K_INIT,
    PAPER_K_MAX,
    PAPER_K_MIN,
    PAPER_MU,
    PAPER_TS,
)
from .registry import register_controller, register_preset

NN2_INCREMENTS = ("per_sample", "rate")
INTEGRALS = ("rectangle", "trapezoid")
NN1_DERIVATIVES = ("printed", "exact")
NN1_STEPS = ("plain", "normalised", "sliding_rate")
NN1_LEAK_RULES = ("sigma", "e")
NN1_INPUTS = ("desired_and_state", "desired")
NN1_HIDDEN = ("shared", "per_joint")


# --------------------------------------------------------------------------------------
# The hyperparameters: one row each
# --------------------------------------------------------------------------------------
class InputMaxima:
    """Z's normalising maxima: a (position, velocity) pair for every joint, or all 2n =
    4m of [q_d, q_d', q, q'], each > 0; checked as the 4m-vector."""

    def allowed(self, m: int) -> str:
        return f"a pair (rad, rad/s) or {4 * m} finite numbers > 0"

    def check(self, field: str, value: Any, m: int) -> np.ndarray:
        n = 2 * m
        try:
            pos, vel = as_matrix(field, value, (2,))
            a = np.concatenate([np.full(m, pos), np.full(m, vel)] * 2)
        except ConfigError:
            try:
                a = as_matrix(field, value, (2 * n,))
            except ConfigError:
                raise ConfigError(field, value,
                                  f"a pair (rad, rad/s) or {2 * n} finite numbers") from None
        if np.any(a <= 0):
            raise ConfigError(field, value, "numbers > 0")
        return a


def _gains(cols: str) -> Matrix:
    """A gain or limit of shape (m, n) (G) or (m, m) (K)."""
    return Matrix(lambda m: (m, 2 * m) if cols == "n" else (m, m))


def _fraction(lo_open: bool, text: str, *, zero: bool = False) -> Real:
    """A number in (0, 1] (or [0, 1) with ``lo_open`` False), raw value in the error."""
    ok = (lambda x: 0.0 < x <= 1.0) if lo_open else (lambda x: 0.0 <= x < 1.0)
    return Real(ok, text, finite=False, zero=zero)


#: Every hyperparameter of NSMC, in constructor order. ``slot`` names where ``p`` holds
#: it (:data:`nsmc.controllers.nsmc_kernel.PARAMS`); G_init, K_init and weight_init set
#: the initial learned state.
HYPERPARAMETERS = HyperparameterTable("nsmc", [
    Hyperparameter("n_joints", 2, Integer(1), "number of joints m (n = 2m states)",
                   "n_joints"),
    Hyperparameter("Ts", PAPER_TS, above(0.0), "sample time, s: the h(S) integral and "
                   "nn2_increments = 'rate'", "Ts"),
    Hyperparameter("mu", PAPER_MU, at_least(0.0), "NN1 learning rate of (25), (29)", "mu"),
    Hyperparameter("gammas", PAPER_GAMMAS,
                   Matrix(lambda m: (4,), lambda a: not np.any(a < 0), "four numbers >= 0"),
                   "NN2 rates [g1, g2, g3, g4] of (37), (41)", "gammas"),
    Hyperparameter("G_init", PAPER_G_INIT, _gains("n"), "sliding-surface slopes at "
                   "the start, (m, 2m); S = G E, E = X_d - X (5)-(7)"),
    Hyperparameter("G_min", PAPER_G_MIN, _gains("n"), "G's lower limits (an entry "
                   "whose limits coincide stays fixed)", "G_min"),
    Hyperparameter("G_max", PAPER_G_MAX, _gains("n"), "G's upper limits", "G_max"),
    Hyperparameter("K_init", PAPER_K_INIT, _gains("m"), "corrective gain at the start, "
                   "(m, m), N m; U_c = K h(S) (17)"),
    Hyperparameter("K_min", PAPER_K_MIN, _gains("m"), "K's lower limits, N m", "K_min"),
    Hyperparameter("K_max", PAPER_K_MAX, _gains("m"), "K's upper limits, N m", "K_max"),
    Hyperparameter("U_max", (500.0, 200.0),
                   Matrix(lambda m: (m,), lambda a: not np.any(a <= 0), "numbers > 0 (N m)"),
                   "NN1's output scale per joint, N m (23)", "U_max"),
    Hyperparameter("input_max", (np.pi, 5.0), InputMaxima(),
                   "Z's normalising maxima (not published): per component of [q_d, q_d', "
                   "q, q'], or a pair (rad, rad/s) for every joint", "input_max"),
    Hyperparameter("boundary_layer", 0.5, above(0.0), "S_b of (38), (42) (not published)",
                   "boundary_layer"),
    Hyperparameter("nn2_increments", "per_sample", Choice(NN2_INCREMENTS),
                   "(37), (41) as increments per sample (as printed) or as rates x Ts",
                   "nn2_step_scale"),
    Hyperparameter("integral", "rectangle", Choice(INTEGRALS),
                   "discretisation of Int h(S_i) dt in (37)", "integral_trapezoid"),
    Hyperparameter("integral_leak", 0.0, at_least(0.0), "a leak on Int h(S_i) dt, 1/s; "
                   "0 off", "integral_leak"),
    Hyperparameter("integral_reset", False, Flag(), "reset Int h(S_i) dt whenever S_i "
                   "enters the boundary layer", "integral_reset"),
    Hyperparameter("nn1_derivative", "printed", Choice(NN1_DERIVATIVES),
                   "(30) as printed, or with h's 1/2 (the exact gradient of (24))",
                   "nn1_hidden_factor"),
    Hyperparameter("nn1_bias", False, Flag(), "bias inputs of NN1 (none printed)",
                   "nn1_bias"),
    Hyperparameter("adapt_stop_error", 1e-3, at_least(0.0), "G and K stop adapting while "
                   "every position error is below this, rad; 0 never stops",
                   "adapt_stop_error"),
    Hyperparameter("boundary_layer_rule", True, Flag(), "(38), (42); false: (37), (41) "
                   "everywhere", "boundary_layer_rule"),
    Hyperparameter("use_nn1", True, Flag(), "NN1's output in U (14)", "use_nn1"),
    Hyperparameter("learn_nn1", True, Flag(), "NN1 learns (25), (29)", "learn_nn1"),
    Hyperparameter("adapt_nn2", True, Flag(), "G and K adapt (37)-(42); with use_nn1 "
                   "false: the fixed-gain SMC U = K h(G E)", "adapt_nn2"),
    Hyperparameter("weight_init", 0.01,
                   # (numpy's uniform(-w, w) overflows for w beyond ~9e307)
                   Real(lambda x: 0.0 <= x <= 1e300, f"a number in [0, {1e300:g}]"),
                   "NN1's weights start uniform in "
                   "[-w, w] from the seed"),
    Hyperparameter("nn1_step", "plain", Choice(NN1_STEPS), "NN1's step: plain mu, "
                   "normalised by each layer's input, or bounded by the sliding rate",
                   "nn1_normalised, nn1_rate_gain"),
    Hyperparameter("nn1_leak", 0.0, at_least(0.0), "sigma of a leak on every NN1 weight; "
                   "0 off", "nn1_leak"),
    Hyperparameter("nn1_leak_rule", "sigma", Choice(NN1_LEAK_RULES), "sigma-modification, "
                   "or e-modification (leak x |U_c / U_max|)", "nn1_e_modification"),
    Hyperparameter("nn1_dead_zone", 0.0,
                   _fraction(False, "a number in [0, 1) (fraction of U_max)"),
                   "no learning from output j while |U_c,j| < this x U_max,j; 0 off",
                   "nn1_dead_zone"),
    Hyperparameter("nn1_weight_max", math.inf,
                   Real(lambda x: x > 0.0, "a number > 0 (inf: no projection)", finite=False),
                   "every NN1 weight projected onto [-w, w] after each update; inf off",
                   "nn1_weight_max"),
    Hyperparameter("nn1_inputs", "desired_and_state", Choice(NN1_INPUTS), "Z = [X_d; X] "
                   "(22), or X_d only (X held at 0: a learned feedforward)",
                   "nn1_desired_only"),
    Hyperparameter("gain_backoff", 0.0,
                   Real(lambda x: 0.0 < x < 1.0, "0 (off) or a factor in (0, 1)",
                        finite=False, zero=True),
                   "the sample-rate guard's factor on K_jj and joint j's NN1 output "
                   "weights when S_j jumps across the layer; 0 off", "gain_backoff"),
    Hyperparameter("gain_backoff_floor", 1e-3,
                   _fraction(True, "a fraction of K_max in (0, 1]"),
                   "the guard lowers K_jj no further than this x K_max,jj",
                   "gain_backoff_floor"),
    Hyperparameter("gain_backoff_level", 2.0,
                   Real(lambda x: 0.0 < x < math.inf, "a level > 0 of S", finite=False),
                   "|S_j| a jump must exceed on both sides to trip the guard",
                   "gain_backoff_level"),
    Hyperparameter("nn1_rate_gain", 0.7,
                   Real(lambda x: 0.0 < x < math.inf,
                        "a factor > 0 on the estimated sliding rate", finite=False),
                   "nn1_step = 'sliding_rate': NN1's learning gain over the sliding "
                   "loop's rate", "nn1_rate_gain"),
    Hyperparameter("nn1_rate_cap", 0.05,
                   _fraction(True, "a learning gain per sample in (0, 1]"),
                   "nn1_step = 'sliding_rate': the learning gain per sample at most",
                   "nn1_rate_cap"),
    Hyperparameter("nn1_hidden", "shared", Choice(NN1_HIDDEN), "every output reads all 4n "
                   "hidden units (23), or only its joint's group of 8", "nn1_per_joint"),
    Hyperparameter("nn1_rate_b", 0.0,
                   Matrix(lambda m: (m,), lambda a: not np.any(a < 0),
                          "numbers >= 0 (1/(kg m^2); 0: estimated online)"),
                   "nn1_step = 'sliding_rate': each joint's control effectiveness b_j "
                   "~ (M^-1)_jj the step reads (an identification's); 0: estimated online",
                   "nn1_rate_b"),
])


def _relations(v: dict[str, Any]) -> None:
    """What no single row can check: limits ordered, initial values within them, a
    velocity term in every S_j, and a K_max diagonal for the sliding-rate step's prior."""
    m = v["n_joints"]
    for X in ("G", "K"):
        lo, hi, x0 = v[f"{X}_min"], v[f"{X}_max"], v[f"{X}_init"]
        if np.any(lo > hi):
            raise ConfigError(f"nsmc.{X}_min", lo.tolist(), f"<= {X}_max elementwise")
        if np.any(x0 < lo) or np.any(x0 > hi):
            raise ConfigError(f"nsmc.{X}_init", x0.tolist(),
                              f"within [{X}_min, {X}_max] elementwise")
    if np.any(np.diag(v["G_init"][:, m:]) <= 0) or np.any(np.diag(v["G_min"][:, m:]) <= 0):
        raise ConfigError("nsmc.G_min", v["G_min"].tolist(),
                          "velocity coefficients G[j, m+j] > 0 (S_j must contain e_j')")
    if v["nn1_step"] == "sliding_rate" and np.any(np.diag(v["K_max"]) <= 0):
        raise ConfigError("nsmc.K_max", v["K_max"].tolist(), "a diagonal > 0 with "
                          "nn1_step = 'sliding_rate' (it scales the estimator's prior)")


# --------------------------------------------------------------------------------------
@register_controller("nsmc", kernel=nsmc_step, fast_step=nsmc_fast_step,
                     fast_step_checks=True, two_joint_kernel=nsmc_step_two_joints,
                     preset=False)
class NSMC(Controller):
    """Neuro sliding mode controller for m joints.

    Every keyword is a row of :data:`HYPERPARAMETERS` (its default, what it allows, its
    meaning; docs/configuration.md lists them); they are stored as given and checked at
    :meth:`reset`. ``use_nn1=False, adapt_nn2=False`` is the model-free fixed-gain SMC
    U = K h(G E).
    """

    name = "nsmc"
    hyperparameters = HYPERPARAMETERS

    def __init__(self, **hyperparameters: Any) -> None:
        self._store(**HYPERPARAMETERS.given(hyperparameters))

    __init__.__signature__ = HYPERPARAMETERS.signature()  # type: ignore[attr-defined]

    # --- presets ---------------------------------------------------------------------
    @classmethod
    def paper(cls, plant: Any = None, reference: Any = None, identification: Any = None,
              **overrides: Any) -> NSMC:
        """The faithful form with every published value (docs/equations.md).

        With a ``plant``, the published gains carry over as fractions of the published
        arm's torque limits (:func:`faithful_sizing`); on the paper arm that is the
        published values themselves. ``reference`` is accepted for a uniform signature
        (the faithful form's normalisation is the published-style (pi, 5)). With an
        ``identification`` K is held to the sampled loop gain of
        :func:`identified_gains` (a deviation beside the printed form).
        """
        if identification is not None:
            base = plant if plant is not None else _PaperArmLimits()
            kw = identified_gains(faithful_sizing(base, overrides), identification,
                                  overrides.get("Ts", PAPER_TS), scale_nn1=False)
        else:
            kw = faithful_sizing(plant, overrides) if plant is not None else {}
        kw.update(overrides)
        return cls(**kw)

    @classmethod
    def recommended(cls, plant: Any = None, reference: Any = None,
                    identification: Any = None, **overrides: Any) -> NSMC:
        """The recommended preset sized for ``plant`` and ``reference`` by
        :func:`recommended_sizing` (torque limits, the reference's maxima, the sample
        time; no model). Without a plant: the paper arm and the paper's reference.
        docs/reproduction.md and docs/any_manipulator.md give the evidence."""
        if plant is None:
            plant, reference = _paper_task(reference)
        kw = recommended_sizing(plant, reference, overrides, identification)
        kw.update(overrides)
        return cls(**kw)

    @classmethod
    def model_free(cls, plant: Any = None, reference: Any = None,
                   identification: Any = None, **overrides: Any) -> NSMC:
        """The exact model-free twin of ``recommended(plant, reference)``: the same G
        and K, both networks off (U = K h(G E), fixed gains). Without a plant, the
        twin of the paper-arm sizing (``recommended()``)."""
        if plant is None:
            plant, reference = _paper_task(reference)
        kw = recommended_sizing(plant, reference, overrides, identification)
        kw.update(overrides)
        kw.update(MODEL_FREE)
        return cls(**kw)

    @classmethod
    def for_joints(cls, n_joints: int, U_max: Any, *, K_fraction: float = 0.8,
                   **overrides: Any) -> NSMC:
        """Gains for an m-joint arm by the paper's 2-DOF rule.

        Each joint gets the base joint's slopes (lambda 20 in [1, 100], velocity
        coefficient 1 in [0.5, 5]); K is diagonal with K_ii = K_fraction * U_max,i
        (the paper's base joint has 400 / 500 = 0.8) in [0.04, 1] * U_max,i (the paper's
        20 / 500), off-diagonals in [-1, 1] N m starting at 0.
        """
        m = int(n_joints)
        U = np.broadcast_to(np.asarray(U_max, dtype=float), (m,)).copy()
        if not (np.all(np.isfinite(U)) and np.all(U > 0)):
            raise ConfigError("U_max", U.tolist(), "finite torque limits > 0 (N m) to size "
                              "K from; for a plant without limits give K_init, K_min, "
                              "K_max and U_max to NSMC(...) directly")
        kw: dict[str, Any] = dict(n_joints=m, U_max=U, **_gains_for(U, K_fraction))
        kw.update(overrides)
        return cls(**kw)

    # --- build -----------------------------------------------------------------------
    def _validated(self) -> dict[str, Any]:
        """Every hyperparameter checked by its row of the table (ConfigError naming
        ``nsmc.<name>``) and against the others; the arrays and numbers as floats."""
        v = HYPERPARAMETERS.validate(self.get_params())
        _relations(v)
        return v

    def _build(self, seed: int | None) -> tuple[np.ndarray, np.ndarray]:
        v = self._validated()
        m = v["n_joints"]
        n = 2 * m
        p = param_layout(m).pack(v)

        layout = self.state_layout()
        s = np.zeros(layout.size)
        rng = np.random.default_rng(seed)
        a = v["weight_init"]
        views = layout.views(s)
        # drawn in this order from the seed: W_z, then W_y
        views["W_z"][...] = rng.uniform(-a, a, views["W_z"].size).reshape(views["W_z"].shape)
        views["W_y"][...] = rng.uniform(-a, a, views["W_y"].size).reshape(views["W_y"].shape)
        if v["nn1_hidden"] == "per_joint":  # output j keeps its own units and the bias
            views["W_y"][:, :4 * n][off_group_mask(m)] = 0.0
        views["G"][...] = v["G_init"]
        views["K"][...] = v["K_init"]
        return p, s

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Load learned state blocks. With ``nn1_hidden = "per_joint"`` a W_y holding
        weights outside a joint's own hidden group (a state trained on the shared layer)
        is refused: those weights would be kept but never read or trained again, and the
        output would jump at the warm start."""
        m = int(self.n_joints)
        h = HIDDEN_PER_JOINT * m  # the hidden units; the bias unit is column h
        per_joint = self.get_params()["nn1_hidden"] == "per_joint"
        wy = state.get("W_y") if per_joint else None
        if wy is not None and np.shape(wy) == (m, h + 1) \
                and np.any(np.asarray(wy, float)[:, :h][off_group_mask(m)] != 0.0):
            raise ConfigError("state.W_y", "nonzero weights outside the joints' hidden "
                              "groups", "zero there under nn1_hidden = 'per_joint' (a "
                              "state trained with nn1_hidden = 'shared' does not load "
                              "into it)")
        super().set_state(state)

    def state_layout(self) -> StateLayout:
        """The blocks of ``state_`` (:data:`STATE_BLOCKS`, shapes :func:`nsmc_state_shapes`)."""
        shapes = nsmc_state_shapes(int(self.n_joints))
        return StateLayout([(name, (r,) if name in VECTOR_BLOCKS else (r, c))
                            for name, (r, c) in zip(STATE_BLOCKS, shapes, strict=True)],
                           n_learned=N_LEARNED)

    @property
    def capabilities(self) -> Capabilities:
        """A sliding variable always; an equivalent-control term only with NN1 on; it
        learns when NN1 learns or NN2 adapts. Never a model (C3)."""
        h = self.get_params()
        return Capabilities(needs_model=False, sliding_variable=True,
                            equivalent_control=bool(h["use_nn1"]),
                            learns=bool(h["use_nn1"] and h["learn_nn1"]) or bool(h["adapt_nn2"]))


# --------------------------------------------------------------------------------------
# Sizing rules: from what a user knows (torque limits, the reference, the sample time)
# --------------------------------------------------------------------------------------
# The recommended preset's readings of the open points, the same on every arm. Each is a
# deviation from, or a choice beside, the faithful ``paper()`` form (docs/reproduction.md):
RECOMMENDED_READINGS: dict[str, Any] = {
    # (37), (41) read as rates (x Ts): per-sample increments drive K and G to their
    # lower limits within seconds and the error grows ~10x.
    "nn2_increments": "rate",
    # Bias inputs let NN1 represent offsets (friction, gravity) without saturating
    # hidden units.
    "nn1_bias": True,
    # A deviation from the published 0.04: with Z normalised by the reference's maxima,
    # mu = 0.04 leaves the paper arm's base-joint U_eq_hat at ~0.4 relative error after
    # 100 s; 0.2 reaches ~0.17.
    "mu": 0.2,
    # The sample-rate guard: K sized from tau_max alone overdrives a light distal joint
    # at the sample time (the UR10's wrist 3: a sampled loop gain ~80 at 2 ms, the wrist
    # spins). It never fires on the six standard arms (their any-arm figures are
    # unchanged), saves the UR10's wrist, and in nsmc suite changes only the 5 ms cells
    # (docs/any_manipulator.md, docs/suite.md).
    "gain_backoff": 0.5,
    # NN1's hidden layer split by joint (8 units each): on a shared layer the heavy
    # joints' learning moves the units a light joint's output reads (UR5's wrist 3 at
    # 0.67x its twin). With the scale below it is the first form that meets the any-arm
    # targets on the five arms #11 names (20 of 20; shared: 16); measured beside the
    # shared layer in docs/any_manipulator.md ("NN1's hidden layer").
    "nn1_hidden": "per_joint",
}
#: K_init = K_FRACTION x tau_max (the paper's base joint: 400 / 500 N m)
K_FRACTION = 0.8
#: NN1's output scale U_max = NN1_SCALE_FRACTION x tau_max. The scale must cover the
#: equivalent control with room to spare (on the Lewis vertical arm gravity needs ~0.5
#: tau_max: at a scale of 0.5 NN1's output sigmoid saturates and bursts) and stay small
#: enough that NN1 works in its sigmoid's linear range. With per-joint hidden groups,
#: 0.5 / 0.6 / 0.75 / 1 met 18 / 17 / 20 / 18 of the 20 targets on the five arms
#: (docs/any_manipulator.md).
NN1_SCALE_FRACTION = 0.75
#: floors of the normalising maxima, for a joint the reference holds still (rad, rad/s)
INPUT_MAX_FLOOR = (0.1, 0.1)
#: the published arm's torque limits, which the published gains are fractions of
PAPER_TAU_MAX = (500.0, 200.0)
#: the hyperparameters a sizing rule takes from the torque limits
TORQUE_SIZED = ("K_init", "K_min", "K_max", "U_max")

MODEL_FREE = {"use_nn1": False, "learn_nn1": False, "adapt_nn2": False}


def _gains_for(U: np.ndarray, K_fraction: float) -> dict[str, Any]:
    """The paper's 2-DOF rule for m joints with torque scale U (m,)."""
    m = U.size
    eye = np.eye(m)
    return dict(G_init=np.hstack([20.0 * eye, 1.0 * eye]),
                G_min=np.hstack([1.0 * eye, 0.5 * eye]),
                G_max=np.hstack([100.0 * eye, 5.0 * eye]),
                K_init=np.diag(K_fraction * U), K_min=np.diag(0.04 * U) - (1 - eye),
                K_max=np.diag(U) + (1 - eye))


def _torque_scale(plant: Any, given: dict[str, Any]) -> np.ndarray:
    """The plant's finite torque limits; infinite or missing limits are refused unless
    every torque-sized hyperparameter is given (then any placeholder will do)."""
    from .sizing import finite_limits, torque_limits

    tau = finite_limits(plant)
    if tau is None:
        if all(k in given for k in TORQUE_SIZED):
            return np.ones(int(plant.n_joints))
        return torque_limits(plant, "NSMC", TORQUE_SIZED)
    return tau


def faithful_sizing(plant: Any, given: dict[str, Any] | None = None) -> dict[str, Any]:
    """The faithful form's sizing for ``plant``: the published G, and K and NN1's U_max
    as the published fractions of the published arm's limits (500 / 200 N m), applied
    to the plant's torque limits. On a two-joint arm each joint keeps its published
    fraction (K_init 0.8 / 0.675, K_min 0.04 / 0.005, K_max and U_max 1); on m != 2
    joints, the paper's 2-DOF rule (:meth:`NSMC.for_joints`, the base joint's fractions).
    On the paper arm this is exactly the published values."""
    m = int(plant.n_joints)
    tau = _torque_scale(plant, given or {})
    kw: dict[str, Any] = {"n_joints": m}
    if m == 2:
        r = tau / np.asarray(PAPER_TAU_MAX)
        kw.update(K_init=np.asarray(PAPER_K_INIT) * np.diag(r) + 0.0,
                  K_min=_scaled_diag(PAPER_K_MIN, r), K_max=_scaled_diag(PAPER_K_MAX, r),
                  U_max=np.asarray(PAPER_TAU_MAX) * r)
    else:
        kw.update(U_max=tau, **_gains_for(tau, K_FRACTION))
    return kw


def _scaled_diag(published: Any, r: np.ndarray) -> np.ndarray:
    """A published 2 x 2 gain with its diagonal scaled by r (off-diagonals kept, N m)."""
    a = np.array(published, dtype=float)
    a[np.diag_indices(2)] = np.diag(a) * r
    return a


def recommended_sizing(plant: Any, reference: Any = None,
                       given: dict[str, Any] | None = None,
                       identification: Any = None) -> dict[str, Any]:
    """The recommended preset's hyperparameters for ``plant`` and ``reference``.

    The same rule on every arm, from what a user knows: the torque limits tau_max (K by
    the paper's 2-DOF rule with K_init = 0.8 tau_max; NN1's output scale U_max =
    0.75 tau_max), the reference's maxima per joint (Z normalised by max |q_d| and
    max |q_d'|, floored at 0.1; the published-style (pi, 5) without a reference) and
    the readings of :data:`RECOMMENDED_READINGS`. Infinite torque limits: a
    ConfigError naming the controller keys to give instead. With an
    ``identification`` (:class:`nsmc.identify.Identification`), K and NN1's scale are
    then held to what the arm shows (:func:`identified_gains`).
    """
    from ..trajectories import reference_bounds

    m = int(plant.n_joints)
    tau = _torque_scale(plant, given or {})
    kw: dict[str, Any] = dict(RECOMMENDED_READINGS)
    kw.update(n_joints=m, U_max=NN1_SCALE_FRACTION * tau, **_gains_for(tau, K_FRACTION))
    if reference is not None:
        b = reference_bounds(reference)
        qmax = np.maximum(np.broadcast_to(np.asarray(b.q, float), (m,)), INPUT_MAX_FLOOR[0])
        vmax = np.maximum(np.broadcast_to(np.asarray(b.dq, float), (m,)), INPUT_MAX_FLOOR[1])
        kw["input_max"] = np.concatenate([qmax, vmax, qmax, vmax])
    if identification is not None:
        from ..identify.result import as_identification

        ident = as_identification(identification, m)
        assert ident is not None
        Ts = float((given or {}).get("Ts", ident.Ts))
        kw.update(IDENTIFIED_READINGS)
        kw = identified_gains(kw, ident, Ts)
    return kw


#: With an identification the recommended form also changes two readings (chosen on the
#: population seeds 1 and 2, 40 arms, 8 cycles: all four any-arm targets on 6 of 40
#: arms with the readings above, 16 with these; docs/identification.md, "Choosing the
#: rule"). The sliding-rate step bounds NN1's move per sample by lam Ts U_c with lam =
#: nn1_rate_gain x the sliding loop's rate: the plain step's move grows with NN1's
#: weights, and on arms whose joints' b spans decades NN1's output then flips between
#: +-U_max from one sample to the next on the heavy joints (their K is not what flips).
#: gain 2 / cap 0.2 is the middle of a plateau (gain 2-3, cap 0.1-0.3: 14-17 of 40;
#: gain 0.7: 10; gain 5: 13). NN2 off: the same form with NN2 adapting met 8 of 40;
#: K and G stay at their identified sizes, which is what NN2 would otherwise move.
#: The step reads the identified b (identified_gains sets nn1_rate_b): with the online
#: estimate, 35 of 80 arms of seeds 1-4 met all targets, 42 with the identified b.
IDENTIFIED_READINGS: dict[str, Any] = {
    "nn1_step": "sliding_rate",
    "nn1_rate_gain": 2.0,
    "nn1_rate_cap": 0.2,
    "adapt_nn2": False,
}


#: with an identification, NN1's output scale U_max = NN1_UEQ_MARGIN x the identified
#: equivalent-control peak, between NN1_SCALE_FLOOR and NN1_SCALE_FRACTION of tau_max:
#: room for the equivalent control (the 0.75 tau_max of the rule without one covered
#: the Lewis arm's 0.49) without a scale that lets NN1's output run to most of the
#: torque limit on a joint that needs a tenth of it
NN1_UEQ_MARGIN = 3.0
#: with an identification, K's off-diagonal limits within this fraction of the row's
#: K_max,jj
OFFDIAG_FRACTION = 0.005
#: with an identification, the sampled loop's slope is lowered through K_jj down to
#: this x the identified equivalent-control peak, and through row j of G beyond it:
#: lowering K alone left arms whose light base joint allows a slope of ~14 N m s/rad
#: with K_jj = 14 N m against a 150 N m equivalent control, so neither the twin nor
#: NSMC could hold the reference (0.6-1 rad errors). Chosen on population seeds 1-4
#: (80 arms, 8 cycles): all any-arm targets on 42 arms with K alone, 47 / 49 / 50 / 50
#: with 1, 1.5, 2, 3 (docs/identification.md)
K_EQUIVALENT_MARGIN = 2.0
NN1_SCALE_FLOOR = 0.1


def identified_gains(kw: dict[str, Any], identification: Any, Ts: float, *,
                     scale_nn1: bool = True) -> dict[str, Any]:
    """A sizing's K held to the sampled loop gain the arm shows.

    Per joint j, with b_j the identification's largest (M^-1)_jj over the reference
    and h'(0) = 1/2: K_init,jj is scaled so that h'(0) G_v,init,jj K_init,jj b_j Ts <=
    :data:`~nsmc.controllers.sizing.LOOP_GAIN` (it is only ever lowered), K_min,jj and
    row j's off-diagonal limits by the same factor, and K_max,jj further so that the
    same figure at G_v,max and K_max stays <= LOOP_GAIN_LIMIT (not below K_init,jj),
    G_v's upper limit too where K_max alone cannot; row j's off-diagonal limits within
    OFFDIAG_FRACTION x K_max,jj; (37)'s g1 scaled by the smallest factor. With
    ``scale_nn1``, NN1's U_max = NN1_UEQ_MARGIN x the identified equivalent
    control's peak, within [NN1_SCALE_FLOOR, NN1_SCALE_FRACTION] x tau_max."""
    from ..identify.result import H_SLOPE, as_identification
    from .sizing import LOOP_GAIN, LOOP_GAIN_LIMIT, slope_factor

    out = dict(kw)
    m = int(out["n_joints"])
    ident = as_identification(identification, m)
    assert ident is not None
    K0 = np.array(out["K_init"], dtype=float)
    Kmin = np.array(out["K_min"], dtype=float)
    Kmax = np.array(out["K_max"], dtype=float)
    Gv0 = np.diag(np.asarray(out.get("G_init", PAPER_G_INIT), float)[:, m:])
    Gvmax = np.diag(np.asarray(out.get("G_max", PAPER_G_MAX), float)[:, m:])
    d = np.diag_indices(m)
    f = slope_factor(H_SLOPE * Gv0 * K0[d], ident, Ts, LOOP_GAIN)
    off = ~np.eye(m, dtype=bool)
    # K_jj no lower than K_EQUIVALENT_MARGIN x the equivalent control's peak (its
    # torque-sized value if that is lower): the rest of the factor lowers row j of G,
    # whose direction G_p / G_v (the surface) stays, so the slope at S = 0 is the same
    # and the corrective control can still reach the torque the reference needs
    fK = np.maximum(f, np.minimum(1.0, K_EQUIVALENT_MARGIN
                                  * np.asarray(ident.ueq_peak, float) / K0[d]))
    fG = f / fK
    for X, printed in (("G_init", PAPER_G_INIT), ("G_min", PAPER_G_MIN),
                       ("G_max", PAPER_G_MAX)):
        out[X] = np.array(out.get(X, printed), dtype=float) * fG[:, None]
    Gv0, Gvmax, f = Gv0 * fG, Gvmax * fG, fK
    K0[d] *= f
    Kmin[d] = np.minimum(Kmin[d] * f, K0[d])
    Kmax[d] *= f
    f2 = slope_factor(H_SLOPE * Gvmax * Kmax[d], ident, Ts, LOOP_GAIN_LIMIT)
    Kmax[d] = np.maximum(Kmax[d] * f2, K0[d])
    # the off-diagonal limits (the paper's +-1 N m) no more than OFFDIAG_FRACTION of
    # their row's K_max: +-1 N m beside a light joint's K_jj of 0.02 N m would let the
    # other joints' S drive it (on the paper arm, 0.005 x 200 N m = 1 N m: unchanged)
    row = np.repeat(OFFDIAG_FRACTION * Kmax[d], m).reshape(m, m)
    Kmax[off] = np.minimum(Kmax[off], row[off])
    Kmin[off] = np.maximum(Kmin[off], -row[off])
    # where K_max alone cannot hold it (K_max = K_init), G_v's upper limit does
    Gmax = np.array(out.get("G_max", PAPER_G_MAX), dtype=float)
    f3 = slope_factor(H_SLOPE * Gvmax * Kmax[d], ident, Ts, LOOP_GAIN_LIMIT)
    Gmax[d[0], m + d[1]] = np.maximum(Gvmax * f3, Gv0)
    out.update(K_init=K0, K_min=Kmin, K_max=Kmax, G_max=Gmax)
    # the sliding-rate step reads the identified b instead of estimating it online (the
    # estimate assumes unsaturated torque and a joint moved by its own torque only)
    out.setdefault("nn1_rate_b", ident.b_max)
    # (37)'s first term moves K by g1 S Int h dt, N m whatever K's scale: on a joint
    # whose K was lowered by f its relative rate grows by 1/f. g1 scales with the
    # smallest f (gammas are one set for all joints), so no joint's K runs away.
    g = np.array(out.get("gammas", PAPER_GAMMAS), dtype=float)
    g[0] *= float(np.min(f))
    out["gammas"] = g
    if scale_nn1:
        tau = np.asarray(ident.tau_max, float)
        U = np.clip(NN1_UEQ_MARGIN * np.asarray(ident.ueq_peak, float),
                    NN1_SCALE_FLOOR * tau, NN1_SCALE_FRACTION * tau)
        out["U_max"] = U
    return out


class _PaperArmLimits:
    """What a sizing rule reads of the paper arm (its joint count and torque limits),
    without importing a plant into the controllers."""

    n_joints = 2
    tau_max = PAPER_TAU_MAX


def _paper_task(reference: Any) -> tuple[Any, Any]:
    """The paper arm's limits and (unless given) the paper's reference."""
    from ..trajectories import paper_reference

    return _PaperArmLimits(), (reference if reference is not None else paper_reference())


# --------------------------------------------------------------------------------------
# Presets (config kinds): each the same rule on every plant
# --------------------------------------------------------------------------------------
def _kind(make: Any, forced: dict[str, Any] | None = None) -> Any:
    def build(plant: Any, Ts: float, /, reference: Any = None, identification: Any = None,
              **hyper: Any) -> NSMC:
        kw: dict[str, Any] = {"Ts": Ts}
        kw.update(hyper)
        kw.update(forced or {})
        return make(plant, reference, identification=identification, **kw)
    return build


register_preset("nsmc", NSMC, _kind(NSMC.paper),
                description="NSMC, the faithful form (NSMC.paper(plant)): the published "
                            "gains as fractions of the torque limits")
register_preset("nsmc_recommended", NSMC, _kind(NSMC.recommended),
                description="NSMC, the recommended preset (NSMC.recommended(plant, "
                            "reference)), sized from the torque limits and the reference")
register_preset("smc_model_free", NSMC, _kind(NSMC.paper, MODEL_FREE),
                description="U = K h(G E), fixed gains, no model: the faithful form's "
                            "twin (the paper's published gains on the paper arm)")
register_preset("nsmc_recommended_model_free", NSMC, _kind(NSMC.recommended, MODEL_FREE),
                description="U = K h(G E), fixed gains, no model: the recommended "
                            "preset's exact twin (NSMC.model_free(plant, reference))")
