"""Layout rules checked from the source (ast only: fast, no JAX).

(a) no import cycle among the trackjax modules, counting module-level and function-level
    imports alike;
(b) the library (trackjax/ except trackjax/cli/ and trackjax/reproduce/) never imports
    the command (trackjax.cli) or the report writers (trackjax.reproduce);
(c) no private name (one leading underscore) imported from another module, in trackjax/,
    optimize/, benchmarks/ and scripts/ (``from X import _name``, and ``mod._name`` on a
    module ``mod`` imported from this repository).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHECKED = ("trackjax", "optimize", "benchmarks", "scripts")
COMMAND = ("trackjax.cli", "trackjax.reproduce")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _sources(*folders) -> dict[str, Path]:
    out = {}
    for folder in folders:
        for path in sorted((ROOT / folder).rglob("*.py")):
            if "__pycache__" not in path.parts:
                out[_module_name(path)] = path
    return out


SOURCES = _sources(*CHECKED)
TREES = {name: ast.parse(path.read_text(), filename=str(path)) for name, path in SOURCES.items()}


def _is_package(name: str) -> bool:
    return SOURCES[name].name == "__init__.py"


def _base(name: str, node: ast.ImportFrom) -> str:
    """The absolute module of ``from <base> import ...`` in module ``name``."""
    if not node.level:
        return node.module or ""
    parts = name.split(".")
    if not _is_package(name):
        parts = parts[:-1]
    parts = parts[:len(parts) - node.level + 1]
    return ".".join(parts + ([node.module] if node.module else []))


def _resolve(name: str, module: str) -> str:
    """``module`` as named in SOURCES: benchmarks/ and scripts/ run as scripts, so their
    folder is on sys.path and ``from workloads import x`` there means benchmarks.workloads."""
    top = name.split(".")[0]
    if module not in SOURCES and top in ("benchmarks", "scripts") and (
            f"{top}.{module}" in SOURCES):
        return f"{top}.{module}"
    return module


def imports(name: str):
    """(imported module, imported name or None, line) of every import in module ``name``,
    at any depth (function bodies included)."""
    for node in ast.walk(TREES[name]):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield _resolve(name, alias.name), None, node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(name, _base(name, node))
            for alias in node.names:
                yield base, alias.name, node.lineno


def _target(module: str, attr: str | None) -> str | None:
    """The repository module an import loads (``from pkg import sub`` loads pkg.sub)."""
    if attr is not None and f"{module}.{attr}" in SOURCES:
        return f"{module}.{attr}"
    return module if module in SOURCES else None


def trackjax_graph() -> dict[str, set[str]]:
    graph = {}
    for name in SOURCES:
        if name.split(".")[0] != "trackjax":
            continue
        edges = set()
        for module, attr, _ in imports(name):
            t = _target(module, attr)
            if t is not None and t != name and t.split(".")[0] == "trackjax":
                edges.add(t)
        graph[name] = edges
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each as a cycle."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(_one_cycle(graph, sorted(comp)))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _one_cycle(graph, comp):
    """A shortest cycle through the first module of the component (breadth-first)."""
    members, start = set(comp), comp[0]
    prev, frontier = {start: None}, [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & members):
                if w == start:
                    path = [v]
                    while prev[path[-1]] is not None:
                        path.append(prev[path[-1]])
                    return [*reversed(path), start]
                if w not in prev:
                    prev[w] = v
                    nxt.append(w)
        frontier = nxt
    return comp


def test_graph_sees_function_level_imports():
    """The checker itself: a function-level import is an edge, a cycle is found."""
    graph = trackjax_graph()
    assert "trackjax.papers.seed001" in graph["trackjax.papers.seed001_claims"]
    # the command imports the reproductions inside its functions
    assert any(t.startswith("trackjax.papers.") for t in graph["trackjax.cli.commands"])
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert find_cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_in_trackjax():
    cycles = find_cycles(trackjax_graph())
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def _is_command(module: str) -> bool:
    return any(module == c or module.startswith(c + ".") for c in COMMAND)


def test_library_does_not_import_the_command_or_the_report_writers():
    bad = []
    for name in SOURCES:
        if name.split(".")[0] != "trackjax" or _is_command(name):
            continue
        for module, attr, line in imports(name):
            t = _target(module, attr) or module
            if _is_command(t) or (attr is None and _is_command(module)):
                bad.append(f"{SOURCES[name].relative_to(ROOT)}:{line} imports {t}")
    assert not bad, "\n".join(bad)


def _private(name: str | None) -> bool:
    return bool(name) and name.startswith("_") and not name.startswith("__")


def test_no_private_name_imported_across_modules():
    bad = []
    for name, path in SOURCES.items():
        for module, attr, line in imports(name):
            if _private(attr) and f"{module}.{attr}" not in SOURCES:
                bad.append(f"{path.relative_to(ROOT)}:{line}: from {module} import {attr}")
    assert not bad, "\n".join(bad)


def _module_aliases(name: str) -> dict[str, str]:
    """Local names bound to repository modules by the imports of module ``name``."""
    out = {}
    for node in ast.walk(TREES[name]):
        if isinstance(node, ast.Import):
            for alias in node.names:
                module = _resolve(name, alias.name)
                if module in SOURCES and (alias.asname or "." not in alias.name):
                    out[alias.asname or alias.name] = module
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(name, _base(name, node))
            for alias in node.names:
                if f"{base}.{alias.name}" in SOURCES:
                    out[alias.asname or alias.name] = f"{base}.{alias.name}"
    return out


def test_no_private_attribute_of_another_module():
    bad = []
    for name, path in SOURCES.items():
        aliases = _module_aliases(name)
        for node in ast.walk(TREES[name]):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and _private(node.attr)):
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: "
                           f"{aliases[node.value.id]}.{node.attr}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("old", ["trackjax.studies", "trackjax.identify.cli"])
def test_removed_modules_stay_removed(old):
    assert old not in SOURCES
    users = [f"{SOURCES[n].relative_to(ROOT)}:{line}" for n in SOURCES
             for module, attr, line in imports(n)
             if module == old or module.startswith(old + ".")
             or f"{module}.{attr}" == old]
    assert not users, users
