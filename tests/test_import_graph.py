"""No import cycle inside risk/, function-level imports included.

import-linter (``.importlinter``, ``lint-imports``) checks the layers; a cycle inside one layer
(two modules of one room importing each other, at module or function level) would pass it.
This walks the AST of every module under risk/, resolves relative imports, and fails on any
cycle, printing it. A module's import of a sibling does not count as an import of their parent
package (importing ``risk.admin.base`` runs ``risk/admin/__init__.py`` first, but that is how
every package works, not a dependency of the importer on the package).
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "risk"


def module_files() -> dict[str, Path]:
    """{dotted module name: file} of every module of the package (``__init__`` = package)."""
    modules = {}
    for path in sorted((ROOT / PACKAGE).rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


def _resolve(name: str, modules: dict[str, Path]) -> str | None:
    """The module of the package that ``name`` (a module or a name inside one) refers to."""
    while name:
        if name in modules:
            return name
        name = name.rpartition(".")[0]
    return None


def imports_of(module: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """Modules of the package imported anywhere in ``path`` (any depth, any branch)."""
    is_package = path.name == "__init__.py"
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                if not is_package:
                    base = base[:-1]
                base = base[: len(base) - (node.level - 1)]
                origin = ".".join(base + ([node.module] if node.module else []))
            else:
                origin = node.module or ""
            # "from a.b import c": the module a.b.c when it is one, else a.b
            targets = [f"{origin}.{alias.name}" for alias in node.names]
        else:
            continue
        for target in targets:
            resolved = _resolve(target, modules)
            if resolved is not None and resolved != module:
                found.add(resolved)
    return found


def import_graph() -> dict[str, set[str]]:
    modules = module_files()
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle (as a closed path of modules) per strongly connected component of more than
    one module, or of one module importing itself (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    components: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1 or node in graph.get(node, ()):
                    components.append(sorted(component))
    return [_cycle_in(component, graph) for component in components]


def _cycle_in(component: list[str], graph: dict[str, set[str]]) -> list[str]:
    """A closed path through the component, from its first module back to it."""
    members = set(component)
    start = component[0]
    path, seen = [start], {start}
    while True:
        following = sorted(m for m in graph[path[-1]] if m in members)
        if start in following and len(path) > 1 or following == [start]:
            return path + [start]
        step = next((m for m in following if m not in seen), None)
        if step is None:  # a dead end of this walk: shortest way back by breadth-first search
            return path + _way_back(path[-1], start, graph, members)
        path.append(step)
        seen.add(step)


def _way_back(source: str, target: str, graph, members) -> list[str]:
    previous = {source: None}
    queue = [source]
    while queue:
        node = queue.pop(0)
        for nxt in sorted(graph[node]):
            if nxt in members and nxt not in previous:
                previous[nxt] = node
                queue.append(nxt)
            if nxt == target:
                way = [target]
                while node != source:
                    way.append(node)
                    node = previous[node]
                return way[::-1]
    raise AssertionError(f"{source} does not lead back to {target}")


def test_the_checker_finds_a_cycle_through_a_function_level_import(tmp_path):
    """The walk sees imports inside functions and resolves relative imports."""
    graph = {
        "risk.a": {"risk.b"},  # at module level
        "risk.b": {"risk.c"},
        "risk.c": {"risk.a"},  # inside a function
        "risk.d": {"risk.a"},
    }
    (cycle,) = find_cycles(graph)
    assert cycle == ["risk.a", "risk.b", "risk.c", "risk.a"]
    source = tmp_path / "risk" / "x" / "y.py"
    source.parent.mkdir(parents=True)
    source.write_text("def f():\n    from ..z import g\n    from . import w\n")
    modules = {"risk.x.y": source, "risk.z": source, "risk.x.w": source, "risk.x": source}
    assert imports_of("risk.x.y", source, modules) == {"risk.z", "risk.x.w"}


def test_risk_has_no_import_cycle():
    graph = import_graph()
    assert len(graph) > 50 and "risk.pipeline.chunks" in graph["risk.tasks"]
    cycles = find_cycles(graph)
    assert not cycles, "import cycles in risk/:\n" + "\n".join(" -> ".join(c) for c in cycles)
