"""What sizing needs to know of an arm: :class:`Identification`.

A sampled sliding loop ``U = K h(G E)`` removes a velocity error at the rate
lambda_j = h'(0) G_v,j K_jj b_j, with b_j the joint's control effectiveness (about
(M^-1)_jj, rad/s^2 per N m). Per sample the loop gain is lambda_j Ts; above 2 the
sampled loop is unstable whatever the continuous-time analysis says, and b_j spans
four decades across real arms (a direct-drive base joint against a hobby wrist). A
rule that reads only torque limits cannot see it; an identification can.

Per joint, at a few poses of the task's reference, an :class:`Identification` holds
b_j (and the whole M^-1), the static (gravity) torque, viscous and Coulomb friction,
the measurement noise of q and q', and the peak of the equivalent control along the
reference (what a learned feed-forward must reach). Two sources give the same fields:

* :func:`nsmc.identify.from_model` reads them off a plant's model exactly;
* :func:`nsmc.identify.identify` measures them with a short, bounded experiment on
  the simulated plant or on a robot (:mod:`nsmc.identify.experiment`).

It is saved as a small JSON (:meth:`Identification.save`, :func:`load_identification`)
and read by every sizing rule (``build_controller(..., identification=ident)``, a
config's ``[controller] identification = "ident.json"``).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..io import atomic_write_text

#: the JSON's format version
FORMAT = 1
#: h'(0) of the shifted sigmoid h(x) = 2 / (1 + e^-x) - 1, the slope of K h(S) at S = 0
H_SLOPE = 0.5


@dataclass(frozen=True)
class Identification:
    """Per-joint quantities a sizing rule reads (lists, JSON-ready).

    Attributes
    ----------
    source : str
        ``"model"`` (read off the plant's model) or ``"experiment"`` (measured).
    n_joints : int
        m.
    Ts : float
        The sample time the arm will be controlled at, s.
    tau_max : list of float
        Torque limits, N m (inf where none).
    poses : list of lists (P, m)
        The reference poses the arm was identified at, rad.
    inverse_mass : list (P, m, m)
        M(q)^-1 at each pose (rad/s^2 per N m); its diagonal is b.
    static_torque : list (P, m)
        The torque that holds each pose at rest (gravity), N m.
    friction_viscous, friction_coulomb : list (m,)
        F_v (N m s/rad) and F_c (N m) per joint.
    noise_q, noise_dq : list (m,)
        Standard deviation of the measured position (rad) and velocity (rad/s) about
        the motion (0 when read off a model without a sensor model).
    ueq_peak : list (m,)
        Peak over one reference period of the torque that follows the reference
        exactly (M q_d'' + C q_d' + f + g), N m.
    joint_names : list of str
    details : dict
        How it was obtained (the experiment's duration, samples, amplitudes, fit
        quality; or the model's name).
    """

    source: str
    n_joints: int
    Ts: float
    tau_max: list[float]
    poses: list[list[float]]
    inverse_mass: list[list[list[float]]]
    static_torque: list[list[float]]
    friction_viscous: list[float]
    friction_coulomb: list[float]
    noise_q: list[float]
    noise_dq: list[float]
    ueq_peak: list[float]
    joint_names: list[str] = field(default_factory=list)
    details: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        m = self.n_joints
        if not (isinstance(m, int) and m >= 1):
            raise ConfigError("identification.n_joints", m, "an integer >= 1")
        if not (isinstance(self.Ts, int | float) and math.isfinite(self.Ts) and self.Ts > 0):
            raise ConfigError("identification.Ts", self.Ts, "a sample time > 0 (s)")
        shapes = {"tau_max": (m,), "friction_viscous": (m,), "friction_coulomb": (m,),
                  "noise_q": (m,), "noise_dq": (m,), "ueq_peak": (m,)}
        for name, shp in shapes.items():
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != shp or np.any(np.isnan(a)):
                raise ConfigError(f"identification.{name}", getattr(self, name),
                                  f"{m} numbers (one per joint)")
        P = np.asarray(self.poses, dtype=float)
        A = np.asarray(self.inverse_mass, dtype=float)
        g = np.asarray(self.static_torque, dtype=float)
        if P.ndim != 2 or P.shape[1] != m or P.shape[0] < 1:
            raise ConfigError("identification.poses", self.poses, f"a list of poses of {m}")
        if A.shape != (P.shape[0], m, m) or not np.all(np.isfinite(A)):
            raise ConfigError("identification.inverse_mass", "shape " + str(A.shape),
                              f"one finite {m} x {m} matrix per pose")
        if np.any(np.diagonal(A, axis1=1, axis2=2) <= 0):
            raise ConfigError("identification.inverse_mass",
                              np.diagonal(A, axis1=1, axis2=2).tolist(),
                              "a positive diagonal (b_j = (M^-1)_jj > 0) at every pose")
        if g.shape != (P.shape[0], m):
            raise ConfigError("identification.static_torque", "shape " + str(g.shape),
                              f"one torque vector of {m} per pose")

    # --- what sizing reads ----------------------------------------------------------
    @property
    def b(self) -> np.ndarray:
        """(M^-1)_jj at every pose, (P, m)."""
        return np.diagonal(np.asarray(self.inverse_mass, float), axis1=1, axis2=2).copy()

    @property
    def b_max(self) -> np.ndarray:
        """The largest control effectiveness over the poses, (m,): the fastest the
        sampled loop gets."""
        return self.b.max(axis=0)

    @property
    def b_min(self) -> np.ndarray:
        """The smallest over the poses, (m,)."""
        return self.b.min(axis=0)

    @property
    def static_peak(self) -> np.ndarray:
        """max |static torque| over the poses, (m,), N m."""
        return np.abs(np.asarray(self.static_torque, float)).max(axis=0)

    @property
    def acceleration_bound(self) -> np.ndarray:
        """The largest joint acceleration the torque limits can give, per joint, (m,),
        rad/s^2: max over the poses of sum_k |M^-1|_jk tau_max,k (bias aside; inf where
        a limit is)."""
        A = np.abs(np.asarray(self.inverse_mass, float))
        with np.errstate(invalid="ignore"):
            return (A @ np.asarray(self.tau_max, float)).max(axis=0)

    def levant_lipschitz(self) -> list[float]:
        """A per-joint L for Levant's differentiator (``SimOptions.levant_lipschitz``):
        :attr:`acceleration_bound`, a bound on |q''| that holds even while the torque
        saturates. One L for every joint would have to be the largest of them, and the
        differentiator's error under noise grows as sqrt(L): each joint gets its own.
        ConfigError where a joint has no finite torque limit."""
        L = self.acceleration_bound
        if not np.all(np.isfinite(L)):
            raise ConfigError("identification.tau_max", self.tau_max,
                              "finite torque limits (they bound the acceleration that sizes "
                              "Levant's L)")
        return [float(v) for v in L]

    def slope_limit(self, loop_gain: float, Ts: float | None = None) -> np.ndarray:
        """The largest feedback slope (N m per rad/s of velocity error, e.g. h'(0) G_v
        K_jj for K h(G E), or K_D) whose sampled loop gain slope b_max Ts stays at
        ``loop_gain``, per joint."""
        ts = self.Ts if Ts is None else float(Ts)
        return float(loop_gain) / (self.b_max * ts)

    def loop_gain(self, slope: Any, Ts: float | None = None) -> np.ndarray:
        """slope b_max Ts per joint: the sampled loop's gain per sample for a feedback
        slope (N m s/rad)."""
        ts = self.Ts if Ts is None else float(Ts)
        return np.asarray(slope, float) * self.b_max * ts

    def summary(self) -> list[str]:
        """Lines for a terminal: per joint b range, loop-gain limit, static torque,
        friction, noise, equivalent-control peak."""
        names = self.joint_names or [f"joint{j + 1}" for j in range(self.n_joints)]
        lines = [f"identification ({self.source}) at Ts = {self.Ts:g} s over "
                 f"{len(self.poses)} poses:",
                 "  joint            b = (M^-1)_jj (1/(kg m^2))   slope for gain 1/sample "
                 "(N m s/rad)   static (N m)   F_v   F_c   noise q (rad)   ueq peak (N m)"]
        lim = self.slope_limit(1.0)
        for j, n in enumerate(names):
            lines.append(
                f"  {n:<16} {self.b_min[j]:10.4g} .. {self.b_max[j]:<10.4g}  {lim[j]:14.4g}"
                f"  {self.static_peak[j]:12.4g}  {self.friction_viscous[j]:.3g}  "
                f"{self.friction_coulomb[j]:.3g}  {self.noise_q[j]:.2g}  "
                f"{self.ueq_peak[j]:.4g}")
        L = self.acceleration_bound
        if np.all(np.isfinite(L)):
            lines.append("  Levant's L per joint, sim.levant_lipschitz = ["
                         + ", ".join(f"{v:.4g}" for v in L) + "] (rad/s^2)")
        return lines

    # --- JSON -----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["format"] = FORMAT
        d["tau_max"] = [x if math.isfinite(x) else "inf" for x in self.tau_max]
        return d

    def save(self, path: str | os.PathLike) -> None:
        """Write the JSON atomically."""
        atomic_write_text(path, json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "identification") -> Identification:
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ConfigError(where, d.get("format") if isinstance(d, dict) else d,
                              f"an nsmc identification (format {FORMAT})")
        kw = {k: d[k] for k in cls.__dataclass_fields__ if k in d}
        missing = [k for k in cls.__dataclass_fields__ if k not in d
                   and k not in ("joint_names", "details")]
        if missing:
            raise ConfigError(where, sorted(d), f"the keys {missing} too")
        try:
            kw["tau_max"] = [float(x) for x in kw["tau_max"]]
            for k in ("poses", "inverse_mass", "static_torque", "friction_viscous",
                      "friction_coulomb", "noise_q", "noise_dq", "ueq_peak"):
                np.asarray(kw[k], dtype=float)  # numbers in a regular shape
            kw["n_joints"] = int(kw["n_joints"])
            kw["Ts"] = float(kw["Ts"])
        except (TypeError, ValueError) as exc:
            raise ConfigError(where, "malformed values", f"numbers of the documented "
                              f"shapes ({exc})") from None
        return cls(**kw)


def load_identification(path: str | os.PathLike, field_name: str = "identification"
                        ) -> Identification:
    """An :class:`Identification` saved by :meth:`Identification.save`; ConfigError
    naming ``field_name`` for a missing or malformed file."""
    p = os.fspath(path)
    try:
        with open(p, encoding="utf-8") as f:
            d = json.load(f)
    except FileNotFoundError:
        raise ConfigError(field_name, p, "an existing identification JSON "
                          "(written by nsmc identify)") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(field_name, p, f"a readable JSON file ({exc})") from None
    return Identification.from_dict(d, field_name)


def as_identification(value: Any, m: int, field_name: str = "identification"
                      ) -> Identification | None:
    """None, an Identification or a path to one, checked against m joints."""
    if value is None:
        return None
    ident = value if isinstance(value, Identification) else load_identification(
        value, field_name)
    if ident.n_joints != m:
        raise ConfigError(field_name, f"{ident.n_joints} joints",
                          f"an identification of this {m}-joint arm")
    return ident
