"""``nsmc serve``: a config's controller against a robot on UDP (:mod:`nsmc.deploy.serve`)."""

from __future__ import annotations

import argparse
import signal
from pathlib import Path
from typing import Any

import numpy as np

from ..deploy.robot_address import open_robot
from ..deploy.serve import (
    DESCRIPTION,
    DURATION_REACHED,
    ENGINES,
    ServeOptions,
    describe_stats,
    serve,
)
from ..deploy.udp_bridge import parse_address
from ..errors import ConfigError
from ..scenario.config import load_config


def register(sub: Any) -> None:
    p = sub.add_parser("serve", help="run a config's controller against a robot on UDP",
                       description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", help="scenario config (TOML): plant, controller, reference")
    p.add_argument("--robot", required=True,
                   help="the robot: HOST:PORT (UDP bridge) or franka://HOST (libfranka)")
    p.add_argument("--engine", choices=ENGINES, default="python",
                   help="the controller's step: Controller.step or the exported C step")
    p.add_argument("--duration", type=float, required=True, help="robot time to run, s")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--bind", default="127.0.0.1:0",
                   help="this side's HOST:PORT (default %(default)s: any free port)")
    p.add_argument("--watchdog", type=int, default=ServeOptions.watchdog_periods,
                   help="periods without a state before stopping (default %(default)s)")
    p.add_argument("--position-margin", type=float, default=ServeOptions.position_margin,
                   help="envelope: rad beyond the reference's range (default %(default)s)")
    p.add_argument("--velocity-limit", type=float, default=None,
                   help="envelope: |q'| bound, rad/s (default 2 x peak reference speed + 1)")
    p.add_argument("--connect-timeout", type=float, default=ServeOptions.connect_timeout,
                   help="wall time to wait for the robot, s (default %(default)s)")
    p.add_argument("--move-to-start", action="store_true",
                   help="franka://: first move the arm to the reference's start pose with "
                        "the robot's own joint-position interface (0.3 rad/s peak)")
    p.add_argument("--mcap", action="store_true",
                   help="also write the run as MCAP (runs/NAME.mcap; pip install nsmc[mcap])")
    p.set_defaults(func=_main)


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _main(args: argparse.Namespace) -> int:
    bind = parse_address("--bind", args.bind)
    options = ServeOptions(engine=args.engine, watchdog_periods=args.watchdog,
                           position_margin=args.position_margin,
                           velocity_limit=args.velocity_limit,
                           connect_timeout=args.connect_timeout, mcap=args.mcap)
    sc = load_config(args.config)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", str(out), "a folder")
    start = None
    if args.move_to_start:
        start = np.asarray(sc.reference.evaluate(np.zeros(1))[0], float)[0]
    robot = open_robot("--robot", args.robot, int(sc.plant.n_joints),
                       tau_max=getattr(sc.plant, "tau_max", None), bind=bind, start_pose=start)
    previous = signal.signal(signal.SIGTERM, _interrupt)  # stop cleanly, keep the log
    try:
        stats = serve(sc, robot, args.duration, out, options)
    except TimeoutError as exc:
        robot.close()
        print(f"nsmc serve: stopped: {exc}; wrote nothing", flush=True)
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(f"nsmc serve: stopped: {stats['stop_reason']}; {describe_stats(stats)}; "
          f"wrote {out}/", flush=True)
    return 0 if stats["stop_reason"] == DURATION_REACHED else 1
