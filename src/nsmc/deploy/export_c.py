"""Export a controller to plain C99, and load the export back through ctypes.

:func:`export_c` writes ``nsmc_controller.h`` and ``nsmc_controller.c``: no allocation,
no global that is not const, only ``<math.h>``; the hyperparameters (the controller's
compiled vector ``params_``) and the initial learned state (from the seed, or from a
state file saved by :meth:`nsmc.controllers.Controller.save_state` for a warm start)
are ``static const double`` arrays. The interface::

    #define NSMC_N_JOINTS   /* m */
    #define NSMC_STATE_SIZE /* doubles of learned state + scratch */
    void nsmc_reset(double *state);   /* initial learned state, as exported */
    void nsmc_step(double *state, double t, const double *q, const double *dq,
                   const double *qd, const double *dqd, const double *ddqd, double *tau);

``state`` is the controller's own state vector (``Controller.state_``, learned blocks
then scratch) followed by the diagnostics of the last step (``NSMC_DIAG_OFFSET``,
``NSMC_DIAG_SIZE``: S, U_eq, U_c, G, K as in :mod:`nsmc.controllers.base`). The step
is a faithful port of the compiled kernel (:mod:`nsmc.deploy.c_ports`): the same
floating-point operations in the same order, so it can agree bit for bit.

Options for a firmware loop (:mod:`nsmc.deploy.c_options`; none given: the export
above, unchanged): a prefix for the public names and files, a float build, a torque
clamp, a guard against non-finite inputs, and an example fixed-rate ``main.c``
(:func:`render_example`). The header states what the step does about each.

A model-based controller exports when its nominal model has a closed form, the
analytic two-link arm (its M(q) and h(q, q') are ported too); any other nominal model,
a controller stepped in Python or a kind without a port is a ConfigError.

:func:`load_compiled` compiles an export with ``cc -std=c99 -O2 -Wall -Wextra -Werror
-shared -fPIC ... -lm`` and wraps it as a :class:`CompiledController`.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import math
import os
import shutil
import subprocess
import textwrap
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..controllers import Controller
from ..controllers.base import n_diag
from ..controllers.registry import spec_of
from ..errors import ConfigError
from ..io import atomic_path, atomic_write_text, to_jsonable
from ..plants.two_link import FRICTION_MODELS, TwoLinkArm
from .c_options import (
    DEFAULT_PREFIX,
    STEP_BAD_INPUT,
    STEP_BAD_OUTPUT,
    STEP_OK,
    ExportOptions,
    as_real,
    export_options,
)
from .c_ports import C_PORTS

TEMPLATES = Path(__file__).parent / "c"
HEADER_NAME = "nsmc_controller.h"
SOURCE_NAME = "nsmc_controller.c"
EXAMPLE_NAME = "main.c"
#: the example loop's period for a controller without a sample time of its own (s)
DEFAULT_EXAMPLE_TS = 0.001
#: the flags the export is written for (and tested with)
CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC")
COMPILE_TIMEOUT_S = 300


class CompilerNotFound(ConfigError):
    """No C compiler by that name on PATH."""


# --------------------------------------------------------------------------------------
# what is exported
# --------------------------------------------------------------------------------------
def exportable_kinds() -> tuple[str, ...]:
    """Controller kinds with a C port."""
    return tuple(C_PORTS)


def _prepared(controller: Any, seed: int | None, state: Any) -> Controller:
    """A reset copy of ``controller`` (the given one is not touched), with the learned
    state of ``state`` (a Controller.save_state file or a mapping of blocks) if given."""
    if not isinstance(controller, Controller):
        raise ConfigError("controller", type(controller).__name__,
                          "an nsmc Controller with a C port")
    spec = spec_of(type(controller))
    if spec is None or type(controller).step is not Controller.step:
        raise ConfigError("controller", type(controller).__name__,
                          "a controller with a compiled step (this one steps in Python, "
                          "e.g. through a structure model): export to C needs a "
                          "closed-form model")
    if spec.kind not in C_PORTS:
        raise ConfigError("controller.kind", spec.kind,
                          f"a kind with a C export: {', '.join(exportable_kinds())}")
    c = controller.clone().reset(seed)
    if state is not None:
        _load_state(c, state)
    return c


def _load_state(c: Controller, state: Any) -> None:
    where = "state"
    try:
        if isinstance(state, Mapping):
            c.set_state(dict(state))
            return
        path = Path(state)
        where = str(path)
        if not path.is_file():
            raise ConfigError("state", where, "an existing learned state file (.npz, "
                                              "Controller.save_state)")
        c.load_state(path)
    except ConfigError as exc:
        if exc.field == "state":
            raise
        raise ConfigError("state", where, exc.allowed) from None  # named as the option
    except (ValueError, KeyError, OSError) as exc:  # another controller, shape, not npz
        raise ConfigError("state", where, f"a learned state of this controller "
                                          f"({type(c).__name__}): {exc}") from None


def _arm_vector(c: Controller) -> np.ndarray:
    """The nominal model's flat parameter vector, if it is the closed form the C port
    (c/arm.c.in) implements, slot for slot (ConfigError otherwise)."""
    nominal = getattr(c, "nominal", None)
    if not isinstance(nominal, TwoLinkArm):
        raise ConfigError(f"{c.name}.nominal", type(nominal).__name__,
                          "a closed-form nominal model (the analytic two-link arm, plant "
                          "kind two_link): export to C needs one")
    pr = nominal.params
    known = np.array([pr.p1, pr.p2, pr.p3, *pr.viscous, *pr.coulomb,
                      FRICTION_MODELS.index(pr.friction_model), pr.stiction_velocity,
                      pr.smooth_velocity, *pr.tau_max, pr.p4, float(pr.has_gravity),
                      *pr.gravity_coefficients()], dtype=float)
    p = np.asarray(nominal.p, dtype=float)
    n = known.size
    if p.size < n or not np.array_equal(p[:n], known) or np.any(p[n:] != 0.0):
        raise ConfigError(f"{c.name}.nominal", repr(nominal),
                          "a two-link arm whose terms the C port implements (inertia with "
                          "p4, viscous and Coulomb friction, gravity; no further terms)")
    return p


# --------------------------------------------------------------------------------------
# the C text
# --------------------------------------------------------------------------------------
def _literal(x: float) -> str:
    """A C double literal equal to ``x`` (repr round-trips; C99 parses it exactly)."""
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return repr(float(x))


def _array(name: str, values: np.ndarray, per_line: int = 4) -> str:
    vals = np.asarray(values, dtype=float).ravel()
    if np.any(np.isnan(vals)):
        raise ConfigError(name, "NaN", "finite numbers (or +-inf for no bound)")
    rows = [", ".join(_literal(v) for v in vals[i:i + per_line])
            for i in range(0, vals.size, per_line)]
    body = ",\n    ".join(rows)
    return f"static const double {name}[{vals.size}] = {{\n    {body}\n}};\n"


def _comment(text: str) -> str:
    return text.replace("*/", "* /")


def _policy(o: ExportOptions, has_ts: bool, uses_t: bool) -> str:
    """The header's statement of what the step does at its edges: t, the clamp, NaN."""
    P = o.macro
    lines = [" * t is used by this law (pass the time of the sample);" if uses_t else
             " * t is not used by this controller (it is in the interface for laws that "
             "would use it);"]
    lines.append(" * the rates and integrals of the law assume one call every Ts."
                 if has_ts else " * the law has no sample time of its own.")
    if o.tau_max is None:
        lines.append(" * tau is NOT clamped: it is the law's output as computed; limit it "
                     "before the\n * drives (or export with a clamp).")
    else:
        lim = ", ".join(_literal(v) for v in o.tau_max)
        lines.append(f" * tau is clamped ({P}_CLAMPED): tau[i] is limited to [-tau_max[i], "
                     f"tau_max[i]],\n * tau_max = ({lim}) N m, after the law; the learned "
                     "state and the diagnostics\n * are those of the unclamped law (as in "
                     "the simulator, where the plant saturates).")
    if o.guard:
        lines.append(
            f" * Non-finite input (NaN or inf in t, q, dq, qd, dqd or ddqd): tau is all "
            f"zeros, the\n * state is not touched (the learned weights survive a bad "
            f"sample), and the step\n * returns {P}_STEP_BAD_INPUT. Zero torque, not the "
            f"last torque, because a held\n * torque keeps pushing an arm whose "
            f"position is no longer known; the caller\n * decides (brake, hold, "
            f"stop). If the law's output is not finite (a learned state\n * that "
            f"diverged), tau is all zeros and the step returns {P}_STEP_BAD_OUTPUT; "
            f"the\n * state has then advanced: {o.prefix}_reset it. Otherwise "
            f"{P}_STEP_OK (0).")
    else:
        lines.append(" * No check of the inputs: a NaN or inf input propagates into tau "
                     "and into the\n * learned state, if any, which then stays corrupted "
                     f"until {o.prefix}_reset (or\n * export with the NaN guard).")
    return "\n".join(lines) + "\n"


