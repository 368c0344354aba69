"""The C ports of the controllers: one table, keyed by controller kind.

Each entry names the C file (``c/<kind>.c.in``) holding ``controller_step``, a faithful
port of the kernel (the same floating-point operations in the same order), and a
function that checks the controller's compiled hyperparameters ``p`` and learned state
``s`` against what that port implements and returns the integer constants (slots and
offsets of ``p`` and ``s``) the C file uses, taken from the Python declarations so a
layout is declared once. Anything the port does not implement is a ConfigError.

Adding a controller's export is one C file and one :func:`register_c_port` call here.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..controllers import (
    adaptive_smc,
    fel,
    nsmc,
    nsmc_kernel,
    rbf_smc,
    slotine_li,
    smc,
    super_twisting,
)
from ..errors import ConfigError

#: constants for the C file, by macro name
Constants = dict[str, int]
ConstantsFn = Callable[[Any, np.ndarray, np.ndarray], Constants]


@dataclass(frozen=True)
class CPort:
    """The C export of one controller kind.

    Attributes
    ----------
    kind : str
        The registered controller kind (``nsmc.controllers.registry``).
    template : str
        File in ``nsmc/deploy/c/`` defining ``controller_step`` with the kernels'
        uniform signature.
    constants : callable
        ``(controller, p, s) -> {macro: int}``; raises ConfigError for a hyperparameter
        value the port does not implement.
    """

    kind: str
    template: str
    constants: ConstantsFn


C_PORTS: dict[str, CPort] = {}


def register_c_port(kind: str, template: str | None = None
                    ) -> Callable[[ConstantsFn], ConstantsFn]:
    """Decorator: ``fn(controller, p, s)`` checks and gives the constants of the C port
    of ``kind`` (template ``c/<kind>.c.in`` unless named)."""
    def decorate(fn: ConstantsFn) -> ConstantsFn:
        C_PORTS[kind] = CPort(kind, template or f"{kind}.c.in", fn)
        return fn
    return decorate


def _length(kind: str, p: np.ndarray, expected: int) -> None:
    """The port knows a parameter vector of ``expected`` entries."""
    if p.size != expected:
        raise ConfigError(f"{kind}.params_", f"{p.size} entries",
                          f"the {expected} the C port implements (a parameter this export "
                          f"does not know)")


def _call(offsets: Any, *args: int) -> tuple[int, ...]:
    """An offset table of a kernel module, evaluated in Python (its source function:
    nothing to compile)."""
    return tuple(int(v) for v in getattr(offsets, "py_func", offsets)(*args))


def _named(prefix: str, names: tuple[str, ...], values: tuple[int, ...]) -> Constants:
    if len(names) != len(values):
        raise ConfigError(f"{prefix}offsets", len(values),
                          f"the {len(names)} offsets the C port implements")
    return {f"{prefix}{k}": int(v) for k, v in zip(names, values, strict=True)}


# --------------------------------------------------------------------------------------
# NSMC: the slots its C file reads are the options it implements; any other must be 0
# --------------------------------------------------------------------------------------
NSMC_P_OFFSETS = ("UMAX", "ZMAX", "GMIN", "GMAX", "KMIN", "KMAX", "GMASK", "KMASK", "RATE_B",
                  "END")
NSMC_S_OFFSETS = ("WZ", "WY", "G", "K", "INT", "HPREV", "SPREV", "COUNT", "RATE", "Z", "Y",
                  "DY", "E", "END")
NSMC_STATE_BLOCKS = ("W_z", "W_y", "G", "K", "int_h", "h_prev", "S_prev", "count",
                     "rate_est", "Z", "Y", "dy", "E")
NSMC_ESTIMATOR_COLUMNS = ("EST_DQ", "EST_ACC", "EST_TAU1", "EST_TAU2", "EST_SUM_DA_DTAU",
                          "EST_SUM_DTAU2", "EST_SAMPLES")


def template_text(template: str) -> str:
    """The source of a C port's file in ``nsmc/deploy/c/``."""
    from importlib.resources import files

    return (files("nsmc.deploy") / "c" / template).read_text(encoding="utf-8")


