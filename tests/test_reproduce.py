"""The paper scenario, its claims, the report files and the plotting helpers.

The end-to-end ``nsmc reproduce --quick`` run is in test_cli.py; these tests use short
runs of the scenario (8 s, a few hundredths of a second each) and synthetic inputs.
"""

from __future__ import annotations

import csv
import io
import json
import os
import stat
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nsmc import metrics as mt
from nsmc.controllers import NSMC, PD, SMC, ComputedTorque
from nsmc.errors import ConfigError
from nsmc.io import atomic_write_text, to_jsonable
from nsmc.metrics import metric_names
from nsmc.plants import TwoLinkArm
from nsmc.plots import chattering_names, envelope
from nsmc.report import metrics_csv, metrics_json, report_markdown
from nsmc.sim import SimulationResult
from nsmc.studies.paper import preset as paper
from nsmc.studies.paper.preset import (
    CONTROLLERS,
    DEFAULT_DURATION,
    QUICK_DURATION,
    TWINS,
    PaperScenario,
    adaptation_increments,
    evaluate_claims,
    metrics_document,
    model_hyperparameters,
)
from nsmc.studies.paper.reproduce import reproduce
from nsmc.trajectories import paper_reference

QUICK = PaperScenario(duration=QUICK_DURATION)


@pytest.fixture(scope="module")
def runs():
    """The quick scenario for every controller, and the payload runs (C6)."""
    nominal = {n: paper.run(QUICK, n) for n in CONTROLLERS}
    payload = {n: paper.run(QUICK, n, payload=True) for n in paper.ROBUSTNESS_CONTROLLERS
               if n in CONTROLLERS}
    return nominal, payload


@pytest.fixture(scope="module")
def doc(runs):
    nominal, payload = runs
    return metrics_document(QUICK, nominal, payload)


# --- the scenario ------------------------------------------------------------------------
def test_default_duration_is_whole_cycles():
    sc = PaperScenario()
    assert sc.duration == DEFAULT_DURATION
    assert sc.period == 4.0
    cycles = DEFAULT_DURATION / sc.period
    assert cycles == int(cycles) and cycles >= 2


@pytest.mark.parametrize("duration, final", [(200.0, (196.0, 200.0)), (8.0, (4.0, 8.0)),
                                             (10.0, (4.0, 8.0)), (11.999, (4.0, 8.0))])
def test_final_window_is_the_last_full_cycle(duration, final):
    sc = PaperScenario(duration=duration)
    t0, t1 = sc.final_window()
    assert t1 - t0 == pytest.approx(sc.period)
    assert t1 <= duration + 1e-12 and duration - t1 < sc.period
    assert (t0, t1) == pytest.approx(final)


@pytest.mark.parametrize("kw", [dict(duration=7.9), dict(duration=-1.0),
                                dict(duration=float("nan")), dict(nominal_scale=0.0),
                                dict(payload_mass=-1.0), dict(pd_bandwidth=0.0),
                                dict(initial_error=(0.1,)), dict(Ts=-0.002),
                                dict(substeps=0)])
def test_bad_scenario_raises_config_error(kw):
    with pytest.raises(ConfigError):
        PaperScenario(**kw)