def _guarded(o: ExportOptions) -> str:
    """The C of the clamp and the guard around the ported step."""
    r = o.real
    text = ""
    if o.guard:
        text += f"""
static int nsmc_finite(const {r} *x)
{{
    for (int i = 0; i < NSMC_N_JOINTS; i++) {{
        if (!isfinite(x[i])) {{
            return 0;
        }}
    }}
    return 1;
}}
"""
    return text


def _check_float_range(arrays: Mapping[str, np.ndarray | None]) -> None:
    """A float export cannot hold a finite number beyond float's range (ConfigError)."""
    big = float(np.finfo(np.float32).max)
    for name, a in arrays.items():
        if a is None:
            continue
        v = np.asarray(a, dtype=float)
        out = np.isfinite(v) & (np.abs(v) > big)
        if np.any(out):
            raise ConfigError(f"real ({name})", float(v[out][0]),
                              f"values within float's range (+-{big:.4g}) for a float "
                              f"export; export in double")


def render(controller: Any, *, seed: int | None = 0, state: Any = None,
           prefix: str = DEFAULT_PREFIX, real: str = "double", tau_max: Any = None,
           nan_guard: bool = False) -> tuple[str, str, dict[str, Any]]:
    """The header and source of the C export, and a description of the exported state
    (``kind``, ``n_joints``, ``state_size``, ``diag_offset``, ``learned`` blocks as
    name -> (offset, shape), the options). Parameters as :func:`export_c`."""
    c = _prepared(controller, seed, state)
    assert c.params_ is not None and c.state_ is not None
    spec = spec_of(type(c))
    assert spec is not None
    port = C_PORTS[spec.kind]
    p = np.asarray(c.params_, dtype=float)
    s0 = np.asarray(c.state_, dtype=float)
    consts = port.constants(c, p, s0)
    m = int(c.n_joints)
    o = export_options(m, prefix=prefix, real=real, tau_max=tau_max, nan_guard=nan_guard)
    P, pf, r = o.macro, o.prefix, o.real
    model = bool(c.needs_model)
    arm = _arm_vector(c) if model else None
    diag_offset = s0.size
    state_size = s0.size + n_diag(m)
    learned = {k: (o_, list(shp)) for k, (o_, shp) in c.state_layout().learned().items()}
    ts = getattr(c, "Ts", None)
    port_text = (TEMPLATES / port.template).read_text(encoding="utf-8")
    uses_t = "(void)t;" not in port_text  # every port so far discards t
    info = {"kind": spec.kind, "controller": type(c).__name__, "n_joints": m,
            "state_size": state_size, "diag_offset": diag_offset, "diag_size": n_diag(m),
            "learned": learned, "seed": seed, "warm_start": state is not None,
            "Ts": ts, "prefix": pf, "real": r, "guard": o.guard,
            "tau_max": None if o.tau_max is None else o.tau_max.tolist(),
            "header": o.header_name, "source": o.source_name}

    blocks = "\n".join(f" *   {k:<10s} offset {o_:5d}, shape {tuple(shp)}"
                       for k, (o_, shp) in learned.items()) or " *   (none)"
    params = "\n".join(" *   " + line for line in textwrap.wrap(
        _comment(json.dumps(to_jsonable(c.get_params()))), 84, break_on_hyphens=False))
    origin = "from the state file given" if state is not None else f"from seed {seed}"
    rate = (f" * Call {pf}_step once per sample, every Ts = {ts!r} s (the sample time "
            f"its\n * hyperparameters were built for).\n" if ts is not None else "")
    precision = ("" if r == "double" else
                 " * Built in float (single precision): every number and operation; see "
                 "docs/deployment.md\n * for its measured difference from the double "
                 "build.\n")
    guard_macros = (f"#define {P}_STEP_OK {STEP_OK}\n#define {P}_STEP_BAD_INPUT "
                    f"{STEP_BAD_INPUT}\n#define {P}_STEP_BAD_OUTPUT {STEP_BAD_OUTPUT}\n"
                    if o.guard else "")
    clamp_macro = f"#define {P}_CLAMPED 1\n" if o.tau_max is not None else ""
    header = f"""/* {o.header_name}: the {spec.kind} controller ({type(c).__name__}) of nsmc
 * {__version__}, exported to C99. Generated file: export again instead of editing it.
 *
 * {pf}_reset(state) writes the initial learned state ({origin});
 * {pf}_step(...) writes the torques tau (N m) for one sample from the time t (s), the
 * measured q (rad), dq (rad/s) and the reference qd (rad), dqd (rad/s), ddqd (rad/s^2),
 * each {P}_N_JOINTS numbers, and advances the learned state.
{rate}{precision} *
{_policy(o, ts is not None, uses_t)} *
 * state: {P}_STATE_SIZE numbers owned by the caller; learned blocks, scratch, then the
 * last step's diagnostics (S, U_eq, U_c, G, K) at {P}_DIAG_OFFSET. Learned blocks:
{blocks}
 *
 * Hyperparameters (JSON; null stands for a value that is not finite, e.g. inf):
{params}
 */
#ifndef {P}_CONTROLLER_H
#define {P}_CONTROLLER_H

#ifdef __cplusplus
extern "C" {{
#endif

#define {P}_N_JOINTS {m}
#define {P}_STATE_SIZE {state_size}
#define {P}_DIAG_OFFSET {diag_offset}
#define {P}_DIAG_SIZE {n_diag(m)}
{guard_macros}{clamp_macro}
typedef {r} {pf}_real;

void {pf}_reset({r} *state);
{o.step_type} {pf}_step({r} *state, {r} t, const {r} *q, const {r} *dq,
{' ' * (len(o.step_type) + len(pf) + 7)}const {r} *qd, const {r} *dqd, const {r} *ddqd, {r} *tau);

#ifdef __cplusplus
}}
#endif

#endif /* {P}_CONTROLLER_H */
"""
    defines = "".join(f"#define {k} {v}\n" for k, v in consts.items())
    aliases = ("" if P == "NSMC" else "/* the names the ports use */\n" + "".join(
        f"#define NSMC_{k} {P}_{k}\n" for k in ("N_JOINTS", "STATE_SIZE", "DIAG_OFFSET",
                                                 "DIAG_SIZE")))
    parts = [
        f"/* {o.source_name}: the {spec.kind} controller of nsmc {__version__} (see "
        f"{o.header_name}).\n * Generated file: export again instead of editing it. */\n",
        "#include <math.h>\n\n",
        f'#include "{o.header_name}"\n\n', aliases,
        f"#define NSMC_S0_SIZE {s0.size}\n", defines, "\n",
        "/* the compiled hyperparameters (Controller.params_) */\n", _array("NSMC_P", p), "\n",
        "/* the initial learned state and scratch (Controller.state_) */\n",
        _array("NSMC_S0", s0), "\n",
    ]
    if arm is not None:
        parts += ["/* the nominal model's parameters */\n", _array("NSMC_ARM_P", arm), "\n"]
    if o.tau_max is not None:
        parts += ["/* the torque clamp (N m) */\n", _array("NSMC_TAU_MAX", o.tau_max), "\n"]
    if r == "float":
        _check_float_range({"params_": p, "state_": s0, "nominal": arm,
                            "tau_max": o.tau_max})
    parts.append((TEMPLATES / "common.c.in").read_text(encoding="utf-8"))
    if arm is not None:
        parts += ["\n", (TEMPLATES / "arm.c.in").read_text(encoding="utf-8")]
    parts += ["\n", port_text]
    parts.append(_guarded(o))
    if arm is not None:
        model_terms = ("    double M_hat[NSMC_N_JOINTS * NSMC_N_JOINTS];\n"
                       "    double h_hat[NSMC_N_JOINTS];\n"
                       "    nsmc_arm_mass_matrix(NSMC_ARM_P, q, M_hat);\n"
                       "    nsmc_arm_bias(NSMC_ARM_P, q, dq, h_hat);\n")
        model_args = "M_hat, h_hat"
    else:
        model_terms = ""
        model_args = "(const double *)0, (const double *)0"
    pre = post = ""
    if o.guard:
        pre = ("    if (!isfinite(t) || !nsmc_finite(q) || !nsmc_finite(dq) || "
               "!nsmc_finite(qd)\n        || !nsmc_finite(dqd) || !nsmc_finite(ddqd)) {\n"
               "        for (int i = 0; i < NSMC_N_JOINTS; i++) {\n"
               "            tau[i] = 0.0;\n        }\n"
               f"        return {P}_STEP_BAD_INPUT;\n    }}\n")
        post += ("    if (!nsmc_finite(tau)) {\n"
                 "        for (int i = 0; i < NSMC_N_JOINTS; i++) {\n"
                 "            tau[i] = 0.0;\n        }\n"
                 f"        return {P}_STEP_BAD_OUTPUT;\n    }}\n")
    if o.tau_max is not None:
        post += ("    for (int i = 0; i < NSMC_N_JOINTS; i++) {\n"
                 "        if (tau[i] > NSMC_TAU_MAX[i]) {\n"
                 "            tau[i] = NSMC_TAU_MAX[i];\n"
                 "        } else if (tau[i] < -NSMC_TAU_MAX[i]) {\n"
                 "            tau[i] = -NSMC_TAU_MAX[i];\n        }\n    }\n")
    if o.guard:
        post += f"    return {P}_STEP_OK;\n"
    step_indent = " " * (len(o.step_type) + len(pf) + 7)
    parts.append(f"""
void {pf}_reset(double *state)
{{
    for (int i = 0; i < NSMC_S0_SIZE; i++) {{
        state[i] = NSMC_S0[i];
    }}
    for (int i = NSMC_S0_SIZE; i < NSMC_STATE_SIZE; i++) {{
        state[i] = 0.0;
    }}
}}

{o.step_type} {pf}_step(double *state, double t, const double *q, const double *dq,
{step_indent}const double *qd, const double *dqd, const double *ddqd, double *tau)
{{
{pre}{model_terms}    controller_step(NSMC_P, state, t, q, dq, qd, dqd, ddqd, {model_args}, tau,
                    state + NSMC_DIAG_OFFSET);
{post}}}
""")
    return header, as_real("".join(parts), r), info


