"""A population of generated arms: what a sizing rule is tested on when nobody tuned it
on them.

``population(n, seed)`` draws n random fixed-base serial arms as Pinocchio models
built in code (no file), each an :class:`~nsmc.plants.arms.ArmPreset` with its task:

- 2-7 revolute joints; successive axes turned by 0 or +-90 degrees (as DH twists), so
  planar, SCARA-like and spatial chains all occur;
- link lengths 0.05-1 m and masses 0.05-20 kg, log-uniform, masses tending to fall
  along the chain; each link a rod with a radius 2-10 % of its length, so the distal
  inertias reach 1e-5 kg m^2;
- gravity off (a quarter of the arms) or 9.81 m/s^2 along a random direction of the
  base frame (any mounting);
- viscous and Coulomb friction, each at up to 10 % of each joint's torque need;
- a reference per joint, offset + amplitude sin(2 pi k f t + phase) with a common
  base frequency f of 0.2-1 Hz (k = 1 or 2), inside joint limits of +-pi rad;
- torque limits 1.5-5x the reference's inverse-dynamics peak per joint (friction
  included), so every task is feasible (:func:`nsmc.plants.arms.check_feasible` is
  run on each arm);
- a sample time of 1 or 2 ms.

The draw depends only on (seed, index): arm i of ``population(50, s)`` is arm i of
``population(10, s)``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..trajectories import Sinusoid
from .arms import ArmPreset, check_feasible

#: the ranges drawn from (docs/identification.md states them)
JOINTS = (2, 7)
LENGTH = (0.05, 1.0)  # m
MASS = (0.05, 20.0)  # kg
RADIUS = (0.02, 0.10)  # of the length
FRICTION = 0.10  # of the joint's torque need, at most
TORQUE_MARGIN = (1.5, 5.0)
FREQUENCY = (0.2, 1.0)  # Hz
SAMPLE_TIMES = (0.001, 0.002)
NO_GRAVITY = 0.25
#: the seed whose 50 arms docs/any_manipulator.md reports; fixed before any run on it.
#: Sizing rules are chosen on other seeds (1 and 2), never on this one.
REPORT_SEED = 2026


def _log_uniform(rng: np.random.Generator, lo: float, hi: float, size: Any = None) -> Any:
    return np.exp(rng.uniform(math.log(lo), math.log(hi), size))


def _model(pin: Any, draw: dict[str, Any]) -> Any:
    model = pin.Model()
    model.name = draw["name"]
    parent = 0
    placement = pin.SE3.Identity()
    for i in range(draw["m"]):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        L, mass, r = draw["length"][i], draw["mass"][i], draw["radius"][i]
        # a rod along the link's x axis, its centre of mass at L/2
        ixx = 0.5 * mass * r * r
        iyy = mass * (3 * r * r + L * L) / 12.0
        inertia = pin.Inertia(mass, np.array([L / 2, 0.0, 0.0]), np.diag([ixx, iyy, iyy]))
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        model.lowerPositionLimit[i] = -math.pi
        model.upperPositionLimit[i] = math.pi
        twist = draw["twist"][i]
        rot = pin.utils.rotate("x", twist)
        placement = pin.SE3(rot, np.array([L, 0.0, 0.0]))
        parent = jid
    model.gravity = pin.Motion(np.asarray(draw["gravity"], float), np.zeros(3))
    return model


def _draw(seed: int, index: int) -> dict[str, Any]:
    rng = np.random.default_rng([int(seed), int(index)])
    m = int(rng.integers(JOINTS[0], JOINTS[1] + 1))
    length = _log_uniform(rng, *LENGTH, m)
    mass = np.sort(_log_uniform(rng, *MASS, m))[::-1] * _log_uniform(rng, 0.5, 2.0, m)
    mass = np.clip(mass, *MASS)
    radius = rng.uniform(*RADIUS, m) * length
    twist = rng.choice([0.0, math.pi / 2, -math.pi / 2], size=m)
    if rng.uniform() < NO_GRAVITY:
        gravity = np.zeros(3)
    else:
        d = rng.normal(size=3)
        gravity = 9.81 * d / np.linalg.norm(d)
    f = float(rng.uniform(*FREQUENCY))
    harmonic = rng.integers(1, 3, m)
    amplitude = rng.uniform(0.1, 0.8, m)
    offset = rng.uniform(-1.0, 1.0, m)
    phase = rng.uniform(0, 2 * math.pi, m)
    return {"name": f"pop{seed}_{index:02d}", "m": m, "length": length, "mass": mass,
            "radius": radius, "twist": twist, "gravity": gravity, "frequency": f,
            "harmonic": harmonic, "amplitude": amplitude, "offset": offset, "phase": phase,
            "friction": rng.uniform(0, FRICTION, (2, m)),
            "margin": rng.uniform(*TORQUE_MARGIN, m),
            "Ts": float(rng.choice(SAMPLE_TIMES))}


def _peak(plant: Any, ref: Sinusoid, samples: int = 400) -> np.ndarray:
    t = np.arange(samples) * (ref.period / samples)
    q, dq, ddq = ref.evaluate(t)
    return np.abs(np.array([plant.inverse_dynamics(q[k], dq[k], ddq[k])
                            for k in range(samples)])).max(axis=0)


def population_arm(seed: int, index: int) -> ArmPreset:
    """Arm ``index`` of the population drawn with ``seed``."""
    from .pinocchio_plant import PinocchioPlant, pinocchio_module

    pin = pinocchio_module()
    d = _draw(seed, index)
    model = _model(pin, d)
    m = d["m"]
    ref = Sinusoid(amplitude=tuple(d["amplitude"]),
                   frequency=tuple(d["frequency"] * d["harmonic"]),
                   phase=tuple(d["phase"]), offset=tuple(d["offset"]))
    # the torque need without friction sets the friction, with friction the limits
    bare = PinocchioPlant(model, tau_max=np.inf)
    need = _peak(bare, ref)
    vmax = np.abs(np.asarray(d["amplitude"]) * 2 * math.pi * d["frequency"] * d["harmonic"])
    fc = d["friction"][0] * need
    fv = d["friction"][1] * need / np.maximum(vmax, 1e-6)
    rough = PinocchioPlant(model, friction_viscous=fv, friction_coulomb=fc, tau_max=np.inf)
    tau_max = d["margin"] * _peak(rough, ref)
    tau_max = np.maximum(tau_max, 1e-3)

    def make_plant() -> Any:
        return PinocchioPlant(model, friction_viscous=fv, friction_coulomb=fc,
                              tau_max=tau_max)

    g = np.asarray(d["gravity"])
    desc = (f"{m} joints, links {', '.join(f'{x:.2g}' for x in d['length'])} m, masses "
            f"{', '.join(f'{x:.2g}' for x in d['mass'])} kg, gravity "
            f"{'off' if not g.any() else 'along ' + np.array2string(g / 9.81, precision=2)}"
            f", Ts {1e3 * d['Ts']:g} ms")
    preset = ArmPreset(name=d["name"], title=f"generated arm {index} (seed {seed})",
                       source=f"nsmc.plants.population(seed={seed}), arm {index}: " + desc,
                       Ts=d["Ts"], period=float(ref.period), make_plant=make_plant,
                       make_reference=lambda: ref, notes=desc)
    # the limits came from 400 samples of the reference, the check takes 2000: 1 % slack
    check_feasible(preset, max_ratio=1.01 / TORQUE_MARGIN[0])
    return preset


def population(n: int, seed: int = 0) -> list[ArmPreset]:
    """n generated arms (module docstring), arm i depending only on (seed, i)."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ConfigError("population.n", n, "an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError("population.seed", seed, "an integer >= 0")
    return [population_arm(seed, i) for i in range(n)]


def describe(preset: ArmPreset) -> dict[str, Any]:
    """What a table of worst arms shows of a generated arm: joints, Ts, the range of
    its b = (M^-1)_jj over the reference, gravity, torque limits."""
    plant: Any = preset.make_plant()
    ref = preset.make_reference()
    t = np.linspace(0, preset.period, 20, endpoint=False)
    q = ref.evaluate(t)[0]
    b = np.array([np.diag(np.linalg.inv(plant.mass_matrix(x))) for x in q])
    return {"arm": preset.name, "n_joints": int(plant.n_joints), "Ts": preset.Ts,
            "b_max": b.max(axis=0).tolist(), "tau_max": np.asarray(plant.tau_max).tolist(),
            "gravity": bool(plant.gravity_on and np.any(np.asarray(plant.model.gravity.linear))),
            "notes": preset.notes}