def slots_read(prefix: str, template: str) -> set[str]:
    """The ``<prefix>*`` macros a C port's file uses: the slots of p it implements."""
    return set(re.findall(rf"\b{prefix}[A-Z0-9_]+\b", template_text(template)))


@register_c_port("nsmc")
def _nsmc(c: Any, p: np.ndarray, s: np.ndarray) -> Constants:
    m = int(c.n_joints)
    macros = nsmc_kernel.PARAMS.macros("NP_")
    header = macros.pop("NP_HEADER")
    implemented = slots_read("NP_", "nsmc.c.in") - {"NP_HEADER"}
    unknown = implemented - set(macros)
    if unknown:
        raise ConfigError("nsmc.params_", sorted(unknown), "the parameter slots nsmc_kernel.py "
                                                           "declares (PARAMS)")
    for sl in nsmc_kernel.PARAMS.slots:
        i = nsmc_kernel.PARAMS.slot_of(sl.name)
        if f"NP_{sl.name.upper()}" in implemented or sl.name == "n_joints":
            continue
        if np.any(p[i:i + sl.width] != 0.0):
            rows = [r.name for r in nsmc.HYPERPARAMETERS
                    if r.slot is not None and sl.name in r.slot.split(", ")]
            given = c.get_params()
            name = rows[0] if rows else sl.name
            raise ConfigError(f"nsmc.{name}", given.get(name, float(p[i])),
                              "its default (off): the C export does not implement this "
                              "option yet")
    last = nsmc_kernel.PARAMS.slots[-1]
    first_spare = nsmc_kernel.PARAMS.slot_of(last.name) + last.width
    spare = [i for i in range(first_spare, header) if p[i] != 0.0]
    if spare:
        raise ConfigError(f"nsmc.p[{spare[0]}]", float(p[spare[0]]),
                          "0 (a spare slot): the C export does not implement it")
    if p[macros["NP_N_JOINTS"]] != m:
        raise ConfigError("nsmc.n_joints", float(p[macros["NP_N_JOINTS"]]), f"{m}")
    if tuple(nsmc_kernel.STATE_BLOCKS) != NSMC_STATE_BLOCKS:
        raise ConfigError("nsmc.state_", tuple(nsmc_kernel.STATE_BLOCKS),
                          f"the state blocks the C port implements, {NSMC_STATE_BLOCKS}")
    if nsmc_kernel.RATE_EST_PRIOR != 1e-4:  # the C port's literal
        raise ConfigError("nsmc_kernel.RATE_EST_PRIOR", nsmc_kernel.RATE_EST_PRIOR,
                          "1e-4, the value the C port implements")
    if nsmc_kernel.HIDDEN_PER_JOINT != 8:  # the C port's literal
        raise ConfigError("nsmc_kernel.HIDDEN_PER_JOINT", nsmc_kernel.HIDDEN_PER_JOINT,
                          "8, the value the C port implements")
    out = {k: v for k, v in macros.items() if k in implemented}
    out["RATE_EST_COLS"] = int(nsmc_kernel.RATE_EST_COLS)
    out.update({k: int(getattr(nsmc_kernel, k)) for k in NSMC_ESTIMATOR_COLUMNS})
    po = _named("O_", NSMC_P_OFFSETS, _call(nsmc_kernel.nsmc_p_offsets, m))
    so = _named("S_", NSMC_S_OFFSETS, _call(nsmc_kernel.nsmc_s_offsets, m))
    _length("nsmc", p, po["O_END"])
    _length("nsmc", s, so["S_END"])
    return {**out, **po, **so}


# --------------------------------------------------------------------------------------
# the laws whose kernels lay out p inline (the layout comment of each module)
# --------------------------------------------------------------------------------------
@register_c_port("pd")
def _pd(c: Any, p: np.ndarray, s: np.ndarray) -> Constants:
    _length("pd", p, 1 + 2 * int(c.n_joints))  # [m, Kp, Kd]
    return {}


@register_c_port("computed_torque")
def _computed_torque(c: Any, p: np.ndarray, s: np.ndarray) -> Constants:
    _length("computed_torque", p, 1 + 2 * int(c.n_joints))  # [m, Kp, Kd]
    return {}


