"""Compile the closed loops a command will run in parallel worker processes.

Each registered controller class is its own cached specialisation of the compiled loop
(docs/architecture.md); with an empty numba cache a command that runs several
classes compiles them one after another. :func:`precompile` finds the specialisations
numba's on-disk cache lacks (a read of its index files, no compilation) and, when
``NSMC_COMPILE_WORKERS`` asks for two or more workers and two or more loops are
missing, compiles them in worker processes (one one-sample run each, ``spawn`` start
method), which write them into the shared cache; the command then loads them.
Anything going wrong in a worker only means the command compiles that loop itself, as
it would have anyway; so does a run that cannot be pickled (a Pinocchio plant holds
its module).

``NSMC_COMPILE_WORKERS`` sets the number of worker processes (at most the loops
missing; ``auto``: the CPUs this process may use). Unset, ``0`` or ``1``: the command
compiles in its own process. It is off by default: on the 2-core machine of
docs/performance.md, shared with other work, it did not shorten a cold
``nsmc reproduce --quick`` (the workers only take CPU time the rest of the machine
was using, and each compiles the kernels all loops share again).
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from ..compiled import is_cached
from ..controllers.registry import spec_of
from ..errors import ConfigError

WORKERS_ENV = "NSMC_COMPILE_WORKERS"


def loops_needed(plant: Any, controller: Any) -> list[tuple[Any, str]]:
    """(kernel, marker) pairs a run of ``controller`` on ``plant`` compiles: the
    compiled loop that runs it (:mod:`nsmc.sim.engines`) specialised for the
    controller's step, else the step itself (nothing for a controller with no
    registered kernel)."""
    from .engines import compiled_models

    spec = spec_of(type(controller))
    if spec is None:
        return []
    models = compiled_models(plant, controller)
    if models is not None:
        return [(models.loop.single, models.loop.step_ref(spec).key)]
    return [(spec.kernel, "")]


def missing(runs: Iterable[tuple[Any, Any]]) -> list[tuple[Any, Any]]:
    """One (plant, controller) run per compiled kernel the runs need that is not in
    numba's on-disk cache (``is_cached`` False; unknown counts as present)."""
    seen: set[tuple[int, str]] = set()
    todo = []
    for plant, controller in runs:
        for fn, marker in loops_needed(plant, controller):
            key = (id(fn), marker)
            if key in seen:
                continue
            seen.add(key)
            if is_cached(fn, marker) is False:
                todo.append((plant, controller))
    return todo


def workers_wanted(n_missing: int) -> int:
    """Worker processes for ``n_missing`` loops: ``NSMC_COMPILE_WORKERS`` (an integer
    >= 0 or ``auto``, the CPUs this process may use; else ConfigError; unset or empty:
    0), at most n_missing; 0 when fewer than two would run."""
    raw = os.environ.get(WORKERS_ENV, "").strip()
    if raw == "auto":
        affinity = getattr(os, "sched_getaffinity", None)
        wanted = len(affinity(0)) if affinity is not None else (os.cpu_count() or 1)
    elif raw:
        try:
            wanted = int(raw)
        except ValueError:
            wanted = -1
        if wanted < 0:
            raise ConfigError(WORKERS_ENV, raw,
                              "an integer >= 0 (0 or 1: no workers) or 'auto'")
    else:
        wanted = 0
    wanted = min(wanted, n_missing)
    return wanted if wanted >= 2 else 0


def _compile_one(plant: Any, controller: Any) -> str:
    """In a worker: one sample of ``controller`` on ``plant`` on the compiled engine,
    which compiles (and caches) its loop. Returns the controller's kind."""
    from ..trajectories import Sinusoid
    from .options import SimOptions
    from .simulator import engine_for, simulate

    m = int(plant.n_joints)
    Ts = controller.get_params().get("Ts") or SimOptions().Ts
    opts = SimOptions(Ts=float(Ts), substeps=1)
    c = controller.clone()
    if engine_for(plant, c, opts) == "compiled":
        ref = Sinusoid(amplitude=(0.0,) * m, frequency=(0.0,) * m,
                       offset=tuple(float(v) for v in _rest(plant, m)))
        simulate(plant, c, ref, opts.Ts, options=opts, engine="compiled")
    else:
        c.reset(0)
        z = np.zeros(m)
        c.step(0.0, z, z, z, z, z)
    return str(getattr(controller, "kind", type(controller).__name__))


def _rest(plant: Any, m: int) -> np.ndarray:
    model = getattr(plant, "model", None)
    try:
        import pinocchio

        if isinstance(model, pinocchio.Model):
            return np.asarray(pinocchio.neutral(model), float)[:m]
    except ImportError:
        pass
    return np.zeros(m)


def _picklable(pair: tuple[Any, Any]) -> bool:
    """A worker gets its run by pickle (a plant holding a module, e.g. Pinocchio's,
    cannot be sent: its loop is compiled by the command itself)."""
    import pickle

    try:
        pickle.dumps(pair)
    except Exception:  # noqa: BLE001 - any reason not to send it
        return False
    return True


def precompile(runs: Iterable[tuple[Any, Any]], workers: int | None = None) -> int:
    """Compile the loops ``runs`` (pairs of plant and controller) need and the cache
    lacks in parallel worker processes (module docstring); returns how many workers
    compiled successfully (0: nothing was done in parallel)."""
    todo = [pair for pair in missing(runs) if _picklable(pair)]
    n = workers if workers is not None else workers_wanted(len(todo))
    n = min(n, len(todo))
    if n < 2:
        return 0
    import multiprocessing

    done = 0
    try:
        with ProcessPoolExecutor(max_workers=n,
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = [pool.submit(_compile_one, p, c) for p, c in todo]
            for f in futures:
                try:
                    f.result()
                    done += 1
                except Exception:  # noqa: BLE001 - the command compiles it itself
                    pass
    except Exception:  # noqa: BLE001 - no workers (pickling, resources): compile inline
        return 0
    return done
