"""Scenario configs (TOML): validated, turned into plant, controller, reference, options.

A config names a plant, a controller, a reference and the loop's options::

    [plant]                  # kind: a registered plant kind (PLANT_KINDS): two_link |
                             #   arm | pinocchio | mujoco | ur5 | panda | panda_mujoco | ...
    kind = "two_link"
    payload = 0.0            # two_link: any TwoLinkArmParams field, plus payload (kg)
                             # arm: name = "pelican" (nsmc.plants.arms), payload (kg)

    [controller]             # kind: any registered preset (nsmc.controllers.presets()):
    kind = "nsmc"            #   nsmc | nsmc_recommended | smc_model_free | pd | smc | ...
    # any hyperparameter of that controller, e.g. mu = 0.1, switching = "sigmoid"
    # model-based kinds get a nominal model of the plant: nominal_scale = 1.0

    [reference]              # kind: paper | quintic | sinusoid | table (csv = "file.csv")
    kind = "paper"

    [sim]                    # any SimOptions field except callables
    Ts = 0.002
    substeps = 4

    [disturbance]            # optional: kind = constant | sine | step
    kind = "sine"
    amplitude = [5.0, 1.0]   # N m
    frequency = 1.0          # Hz

    [change]                 # optional parameter change
    time = 10.0
    payload = 2.0            # kg at the tip (two_link) or
    # friction_scale = 2.0   # viscous and Coulomb friction x factor

    [run]
    duration = 20.0
    seed = 0
    initial_error = [0.1, 0.1]

Every unknown section or key, wrong type or value raises ConfigError naming the
field (e.g. ``controller.mu``), the value and what is allowed.
"""

from __future__ import annotations

import contextlib
import inspect
import math
import tomllib
from collections.abc import Callable, Iterator
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from ..controllers.registry import build_controller, preset
from ..errors import ConfigError, holds_bool
from ..plants import TwoLinkArm, TwoLinkArmParams, VariantPlant
from ..plugins import load_module, load_object
from ..sim import SimOptions
from ..trajectories import reference_from_dict
from . import Scenario

SECTIONS = ("plant", "controller", "reference", "sim", "disturbance", "change", "run", "sweep")
PlantBuilder = Callable[[dict[str, Any], Path], Any]
#: config plant kinds: name -> build(section, base), filled by register_plant_kind
PLANT_KINDS: dict[str, PlantBuilder] = {}
DISTURBANCE_KINDS = ("constant", "sine", "step")


def _take(section: dict[str, Any], key: str, default: Any, kind: Callable[[Any], Any],
          where: str, allowed: str) -> Any:
    if key not in section:
        return default
    v = section.pop(key)
    try:
        return kind(v)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}.{key}", v, allowed) from None


def _finite(x: Any) -> float:
    """float(x) for a finite real number (not a string or a boolean), else ValueError."""
    if isinstance(x, str | bytes | bool):
        raise ValueError(f"not a number: {x!r}")
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"not finite: {v}")
    return v


def _number(section: dict[str, Any], key: str, default: Any, where: str, allowed: str,
            ok: Callable[[float], bool] = lambda v: True) -> Any:
    """A finite number from ``section`` (removed from it) for which ``ok`` holds, or
    ``default`` if the key is absent."""
    if key not in section:
        return default
    v = _take(section, key, None, _finite, where, allowed)
    if not ok(v):
        raise ConfigError(f"{where}.{key}", v, allowed)
    return v


def _vector(m: int) -> Callable[[Any], np.ndarray]:
    """Converter to m finite numbers (a scalar is used for every joint)."""

    def convert(v: Any) -> np.ndarray:
        a = _real_array(v)
        if not np.all(np.isfinite(a)):
            raise ValueError("not finite")
        if a.shape not in ((), (m,)):  # a list of another length is not broadcast
            raise ValueError(f"{a.size} values for {m} joints")
        return np.broadcast_to(a, (m,)).copy()

    return convert