def export_c(controller: Any, out_dir: str | os.PathLike, *, seed: int | None = 0,
             state: Any = None, prefix: str = DEFAULT_PREFIX, real: str = "double",
             tau_max: Any = None, nan_guard: bool = False,
             example: bool = False) -> tuple[Path, Path]:
    """Write ``out_dir/<prefix>_controller.h`` and ``out_dir/<prefix>_controller.c``
    (atomically; ``nsmc_controller.*`` by default).

    Parameters
    ----------
    controller : Controller
        A registered controller with a C port (:func:`exportable_kinds`); a copy is
        reset, the given one is not changed.
    out_dir : path-like
        Folder for the two files (created if missing).
    seed : int or None
        Seed of the initial learned state (e.g. NSMC's NN1 weights).
    state : path-like or mapping, optional
        A learned state saved by ``Controller.save_state`` (or its blocks by name): the
        exported initial state, for a warm start.
    prefix : str
        Prefix of the public names (``<prefix>_step``, ``<PREFIX>_N_JOINTS``, ...), so
        that several exports link into one program.
    real : {"double", "float"}
        The floating-point type of the whole export.
    tau_max : float or sequence of float, optional
        Clamp tau to [-tau_max, tau_max] per joint after the law (no clamp by default).
    nan_guard : bool
        A non-finite input gives zero torque, an untouched state and a status return
        (``<PREFIX>_STEP_BAD_INPUT``); the step then returns ``int``.
    example : bool
        Also write ``out_dir/main.c``, a fixed-rate loop around the export
        (:func:`render_example`).

    Returns
    -------
    (h_path, c_path)

    Raises
    ------
    ConfigError
        A controller without a C port, a nominal model without a closed form, a
        hyperparameter value the port does not implement, a state file that is not
        this controller's, or an option out of range (named).
    """
    header, source, info = render(controller, seed=seed, state=state, prefix=prefix,
                                  real=real, tau_max=tau_max, nan_guard=nan_guard)
    paths = write_export(out_dir, header, source, info)
    if example:
        atomic_write_text(Path(out_dir) / EXAMPLE_NAME, render_example(info))
    return paths


