"""A user's own plant and controller, in files outside the package, from every command.

The plant (``examples/own_plant/vertical_arm.py``) and the controller
(``examples/own_plant/soft_pd.py``) are copied into ``tmp_path`` and named by configs
there (``[plant] python = "vertical_arm.py:VerticalArm"``, ``[controller] python =
"soft_pd.py:SoftPD"``), then run through ``nsmc run``, ``nsmc any-arm --config``,
``nsmc suite --arms FILE.toml`` and ``nsmc export-c``; ``--plugin`` and the
``nsmc.plugins`` entry point group make a module's registrations known to a command;
bad specs give one line naming the field and exit 2; ``check_plant`` reports the
capabilities a plant lacks and ``plant_support`` the controllers that cannot use it.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from nsmc.cli import main
from nsmc.controllers.checks import plant_support
from nsmc.errors import ConfigError
from nsmc.plants import check_plant
from nsmc.plugins import ENV_VAR, load_entry_points, load_from_environment, load_object

EXAMPLES = Path(__file__).parent.parent / "examples" / "own_plant"

REFERENCE = ('[reference]\nkind = "sinusoid"\namplitude = [0.5, 0.4]\n'
             'frequency = [1.0, 1.0]\noffset = [0.3, 0.2]\n')


@pytest.fixture
def user_dir(tmp_path, registrations_restored):
    """A folder outside the package holding the user's two modules (what they register
    is undone after the test)."""
    for name in ("vertical_arm.py", "soft_pd.py"):
        shutil.copy(EXAMPLES / name, tmp_path / name)
    return tmp_path


def _config(folder: Path, name: str = "arm.toml", plant: str = "", controller: str = "",
            run: str = "duration = 2.0\n", reference: str = REFERENCE) -> Path:
    path = folder / name
    path.write_text('[plant]\npython = "vertical_arm.py:VerticalArm"\n' + plant
                    + "[controller]\n" + (controller or 'kind = "nsmc_recommended"\n')
                    + reference + "[run]\n" + run)
    return path


def test_nsmc_run_simulates_the_users_plant(user_dir, capsys):
    cfg = _config(user_dir, plant="m2 = 1.0\n")
    out = user_dir / "out"
    assert main(["run", str(cfg), "--out", str(out), "--no-progress"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    e = doc["controllers"]["nsmc_recommended"]
    assert e["success"]
    assert all(v < 0.05 for v in e["rms_error"]), e["rms_error"]
    assert "Plant `VerticalArm` (2 joints)" in (out / "report.md").read_text()
    r = np.load(out / "runs" / "arm.npz")
    assert r["q"].shape == (1000, 2)


def test_nsmc_run_with_the_users_controller(user_dir):
    cfg = _config(user_dir, controller='python = "soft_pd.py:SoftPD"\n')
    out = user_dir / "out"
    assert main(["run", str(cfg), "--out", str(out), "--no-progress"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert list(doc["controllers"]) == ["soft_pd"]
    r = np.load(out / "runs" / "arm.npz")
    # the tanh saturation of the user's kernel holds |u| below its tau_max = the plant's
    assert np.all(np.abs(r["u"]) < np.array([30.0, 12.0]))
    assert np.abs(r["u"]).max() > 1.0  # and it did act


def test_nsmc_any_arm_config_runs_the_users_plant(user_dir):
    cfg = _config(user_dir, reference=REFERENCE.replace("[1.0, 1.0]", "[2.0, 2.0]"))
    out = user_dir / "aa"
    assert main(["any-arm", "--config", str(cfg), "--cycles", "4", "--seeds", "0",
                 "--out", str(out), "--quiet"]) == 0
    doc = json.loads((out / "any_arm.json").read_text())
    assert "arm" in json.dumps(doc)
    assert "`arm`" in (out / "any_arm.md").read_text()


def test_nsmc_suite_runs_a_config_arm(user_dir):
    cfg = _config(user_dir)
    out = user_dir / "suite"
    assert main(["suite", "--arms", str(cfg), "--quick", "--controllers",
                 "pd,computed_torque", "--scenarios", "nominal,friction_x2",
                 "--scheduler", "synchronous", "--no-progress", "--out", str(out)]) == 0
    doc = json.loads((out / "suite.json").read_text())
    assert list(doc["arms"]) == ["arm"]
    runs = {(r["scenario"], r["controller"]): r for r in doc["runs"]}
    assert set(runs) == {("nominal", "pd"), ("nominal", "computed_torque"),
                         ("friction_x2", "pd"), ("friction_x2", "computed_torque")}
    assert all(r["success"] for r in runs.values())


def test_nsmc_export_c_sizes_from_the_users_plant(user_dir):
    headers = []
    for i, tau in enumerate(("[30.0, 12.0]", "[20.0, 8.0]")):
        cfg = _config(user_dir, name=f"c{i}.toml", plant=f"tau_max = {tau}\n")
        out = user_dir / f"c{i}"
        assert main(["export-c", str(cfg), "--out", str(out)]) == 0
        headers.append((out / "nsmc_controller.h").read_text())
        assert (out / "nsmc_controller.c").stat().st_size > 1000
    # U_max = 0.75 tau_max: the sizing rule saw the user's constructor argument
    assert '"U_max": [22.5, 9.0]' in headers[0]
    assert '"U_max": [15.0, 6.0]' in headers[1]


PLUGIN = '''
from nsmc.scenario.config import no_extra_keys, register_plant_kind
from vertical_arm_for_plugin import VerticalArm

@register_plant_kind("my_vertical_arm")
def _build(section, base):
    payload = section.pop("payload", 0.0)
    no_extra_keys(section, "plant", ["payload"])
    return VerticalArm(payload=payload)
'''


def test_plugin_makes_a_plant_kind_known(user_dir, monkeypatch, capsys):
    shutil.copy(user_dir / "vertical_arm.py", user_dir / "vertical_arm_for_plugin.py")
    monkeypatch.syspath_prepend(str(user_dir))
    monkeypatch.delenv(ENV_VAR, raising=False)
    (user_dir / "kinds.py").write_text(PLUGIN)
    cfg = user_dir / "k.toml"
    cfg.write_text('[plant]\nkind = "my_vertical_arm"\n[controller]\nkind = "pd"\n'
                   + REFERENCE + "[run]\nduration = 1.0\n")
    args = ["run", str(cfg), "--out", str(user_dir / "o"), "--no-progress"]
    assert main(args) == 2  # no earlier test left it registered (tests/conftest.py)
    assert "plant.kind = 'my_vertical_arm' is not allowed" in capsys.readouterr().err
    assert main(["--plugin", str(user_dir / "kinds.py")] + args) == 0
    assert str((user_dir / "kinds.py").resolve()) in __import__("os").environ[ENV_VAR]


def test_modules_of_the_environment_are_loaded(tmp_path, monkeypatch):
    (tmp_path / "reg_env.py").write_text("LOADED = 42\n")
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "reg_env.py"))
    (module,) = load_from_environment()
    assert module.LOADED == 42
    # the same file is one module: loading it again gives the same object
    assert load_object(str(tmp_path / "reg_env.py") + ":LOADED", "x") == 42
    assert load_from_environment()[0] is module


def test_an_entry_point_of_an_installed_package_is_loaded(tmp_path, monkeypatch):
    site = tmp_path / "site"
    dist = site / "nsmc_user_plugin_demo-0.1.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: nsmc-user-plugin-demo\n"
                                   "Version: 0.1\n")
    (dist / "entry_points.txt").write_text("[nsmc.plugins]\ndemo = nsmc_demo_plugin\n")
    (site / "nsmc_demo_plugin.py").write_text("import sys\nsys.nsmc_demo_loaded = True\n")
    monkeypatch.syspath_prepend(str(site))
    assert "demo" in load_entry_points()
    assert getattr(sys, "nsmc_demo_loaded", False)
    del sys.nsmc_demo_loaded
    sys.modules.pop("nsmc_demo_plugin", None)


BAD = [
    # (the [plant] / [controller] lines, the field the error names, words of the error)
    ('[plant]\npython = "missing.py:Arm"\n', "plant.python", "an existing Python file"),
    ('[plant]\npython = "vertical_arm.py:Nope"\n', "plant.python",
     "a name defined in vertical_arm.py"),
    ('[plant]\npython = "vertical_arm.py"\n', "plant.python", "'file.py:Name'"),
    ('[plant]\npython = "broken.py:X"\n', "plant.python",
     "imports without error (ZeroDivisionError"),
    ('[plant]\npython = "vertical_arm.py:VerticalArm"\nmass = 2.0\n', "plant.mass",
     "a known key: python, m1, m2"),
    ('[plant]\npython = "vertical_arm.py:VerticalArm"\nm1 = "heavy"\n', "plant",
     "arguments vertical_arm.py:VerticalArm accepts (ValueError"),
    ('[plant]\npython = "vertical_arm.py:G"\n', "plant.python",
     "a class or function that returns a plant"),
    ('[plant]\npython = "notplant.py:make"\n', "plant.python", "a plant: object lacks"),
    ('[plant]\nkind = "two_link"\npython = "vertical_arm.py:VerticalArm"\n', "plant.kind",
     "left out"),
    ('[controller]\npython = "soft_pd.py:np"\n', "controller.python",
     "registered with @register_controller"),
    ('[controller]\npython = "soft_pd.py"\n', "controller.kind", "the kind soft_pd.py"),
    ('[controller]\npython = "soft_pd.py:SoftPD"\nkind = "pd"\n', "controller.kind",
     "its kind is 'soft_pd'"),
    ('[controller]\npython = "soft_pd.py:SoftPD"\nKp = -1.0\n', "controller.Kp",
     "numbers > 0"),
]


@pytest.mark.parametrize(("section", "field", "words"), BAD, ids=[b[1] + str(i)
                                                                  for i, b in enumerate(BAD)])
def test_bad_user_code_specs_give_one_line(user_dir, capsys, section, field, words):
    (user_dir / "broken.py").write_text("X = 1 / 0\n")
    (user_dir / "notplant.py").write_text("def make():\n    return object()\n")
    if section.startswith("[plant]"):
        text = section + '[controller]\nkind = "pd"\n'
    else:
        text = '[plant]\npython = "vertical_arm.py:VerticalArm"\n' + section
    cfg = user_dir / "bad.toml"
    cfg.write_text(text + REFERENCE + "[run]\nduration = 1.0\n")
    assert main(["run", str(cfg), "--out", str(user_dir / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"nsmc: error: {field} = "), err
    assert words in err, err


def test_a_bad_plugin_exits_2_with_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv(ENV_VAR, raising=False)
    (tmp_path / "bad_plugin.py").write_text("raise RuntimeError('no robot here')\n")
    assert main(["--plugin", str(tmp_path / "bad_plugin.py"), "run", "x.toml"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "RuntimeError: no robot here" in err
    assert err.startswith("nsmc: error: --plugin = ")


class _NoVariants:
    """A plant with a model but neither nominal_copy nor changed."""

    n_joints = 2
    tau_max = np.array([10.0, 5.0])

    def mass_matrix(self, q):
        return np.diag([1.0, 0.5])

    def bias(self, q, dq):
        return 0.1 * np.asarray(dq, float)

    def forward_dynamics(self, q, dq, tau):
        return (np.asarray(tau, float) - self.bias(q, dq)) / np.array([1.0, 0.5])

    def advance(self, q, dq, tau, h):
        ddq = self.forward_dynamics(q, dq, tau)
        return q + h * dq, dq + h * ddq


class _NominalOnly(_NoVariants):
    def nominal_copy(self, scale=1.0):
        return _NoVariants()


def test_check_plant_reports_the_missing_capabilities():
    report = check_plant(_NoVariants())
    assert report.passed == ("protocol", "forward_dynamics", "advance", "dynamics_model")
    assert report.missing["NominalCopy"] == ("nominal_copy(scale)",)
    assert report.missing["VariantPlant"] == ("nominal_copy(scale)",
                                              "changed(payload, friction_scale)")
    assert "NamedJoints" in report.missing
    text = str(report)
    assert "lacks NominalCopy (nominal_copy(scale)): needed by the model-based" in text
    assert "lacks VariantPlant" in text and "[change] sections" in text
    full = load_object(f"{EXAMPLES / 'vertical_arm.py'}:VerticalArm", "x")()
    assert check_plant(full).missing == {}


def test_plant_support_names_the_controllers_a_plant_cannot_serve():
    bare = plant_support(_NoVariants())
    assert bare.controllers["pd"] is None and bare.controllers["nsmc"] is None
    assert "nominal_copy" in bare.unusable["computed_torque"]
    assert "lacks nominal_copy" in bare.unusable["computed_torque"]
    # a model-based controller needs nominal_copy only, not changed()
    nominal = plant_support(_NominalOnly())
    assert nominal.controllers["computed_torque"] is None
    assert "VariantPlant" in nominal.missing and "NominalCopy" not in nominal.missing
    assert "not usable: computed_torque" in str(bare)


def test_nsmc_check_plant_prints_the_report(user_dir, capsys):
    assert main(["check-plant", f"{user_dir / 'vertical_arm.py'}:VerticalArm"]) == 0
    out = capsys.readouterr().out
    assert "checks passed: protocol, forward_dynamics, advance, joint_names, " \
           "dynamics_model, variants" in out
    assert "not usable: slotine_li" in out
    (user_dir / "wrong.py").write_text(
        "import numpy as np\nfrom nsmc.plants import PlantBase\n"
        "class W(PlantBase):\n    n_joints = 2\n    tau_max = np.ones(2)\n"
        "    def forward_dynamics(self, q, dq, tau):\n        return np.zeros(3)\n")
    assert main(["check-plant", f"{user_dir / 'wrong.py'}:W"]) == 1
    assert "[forward_dynamics] forward_dynamics returned shape (3,)" in capsys.readouterr().err


def test_load_object_errors_name_the_field(tmp_path):
    with pytest.raises(ConfigError, match=r"^here = 'no_such_pkg_xyz' is not allowed: an "
                                          r"importable module"):
        load_object("no_such_pkg_xyz:X", "here")