def _real_array(v: Any) -> np.ndarray:
    """A float array from nested lists of real numbers (ValueError if ragged or not
    numbers: numpy would take "1.5" or true)."""
    a = np.asarray(v)  # ValueError if ragged
    if a.dtype.kind not in "iuf" or holds_bool(v):
        raise ValueError(f"not numbers: {v!r}")
    return a.astype(float)


def _seed(x: Any) -> int:
    # numpy's generators take only non-negative integer seeds
    if isinstance(x, bool) or not isinstance(x, int) or x < 0:
        raise ValueError(f"not an integer >= 0: {x!r}")
    return x


def _no_extra(section: dict[str, Any], where: str, allowed: list[str]) -> None:
    for k in section:
        raise ConfigError(f"{where}.{k}", section[k], f"a known key: {', '.join(allowed)}")


def _plant(cfg: dict[str, Any], base: Path) -> Any:
    """The plant of a config: a registered plant kind (:func:`register_plant_kind`)."""
    cfg = dict(cfg)
    if "python" in cfg and cfg.get("kind", "python") != "python":
        raise ConfigError("plant.kind", cfg["kind"], "left out (or \"python\") with "
                                                    "plant.python")
    kind = cfg.pop("kind", "python" if "python" in cfg else "two_link")
    build = PLANT_KINDS.get(kind) if isinstance(kind, str) else None
    if build is None:
        raise ConfigError("plant.kind", kind, f"one of {tuple(PLANT_KINDS)}")
    return build(cfg, base)


def plant_from_dict(section: dict[str, Any], base: Path | str = ".") -> Any:
    """The plant of a config's ``[plant]`` table (``base``: the config's folder)."""
    return _plant(section, Path(base))


def register_plant_kind(name: str) -> Callable[[PlantBuilder], PlantBuilder]:
    """Decorator registering ``build(section, base) -> Plant`` as ``[plant] kind = name``.

    ``section`` is the config's ``[plant]`` table without ``kind`` (the builder must
    refuse keys it does not know, e.g. with :func:`no_extra_keys`); ``base`` is the
    config's folder, for relative paths.
    """
    def decorate(fn: PlantBuilder) -> PlantBuilder:
        PLANT_KINDS[name] = fn
        return fn
    return decorate


def no_extra_keys(section: dict[str, Any], where: str, allowed: list[str]) -> None:
    """ConfigError naming the first key of ``section`` (after the known ones were
    taken out) as not one of ``allowed``."""
    _no_extra(section, where, allowed)


@register_plant_kind("two_link")
def _two_link(cfg: dict[str, Any], base: Path) -> Any:
    """The analytic two-link arm: any TwoLinkArmParams field, plus payload (kg)."""
    payload = _number(cfg, "payload", 0.0, "plant", "a mass >= 0 (kg)", lambda v: v >= 0)
    names = [f.name for f in fields(TwoLinkArmParams) if f.name != "payload"]
    _no_extra({k: v for k, v in cfg.items() if k not in names}, "plant", names + ["payload"])
    defaults = {f.name: f.default for f in fields(TwoLinkArmParams)}
    for k, v in cfg.items():  # name the field before TwoLinkArmParams sees it
        if isinstance(defaults[k], tuple):
            try:
                ok = _real_array(v).shape == (2,)
            except ValueError:
                ok = False
            if not ok:
                raise ConfigError(f"plant.{k}", v, "two numbers (one per joint)")
        elif isinstance(defaults[k], float):
            try:
                _finite(v)
            except (TypeError, ValueError):
                raise ConfigError(f"plant.{k}", v, "a finite number") from None
    try:
        params = TwoLinkArmParams.from_dict(cfg)
    except ConfigError as exc:  # its fields are called arm.<name>
        raise ConfigError(exc.field.replace("arm.", "plant.", 1), exc.value,
                          exc.allowed) from None
    except (TypeError, ValueError) as exc:
        raise ConfigError("plant", cfg, f"TwoLinkArmParams fields ({exc})") from None
    return TwoLinkArm(params.with_payload(payload) if payload else params)


