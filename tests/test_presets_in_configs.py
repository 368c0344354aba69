"""Every registered controller preset runs from a config on the analytic arm and on UR5
or Panda (both with --runslow), and a bad hyperparameter of each is one line naming
``controller.<field>``.

Parametrised over the registry itself (``nsmc.controllers.presets()``): a controller
added later is covered without an edit here, and the bad-parameter table below must
name one for every preset (a test fails otherwise).
"""

from __future__ import annotations

import json

import pytest

from nsmc.cli import main
from nsmc.controllers import presets

QUINTIC = {
    "ur5": "[[0.0, -1.2, 1.5, -1.8, -1.57, 0.0], [0.1, -1.1, 1.4, -1.7, -1.47, 0.1]]",
    "panda": "[[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785], "
             "[0.1, -0.685, 0.1, -2.256, 0.1, 1.671, 0.885]]",
}
BUILT_IN = ("pd", "pd_bandwidth", "computed_torque", "smc", "smc_sign", "smc_sat",
            "smc_sigmoid", "nsmc",
            "nsmc_recommended", "smc_model_free", "nsmc_recommended_model_free",
            "super_twisting", "super_twisting_model", "adaptive_smc", "adaptive_smc_model",
            "terminal_smc", "slotine_li", "rbf_smc", "fel")
# one bad value per preset: (TOML line, the field the error must name)
BAD = {
    "pd": ('Kp = "stiff"', "Kp"),
    "pd_bandwidth": ("bandwidth = -20.0", "bandwidth"),
    "computed_torque": ("Kd = -1.0", "Kd"),
    "smc": ('switching = "tanh"', "switching"),
    "smc_sign": ('switching = "sat"', "switching"),  # the preset fixes it
    "smc_sat": ("phi = 0.0", "phi"),
    "smc_sigmoid": ('K = "big"', "K"),
    "nsmc": ("mu = -1.0", "mu"),
    "nsmc_recommended": ('nn1_bias = "yes"', "nn1_bias"),
    "smc_model_free": ("boundary_layer = 0.0", "boundary_layer"),
    "nsmc_recommended_model_free": ('nn1_step = "fast"', "nn1_step"),
    "super_twisting": ('k1 = "high"', "k1"),
    "super_twisting_model": ("k2 = -1.0", "k2"),
    "adaptive_smc": ("eps = 0.0", "eps"),
    "adaptive_smc_model": ('K_bar = "fast"', "K_bar"),
    "terminal_smc": ("boundary_layer = 0.0", "boundary_layer"),
    "slotine_li": ("K_D = -1.0", "K_D"),
    "rbf_smc": ("levels = 1", "levels"),
    "fel": ("hidden = 0", "hidden"),
}


def _config(plant: str, kind: str, extra: str = "") -> str:
    text = f'[plant]\nkind = "{plant}"\n[controller]\nkind = "{kind}"\n{extra}'
    if plant in QUINTIC:
        text += (f'[reference]\nkind = "quintic"\nwaypoints = {QUINTIC[plant]}\n'
                 "move_time = 0.3\ndwell = 0.1\n[sim]\nTs = 0.001\nsubsteps = 2\n")
    return text + "[run]\nduration = 0.8\ninitial_error = 0.02\n"


def _preset_arm_cases() -> list:
    """Every preset on the analytic arm and on one Pinocchio arm (UR5 and Panda in
    turn) by default; the other Pinocchio arm of each with --runslow (make test-all)."""
    cases = []
    for i, kind in enumerate(presets()):
        cases.append(pytest.param(kind, "two_link", id=f"{kind}-two_link"))
        for j, plant in enumerate(("ur5", "panda")):
            marks = () if (i + j) % 2 == 0 else (pytest.mark.slow,)
            cases.append(pytest.param(kind, plant, marks=marks, id=f"{kind}-{plant}"))
    return cases


@pytest.mark.parametrize(("kind", "plant"), _preset_arm_cases())
def test_every_preset_runs_from_a_config(tmp_path, kind, plant):
    cfg = tmp_path / "c.toml"
    cfg.write_text(_config(plant, kind))
    out = tmp_path / "out"
    assert main(["run", str(cfg), "--out", str(out), "--no-progress"]) == 0
    entry = json.loads((out / "metrics.json").read_text())["controllers"][kind]
    assert entry["success"]
    # it holds the arm (0.02 rad initial error; gravity arms pull model-free laws off by
    # up to 0.18 rad in this short run, measured: faithful NSMC and super-twisting)
    assert max(entry["max_abs_error"]) < 0.5


@pytest.mark.parametrize("kind", list(presets()))
def test_a_bad_parameter_of_every_preset_is_one_line_naming_it(tmp_path, capsys, kind):
    if kind not in BAD:
        assert kind not in BUILT_IN, f"add a bad parameter of {kind} to BAD"
        pytest.skip(f"{kind} is registered outside the package")
    line, field = BAD[kind]
    cfg = tmp_path / "bad.toml"
    cfg.write_text(_config("two_link", kind, line + "\n"))
    assert main(["run", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"nsmc: error: controller.{field} = "), err
    assert not (tmp_path / "o").exists()  # nothing written


def test_every_built_in_preset_is_registered():
    assert set(BUILT_IN) <= set(presets())
