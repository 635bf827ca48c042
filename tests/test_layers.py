"""The house's layering, checked on the sources: data flows one way (core → systems → robots/scenarios/builders →
the shell), core is the mathematics without pydrake, and the module-level imports have no cycles."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "drakevs"
SHELL = {"drakevs.cli", "drakevs.report", "drakevs.runner", "drakevs.plots", "drakevs.compare", "drakevs.replay",
         "drakevs.sweep", "drakevs.live", "drakevs.stability_map", "drakevs.outputs", "drakevs.precompile"}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, top_level_only: bool) -> set[str]:
    """The drakevs modules (and third-party top names) a module imports; top_level_only: outside functions."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = set()
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    stack = list(nodes)
    while stack:
        node = stack.pop()
        if top_level_only and isinstance(node, (ast.If, ast.Try, ast.With)):  # still module level
            stack.extend(ast.iter_child_nodes(node))
            continue
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return found


MODULES = {_module_name(p): p for p in PACKAGE.rglob("*.py")}


def _drakevs_imports(name: str, top_level_only: bool) -> set[str]:
    return {m for m in _imports(MODULES[name], top_level_only) if m in MODULES and m != name}


def test_the_package_has_the_layers_it_describes():
    assert {"drakevs.core.step", "drakevs.core.status", "drakevs.core.metrics", "drakevs.batch"} <= set(MODULES)
    assert not {m for m in _imports(MODULES["drakevs.errors"], top_level_only=False) if m.startswith("drakevs")}


@pytest.mark.parametrize("name", sorted(n for n in MODULES if n.startswith("drakevs.core")))
def test_core_is_mathematics_without_drake(name):
    imported = _imports(MODULES[name], top_level_only=False)
    assert not any(m == "pydrake" or m.startswith("pydrake.") for m in imported), name
    # drakevs.errors (the error types, importing nothing of drakevs) is below every layer.
    outside = {m for m in imported if m.startswith("drakevs") and not m.startswith(("drakevs.core", "drakevs.errors"))}
    assert not outside, f"{name} imports {outside}"


@pytest.mark.parametrize("name", sorted(n for n in MODULES if n.startswith(("drakevs.systems", "drakevs.robots",
                                                                            "drakevs.scenarios", "drakevs.vision",
                                                                            "drakevs.builders"))))
def test_inner_layers_do_not_call_the_shell(name):
    shell = {m for m in _imports(MODULES[name], top_level_only=False) if m in SHELL or m.split(".")[:2] == ["drakevs", "cli"]}
    assert not shell, f"{name} imports the shell: {shell}"


def test_module_level_imports_have_no_cycle():
    graph = {name: _drakevs_imports(name, top_level_only=True) for name in MODULES}
    # A package's import of its submodule is how Python loads it, not a cycle of the design.
    for name, targets in graph.items():
        graph[name] = {t for t in targets if not t.startswith(name + ".")}
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(node):
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                cycle = path[path.index(nxt):] + [nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        path.pop()
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name)
