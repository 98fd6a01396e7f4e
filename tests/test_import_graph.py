"""The package's imports form no cycle, and every import names a name's home module.

Every module under ``src/mixgail`` is parsed with ``ast`` (nothing is imported). Each import
of a mixgail name becomes an edge to the deepest module it names (``from mixgail.envs import
render`` -> ``mixgail.envs.render``; ``from mixgail.envs.render import caption_frame`` ->
``mixgail.envs.render``). Two graphs are checked:

* **import time**: the module-level imports, plus the implicit import of the parent packages
  of what they import (importing ``mixgail.data.rollout`` runs ``mixgail/data/__init__.py``
  first). Imports under ``if TYPE_CHECKING:`` never run and do not count here. A cycle here
  means that some module runs against a half-initialised other one, depending on which is
  imported first.
* **design**: every import, wherever it is: module level, inside a function or method, under
  ``if TYPE_CHECKING:``, and in the body of a module-level ``__getattr__`` (PEP 562). Each of
  those is a dependency of the module as written: a function-level import that closes a cycle
  only hides a layering problem until the function runs, an annotation names a class the
  module is written against, and a ``__getattr__`` serves what it imports as the module's own
  names (docs/DESIGN.md, "Conventions"). A lower module never reaches up, by any of them. The
  one ``__getattr__`` kind left is a package's facade (``mixgail.MixGAIL``,
  ``mixgail.data.to_transitions``), and it counts like any other import.

No module serves a name that moved away from it: every ``from mixgail.X import name`` in the
package, the tests, the benchmarks and the README / docs code names the module that defines
``name`` (or a package whose facade lists it in ``__all__``), and the old paths that were
served until issue 30 are gone.

A failure lists one cycle, each edge with the importing line.
"""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = "mixgail"

Graph = dict[str, dict[str, int]]
"""module -> {imported module: line of the import}; line 0 for a parent package's implicit import."""


def _modules() -> dict[str, tuple[Path, bool]]:
    """Dotted name -> (file, is a package ``__init__``) for every module of the package."""
    out = {}
    for path in sorted((SRC / PACKAGE).rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_package else parts)] = (path, is_package)
    return out


def _is_type_checking(node: ast.AST) -> bool:
    test = node.test if isinstance(node, ast.If) else None
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imported_names(node: ast.Import | ast.ImportFrom, package: str) -> list[str]:
    """The dotted names an import statement may bind, absolute (relative imports resolved)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if node.level:
        base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
        module = ".".join(base + ([node.module] if node.module else []))
    else:
        module = node.module or ""
    return [module] + [f"{module}.{alias.name}" for alias in node.names]


def _graph(design: bool) -> Graph:
    """The import-time graph, or (``design``) the design graph (module docstring)."""
    modules = _modules()

    def deepest(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: Graph = {name: {} for name in modules}
    for name, (path, is_package) in modules.items():
        package = name if is_package else name.rpartition(".")[0]
        edges = graph[name]

        def visit(node: ast.AST, module_level: bool) -> None:
            for child in ast.iter_child_nodes(node):
                if not design and _is_type_checking(child):
                    else_branch = child.orelse  # type: ignore[attr-defined]
                    visit(ast.Module(body=else_branch, type_ignores=[]), module_level)
                    continue
                in_function = isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
                if isinstance(child, (ast.Import, ast.ImportFrom)) and (module_level or design):
                    for imported in _imported_names(child, package):
                        target = deepest(imported) if imported.split(".")[0] == PACKAGE else None
                        if target is not None and target != name:
                            edges.setdefault(target, child.lineno)
                visit(child, module_level and not in_function)

        visit(ast.parse(path.read_text(), filename=str(path)), module_level=True)
        # Importing a.b.c first runs a and a.b, except the packages this module is inside
        # (they are already running: they are how this module was reached).
        for target in list(edges):
            parts = target.split(".")
            for i in range(1, len(parts)):
                parent = ".".join(parts[:i])
                if not (name + ".").startswith(parent + "."):
                    edges.setdefault(parent, 0)
    return graph


def _find_cycle(graph: Graph) -> list[str] | None:
    """One cycle as [m0, m1, ..., m0], or None (iterative depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: finished
    for root in sorted(graph):
        if state.get(root):
            continue
        path, stack = [root], [iter(sorted(graph[root]))]
        state[root] = 1
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif not state.get(nxt):
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(sorted(graph[nxt])))
    return None


