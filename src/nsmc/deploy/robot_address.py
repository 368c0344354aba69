"""The robot named by ``--robot``: ``HOST:PORT`` (the UDP bridge, e.g. ``nsmc
robot-sim``) or ``franka://HOST`` (a Franka arm through libfranka)."""

from __future__ import annotations

from typing import Any

from ..errors import ConfigError
from .franka import parse_host
from .interface import RobotInterface
from .udp_bridge import UdpRobot, parse_address

ALLOWED = ("HOST:PORT of a robot on the UDP bridge (e.g. 127.0.0.1:5005) or franka://HOST "
           "(a Franka arm through libfranka)")


def open_robot(field_name: str, text: str, n_joints: int, *, tau_max: Any = None,
               bind: tuple[str, int] = ("127.0.0.1", 0),
               start_pose: Any = None) -> RobotInterface:
    """The robot at ``text`` (not yet connected); ConfigError naming ``field_name`` for
    an address of neither form. ``start_pose`` (rad): a robot that can move itself
    there before the run does (a Franka arm; ``--move-to-start``); for the UDP bridge
    it is an error (its robot starts where its config says)."""
    host = parse_host(field_name, text)
    if host is not None:
        from .franka import FrankaRobot

        return FrankaRobot(host, n_joints, tau_max=tau_max, start_pose=start_pose)
    if start_pose is not None:
        raise ConfigError("--move-to-start", True, "only with --robot franka://HOST (the "
                                                   "UDP robot starts at its config's state)")
    try:
        address = parse_address(field_name, text)
    except ConfigError:
        raise ConfigError(field_name, text, ALLOWED) from None
    return UdpRobot(address, n_joints, bind=bind)