def test_controllers_by_name():
    sc = PaperScenario(duration=8.0, nominal_scale=1.3)
    kinds = {"pd_bandwidth": PD, "computed_torque": ComputedTorque, "smc_sign": SMC, "smc_sat": SMC,
             "smc_sigmoid": SMC, "smc_model_free": NSMC, "nsmc": NSMC,
             "nsmc_recommended": NSMC, "nsmc_recommended_model_free": NSMC}
    assert set(kinds) == set(CONTROLLERS)
    plant = sc.plant()
    for name, cls in kinds.items():
        c = sc.controller(name)
        assert type(c) is cls, name
        if c.needs_model:
            nominal = c.get_params()["nominal"]
            assert nominal is not plant  # its own model, a separate instance
            assert nominal.params.p1 == pytest.approx(1.3 * plant.params.p1)
            assert nominal.params.viscous[1] == pytest.approx(1.3 * plant.params.viscous[1])
    for sw in ("sign", "sat", "sigmoid"):
        assert sc.controller(f"smc_{sw}").get_params()["switching"] == sw
    for twin, of in (("smc_model_free", "nsmc"),
                     ("nsmc_recommended_model_free", "nsmc_recommended")):
        mf, c = sc.controller(twin).get_params(), sc.controller(of).get_params()
        assert not (mf["use_nn1"] or mf["learn_nn1"] or mf["adapt_nn2"])
        for k in ("G_init", "K_init", "G_min", "G_max", "K_min", "K_max"):  # the exact twin
            np.testing.assert_array_equal(np.asarray(mf[k]), np.asarray(c[k]), err_msg=k)
    with pytest.raises(ConfigError, match="nsmc_recommended"):
        sc.controller("nsmc_fast")


def test_pd_poles_at_the_chosen_bandwidth():
    sc = PaperScenario(duration=8.0, pd_bandwidth=20.0)
    p = sc.controller("pd_bandwidth").get_params()
    inertia = np.diag(sc.plant().mass_matrix(np.zeros(2)))
    for i in range(2):
        roots = np.roots([inertia[i], p["Kd"][i], p["Kp"][i]])
        # a double root at -omega: both roots to sqrt(eps)-level accuracy
        np.testing.assert_allclose(roots.real, [-20.0, -20.0], rtol=1e-5)
        np.testing.assert_allclose(roots.imag, 0.0, atol=1e-3)


def test_run_starts_with_the_initial_error(runs):
    nominal, _ = runs
    for name, r in nominal.items():
        assert r.success, (name, r.message)
        np.testing.assert_allclose(r.e[0], QUICK.initial_error, atol=1e-12)
        assert r.t.size == round(QUICK.duration / QUICK.Ts)


def test_payload_run_equals_nominal_until_the_change(runs):
    nominal, payload = runs
    k = int(round(QUICK.change_time / QUICK.Ts))
    for name, rp in payload.items():
        r = nominal[name]
        # the same deterministic loop until the plant is swapped at the first t >= change
        np.testing.assert_array_equal(rp.q[:k + 1], r.q[:k + 1])
        assert np.max(np.abs(rp.q[k + 50:] - r.q[k + 50:])) > 1e-9, name


def test_scenario_dict_is_complete_json():
    d = QUICK.to_dict()
    for key in ("duration", "initial_error", "Ts", "substeps", "nominal_scale",
                "payload_mass", "change_time", "pd_bandwidth", "seed", "period", "plant",
                "payload_plant", "nominal", "reference", "options", "controllers"):
        assert key in d, key
    assert set(d["controllers"]) == set(CONTROLLERS)
    assert d["payload_plant"]["payload"] == pytest.approx(QUICK.payload_mass)
    json.dumps(d, allow_nan=False)


# --- claims --------------------------------------------------------------------------------
def test_model_hyperparameters_by_construction():
    assert model_hyperparameters(QUICK.controller("nsmc")) == []
    assert model_hyperparameters(QUICK.controller("smc_sign")) == ["nominal"]
    assert model_hyperparameters(QUICK.controller("computed_torque")) == ["nominal"]


