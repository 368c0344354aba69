"""The tutorials run as written.

Every fenced block of a page in ``docs/tutorials/`` whose info string is ``bash`` or
``python`` is executed, in the page's order, in one scratch folder per page holding a
copy of the checkout's ``examples/`` (``console`` blocks are shown, not run: the long
full runs). A bash block runs under ``bash -euo pipefail`` with this interpreter's
``nsmc`` first on PATH; a python block runs as a script with this interpreter. A block
that exits non-zero fails the page, with its output. The pages take minutes in all, so
they are opt-in (``--runslow``; ``make docs-check`` runs them, and CI runs that).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TUTORIALS = sorted((ROOT / "docs" / "tutorials").glob("*.md"))
FENCE = re.compile(r"^```(\w+)[^\n]*\n(.*?)^```\s*$", re.S | re.M)
RUN = ("bash", "python")


def blocks(page: Path) -> list[tuple[str, str]]:
    """(language, code) of the page's runnable blocks, in order."""
    return [(m.group(1), m.group(2)) for m in FENCE.finditer(page.read_text())
            if m.group(1) in RUN]


def test_every_tutorial_has_runnable_code():
    assert len(TUTORIALS) >= 5, TUTORIALS
    for page in TUTORIALS:
        assert blocks(page), f"{page.name} has no bash or python block"


def test_the_block_reader_keeps_order_and_skips_console():
    text = "a\n```bash\necho 1\n```\n```console\nmake demo\n```\n```python\nprint(2)\n```\n"
    page = Path(os.devnull)
    found = [(m.group(1), m.group(2)) for m in FENCE.finditer(text) if m.group(1) in RUN]
    assert found == [("bash", "echo 1\n"), ("python", "print(2)\n")], page


@pytest.mark.slow
@pytest.mark.parametrize("page", TUTORIALS, ids=[p.stem for p in TUTORIALS])
def test_tutorial_runs_as_written(page, tmp_path):
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env.setdefault("NUMBA_CACHE_DIR", str(ROOT / ".numba_cache"))
    env["MPLBACKEND"] = "Agg"
    for i, (lang, code) in enumerate(blocks(page)):
        script = tmp_path / f"block{i}.{'sh' if lang == 'bash' else 'py'}"
        script.write_text(code)
        cmd = (["bash", "-euo", "pipefail", str(script)] if lang == "bash"
               else [sys.executable, str(script)])
        done = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=900)
        assert done.returncode == 0, (
            f"{page.name} block {i} ({lang}) exited {done.returncode}:\n{code}\n"
            f"--- stdout\n{done.stdout[-3000:]}\n--- stderr\n{done.stderr[-3000:]}")
