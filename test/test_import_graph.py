"""The shape of the source tree: no import cycle among the project's modules, no module too long.

Every ``src/<pkg>/<pkg>/**/*.py`` is parsed with ``ast`` (nothing is imported); an edge is any
import of a ``hybrid_mt_*`` module, at module level, inside a function or under TYPE_CHECKING.
A cycle, direct or through a chain, fails naming it (the shortest through the first module of
each strongly connected group); so does a non-test module over MAX_LINES lines.
"""

from __future__ import annotations

import ast
from collections.abc import Collection
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
MAX_LINES = 800


def _module_files() -> dict[str, Path]:
    """Dotted module name -> file, for every Python module of every package in src/."""
    modules: dict[str, Path] = {}
    for package_dir in sorted(SRC.glob("hybrid_mt_*/hybrid_mt_*")):
        if not (package_dir / "__init__.py").is_file():
            continue
        for path in sorted(package_dir.rglob("*.py")):
            parts = list(path.relative_to(package_dir.parent).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join(parts)] = path
    return modules


def _imported(module: str, source: str, is_package: bool, modules: Collection[str]) -> set[str]:
    """The project modules that ``module`` (its file's text ``source``) imports anywhere."""
    found: set[str] = set()

    def add(name: str) -> None:
        # the longest prefix that is a project module: a name imported from a module is the module
        while name and name not in modules:
            name = name.rpartition(".")[0]
        if name and name != module:
            found.add(name)

    for node in ast.walk(ast.parse(source, filename=module)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                if not is_package:
                    base = base[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for alias in node.names:
                add(f"{target}.{alias.name}")
    return found


def _graph() -> dict[str, set[str]]:
    modules = _module_files()
    return {
        name: _imported(name, path.read_text(), path.name == "__init__.py", modules)
        for name, path in modules.items()
    }


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle per strongly connected component of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    components.append(sorted(component))
    return [_a_cycle(graph, set(component)) for component in sorted(components)]


def _a_cycle(graph: dict[str, set[str]], component: set[str]) -> list[str]:
    """A shortest cycle through the first module of a strongly connected component."""
    start = min(component)
    previous: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for child in sorted(graph[node] & component):
                if child == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(previous[path[-1]])
                    return [*reversed(path), start]
                if child not in previous:
                    previous[child] = node
                    following.append(child)
        frontier = following
    raise AssertionError(f"no cycle in the component {sorted(component)}")


def test_no_import_cycle_among_the_project_modules():
    cycles = _cycles(_graph())
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_the_checker_finds_a_cycle_through_a_chain_and_ignores_a_tree():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert _cycles(graph) == [["a", "b", "c", "a"]]
    assert _cycles({"a": {"b", "c"}, "b": {"c"}, "c": set()}) == []


def test_the_graph_sees_function_level_and_relative_imports():
    modules = {"hmt_a", "hmt_a.b", "hmt_a.c", "hmt_a.d", "hmt_a.e", "hmt_a.sub", "hmt_a.sub.f"}
    source = (
        "import os\nfrom hmt_a.b import name\n"
        "def run():\n    from . import c\n    import hmt_a.d as d\n"
        "class K:\n    def m(self):\n        from .sub import f\n"
    )
    found = _imported("hmt_a.e", source, False, modules)
    assert found == {"hmt_a.b", "hmt_a.c", "hmt_a.d", "hmt_a.sub.f"}
    assert _imported("hmt_a.sub", "from .. import b\nfrom . import f", True, modules) == {
        "hmt_a.b",
        "hmt_a.sub.f",
    }
    graph = _graph()
    assert "hybrid_mt_bringup.report" in graph
    assert all(name.startswith("hybrid_mt_") for targets in graph.values() for name in targets)
    assert sum(len(targets) for targets in graph.values()) > 50


def test_no_module_is_over_the_line_limit():
    long = sorted(
        f"{path.relative_to(ROOT)}: {n} lines"
        for path in _module_files().values()
        if (n := len(path.read_text().splitlines())) > MAX_LINES
    )
    assert not long, f"modules over {MAX_LINES} lines:\n" + "\n".join(long)
