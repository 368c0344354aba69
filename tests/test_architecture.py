"""The house's module boundaries (docs/architecture.md), checked on the source.

Every import of every module of the package is read with ``ast`` (module level,
inside functions and under ``if TYPE_CHECKING`` alike), and:

- no module imports a private name (``_x``) from another nsmc module;
- the package's import graph has no cycle (lazy imports count: a cycle broken only by
  importing inside a function is still a cycle);
- data flows one way: controllers know no plant, simulator or experiment; plants no
  controller; the simulator no experiment; metrics, figures and reports no experiment
  and no simulator; generic modules know no preset (the paper).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import nsmc

SRC = Path(nsmc.__file__).parent


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): (p.name == "__init__.py", ast.parse(p.read_text()))
           for p in sorted(SRC.rglob("*.py"))}


def _resolve(importer: str, is_package: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = importer.split(".")
    base = base if is_package else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(importer: str) -> list[tuple[str, str | None]]:
    """(module, imported name or None) of every import in ``importer``."""
    is_package, tree = MODULES[importer]
    out: list[tuple[str, str | None]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, None) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = _resolve(importer, is_package, node)
            for a in node.names:
                sub = f"{module}.{a.name}"
                out.append((sub, None) if sub in MODULES else (module, a.name))
    return out


def _deps(importer: str) -> set[str]:
    """The nsmc modules ``importer`` imports (a package import counts as its __init__)."""
    return {m for m, _ in _imports(importer) if m in MODULES and m != importer}


def test_no_private_name_is_imported_across_modules():
    bad = [(imp, mod, name) for imp in MODULES for mod, name in _imports(imp)
           if mod in MODULES and mod != imp and name and name.startswith("_")
           and not name.startswith("__")]
    assert not bad, bad


def test_the_import_graph_has_no_cycle():
    graph = {m: _deps(m) for m in MODULES}
    # a package's __init__ re-exports its modules: an edge into a package stands for
    # an edge into the module that defines the name, so skip package -> own child edges
    for m, (is_package, _) in MODULES.items():
        if is_package:
            graph[m] = {d for d in graph[m] if not d.startswith(m + ".")}
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for d in sorted(graph[node]):
            if state.get(d) == 1:
                cycles.append(path[path.index(d):] + [d] if d in path else [node, d])
            elif d not in state:
                visit(d, path + [d])
        state[node] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, cycles


FORBIDDEN = [
    # (modules under this prefix, must not import modules under these prefixes)
    ("nsmc.controllers", ("nsmc.plants", "nsmc.sim", "nsmc.experiments", "nsmc.metrics",
                          "nsmc.plots", "nsmc.report")),
    ("nsmc.plants", ("nsmc.controllers", "nsmc.sim", "nsmc.experiments", "nsmc.metrics")),
    ("nsmc.sim", ("nsmc.experiments", "nsmc.metrics", "nsmc.plots", "nsmc.report")),
    ("nsmc.metrics", ("nsmc.experiments", "nsmc.plots", "nsmc.report", "nsmc.sim.simulator")),
    ("nsmc.figures", ("nsmc.experiments", "nsmc.sim.simulator")),
    ("nsmc.plots", ("nsmc.experiments", "nsmc.sim.simulator", "nsmc.report")),
    ("nsmc.report", ("nsmc.experiments", "nsmc.sim", "nsmc.plots")),
    ("nsmc.trajectories", ("nsmc.controllers", "nsmc.plants", "nsmc.sim")),
    ("nsmc.experiments.pipeline", ("nsmc.experiments.paper", "nsmc.experiments.reproduce")),
    ("nsmc.experiments.config", ("nsmc.experiments.paper",)),
    ("nsmc.experiments.sweep", ("nsmc.experiments.paper",)),
]


@pytest.mark.parametrize(("prefix", "forbidden"), FORBIDDEN, ids=[f[0] for f in FORBIDDEN])
def test_data_flows_one_way(prefix, forbidden):
    bad = sorted((m, d) for m in MODULES if m == prefix or m.startswith(prefix + ".")
                 for d in _deps(m) if any(d == f or d.startswith(f + ".") for f in forbidden))
    assert not bad, bad


def test_the_analysis_sees_the_imports():
    """The checks above read real imports (guard against an empty graph)."""
    assert "nsmc.controllers.registry" in _deps("nsmc.controllers.nsmc")
    assert "nsmc.experiments.pipeline" in _deps("nsmc.experiments.paper")
    assert ("nsmc.controllers.registry", "register_controller") in _imports(
        "nsmc.controllers.pd")
