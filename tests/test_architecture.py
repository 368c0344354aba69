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


def _imports(importer: str, tree: ast.AST | None = None) -> list[tuple[str, str | None]]:
    """(module, imported name or None) of every import in ``importer`` (or in ``tree``
    read as if it were that module's source)."""
    is_package, own = MODULES[importer]
    out: list[tuple[str, str | None]] = []
    for node in ast.walk(own if tree is None else tree):
        if isinstance(node, ast.Import):
            out += [(a.name, None) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = _resolve(importer, is_package, node)
            for a in node.names:
                sub = f"{module}.{a.name}"
                out.append((sub, None) if sub in MODULES else (module, a.name))
    return out


def _deps(importer: str, tree: ast.AST | None = None) -> set[str]:
    """The nsmc modules ``importer`` imports (a package import counts as its __init__)."""
    return {m for m, _ in _imports(importer, tree) if m in MODULES and m != importer}


def _private_imports(importer: str, tree: ast.AST | None = None) -> set[tuple[str, str]]:
    return {(mod, name) for mod, name in _imports(importer, tree)
            if mod in MODULES and mod != importer and name and name.startswith("_")
            and not name.startswith("__")}


def _graph() -> dict[str, set[str]]:
    graph = {m: _deps(m) for m in MODULES}
    # a package's __init__ re-exports its own modules: not an edge of a cycle
    for m, (is_package, _) in MODULES.items():
        if is_package:
            graph[m] = {d for d in graph[m] if not d.startswith(m + ".")}
    return graph


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """Modules that import each other in a circle, or None (depth-first search)."""
    done: set[str] = set()
    on_path: list[str] = []

    def visit(node: str) -> list[str] | None:
        if node in on_path:
            return on_path[on_path.index(node):] + [node]
        if node in done:
            return None
        on_path.append(node)
        for nxt in sorted(graph.get(node, ())):
            cycle = visit(nxt)
            if cycle:
                return cycle
        on_path.pop()
        done.add(node)
        return None

    for node in sorted(graph):
        cycle = visit(node)
        if cycle:
            return cycle
    return None


def test_no_private_name_is_imported_across_modules():
    bad = {m: sorted(_private_imports(m)) for m in MODULES if _private_imports(m)}
    assert not bad, bad


def test_the_private_import_check_sees_the_old_shapes():
    """What the check would have caught: private names the package used to import."""
    old = ast.parse("from .pinocchio_plant import _joint_vector\n"
                    "from ..plants.two_link import _P_TAU_MAX, arm_bias\n")
    assert _private_imports("nsmc.plants.mujoco_plant", old) == {
        ("nsmc.plants.pinocchio_plant", "_joint_vector"),
        ("nsmc.plants.two_link", "_P_TAU_MAX")}


def test_the_import_graph_has_no_cycle():
    cycle = _find_cycle(_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_cycle_check_sees_a_cycle_made_by_a_lazy_import():
    """A function-level import back into the importer (the mujoco_plant <-> robots shape
    this package used to have) is an edge, and the search reports the cycle."""
    graph = _graph()
    tree = ast.parse("def two_link_arm():\n    from .mujoco_plant import MujocoPlant\n")
    graph["nsmc.plants.two_link_geometry"] |= _deps("nsmc.plants.two_link_geometry", tree)
    graph["nsmc.plants.mujoco_plant"].add("nsmc.plants.two_link_geometry")
    assert _find_cycle(graph) is not None


# the capability protocols (typing only, no plant) may be imported by any part
PROTOCOLS = {"nsmc.plants.base"}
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
    ("nsmc.experiments.pipeline", ("nsmc.studies.paper.preset", "nsmc.studies.paper.reproduce")),
    ("nsmc.scenario.config", ("nsmc.studies.paper.preset",)),
    ("nsmc.experiments.sweep", ("nsmc.studies.paper.preset",)),
]


@pytest.mark.parametrize(("prefix", "forbidden"), FORBIDDEN, ids=[f[0] for f in FORBIDDEN])
def test_data_flows_one_way(prefix, forbidden):
    bad = sorted((m, d) for m in MODULES if m == prefix or m.startswith(prefix + ".")
                 for d in _deps(m) if any(d == f or d.startswith(f + ".") for f in forbidden)
                 and d not in PROTOCOLS)
    assert not bad, bad


def test_the_analysis_sees_the_imports():
    """The checks above read real imports (guard against an empty graph)."""
    assert "nsmc.controllers.registry" in _deps("nsmc.controllers.nsmc")
    assert "nsmc.scenario.document" in _deps("nsmc.studies.paper.preset")
    assert ("nsmc.controllers.registry", "register_controller") in _imports(
        "nsmc.controllers.pd")
