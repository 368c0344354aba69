"""Property-based fuzzing of every option, generated from the option tables
(tests/fuzz_options.py): a valid input is accepted and runs; an invalid one is refused
by a ConfigError that names the field, the value and what is allowed; never an
exception of another type, never an invalid value accepted.

Through the library (the controllers' constructors and ``reset``, ``build_controller``
for every preset, ``SimOptions``, ``simulate``), through TOML configs as ``nsmc run``
reads them (``load_config``: the [controller], [sim] and [plant] sections) and, for a
small sample, through ``nsmc run`` itself (exit 2, one line, no traceback).

The default suite runs a small derandomized sample; ``make fuzz`` (NSMC_FUZZ_EXAMPLES)
runs thousands of examples per property and writes the tally (inputs, refusals,
tracebacks, invalid values accepted) to NSMC_FUZZ_REPORT.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import fields
from pathlib import Path
from typing import Any

import fuzz_options as fz
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nsmc.cli import main
from nsmc.controllers import NSMC, presets
from nsmc.controllers.hyperparameters import Matrix, NominalModel, Real
from nsmc.controllers.registry import build_controller, controller_specs
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm, TwoLinkArmParams
from nsmc.scenario.config import load_config
from nsmc.sim import SimOptions, simulate
from nsmc.trajectories import paper_reference

ARM = TwoLinkArm.paper()
REF = paper_reference()
TS = 0.002
FOLDER = Path(tempfile.mkdtemp(prefix="nsmc-fuzz-"))


def fuzz(default: int):
    """Hypothesis settings: ``default`` examples derandomized (the default suite), or
    NSMC_FUZZ_EXAMPLES examples from a random seed (the long run)."""
    return settings(max_examples=fz.examples(default), derandomize=not fz.LONG, deadline=None,
                    database=None, suppress_health_check=list(HealthCheck))


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    path = os.environ.get("NSMC_FUZZ_REPORT")
    if path:
        fz.TALLY.write(path)


# --------------------------------------------------------------------------------------
# the tables
# --------------------------------------------------------------------------------------
def tables() -> dict[str, tuple[type, Any]]:
    """Every registered controller class with a hyperparameter table, by kind."""
    return {k: (s.cls, s.cls.hyperparameters) for k, s in controller_specs().items()
            if getattr(s.cls, "hyperparameters", None) is not None}


TABLES = tables()
TABLE_PRESETS = [n for n, p in presets().items() if p.cls in {c for c, _ in TABLES.values()}]
OTHER_PRESETS = [n for n in presets() if n not in TABLE_PRESETS]
MATRIX_LIKE = (Matrix,)


def _is_matrix(row) -> bool:
    return isinstance(row.constraint, MATRIX_LIKE) or type(row.constraint).__name__ == \
        "InputMaxima"


def base_config(kind: str, m: int) -> dict[str, Any]:
    """A valid configuration of controller class ``kind`` for m joints: its defaults (the
    paper arm's for two joints; the paper's rule for m joints: NSMC.for_joints)."""
    cls, table = TABLES[kind]
    if cls is NSMC and m != 2:
        return NSMC.for_joints(m, U_max=[100.0] * m).get_params()
    kw = table.defaults()
    if "nominal" in table.names:
        kw["nominal"] = ARM
    return kw


def joint_counts(kind: str) -> list[int]:
    """m the class can be built for here (a model-based one: the arm's)."""
    _, table = TABLES[kind]
    return [2] if "nominal" in table.names else [1, 2, 3]


def test_every_constraint_has_a_strategy():
    """A new kind of constraint needs a strategy in tests/fuzz_options.py (a new row of
    a known kind needs nothing)."""
    assert {"nsmc", "smc"} <= set(TABLES)
    for _, (_, table) in TABLES.items():
        for row in table:
            fz.invalid(row, 2)
            if not isinstance(row.constraint, NominalModel):
                fz.valid(row, 2)
    for row in fz.SIM_TABLE:
        fz.invalid(row, 2)


def test_every_simoptions_field_has_a_row():
    assert [r.name for r in fz.SIM_TABLE] == [f.name for f in fields(SimOptions)]
    assert SimOptions(**{r.name: r.default for r in fz.SIM_TABLE}) == SimOptions()


def test_real_edges_are_exact_and_stated_in_the_allowed_text():
    """The bisected edges of every Real row: adjacent floats on either side, and each
    finite bound is written in what the error says is allowed."""
    rows = [r for _, t in TABLES.values() for r in t if isinstance(r.constraint, Real)]
    rows += [r for r in fz.SIM_TABLE if isinstance(r.constraint, Real)]
    assert len(rows) >= 15
    for row in rows:
        c = row.constraint
        inside, outside = fz.real_edges(c)
        assert inside and outside, row.name
        for b in fz.real_bounds(c):
            if math.isfinite(b):
                assert f"{b:g}" in c.allowed(2), (row.name, b, c.allowed(2))
    nsmc = TABLES["nsmc"][1]
    assert fz.real_bounds(nsmc["nn1_rate_cap"].constraint) == [0.0, 1.0]
    inside, outside = fz.real_edges(nsmc["nn1_rate_cap"].constraint)
    assert 5e-324 in inside and 1.0 in inside and 0.0 in outside
    assert math.nextafter(1.0, 2.0) in outside


# --------------------------------------------------------------------------------------
# the library: constructors and reset
# --------------------------------------------------------------------------------------
@st.composite
def table_case(draw, *, kinds=None, m=None, bad: bool, matrices: bool = True,
               min_size: int = 0):
    """(kind, m, keywords, row name or None, value): a valid configuration of a table's
    class with some rows drawn inside their constraints, and with ``bad`` one row drawn
    outside its constraint."""
    kind = draw(st.sampled_from(sorted(kinds or TABLES)))
    _, table = TABLES[kind]
    m = m or draw(st.sampled_from(joint_counts(kind)))
    kw = base_config(kind, m)
    names = [r.name for r in table if r.name != table.joints and
             not isinstance(r.constraint, NominalModel) and (matrices or not _is_matrix(r))]
    for name in draw(st.lists(st.sampled_from(names), min_size=min_size, unique=True,
                              max_size=len(names))):
        kw[name] = draw(fz.valid(table[name], m, default=kw[name]))
    if not bad:
        return kind, m, kw, None, None
    row = draw(st.sampled_from(table.rows))
    value = draw(fz.invalid(row, m, default=kw.get(row.name)))
    kw[row.name] = value
    return kind, m, kw, row.name, value


def _matrix_changed(kind: str, kw: dict[str, Any]) -> bool:
    _, table = TABLES[kind]
    base = base_config(kind, int(kw[table.joints]))
    return any(_is_matrix(table[k]) and not fz.same_value(base[k], v) for k, v in kw.items()
               if k in table.names)


def _relation(kind: str, kw: dict[str, Any]):
    """A refusal allowed for a valid input: a relation between matrix rows (limits
    ordered, initial values within them), only when a matrix was drawn."""
    _, table = TABLES[kind]
    return lambda e: _matrix_changed(kind, kw) and e.field.split(".", 1)[-1] in table.names \
        and _is_matrix(table[e.field.split(".", 1)[-1]])


@fuzz(60)
@given(table_case(bad=False))
def test_a_valid_configuration_is_accepted(case):
    kind, m, kw, _, _ = case
    cls, _ = TABLES[kind]
    c = fz.outcome(lambda: cls(**kw).reset(0), valid_input=True, field=None, value=None,
                   where=f"{kind}(...).reset", allow=_relation(kind, kw))
    if c is not None:
        assert np.all(np.isfinite(c.params_)) or kind == "nsmc", c.params_
        assert int(c.n_joints) == m


@fuzz(80)
@given(table_case(bad=True))
def test_an_invalid_value_is_refused_naming_it(case):
    kind, _, kw, name, value = case
    cls, table = TABLES[kind]
    fz.outcome(lambda: cls(**kw).reset(0), valid_input=False,
               field=f"{table.controller}.{name}", value=value, where=f"{kind}(...).reset")


@fuzz(20)
@given(kind=st.sampled_from(sorted(TABLES)), key=fz.unknown_keys(["n_joints"]),
       value=st.floats() | st.text(max_size=3))
def test_an_unknown_keyword_is_refused_naming_it(kind, key, value):
    """The constructor as any Python function (TypeError naming the keyword), set_params
    and build_controller as a config key (ConfigError)."""
    cls, table = TABLES[kind]
    if key in table.names:
        return
    with pytest.raises(TypeError, match=f"'{key}'"):
        cls(**{**base_config(kind, 2), key: value})
    fz.outcome(lambda: cls(**base_config(kind, 2)).set_params(**{key: value}),
               valid_input=False, field=f"{table.controller}.{key}", value=value,
               where="set_params")
    for preset in TABLE_PRESETS:
        if presets()[preset].cls is cls:
            fz.outcome(lambda p=preset: build_controller(p, ARM, TS, **{key: value}),
                       valid_input=False, field=f"controller.{key}", value=value,
                       where=f"build_controller({preset})")


# --- build_controller: every preset of a table's class ----------------------------------
@st.composite
def preset_case(draw, *, bad: bool):
    preset = draw(st.sampled_from(TABLE_PRESETS))
    cls = presets()[preset].cls
    kind = cls.kind
    _, table = TABLES[kind]
    rows = [r for r in table if r.name not in ("nominal", table.joints, "Ts")]
    kw = {}
    for row in draw(st.lists(st.sampled_from(rows), unique_by=lambda r: r.name, max_size=4)):
        if not _is_matrix(row):
            kw[row.name] = draw(fz.valid(row, 2))
    if not bad:
        return preset, kw, None, None
    row = draw(st.sampled_from(rows))
    kw = {k: v for k, v in kw.items() if not _fixed_by(preset, k, v)}  # one fault per input
    kw[row.name] = value = draw(fz.invalid(row, 2, default=table.defaults().get(row.name)))
    return preset, kw, row.name, value


def _fixed_by(preset: str, key: str, value: Any) -> bool:
    """The preset sets ``key`` to another value (refused as given: a fault of its own)."""
    try:
        build_controller(preset, ARM, TS, **{key: value})
    except ConfigError as exc:
        return "sets it" in exc.allowed
    return False


@fuzz(40)
@given(preset_case(bad=False))
def test_a_preset_with_valid_overrides_is_built(case):
    """... or refused naming the key when the preset fixes it (the model-free twins fix
    their networks off): never built with another value than the one given."""
    preset, kw, _, _ = case
    c = fz.outcome(lambda: build_controller(preset, ARM, TS, reference=REF, **kw).reset(0),
                   valid_input=True, field=None, value=None, where=f"build_controller({preset})",
                   allow=lambda e: "sets it" in e.allowed)
    if c is None:
        return
    params = c.get_params()
    for k, v in kw.items():  # what the caller gave is what runs
        assert fz.same_value(v, params[k]), (preset, k, v, params[k])


@fuzz(60)
@given(preset_case(bad=True))
def test_a_preset_with_an_invalid_override_is_refused_naming_it(case):
    preset, kw, name, value = case
    kind = presets()[preset].cls.kind
    # the class's check names it "<controller>.<name>"; a preset that fixes the key
    # (the model-free twins: their networks off) refuses any other value as a config
    # key, "controller.<name>"
    field = (f"{TABLES[kind][1].controller}.{name}", f"controller.{name}")
    fz.outcome(lambda: build_controller(preset, ARM, TS, reference=REF, **kw).reset(0),
               valid_input=False, field=field, value=value,
               where=f"build_controller({preset})")


# --- the controllers without a table: wrong types and shapes from their defaults ---------
def _typed_invalid(default: Any, m: int = 2) -> list[Any]:
    """Values no option of that default's type admits: text for a number or array, NaN,
    a ragged or a too long array, a list or a number for a string option."""
    if isinstance(default, bool | np.bool_):
        return ["yes", 1.5, [True]]
    if isinstance(default, str):  # (a number may be an array's every entry: theta_init)
        return ["no such option", [default], None]
    if isinstance(default, int | float | np.integer | np.floating):
        return ["x", math.nan, True, [[1.0], [1.0, 2.0]]]
    if isinstance(default, np.ndarray | tuple | list):
        a = np.asarray(default, dtype=float)
        out: list[Any] = ["x", True, np.full(a.shape, math.nan).tolist(),
                          np.ones((a.shape[0] + 1,) + a.shape[1:]).tolist()]
        if a.ndim == 2:
            out.append([a[0].tolist(), a[0, :-1].tolist()])
        return out
    return []


def _other_cases() -> list[tuple[str, str, Any]]:
    out = []
    for preset in OTHER_PRESETS:
        params = build_controller(preset, ARM, TS).get_params()
        for k, v in params.items():
            if k in ("n_joints", "nominal", "Ts") or v is None:
                continue
            out += [(preset, k, bad) for bad in _typed_invalid(v)]
    return out


OTHER_CASES = _other_cases()


@fuzz(40)
@given(st.sampled_from(OTHER_CASES))
def test_a_controller_without_a_table_refuses_a_wrong_type_naming_it(case):
    preset, key, value = case
    c = build_controller(preset, ARM, TS)
    name = c.name

    def call():
        c.set_params(**{key: value})
        return c.reset(0)

    fz.outcome(call, valid_input=False, field=f"{name}.{key}", value=value,
               where=f"{type(c).__name__}.reset")


# --------------------------------------------------------------------------------------
# SimOptions and simulate
# --------------------------------------------------------------------------------------
SIM_ROWS = {r.name: r for r in fz.SIM_TABLE}
SIM_FUZZED = [r for r in fz.SIM_TABLE if not isinstance(r.constraint, fz.Callback)]


@st.composite
def sim_case(draw, *, bad: bool, toml: bool = False, m: int = 2):
    kw: dict[str, Any] = {}
    for row in draw(st.lists(st.sampled_from(SIM_FUZZED), unique_by=lambda r: r.name,
                             max_size=5)):
        v = draw(fz.valid(row, m))
        if row.name == "levant_lipschitz" and isinstance(v, list):
            v = (v * m)[:m]  # one per joint of the plant
        if toml and (v is None or row.name in fz.SIM_NOT_IN_TOML):
            continue
        kw[row.name] = v
    if kw.get("change_time") is not None:
        kw["change_plant"] = ARM
    if not bad:
        return kw, None, None
    rows = [r for r in fz.SIM_TABLE if not (toml and r.name in fz.SIM_NOT_IN_TOML)
            and r.name != "change_plant"]  # (any object may be a plant)
    row = draw(st.sampled_from(rows))
    value = draw(fz.invalid(row, m))
    if kw.get("velocity_from_position") and kw.get("velocity_estimator") == "sensed":
        del kw["velocity_estimator"]  # (refused together: one fault per input)
    kw[row.name] = value
    if row.name == "change_time":
        kw["change_plant"] = ARM
    return kw, f"sim.{row.name}", value


def _sim_relation(kw: dict[str, Any]):
    """Valid values that are refused together: the sensed velocity with
    velocity_from_position."""
    return lambda e: (e.field == "sim.velocity_estimator" and kw.get("velocity_from_position")
                      and kw.get("velocity_estimator") == "sensed")


@fuzz(60)
@given(sim_case(bad=False))
def test_valid_sim_options_are_accepted(case):
    kw, _, _ = case
    fz.outcome(lambda: SimOptions(**kw), valid_input=True, field=None, value=None,
               where="SimOptions", allow=_sim_relation(kw))


@fuzz(60)
@given(sim_case(bad=True))
def test_an_invalid_sim_option_is_refused_naming_it(case):
    kw, field, value = case
    fz.outcome(lambda: SimOptions(**kw), valid_input=False, field=field, value=value,
               where="SimOptions")


def _finite_run(r) -> None:
    """A run's samples are finite; one that stopped says why and keeps the samples up to
    the stop (its last torque may be the non-finite one that stopped it)."""
    n = r.t.size
    assert n >= 1 and np.all(np.isfinite(r.t)) and np.all(np.isfinite(r.q))
    assert np.all(np.isfinite(r.dq))
    if r.success:
        assert np.all(np.isfinite(r.u)), "a successful run with a non-finite torque"
    else:
        fz.TALLY.add("runs stopped (non-finite or diverged)", r.message)
        assert r.message, "a run that stopped without saying why"
        assert np.all(np.isfinite(r.u[:-1]))


@fuzz(15)
@given(sim_case(bad=False))
def test_valid_sim_options_run(case):
    kw, _, _ = case
    kw = {k: v for k, v in kw.items() if k != "Ts"}  # the controller's sample time
    kw["substeps"] = min(int(kw.get("substeps", 4)), 8)  # a short run
    from nsmc.controllers import PD

    def run():
        return simulate(ARM, PD(), REF, 0.02, options=SimOptions(**kw),
                        initial_error=[0.05, -0.05])

    r = fz.outcome(run, valid_input=True, field=None, value=None, where="simulate(PD)",
                   allow=_sim_relation(kw))
    if r is not None:
        _finite_run(r)


@fuzz(25)
@given(table_case(kinds=["nsmc", "smc"], m=2, bad=False, matrices=False, min_size=1))
def test_a_valid_configuration_runs(case):
    """A short compiled run of the valid configuration on the paper arm."""
    kind, _, kw, _, _ = case
    cls, _ = TABLES[kind]
    if "Ts" in kw:
        kw["Ts"] = TS
    r = fz.outcome(lambda: simulate(ARM, cls(**kw), REF, 0.02, initial_error=[0.05, -0.05]),
                   valid_input=True, field=None, value=None, where=f"simulate({kind})")
    _finite_run(r)


# --------------------------------------------------------------------------------------
# TOML configs as nsmc run reads them
# --------------------------------------------------------------------------------------
RUN = {"duration": 0.2}


def _write(sections: dict[str, dict[str, Any]]) -> Path | None:
    try:
        text = fz.toml_text(sections)
    except fz.NotToml:
        return None
    path = FOLDER / f"c{os.getpid()}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _load(path: Path):
    return load_config(path)


@st.composite
def config_case(draw, *, bad: bool):
    """[controller] of any table preset with rows drawn inside their constraints (and,
    with ``bad``, one outside), [sim] likewise, and [run]."""
    preset = draw(st.sampled_from(TABLE_PRESETS))
    cls = presets()[preset].cls
    _, table = TABLES[cls.kind]
    rows = [r for r in table if r.name not in ("nominal", table.joints, "Ts")
            and not _is_matrix(r)]
    ctl: dict[str, Any] = {"kind": preset}
    for row in draw(st.lists(st.sampled_from(rows), unique_by=lambda r: r.name, max_size=4)):
        ctl[row.name] = draw(fz.valid(row, 2))
    sim, _, _ = draw(sim_case(bad=False, toml=True))
    sections = {"controller": ctl, "sim": sim}
    if not bad:
        return sections, None, None
    for k in [k for k in ctl if k != "kind" and _fixed_by(preset, k, ctl[k])]:
        del ctl[k]  # one fault per input
    if sim.get("velocity_from_position") and sim.get("velocity_estimator") == "sensed":
        del sim["velocity_estimator"]
    where = draw(st.sampled_from(["controller", "sim", "plant", "unknown"]))
    if where == "controller":
        row = draw(st.sampled_from([r for r in table if r.name != "nominal"]))
        value = draw(fz.invalid(row, 2, default=table.defaults().get(row.name)))
        if row.name == table.joints and value == 2 and not isinstance(value, bool):
            value = 3
        ctl[row.name] = value
        return sections, f"controller.{row.name}", value
    if where == "sim":
        sim, field, value = draw(sim_case(bad=True, toml=True))
        sections["sim"] = sim
        return sections, field, value
    if where == "plant":
        f = draw(st.sampled_from(fields(TwoLinkArmParams)))
        value = draw(st.sampled_from(_plant_invalid(f.default)))
        sections["plant"] = {f.name: value}
        return sections, f"plant.{f.name}", value
    section = draw(st.sampled_from(["controller", "sim", "plant", "run"]))
    known = {"controller": table.names, "sim": list(SIM_ROWS), "plant":
             [f.name for f in fields(TwoLinkArmParams)], "run": ["duration", "seed",
                                                                 "initial_error"]}[section]
    key = draw(fz.unknown_keys(known))
    sections.setdefault(section, {})[key] = 1.0
    return sections, f"{section}.{key}", 1.0


def _plant_invalid(default: Any) -> list[Any]:
    if isinstance(default, str):
        return ["no such model", 1.0, [default]]
    if isinstance(default, tuple):
        return ["x", [1.0], [1.0, 2.0, 3.0], ["a", "b"], [math.nan, 1.0], [math.inf, 1.0],
                [True, False], 1.0]
    return ["x", math.nan, math.inf, -math.inf, True, [1.0, 2.0]]


def _config_relation(sections):
    sim = sections.get("sim", {})
    return lambda e: (_sim_relation(sim)(e)
                      or ("sets it" in e.allowed and e.field.startswith("controller.")))


@fuzz(40)
@given(config_case(bad=False))
def test_a_valid_config_is_read(case):
    sections, _, _ = case
    sections["run"] = RUN
    path = _write(sections)
    if path is None:
        return
    sc = fz.outcome(lambda: _load(path), valid_input=True, field=None, value=None,
                    where="load_config", allow=_config_relation(sections))
    if sc is not None:
        params = sc.controller.get_params()
        for k, v in sections["controller"].items():
            if k != "kind":
                assert fz.same_value(v, params[k]), (k, v, params[k])


@fuzz(100)
@given(config_case(bad=True))
def test_an_invalid_config_value_is_refused_naming_it(case):
    sections, field, value = case
    sections.setdefault("run", RUN)
    path = _write(sections)
    if path is None:  # (None, an object: no TOML form)
        return
    fz.outcome(lambda: _load(path), valid_input=False, field=field, value=value,
               where="load_config")


# --- nsmc run itself, a small sample ----------------------------------------------------
@fuzz(8)
@given(config_case(bad=True))
def test_nsmc_run_refuses_an_invalid_config_in_one_line(case):
    sections, field, value = case
    sections.setdefault("run", RUN)
    path = _write(sections)
    if path is None:
        return
    out = FOLDER / "out-never"
    import contextlib
    import io

    err, std = io.StringIO(), io.StringIO()

    def run():
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
            code = main(["run", str(path), "--out", str(out), "--no-progress"])
        if code == 2:
            lines = err.getvalue().strip().splitlines()
            exc = ConfigError(field, value, "x")
            if not (len(lines) == 1 and lines[0].startswith(f"nsmc: error: {field} = ")):
                raise fz.Violation(f"nsmc run: {lines!r} for {field} = {value!r}")
            assert "Traceback" not in err.getvalue() + std.getvalue()
            raise exc  # the refusal, as the library gave it (checked above)
        return code

    fz.TALLY.add("command lines")
    fz.outcome(run, valid_input=False, field=field, value=value, where="nsmc run")
    assert not out.exists()


# --- found by the fuzzing ---------------------------------------------------------------
@pytest.mark.parametrize("value", [True, "x", 0])
def test_build_controller_refuses_a_value_its_preset_overrides(value):
    """The model-free twins fix use_nn1 = False: build_controller used to drop the given
    value (valid or not) silently and build another controller than asked; it is now
    refused naming the key, as a config's reading always did."""
    with pytest.raises(ConfigError) as exc:
        build_controller("smc_model_free", ARM, TS, use_nn1=value)
    assert exc.value.field == "controller.use_nn1" and exc.value.value is value
    assert "left out: kind 'smc_model_free' sets it (use_nn1 = False)" in str(exc.value)
    c = build_controller("smc_model_free", ARM, TS, use_nn1=False)  # the value it sets
    assert c.use_nn1 is False


@pytest.mark.parametrize(("kind", "key", "value"), [
    ("smc", "K", [[True, 0.0], [0.0, 135.0]]),
    ("smc", "G", [[20.0, 0.0, 1.0, 0.0], [0.0, 20.0, 0.0, False]]),
    ("nsmc", "U_max", [500.0, True]),
])
def test_a_boolean_among_numbers_is_refused(kind, key, value):
    """numpy reads [True, 0.0] as [1.0, 0.0]: such an array was taken as gains."""
    cls, table = TABLES[kind]
    with pytest.raises(ConfigError) as exc:
        cls(**{**base_config(kind, 2), key: value}).reset(0)
    assert exc.value.field == f"{table.controller}.{key}" and exc.value.value == value


def test_a_boolean_among_numbers_in_a_config_is_refused(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('[controller]\nkind = "smc"\nK = [[true, 0.0], [0.0, 135.0]]\n')
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    assert exc.value.field == "controller.K"


@pytest.mark.parametrize("value", ["x", math.nan, -1.0])
def test_slotine_li_checks_adaptation_time_with_a_given_gamma(value):
    """The preset sizes Gamma, after which adaptation_time was never read nor checked."""
    c = build_controller("slotine_li", ARM, TS).set_params(adaptation_time=value)
    with pytest.raises(ConfigError) as exc:
        c.reset(0)
    assert exc.value.field == "slotine_li.adaptation_time"


def test_a_huge_weight_init_is_refused_not_an_overflow():
    """numpy's uniform(-w, w) raised OverflowError for w beyond ~9e307."""
    with pytest.raises(ConfigError) as exc:
        NSMC.paper(weight_init=1e308).reset(0)
    assert exc.value.field == "nsmc.weight_init" and "1e+300" in exc.value.allowed
    NSMC.paper(weight_init=1e300).reset(0)
