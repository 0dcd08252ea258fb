"""The package's shape, checked on its source: imports run one way (no cycle, function-level
imports included), no module reaches into another's private names, and functions stay small
(at most 80 lines, at most 8 parameters besides self/cls). Read from the AST, so nothing is imported."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "pipeline"
MAX_LINES, MAX_PARAMS = 80, 8


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _resolve(importer: str, node: ast.ImportFrom) -> str | None:
    """The absolute module a ``from X import ...`` names (relative imports resolved)."""
    if node.level == 0:
        return node.module
    base = importer.split(".")
    if not _is_package(importer):
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(name: str) -> list[tuple[str, list[str]]]:
    """(target module, imported names) for every import in module ``name``, nested ones too."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names if a.name.split(".")[0] == "pipeline"]
        elif isinstance(node, ast.ImportFrom):
            mod = _resolve(name, node)
            if mod and mod.split(".")[0] == "pipeline":
                out.append((mod, [a.name for a in node.names]))
    return out


def _edges(name: str) -> set[str]:
    """The package's modules that module ``name`` imports (a ``from pkg import sub`` of a
    sub-module counts as an import of the sub-module, not of the package's __init__)."""
    found = set()
    for mod, names in _imports(name):
        subs = [f"{mod}.{n}" for n in names if f"{mod}.{n}" in MODULES]
        found.update(subs)
        if len(subs) < len(names) or not names:
            if mod in MODULES:
                found.add(mod)
    found.discard(name)
    return found


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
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


def test_the_cycle_finder_finds_a_planted_cycle():
    # a hand-made graph: a -> b -> c -> a is one cycle, d hangs off it
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles_function_level_imports_included():
    graph = {m: _edges(m) for m in MODULES}
    assert _cycles(graph) == []


def test_no_private_names_imported_across_modules():
    bad = [f"{m} imports {n} from {mod}" for m in MODULES for mod, names in _imports(m)
           for n in names if n.startswith("_") and not n.startswith("__") and mod != m]
    assert bad == []


def _functions():
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield name, node


def test_no_function_over_80_lines():
    long = [f"{m}.{f.name} ({f.end_lineno - f.lineno + 1} lines)" for m, f in _functions()
            if f.end_lineno - f.lineno + 1 > MAX_LINES]
    assert long == []


def test_no_function_with_more_than_8_parameters():
    def count(f) -> int:
        a = f.args
        names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
        names += [x.arg for x in (a.vararg, a.kwarg) if x is not None]
        return len([x for x in names if x not in ("self", "cls")][: None])
    many = [f"{m}.{f.name} ({count(f)})" for m, f in _functions() if count(f) > MAX_PARAMS]
    assert many == []


@pytest.mark.parametrize("module", ["pipeline.optimal", "pipeline.sim"])
def test_the_walk_sees_the_package(module):
    assert module in MODULES and len(MODULES) > 50
