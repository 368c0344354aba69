"""The parallel runner: Dask tasks on local processes, threads or a cluster.

What the resumable grids (``nsmc sweep``, the studies, ``nsmc suite``) share: the
scheduler named by ``--scheduler`` (:data:`SCHEDULERS` or a distributed scheduler's
address, :func:`scheduler_client`), :func:`compute_tasks` (``dask.delayed`` tasks run in
order, workers that die with their parent, a progress bar), :func:`folder_lock` (one
writer per output folder) and :func:`study_points` (a locked ``points/`` folder cleared
of what a killed run was writing). It knows no config, controller or preset: a task is
whatever its caller delays.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..io import remove_stale_temporaries

SCHEDULERS = ("processes", "threads", "synchronous")


def check_scheduler(scheduler: Any) -> None:
    if not (isinstance(scheduler, str) and (
            scheduler in SCHEDULERS
            or scheduler.startswith(("tcp://", "tls://", "inproc://", "ucx://")))):
        raise ConfigError("--scheduler", scheduler,
                          f"one of {SCHEDULERS} or a Dask scheduler address (tcp://host:port)")


#: seconds to wait for a distributed scheduler before refusing its address
SCHEDULER_TIMEOUT = 10.0


def scheduler_client(scheduler: str, workers: int | None) -> Any:
    check_scheduler(scheduler)
    if scheduler in SCHEDULERS:
        return None
    from distributed import Client

    try:
        return Client(scheduler, timeout=SCHEDULER_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise ConfigError("--scheduler", scheduler,
                          f"a reachable Dask scheduler (none answered within "
                          f"{SCHEDULER_TIMEOUT:g} s: {type(exc).__name__})") from None


def die_with_parent() -> None:
    """Worker initialiser: the worker gets SIGKILL when the sweep's process dies (Linux
    prctl PR_SET_PDEATHSIG), so a killed sweep leaves no worker running points."""
    import ctypes
    import signal

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))
    except (OSError, AttributeError):  # not Linux: workers end when their pool does
        pass


def compute_tasks(tasks: list[Any], scheduler: str, client: Any, workers: int | None,
                  progress: bool, what: str = "task") -> list[Any]:
    """Run ``dask.delayed`` tasks and return their results, in order: on ``client`` (a
    distributed scheduler, from :func:`scheduler_client`) with a bar of finished tasks,
    else on the local ``scheduler`` (processes die with this one) with dask's bar; bars
    on stderr."""
    import dask

    if not tasks:
        return []
    if client is not None:
        futures = client.compute(tasks)
        if progress:
            from distributed import as_completed
            from tqdm import tqdm

            for f in tqdm(as_completed(futures), total=len(futures), desc=what,
                          unit=what, file=sys.stderr):
                f.result()
        return list(client.gather(futures))
    kw: dict[str, Any] = {"scheduler": scheduler}
    if scheduler == "processes":
        kw["initializer"] = die_with_parent  # workers die with this process
        if workers:
            kw["num_workers"] = workers
    bar: Any = contextlib.nullcontext()
    if progress:
        from dask.diagnostics import ProgressBar

        bar = ProgressBar(minimum=1.0, dt=1.0, out=sys.stderr)
    with bar:
        return list(dask.compute(*tasks, **kw))


@contextlib.contextmanager
def folder_lock(out: Path, what: str = "sweep") -> Iterator[None]:
    """Hold an exclusive lock on ``out/.<what>.lock`` (ConfigError if another ``what``
    into the same folder holds it); released when the process ends, even by SIGKILL."""
    import fcntl

    fd = os.open(out / f".{what}.lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ConfigError("--out", str(out), f"a folder no other {what} is writing to "
                                                 "(one is running now)") from None
        yield
    finally:
        os.close(fd)


@contextlib.contextmanager
def study_points(out: Path, what: str, scheduler: str, workers: int | None
                 ) -> Iterator[Any]:
    """The ``points`` folder of a resumable study in ``out``, locked for ``what`` and
    cleared of what a killed study was writing; yields the distributed client (None for
    a local scheduler), closed at the end."""
    client = scheduler_client(scheduler, workers)
    try:
        (out / "points").mkdir(parents=True, exist_ok=True)
        with folder_lock(out, what):
            remove_stale_temporaries(out / "points")
            yield client
    finally:
        if client is not None:
            client.close()