@register_c_port("smc")
def _smc(c: Any, p: np.ndarray, s: np.ndarray) -> Constants:
    m = int(c.n_joints)
    offsets = _named("SP_O_", ("G", "K", "END"), _call(smc.smc_p_offsets, m))
    _length("smc", p, offsets["SP_O_END"])
    return {**smc.PARAMS.macros("SP_"), **offsets}  # its table's layout (smc.py PARAMS)


@register_c_port("super_twisting")
def _super_twisting(c: Any, p: np.ndarray, s: np.ndarray) -> Constants:
    m = int(c.n_joints)
    if super_twisting.P_HEADER != 3:
        raise ConfigError("super_twisting.P_HEADER", super_twisting.P_HEADER, "3")
    _length("super_twisting", p, 3 + 2 * m * m + 3 * m)
    return {}


@register_c_port("adaptive_smc")
def _adaptive_smc(c: Any, p: np.ndarray, s: np.ndarray) -> Constants:
    m = int(c.n_joints)
    if adaptive_smc.P_HEADER != 4:
        raise ConfigError("adaptive_smc.P_HEADER", adaptive_smc.P_HEADER, "4")
    _length("adaptive_smc", p, 4 + 2 * m * m + 4 * m)
    return {}


@register_c_port("terminal_smc")
def _terminal_smc(c: Any, p: np.ndarray, s: np.ndarray) -> Constants:
    _length("terminal_smc", p, 5 + 2 * int(c.n_joints))  # [m, r, 2-r, 1/r, phi, beta, K]
    return {}


# --------------------------------------------------------------------------------------
# the laws with offset tables
# --------------------------------------------------------------------------------------
@register_c_port("rbf_smc")
def _rbf_smc(c: Any, p: np.ndarray, s: np.ndarray) -> Constants:
    m = int(c.n_joints)
    slots = {k: getattr(rbf_smc, k) for k in ("RP_M", "RP_L", "RP_TS", "RP_PHI", "RP_MOD")}
    if rbf_smc.RP_HEADER != 5:
        raise ConfigError("rbf_smc.RP_HEADER", rbf_smc.RP_HEADER, "5")
    po = _named("RBF_O_", ("G", "KD", "K", "GAM", "SIG", "LOW", "DZ", "END"),
                _call(rbf_smc.rbf_p_offsets, m))
    _length("rbf_smc", p, po["RBF_O_END"])
    _length("rbf_smc", s, int(c.state_layout().size))
    return {**slots, **po}


@register_c_port("fel")
def _fel(c: Any, p: np.ndarray, s: np.ndarray) -> Constants:
    m = int(c.n_joints)
    if fel.P_HEADER != 6:
        raise ConfigError("fel.P_HEADER", fel.P_HEADER, "6")
    off = _named("FEL_", ("LAM", "KD", "U", "ZM", "P_END", "WZ", "WY", "IN", "Y", "D",
                          "S_END"), _call(fel.fel_offsets, m, int(p[1]), int(p[2])))
    _length("fel", p, off["FEL_P_END"])
    _length("fel", s, off["FEL_S_END"])
    return off


@register_c_port("slotine_li")
def _slotine_li(c: Any, p: np.ndarray, s: np.ndarray) -> Constants:
    m = int(c.n_joints)
    nt = int(p[1])
    if slotine_li.P_HEADER != 5:
        raise ConfigError("slotine_li.P_HEADER", slotine_li.P_HEADER, "5")
    if m != 2 or nt != len(slotine_li.TWO_LINK_THETA):
        raise ConfigError("slotine_li.model", getattr(c, "model", None),
                          "None (the analytic two-link regressor): export to C needs a "
                          "closed-form model")
    off = _named("SL_", ("LAM", "KD", "GAM", "LO", "HI", "P_END", "TH", "Y", "S", "VR",
                         "AR", "S_END"), _call(slotine_li.sl_offsets, m, nt))
    _length("slotine_li", p, off["SL_P_END"])
    _length("slotine_li", s, off["SL_S_END"])
    return {**off, "SL_NT": nt}
