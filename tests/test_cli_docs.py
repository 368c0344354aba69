"""The command line as documented: README's synopsis against argparse, plain help.

Every subcommand the ``nsmc`` parser has (whichever modules are installed) has a line in
README.md's "Command line" block listing every one of its flags, each choice of a flag
with fixed choices and every sweep scheduler; a flag the README shows exists. No
``--help`` shows reST markup, and ``sweep --help`` keeps its TOML example's lines. A
cold numba cache is announced once on stderr before compiling; a warm one is quiet.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from nsmc.cli import build_parser, main
from nsmc.experiments import cold_start
from nsmc.experiments.parallel import SCHEDULERS

README = Path(__file__).resolve().parents[1] / "README.md"
FLAG = re.compile(r"(?<![\w-])(--[a-z][a-z0-9-]*)")
MARKUP = re.compile(r"``|:(?:func|mod|class|meth|attr|data|ref|doc):`|\w::$", re.MULTILINE)


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _readme_entries() -> dict[str, str]:
    """Command -> its synopsis text (a line ``nsmc NAME ...`` and the indented lines
    after it) from README's "Command line" block."""
    text = README.read_text(encoding="utf-8")
    block = text.split("## Command line", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    entries: dict[str, str] = {}
    current = None
    for line in block.splitlines():
        m = re.match(r"nsmc\s+(\S+)", line)
        if m:
            current = m.group(1)
            entries[current] = entries.get(current, "") + " " + line
        elif line[:1].isspace() and current is not None:
            entries[current] += " " + line
    return entries


SUBPARSERS = _subparsers()


def test_every_command_has_a_readme_line():
    missing = sorted(set(SUBPARSERS) - set(_readme_entries()))
    assert not missing, f"README.md 'Command line' lacks: {missing}"


@pytest.mark.parametrize("name", sorted(SUBPARSERS))
def test_readme_lists_every_flag_of(name):
    entry = _readme_entries().get(name)
    if entry is None:
        pytest.fail(f"README.md 'Command line' has no line for nsmc {name}")
    actions = [a for a in SUBPARSERS[name]._actions if not isinstance(a, argparse._HelpAction)]
    flags = {o for a in actions for o in a.option_strings if o.startswith("--")}
    shown = set(FLAG.findall(entry))
    assert not flags - shown, f"nsmc {name}: README misses {sorted(flags - shown)}"
    assert not shown - flags, f"nsmc {name}: README shows unknown {sorted(shown - flags)}"
    for a in actions:
        for choice in a.choices or ():
            assert re.search(rf"(?<![\w-]){re.escape(str(choice))}(?![\w-])", entry), \
                f"nsmc {name}: README misses {a.option_strings[0]} choice {choice!r}"
    if name == "sweep":
        for scheduler in SCHEDULERS:
            assert scheduler in entry, f"README misses the {scheduler} scheduler"


@pytest.mark.parametrize("name", sorted(SUBPARSERS))
def test_help_has_no_rest_markup(name):
    text = SUBPARSERS[name].format_help()
    found = [line for line in text.splitlines() if MARKUP.search(line)]
    assert not found, f"nsmc {name} --help shows markup: {found}"


def test_sweep_help_keeps_the_toml_example_as_lines():
    lines = [x.strip() for x in SUBPARSERS["sweep"].format_help().splitlines()]
    i = lines.index("[sweep]")
    assert lines[i + 1].startswith('"controller.mu" = [') and lines[i + 2].startswith(
        '"change.payload" = [')


# --- the compile notice -------------------------------------------------------------------
CONFIG = '[controller]\nkind = "pd"\n[run]\nduration = 0.1\n'


def test_a_warm_cache_is_quiet(tmp_path, capsys):
    cfg = tmp_path / "pd.toml"
    cfg.write_text(CONFIG)
    assert main(["run", str(cfg), "--out", str(tmp_path / "a"), "--no-progress"]) == 0
    capsys.readouterr()  # the first run compiled (or loaded) the kernels
    assert main(["run", str(cfg), "--out", str(tmp_path / "b")]) == 0
    assert cold_start.MESSAGE not in capsys.readouterr().err


def test_a_cold_cache_is_said_once_before_the_run(tmp_path, capsys, monkeypatch):
    """Every kernel reported missing from the cache: one line, before the progress bar."""
    seen = []
    monkeypatch.setattr(cold_start, "is_cached", lambda fn, marker="": seen.append(fn) or False)
    cfg = tmp_path / "pd.toml"
    cfg.write_text(CONFIG)
    assert main(["run", str(cfg), "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert err.count(cold_start.MESSAGE) == 1 and err.startswith(cold_start.MESSAGE)
    assert seen  # the loop's index was looked at
    # --no-progress keeps stderr for errors only
    assert main(["run", str(cfg), "--out", str(tmp_path / "p"), "--no-progress"]) == 0
    assert cold_start.MESSAGE not in capsys.readouterr().err


def test_bench_quick_runtime_is_the_same_in_its_help_and_the_docs():
    import importlib.util

    root = README.parent
    spec = importlib.util.spec_from_file_location("nsmc_bench_cli", root / "benchmarks"
                                                  / "bench.py")
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    quick = next(a for a in bench.build_parser()._actions if "--quick" in a.option_strings)
    said = re.search(r"about [^,:;]+? on \d+ cores", quick.help)
    assert said, quick.help
    for doc in ("docs/performance.md", "benchmarks/README.md"):
        line = next(x for x in (root / doc).read_text().splitlines() if "bench.py --quick" in x)
        assert said.group(0) in line, (doc, line)


@pytest.mark.slow
def test_a_real_cold_cache_is_said_once_and_then_never(tmp_path):
    """A fresh numba cache folder: the first run says it compiles, the second is quiet."""
    import os
    import subprocess
    import sys

    cfg = tmp_path / "pd.toml"
    cfg.write_text(CONFIG)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    errs = []
    for out in ("a", "b"):
        proc = subprocess.run([sys.executable, "-m", "nsmc.cli", "run", str(cfg), "--out",
                               str(tmp_path / out)], capture_output=True, text=True, env=env,
                              timeout=600)
        assert proc.returncode == 0, proc.stderr
        errs.append(proc.stderr)
    assert errs[0].count(cold_start.MESSAGE) == 1 and errs[0].startswith(cold_start.MESSAGE)
    assert cold_start.MESSAGE not in errs[1]
