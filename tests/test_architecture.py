"""The house's module boundaries (docs/architecture.md), checked on the source.

Every import of every module of the package is read with ``ast`` (module level,
inside functions and under ``if TYPE_CHECKING`` alike), and:

- no module imports a private name (``_x``) from another nsmc module;
- the package's import graph has no cycle (lazy imports count: a cycle broken only by
  importing inside a function is still a cycle);
- data flows one way: controllers know no plant, simulator or experiment; plants no
  controller; the simulator no experiment; metrics, figures and reports no experiment
  and no simulator;
- the scenario (``nsmc.scenario``) knows no experiment, study or command; the generic
  framework (``nsmc.experiments``) no study and no preset; deploy and identify no
  experiment (beyond the scenario), study or command, the Gymnasium env no study but
  the suite (its episodes are the suite's runs); a study imports no other study (the
  paper, any-arm and suite packages share only the framework, the scenario and
  ``nsmc.studies.rule``);
- the command line (``nsmc.cli``) is imported by nothing else, no other module builds a
  parser, and a command module is thin: ``register`` and private helpers, no class and
  no public function (those belong to the library).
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


MODULES: dict[str, tuple[bool, ast.Module]] = {
    _module_name(p): (p.name == "__init__.py", ast.parse(p.read_text()))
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
FRAMEWORK = ("nsmc.scenario", "nsmc.experiments", "nsmc.studies", "nsmc.cli")
STUDIES = ("nsmc.studies.paper", "nsmc.studies.any_arm", "nsmc.studies.suite")
#: what sits above a study: it may not import these
ABOVE_STUDIES = ("nsmc.cli", "nsmc.deploy", "nsmc.envs")
FORBIDDEN = [
    # (modules under this prefix, must not import modules under these prefixes)
    ("nsmc.controllers", ("nsmc.plants", "nsmc.sim", "nsmc.metrics", "nsmc.plots",
                          "nsmc.report", *FRAMEWORK)),
    ("nsmc.plants", ("nsmc.controllers", "nsmc.sim", "nsmc.metrics", *FRAMEWORK)),
    ("nsmc.sim", ("nsmc.metrics", "nsmc.plots", "nsmc.report", *FRAMEWORK)),
    ("nsmc.metrics", ("nsmc.plots", "nsmc.report", "nsmc.sim.simulator", *FRAMEWORK)),
    ("nsmc.figures", ("nsmc.sim.simulator", *FRAMEWORK)),
    ("nsmc.plots", ("nsmc.sim.simulator", "nsmc.report", *FRAMEWORK)),
    ("nsmc.report", ("nsmc.sim", "nsmc.plots", *FRAMEWORK)),
    ("nsmc.trajectories", ("nsmc.controllers", "nsmc.plants", "nsmc.sim")),
    # the scenario and its config reading: what deploy, identify and the env stand on
    ("nsmc.scenario", ("nsmc.experiments", "nsmc.studies", "nsmc.cli", "nsmc.deploy",
                       "nsmc.envs")),
    # the generic framework: no study, no preset (the recommended rule's readings, the
    # paper's values)
    ("nsmc.experiments", ("nsmc.studies", "nsmc.cli", "nsmc.deploy", "nsmc.envs",
                          "nsmc.controllers.nsmc", "nsmc.controllers.paper_values")),
    ("nsmc.deploy", ("nsmc.experiments", "nsmc.studies", "nsmc.cli", "nsmc.envs")),
    # (identify runs its experiment on a robot through deploy's packets)
    ("nsmc.identify", ("nsmc.experiments", "nsmc.studies", "nsmc.cli", "nsmc.envs")),
    # an episode of the env is a run of the suite's grid (nsmc.studies.suite.run)
    ("nsmc.envs", ("nsmc.experiments", "nsmc.cli", "nsmc.studies.paper",
                   "nsmc.studies.any_arm")),
    ("nsmc.studies.rule", (*STUDIES, *ABOVE_STUDIES)),
    *[(study, (*(s for s in STUDIES if s != study), *ABOVE_STUDIES)) for study in STUDIES],
]


@pytest.mark.parametrize(("prefix", "forbidden"), FORBIDDEN, ids=[f[0] for f in FORBIDDEN])
def test_data_flows_one_way(prefix, forbidden):
    bad = sorted((m, d) for m in MODULES if m == prefix or m.startswith(prefix + ".")
                 for d in _deps(m) if any(d == f or d.startswith(f + ".") for f in forbidden)
                 and d not in PROTOCOLS)
    assert not bad, bad


def _violations(prefix: str, forbidden: tuple[str, ...], extra: dict[str, str] | None = None
                ) -> list[tuple[str, str]]:
    """(module, forbidden import) under ``prefix``; ``extra``: source added to a module."""
    out = []
    for m in MODULES:
        if not (m == prefix or m.startswith(prefix + ".")):
            continue
        deps = _deps(m) | (_deps(m, ast.parse(extra[m])) if extra and m in extra else set())
        out += [(m, d) for d in sorted(deps) if d not in PROTOCOLS
                and any(d == f or d.startswith(f + ".") for f in forbidden)]
    return out


def test_the_one_way_rules_see_a_broken_boundary():
    """Each new boundary fails on the import that would break it (the shapes this
    package had before its split: deploy on the pipeline, the sweep on NSMC's readings,
    the suite on the any-arm study, a study on the command line, ...)."""
    rules = dict(FORBIDDEN)
    shapes = [
        ("nsmc.deploy", "nsmc.deploy.serve",
         "from ..experiments.pipeline import run_experiment"),
        ("nsmc.experiments", "nsmc.experiments.sweep", "from ..controllers import nsmc"),
        ("nsmc.experiments", "nsmc.experiments.sweep",
         "from ..studies.rule import recommended_rule"),
        ("nsmc.studies.suite", "nsmc.studies.suite.run",
         "from ..any_arm.evaluate import evaluate_arm"),
        ("nsmc.studies.paper", "nsmc.studies.paper.reproduce",
         "from ...cli.format import HelpFormatter"),
        ("nsmc.envs", "nsmc.envs.tracking", "from ..studies.paper.preset import PaperScenario"),
        ("nsmc.scenario", "nsmc.scenario.config",
         "from ..experiments.pipeline import run_experiment"),
        ("nsmc.identify", "nsmc.identify.check", "from ..cli.identify import register"),
    ]
    for prefix, module, source in shapes:
        assert not _violations(prefix, rules[prefix]), prefix
        assert _violations(prefix, rules[prefix], {module: source}), (prefix, source)


#: modules of nsmc.cli that are not commands
COMMAND_HELPERS = {"nsmc.cli", "nsmc.cli.__main__", "nsmc.cli.format", "nsmc.cli.options"}


def _parser_calls(tree: ast.AST) -> list[str]:
    """Where ``tree`` builds a command-line parser (argparse's parser, subparsers or
    arguments)."""
    out = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Call):
            name = (n.func.attr if isinstance(n.func, ast.Attribute)
                    else n.func.id if isinstance(n.func, ast.Name) else "")
            if name in ("add_parser", "add_subparsers", "add_argument", "ArgumentParser"):
                out.append(name)
    return out


def _outside_cli(tree_of: dict[str, ast.Module] | None = None) -> dict[str, list[str]]:
    """Modules outside nsmc.cli that import it or build a parser."""
    bad: dict[str, list[str]] = {}
    for m, (_, tree) in MODULES.items():
        if m == "nsmc.cli" or m.startswith("nsmc.cli."):
            continue
        tree = (tree_of or {}).get(m, tree)
        found = sorted(d for d in _deps(m, tree) if d == "nsmc.cli" or d.startswith("nsmc.cli."))
        found += _parser_calls(tree)
        if found:
            bad[m] = found
    return bad


def test_only_the_command_line_parses_arguments():
    assert not _outside_cli()


def test_the_command_line_check_sees_a_parser_in_the_library():
    """A ``register`` left in a library module (the shape every command had before
    nsmc.cli), or a library module reaching up into the command line, fails."""
    leftover = ast.parse("def register(sub):\n    p = sub.add_parser('x')\n"
                         "    p.add_argument('--out')\n")
    upward = ast.parse("from ..cli.options import add_scheduler_arguments\n")
    assert _outside_cli({"nsmc.studies.suite.run": leftover}) == {
        "nsmc.studies.suite.run": ["add_parser", "add_argument"]}
    assert list(_outside_cli({"nsmc.experiments.sweep": upward})) == ["nsmc.experiments.sweep"]


def _thick(module: str, tree: ast.Module | None = None) -> list[str]:
    """What a command module holds beside ``register`` and private helpers: classes and
    public functions (library code)."""
    body = (MODULES[module][1] if tree is None else tree).body
    return [n.name for n in body if isinstance(n, ast.ClassDef)
            or (isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)
                and n.name != "register" and not n.name.startswith("_"))]


def test_every_command_module_is_thin_and_registered():
    from nsmc.cli import COMMANDS

    commands = sorted(m for m in MODULES if m.startswith("nsmc.cli.")
                      and m not in COMMAND_HELPERS)
    assert sorted(COMMANDS) == commands
    for m in commands:
        assert "register" in {n.name for n in MODULES[m][1].body
                              if isinstance(n, ast.FunctionDef)}, m
        assert not _thick(m), (m, _thick(m))


def test_the_thin_check_sees_library_code_in_a_command():
    """The suite's ``mode_from_args`` and the any-arm ``standard_main`` were public
    functions of the command's module; a class (a study's data) is library code too."""
    tree = ast.parse("def register(sub): ...\ndef standard_main(args): ...\n"
                     "class Mode: ...\ndef _main(args): ...\n")
    assert _thick("nsmc.cli.suite", tree) == ["standard_main", "Mode"]


def test_the_analysis_sees_the_imports():
    """The checks above read real imports (guard against an empty graph)."""
    assert "nsmc.controllers.registry" in _deps("nsmc.controllers.nsmc")
    assert "nsmc.scenario.document" in _deps("nsmc.studies.paper.preset")
    assert "nsmc.scenario" in _deps("nsmc.deploy.serve")
    assert "nsmc.studies.suite.run" in _deps("nsmc.envs.tracking")
    assert ("nsmc.controllers.registry", "register_controller") in _imports(
        "nsmc.controllers.pd")
