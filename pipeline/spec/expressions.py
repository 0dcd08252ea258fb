"""Arithmetic written in a problem file, turned into CasADi expressions without executing it.

The text is parsed by Python's ``ast`` module into a syntax tree, and only a whitelist of nodes is
accepted: numbers, the declared variable names, ``pi``, unary +/-, the binary operators
+ - * / and ``^`` / ``**``, and calls of a few elementary functions. Anything else (attributes,
subscripts, keywords, strings, comprehensions, lambdas ...) is an error naming the construct.
"""

from __future__ import annotations

import ast
import math

import casadi as ca

MAX_NODES = 500

_FUNCS = {"sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "exp": ca.exp, "log": ca.log, "sqrt": ca.sqrt,
          "abs": ca.fabs, "tanh": ca.tanh, "sinh": ca.sinh, "cosh": ca.cosh, "atan": ca.atan, "asin": ca.asin,
          "acos": ca.acos}
_BIN = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
        ast.Div: lambda a, b: a / b, ast.Pow: lambda a, b: a ** b}
_UN = {ast.UAdd: lambda a: a, ast.USub: lambda a: -a}


def _tree(text: str, where: str) -> ast.expr:
    try:
        # '^' is the power of the written formula; as Python's xor it would bind looser than '+'
        tree = ast.parse(text.strip().replace("^", "**"), mode="eval").body
    except SyntaxError as exc:
        raise ValueError(f"{where}: cannot parse {text[:60]!r} ({exc.msg})") from None
    if sum(1 for _ in ast.walk(tree)) > MAX_NODES:
        raise ValueError(f"{where}: expression longer than {MAX_NODES} terms")
    return tree


def _build(node: ast.AST, names: dict, where: str):
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        if not math.isfinite(node.value):
            raise ValueError(f"{where}: numbers must be finite")
        return float(node.value)
    if isinstance(node, ast.Name):
        if node.id in names:
            return names[node.id]
        if node.id == "pi":
            return math.pi
        raise ValueError(f"{where}: unknown name {node.id!r} (declare it under states or inputs)")
    if isinstance(node, ast.BinOp) and type(node.op) in _BIN:
        return _BIN[type(node.op)](_build(node.left, names, where), _build(node.right, names, where))
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UN:
        return _UN[type(node.op)](_build(node.operand, names, where))
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _FUNCS \
            and len(node.args) == 1 and not node.keywords:
        return _FUNCS[node.func.id](_build(node.args[0], names, where))
    if isinstance(node, ast.Call):
        fn = node.func.id if isinstance(node.func, ast.Name) else "?"
        raise ValueError(f"{where}: function {fn!r} with {len(node.args)} argument(s) not allowed "
                         f"(allowed, one argument each: {', '.join(_FUNCS)})")
    raise ValueError(f"{where}: {type(node).__name__} not allowed in an expression")


def check_expression(text: str, variables: list[str], where: str = "expression") -> None:
    """Raise ValueError naming ``where`` unless ``text`` is arithmetic in ``variables``."""
    _build(_tree(text, where), {v: ca.SX.sym(v) for v in variables}, where)


def ode_function(states: list[str], inputs: list[str], rhs: list[str]) -> ca.Function:
    """casadi.Function f(x, u) -> xdot of the ODE x' = rhs(x, u) written as text."""
    x, u = ca.SX.sym("x", len(states)), ca.SX.sym("u", len(inputs))
    names = {**{s: x[i] for i, s in enumerate(states)}, **{s: u[i] for i, s in enumerate(inputs)}}
    xdot = ca.vertcat(*[_build(_tree(e, f"rhs[{i}]"), names, f"rhs[{i}]") for i, e in enumerate(rhs)])
    return ca.Function("ode", [x, u], [xdot], ["x", "u"], ["xdot"])
