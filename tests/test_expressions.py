"""Arithmetic from problem files as CasADi expressions (pipeline.spec.expressions): what evaluates
to what, the node limit, and the error messages naming where the text came from.

References: the values are hand-evaluated (pi = math.pi, -x for x = 2 is -2); node counts use
Python's own ast.walk, the measure the module documents (MAX_NODES).
"""

from __future__ import annotations

import ast
import math

import numpy as np
import pytest

from pipeline.spec.expressions import MAX_NODES, check_expression, ode_function


def _eval(rhs: list[str], x: list[float], u: list[float] | None = None) -> np.ndarray:
    f = ode_function([f"s{i}" for i in range(len(x))], ["v"], rhs)
    return np.asarray(f(x=x, u=u or [0.0])["xdot"]).ravel()


def test_pi_unary_minus_and_powers_evaluate_by_hand():
    # s0 = 2, v = 3: pi, -s0 = -2, +s0 = 2, s0^3 = 8, -(s0 + v) = -5 (hand)
    out = _eval(["pi", "-s0", "+s0", "s0^3", "-(s0 + v)"], [2.0], [3.0])
    np.testing.assert_allclose(out, [math.pi, -2.0, 2.0, 8.0, -5.0], rtol=1e-15)


def test_ode_function_interface_is_x_u_to_xdot():
    f = ode_function(["a"], ["b"], ["a * b"])
    assert f.name() == "ode"
    assert f.name_in() == ["x", "u"] and f.name_out() == ["xdot"]
    assert float(f(x=2.0, u=5.0)["xdot"]) == pytest.approx(10.0, rel=1e-15)


def _sum_of_nodes(n: int) -> str:
    """A sum whose ast.walk node count is exactly n (n = 3 k - 2 + 4 j, see below)."""
    # '1' is 1 node, '+ 1' adds 3 (BinOp, Add, Constant), '+ x' adds 4 (BinOp, Add, Name, Load)
    for j in range(4):
        k, rem = divmod(n - 4 * j + 2, 3)
        if rem == 0 and k >= 1:
            return " + ".join(["1"] * k + ["x"] * j)
    raise AssertionError(n)


def test_node_limit_is_max_nodes_inclusive():
    text = _sum_of_nodes(MAX_NODES)
    assert sum(1 for _ in ast.walk(ast.parse(text, mode="eval").body)) == MAX_NODES
    check_expression(text, ["x"])  # exactly MAX_NODES: accepted
    check_expression(_sum_of_nodes(MAX_NODES // 2 + 2), ["x"])  # about half: accepted
    with pytest.raises(ValueError, match=rf"^where: expression longer than {MAX_NODES} terms$"):
        check_expression(_sum_of_nodes(MAX_NODES + 1), ["x"], where="where")


def test_syntax_errors_quote_at_most_60_characters_of_the_text():
    text = "(" + "x + " * 30  # unclosed: 121 characters
    with pytest.raises(ValueError, match=r"^rhs: cannot parse ") as err:
        check_expression(text, ["x"], where="rhs")
    assert repr(text[:60]) in str(err.value) and repr(text[:61]) not in str(err.value)


@pytest.mark.parametrize("text, message", [
    ("1e999 * x", r"^w: numbers must be finite$"),
    ("foo", r"^w: unknown name 'foo' \(declare it under states or inputs\)$"),
    ("foo + x", r"^w: unknown name 'foo'"),
    ("x + foo", r"^w: unknown name 'foo'"),
    ("-foo", r"^w: unknown name 'foo'"),
])
def test_errors_name_where_the_text_came_from(text, message):
    with pytest.raises(ValueError, match=message):
        check_expression(text, ["x"], where="w")


def test_ode_errors_name_the_right_hand_side_entry():
    with pytest.raises(ValueError, match=r"^rhs\[1\]: unknown name 'y'"):
        ode_function(["x"], [], ["x", "y"])
    with pytest.raises(ValueError, match=r"^rhs\[0\]: cannot parse"):
        ode_function(["x"], [], ["x +"])


def test_elementary_functions_of_one_argument():
    # s0 = 0.5: sin, cos, exp, sqrt, abs of -s0 (hand-evaluated with math)
    out = _eval(["sin(s0)", "cos(s0)", "exp(s0)", "sqrt(s0)", "abs(-s0)"], [0.5])
    np.testing.assert_allclose(out, [math.sin(0.5), math.cos(0.5), math.exp(0.5), math.sqrt(0.5), 0.5], rtol=1e-15)


@pytest.mark.parametrize("text, message", [
    ("sin(x, x)", r"^w: function 'sin' with 2 argument\(s\) not allowed \(allowed, one argument each: sin, cos, tan,"),
    ("sin()", r"^w: function 'sin' with 0 argument\(s\) not allowed"),
    ("sin(x=1)", r"^w: function 'sin' with 0 argument\(s\) not allowed"),
    ("foo(x)", r"^w: function 'foo' with 1 argument\(s\) not allowed"),
    ("x.real(1)", r"^w: function '\?' with 1 argument\(s\) not allowed"),
    ("sin(foo)", r"^w: unknown name 'foo'"),
    ("lambda: 1", r"^w: Lambda not allowed in an expression$"),
    ("x[0]", r"^w: Subscript not allowed in an expression$"),
])
def test_calls_and_other_constructs_are_refused_by_name(text, message):
    with pytest.raises(ValueError, match=message):
        check_expression(text, ["x"], where="w")


def test_check_expression_names_expression_by_default():
    with pytest.raises(ValueError, match=r"^expression: unknown name 'y'"):
        check_expression("y", ["x"])
