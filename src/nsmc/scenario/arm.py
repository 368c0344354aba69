"""A config file as a standard arm (:class:`nsmc.plants.arms.ArmPreset`): its plant,
periodic reference and sample time, and the options to simulate it under. The any-arm
study and ``nsmc suite --arms FILE.toml`` read a user's arm this way; ``nsmc
check-plant`` reads a plant and its task (:func:`plant_and_task`)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..plants.arms import ArmPreset
from ..plants.base import Plant, missing_members
from ..plugins import load_object
from ..sim import SimOptions
from .config import load_config


def config_arm(path: str | Path) -> tuple[ArmPreset, SimOptions]:
    """An arm from a config file, and the options to simulate it under.

    The arm: its plant (a new one each call), its reference (periodic: the cycles are
    its periods), sim.Ts and sim.substeps. The options: its [sim] section (sensors,
    delay, saturation) without the disturbance and plant change, which would move the
    cycles' figures. Its controller, run and other sections are not used."""
    sc = load_config(path)
    period = getattr(sc.reference, "period", None)
    if not (isinstance(period, int | float) and math.isfinite(period) and period > 0):
        raise ConfigError("reference", sc.config.get("reference"),
                          "a periodic reference (its cycles are what any-arm measures)")
    preset = ArmPreset(name=Path(path).stem, title=f"config {path}",
                       source=f"config {path}", Ts=float(sc.options.Ts),
                       period=float(period), substeps=int(sc.options.substeps),
                       make_plant=lambda: load_config(path).plant,
                       make_reference=lambda: sc.reference)  # references are immutable
    return preset, replace(sc.options, disturbance=None, change_time=None,
                           change_plant=None)


def preset_from_config(path: str | Path) -> ArmPreset:
    """The arm of :func:`config_arm` alone."""
    return config_arm(path)[0]


def plant_and_task(spec: str) -> tuple[Any, float, Any]:
    """(plant, Ts, reference) of a ``file.py:Name`` spec (Ts 0.002 s, no reference) or
    of a config file."""
    if spec.endswith(".toml"):
        from ..trajectories import reference_from_dict
        from .config import plant_from_dict, read_toml

        cfg = read_toml(spec)
        plant = plant_from_dict(dict(cfg.get("plant", {})), Path(spec).parent)
        Ts = cfg.get("sim", {}).get("Ts", 0.002)
        ref = reference_from_dict(dict(cfg.get("reference", {"kind": "paper"})),
                                  n_joints=int(plant.n_joints))
        return plant, float(Ts), ref
    make = load_object(spec, "PLANT")
    plant = make() if isinstance(make, type) or not isinstance(make, Plant) else make
    missing = missing_members(plant, "Plant")
    if missing:
        raise ConfigError("PLANT", spec, f"a plant: {type(plant).__name__} lacks "
                                         f"{', '.join(missing)}")
    return plant, 0.002, None