def test_adaptation_increments_against_a_direct_sum(runs):
    r = runs[0]["nsmc"]
    w = QUICK.initial_window()
    Sb = paper.boundary_layer_of(QUICK, "nsmc")
    inc = adaptation_increments(r, w, Sb)
    d = r.diagnostics
    sums = {"out": [0.0, 0.0], "in": [0.0, 0.0]}
    for k in range(r.t.size - 1):
        if not (w[0] <= r.t[k] < w[1] - 1e-9):
            continue
        s1 = abs(d["S"][k, 0])
        side = "out" if s1 > Sb else ("in" if s1 < Sb else None)
        if side is None:
            continue
        sums[side][0] += d["K"][k + 1, 0, 0] - d["K"][k, 0, 0]
        sums[side][1] += (d["G"][k + 1, 0, 0] / d["G"][k + 1, 0, 2]
                          - d["G"][k, 0, 0] / d["G"][k, 0, 2])
    assert inc["K11_increment_outside"] == pytest.approx(sums["out"][0], abs=1e-9)
    assert inc["K11_increment_inside"] == pytest.approx(sums["in"][0], abs=1e-9)
    assert inc["slope1_increment_outside"] == pytest.approx(sums["out"][1], abs=1e-9)
    assert inc["slope1_increment_inside"] == pytest.approx(sums["in"][1], abs=1e-9)
    # telescoping: the two sums add up to the net change over the window
    k0 = int(np.searchsorted(r.t, w[0] - 1e-12))
    k1 = int(np.searchsorted(r.t, w[1] - 1e-12))
    assert inc["K11_increment_outside"] + inc["K11_increment_inside"] == pytest.approx(
        d["K"][k1, 0, 0] - d["K"][k0, 0, 0], abs=1e-9)
    assert inc["samples_outside"] + inc["samples_inside"] == k1 - k0
    # the faithful NSMC's K11 moves in the first cycle (it is adapting)
    assert abs(inc["K11_increment_outside"]) + abs(inc["K11_increment_inside"]) > 1.0


def _claims(doc, cid):
    return [c for c in doc["claims"] if c["id"] == cid]


def test_every_claim_for_both_variants(doc):
    ids = [(c["id"], c["controller"]) for c in doc["claims"]]
    for v in paper.NSMC_VARIANTS:
        for cid in ("C1", "C2", "C3", "C4", "C5", "C6"):
            assert (cid, v) in ids
    for c in doc["claims"]:
        assert isinstance(c["holds"], bool), c
        assert c["text"] == paper.CLAIM_TEXT[c["id"]]


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    """``reproduce`` of the quick scenario: the claims as written to metrics.json, and the
    runs read back from runs/*.npz."""
    out = tmp_path_factory.mktemp("reproduce")
    reproduce(out, QUICK, progress=False)
    doc = json.loads((out / "metrics.json").read_text())
    runs = {p.stem: SimulationResult.load(p) for p in sorted((out / "runs").glob("*.npz"))}
    return doc, runs


def _rms_e(r, window):
    """RMS of q_d - q over the samples t0 <= t_k < t1, rad (written out, not mt.rms_error)."""
    k = np.flatnonzero((r.t >= window[0] - 1e-9) & (r.t < window[1] - 1e-9))
    return np.sqrt(np.mean((r.q_d[k] - r.q[k]) ** 2, axis=0))


