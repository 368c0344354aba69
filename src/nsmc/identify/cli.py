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

from ..cli_format import HelpFormatter
from ..errors import ConfigError
from .result import Identification

#: the recommended NSMC's slope at S = 0 without an identification: h'(0) G_v K_init =
#: 0.5 x 1 x 0.8 tau_max, N m per rad/s
TORQUE_SIZED_SLOPE = 0.4


def _scenario(path: str) -> Any:
    from ..scenario.config import load_config

    return load_config(path)


def check_lines(sc: Any, ident: Identification | None) -> list[str]:
    """Warnings (each a line) about the scenario's task and sample time; empty when
    nothing is wrong."""
    from ..controllers.sizing import LOOP_GAIN, LOOP_GAIN_LIMIT
    from .model import inverse_dynamics, reference_samples

    plant, ref = sc.plant, sc.reference
    m = int(plant.n_joints)
    names = list(getattr(plant, "joint_names", ())) or [f"joint{j + 1}" for j in range(m)]
    tau = np.broadcast_to(np.asarray(getattr(plant, "tau_max", np.inf), float), (m,))
    out: list[str] = []
    if getattr(plant, "mass_matrix", None) is not None:
        qd, dqd, ddqd = reference_samples(ref)
        need = np.abs(np.array([inverse_dynamics(plant, qd[k], dqd[k], ddqd[k])
                                for k in range(qd.shape[0])])).max(axis=0)
        for j in map(int, np.flatnonzero(need > tau)):
            out.append(f"infeasible: {names[j]} needs {need[j]:.4g} N m along the reference, "
                       f"beyond its limit {tau[j]:.4g} N m")
        for j in map(int, np.flatnonzero((need <= tau) & (need > 0.8 * tau))):
            out.append(f"tight: {names[j]} needs {need[j]:.4g} N m along the reference, "
                       f"{100 * need[j] / tau[j]:.0f} % of its limit (little left for "
                       "feedback)")
    else:
        out.append("feasibility not checked: the plant has no model (mass_matrix, bias)")
    if ident is None:
        if getattr(plant, "mass_matrix", None) is None:
            out.append("sample time not checked: no identification (run nsmc identify)")
            return out
        from .model import from_model

        ident = from_model(plant, ref, sc.options.Ts, options=sc.options)
    Ts = sc.options.Ts
    if np.all(np.isfinite(tau)):
        g = ident.loop_gain(TORQUE_SIZED_SLOPE * tau, Ts)
        for j in range(m):
            if g[j] >= 2.0:
                out.append(f"sample time: {names[j]}'s loop gain per sample at a slope of "
                           f"0.4 tau_max is {g[j]:.3g} >= 2 (b = {ident.b_max[j]:.3g} "
                           f"1/(kg m^2), Ts = {Ts:g} s): a rule sized from the torque limits "
                           f"alone is unstable here; size from an identification (it holds "
                           f"the gain at {LOOP_GAIN:g})")
            elif g[j] > LOOP_GAIN_LIMIT:
                # not from LOOP_GAIN up: the paper arm's joint 2 runs at 1.08 and its
                # torque-sized rules meet C1-C4 there
                out.append(f"sample time: {names[j]}'s loop gain per sample at a slope of "
                           f"0.4 tau_max is {g[j]:.3g} (> {LOOP_GAIN_LIMIT:g}): expect "
                           "ringing or chattering without an identification")
        ripple = ident.slope_limit(LOOP_GAIN, Ts) * np.asarray(ident.noise_dq, float)
        ripple = np.minimum(ripple, TORQUE_SIZED_SLOPE * tau * np.asarray(ident.noise_dq))
        for j in map(int, np.flatnonzero(ripple > 0.05 * tau)):
            out.append(f"noise: {names[j]}'s velocity noise {ident.noise_dq[j]:.3g} rad/s "
                       f"makes a torque ripple of about {ripple[j]:.3g} N m "
                       f"({100 * ripple[j] / tau[j]:.0f} % of its limit) through the "
                       "feedback slope: filter the velocity or sample faster")
    return out


def _identify_main(args: argparse.Namespace) -> int:
    from . import IdentificationError

    try:
        return _identify(args)
    except IdentificationError as exc:  # the arm left the envelope: say where, no trace
        print(f"nsmc identify: {exc}", file=sys.stderr)
        return 1


def _identify(args: argparse.Namespace) -> int:
    from . import ExperimentSettings, from_model, identify, identify_robot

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


def _check_main(args: argparse.Namespace) -> int:
    from .result import load_identification

    sc = _scenario(args.config)
    ident = None
    if args.identification:
        from .result import as_identification

        ident = as_identification(args.identification, int(sc.plant.n_joints),
                                  "--identification")
    else:
        given = sc.config.get("controller", {}).get("identification")
        if isinstance(given, str):
            p = Path(given)
            ident = load_identification(p if p.is_absolute() else Path(args.config).parent / p,
                                        "controller.identification")
    lines = check_lines(sc, ident)
    for line in lines:
        print(f"nsmc check: {line}")
    if not lines:
        print("nsmc check: feasible within the torque limits; the sample time suits the "
              "arm's loop")
    return 1 if any(x.startswith("infeasible") for x in lines) else 0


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
    c = sub.add_parser("check", help="is the task feasible and the sample time fast "
                       "enough for this arm?", description=__doc__,
                       formatter_class=HelpFormatter)
    c.add_argument("config", help="the scenario config")
    c.add_argument("--identification", metavar="FILE", default=None,
                   help="an identification JSON (default: the config's "
                        "controller.identification, else the plant's model)")
    c.set_defaults(func=_check_main)
