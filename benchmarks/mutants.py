"""The mutants of one module: sites, operators, the mutated source and where it can be patched in.

Operators (mutmut's classic set)::

    +  <-> -        *  <-> /        ** -> *        //  -> /        %  -> *
    <  <-> <=       >  <-> >=       == <-> !=      is  <-> is not  in <-> not in
    and <-> or      not x -> x      -x -> x        True <-> False
    integer n -> n + 1              float x -> 2 x (0.0 -> 1.0)

Docstrings, f-strings, string constants, annotations and ``__all__`` are left alone.

``Mutant.scope`` is the path (classes, then a function) of the outermost function whose *body*
holds the site, when that function is reachable from the module through classes only. Such a
mutant is applied by swapping that function's code object (``__code__``) in a process that has
imported the unmutated package: nothing else of the module changes, since the mutation only
alters code that runs when the function is called.

``Mutant.rebind`` covers two kinds of sites outside function bodies: a module-level assignment
(``{"kind": "assign", "stmt": k}``, k its index in the module's body: the mutated statement and
the module-level assignments after it are executed again in the live module, and names other
modules imported from it are rebound; ``readers`` are the line spans of the functions that read the
assigned names, whose tests are the ones run) and a function's default value (``{"kind": "defaults",
"path": [...]}``: the mutated ``def`` is executed alone and its defaults copied onto the live
function; its ``readers`` are the function's body, since the ``def`` line itself runs only at import, in
whichever test imports the module first). The rest (class bodies, decorators) needs the module re-imported, and so does a
module-level assignment whose name code run at import reads (a default value, a class body): re-
executing the assignment could not reach the value captured there.
"""

from __future__ import annotations

import ast
import copy
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

_BIN = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.Pow: ast.Mult,
        ast.FloorDiv: ast.Div, ast.Mod: ast.Mult}
_CMP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq,
        ast.NotEq: ast.Eq, ast.Is: ast.IsNot, ast.IsNot: ast.Is, ast.In: ast.NotIn, ast.NotIn: ast.In}
_BOOL = {ast.And: ast.Or, ast.Or: ast.And}
_FUNC = (ast.FunctionDef, ast.AsyncFunctionDef)


@dataclass
class Mutant:
    module: str                  # repository-relative path, e.g. pipeline/optimal/pmp.py
    index: int
    line: int
    end_line: int
    first_line: int              # first line of the statement holding the site (what coverage records)
    col: int
    op: str                      # e.g. "Add -> Sub"
    original: str                # the source line
    scope: list[str] | None      # e.g. ["TimeOptimal", "solve"]; None: not inside a function body
    rebind: dict | None = None   # module-level assignment / default value that can be re-executed
    status: str = ""             # killed | survived | timeout | no tests | error
    seconds: float = 0.0
    tests_run: int = 0
    tests_covering: int = 0
    killed_by: str = ""
    how: str = ""                # "patched" (code swap in a fork) or "reimport" (fresh process)


def _skip_ids(tree: ast.AST) -> set[int]:
    """ids of nodes never mutated: docstrings, f-strings, annotations, __all__."""
    skip: set[int] = set()

    def mark(node):
        for n in ast.walk(node):
            skip.add(id(n))

    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                mark(body[0])
        if isinstance(node, ast.JoinedStr):
            mark(node)
        if isinstance(node, _FUNC):
            if node.returns is not None:
                mark(node.returns)
            for a in node.args.args + node.args.kwonlyargs + node.args.posonlyargs:
                if a.annotation is not None:
                    mark(a.annotation)
        if isinstance(node, ast.AnnAssign):
            mark(node.annotation)
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            mark(node)
    return skip


class _Identity(ast.UAdd):
    """``not x`` -> ``x``: dropped by _unparse."""


def _swap(attr: str, new):
    """apply(node) -> undo(): set node.<attr> (a whole new value) and give back the old one."""
    def apply(n):
        old = getattr(n, attr)
        setattr(n, attr, new(old))
        return lambda: setattr(n, attr, old)
    return apply


