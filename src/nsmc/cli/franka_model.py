"""``nsmc franka-model``: franky-sim's FR3 as a MuJoCo plant (:mod:`nsmc.deploy.franka`)."""

from __future__ import annotations

from typing import Any

from ..deploy.franka import write_sim_model


def register(sub: Any) -> None:
    p = sub.add_parser("franka-model", help="write franky-sim's FR3 as a gravity-free 7-joint "
                       "MuJoCo plant (the arm as libfranka's torque interface shows it)",
                       description="Write the FR3 model of franky-sim (its inertias, "
                       "armature, damping and dry friction) as a 7-joint MuJoCo plant: gravity "
                       "off (the robot compensates it), the hand's fingers welded, meshes and "
                       "actuators dropped.")
    p.add_argument("--out", required=True, help="the MJCF file to write (for [plant] kind = "
                                                "\"mujoco\", xml = ...)")
    p.set_defaults(func=_model_main)


def _model_main(args: Any) -> int:
    path = write_sim_model(args.out)
    print(f"nsmc franka-model: wrote {path}")
    return 0
