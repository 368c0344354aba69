"""``nsmc robot-sim``: a config's plant as a real-time robot on UDP
(:mod:`nsmc.deploy.robot_sim`)."""

from __future__ import annotations

import argparse
import signal
from pathlib import Path
from typing import Any

from ..deploy.robot_sim import DESCRIPTION, RobotOptions, run_robot
from ..deploy.udp_bridge import parse_address
from ..errors import ConfigError
from ..scenario.config import load_config


def register(sub: Any) -> None:
    p = sub.add_parser("robot-sim", help="run a config's plant as a real-time robot on UDP",
                       description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", help="scenario config (TOML): plant, reference, [sim], [run]")
    p.add_argument("--listen", required=True, help="HOST:PORT to listen on (UDP)")
    p.add_argument("--duration", type=float, default=None,
                   help="robot time to run, s (default the config's run.duration)")
    p.add_argument("--out", default=None,
                   help="output folder (default results/<config name>/robot/)")
    p.add_argument("--brake-after", type=int, default=RobotOptions.brake_after,
                   help="missed periods in a row before braking (default %(default)s)")
    p.add_argument("--hold-after-brake", type=float, default=RobotOptions.hold_after_brake,
                   help="robot time to keep running once braked, s (default %(default)s)")
    p.add_argument("--wait", type=float, default=RobotOptions.wait,
                   help="wall time to wait for a controller, s (default %(default)s)")
    p.set_defaults(func=_main)


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _main(args: argparse.Namespace) -> int:
    listen = parse_address("--listen", args.listen)
    options = RobotOptions(brake_after=args.brake_after,
                           hold_after_brake=args.hold_after_brake, wait=args.wait)
    sc = load_config(args.config)
    duration = sc.duration if args.duration is None else args.duration
    out = Path(args.out) if args.out else Path("results") / sc.name / "robot"
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", str(out), "a folder")
    def ready(address: tuple[str, int]) -> None:
        print(f"nsmc robot-sim: listening on {address[0]}:{address[1]}", flush=True)

    def contact(address: tuple[str, int]) -> None:
        print(f"nsmc robot-sim: controller at {address[0]}:{address[1]}, running", flush=True)

    previous = signal.signal(signal.SIGTERM, _interrupt)  # stop cleanly, keep the log
    try:
        stats = run_robot(sc, listen, duration, out, options, on_ready=ready,
                          on_contact=contact)
    finally:
        signal.signal(signal.SIGTERM, previous)
    rtt = stats["rtt_us"]["p99"]
    print(f"nsmc robot-sim: stopped: {stats['stop_reason']}; {stats['periods']} periods, "
          f"{stats['missed_periods']} missed, {stats['late_commands']} late, p99 round trip "
          f"{'n/a' if rtt is None else f'{rtt:.0f} us'}; wrote {out}/", flush=True)
    return 0 if stats["clean"] else 1
