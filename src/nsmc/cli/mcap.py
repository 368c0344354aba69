"""``nsmc mcap``: a saved run as MCAP (:mod:`nsmc.deploy.mcap_log`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..deploy.mcap_log import DESCRIPTION, write_mcap
from ..errors import ConfigError


def register(sub: Any) -> None:
    p = sub.add_parser("mcap", help="convert a saved run (runs/NAME.npz) to MCAP for "
                       "Foxglove Studio and other MCAP tools",
                       description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="a saved result: runs/NAME.npz of nsmc run, reproduce or serve")
    p.add_argument("--out", required=True, help="the MCAP file to write")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    from ..sim import SimulationResult

    src = Path(args.run)
    if not src.is_file():
        raise ConfigError("run", str(src), "a saved result file (runs/NAME.npz)")
    result = SimulationResult.load(src)
    out = write_mcap(result, args.out)
    print(f"nsmc mcap: wrote {out} ({result.t.size} samples)")
    return 0
