"""Standard arms: named plants with their scenario reference, sample time and sources.

Each :class:`ArmPreset` is one arm from the literature (or the paper's), the reference
it is exercised on and the sample time it runs at, with a citation for every
parameter. :func:`register_arm` adds one; :func:`arms` lists them in registration
order; :func:`arm` looks one up by name. docs/arms.md documents each built-in arm and
its measured :func:`feasibility`.

A preset's reference must be one the arm can follow: :func:`feasibility` computes the
inverse dynamics (M q_d'' + C q_d' + f + g, kinetic friction) along one period of it
and compares the peak torque of each joint with the arm's limit;
:func:`check_feasible` refuses a preset whose peak exceeds a fraction of a limit (the
rest is left for the feedback that corrects the initial error and the disturbances).

The UR5 and Panda presets need the optional Pinocchio back end; it is imported when
their plant is built, not here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..trajectories import QuinticPointToPoint, Reference, Sinusoid, paper_reference
from .base import Plant
from .two_link import Link, TwoLinkArm, TwoLinkArmParams

__all__ = ["ArmPreset", "arm", "arms", "check_feasible", "feasibility", "register_arm"]


@dataclass(frozen=True)
class ArmPreset:
    """A named standard arm and its scenario.

    Parameters
    ----------
    name : str
        Registry key (``[plant] kind = "arm"``, ``name = ...`` in configs).
    title : str
        One line for tables and figures.
    source : str
        Citation of every parameter, of the torque limits (or ``"chosen: ..."``) and of
        the reference.
    Ts : float
        Default sample time, s.
    period : float
        Period of the scenario reference, s.
    make_plant : callable
        ``() -> Plant``: a new instance of the simulated arm each call.
    make_reference : callable
        ``() -> Reference``: the scenario reference, t -> (q_d, q_d', q_d'').
    notes : str
        Anything a user should know (conventions, choices).
    substeps : int or None
        Plant integration steps per sample (None: SimOptions' default, as the standard
        arms).
    """

    name: str
    title: str
    source: str
    Ts: float
    period: float
    make_plant: Callable[[], Plant]
    make_reference: Callable[[], Reference]
    notes: str = ""
    substeps: int | None = None


_ARMS: dict[str, ArmPreset] = {}


def register_arm(preset: ArmPreset) -> ArmPreset:
    """Add ``preset`` to the registry under ``preset.name`` (replacing one of that name).

    Raises
    ------
    ConfigError
        ``arm.name`` if the name is not a non-empty str; ``arm.Ts`` / ``arm.period``
        if they are not finite numbers > 0.
    """
    if not (isinstance(preset.name, str) and preset.name):
        raise ConfigError("arm.name", preset.name, "a non-empty name (str)")
    for field in ("Ts", "period"):
        v = getattr(preset, field)
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ConfigError(f"arm.{field}", v, "a finite number > 0 (s)")
    _ARMS[preset.name] = preset
    return preset


def unregister_arm(name: str) -> None:
    """Remove the arm ``name`` (a no-op if unknown): the undo of :func:`register_arm`."""
    _ARMS.pop(name, None)


def arms() -> dict[str, ArmPreset]:
    """The registered arms, name -> preset, in registration order (a copy)."""
    return dict(_ARMS)


def arm(name: str) -> ArmPreset:
    """The registered arm called ``name``.

    Raises
    ------
    ConfigError
        ``arm`` naming the value and the registered names.
    """
    preset = _ARMS.get(name) if isinstance(name, str) else None
    if preset is None:
        raise ConfigError("arm", name, f"one of ({', '.join(_ARMS)})")
    return preset


def _inverse_dynamics(plant: Any, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray
                      ) -> np.ndarray:
    inverse = getattr(plant, "inverse_dynamics", None)
    if inverse is not None:
        return np.asarray(inverse(q, dq, ddq), dtype=float)
    return np.asarray(plant.mass_matrix(q) @ ddq + plant.bias(q, dq), dtype=float)


def feasibility(preset: ArmPreset, samples: int = 2000) -> dict[str, Any]:
    """Inverse dynamics along one period of the preset's reference against the limits.

    The torque tau_id = M(q_d) q_d'' + C(q_d, q_d') q_d' + f(q_d') + g(q_d) (kinetic
    friction) that follows the reference exactly, at ``samples`` instants evenly
    spread over one period.

    Returns
    -------
    dict
        ``arm`` (name), ``joint_names``, ``tau_max`` (N m), ``peak_torque`` (max
        |tau_id| per joint, N m), ``peak_time`` (s, where each peak occurs),
        ``ratio`` (peak / tau_max per joint), ``max_ratio`` (the largest),
        ``worst_joint`` (its index), ``samples``, ``period`` (s).
    """
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 2:
        raise ConfigError("samples", samples, "an integer >= 2")
    plant = preset.make_plant()
    reference = preset.make_reference()
    t = np.arange(samples) * (preset.period / samples)
    qd, dqd, ddqd = (np.asarray(a, dtype=float) for a in reference.evaluate(t))
    tau = np.array([_inverse_dynamics(plant, qd[k], dqd[k], ddqd[k])
                    for k in range(samples)])
    peak_at = np.abs(tau).argmax(axis=0)
    peak = np.abs(tau).max(axis=0)
    tau_max = np.asarray(plant.tau_max, dtype=float)
    ratio = peak / tau_max
    return {
        "arm": preset.name,
        "joint_names": list(getattr(plant, "joint_names", ())),
        "tau_max": tau_max.tolist(),
        "peak_torque": peak.tolist(),
        "peak_time": t[peak_at].tolist(),
        "ratio": ratio.tolist(),
        "max_ratio": float(ratio.max()),
        "worst_joint": int(ratio.argmax()),
        "samples": samples,
        "period": preset.period,
    }


def check_feasible(preset: ArmPreset, max_ratio: float = 0.8) -> dict[str, Any]:
    """:func:`feasibility` of ``preset``, refused if a joint's peak exceeds
    ``max_ratio`` times its limit.

    Returns
    -------
    dict
        The :func:`feasibility` result, when feasible.

    Raises
    ------
    ConfigError
        ``arm`` naming the preset, its worst joint and ratio, if infeasible;
        ``max_ratio`` if it is not a number in (0, 1].
    """
    if not (isinstance(max_ratio, int | float) and 0 < max_ratio <= 1):
        raise ConfigError("max_ratio", max_ratio, "a fraction in (0, 1]")
    f = feasibility(preset)
    if f["max_ratio"] > max_ratio:
        j = f["worst_joint"]
        name = f["joint_names"][j] if f["joint_names"] else f"joint{j + 1}"
        raise ConfigError(
            "arm", preset.name,
            f"an arm whose reference needs at most {max_ratio:g} of each torque limit "
            f"(its {name} needs {f['peak_torque'][j]:.4g} N m = {f['ratio'][j]:.3g} of "
            f"{f['tau_max'][j]:g} N m)")
    return f


# --------------------------------------------------------------------------------------
# the built-in arms
# --------------------------------------------------------------------------------------
def _raised_cosine(amplitude: tuple[float, float], frequency: float) -> Sinusoid:
    """q_d = amplitude (1 - cos 2 pi f t): a sinusoid with offset = amplitude and phase
    -pi/2 (1 - cos x = 1 + sin(x - pi/2))."""
    return Sinusoid(amplitude=amplitude, frequency=(frequency, frequency),
                    phase=(-math.pi / 2, -math.pi / 2), offset=amplitude)


#: chosen torque limits of the Slotine-Li arm, N m (the book gives none): about twice
#: the peak inverse dynamics along the reference, rounded up
SLOTINE_LI_TAU_MAX = (350.0, 150.0)

def slotine_li_arm() -> TwoLinkArm:
    """The two-link arm of Slotine & Li, Applied Nonlinear Control (1991), Ch. 9.

    H11 = a1 + 2 a3 cos q2 + 2 a4 sin q2, H12 = a2 + a3 cos q2 + a4 sin q2, H22 = a2,
    a = (3.34, 0.97, 1.04, 0.60), no gravity, no friction; h = a3 sin q2 - a4 cos q2
    in C. Link lengths (for a tip payload) and torque limits are chosen (docs/arms.md).
    """
    return TwoLinkArm(TwoLinkArmParams(
        p1=3.34, p2=0.97, p3=1.04, p4=0.60, l1=1.0, l2=1.0,
        viscous=(0.0, 0.0), coulomb=(0.0, 0.0), tau_max=SLOTINE_LI_TAU_MAX))


#: Pelican (Kelly, Santibanez & Loria 2005, Table 5.1): link 1, link 2
PELICAN_LINKS = (Link(mass=6.5225, length=0.26, com=0.0983, inertia=0.1213),
                 Link(mass=2.0458, length=0.26, com=0.0229, inertia=0.01787))
#: the book's torque limits of the Pelican's motors, N m
PELICAN_TAU_MAX = (150.0, 15.0)
PELICAN_G = 9.81


def pelican_arm() -> TwoLinkArm:
    """The Pelican direct-drive vertical arm (Kelly, Santibanez & Loria 2005, Table 5.1).

    Joint angles from the downward vertical, as in the book, so gravity is +x in the
    base frame: g(q) = [(m1 lc1 + m2 l1) g sin q1 + m2 lc2 g sin(q1 + q2),
    m2 lc2 g sin(q1 + q2)]. No friction (the book's model in Ch. 5 has none).
    """
    params = TwoLinkArmParams.from_physical(
        *PELICAN_LINKS, gravity=(PELICAN_G, 0.0), viscous=(0.0, 0.0),
        coulomb=(0.0, 0.0), tau_max=PELICAN_TAU_MAX)
    return TwoLinkArm(params, joint_names=("shoulder", "elbow"))


def pelican_reference() -> Sinusoid:
    """q_d = (pi/4 + pi/9 sin(pi t), pi/3 + pi/6 sin(pi t)) rad: the offsets and
    amplitudes of Kelly et al.'s tracking reference, both frequencies 0.5 Hz (theirs
    are 4 and 3 rad/s) so that it repeats every 2 s."""
    return Sinusoid(amplitude=(math.pi / 9, math.pi / 6), frequency=(0.5, 0.5),
                    offset=(math.pi / 4, math.pi / 3))


#: Lewis, Jagannathan & Yesildirek (1999): point masses at the link ends
LEWIS_LINKS = (Link(mass=0.8, length=1.0, com=1.0, inertia=0.0),
               Link(mass=2.3, length=1.0, com=1.0, inertia=0.0))
LEWIS_G = 9.8
#: chosen torque limits of the Lewis arm, N m (the book gives none): about twice the
#: peak inverse dynamics along the reference, rounded up
LEWIS_TAU_MAX = (100.0, 50.0)


def lewis_arm() -> TwoLinkArm:
    """The two-link vertical arm of Lewis, Jagannathan & Yesildirek (1999): point masses
    m1 = 0.8, m2 = 2.3 kg at the ends of links of 1 m, g = 9.8 m/s^2, joint angles from
    the horizontal (gravity -y), no friction; torque limits chosen (docs/arms.md)."""
    params = TwoLinkArmParams.from_physical(
        *LEWIS_LINKS, gravity=(0.0, -LEWIS_G), viscous=(0.0, 0.0), coulomb=(0.0, 0.0),
        tau_max=LEWIS_TAU_MAX)
    return TwoLinkArm(params)


def lewis_reference() -> Sinusoid:
    """q_d = (sin t, cos t) rad, period 2 pi s."""
    f = 1.0 / (2.0 * math.pi)
    return Sinusoid(amplitude=(1.0, 1.0), frequency=(f, f), phase=(0.0, math.pi / 2))


#: the bent poses the UR5 and Panda move between (examples/ur5.toml, examples/panda.toml)
UR5_WAYPOINTS = ((0.0, -1.2, 1.5, -1.8, -1.57, 0.0), (0.4, -1.0, 1.2, -1.5, -1.3, 0.4))
PANDA_WAYPOINTS = ((0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
                   (0.3, -0.485, 0.3, -2.056, 0.3, 1.871, 1.085))


def _ur5() -> Plant:
    from .robots import ur5_plant

    return ur5_plant()


def _panda() -> Plant:
    from .robots import panda_plant

    return panda_plant()


register_arm(ArmPreset(
    name="paper",
    title="Paper arm (IMI-class direct-drive SCARA, horizontal)",
    source=("Ertugrul & Kaynak, Mechatronics 10 (2000), Sec. 5: p1..p3 and the viscous "
            "coefficients are the IMI direct-drive arm's published values; Coulomb levels, "
            "link lengths and torque limits (500 / 200 N m) are this project's choices "
            "(docs/reproduction.md); reference: nsmc.trajectories.paper_reference "
            "(a stand-in for the paper's Fig. 7)"),
    Ts=0.002, period=4.0,
    make_plant=TwoLinkArm.paper, make_reference=paper_reference,
    notes="What `nsmc reproduce` runs."))

register_arm(ArmPreset(
    name="slotine_li",
    title="Slotine & Li two-link arm (horizontal, no gravity)",
    source=("Slotine & Li, Applied Nonlinear Control (1991), Ch. 9: a = (3.34, 0.97, 1.04, "
            "0.60), no gravity, no friction, reference q_d = (30 deg, 45 deg)(1 - cos 2 pi t); "
            "chosen: torque limits 350 / 150 N m (about twice the reference's peak inverse "
            "dynamics), link lengths 1 m (the tip payload's lever)"),
    Ts=0.002, period=1.0,
    make_plant=slotine_li_arm,
    make_reference=lambda: _raised_cosine((math.radians(30.0), math.radians(45.0)), 1.0),
    notes="a4 = 0.60 is the coupling of link 2's off-axis centre of mass (p4)."))

register_arm(ArmPreset(
    name="pelican",
    title="Pelican direct-drive vertical arm (CICESE)",
    source=("Kelly, Santibanez & Loria, Control of Robot Manipulators in Joint Space "
            "(Springer 2005), Table 5.1: l1 = l2 = 0.26 m, lc1 = 0.0983, lc2 = 0.0229 m, "
            "m1 = 6.5225, m2 = 2.0458 kg, I1 = 0.1213, I2 = 0.01787 kg m^2, g = 9.81 m/s^2; "
            "torque limits 150 / 15 N m (the book's); no friction; reference: the book's "
            "tracking offsets and amplitudes, frequencies set to 0.5 Hz"),
    Ts=0.002, period=2.0,
    make_plant=pelican_arm, make_reference=pelican_reference,
    notes="Joint angles from the downward vertical, as in the book."))

register_arm(ArmPreset(
    name="lewis",
    title="Lewis-Jagannathan-Yesildirek two-link vertical arm",
    source=("Lewis, Jagannathan & Yesildirek, Neural Network Control of Robot Manipulators "
            "and Nonlinear Systems (1999): point masses m1 = 0.8, m2 = 2.3 kg at the link "
            "ends, l1 = l2 = 1 m, g = 9.8 m/s^2; chosen: torque limits 100 / 50 N m (about "
            "twice the reference's peak inverse dynamics), no friction, reference "
            "q_d = (sin t, cos t) rad"),
    Ts=0.002, period=2.0 * math.pi,
    make_plant=lewis_arm, make_reference=lewis_reference,
    notes="Joint angles from the horizontal (gravity along -y)."))

register_arm(ArmPreset(
    name="ur5",
    title="Universal Robots UR5 (6 joints, Pinocchio)",
    source=("example-robot-data's ur5_robot.urdf (masses, inertias, torque limits 150 x 3, "
            "28 x 3 N m, no friction); chosen: quintic moves between two bent poses "
            "(examples/ur5.toml), 1.5 s moves, 0.5 s dwells"),
    Ts=0.002, period=4.0,
    make_plant=_ur5,
    make_reference=lambda: QuinticPointToPoint(waypoints=UR5_WAYPOINTS, move_time=1.5,
                                               dwell=0.5),
    notes="Needs nsmc[pinocchio]."))

register_arm(ArmPreset(
    name="panda",
    title="Franka Emika Panda (7 arm joints, Pinocchio)",
    source=("example-robot-data's panda.urdf (masses, inertias, torque limits 87 x 4, "
            "12 x 3 N m, viscous 0.003 N m s/rad), fingers locked; chosen: quintic moves "
            "between two bent poses (examples/panda.toml), 1.5 s moves, 0.5 s dwells"),
    Ts=0.001, period=4.0,
    make_plant=_panda,
    make_reference=lambda: QuinticPointToPoint(waypoints=PANDA_WAYPOINTS, move_time=1.5,
                                               dwell=0.5),
    notes="Needs nsmc[pinocchio]; 1 kHz as Franka's control interface."))