def _sites(tree: ast.AST):
    """Every (node, description, apply) where apply(node) mutates that node and returns undo()."""
    skip = _skip_ids(tree)
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, (ast.BinOp, ast.AugAssign)) and type(node.op) in _BIN:
            new = _BIN[type(node.op)]
            eq = "=" if isinstance(node, ast.AugAssign) else ""
            out.append((node, f"{type(node.op).__name__}{eq} -> {new.__name__}{eq}", _swap("op", lambda _, new=new: new())))
        elif isinstance(node, ast.Compare):
            for k, op in enumerate(node.ops):
                if type(op) in _CMP:
                    new = _CMP[type(op)]
                    out.append((node, f"{type(op).__name__} -> {new.__name__}",
                                _swap("ops", lambda ops, k=k, new=new: ops[:k] + [new()] + ops[k + 1:])))
        elif isinstance(node, ast.BoolOp):
            new = _BOOL[type(node.op)]
            out.append((node, f"{type(node.op).__name__} -> {new.__name__}", _swap("op", lambda _, new=new: new())))
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.Not)):
            repl = ast.UAdd if isinstance(node.op, ast.USub) else _Identity
            out.append((node, f"{type(node.op).__name__} removed", _swap("op", lambda _, repl=repl: repl())))
        elif isinstance(node, ast.Constant) and type(node.value) in (bool, int, float):
            v = node.value
            if isinstance(v, bool):
                out.append((node, f"{v} -> {not v}", _swap("value", lambda x: not x)))
            elif isinstance(v, int):
                out.append((node, f"{v} -> {v + 1}", _swap("value", lambda x: x + 1)))
            else:
                out.append((node, f"{v!r} -> {2 * v if v else 1.0!r}", _swap("value", lambda x: 2 * x if x else 1.0)))
    return out


def _unparse(tree: ast.AST) -> str:
    class Strip(ast.NodeTransformer):
        def visit_UnaryOp(self, node):
            self.generic_visit(node)
            return node.operand if isinstance(node.op, _Identity) else node

    if any(isinstance(n, ast.UnaryOp) and isinstance(n.op, _Identity) for n in ast.walk(tree)):
        return ast.unparse(Strip().visit(copy.deepcopy(tree)))  # never edit the shared tree in place
    return ast.unparse(tree)


def _parents(tree: ast.AST) -> dict[int, ast.AST]:
    par: dict[int, ast.AST] = {}
    for node in ast.walk(tree):
        for child in ast.iter_child_nodes(node):
            par[id(child)] = node
    return par


def _in_body(fn: ast.AST, node: ast.AST, par: dict[int, ast.AST]) -> bool:
    """True if ``node`` lies in ``fn.body`` (not its defaults, decorators or annotations)."""
    body = {id(s) for s in fn.body}  # type: ignore[attr-defined]
    n = node
    while id(n) in par:
        if id(n) in body:
            return True
        n = par[id(n)]
        if n is fn:
            return False
    return False


def _scope(node: ast.AST, par: dict[int, ast.AST], qualnames: Counter) -> list[str] | None:
    chain = []
    n = node
    while id(n) in par:
        n = par[id(n)]
        chain.append(n)
    # chain: innermost ... Module; the outermost function is the last FunctionDef before the
    # class/module part of the chain
    outer = None
    for k, a in enumerate(chain):
        if isinstance(a, _FUNC):
            rest = chain[k + 1:]
            if all(isinstance(r, (ast.ClassDef, ast.Module)) for r in rest):
                outer = (a, rest)
                break
    if outer is None:
        return None
    fn, rest = outer
    if not _in_body(fn, node, par):
        return None
    path = [r.name for r in reversed(rest) if isinstance(r, ast.ClassDef)] + [fn.name]  # type: ignore[attr-defined]
    if qualnames[".".join(path)] != 1:   # a property's getter and setter, redefinitions: ambiguous
        return None
    return path


def _rebind(node: ast.AST, stmt: ast.AST, tree: ast.Module, par: dict[int, ast.AST], quals: Counter) -> dict | None:
    parent = par.get(id(stmt))
    if parent is tree and isinstance(stmt, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
        names = _assigned(stmt)
        if _import_time_uses(tree, names):
            return None  # a default value or class body captured the old value: re-import
        return {"kind": "assign", "stmt": tree.body.index(stmt),  # type: ignore[arg-type]
                "readers": _readers(tree, _derived(tree, stmt, names))}
    if isinstance(stmt, _FUNC):
        defaults = stmt.args.defaults + [d for d in stmt.args.kw_defaults if d is not None]
        if any(node is d or any(node is n for n in ast.walk(d)) for d in defaults):
            chain, n = [], stmt
            while id(n) in par:
                n = par[id(n)]
                chain.append(n)
            if all(isinstance(c, (ast.ClassDef, ast.Module)) for c in chain):
                path = [c.name for c in reversed(chain) if isinstance(c, ast.ClassDef)] + [stmt.name]
                if quals[".".join(path)] == 1:  # readers: the body (the def line runs only at import)
                    return {"kind": "defaults", "path": path,
                            "readers": [[stmt.body[0].lineno, stmt.end_lineno or stmt.lineno]]}
    return None


def _assigned(stmt: ast.AST) -> set[str]:
    targets = stmt.targets if isinstance(stmt, ast.Assign) else [stmt.target]  # type: ignore[attr-defined]
    return {n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)}


