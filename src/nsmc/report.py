"""Reports from a metrics document: ``metrics.json``, ``metrics.csv`` and ``report.md``.

The metrics document is the dict built by
:func:`nsmc.experiments.paper.metrics_document`; this module only formats it (it never
simulates). Every file is written atomically: a temp file in the target folder, then
``os.replace``, so a reader never sees a half-written file.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from .io import FILE_MODE, atomic_write_text  # noqa: F401  (re-exported)
from .metrics import SUMMARY_KEYS

# per-joint metrics, in table order: key, column title, format
TABLE_METRICS = (
    ("rms_error", "RMS e (rad)"),
    ("max_abs_error", "max abs e (rad)"),
    ("chattering_index", "chattering index"),
    ("hf_power_ratio", "HF power ratio"),
    ("control_rms", "RMS u (N m)"),
    ("saturation_fraction", "saturated fraction"),
    ("reaching_time", "reaching time (s)"),
    ("ueq_correlation", "U_eq corr."),
    ("ueq_relative_error", "U_eq rel. error"),
)
CSV_METRICS = SUMMARY_KEYS  # every per-joint metric, in nsmc.metrics' order
JOINT_NAMES = ("base", "elbow")

FIGURE_CAPTIONS = {
    "fig07_reference.png": "Fig. 7: reference joint positions and velocities.",
    "fig08_errors.png": "Fig. 8: angular errors e = q_d - q; lower panel zoomed on the "
                        "final cycle.",
    "fig09_phase_base.png": "Fig. 9: phase plane (e1, e1') of the base joint; right panel "
                            "the final cycle; dotted: the sliding line with the final G.",
    "fig10_phase_elbow.png": "Fig. 10: phase plane (e2, e2') of the elbow joint.",
    "fig11_G_lambda.png": "Fig. 11: adapted position slopes G11, G22; lower panel the "
                          "first cycle.",
    "fig12_G_velocity.png": "Fig. 12: adapted velocity coefficients G13, G24.",
    "fig13_K_diagonal.png": "Fig. 13: adapted diagonal gains K11, K22.",
    "fig14_K_offdiagonal.png": "Fig. 14: adapted off-diagonal gains K12, K21.",
    "fig15_slope_S_e.png": "Fig. 15: slope1 = G11/G13, S1 and e1 at the start, each "
                           "shifted/scaled to [-1, 1] for clarity (scale factors in the "
                           "legend); grey: |S1| < S_b.",
    "fig16_K11_S1.png": "Fig. 16: K11 and S1 at the start; grey: |S1| < S_b.",
    "fig17_control.png": "Fig. 17: applied control torques; lower panel the final cycle.",
    "fig18_equivalent_control.png": "Fig. 18: NN1's estimate U_eq_hat (solid/dashed) with "
                                    "the true equivalent control along the surface "
                                    "(light, dashed) for comparison.",
    "compare_errors.png": "Position errors of all controllers over the first and the "
                          "final reference cycle.",
    "compare_control.png": "Applied torques of all controllers over the first and the "
                           "final reference cycle.",
    "compare_cycles.png": "RMS position error per reference cycle, all controllers.",
}


def json_safe(value: Any) -> Any:
    """``value`` with NaN/inf floats replaced by None and numpy scalars/arrays as lists."""
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if hasattr(value, "tolist"):
        return json_safe(value.tolist())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return value


def metrics_json(doc: Mapping[str, Any]) -> str:
    """The metrics document as strict JSON (no NaN)."""
    return json.dumps(json_safe(doc), indent=2, allow_nan=False) + "\n"


def metrics_csv(doc: Mapping[str, Any]) -> str:
    """One row per controller and joint: success, then every per-joint metric."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["controller", "joint", "success", *CSV_METRICS, "payload_rms_error"])
    for name, c in doc["controllers"].items():
        m = len(c["rms_error"])
        for j in range(m):
            row = [name, _joint(j), c["success"]]
            row += [_csv_cell(c.get(k), j) for k in CSV_METRICS]
            row.append(_csv_cell(c.get("payload", {}).get("rms_error"), j))
            w.writerow(row)
    return buf.getvalue()


def _csv_cell(v: Sequence[Any] | None, j: int) -> str:
    if v is None or v[j] is None:
        return ""
    return repr(float(v[j]))


def _joint(j: int) -> str:
    return JOINT_NAMES[j] if j < len(JOINT_NAMES) else f"joint{j + 1}"


# --- markdown ------------------------------------------------------------------------------
def _num(x: Any) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return "n/a"
        return f"{x:.3g}"
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_num(v) for v in x) + "]"
    return str(x)


def _verdict(holds: bool | None) -> str:
    return {True: "PASS", False: "FAIL", None: "NOT EVALUATED"}[holds]


def _claim_numbers(measured: Mapping[str, Any]) -> str:
    parts = []
    for k, v in measured.items():
        if isinstance(v, Mapping):
            v = ", ".join(f"{a} {_num(b)}" for a, b in v.items())
        else:
            v = _num(v)
        parts.append(f"{k} = {v}")
    return "; ".join(parts)


