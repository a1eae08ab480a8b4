"""The layering a newcomer can rely on, read from the source (ast, nothing is imported):
mapping and planner never import flight, service or cli (not even inside a function), and the
project's modules have no import cycle at module level (a cycle makes the import order matter
and pushes imports into functions to dodge it)."""
from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mapping", "planner", "flight", "service", "cli")
LOWER = ("mapping", "planner")          # the library: no vehicles, no service
UPPER = ("flight", "service", "cli")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def project_modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def imported(tree: ast.AST, here: str, is_package: bool, top_level_only: bool) -> set[str]:
    """Absolute names of the modules imported by ``tree`` (relative imports resolved against
    ``here``); with ``top_level_only`` only statements run when the module is imported
    (module body, including its if/try blocks), not those inside functions or classes."""
    out: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if top_level_only and isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef,
                                                     ast.Lambda)):
                continue
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                continue  # `if TYPE_CHECKING:` imports never run (annotations only)
            if isinstance(child, ast.Import):
                out.update(a.name for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    pkg = here.split(".") if is_package else here.split(".")[:-1]
                    pkg = pkg[:len(pkg) - (child.level - 1)]
                    base = ".".join(pkg + ([base] if base else []))
                out.add(base)
                out.update(f"{base}.{a.name}" for a in child.names)  # `from pkg import submodule`
            visit(child)

    visit(tree)
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
           (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


@functools.cache
def import_graph(top_level_only: bool) -> dict[str, set[str]]:
    mods = project_modules()
    graph = {}
    for name, path in mods.items():
        names = imported(ast.parse(path.read_text(), str(path)), name, path.name == "__init__.py", top_level_only)
        graph[name] = {m for m in names if m in mods and m != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as a list of modules (first == last), or None."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def dfs(u: str) -> list[str] | None:
        state[u] = 1
        stack.append(u)
        for v in sorted(graph[u]):
            if state.get(v) == 1:
                return stack[stack.index(v):] + [v]
            if v not in state and (c := dfs(v)):
                return c
        stack.pop()
        state[u] = 2
        return None

    for u in sorted(graph):
        if u not in state and (c := dfs(u)):
            return c
    return None


def test_the_checker_finds_a_cycle_and_resolves_relative_imports():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None
    tree = ast.parse("from . import x\nfrom ..y import z\ndef f():\n    import flight.client\n")
    assert imported(tree, "planner.algorithms.base", False, True) == {"planner.algorithms", "planner.algorithms.x",
                                                                      "planner.y", "planner.y.z"}
    assert "flight.client" in imported(tree, "planner.algorithms.base", False, False)


@pytest.mark.slow  # over 2 s: out of the inner loop (CONTRIBUTING, "Adding a test")
def test_no_import_cycle_between_the_projects_modules():
    for top_level_only in (True, False):  # a lazy import inside a function hides a cycle, it does not break it
        graph = import_graph(top_level_only)
        assert len(graph) > 40  # the walk found the project
        assert find_cycle(graph) is None, f"import cycle: {' -> '.join(find_cycle(graph))}"


def test_flight_mission_and_report_do_not_import_each_other_lazily():
    graph = import_graph(top_level_only=False)
    assert "flight.report" not in graph["flight.mission"]


def test_mapping_and_planner_never_import_flight_service_or_cli():
    graph = import_graph(top_level_only=False)  # function-level imports count too
    bad = sorted(f"{m} imports {d}" for m, deps in graph.items() if m.split(".")[0] in LOWER
                 for d in deps if d.split(".")[0] in UPPER)
    assert not bad, bad


def test_import_linter_layers_contract_is_kept():
    """The same layering as pyproject's [tool.importlinter] contract, checked by import-linter
    (grimp's graph: every import, function-level ones included)."""
    import os
    import subprocess
    import sys

    exe = Path(sys.executable).with_name("lint-imports")
    done = subprocess.run([str(exe), "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0 and "1 kept, 0 broken" in done.stdout, done.stdout[-3000:] + done.stderr[-2000:]
