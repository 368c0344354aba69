"""Plants: simulated manipulators behind one protocol.

:class:`Plant` is what the simulator needs; :class:`NamedJoints`,
:class:`DynamicsModel`, :class:`InPlaceDynamics` and :class:`VariantPlant` are the
capabilities a plant may declare (:mod:`nsmc.plants.base`), checked by
:func:`check_plant` for every plant that claims them.

The standard arms (the paper's, Slotine & Li's, the Pelican, Lewis et al.'s, UR5,
Panda) are named presets in :mod:`nsmc.plants.arms` (:func:`arms`, :func:`arm`).

:class:`PinocchioPlant`, :class:`MujocoPlant` and the ready robots of
:mod:`nsmc.plants.robots` are imported on first use, so ``import nsmc.plants`` works
without the optional Pinocchio and MuJoCo dependencies.
"""

from importlib import import_module
from typing import Any

from .arms import ArmPreset, arm, arms, check_feasible, feasibility, register_arm
from .base import (
    DynamicsModel,
    InPlaceDynamics,
    NamedJoints,
    NominalCopy,
    Plant,
    PlantBase,
    PlantReport,
    VariantPlant,
    check_plant,
    plant_checks,
    rk4_step,
)
from .two_link import Link, TwoLinkArm, TwoLinkArmParams

_LAZY = {
    "PinocchioPlant": ".pinocchio_plant",
    "MujocoPlant": ".mujoco_plant",
    "ur5_plant": ".robots",
    "panda_plant": ".robots",
    "ur10_plant": ".robots",
    "xarm7_plant": ".robots",
    "ur5_mujoco_plant": ".robots",
    "panda_mujoco_plant": ".robots",
    "two_link_pinocchio_plant": ".robots",
    "two_link_mujoco_plant": ".robots",
}

__all__ = ["Plant", "PlantBase", "NamedJoints", "DynamicsModel", "InPlaceDynamics",
           "VariantPlant", "NominalCopy", "PlantReport", "check_plant", "plant_checks",
           "rk4_step", "Link", "TwoLinkArm",
           "TwoLinkArmParams", "ArmPreset", "arm", "arms", "check_feasible", "feasibility",
           "register_arm", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
