"""Plants the controller tests share (imported by test modules, not collected)."""

from __future__ import annotations

import numpy as np

from nsmc.plants import PlantBase


class DoubleIntegrator(PlantBase):
    """J q'' = tau (one joint, no friction, unlimited torque)."""

    def __init__(self, inertia: float = 1.0) -> None:
        self.inertia = float(inertia)
        self.n_joints = 1
        self.tau_max = np.array([1e9])

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return tau / self.inertia