@register_plant_kind("arm")
def _arm(cfg: dict[str, Any], base: Path) -> Any:
    """A standard arm of nsmc.plants.arms: name = "pelican" (any registered arm), payload (kg)."""
    from ..plants.arms import arm, arms

    name = cfg.pop("name", None)
    if name is None:
        raise ConfigError("plant.name", None, f"one of ({', '.join(arms())})")
    try:
        preset = arm(name)
    except ConfigError as exc:
        raise ConfigError("plant.name", name, exc.allowed) from None
    payload = _number(cfg, "payload", 0.0, "plant", "a mass >= 0 (kg)", lambda v: v >= 0)
    _no_extra(cfg, "plant", ["name", "payload"])
    plant = preset.make_plant()
    if not payload:
        return plant
    if not isinstance(plant, VariantPlant):
        raise ConfigError("plant.payload", payload, f"0: arm {name!r} takes no payload")
    return plant.changed(payload=payload)


def _ready_robot(name: str) -> PlantBuilder:
    def build(cfg: dict[str, Any], base: Path) -> Any:
        from ..plants import robots

        _no_extra(cfg, "plant", [])
        return getattr(robots, f"{name}_plant")()
    build.__doc__ = f"The ready robot nsmc.plants.robots.{name}_plant() (no keys)"
    return build


for _name in ("ur5", "panda", "panda_mujoco", "ur10", "xarm7"):
    register_plant_kind(_name)(_ready_robot(_name))


def _model_file(cfg: dict[str, Any], key: str, base: Path) -> Path:
    path = cfg.pop(key, None)
    if not isinstance(path, str):
        raise ConfigError(f"plant.{key}", path, "a model file path")
    full = (base / path) if not Path(path).is_absolute() else Path(path)
    if not full.exists():
        raise ConfigError(f"plant.{key}", str(full), "an existing file")
    return full


@register_plant_kind("pinocchio")
def _pinocchio(cfg: dict[str, Any], base: Path) -> Any:
    """A URDF arm through Pinocchio: urdf = "file.urdf", package_dirs = [...]."""
    from ..plants.pinocchio_plant import PinocchioPlant

    path = _model_file(cfg, "urdf", base)
    dirs = cfg.pop("package_dirs", [])
    if not (isinstance(dirs, list) and all(isinstance(d, str) for d in dirs)):
        raise ConfigError("plant.package_dirs", dirs, "a list of folder paths")
    _no_extra(cfg, "plant", ["urdf", "package_dirs"])
    with _plant_field("urdf", "plant.urdf"):
        return PinocchioPlant.from_urdf(str(path), package_dirs=[str(base / d) for d in dirs])


@register_plant_kind("mujoco")
def _mujoco(cfg: dict[str, Any], base: Path) -> Any:
    """A MuJoCo model: xml = "model.xml"."""
    from ..plants.mujoco_plant import MujocoPlant

    path = _model_file(cfg, "xml", base)
    _no_extra(cfg, "plant", ["xml"])
    with _plant_field("mjcf", "plant.xml"):
        return MujocoPlant.from_xml(str(path))