def _describe(graph: Graph, cycle: list[str]) -> str:
    lines = []
    for a, b in zip(cycle, cycle[1:]):
        line = graph[a][b]
        where = "as its parent package" if line == 0 else f"line {line}"
        lines.append(f"  {a} imports {b} ({where})")
    return "import cycle:\n" + "\n".join(lines)


def test_the_graph_sees_the_package() -> None:
    """The parser finds the modules and the edges that are known to exist (a broken walk would
    pass the cycle tests vacuously)."""
    graph = _graph(design=True)
    assert len(graph) > 50
    assert "mixgail.rewards.cor_exact" in graph["mixgail.rewards.cor_knn"]
    assert "mixgail.envs.scripted" in graph["mixgail.drive"]
    assert "mixgail.trainers.rl" in graph["mixgail.experiments.datasets"]  # inside a function
    assert graph["mixgail.drive"].get("mixgail.envs") == 0  # the parent package of envs.render
    assert "mixgail.data.rollout" in graph["mixgail.evaluation"]  # under TYPE_CHECKING
    assert "mixgail.trainers.methods" in graph["mixgail"]  # in the facade's __getattr__
    assert "mixgail.data.demonstrations" in graph["mixgail.data"]  # likewise
    module_level = _graph(design=False)
    assert "mixgail.rewards.cor_knn" in module_level["mixgail.rewards.constraint"]
    assert "mixgail.trainers.rl" not in module_level["mixgail.experiments.datasets"]
    assert "mixgail.data.rollout" not in module_level["mixgail.evaluation"]
    assert "mixgail.trainers.methods" not in module_level["mixgail"]


def test_find_cycle_reports_a_cycle() -> None:
    graph = {"a": {"b": 1}, "b": {"c": 2}, "c": {"a": 3, "d": 4}, "d": {}}
    assert _find_cycle(graph) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b": 1}, "b": {}, "c": {"b": 2}}) is None


def test_module_level_imports_are_acyclic() -> None:
    graph = _graph(design=False)
    cycle = _find_cycle(graph)
    assert cycle is None, _describe(graph, cycle)


def test_imports_are_acyclic_counting_every_import() -> None:
    graph = _graph(design=True)
    cycle = _find_cycle(graph)
    assert cycle is None, _describe(graph, cycle)


def test_only_package_facades_have_a_module_getattr() -> None:
    """A module-level ``__getattr__`` outside a package ``__init__`` could only serve names
    from elsewhere under the module's own path: a shim (module docstring)."""
    hooks = [
        name for name, (path, is_package) in _modules().items()
        if not is_package and any(
            isinstance(node, ast.FunctionDef) and node.name == "__getattr__" for node in ast.parse(path.read_text()).body
        )
    ]
    assert not hooks, f"module __getattr__ outside a package facade: {hooks}"


