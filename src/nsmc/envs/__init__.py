"""Gymnasium environments (the optional extra ``nsmc[gym]``).

Importing this package registers ``nsmc/Tracking-v0``
(:class:`~nsmc.envs.tracking.TrackingEnv`)::

    import gymnasium as gym
    import nsmc.envs  # noqa: F401  (or gym.make("nsmc.envs:nsmc/Tracking-v0", ...))

    env = gym.make("nsmc/Tracking-v0", arm="paper", scenario="nominal", action="residual")
"""

from __future__ import annotations

try:
    import gymnasium
except ModuleNotFoundError as exc:  # pragma: no cover - the extra is not installed
    raise ModuleNotFoundError("nsmc.envs needs gymnasium: pip install 'nsmc[gym]'",
                              name=exc.name) from None

from .tracking import ACTIONS, TrackingEnv

ENV_ID = "nsmc/Tracking-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="nsmc.envs.tracking:TrackingEnv")

__all__ = ["ACTIONS", "ENV_ID", "TrackingEnv"]
