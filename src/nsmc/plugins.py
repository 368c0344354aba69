"""A user's own code (plants, controllers, arms, suite scenarios) for every command.

Three ways in, all resolved here with the same one-line errors:

* in a config, ``[plant] python = "myarm.py:VerticalArm"`` (the plant) and
  ``[controller] python = "mylaw.py:MyLaw"`` (a registered controller class), the file
  relative to the config's folder; ``"package.module:Name"`` for an importable module;
* on the command line, ``nsmc --plugin my_registrations.py COMMAND ...``: the module is
  imported before the command is parsed, so what it registers (``register_arm``,
  ``register_controller``, ``register_preset``, ``register_suite_condition``,
  ``register_plant_kind``, metrics, figures) is known to the command;
* an installed package's entry point in the group ``nsmc.plugins``, imported by every
  ``nsmc`` command.

A module given by its file is imported once per process under a name derived from its
resolved path (``nsmc_user.<stem>_<digest>``), so loading it twice gives the same
classes. The modules loaded with ``--plugin`` are also listed in the environment
variable ``NSMC_PLUGINS`` (paths joined by ``os.pathsep``), from which worker
processes of a command that runs on Dask load them too (:func:`load_from_environment`).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import sys
from importlib import metadata
from pathlib import Path
from types import ModuleType
from typing import Any

from .errors import ConfigError

ENV_VAR = "NSMC_PLUGINS"
ENTRY_POINT_GROUP = "nsmc.plugins"
_FORM = "'file.py:Name' or 'package.module:Name'"


def _error_text(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {lines[0] if lines else ''}".rstrip(": ")


def load_module(spec: str, field: str, base: Path | str = ".") -> ModuleType:
    """Import the module ``spec``: a ``.py`` file (relative to ``base``) or a dotted
    module name.

    Raises
    ------
    ConfigError
        ``field`` named, if the file does not exist, the module cannot be found, or
        importing it raises (the exception's first line is in the message).
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(field, spec, f"a Python file or module: {_FORM}")
    if spec.endswith(".py") or os.sep in spec or "/" in spec:
        path = Path(spec)
        path = (Path(base) / path if not path.is_absolute() else path).resolve()
        if not path.is_file():
            raise ConfigError(field, str(path), "an existing Python file")
        digest = hashlib.sha256(str(path).encode()).hexdigest()[:10]
        name = f"nsmc_user.{_identifier(path.stem)}_{digest}"
        if name in sys.modules:
            return sys.modules[name]
        loader_spec = importlib.util.spec_from_file_location(name, path)
        if loader_spec is None or loader_spec.loader is None:
            raise ConfigError(field, str(path), "a Python source file")
        module = importlib.util.module_from_spec(loader_spec)
        sys.modules.setdefault("nsmc_user", ModuleType("nsmc_user"))
        sys.modules[name] = module  # before running it: dataclasses and pickle look it up
        try:
            loader_spec.loader.exec_module(module)
        except Exception as exc:
            del sys.modules[name]
            raise ConfigError(field, str(path),
                              f"a module that imports without error ({_error_text(exc)})"
                              ) from None
        return module
    try:
        return importlib.import_module(spec)
    except ModuleNotFoundError as exc:
        if exc.name and spec.startswith(exc.name):
            raise ConfigError(field, spec, f"an importable module or a .py file ({_FORM})"
                              ) from None
        raise ConfigError(field, spec, f"a module that imports without error "
                                       f"({_error_text(exc)})") from None
    except Exception as exc:
        raise ConfigError(field, spec, f"a module that imports without error "
                                       f"({_error_text(exc)})") from None


def _identifier(stem: str) -> str:
    out = "".join(c if c.isalnum() or c == "_" else "_" for c in stem)
    return out if out and not out[0].isdigit() else f"m_{out}"


def load_object(spec: str, field: str, base: Path | str = ".") -> Any:
    """The object ``Name`` of ``"file.py:Name"`` or ``"package.module:Name"`` (a dotted
    ``Name`` reads attributes of attributes).

    Raises
    ------
    ConfigError
        ``field`` named, for a spec without ``:Name``, a module that cannot be imported
        (:func:`load_module`) or a name the module does not define.
    """
    if not isinstance(spec, str) or spec.count(":") != 1 or not spec.partition(":")[2]:
        raise ConfigError(field, spec, _FORM)
    where, _, attr = spec.partition(":")
    module = load_module(where, field, base)
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            public = sorted(n for n in vars(module) if not n.startswith("_"))
            raise ConfigError(field, spec, f"a name defined in {where} "
                                           f"(it has: {', '.join(public) or 'nothing'})")
        obj = getattr(obj, part)
    return obj


def load_plugins(specs: list[str], field: str = "--plugin") -> list[ModuleType]:
    """Import every module of ``specs`` (files or dotted names), and add the files to
    ``NSMC_PLUGINS`` so that worker processes started afterwards load them too."""
    modules = [load_module(s, field) for s in specs]
    listed = [p for p in os.environ.get(ENV_VAR, "").split(os.pathsep) if p]
    for s in specs:
        entry = str(Path(s).resolve()) if s.endswith(".py") else s
        if entry not in listed:
            listed.append(entry)
    if listed:
        os.environ[ENV_VAR] = os.pathsep.join(listed)
    return modules


def load_from_environment() -> list[ModuleType]:
    """Import the modules listed in ``NSMC_PLUGINS`` (in a worker process: the parent's
    ``--plugin`` modules); a no-op for modules already imported."""
    specs = [p for p in os.environ.get(ENV_VAR, "").split(os.pathsep) if p]
    return [load_module(s, ENV_VAR) for s in specs]


def load_entry_points() -> list[str]:
    """Import the modules of the installed entry points of the group ``nsmc.plugins``;
    their names."""
    names = []
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            ep.load()
        except Exception as exc:
            raise ConfigError(f"entry point {ENTRY_POINT_GROUP}:{ep.name}", ep.value,
                              f"a module that imports without error ({_error_text(exc)})"
                              ) from None
        names.append(ep.name)
    return names
