"""``nsmc check``'s warnings: is the task feasible within the torque limits, and does the
sample time suit the arm's loop (docs/identification.md)? ``nsmc run`` prints the same
warnings before a run."""

from __future__ import annotations

from typing import Any

import numpy as np

from .result import Identification

#: the recommended NSMC's slope at S = 0 without an identification: h'(0) G_v K_init =
#: 0.5 x 1 x 0.8 tau_max, N m per rad/s
TORQUE_SIZED_SLOPE = 0.4


def check_lines(sc: Any, ident: Identification | None) -> list[str]:
    """Warnings (each a line) about the scenario's task and sample time; empty when
    nothing is wrong."""
    from ..controllers.sizing import LOOP_GAIN, LOOP_GAIN_LIMIT
    from .model import inverse_dynamics, reference_samples

    plant, ref = sc.plant, sc.reference
    m = int(plant.n_joints)
    names = list(getattr(plant, "joint_names", ())) or [f"joint{j + 1}" for j in range(m)]
    tau = np.broadcast_to(np.asarray(getattr(plant, "tau_max", np.inf), float), (m,))
    out: list[str] = []
    if getattr(plant, "mass_matrix", None) is not None:
        qd, dqd, ddqd = reference_samples(ref)
        need = np.abs(np.array([inverse_dynamics(plant, qd[k], dqd[k], ddqd[k])
                                for k in range(qd.shape[0])])).max(axis=0)
        for j in map(int, np.flatnonzero(need > tau)):
            out.append(f"infeasible: {names[j]} needs {need[j]:.4g} N m along the reference, "
                       f"beyond its limit {tau[j]:.4g} N m")
        for j in map(int, np.flatnonzero((need <= tau) & (need > 0.8 * tau))):
            out.append(f"tight: {names[j]} needs {need[j]:.4g} N m along the reference, "
                       f"{100 * need[j] / tau[j]:.0f} % of its limit (little left for "
                       "feedback)")
    else:
        out.append("feasibility not checked: the plant has no model (mass_matrix, bias)")
    if ident is None:
        if getattr(plant, "mass_matrix", None) is None:
            out.append("sample time not checked: no identification (run nsmc identify)")
            return out
        from .model import from_model

        ident = from_model(plant, ref, sc.options.Ts, options=sc.options)
    Ts = sc.options.Ts
    if np.all(np.isfinite(tau)):
        g = ident.loop_gain(TORQUE_SIZED_SLOPE * tau, Ts)
        for j in range(m):
            if g[j] >= 2.0:
                out.append(f"sample time: {names[j]}'s loop gain per sample at a slope of "
                           f"0.4 tau_max is {g[j]:.3g} >= 2 (b = {ident.b_max[j]:.3g} "
                           f"1/(kg m^2), Ts = {Ts:g} s): a rule sized from the torque limits "
                           f"alone is unstable here; size from an identification (it holds "
                           f"the gain at {LOOP_GAIN:g})")
            elif g[j] > LOOP_GAIN_LIMIT:
                # not from LOOP_GAIN up: the paper arm's joint 2 runs at 1.08 and its
                # torque-sized rules meet C1-C4 there
                out.append(f"sample time: {names[j]}'s loop gain per sample at a slope of "
                           f"0.4 tau_max is {g[j]:.3g} (> {LOOP_GAIN_LIMIT:g}): expect "
                           "ringing or chattering without an identification")
        ripple = ident.slope_limit(LOOP_GAIN, Ts) * np.asarray(ident.noise_dq, float)
        ripple = np.minimum(ripple, TORQUE_SIZED_SLOPE * tau * np.asarray(ident.noise_dq))
        for j in map(int, np.flatnonzero(ripple > 0.05 * tau)):
            out.append(f"noise: {names[j]}'s velocity noise {ident.noise_dq[j]:.3g} rad/s "
                       f"makes a torque ripple of about {ripple[j]:.3g} N m "
                       f"({100 * ripple[j] / tau[j]:.0f} % of its limit) through the "
                       "feedback slope: filter the velocity or sample faster")
    return out
