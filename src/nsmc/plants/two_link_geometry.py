"""The paper's arm as a physical chain: link masses, centres of mass and inertias.

Only p1, p2, p3 are observable on the horizontal two-link arm; the rigid-body back ends
(Pinocchio, MuJoCo) need bodies. :func:`two_link_links` chooses one physical
realisation that reproduces p1..p3 exactly (the inverse of
:meth:`nsmc.plants.two_link.TwoLinkArmParams.from_physical`). Both
:mod:`nsmc.plants.robots` and :mod:`nsmc.plants.mujoco_plant` build on it, so it lives
apart from either.
"""

from __future__ import annotations

import math

from .two_link import Link, TwoLinkArmParams

__all__ = ["two_link_links"]


def two_link_links(params: TwoLinkArmParams | None = None) -> tuple[Link, Link]:
    """Masses, centres of mass and inertias that reproduce p1, p2, p3 exactly.

    With the inertias about the centres of mass,

        p1 = I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2),  p2 = I2 + m2 lc2^2,
        p3 = m2 l1 lc2.

    Only p1..p3 are observable on a horizontal arm, so one realisation is chosen:
    link 2's centre of mass at mid-link (lc2 = l2 / 2) when that leaves I2 > 0 and
    I1 + m1 lc1^2 > 0, otherwise at the geometric mean of the feasible interval
    p3 l1 / (p1 - p2) < lc2 < p2 l1 / p3 (non-empty exactly when M(q) is positive
    definite, p2 (p1 - p2) > p3^2); m2 = p3 / (l1 lc2). Link 1's centre of mass is at
    mid-link with m1 = m2 (capped so that I1 keeps at least half of I1 + m1 lc1^2).

    Parameters
    ----------
    params : TwoLinkArmParams, optional
        Default :meth:`TwoLinkArmParams.paper`. A tip payload is already in p1..p3.

    Returns
    -------
    link1, link2 : Link
        Mass (kg), length (m), centre-of-mass distance (m), inertia about the centre
        of mass (kg m^2).
    """
    pr = params if params is not None else TwoLinkArmParams.paper()
    p1, p2, p3, l1, l2 = pr.p1, pr.p2, pr.p3, pr.l1, pr.l2
    lo, hi = p3 * l1 / (p1 - p2), p2 * l1 / p3
    lc2 = 0.5 * l2 if lo < 0.5 * l2 < hi else math.sqrt(lo * hi)
    m2 = p3 / (l1 * lc2)
    I2 = p2 - m2 * lc2**2
    A = p1 - p2 - m2 * l1**2  # = I1 + m1 lc1^2
    lc1 = 0.5 * l1
    m1 = min(m2, 0.5 * A / lc1**2)
    I1 = A - m1 * lc1**2
    return Link(m1, l1, lc1, I1), Link(m2, l2, lc2, I2)
