"""``nsmc identify CONFIG.toml --out ident.json`` and ``nsmc check CONFIG.toml``.

``identify`` runs the identification experiment on the config's plant (simulated,
under its [sim] sensors), on a robot (``--robot HOST:PORT``: an ``nsmc robot-sim`` or
any robot behind the UDP bridge; ``--robot franka://HOST``: a Franka arm through
libfranka), or reads the same quantities off the plant's model
(``--from-model``), prints a per-joint summary and writes the JSON that
``[controller] identification = "ident.json"`` and ``build_controller(...,
identification=)`` read.

``check`` says, before a run, whether the task is feasible (the reference's
inverse-dynamics peak per joint against the torque limits; it needs the plant's model)
and whether the sample time suits the arm's loop: the sampled loop gain per sample,
slope b_max Ts, of a rule's feedback slope sized from the torque limits alone (0.4
tau_max per rad/s, the recommended NSMC's h'(0) G_v K), against the stability bound 2
and the rules' target :data:`~nsmc.controllers.sizing.LOOP_GAIN`, and the torque ripple
the sensor noise makes through that slope. ``nsmc run`` prints the same warnings.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from .format import HelpFormatter


def _scenario(path: str) -> Any:
    from ..scenario.config import load_config

    return load_config(path)


def _identify_main(args: argparse.Namespace) -> int:
    from ..identify import IdentificationError

    try:
        return _identify(args)
    except IdentificationError as exc:  # the arm left the envelope: say where, no trace
        print(f"nsmc identify: {exc}", file=sys.stderr)
        return 1


def _identify(args: argparse.Namespace) -> int:
    from ..identify import ExperimentSettings, from_model, identify, identify_robot

    sc = _scenario(args.config)
    plant, ref = sc.plant, sc.reference
    Ts = sc.options.Ts
    settings = ExperimentSettings(poses=args.poses, seed=args.seed)
    if args.from_model and args.robot:
        raise ConfigError("--from-model", True, "not with --robot (a robot has no model here)")
    if args.from_model:
        ident = from_model(plant, ref, Ts, poses=args.poses, options=sc.options)
    elif args.robot:
        from ..deploy.robot_address import open_robot

        start = (np.asarray(ref.evaluate(np.zeros(1))[0], float)[0] if args.move_to_start
                 else None)
        robot = open_robot("--robot", args.robot, int(plant.n_joints),
                           tau_max=getattr(plant, "tau_max", None), start_pose=start)
        period = getattr(robot, "period", None)
        if period is not None and abs(Ts - float(period)) > 1e-9 * Ts:
            raise ConfigError("sim.Ts", Ts, f"{float(period):g} s (the robot's period)")
        ident = identify_robot(robot, ref, Ts=Ts, tau_max=plant.tau_max, settings=settings,
                               timeout=args.timeout,
                               joint_names=getattr(plant, "joint_names", ()))
    else:
        opts = replace(sc.options, disturbance=None, change_time=None, change_plant=None)
        ident = identify(plant, ref, Ts=Ts, options=opts, settings=settings)
    out = Path(args.out)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    ident.save(out)
    if not args.quiet:
        print("\n".join(ident.summary()))
    print(f"nsmc identify: wrote {out}", file=sys.stderr)
    return 0


def register(sub: Any) -> None:
    p = sub.add_parser("identify", help="measure what sizing needs of an arm (or read it "
                       "off its model)", description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("config", help="the scenario config (its plant, reference, [sim])")
    p.add_argument("--out", default="ident.json", help="the identification JSON to write "
                   "(default %(default)s)")
    p.add_argument("--robot", metavar="ADDRESS", default=None,
                   help="run the experiment on this robot: HOST:PORT (UDP bridge, e.g. nsmc "
                        "robot-sim) or franka://HOST (a Franka arm through libfranka)")
    p.add_argument("--move-to-start", action="store_true",
                   help="with --robot franka://HOST: first move the arm to the reference's "
                        "start pose (the robot's joint-position interface, 0.3 rad/s peak)")
    p.add_argument("--from-model", action="store_true",
                   help="read the quantities off the plant's model instead (exact)")
    p.add_argument("--poses", type=int, default=5, help="poses of the reference to identify "
                   "at (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the excitation "
                   "(default %(default)s)")
    p.add_argument("--timeout", type=float, default=1.0, help="with --robot: seconds to "
                   "wait for a state (default %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no summary")
    p.set_defaults(func=_identify_main)
