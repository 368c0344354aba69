"""The documentation site: ``mkdocs build --strict`` passes (a warning fails it, an
internal link to a missing page or anchor is a warning), it has every page of the
nav, a broken link does fail it, the hooks leave code alone, and the built home page,
an API page and a tutorial open in Debian's headless Chromium (served on the loopback
interface, as a web server would) with no console error, show their content, and are
written as screenshots (to NSMC_SCREENSHOT_DIR if set, else the test's folder).

The build takes about 6 s, so these run with ``--runslow`` (``make docs-check``, which
CI runs after ``make test``); the hook's test is in the default run.
"""

from __future__ import annotations

import functools
import http.server
import importlib.util
import os
import shutil
import struct
import subprocess
import sys
import threading
import zlib
from pathlib import Path

import pytest
from headless_chromium import Page, chromium_binary

ROOT = Path(__file__).resolve().parents[1]


def _hooks():
    spec = importlib.util.spec_from_file_location("nsmc_mkdocs_hooks", ROOT / "mkdocs_hooks.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_sphinx_roles_become_code():
    pytest.importorskip("griffe")
    role = _hooks()._ROLE
    sub = _hooks()._role
    text = "see :class:`~nsmc.plants.base.Plant` and :func:`nsmc.sim.simulate`, :meth:`.x`"
    assert role.sub(sub, text) == "see `Plant` and `nsmc.sim.simulate`, `x`"


def test_the_matrix_hook_codes_matrices_and_leaves_code_alone():
    pytest.importorskip("griffe")
    hook = _hooks().on_page_markdown
    text = ("| K | [[400 0] [0 135]] | x |\n```\n[[1 2] [3 4]]\n```\n"
            "a [link](page.md) and `[[5 6] [7 8]]` and [[1.5 -1] [-1 2e3]]\n")
    out = hook(text)
    assert "| K | `[[400 0] [0 135]]` | x |" in out
    assert "```\n[[1 2] [3 4]]\n```" in out  # fenced code untouched
    assert "[link](page.md)" in out and "`[[5 6] [7 8]]`" in out
    assert "`[[1.5 -1] [-1 2e3]]`" in out


def _build(config: Path, site: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f",
                           str(config), "-d", str(site)], capture_output=True, text=True,
                          env=env, cwd=config.parent, timeout=600)


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    pytest.importorskip("mkdocs")
    out = tmp_path_factory.mktemp("site")
    done = _build(ROOT / "mkdocs.yml", out)
    assert done.returncode == 0, done.stderr[-4000:]
    return out


@pytest.mark.slow
def test_strict_build_has_every_page(site):
    pages = sorted(p.relative_to(site).as_posix() for p in site.rglob("index.html"))
    assert len(pages) >= 39, pages
    for name in ("tutorials/reproduce_the_paper", "tutorials/your_urdf_arm",
                 "tutorials/compare_controllers", "tutorials/to_c_and_a_robot",
                 "tutorials/reinforcement_learning", "guide/own_plant", "glossary",
                 "api/sim", "api/plants", "api/envs", "reproduction", "suite"):
        assert (site / name / "index.html").is_file(), name
    api = (site / "api" / "sim" / "index.html").read_text()
    assert 'id="nsmc.sim.simulator.simulate"' in api  # generated from the docstring
    assert "continue_from" in api


@pytest.mark.slow
def test_a_broken_internal_link_fails_the_build(tmp_path):
    pytest.importorskip("mkdocs")
    shutil.copytree(ROOT / "docs", tmp_path / "docs")
    shutil.copy(ROOT / "mkdocs.yml", tmp_path / "mkdocs.yml")
    shutil.copy(ROOT / "mkdocs_hooks.py", tmp_path / "mkdocs_hooks.py")
    (tmp_path / "src").symlink_to(ROOT / "src")
    page = tmp_path / "docs" / "glossary.md"
    page.write_text(page.read_text() + "\nSee [the missing page](no_such_page.md).\n")
    done = _build(tmp_path / "mkdocs.yml", tmp_path / "site")
    assert done.returncode != 0
    assert "no_such_page.md" in done.stderr


def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def _distinct_rows(data: bytes) -> int:
    """How many distinct scanlines the PNG has (a blank page has one)."""
    w, h = _png_size(data)
    pos, idat = 8, b""
    while pos < len(data):
        n = struct.unpack(">I", data[pos:pos + 4])[0]
        kind = data[pos + 4:pos + 8]
        if kind == b"IDAT":
            idat += data[pos + 8:pos + 8 + n]
        pos += 12 + n
    raw = zlib.decompress(idat)
    stride = len(raw) // h
    return len({raw[i * stride + 1:(i + 1) * stride] for i in range(h)})


@pytest.mark.slow
@pytest.mark.parametrize(("page", "heading", "text"), [
    ("index.html", "nsmc", "Start here"),
    ("api/sim/index.html", "Simulation", "continue_from"),
    ("tutorials/reinforcement_learning/index.html", "A reinforcement-learning loop",
     "SyncVectorEnv"),
])
def test_pages_in_headless_chromium(site, tmp_path, page, heading, text):
    binary = chromium_binary()
    if binary is None:
        pytest.skip("chromium is not installed (Debian: apt-get install chromium)")
    shots = Path(os.environ.get("NSMC_SCREENSHOT_DIR", tmp_path))
    shots.mkdir(parents=True, exist_ok=True)
    handler = functools.partial(_Quiet, directory=str(site))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        _look(binary, f"http://127.0.0.1:{server.server_port}/{page}", shots, page, heading,
              text)
    finally:
        server.shutdown()
        server.server_close()


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args: object) -> None:
        pass


def _look(binary, url, shots, page, heading, text):
    with Page(binary, width=1280, height=900) as tab:
        tab.open_url(url)
        h1 = tab.evaluate("document.querySelector('article h1').textContent")
        assert h1.replace("\u00b6", "").strip() == heading  # without the permalink sign
        assert text in tab.evaluate("document.body.innerText")
        assert tab.evaluate("document.querySelectorAll('.md-nav__link').length") > 30
        png = tab.screenshot(shots / f"docs_{page.split('/')[0].replace('.html', '')}"
                                      f"_{Path(page).parent.name or 'home'}.png")
        errors = list(tab.errors)
    assert errors == []
    data = png.read_bytes()
    assert _png_size(data) == (1280, 900)
    assert _distinct_rows(data) > 100  # drawn, not blank
