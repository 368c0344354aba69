"""nsmc export-c CONFIG.toml --out DIR [--state FILE] [--seed N] [--prefix NAME]
[--real double|float] [--clamp] [--nan-guard] [--example]: the controller of a scenario
config as plain C99.

The controller is built from the config exactly as nsmc run builds it (its preset sized
for the config's plant, reference and sample time, with the config's keys), and written
as DIR/nsmc_controller.h and DIR/nsmc_controller.c (see docs/deployment.md): the
hyperparameters baked in, the initial learned state from the seed (default: the
config's [run] seed) or from a learned state saved by Controller.save_state (--state,
a warm start).

For a firmware loop: --prefix names the public symbols and files (NAME_step,
NAME_controller.h; several exports link into one program), --real float builds in single
precision, --clamp limits tau to the config plant's tau_max, --nan-guard makes a
non-finite input give zero torque and a status with the state untouched, --example also
writes DIR/main.c, a fixed-rate loop around the export. The header states what the step
does with each.

Exit status: 0 when written; 2 for a bad config or option, a controller without a C
export or a nominal model without a closed form (one line on stderr naming the field).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..errors import ConfigError


def register(sub: Any) -> None:
    p = sub.add_parser("export-c", help="write a config's controller as C99 source "
                                        "(nsmc_controller.h, nsmc_controller.c)",
                       description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", help="scenario config (TOML), as for nsmc run")
    p.add_argument("--out", required=True, help="output folder for the two C files")
    p.add_argument("--state", default=None,
                   help="learned state file (.npz, Controller.save_state) to start from")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the initial learned state (default: the config's "
                        "[run] seed)")
    p.add_argument("--prefix", default="nsmc",
                   help="prefix of the exported names and files (default: nsmc)")
    p.add_argument("--real", default="double",
                   help="floating-point type of the export: double (default) or float")
    p.add_argument("--clamp", action="store_true",
                   help="clamp tau to the config plant's tau_max")
    p.add_argument("--nan-guard", action="store_true",
                   help="non-finite inputs: zero torque, state untouched, status returned")
    p.add_argument("--example", action="store_true",
                   help="also write DIR/main.c, an example fixed-rate loop")
    p.set_defaults(func=_main)


def _main(args: argparse.Namespace) -> int:
    import numpy as np

    from ..deploy.c_options import export_options
    from ..deploy.export_c import EXAMPLE_NAME, render, render_example, write_export
    from ..io import atomic_write_text
    from ..scenario.config import load_config, read_toml

    if "sweep" in read_toml(args.config):
        raise ConfigError("CONFIG", args.config, "a scenario without a [sweep] table")
    if args.seed is not None and args.seed < 0:
        raise ConfigError("--seed", args.seed, "an integer >= 0")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", str(out), "a folder")
    try:  # the options named as the flags
        export_options(1, prefix=args.prefix, real=args.real)
    except ConfigError as exc:
        raise ConfigError(f"--{exc.field}", exc.value, exc.allowed) from None
    sc = load_config(args.config)
    seed = sc.seed if args.seed is None else args.seed
    tau_max = None
    if args.clamp:
        tau_max = np.asarray(getattr(sc.plant, "tau_max", np.inf), dtype=float)
        if not np.all(np.isfinite(tau_max)) or np.any(tau_max <= 0):
            raise ConfigError("--clamp", tau_max.tolist(), "a plant with a finite, "
                                                           "positive tau_max per joint")
    header, source, info = render(sc.controller, seed=seed, state=args.state,
                                  prefix=args.prefix, real=args.real, tau_max=tau_max,
                                  nan_guard=args.nan_guard)
    h, c = write_export(out, header, source, info)
    wrote = f"{h} and {c}"
    if args.example:
        wrote = f"{h}, {c} and {atomic_write_text(out / EXAMPLE_NAME, render_example(info))}"
    start = f"state from {args.state}" if args.state else f"seed {seed}"
    print(f"{sc.name}: {sc.label} ({info['controller']}, {info['n_joints']} joints, "
          f"{info['state_size']} {args.real}s of state, {start}); wrote {wrote}")
    return 0