def _derived(tree: ast.Module, stmt: ast.AST, names: set[str]) -> set[str]:
    """``names`` and every module-level name assigned after ``stmt`` from one of them (a table
    built from a table at import: the rebind re-executes those assignments too, so the functions
    reading the derived names are readers as well)."""
    out = set(names)
    for s in tree.body[tree.body.index(stmt) + 1:]:  # type: ignore[arg-type]
        if isinstance(s, (ast.Assign, ast.AnnAssign, ast.AugAssign)) and s.value is not None and any(
                isinstance(n, ast.Name) and n.id in out for n in ast.walk(s.value)):
            out |= _assigned(s)
    return out


def _readers(tree: ast.Module, names: set[str]) -> list[list[int]]:
    """[first, last] lines of every function that reads one of ``names`` (the tests that run
    those lines are the ones a mutated module-level value can reach)."""
    out = []
    for f in ast.walk(tree):
        if isinstance(f, _FUNC) and any(isinstance(n, ast.Name) and n.id in names and isinstance(n.ctx, ast.Load)
                                        for n in ast.walk(f)):
            out.append([f.lineno, f.end_lineno or f.lineno])
    return out


def _import_time_uses(tree: ast.Module, names: set[str]) -> bool:
    """Does code that runs once at import (a default value, a decorator, a class body or base)
    read one of ``names``? Then re-executing the assignment would not reach it."""
    def reads(nodes) -> bool:
        return any(isinstance(n, ast.Name) and n.id in names for x in nodes for n in ast.walk(x))

    def scan(body) -> bool:
        for s in body:
            if isinstance(s, _FUNC):
                if reads(s.args.defaults + [d for d in s.args.kw_defaults if d is not None] + s.decorator_list):
                    return True
            elif isinstance(s, ast.ClassDef):
                if reads(s.bases + s.decorator_list) or scan(s.body):
                    return True
            elif body is not tree.body and reads([s]):  # a class-level statement
                return True
        return False
    return scan(tree.body)


def _qualnames(tree: ast.Module) -> Counter:
    out: Counter = Counter()

    def walk(body, prefix):
        for s in body:
            if isinstance(s, _FUNC):
                out[prefix + s.name] += 1
            elif isinstance(s, ast.ClassDef):
                walk(s.body, prefix + s.name + ".")
    walk(tree.body, "")
    return out


def mutants_of(module: str, root: Path) -> list[tuple[Mutant, str]]:
    """Every mutant of ``module`` (a path relative to ``root``) with its whole mutated source."""
    src = (root / module).read_text()
    lines = src.splitlines()
    tree = ast.parse(src)
    par, quals = _parents(tree), _qualnames(tree)
    out = []
    for i, (node, desc, apply) in enumerate(_sites(tree)):
        scope = _scope(node, par, quals)
        line, col = getattr(node, "lineno", 0), getattr(node, "col_offset", 0)
        end = getattr(node, "end_lineno", line) or line
        stmt = node
        while not isinstance(stmt, ast.stmt) and id(stmt) in par:
            stmt = par[id(stmt)]
        first = min(getattr(stmt, "lineno", line), line)
        rebind = None if scope is not None else _rebind(node, stmt, tree, par, quals)
        undo = apply(node)             # one change at a time on the one tree, undone after unparsing
        text = _unparse(tree)
        undo()
        out.append((Mutant(module, i, line, end, first, col, desc, lines[line - 1].strip() if line else "", scope,
                           rebind), text))
    return out


def count(module: str, root: Path) -> int:
    """How many mutants ``mutants_of`` gives, without unparsing them."""
    return len(_sites(ast.parse((root / module).read_text())))
