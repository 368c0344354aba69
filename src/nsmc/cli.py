"""The ``nsmc`` command: parse, call the library, print.

Each subcommand lives in its own module exposing ``register(subparsers)``, which adds
a parser whose ``func(args) -> int`` runs it. Bad input (a ConfigError or an argparse
error) prints one line and exits with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import NoReturn

from . import __version__
from .errors import ConfigError
from .identify.experiment import IdentificationError

# modules providing register(subparsers)
COMMANDS = [
    "nsmc.experiments.reproduce",
    "nsmc.experiments.run_config",
    "nsmc.experiments.open_points",
    "nsmc.experiments.sweep",
    "nsmc.experiments.table",
    "nsmc.experiments.any_arm_command",
    "nsmc.experiments.any_arm_study",
    "nsmc.experiments.claims_study",
    "nsmc.experiments.suite",
    "nsmc.identify.cli",
    "nsmc.deploy.export_cli",
    "nsmc.deploy.robot_sim",
    "nsmc.deploy.serve",
    "nsmc.deploy.mcap_log",
    "nsmc.deploy.franka",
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


def main(argv: list[str] | None = None) -> int:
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


if __name__ == "__main__":
    sys.exit(main())