@register_plant_kind("python")
def _python_plant(cfg: dict[str, Any], base: Path) -> Any:
    """A user's own plant: python = "myarm.py:VerticalArm" (a file relative to the
    config's folder, or "package.module:Name"): a class or function called with the
    section's other keys as keyword arguments, returning a plant."""
    from ..plants.base import missing_members

    spec = cfg.pop("python", None)
    if spec is None:
        raise ConfigError("plant.python", None, "'myarm.py:ClassName', the plant to load")
    make = load_object(spec, "plant.python", base)
    if not callable(make):
        raise ConfigError("plant.python", spec, "a class or function that returns a plant")
    try:
        signature = inspect.signature(make)
    except (TypeError, ValueError):
        signature = None
    if signature is not None and not any(
            p.kind is p.VAR_KEYWORD for p in signature.parameters.values()):
        names = [n for n, p in signature.parameters.items()
                 if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        _no_extra({k: v for k, v in cfg.items() if k not in names}, "plant",
                  ["python"] + names)
    try:
        plant = make(**cfg)
    except ConfigError:
        raise
    except Exception as exc:  # the user's constructor refused the keys' values
        text = str(exc).strip().splitlines()
        raise ConfigError("plant", {"python": spec, **cfg},
                          f"arguments {spec} accepts ({type(exc).__name__}: "
                          f"{text[0] if text else ''})") from None
    missing = missing_members(plant, "Plant")
    if missing:
        raise ConfigError("plant.python", spec,
                          f"a plant: {type(plant).__name__} lacks {', '.join(missing)} "
                          "(subclass nsmc.plants.PlantBase)")
    return plant


@contextlib.contextmanager
def _plant_field(field: str, key: str) -> Iterator[None]:
    """A plant constructor's ConfigError about ``field`` (its argument) named by the
    config key ``key``."""
    try:
        yield
    except ConfigError as exc:
        if exc.field != field:
            raise
        raise ConfigError(key, exc.value, exc.allowed) from None


def _controller(cfg: dict[str, Any], plant: Any, Ts: float, reference: Any = None,
                base: Path | None = None) -> Any:
    """The controller of a config: a registered preset (``kind``) built for the plant,
    with the config's other keys as hyperparameters; ``identification`` (the path of
    an ``nsmc identify`` JSON, relative to the config's folder) sizes it from what the
    arm showed."""
    cfg = dict(cfg)
    user = cfg.pop("python", None)
    if user is not None:
        cfg.setdefault("kind", _user_controller(user, cfg.get("kind"), base))
    kind = cfg.pop("kind", "nsmc")
    ident = cfg.pop("identification", None)
    if ident is not None:
        from ..identify.result import as_identification

        if not isinstance(ident, str):
            raise ConfigError("controller.identification", ident,
                              "the path of an identification JSON (nsmc identify)")
        path = Path(ident)
        if base is not None and not path.is_absolute():
            path = base / path
        ident = as_identification(str(path), int(plant.n_joints), "controller.identification")
    p = preset(kind)  # ConfigError listing the registered kinds
    m = int(plant.n_joints)
    if "nominal_scale" in cfg and p.needs_model:
        cfg["nominal_scale"] = _number(cfg, "nominal_scale", 1.0, "controller", "a factor > 0",
                                       lambda v: v > 0)
    if "n_joints" in cfg:  # the plant fixes it
        if cfg["n_joints"] != m or isinstance(cfg["n_joints"], bool):
            raise ConfigError("controller.n_joints", cfg["n_joints"],
                              f"{m} (the plant's joint count) or left out")
        del cfg["n_joints"]
    if "Ts" in cfg:  # a sizing rule may compute with it before the controller checks it
        cfg["Ts"] = _number(cfg, "Ts", Ts, "controller", f"the sample time sim.Ts = {Ts:g} s "
                                                         "(or left out)")
    signature = inspect.signature(p.cls.__init__).parameters
    for k, v in list(cfg.items()):
        # lists of numbers become arrays; a list given for a string or flag option is
        # left for the controller to refuse with its allowed values
        if isinstance(v, list) and k in signature and not isinstance(
                signature[k].default, str | bool):
            try:
                cfg[k] = _real_array(v)
            except ValueError:
                raise ConfigError(f"controller.{k}", v,
                                  "numbers: a list, or a list of equal-length rows") from None
    try:
        c = build_controller(kind, plant, Ts, reference=reference, identification=ident,
                             **cfg)
        c.reset(0)  # validates hyperparameters now, with field names
    except ConfigError as exc:
        # a controller names its fields "<its name>.<field>"; a config calls them
        # "controller.<field>"
        head, _, rest = exc.field.partition(".")
        if rest and head not in SECTIONS:  # (a sizing rule may name plant.tau_max)
            raise ConfigError(f"controller.{rest}", exc.value, exc.allowed) from None
        raise
    except (TypeError, ValueError) as exc:  # a sizing rule choked on a value
        raise ConfigError("controller", sorted(cfg), f"hyperparameters of {kind} ({exc})") \
            from None
    # what runs is what the config says: a preset that fixes a key (the model-free
    # twins fix their networks off) must not drop the config's value silently
    params = c.get_params()
    for k, v in cfg.items():
        if k in params and not _same_value(params[k], v):
            raise ConfigError(f"controller.{k}", v, f"left out: kind {kind!r} sets it "
                                                    f"({k} = {params[k]!r})")
    return c


def _user_controller(spec: Any, kind: Any, base: Path | None) -> str:
    """Load a user's controller module (python = "mylaw.py" or "mylaw.py:MyLaw"); the
    config kind: the class's registered kind, or the ``kind`` the config gives."""
    from ..controllers.registry import presets, spec_of

    where = base if base is not None else Path(".")
    if isinstance(spec, str) and ":" in spec:
        cls = load_object(spec, "controller.python", where)
        reg = spec_of(cls) if isinstance(cls, type) else None
        if reg is None:
            raise ConfigError("controller.python", spec,
                              "a controller class registered with @register_controller")
        if kind is not None and kind != reg.kind and preset(kind).cls is not cls:
            raise ConfigError("controller.kind", kind, f"left out, or a preset of {spec} "
                                                       f"(its kind is {reg.kind!r})")
        return str(reg.kind)
    load_module(spec, "controller.python", where)
    if kind is None:
        raise ConfigError("controller.kind", None, f"the kind {spec} registers, one of "
                                                   f"{tuple(presets())}")
    return str(kind)


def _same_value(a: Any, b: Any) -> bool:
    if isinstance(a, str | bool) or isinstance(b, str | bool):
        return type(a) is type(b) and a == b
    try:
        return bool(np.array_equal(np.asarray(a, float), np.asarray(b, float), equal_nan=True))
    except (TypeError, ValueError):
        return bool(a == b)


class _Disturbance:
    """A picklable, printable disturbance d(t) (N m)."""

    def __init__(self, kind: str, amplitude: np.ndarray, frequency: float, start: float):
        self.kind, self.amplitude, self.frequency, self.start = kind, amplitude, frequency, start

    def __call__(self, t: float) -> np.ndarray:
        if t < self.start:
            return 0.0 * self.amplitude
        if self.kind == "sine":
            return self.amplitude * np.sin(2 * np.pi * self.frequency * (t - self.start))
        return self.amplitude

    def __repr__(self) -> str:
        return (f"{self.kind}(amplitude={self.amplitude.tolist()}, frequency={self.frequency}, "
                f"start={self.start})")


def _disturbance(cfg: dict[str, Any], m: int) -> _Disturbance | None:
    if not cfg:
        return None
    cfg = dict(cfg)
    kind = cfg.pop("kind", "constant")
    if kind not in DISTURBANCE_KINDS:
        raise ConfigError("disturbance.kind", kind, f"one of {DISTURBANCE_KINDS}")
    amp = _take(cfg, "amplitude", None, _vector(m), "disturbance", f"{m} torques (N m)")
    if amp is None:
        raise ConfigError("disturbance.amplitude", None, f"{m} torques (N m)")
    freq = _number(cfg, "frequency", 1.0, "disturbance", "a frequency >= 0 (Hz)",
                   lambda v: v >= 0)
    start = _number(cfg, "start", 0.0, "disturbance", "a time in s")
    _no_extra(cfg, "disturbance", ["kind", "amplitude", "frequency", "start"])
    return _Disturbance(kind, amp, freq, start)


def _changed_plant(cfg: dict[str, Any], plant: Any) -> tuple[float | None, Any]:
    if not cfg:
        return None, None
    given, cfg = dict(cfg), dict(cfg)
    t = _number(cfg, "time", None, "change", "a time in s")
    if t is None:
        raise ConfigError("change.time", None, "a time in s")
    payload = _number(cfg, "payload", 0.0, "change", "a mass in kg")
    fscale = _number(cfg, "friction_scale", 1.0, "change", "a factor >= 0", lambda v: v >= 0)
    _no_extra(cfg, "change", ["time", "payload", "friction_scale"])
    if not isinstance(plant, VariantPlant):
        raise ConfigError("change", given, f"a plant that supports mid-run changes of payload "
                          f"and friction ({type(plant).__name__} does not)")
    try:
        return t, plant.changed(payload=payload, friction_scale=fscale)
    except ConfigError as exc:  # the plant names the field without its section
        raise ConfigError(f"change.{exc.field.split('.')[-1]}", exc.value, exc.allowed) \
            from None


def read_toml(path: str | Path) -> dict[str, Any]:
    """The TOML file as a dict (ConfigError if missing or not valid TOML)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError("CONFIG", str(path), "an existing TOML file")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("CONFIG", str(path), f"valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise ConfigError("CONFIG", str(path), "a UTF-8 text file") from None
    except OSError as exc:
        raise ConfigError("CONFIG", str(path), f"a readable file ({exc.strerror})") from None


def load_config(path: str | Path) -> Scenario:
    """Read and validate a TOML scenario config."""
    path = Path(path)
    return scenario_from_dict(read_toml(path), base=path.parent, name=path.stem)


def scenario_from_dict(cfg: dict[str, Any], base: Path = Path("."),
                       name: str = "scenario") -> Scenario:
    for k in cfg:
        if k not in SECTIONS:
            raise ConfigError(k, cfg[k], f"a section among {SECTIONS}")
        if not isinstance(cfg[k], dict):
            raise ConfigError(k, cfg[k], f"a table [{k}]")
    plant = _plant(cfg.get("plant", {}), base)
    m = int(plant.n_joints)
    sim = dict(cfg.get("sim", {}))
    allowed = [f.name for f in fields(SimOptions)
               if f.name not in ("disturbance", "change_time", "change_plant")]
    _no_extra({k: v for k, v in sim.items() if k not in allowed}, "sim", allowed)
    change_time, change_plant = _changed_plant(cfg.get("change", {}), plant)
    try:
        options = SimOptions(**sim, disturbance=_disturbance(cfg.get("disturbance", {}), m),
                             change_time=change_time, change_plant=change_plant)
    except TypeError as exc:
        raise ConfigError("sim", sim, f"SimOptions fields ({exc})") from None
    ref_cfg = dict(cfg.get("reference", {"kind": "paper"}))
    if isinstance(ref_cfg.get("csv"), str) and not Path(ref_cfg["csv"]).is_absolute():
        ref_cfg["csv"] = str(base / ref_cfg["csv"])
    reference = reference_from_dict(ref_cfg, n_joints=m)
    if int(reference.n_joints) != m:
        raise ConfigError("reference", ref_cfg, f"a reference for {m} joints")
    controller = _controller(cfg.get("controller", {}), plant, options.Ts, reference, base)
    Ts = controller.get_params().get("Ts")
    if Ts is not None and not (isinstance(Ts, int | float) and not isinstance(Ts, bool)
                               and abs(Ts - options.Ts) <= 1e-12 * options.Ts):
        # checked by the simulator too, which knows the controller, not the config
        raise ConfigError("controller.Ts", Ts, f"the sample time sim.Ts = {options.Ts:g} s "
                                               "(or left out)")
    run = dict(cfg.get("run", {}))
    duration = _number(run, "duration", 20.0, "run", "a duration > 0 (s)", lambda v: v > 0)
    seed = _take(run, "seed", 0, _seed, "run", "an integer >= 0")
    e0 = _take(run, "initial_error", None, _vector(m), "run", f"{m} position errors (rad)")
    _no_extra(run, "run", ["duration", "seed", "initial_error"])
    if change_time is not None and not 0.0 < change_time < duration:
        raise ConfigError("change.time", change_time,
                          f"a time inside the run, 0 < time < duration = {duration:g} s")
    if change_plant is not None and int(change_plant.n_joints) != m:
        raise ConfigError("change", cfg.get("change"), f"a change keeping the {m} joints")
    label = str(cfg.get("controller", {}).get("kind", controller.kind))
    return Scenario(name=name, plant=plant, controller=controller, reference=reference,
                    options=options, duration=duration, seed=seed, initial_error=e0,
                    config=cfg, label=label)
