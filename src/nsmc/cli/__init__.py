"""The ``nsmc`` command: parse, call the library, print.

Each subcommand lives in its own module of this package (:data:`COMMANDS`) exposing
``register(subparsers)``, which adds a parser whose ``func(args) -> int`` runs it: the
command's arguments, checked, and a call into the library. Bad input (a ConfigError or an argparse
error) prints one line and exits with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import NoReturn

from .. import __version__
from ..errors import ConfigError
from ..identify.experiment import IdentificationError
from ..plugins import load_entry_points, load_plugins

# modules providing register(subparsers)
COMMANDS = [
    "nsmc.cli.reproduce",
    "nsmc.cli.run",
    "nsmc.cli.study",
    "nsmc.cli.sweep",
    "nsmc.cli.table",
    "nsmc.cli.any_arm",
    "nsmc.cli.any_arm_study",
    "nsmc.cli.claims_study",
    "nsmc.cli.suite",
    "nsmc.cli.check_plant",
    "nsmc.cli.identify",
    "nsmc.cli.check",
    "nsmc.cli.export_c",
    "nsmc.cli.robot_sim",
    "nsmc.cli.serve",
    "nsmc.cli.mcap",
    "nsmc.cli.franka_model",
]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="nsmc",
        description="Neuro sliding mode control of robot manipulators "
                    "(Ertugrul & Kaynak, Mechatronics 2000).",
    )
    parser.add_argument("--version", action="version", version=f"nsmc {__version__}")
    parser.add_argument("--plugin", metavar="FILE.py|MODULE", action="append", default=[],
                        help="import this module first (repeatable): the plants, arms, "
                             "controllers, scenarios, metrics and figures it registers are "
                             "known to the command (docs/guide/own_plant.md)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue  # command not part of this build
            raise
        module.register(sub)
    return parser


def _plugin_arguments(argv: list[str]) -> list[str]:
    """The ``--plugin`` values given before the command (they must be imported before
    the command's parser lists the registered names)."""
    out, i = [], 0
    while i < len(argv) and argv[i].startswith("-"):
        a = argv[i]
        if a == "--plugin" and i + 1 < len(argv):
            out.append(argv[i + 1])
            i += 2
            continue
        if a.startswith("--plugin="):
            out.append(a.partition("=")[2])
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        load_entry_points()
        load_plugins(_plugin_arguments(argv))
    except ConfigError as exc:
        print(f"nsmc: error: {exc}", file=sys.stderr)
        return 2
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f"nsmc: error: {exc}", file=sys.stderr)
        return 2
    except IdentificationError as exc:  # the arm left the experiment's envelope
        print(f"nsmc: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:  # an output folder not writable, a path through a file, ...
        where = exc.filename if exc.filename is not None else ""
        print(f"nsmc: error: {where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("nsmc: interrupted", file=sys.stderr)
        return 130