def _claim_failure_sentence(c: Mapping[str, Any]) -> str:
    """A plain statement of what was measured where a claim fails."""
    m = c["measured"]
    who = f"`{c.get('controller', 'nsmc')}`"
    cid = c["id"]
    if cid == "C1":
        return (f"{who} does not eliminate chattering by this measure: its chattering index "
                f"is {_num(m['ratio'])} of the sign SMC's (base, elbow), above the 1% "
                f"threshold.")
    if cid == "C2":
        return (f"{who} does not improve on the model-free SMC here: its final-cycle RMS "
                f"error is {_num(m['ratio'])} times the model-free SMC's.")
    if cid == "C3":
        return f"{who} uses a model: {_claim_numbers(m)}."
    if cid == "C4":
        return (f"NN1 of {who} has not learned the equivalent control by the final cycle: "
                f"correlation {_num(m['ueq_correlation'])}, relative error "
                f"{_num(m['ueq_relative_error'])} (needed >= 0.9 and <= 0.3).")
    if cid == "C5":
        return (f"The adaptation of {who} over the first cycle does not follow Figs. 13-16: "
                f"K11 increments outside/inside the boundary layer "
                f"{_num(m['K11_increment_outside'])} / {_num(m['K11_increment_inside'])} N m "
                f"(expected + / -), slope1 increments "
                f"{_num(m['slope1_increment_outside'])} / "
                f"{_num(m['slope1_increment_inside'])} 1/s (expected - / +).")
    if cid == "C6":
        r, r_mf = m["ratio"], m["smc_model_free_ratio"]
        within = all(x is not None and x <= m["max_ratio"] for x in r)
        less = all(a is not None and b is not None and a < b for a, b in zip(r, r_mf,
                                                                             strict=True))
        why = []
        if not within:
            why.append(f"the error grows beyond {_num(m['max_ratio'])}x")
        if not less:
            why.append("it does not degrade less than the model-free SMC on every joint")
        reason = " and ".join(why) or "a run failed"
        return (f"{who} is not shown robust to the payload ({reason}): RMS error with "
                f"payload / nominal = {_num(r)} against the model-free SMC's {_num(r_mf)}.")
    return f"{who} fails {cid}: {_claim_numbers(m)}."


def _duration_sentence(sc: Mapping[str, Any]) -> str:
    from .experiments.paper import DEFAULT_DURATION

    d, cycles = sc["duration"], sc["duration"] / sc["period"]
    head = f"Duration {_num(d)} s ({_num(cycles)} reference cycles)"
    if d == DEFAULT_DURATION:
        return f"{head}, the default, chosen to let NN1 converge."
    if d < DEFAULT_DURATION:
        return (f"{head}: shorter than the default {_num(DEFAULT_DURATION)} s, which is "
                f"chosen to let NN1 converge; the verdicts of this run describe an NN1 "
                f"that is still learning.")
    return f"{head} (the default {_num(DEFAULT_DURATION)} s is chosen to let NN1 converge)."


def _preset_difference(sc: Mapping[str, Any]) -> list[str]:
    """How ``nsmc_recommended`` differs from the faithful ``nsmc`` (hyperparameters)."""
    cs = sc.get("controllers", {})
    if "nsmc" not in cs or "nsmc_recommended" not in cs:
        return []
    a, b = cs["nsmc"]["params"], cs["nsmc_recommended"]["params"]
    diff = [f"{k} = {_num(b[k])} (faithful: {_num(a.get(k))})" for k in b
            if a.get(k) != b[k]]
    if not diff:
        return ["- `nsmc_recommended` has the same hyperparameters as the faithful `nsmc`."]
    return ["- `nsmc_recommended` differs from the faithful `nsmc` in: " + "; ".join(diff)
            + "."]


def _caveats(claims: Sequence[Mapping[str, Any]]) -> list[str]:
    """Claims that hold only in a weak sense, stated with their numbers."""
    by = {(c["id"], c.get("controller")): c for c in claims}
    out = []
    for (cid, who), c in by.items():
        c2 = by.get(("C2", who))
        if cid == "C6" and c["holds"] and c2 is not None and c2["holds"] is False:
            out.append(f"C6 holds for `{who}` only relative to its own nominal error, which "
                       f"is already {_num(c2['measured']['ratio'])} times the model-free "
                       f"SMC's (C2).")
        if cid in ("C2", "C4") and c["holds"] and c.get("meets_target") is False:
            out.append(f"{cid} holds for `{who}` at its threshold but not at the paper's "
                       f"target (see the measured numbers above).")
    return out


