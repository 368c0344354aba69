"""Controllers: NSMC (the paper) and baselines, one interface for simulation and hardware.

Each controller is one module that registers itself (:mod:`.registry`); importing this
package imports every module in it, so a controller module added here is registered
without an edit of this file (export its class below to make it part of the API).
"""

import importlib as _importlib
import pkgutil as _pkgutil

from .base import Capabilities, Controller, split_diagnostics
from .checks import check_controller
from .computed_torque import ComputedTorque
from .layout import StateLayout
from .nsmc import NSMC
from .pd import PD
from .registry import (
    build_controller,
    controller_specs,
    presets,
    register_controller,
    register_preset,
)
from .smc import SMC

__all__ = ["NSMC", "PD", "SMC", "Capabilities", "ComputedTorque", "Controller",
           "StateLayout", "build_controller", "check_controller", "controller_specs",
           "presets", "register_controller", "register_preset", "split_diagnostics"]

for _module in _pkgutil.iter_modules(__path__):
    _importlib.import_module(f"{__name__}.{_module.name}")