REMOVED = [
    # (old module, name): names that moved and were served from their old module until issue 30
    ("mixgail.envs.render", "DriveRecord"),
    ("mixgail.envs.render", "drive_title"),
    ("mixgail.envs.render", "record_drive"),
    ("mixgail.envs.render", "record_policy_gif"),
    ("mixgail.envs.render", "write_animation"),
    ("mixgail.envs.torcs.install", "Check"),
    ("mixgail.envs.torcs.install", "doctor"),
    ("mixgail.envs.scripted", "pure_pursuit_steering"),
    ("mixgail.envs.scripted", "RCCarScriptedDriver"),
    ("mixgail.rewards.constraint", "compile_kernel"),
    ("mixgail.rewards.constraint", "FUSED_MAX_TWICE_POWER"),
    ("mixgail.rewards.constraint", "FORMS"),
    ("mixgail.rewards.constraint", "METHODS"),
    ("mixgail.trainers.rl", "ALGOS"),
    ("mixgail.trainers.rl", "EXPERT_PRESETS"),
    ("mixgail.cli.console", "console_progress"),
    ("mixgail.cli.console", "pairs_sink"),
    ("mixgail.cli.experiments", "SET_BY_EXPERIMENT"),
    ("mixgail.data.score_reference", "measure_score_reference"),
    ("mixgail.data.score_reference", "reference_from_driver"),
]


@pytest.mark.parametrize(("old", "name"), REMOVED)
def test_removed_old_paths_are_gone(old: str, name: str) -> None:
    """No module hook or alias serves them any more: their home is the only path."""
    with pytest.raises(AttributeError, match="no attribute"):
        getattr(importlib.import_module(old), name)


ROOT = SRC.parent


def _bound_names(path: Path) -> tuple[set[str], set[str]]:
    """(names a module defines, names it only imports) at its top level (``if`` / ``try``
    blocks included)."""
    defined: set[str] = set()
    imported: set[str] = set()

    def walk(body: list[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                defined.add(node.name)
            elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                defined.update(n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name))
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                imported.update((a.asname or a.name).split(".")[0] for a in node.names)
            elif isinstance(node, (ast.If, ast.Try)):
                walk(node.body)
                walk(node.orelse)
                for handler in getattr(node, "handlers", []):
                    walk(handler.body)

    walk(ast.parse(path.read_text(), filename=str(path)).body)
    return defined, imported - defined


def _facade(path: Path) -> set[str]:
    """The names a package's ``__init__`` lists in ``__all__`` (served by its ``__getattr__``)."""
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            return {ast.literal_eval(e) for e in node.value.elts}  # type: ignore[attr-defined]
    return set()


def _code() -> list[tuple[str, str]]:
    """(where, source) of the Python in the repository: modules, tests, benchmarks, and the
    ``python`` code blocks of the README and docs/."""
    out = [(str(p.relative_to(ROOT)), p.read_text()) for d in ("src", "tests", "bench") for p in sorted((ROOT / d).rglob("*.py"))]
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]:
        for i, block in enumerate(re.findall(r"```python\n(.*?)```", doc.read_text(), re.S)):
            out.append((f"{doc.relative_to(ROOT)} (python block {i + 1})", block))
    return out


def test_every_import_names_the_home_of_the_name() -> None:
    """``from mixgail.X import name`` only where X defines ``name`` (or is ``name``'s package
    facade): a module that merely imports a name does not serve it to others, so a name that
    moves is imported from its new home everywhere, and no old path lingers as an alias."""
    modules = _modules()
    bound = {}
    wrong = []
    for where, source in _code():
        try:
            tree = ast.parse(source)
        except SyntaxError:
            continue  # a doc fragment that is not a whole program
        for node in ast.walk(tree):
            if not (isinstance(node, ast.ImportFrom) and not node.level and node.module in modules):
                continue
            path, is_package = modules[node.module]
            if node.module not in bound:
                bound[node.module] = (*_bound_names(path), _facade(path) if is_package else set())
            defined, imported, facade = bound[node.module]
            for alias in node.names:
                name = alias.name
                if name == "*" or f"{node.module}.{name}" in modules or name in defined or name in facade:
                    continue
                why = "only imports it" if name in imported else "does not define it"
                wrong.append(f"{where}:{node.lineno}: from {node.module} import {name} ({node.module} {why})")
    assert not wrong, "imports that do not name a name's home:\n" + "\n".join(wrong)