def _table(doc: Mapping[str, Any]) -> list[str]:
    """One row per controller; each per-joint cell reads "base / elbow"."""
    header = ["controller", "ok", *(title for _, title in TABLE_METRICS)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name, c in doc["controllers"].items():
        row = [f"`{name}`", "yes" if c["success"] else f"no: {c['message']}"]
        for key, _ in TABLE_METRICS:
            v = c.get(key) or [None, None]
            row.append(" / ".join(_num(x) for x in v))
        lines.append("| " + " | ".join(row) + " |")
    return lines


def _payload_table(doc: Mapping[str, Any]) -> list[str]:
    rows = [(n, c) for n, c in doc["controllers"].items() if "payload" in c]
    if not rows:
        return []
    lines = ["| controller | RMS e nominal (base, elbow) | RMS e with payload "
             "(base, elbow) | ok |", "|---|---|---|---|"]
    for n, c in rows:
        p = c["payload"]
        lines.append(f"| `{n}` | {_num(c['rms_error'])} | {_num(p['rms_error'])} | "
                     f"{'yes' if p['success'] else 'no: ' + p['message']} |")
    return lines


def report_markdown(doc: Mapping[str, Any], figures: Iterable[str], wall_time: float,
                    nsmc_figures_from: str | None = None) -> str:
    """``report.md``: scenario, table of controllers, claims, figures, wall time.

    Parameters
    ----------
    doc : dict
        The metrics document.
    figures : iterable of str
        Figure file names (relative to the report's folder), embedded in this order.
    wall_time : float
        Wall time of the whole reproduction, s.
    nsmc_figures_from : str, optional
        Which controller Figs. 8-18 show.
    """
    sc = doc["scenario"]
    w = doc["window"]["final"]
    L: list[str] = [f"# Reproduction of Ertugrul & Kaynak (2000), nsmc {doc['nsmc_version']}",
                    ""]
    L += ["## Scenario", "",
          f"- Plant: two-link direct-drive arm (IMI class), p1..p3 = "
          f"{_num([sc['plant']['p1'], sc['plant']['p2'], sc['plant']['p3']])} kg m^2, "
          f"viscous friction {_num(sc['plant']['viscous'])} N m s, Coulomb "
          f"{_num(sc['plant']['coulomb'])} N m, torque limits {_num(sc['plant']['tau_max'])}"
          f" N m.",
          f"- Reference: the paper-style point-to-point cycle (period {_num(sc['period'])} s);"
          f" initial error {_num(sc['initial_error'])} rad.",
          f"- Sampled data: Ts = {_num(sc['Ts'])} s, torque held over {sc['substeps']} RK4 "
          f"substeps.",
          f"- {_duration_sentence(sc)} Metrics over the final cycle "
          f"[{_num(w[0])}, {_num(w[1])}) s.",
          f"- Model-based controllers use the nominal arm scaled by "
          f"{_num(sc['nominal_scale'])} (1 = exact model). Robustness runs add "
          f"{_num(sc['payload_mass'])} kg at the tip at t = {_num(sc['change_time'])} s.",
          f"- Seed {sc['seed']}. Wall time of the whole reproduction: {wall_time:.1f} s.",
          *_preset_difference(sc), ""]
    L += ["## Controllers (final cycle)", "",
          "Per-joint values read base / elbow; n/a: not defined for that controller (no "
          "sliding variable or no equivalent-control term) or not reached. Chattering "
          "index: total variation of the applied torque per second (N m/s); HF power "
          "ratio: share of the torque's power above 50 Hz; reaching time: first time "
          "from which |S| stays within S_b for 0.1 s; U_eq corr. / rel. error: "
          "the controller's U_eq against the true equivalent control along its surface "
          "(15).", "",
          *_table(doc), ""]
    pt = _payload_table(doc)
    if pt:
        L += ["### With the payload (final cycle, after the change)", "", *pt, ""]
    L += ["## Claims", "",
          "Each verdict is computed from the measured numbers below.", ""]
    failing: list[str] = []
    for c in doc["claims"]:
        who = f" (`{c['controller']}`)" if "controller" in c else ""
        target = ""
        if "meets_target" in c:
            target = f" Target met: {'yes' if c['meets_target'] else 'no'}."
        L.append(f"- **{c['id']}{who}: {_verdict(c['holds'])}.** {c['text']}{target}  ")
        L.append(f"  Measured: {_claim_numbers(c['measured'])}.")
        if c["holds"] is False:
            failing.append(_claim_failure_sentence(c))
    L.append("")
    if failing:
        L += ["### Where the claims fail", ""]
        L += [f"- {s}" for s in failing]
        L.append("")
    caveats = _caveats(doc["claims"])
    if caveats:
        L += ["### Caveats", ""]
        L += [f"- {s}" for s in caveats]
        L.append("")
    L += ["## Figures", ""]
    if nsmc_figures_from:
        L += [f"Figs. 8-18 show the `{nsmc_figures_from}` run.", ""]
    else:
        L += ["Figs. 8-18 need an NSMC run (`nsmc` or `nsmc_recommended`); none was run.",
              ""]
    for f in figures:
        cap = FIGURE_CAPTIONS.get(f, f)
        L += [f"![{cap}]({f})", "", f"*{cap}*", ""]
    return "\n".join(L)
