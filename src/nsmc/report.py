"""Reports from a metrics document: ``metrics.json``, ``metrics.csv`` and ``report.md``.

The metrics document is the dict the experiment pipeline builds
(:func:`nsmc.experiments.pipeline.run_experiment`)::

    {"nsmc_version": ..., "scenario": {..., "joint_names": [...]},
     "window": {"final": [t0, t1]},
     "controllers": {label: {"success", "message", <every registered metric>,
                             <variant>: {...}}},
     "claims": [{"id", "text", "holds", "measured", ...}]}

This module only formats it (it never simulates) and knows no experiment: metric
columns come from the metric registry (:data:`nsmc.metrics.METRICS`), joint names from
the document, and experiment-specific text (a claims section, a scenario description)
is handed in by the caller. Every file is written atomically (:mod:`nsmc.io`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from .io import to_jsonable
from .metrics import METRICS, metric_names


def metrics_json(doc: Mapping[str, Any]) -> str:
    """The metrics document as strict JSON (no NaN)."""
    return json.dumps(to_jsonable(doc), indent=2, allow_nan=False) + "\n"


def joint_names(doc: Mapping[str, Any], m: int) -> list[str]:
    """The document's joint names (joint1..jointm if it records none)."""
    names = doc.get("scenario", {}).get("joint_names")
    if names and len(names) == m:
        return [str(n) for n in names]
    return [f"joint{j + 1}" for j in range(m)]


def variants(doc: Mapping[str, Any]) -> list[str]:
    """Names of the variant runs nested under the controllers (e.g. ``"payload"``)."""
    out: list[str] = []
    for c in doc["controllers"].values():
        for k, v in c.items():
            if isinstance(v, Mapping) and "rms_error" in v and k not in out:
                out.append(k)
    return out


def metrics_csv(doc: Mapping[str, Any]) -> str:
    """One row per controller and joint: success, every registered metric, and the RMS
    error of each variant run."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    keys = metric_names()
    extra = variants(doc)
    w.writerow(["controller", "joint", "success", *keys, *(f"{v}_rms_error" for v in extra)])
    for name, c in doc["controllers"].items():
        m = len(c["rms_error"])
        names = joint_names(doc, m)
        for j in range(m):
            row = [name, names[j], c["success"]]
            row += [_csv_cell(c.get(k), j) for k in keys]
            row += [_csv_cell(c.get(v, {}).get("rms_error"), j) for v in extra]
            w.writerow(row)
    return buf.getvalue()


def _csv_cell(v: Sequence[Any] | None, j: int) -> str:
    if v is None or v[j] is None:
        return ""
    return repr(float(v[j]))


# --- markdown ------------------------------------------------------------------------------
def num(x: Any) -> str:
    """A number (or list of them) for a report: 3 significant digits, n/a for None."""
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
        return "[" + ", ".join(num(v) for v in x) + "]"
    return str(x)


def metrics_table(doc: Mapping[str, Any]) -> list[str]:
    """One row per controller; each per-joint cell reads joint1 / joint2 / ..."""
    keys = metric_names(table_only=True)
    header = ["controller", "ok", *(METRICS[k].title for k in keys)]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name, c in doc["controllers"].items():
        row = [f"`{name}`", "yes" if c["success"] else f"no: {c['message']}"]
        m = len(c["rms_error"])
        for key in keys:
            v = c.get(key) or [None] * m
            row.append(" / ".join(num(x) for x in v))
        lines.append("| " + " | ".join(row) + " |")
    return lines


def variant_table(doc: Mapping[str, Any], variant: str) -> list[str]:
    """RMS error of each controller with and without ``variant``."""
    rows = [(n, c) for n, c in doc["controllers"].items() if variant in c]
    if not rows:
        return []
    lines = [f"| controller | RMS e nominal | RMS e with {variant} | ok |", "|---|---|---|---|"]
    for n, c in rows:
        p = c[variant]
        lines.append(f"| `{n}` | {num(c['rms_error'])} | {num(p['rms_error'])} | "
                     f"{'yes' if p['success'] else 'no: ' + p['message']} |")
    return lines


def verdict(holds: bool | None) -> str:
    return {True: "PASS", False: "FAIL", None: "NOT EVALUATED"}[holds]


def claim_numbers(measured: Mapping[str, Any]) -> str:
    """The measured numbers of a claim, as ``key = value; ...``."""
    parts = []
    for k, v in measured.items():
        if isinstance(v, Mapping):
            v = ", ".join(f"{a} {num(b)}" for a, b in v.items())
        else:
            v = num(v)
        parts.append(f"{k} = {v}")
    return "; ".join(parts)


def claims_list(claims: Sequence[Mapping[str, Any]]) -> list[str]:
    """Each claim with its verdict and measured numbers (markdown list)."""
    lines = []
    for c in claims:
        who = f" (`{c['controller']}`)" if "controller" in c else ""
        target = ""
        if "meets_target" in c:
            target = f" Target met: {'yes' if c['meets_target'] else 'no'}."
        lines.append(f"- **{c['id']}{who}: {verdict(c['holds'])}.** {c['text']}{target}  ")
        lines.append(f"  Measured: {claim_numbers(c['measured'])}.")
    return lines


def report_markdown(doc: Mapping[str, Any], *, title: str, intro: Sequence[str],
                    figures: Sequence[tuple[str, str]], claims: Sequence[str] = (),
                    figure_note: str = "") -> str:
    """``report.md``: title, the caller's scenario lines, the metrics table over the
    final window, a table per variant, the caller's claims section, the figures with
    their captions.

    Parameters
    ----------
    doc : dict
        The metrics document.
    title : str
        The report's heading.
    intro : sequence of str
        Markdown lines describing the scenario (written under the title).
    figures : sequence of (file name, caption)
        Figures (relative to the report's folder), embedded in this order.
    claims : sequence of str
        Markdown lines of a claims section (empty: none).
    figure_note : str
        A sentence above the figures.
    """
    w = doc["window"]["final"]
    first = next(iter(doc["controllers"].values()), None)
    m = len(first["rms_error"]) if first else 0
    names = " / ".join(joint_names(doc, m))
    L: list[str] = [f"# {title}", "", *intro, ""]
    L += [f"## Controllers (final window {num(w[0])}-{num(w[1])} s)", "",
          f"Per-joint values read {names}; n/a: not defined for that controller (no "
          "sliding variable or no equivalent-control term) or not reached (a run that "
          "stopped before the end of the window has no metrics).", "",
          *metrics_table(doc), ""]
    for v in variants(doc):
        L += [f"### With the {v} (final window)", "", *variant_table(doc, v), ""]
    if claims:
        L += list(claims)
    L += ["## Figures", ""]
    if figure_note:
        L += [figure_note, ""]
    for f, cap in figures:
        L += [f"![{cap}]({f})", "", f"*{cap}*", ""]
    return "\n".join(L)