def test_claim_verdicts_from_the_saved_runs(reproduced):
    """Every verdict in metrics.json against the thresholds of CLAIM_TEXT, applied here to
    numbers recomputed from the saved runs; the claims' measured numbers are those."""
    doc, runs = reproduced
    plant = TwoLinkArm.paper()  # the simulated arm (C4's true U_eq)
    period = paper_reference().period
    t1 = period * np.floor(QUICK.duration / period + 1e-9)
    final = (t1 - period, t1)  # the last full reference cycle
    after = (max(final[0], QUICK.duration / 2), t1)  # its part after the payload (C6)
    assert doc["window"]["final"] == list(final)
    for r in runs.values():
        assert r.success and r.t.size == round(QUICK.duration / QUICK.Ts)

    def same(measured, recomputed):
        np.testing.assert_array_equal(np.asarray(measured, float), recomputed)

    checked = set()
    for c in doc["claims"]:
        cid, v, m = c["id"], c["controller"], c["measured"]
        r = runs[v]
        if cid == "C1":  # chattering index <= 1% of sign-SMC's, both joints
            ci = mt.chattering_index(r, final)
            ci_sign = mt.chattering_index(runs["smc_sign"], final)
            same(m["chattering_index"], ci)
            same(m["smc_sign_chattering_index"], ci_sign)
            same(m["ratio"], ci / ci_sign)
            assert c["holds"] is bool(np.all(ci / ci_sign <= 0.01)), c
        elif cid == "C2":  # rms error below the model-free SMC's; target ratio <= 0.2
            tw = TWINS[v]
            assert m["twin"] == tw
            e, e_mf = _rms_e(r, final), _rms_e(runs[tw], final)
            np.testing.assert_allclose(mt.rms_error(r, final), e, rtol=1e-14)
            same(m["rms_error"], mt.rms_error(r, final))
            same(m["twin_rms_error"], mt.rms_error(runs[tw], final))
            np.testing.assert_allclose(m["ratio"], e / e_mf, rtol=1e-13)
            assert c["holds"] is bool(np.all(e / e_mf < 1.0)), c
            assert c["meets_target"] is bool(np.all(e / e_mf <= 0.2)), c
        elif cid == "C3":  # built and run without a plant model
            assert m == {"needs_model": False, "model_hyperparameters": []}
            c_v = QUICK.controller(v)
            assert not c_v.needs_model and "nominal" not in c_v.get_params()
            assert c["holds"] is True
        elif cid == "C4":  # NN1's U_eq: correlation >= 0.9, relative error <= 0.3
            corr = mt.ueq_correlation(r, plant, final)
            rel = mt.ueq_relative_error(r, plant, final)
            same(m["ueq_correlation"], corr)
            same(m["ueq_relative_error"], rel)
            assert c["holds"] is bool(np.all(corr >= 0.9) and np.all(rel <= 0.3)), c
            assert c["meets_target"] is bool(np.all(corr >= 0.99) and np.all(rel <= 0.1)), c
        elif cid == "C5":  # first cycle: K11 up outside |S1| < S_b, down inside; slope1
            S_b = QUICK.controller(v).get_params()["boundary_layer"]  # the reverse
            d = r.diagnostics
            k = np.flatnonzero(r.t < period - 1e-9)
            k = k[k + 1 < r.t.size]
            dK = d["K"][k + 1, 0, 0] - d["K"][k, 0, 0]
            slope = d["G"][:, 0, 0] / d["G"][:, 0, 2]
            ds = slope[k + 1] - slope[k]
            out, inside = np.abs(d["S"][k, 0]) > S_b, np.abs(d["S"][k, 0]) < S_b
            mine = {"K11_increment_outside": dK[out].sum(),
                    "K11_increment_inside": dK[inside].sum(),
                    "slope1_increment_outside": ds[out].sum(),
                    "slope1_increment_inside": ds[inside].sum()}
            for key, val in mine.items():
                assert m[key] == pytest.approx(val, rel=1e-12, abs=1e-12), key
            assert (m["samples_outside"], m["samples_inside"]) == (out.sum(), inside.sum())
            assert c["holds"] is bool(mine["K11_increment_outside"] > 0
                                      and mine["K11_increment_inside"] < 0
                                      and mine["slope1_increment_outside"] < 0
                                      and mine["slope1_increment_inside"] > 0), c
        elif cid == "C6":  # payload: after/nominal <= 2 and below the model-free SMC's
            ratio = _rms_e(runs[f"{v}_payload"], after) / _rms_e(r, after)
            tw = TWINS[v]
            ratio_mf = (_rms_e(runs[f"{tw}_payload"], after) / _rms_e(runs[tw], after))
            same(m["rms_error_after"], mt.rms_error(runs[f"{v}_payload"], after))
            same(m["rms_error_nominal"], mt.rms_error(r, after))
            same(m["twin_rms_error_after"], mt.rms_error(runs[f"{tw}_payload"], after))
            same(m["twin_rms_error_nominal"], mt.rms_error(runs[tw], after))
            np.testing.assert_allclose(m["ratio"], ratio, rtol=1e-13)
            np.testing.assert_allclose(m["twin_ratio"], ratio_mf, rtol=1e-13)
            assert m["window_after"] == list(after)
            assert c["holds"] is bool(np.all(ratio <= 2.0) and np.all(ratio < ratio_mf)), c
        checked.add((cid, v))
    assert checked == {(cid, v) for cid in ("C1", "C2", "C3", "C4", "C5", "C6")
                       for v in paper.NSMC_VARIANTS}