def write_export(out_dir: str | os.PathLike, header: str, source: str,
                 info: Mapping[str, Any] | None = None) -> tuple[Path, Path]:
    """Write a rendered export (:func:`render`) into ``out_dir``, atomically, under the
    names of its prefix (``info``; the default names without it)."""
    out = Path(out_dir)
    h_name = info["header"] if info else HEADER_NAME
    c_name = info["source"] if info else SOURCE_NAME
    return (atomic_write_text(out / h_name, header),
            atomic_write_text(out / c_name, source))


def render_example(info: Mapping[str, Any]) -> str:
    """``main.c``: a fixed-rate loop (``clock_nanosleep`` on ``CLOCK_MONOTONIC`` to
    absolute deadlines) stepping the export of ``info`` (:func:`render`) against a
    stand-in plant; see the file's own comment for what it does and prints."""
    ts = info.get("Ts") or DEFAULT_EXAMPLE_TS
    text = (TEMPLATES / "example_main.c.in").read_text(encoding="utf-8")
    for key, value in (("@HEADER@", info["header"]), ("@PREFIX@", info["prefix"]),
                       ("@MACRO@", str(info["prefix"]).upper()),
                       ("@PERIOD_NS@", str(int(round(float(ts) * 1e9)))),
                       ("@VERSION@", __version__)):
        text = text.replace(key, value)
    return text


