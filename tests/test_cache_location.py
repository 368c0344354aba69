"""Compiled kernels find a cache folder wherever nsmc is installed.

A read-only install (no writable ``__pycache__``), an unwritable home (no user cache
folder) and an unusable ``NUMBA_CACHE_DIR``: ``import nsmc`` still works, silently, and
the kernels are cached in the user's private folder in the temporary directory; if that
folder is not the user's alone (another user could plant pickles in it), nothing is
read from it and the run goes on with a one-line warning. Simulated as any user,
root included: the unwritable places are paths below a regular file, and
``__pycache__`` is a regular file in every package folder of a copy of the package.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import nsmc

PROBE = """
import nsmc.sim, nsmc.controllers.switching as sw
from nsmc.compiled import cache_folder
assert sw.sign0(-2.0) == -1.0           # compiles, and writes the cache if it can
print(cache_folder(sw.sign0))
"""


def _read_only_install(tmp_path: Path) -> Path:
    site = tmp_path / "site"
    shutil.copytree(Path(nsmc.__file__).parent, site / "nsmc",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for folder in [site / "nsmc", *(p for p in (site / "nsmc").rglob("*") if p.is_dir())]:
        (folder / "__pycache__").write_text("")  # numba cannot make its folder here
    return site


def _run(tmp_path: Path, site: Path) -> subprocess.CompletedProcess[str]:
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(PYTHONPATH=str(site), PYTHONDONTWRITEBYTECODE="1", TMPDIR=str(tmp_path / "tmp"),
               HOME=str(blocker / "home"), XDG_CACHE_HOME=str(blocker / "cache"),
               NUMBA_CACHE_DIR=str(blocker / "numba"))
    return subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=300)


def _private(tmp_path: Path) -> Path:
    return tmp_path / "tmp" / f"nsmc-numba-cache-{os.getuid()}"


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX ownership checks")
def test_no_writable_numba_location_falls_back_to_a_private_folder(tmp_path):
    site = _read_only_install(tmp_path)
    (tmp_path / "tmp").mkdir()
    proc = _run(tmp_path, site)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""  # a working cache: nothing to say
    folder = Path(proc.stdout.strip())
    assert folder.parent == _private(tmp_path)
    assert _private(tmp_path).stat().st_mode & 0o777 == 0o700
    assert list(folder.glob("switching.sign0-*.nbi")) and list(folder.glob("*.nbc"))
    # a second process finds it again (and the install stays untouched)
    again = _run(tmp_path, site)
    assert again.returncode == 0 and Path(again.stdout.strip()) == folder
    assert all((p / "__pycache__").is_file() for p in (site / "nsmc").iterdir() if p.is_dir())


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX ownership checks")
def test_a_shared_fallback_folder_is_not_used_and_one_line_says_so(tmp_path):
    site = _read_only_install(tmp_path)
    shared = _private(tmp_path)
    shared.mkdir(parents=True)
    shared.chmod(0o777)  # anyone could have written pickles into it
    proc = _run(tmp_path, site)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "CacheWarning" in lines[0] and "NUMBA_CACHE_DIR" in lines[0]
    assert "Traceback" not in proc.stderr
    assert list(shared.iterdir()) == []  # nothing read from or written to it
    # the per-process folder was removed at exit: nothing left behind
    assert sorted(p.name for p in (tmp_path / "tmp").iterdir()) == [shared.name]
