"""The package's own import graph: no cycle, no private name imported from another module.

The graph is built with :mod:`ast` from every module of ``mocapwhip/`` and holds every import
statement, function-local ones included (a cycle held together by an import inside a function
still ties the two modules together). Third-party imports are left out. ``from pkg import name``
is an edge to ``pkg.name`` when that is a module, else to ``pkg``.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "mocapwhip"

#: Known offenders, to be emptied when they are fixed: (importer, imported) edges left out of
#: the cycle check ...
ALLOWED_EDGES: set[tuple[str, str]] = set()
#: ... and (importer, module, name) private imports.
ALLOWED_PRIVATE: set[tuple[str, str, str]] = set()


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _resolve(module: str, is_package: bool, level: int, target: str | None) -> str:
    """The absolute name of a relative import ``from <level dots><target> import ...``."""
    base = module.split(".")
    if not is_package:
        base = base[:-1]
    if level > 1:
        base = base[:len(base) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def _imports(modules: dict[str, Path]) -> tuple[dict[str, set[str]], list[tuple[str, str, str]]]:
    graph: dict[str, set[str]] = {m: set() for m in modules}
    private: list[tuple[str, str, str]] = []
    for mod, path in modules.items():
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.split(".")[0] == "mocapwhip" and alias.name in modules:
                        graph[mod].add(alias.name)
            elif isinstance(node, ast.ImportFrom):
                src = (_resolve(mod, is_pkg, node.level, node.module) if node.level
                       else node.module or "")
                if src.split(".")[0] != "mocapwhip":
                    continue
                for alias in node.names:
                    sub = f"{src}.{alias.name}"
                    if sub in modules:
                        graph[mod].add(sub)
                    elif src in modules:
                        graph[mod].add(src)
                        if alias.name.startswith("_") and not alias.name.startswith("__"):
                            private.append((mod, src, alias.name))
        graph[mod].discard(mod)
    return graph, private


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if (v, w) in ALLOWED_EDGES:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_graph_sees_function_local_and_relative_imports():
    graph, _ = _imports(_modules())
    assert "mocapwhip.criteria" in graph["mocapwhip.planning.cost"]  # module level, relative
    assert "mocapwhip.whip.simulate" in graph["mocapwhip.planning.problem"]  # inside a method
    assert "mocapwhip.ingest.trial" in graph["mocapwhip.cli.fit"]  # inside a function


def test_a_cycle_is_found():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycles():
    graph, _ = _imports(_modules())
    assert _cycles(graph) == []


def test_no_private_names_across_modules():
    _, private = _imports(_modules())
    assert [p for p in private if p not in ALLOWED_PRIVATE] == []
