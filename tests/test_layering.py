"""Layering rules of the code, checked on its source: no import circle among the project's modules, no import of
another module's private name, and no packed buffer sliced by a written-out number outside ``quad_env/sim/``
(fields are sliced by their layout's names)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("quad_env", "baselines", "train")

PACKED = {"liquid", "disturbance", "state", "params", "torques", "obs", "counters", "actuator", "plant", "ws", "lq"}
"""Names under which the code holds packed buffers (``quad_env.sim.layout``'s rows and fields, and observations)."""


def _sources() -> list[Path]:
    return sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py"))


def _module(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """The project modules that ``path`` imports, at module level or inside a function (a deferred import that
    closes a circle is still a circle)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
    return {m for m in found if m.split(".")[0] in PACKAGES}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of ``graph`` (module -> modules it imports), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)) is not None:
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)) is not None:
            return found
    return None


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_no_import_circle_between_modules():
    """Imports form no cycle (a package's ``__init__`` importing its own modules aside: a module importing
    ``pkg.sub`` runs ``pkg/__init__`` first, which is not a dependency of the module's code)."""
    modules = {_module(p): p for p in _sources()}
    graph = {}
    for name, path in modules.items():
        deps = {m for m in _imports(path) if m in modules and m != name}
        if path.name == "__init__.py":
            deps = {m for m in deps if not m.startswith(name + ".")}
        graph[name] = deps
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


@pytest.mark.parametrize("path", _sources(), ids=str)
def test_no_module_imports_a_private_name_of_another(path):
    """The rule of the house: import only public names of another module."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module != "__future__":
            private = [a.name for a in node.names if a.name.startswith("_")]
            assert not private, f"imports {private} from {node.module}"


def _literal(node: ast.AST | None) -> bool:
    return isinstance(node, ast.Constant) and type(node.value) is int


def _literal_slices(source: str) -> list[str]:
    out = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Subscript):
            continue
        name = node.value.id if isinstance(node.value, ast.Name) else getattr(node.value, "attr", None)
        parts = node.slice.elts if isinstance(node.slice, ast.Tuple) else [node.slice]
        if name in PACKED and any(isinstance(p, ast.Slice) and (_literal(p.lower) or _literal(p.upper)) for p in parts):
            out.append(f"{node.lineno}: {ast.unparse(node)}")
    return out


def test_the_slice_finder_finds_a_literal_slice():
    assert _literal_slices("liquid[mask, :5] = x\nobs[:, OBS.zeta]\ny = other[:, :5]") == ["1: liquid[mask, :5]"]


@pytest.mark.parametrize("path", [p for p in _sources() if "sim" not in p.relative_to(ROOT).parts], ids=str)
def test_no_packed_buffer_is_sliced_by_a_literal_outside_sim(path):
    assert _literal_slices(path.read_text()) == []
