"""The reproduction's three-line bottom line (``nsmc reproduce`` prints it, report.md
opens with it): the claims that held per NSMC variant, the ones that failed with the
measured number behind each, claims not evaluated, and where the report is."""

from __future__ import annotations

from nsmc.studies.paper.preset import bottom_line


def _claim(cid, who, holds, **measured):
    return {"id": cid, "controller": who, "holds": holds, "measured": measured}


def test_bottom_line_names_what_held_what_failed_and_why():
    claims = [
        _claim("C1", "nsmc", True, ratio=[1e-4, 2e-4]),
        _claim("C2", "nsmc", False, ratio=[26.0, 8.9]),
        _claim("C1", "nsmc_recommended", True, ratio=[1e-4, 1e-4]),
        _claim("C4", "nsmc_recommended", False, ueq_correlation=[0.5, 0.6],
               ueq_relative_error=[0.7, 0.8]),
        _claim("C6", "nsmc_recommended", None),
    ]
    lines = bottom_line(claims, "out/report.md")
    assert len(lines) == 3
    assert lines[0] == ("Reproduced: the faithful form (`nsmc`, the paper as printed): C1; "
                        "the recommended form (`nsmc_recommended`): C1.")
    assert "C2 error below the model-free twin's (ratio [26, 8.9] to the twin)" in lines[1]
    assert "C4 NN1 learns U_eq (corr. [0.5, 0.6], rel. error [0.7, 0.8])" in lines[1]
    assert lines[1].endswith("not evaluated: C6 (their runs are missing).")
    assert lines[2].startswith("Report: out/report.md")


def test_bottom_line_without_nsmc_runs_says_so():
    lines = bottom_line([], "r.md")
    assert lines[0] == "Reproduced: no claim was evaluated (no NSMC variant ran)."
    assert len(lines) == 3
