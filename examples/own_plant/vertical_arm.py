"""A user's own plant: a two-link arm in a vertical plane, written outside nsmc.

Point masses at the link tips, viscous friction at the joints, gravity along -y.
Configs use it with ``[plant] python = "vertical_arm.py:VerticalArm"``; the keys
``m1``, ``m2``, ``l1``, ``l2``, ``viscous``, ``tau_max`` of that section are passed
to the constructor.
"""

from __future__ import annotations

import numpy as np

from nsmc.plants import PlantBase

G = 9.81  # m/s^2


class VerticalArm(PlantBase):
    """Two links of lengths l1, l2 (m) with point masses m1, m2 (kg) at their tips."""

    def __init__(self, m1=1.0, m2=0.8, l1=0.4, l2=0.3, viscous=0.2, tau_max=(30.0, 12.0),
                 payload=0.0):
        self.m1, self.m2, self.l1, self.l2 = float(m1), float(m2), float(l1), float(l2)
        self.viscous = float(viscous)  # N m s/rad
        self.payload = float(payload)  # kg at the tip
        self.n_joints = 2
        self.tau_max = np.broadcast_to(np.asarray(tau_max, dtype=float), (2,)).copy()
        self.joint_names = ("shoulder", "elbow")

    def _masses(self):
        return self.m1, self.m2 + self.payload

    def mass_matrix(self, q):
        m1, m2 = self._masses()
        c2 = np.cos(q[1])
        m22 = m2 * self.l2**2
        m12 = m22 + m2 * self.l1 * self.l2 * c2
        m11 = (m1 + m2) * self.l1**2 + m22 + 2 * m2 * self.l1 * self.l2 * c2
        return np.array([[m11, m12], [m12, m22]])

    def bias(self, q, dq):
        m1, m2 = self._masses()
        s2 = np.sin(q[1])
        hc = m2 * self.l1 * self.l2 * s2
        coriolis = np.array([-hc * (2 * dq[0] * dq[1] + dq[1] ** 2), hc * dq[0] ** 2])
        g2 = m2 * G * self.l2 * np.cos(q[0] + q[1])
        gravity = np.array([(m1 + m2) * G * self.l1 * np.cos(q[0]) + g2, g2])
        return coriolis + gravity + self.friction(dq)

    def friction(self, dq):
        """Viscous joint friction, N m."""
        return self.viscous * np.asarray(dq, dtype=float)

    def forward_dynamics(self, q, dq, tau):
        return np.linalg.solve(self.mass_matrix(q), np.asarray(tau, float) - self.bias(q, dq))

    def nominal_copy(self, scale=1.0):
        """The controller's own model: masses and friction x scale."""
        return VerticalArm(self.m1 * scale, self.m2 * scale, self.l1, self.l2,
                           self.viscous * scale, self.tau_max, self.payload * scale)

    def changed(self, payload=0.0, friction_scale=1.0):
        """The arm with ``payload`` kg more at the tip and its friction x friction_scale."""
        return VerticalArm(self.m1, self.m2, self.l1, self.l2, self.viscous * friction_scale,
                           self.tau_max, self.payload + payload)