# --------------------------------------------------------------------------------------
# compiled and loaded
# --------------------------------------------------------------------------------------
def find_compiler(cc: str = "cc") -> str:
    """The path of the C compiler ``cc`` (CompilerNotFound if it is not on PATH)."""
    path = shutil.which(cc)
    if path is None:
        raise CompilerNotFound("cc", cc, "a C compiler on PATH (e.g. gcc or clang) to "
                                         "compile the C export")
    return path


def compile_shared(c_path: str | os.PathLike, work_dir: str | os.PathLike, *,
                   cc: str = "cc") -> Path:
    """Compile an export into a shared library in ``work_dir`` (named by a digest of the
    sources, the compiler and the flags, so a changed export is never confused with a
    loaded one); returns its path."""
    exe = find_compiler(cc)
    c_path = Path(c_path)
    h_path = c_path.with_name(c_path.name.replace("_controller.c", "_controller.h"))
    digest = hashlib.sha256()
    for part in (c_path.read_bytes(), h_path.read_bytes(), exe.encode(),
                 " ".join(CFLAGS).encode()):
        digest.update(part)
    lib = Path(work_dir) / f"{c_path.stem}_{digest.hexdigest()[:16]}.so"
    if lib.is_file():
        return lib
    with atomic_path(lib, suffix=".so") as tmp:
        run = subprocess.run([exe, *CFLAGS, "-o", str(tmp), str(c_path), "-lm"],
                             capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S,
                             check=False)
        if run.returncode != 0:
            raise RuntimeError(f"{cc} failed on {c_path} (exit {run.returncode}):\n"
                               f"{run.stderr.strip()}")
    return lib


