"""Parallel compilation of the closed loops a command will run (nsmc.sim.precompile)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from nsmc.controllers import PD, SMC
from nsmc.errors import ConfigError
from nsmc.plants import TwoLinkArm
from nsmc.sim import precompile as pc
from nsmc.sim import simulate
from nsmc.trajectories import paper_reference

ARM = TwoLinkArm.paper()


def test_nothing_missing_once_a_loop_has_run():
    """After a run the loop is in the cache: nothing to compile, no workers started."""
    simulate(ARM, PD(), paper_reference(), 0.004)
    runs = [(ARM, PD()), (ARM, PD(Kp=(10.0, 1.0)))]
    assert pc.missing(runs) == []
    assert pc.precompile(runs) == 0


def test_one_run_per_missing_loop(monkeypatch):
    """Two controllers of one class need one loop; another class a second one."""
    monkeypatch.setattr(pc, "is_cached", lambda fn, marker="": False)
    runs = [(ARM, PD()), (ARM, PD(Kp=(10.0, 1.0))), (ARM, SMC(nominal=TwoLinkArm.paper()))]
    todo = pc.missing(runs)
    assert [type(c) for _, c in todo] == [PD, SMC]


@pytest.mark.parametrize("value, expected", [("", 0), ("0", 0), ("1", 0), ("2", 2),
                                             ("8", 3)])
def test_workers_from_the_environment(monkeypatch, value, expected):
    monkeypatch.setenv(pc.WORKERS_ENV, value)
    assert pc.workers_wanted(3) == expected


def test_off_unless_asked(monkeypatch):
    monkeypatch.delenv(pc.WORKERS_ENV, raising=False)
    assert pc.workers_wanted(5) == 0
    monkeypatch.setenv(pc.WORKERS_ENV, "auto")
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    expected = min(cpus, 5)
    assert pc.workers_wanted(5) == (expected if expected >= 2 else 0)
    assert pc.workers_wanted(1) == 0


def test_bad_worker_count_is_a_config_error(monkeypatch):
    monkeypatch.setenv(pc.WORKERS_ENV, "many")
    with pytest.raises(ConfigError, match=pc.WORKERS_ENV):
        pc.workers_wanted(3)


@pytest.mark.slow
def test_workers_fill_an_empty_cache(tmp_path):
    """With an empty cache two workers compile both loops; the command finds them."""
    script = """
import json
from nsmc.controllers import PD, SMC
from nsmc.plants import TwoLinkArm
from nsmc.sim import precompile as pc
arm = TwoLinkArm.paper()
runs = [(arm, PD()), (arm, SMC(nominal=TwoLinkArm.paper()))]
before = len(pc.missing(runs))
done = pc.precompile(runs, workers=2)
print(json.dumps([before, done, len(pc.missing(runs))]))
"""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", script], env=env, check=True,
                         capture_output=True, text=True).stdout
    assert json.loads(out.strip().splitlines()[-1]) == [2, 2, 0]
