"""The import graph of ``models`` and ``ocp``: no circles, and no layer imports a higher one.

Layers, lowest first: ``models`` (robot models) < ``ocp.profile`` (executable profiles) <
``ocp.problem`` (the optimal control problem) < ``ocp.app`` (jobs, pipeline, files, CLI).
Every import counts, also those inside functions (a lazy import is still a dependency). The
graph is read from the source with ``ast``, not by importing.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("models", "ocp")
LAYERS = {"models": 0, "ocp.profile": 1, "ocp.problem": 2, "ocp.app": 3}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(path: Path, modules: set[str]) -> set[str]:
    """The project modules ``path`` imports (absolute or relative, any depth in the file)."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in modules:  # a name imported from a module -> that module
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def import_graph() -> dict[str, set[str]]:
    files = [f for pkg in PACKAGES for f in (ROOT / pkg).rglob("*.py")]
    modules = {module_name(f) for f in files}
    return {module_name(f): imported_modules(f, modules) for f in files}


def layer(module: str) -> int | None:
    best = None
    for prefix, rank in LAYERS.items():
        if module == prefix or module.startswith(prefix + "."):
            best = rank
    return best


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph`` as [a, b, ..., a], or None (iterative DFS)."""
    state: dict[str, int] = {}
    for root in sorted(graph):
        if state.get(root):
            continue
        stack = [(root, iter(sorted(graph[root])))]
        path = [root]
        state[root] = 1
        while stack:
            node, children = stack[-1]
            child = next(children, None)
            if child is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state.get(child) == 1:
                return path[path.index(child):] + [child]
            elif not state.get(child):
                state[child] = 1
                stack.append((child, iter(sorted(graph.get(child, ())))))
                path.append(child)
    return None


def test_find_cycle_finds_a_planted_circle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    cycle = find_cycle(graph)
    assert cycle is not None and cycle[0] == cycle[-1] and set(cycle) == {"a", "b", "c"}
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_imported_modules_resolves_relative_and_lazy_imports(tmp_path, monkeypatch):
    pkg = tmp_path / "ocp" / "app"
    pkg.mkdir(parents=True)
    (tmp_path / "ocp" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "x.py").write_text("def f():\n    from ..problem import solve\n    from . import y\n")
    monkeypatch.setattr(f"{__name__}.ROOT", tmp_path)
    got = imported_modules(pkg / "x.py", {"ocp.problem", "ocp.problem.solve", "ocp.app.y"})
    assert got == {"ocp.problem", "ocp.problem.solve", "ocp.app.y"}


def test_no_import_circles():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import circle: " + " -> ".join(cycle)


def test_every_module_is_in_a_layer():
    loose = sorted(m for m in import_graph() if layer(m) is None and m not in ("ocp",
                                                                                 "ocp.__main__"))
    assert not loose, f"modules outside the layers {sorted(LAYERS)}: {loose}"


@pytest.mark.parametrize("lower", sorted(LAYERS, key=LAYERS.get))
def test_no_upward_imports(lower):
    graph = import_graph()
    upward = sorted(f"{m} imports {t}" for m, targets in graph.items() if layer(m) is not None
                    and LAYERS[lower] == layer(m) for t in targets
                    if layer(t) is not None and layer(t) > layer(m))
    assert not upward, "upward imports: " + "; ".join(upward)
