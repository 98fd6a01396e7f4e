"""The package's imports form no cycle, and names that moved are still served where they were.

Every module under ``src/mixgail`` is parsed with ``ast`` (nothing is imported). Each import
of a mixgail name becomes an edge to the deepest module it names (``from mixgail.envs import
render`` -> ``mixgail.envs.render``; ``from mixgail.envs.render import caption_frame`` ->
``mixgail.envs.render``). Two graphs are checked:

* **import time**: the module-level imports, plus the implicit import of the parent packages
  of what they import (importing ``mixgail.data.rollout`` runs ``mixgail/data/__init__.py``
  first).
  Imports under ``if TYPE_CHECKING:`` never run and do not count. A cycle here means that some
  module runs against a half-initialised other one, depending on which is imported first.
* **design**: the same plus every import inside a function or method. A function-level import
  that closes a cycle only hides a layering problem until the function runs (docs/DESIGN.md,
  "Conventions"), so it counts as well. Not counted: the body of a module-level
  ``__getattr__`` (PEP 562). Such a hook serves a name from the place it used to live, or
  from a package facade, on first access; the module itself never uses what it imports
  there, and ``test_moved_names_still_import_from_their_old_modules`` covers that it works.

A failure lists one cycle, each edge with the importing line.
"""

from __future__ import annotations

import ast
import importlib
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


def _graph(with_function_imports: bool) -> Graph:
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
                if _is_type_checking(child):
                    continue
                if module_level and isinstance(child, ast.FunctionDef) and child.name == "__getattr__":
                    continue  # a PEP 562 hook serving moved or facade names (module docstring)
                in_function = isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
                if isinstance(child, (ast.Import, ast.ImportFrom)) and (module_level or with_function_imports):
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
    graph = _graph(with_function_imports=True)
    assert len(graph) > 50
    assert "mixgail.rewards.cor_exact" in graph["mixgail.rewards.cor_knn"]
    assert "mixgail.envs.scripted" in graph["mixgail.drive"]
    assert "mixgail.trainers.rl" in graph["mixgail.experiments.datasets"]  # inside a function
    assert graph["mixgail.drive"].get("mixgail.envs") == 0  # the parent package of envs.render
    assert "mixgail.drive" not in graph["mixgail.envs.render"]  # only in its __getattr__
    module_level = _graph(with_function_imports=False)
    assert "mixgail.rewards.cor_knn" in module_level["mixgail.rewards.constraint"]
    assert "mixgail.trainers.rl" not in module_level["mixgail.experiments.datasets"]


def test_find_cycle_reports_a_cycle() -> None:
    graph = {"a": {"b": 1}, "b": {"c": 2}, "c": {"a": 3, "d": 4}, "d": {}}
    assert _find_cycle(graph) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b": 1}, "b": {}, "c": {"b": 2}}) is None


def test_module_level_imports_are_acyclic() -> None:
    graph = _graph(with_function_imports=False)
    cycle = _find_cycle(graph)
    assert cycle is None, _describe(graph, cycle)


def test_imports_are_acyclic_counting_function_level_ones() -> None:
    graph = _graph(with_function_imports=True)
    cycle = _find_cycle(graph)
    assert cycle is None, _describe(graph, cycle)


MOVED = [
    # (old module, name, new module)
    ("mixgail.algos.bc", "DEFAULT_ENT_COEF", "mixgail.algos.configs"),
    ("mixgail.algos.bc", "DEFAULT_MIN_LOG_STD", "mixgail.algos.configs"),
    ("mixgail.algos.ppo", "PPOConfig", "mixgail.algos.configs"),
    ("mixgail.algos.trpo", "TRPOConfig", "mixgail.algos.configs"),
    ("mixgail.envs.render", "DriveRecord", "mixgail.drive"),
    ("mixgail.envs.render", "drive_title", "mixgail.drive"),
    ("mixgail.envs.render", "record_drive", "mixgail.drive"),
    ("mixgail.envs.render", "record_policy_gif", "mixgail.drive"),
    ("mixgail.envs.render", "write_animation", "mixgail.drive"),
    ("mixgail.envs.scripted", "pure_pursuit_steering", "mixgail.envs.pursuit"),
    ("mixgail.envs.scripted", "RCCarScriptedDriver", "mixgail.envs.rccar_driver"),
    ("mixgail.envs.torcs.install", "Check", "mixgail.envs.torcs.doctor"),
    ("mixgail.envs.torcs.install", "doctor", "mixgail.envs.torcs.doctor"),
    ("mixgail.rewards.constraint", "compile_kernel", "mixgail.rewards.cor_exact"),
    ("mixgail.rewards.constraint", "fused_kernel_sums", "mixgail.rewards.cor_exact"),
    ("mixgail.rewards.constraint", "fused_twice_power", "mixgail.rewards.cor_exact"),
    ("mixgail.rewards.constraint", "FUSED_MAX_TWICE_POWER", "mixgail.rewards.cor_exact"),
    ("mixgail.rewards.constraint", "FusedLayout", "mixgail.rewards.cor_exact"),
    ("mixgail.rewards.gail", "REWARD_FORMS", "mixgail.rewards.forms"),
    ("mixgail.trainers.bc", "BCConfig", "mixgail.trainers.bc_config"),
    ("mixgail.trainers.rl", "ALGOS", "mixgail.trainers.rl_config"),
    ("mixgail.trainers.rl", "EXPERT_PRESETS", "mixgail.trainers.rl_config"),
    ("mixgail.trainers.rl", "ExpertConfig", "mixgail.trainers.rl_config"),
]


@pytest.mark.parametrize(("old", "name", "new"), MOVED)
def test_moved_names_still_import_from_their_old_modules(old: str, name: str, new: str) -> None:
    """Code written against the old layout keeps working, with the very same objects (an
    ``isinstance`` against the old name must hold for the new one's results)."""
    assert getattr(importlib.import_module(old), name) is getattr(importlib.import_module(new), name)
    with pytest.raises(AttributeError, match="no attribute"):
        getattr(importlib.import_module(old), "no_such_name")


def test_cor_names_moved_under_their_config_names() -> None:
    """``constraint.FORMS`` / ``METHODS`` are the very tuples the config checks against."""
    constraint, forms = (importlib.import_module(f"mixgail.rewards.{m}") for m in ("constraint", "forms"))
    assert constraint.FORMS is forms.COR_FORMS and constraint.METHODS is forms.COR_METHODS