_DOUBLE_P = ctypes.c_void_p
_PTR_CACHE = 32


class CompiledController:
    """A compiled C export, stepped through ctypes.

    Attributes
    ----------
    n_joints : int
        m.
    state : ndarray, shape (NSMC_STATE_SIZE,)
        The C state vector (the memory the C step works on, not a copy): the
        controller's ``state_`` layout, then the diagnostics.
    info : dict
        What was exported (:func:`render`).
    """

    def __init__(self, library: str | os.PathLike, info: dict[str, Any]) -> None:
        self.library = Path(library)
        self.info = info
        self.n_joints = int(info["n_joints"])
        self._shape = (self.n_joints,)
        prefix = str(info.get("prefix", DEFAULT_PREFIX))
        single = info.get("real", "double") == "float"
        self.dtype = np.dtype(np.float32 if single else np.float64)
        lib = ctypes.CDLL(str(self.library))
        self._lib = lib  # keeps the library loaded
        self._c_step = getattr(lib, f"{prefix}_step")
        self._c_step.argtypes = (_DOUBLE_P, ctypes.c_float if single else ctypes.c_double,
                                 *([_DOUBLE_P] * 6))
        # with the NaN guard the step returns its status (the last one: self.status)
        self._c_step.restype = ctypes.c_int if info.get("guard") else None
        self.status: int | None = None
        self._c_reset = getattr(lib, f"{prefix}_reset")
        self._c_reset.argtypes = (_DOUBLE_P,)
        self._c_reset.restype = None
        self.state = np.zeros(int(info["state_size"]), dtype=self.dtype)
        self._sp = self.state.ctypes.data
        self._ptrs: dict[int, tuple[np.ndarray, int]] = {}
        self.reset()

    def reset(self) -> None:
        """The exported initial learned state (``nsmc_reset``)."""
        self._c_reset(self._sp)

    def _ptr(self, name: str, a: Any, writeable: bool = False) -> int:
        """The data address of ``a`` after checking it is m contiguous float64 numbers
        (ValueError naming it otherwise): the C step reads m doubles there."""
        if not (type(a) is np.ndarray and a.dtype == self.dtype and a.shape == self._shape
                and a.flags.c_contiguous and (a.flags.writeable or not writeable)):
            got = (f"shape {a.shape}, dtype {a.dtype}" if isinstance(a, np.ndarray)
                   else type(a).__name__)
            raise ValueError(f"CompiledController.step: {name} must be a contiguous "
                             f"{'writeable ' if writeable else ''}{self.dtype} array of "
                             f"{self.n_joints} numbers, got {got}")
        return int(a.ctypes.data)

    def _cached_ptr(self, name: str, a: Any, writeable: bool = False) -> int:
        # ``a.ctypes.data`` costs ~1.3 us: the address of an array checked once is kept
        # with a reference to it (so its buffer, whose size cannot change while
        # referenced, stays valid); dtype and shape are still checked on every call
        entry = self._ptrs.get(id(a))
        if entry is not None and entry[0] is a and a.dtype is self.dtype \
                and a.shape == self._shape:
            return entry[1]
        ptr = self._ptr(name, a, writeable)
        if len(self._ptrs) >= _PTR_CACHE:
            self._ptrs.clear()
        self._ptrs[id(a)] = (a, ptr)
        return ptr

    def step(self, t: float, q: np.ndarray, dq: np.ndarray, qd: np.ndarray,
             dqd: np.ndarray, ddqd: np.ndarray, tau_out: np.ndarray) -> np.ndarray:
        """Torques (N m) into ``tau_out`` for one sample, as ``Controller.step``; every
        array a contiguous float64 array of m numbers (ValueError naming one that is
        not; ``tau_out`` writeable; float32 for a float export). Returns ``tau_out``
        (and, with the NaN guard, sets :attr:`status` to the step's return). The
        arrays last passed are referenced until more than a few dozen others have
        been."""
        p = self._cached_ptr
        self.status = self._c_step(self._sp, t, p("q", q), p("dq", dq), p("qd", qd), p("dqd", dqd),
                     p("ddqd", ddqd), p("tau_out", tau_out, True))
        return tau_out

    def bind(self, q: np.ndarray, dq: np.ndarray, qd: np.ndarray, dqd: np.ndarray,
             ddqd: np.ndarray, tau_out: np.ndarray) -> Callable[[float], None]:
        """A step on these buffers, checked once: ``f(t)`` reads the current contents
        of the input arrays and writes ``tau_out`` (for a fixed-rate loop that fills
        preallocated buffers; the arrays are kept alive by ``f``)."""
        ptrs = (self._ptr("q", q), self._ptr("dq", dq), self._ptr("qd", qd),
                self._ptr("dqd", dqd), self._ptr("ddqd", ddqd),
                self._ptr("tau_out", tau_out, writeable=True))
        keep = (q, dq, qd, dqd, ddqd, tau_out, self)
        c_step, sp = self._c_step, self._sp
        pq, pdq, pqd, pdqd, pddqd, ptau = ptrs

        def step(t: float) -> None:
            c_step(sp, t, pq, pdq, pqd, pdqd, pddqd, ptau)

        step.buffers = keep  # type: ignore[attr-defined]
        return step

    def learned(self) -> dict[str, np.ndarray]:
        """Views of the learned blocks of :attr:`state`, by name."""
        out = {}
        for k, (o, shp) in self.info["learned"].items():
            size = int(np.prod(shp))
            out[k] = self.state[o:o + size].reshape(shp)
        return out

    @property
    def diagnostics_buffer(self) -> np.ndarray:
        """The last step's diagnostics (a view: S, U_eq, U_c, G, K)."""
        o = int(self.info["diag_offset"])
        return self.state[o:o + int(self.info["diag_size"])]


def load_compiled(controller: Any, work_dir: str | os.PathLike, *, seed: int | None = 0,
                  state: Any = None, cc: str = "cc", **options: Any) -> CompiledController:
    """Export ``controller`` into ``work_dir``, compile it with ``cc`` (flags
    :data:`CFLAGS`, ``-lm``) and load it.

    Writes only into ``work_dir`` (the two C files and the shared library). Raises
    CompilerNotFound (a ConfigError naming ``cc``) when there is no such compiler, and
    the ConfigErrors of :func:`export_c`. ``options``: ``prefix``, ``real``,
    ``tau_max``, ``nan_guard`` as for :func:`export_c`.
    """
    find_compiler(cc)
    header, source, info = render(controller, seed=seed, state=state, **options)
    _, c_path = write_export(work_dir, header, source, info)
    return CompiledController(compile_shared(c_path, work_dir, cc=cc), info)