def _with_error_scaled(r, factor):
    """The run with its position error q_d - q multiplied by ``factor`` at every sample."""
    return replace(r, q=r.q_d - factor * (r.q_d - r.q))


def _claim_of(cid, results, payload, per, v="nsmc"):
    return next(c for c in evaluate_claims(QUICK, results, payload, per)
                if c["id"] == cid and c["controller"] == v)


@pytest.mark.parametrize("scale, holds, meets", [
    (0.19, True, True), (0.2, True, True), (0.21, True, False), (0.99, True, False),
    (1.0, False, False), (1.01, False, False)])
def test_c2_thresholds_on_synthetic_metrics(runs, scale, holds, meets):
    """C2 holds for ratios strictly below 1 and meets its target at ratio <= 0.2, on both
    joints. The reference errors are powers of two, so (scale ref) / ref == scale exactly
    and the bounds themselves are tested."""
    nominal, _ = runs
    per = {n: paper.controller_metrics(nominal[n], QUICK, n) for n in ("nsmc",
                                                                       "smc_model_free")}
    ref = np.array([2.0**-6, 2.0**-9])  # rad
    per["smc_model_free"]["rms_error"] = list(ref)
    per["nsmc"]["rms_error"] = list(scale * ref)
    c2 = _claim_of("C2", {"nsmc": nominal["nsmc"]}, {}, per)
    assert (c2["holds"], c2["meets_target"]) == (holds, meets)
    # one joint on the wrong side is enough to fail
    per["nsmc"]["rms_error"] = [scale * ref[0], 1.01 * ref[1]]
    assert _claim_of("C2", {"nsmc": nominal["nsmc"]}, {}, per)["holds"] is False


@pytest.mark.parametrize("corr, rel, holds, meets", [
    (0.901, 0.299, True, False), (0.899, 0.299, False, False), (0.901, 0.301, False, False),
    (0.9, 0.3, True, False), (0.991, 0.099, True, True), (0.989, 0.099, True, False),
    (0.991, 0.101, True, False), (0.99, 0.1, True, True)])
def test_c4_thresholds_on_synthetic_metrics(runs, corr, rel, holds, meets):
    """C4: correlation >= 0.9 and relative error <= 0.3 (targets 0.99 and 0.1)."""
    nominal, _ = runs
    per = {"nsmc": paper.controller_metrics(nominal["nsmc"], QUICK, "nsmc")}
    per["nsmc"]["ueq_correlation"] = [corr, 0.999]
    per["nsmc"]["ueq_relative_error"] = [0.01, rel]
    c4 = _claim_of("C4", {"nsmc": nominal["nsmc"]}, {}, per)
    assert (c4["holds"], c4["meets_target"]) == (holds, meets)


@pytest.mark.parametrize("alpha, beta, holds", [(1.99, 3.0, True), (2.01, 3.0, False),
                                                (1.5, 1.51, True), (1.5, 1.49, False)])
def test_c6_thresholds_on_scaled_runs(runs, alpha, beta, holds):
    """C6 from payload runs whose error is the nominal run's times alpha (the NSMC) and
    beta (model-free SMC): holds iff alpha <= 2 and alpha < beta."""
    nominal, _ = runs
    results = {n: nominal[n] for n in ("nsmc", "smc_model_free")}
    payload = {"nsmc": _with_error_scaled(nominal["nsmc"], alpha),
               "smc_model_free": _with_error_scaled(nominal["smc_model_free"], beta)}
    per = {"nsmc": paper.controller_metrics(nominal["nsmc"], QUICK, "nsmc")}
    c6 = _claim_of("C6", results, payload, per)
    np.testing.assert_allclose(c6["measured"]["ratio"], [alpha, alpha], rtol=1e-12)
    np.testing.assert_allclose(c6["measured"]["twin_ratio"], [beta, beta],
                               rtol=1e-12)
    assert c6["holds"] is holds


def test_c6_uses_the_runs(runs, doc):
    nominal, payload = runs
    w = QUICK.final_window()
    assert QUICK.payload_window() == w  # 8 s: the final cycle lies after the change
    for c in _claims(doc, "C6"):
        v = c["controller"]
        np.testing.assert_allclose(c["measured"]["rms_error_after"],
                                   mt.rms_error(payload[v], w), rtol=1e-12)
        np.testing.assert_allclose(c["measured"]["rms_error_nominal"],
                                   doc["controllers"][v]["rms_error"], rtol=1e-12)
        assert c["measured"]["change_time"] == QUICK.duration / 2


@pytest.mark.parametrize("duration, window", [(8.0, (4.0, 8.0)), (10.0, (5.0, 8.0)),
                                              (16.0, (12.0, 16.0)), (200.0, (196.0, 200.0))])
def test_payload_window_lies_after_the_change(duration, window):
    sc = PaperScenario(duration=duration)
    w = sc.payload_window()
    assert w == pytest.approx(window)
    assert w[0] >= sc.change_time and w[1] == sc.final_window()[1]


def test_claims_missing_runs_are_not_evaluated(runs):
    nominal, _ = runs
    only = {"nsmc": nominal["nsmc"]}
    per = {"nsmc": paper.controller_metrics(only["nsmc"], QUICK, "nsmc")}
    claims = {c["id"]: c for c in evaluate_claims(QUICK, only, {}, per)}
    for cid in ("C1", "C2", "C6"):
        assert claims[cid]["holds"] is None and "not_evaluated" in claims[cid]["measured"]
    for cid in ("C3", "C4", "C5"):
        assert isinstance(claims[cid]["holds"], bool)


def test_c1_threshold_on_synthetic_metrics(runs):
    """The 1% threshold of C1, with chattering numbers on either side of it."""
    nominal, _ = runs
    base = {n: paper.controller_metrics(nominal[n], QUICK, n) for n in ("nsmc", "smc_sign")}
    for scale, expect in ((0.009, True), (0.011, False)):
        per = {k: dict(v) for k, v in base.items()}
        per["nsmc"]["chattering_index"] = list(
            scale * np.array(per["smc_sign"]["chattering_index"]))
        c1 = [c for c in evaluate_claims(QUICK, {"nsmc": nominal["nsmc"]}, {}, per)
              if c["id"] == "C1"][0]
        assert c1["holds"] is expect


# --- the metrics document and files ----------------------------------------------------------
def test_metrics_document_shape(doc):
    assert set(doc) == {"nsmc_version", "scenario", "window", "controllers", "claims"}
    assert doc["window"] == {"final": list(QUICK.final_window())}
    keys = {"success", "message", "rms_error", "max_abs_error", "chattering_index",
            "hf_power_ratio", "control_rms", "saturation_fraction", "reaching_time",
            "ueq_relative_error", "ueq_correlation"}
    for name, c in doc["controllers"].items():
        assert keys <= set(c), name
        for k in keys - {"success", "message"}:
            assert len(c[k]) == 2, (name, k)
    assert doc["controllers"]["pd_bandwidth"]["ueq_correlation"] == [None, None]
    assert doc["controllers"]["pd_bandwidth"]["reaching_time"] == [None, None]
    assert all(x is not None for x in doc["controllers"]["nsmc"]["ueq_correlation"])
    assert set(doc["controllers"]["nsmc"]["payload"]) >= {"rms_error", "success"}


def test_metrics_match_the_metric_functions(runs, doc):
    nominal, _ = runs
    w = QUICK.final_window()
    for name, r in nominal.items():
        c = doc["controllers"][name]
        np.testing.assert_allclose(c["rms_error"], mt.rms_error(r, w), rtol=1e-12)
        np.testing.assert_allclose(c["chattering_index"], mt.chattering_index(r, w),
                                   rtol=1e-12)
        np.testing.assert_allclose(c["saturation_fraction"],
                                   mt.saturation_fraction(r, QUICK.plant().tau_max, w))


def test_json_is_strict_and_nan_free(doc):
    text = metrics_json(doc)
    back = json.loads(text, parse_constant=lambda s: pytest.fail(f"non-JSON constant {s}"))
    assert back["controllers"].keys() == doc["controllers"].keys()
    assert to_jsonable({"a": [1.0, float("nan"), float("inf")], "b": np.float64(2.0),
                      "c": np.array([np.nan, 1.0])}) == {"a": [1.0, None, None], "b": 2.0,
                                                          "c": [None, 1.0]}


def test_csv_round_trips_the_document(doc):
    rows = list(csv.DictReader(io.StringIO(metrics_csv(doc))))
    assert len(rows) == len(doc["controllers"]) * 2
    for row in rows:
        c = doc["controllers"][row["controller"]]
        j = ("base", "elbow").index(row["joint"])
        for k in metric_names():
            v = c[k][j]
            assert (row[k] == "") == (v is None), (row["controller"], k)
            if v is not None:
                assert float(row[k]) == v


def test_report_lists_every_claim_and_figure(doc):
    figs = ["fig07_reference.png", "compare_errors.png"]
    experiment = QUICK.experiment(list(doc["controllers"]))
    md = report_markdown(doc | {"wall_time_s": 12.3}, title=experiment.title,
                         intro=experiment.intro({**doc, "wall_time_s": 12.3}),
                         figures=[(f, f"caption of {f}") for f in figs],
                         claims=experiment.claims.markdown(doc),
                         figure_note=experiment.figure_note)
    for c in doc["claims"]:
        verdict = "PASS" if c["holds"] else "FAIL"
        assert f"**{c['id']} (`{c['controller']}`): {verdict}.**" in md
    for f in figs:
        assert f"]({f})" in md
    for name in doc["controllers"]:
        assert f"| `{name}` |" in md
    assert "12.3 s" in md and "nsmc_recommended" in md
    assert "chosen to let NN1 converge" in md
    n_fail = sum(c["holds"] is False for c in doc["claims"])
    assert ("### Where the claims fail" in md) == (n_fail > 0)


def test_atomic_write_text(tmp_path):
    p = atomic_write_text(tmp_path / "sub" / "a.txt", "one\n")
    atomic_write_text(p, "two\n")
    assert p.read_text() == "two\n"
    assert sorted(os.listdir(p.parent)) == ["a.txt"]  # no temp file left behind
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask


# --- plotting helpers ------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(n=st.integers(2, 5000), max_points=st.integers(2, 400), seed=st.integers(0, 2**16))
def test_envelope_keeps_extremes(n, max_points, seed):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.1, 1.0, n))
    y = rng.standard_normal(n)
    tt, yy = envelope(t, y, max_points)
    assert tt.size == yy.size
    assert tt.size == n if n <= max_points else tt.size <= max_points
    assert yy.max() == y.max() and yy.min() == y.min()
    assert np.all(np.diff(tt) >= 0)
    assert tt[0] == t[0] and tt[-1] == t[-1]
    assert set(yy.tolist()) <= set(y.tolist())


def test_chattering_controllers_are_banded(runs):
    nominal, _ = runs
    names = chattering_names(nominal, QUICK.final_window(), 0)
    assert "smc_sign" in names
    for smooth in ("smc_sigmoid", "computed_torque", "nsmc_recommended"):
        assert smooth not in names
