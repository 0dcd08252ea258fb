"""Issue 14, class 4: quantity parsing (pipeline.spec.units.parse_quantity) against hand values.

Reference: each expected value is written by hand from math.pi and the SI unit factors
(1 deg = pi/180 rad, 1 mm = 1e-3 m, 1 ms = 1e-3 s, 1 g = 1e-3 kg); nothing is computed by the
pipeline. Malformed strings must raise ValueError (the loader turns it into an exit-2 fault).
"""

from __future__ import annotations

import math

import pytest

from pipeline.spec.units import parse_quantity

PI = math.pi
CASES = [
    # (text, hand value)
    ("pi", PI),
    ("+pi", PI),
    ("-pi", -PI),
    ("- pi", -PI),
    ("-pi/4", -PI / 4),
    ("+pi/2", PI / 2),
    ("pi / 2", PI / 2),
    ("pi/2.5", PI / 2.5),
    ("2*pi", 2 * PI),
    ("2 * pi", 2 * PI),
    ("2pi", 2 * PI),
    ("3 pi/4", 3 * PI / 4),
    ("-2*pi/3", -2 * PI / 3),
    ("0.5*pi", PI / 2),
    ("1e-1 pi", 0.1 * PI),
    ("45 deg", PI / 4),
    ("-45 deg", -PI / 4),
    ("45deg", PI / 4),
    ("90 deg", PI / 2),
    ("1.5e-3 rad", 1.5e-3),
    ("-0.5 rad", -0.5),
    (".5 rad", 0.5),
    (" 10 mm ", 1e-2),
    ("10 mm", 1e-2),
    ("2.5 cm", 2.5e-2),
    ("3 m", 3.0),
    ("20 ms", 2e-2),
    ("1. s", 1.0),
    ("250 g", 0.25),
    ("2 kg", 2.0),
    ("5 N m", 5.0),
    ("5 Nm", 5.0),
    ("7 N", 7.0),
    ("1e3", 1000.0),
    ("-1E-2", -0.01),
    ("12", 12.0),
    (3, 3.0),
    (-0.25, -0.25),
]


@pytest.mark.parametrize("text,expected", CASES, ids=[repr(c[0]) for c in CASES])
def test_parse_quantity_hand_values(text, expected):
    # reference: hand value from math.pi and the SI factor of the unit (module docstring)
    got = parse_quantity(text)
    assert isinstance(got, float)
    assert got == pytest.approx(expected, rel=1e-15, abs=1e-300)


BAD = ["pi/", "45 degs", "--1", "--pi", "+-pi", "*pi", "pi/0", "pi*2", "pix", "2 pi pi", "", "  ", "deg",
       "1 2", "1e", "e5 pi", ".pi", "1 furlong", "inf", "nan", "45 DEG", "1,5"]


@pytest.mark.parametrize("text", BAD, ids=[repr(b) for b in BAD])
def test_parse_quantity_rejects_malformed(text):
    # reference: the accepted forms of the docstring (number [unit] | [sign][k[*]]pi[/d], d > 0);
    # anything else must be a ValueError (not silently a number, nor another exception type)
    with pytest.raises(ValueError):
        parse_quantity(text)


@pytest.mark.parametrize("value", [True, False, None, [1.0], float("inf"), float("-inf"), float("nan")])
def test_parse_quantity_rejects_non_quantities(value):
    # reference: booleans, containers and non-finite numbers are not quantities (docstring)
    with pytest.raises(ValueError):
        parse_quantity(value)


def test_sign_and_unit_factor_are_independent():
    # reference: linearity by hand: parse(-x u) = -parse(x u) and parse(x deg) = x pi / 180
    for x in (0.1, 1.0, 33.0, 720.0):
        assert parse_quantity(f"-{x} deg") == pytest.approx(-x * PI / 180, rel=1e-15)
        assert parse_quantity(f"{x} deg") == pytest.approx(x * PI / 180, rel=1e-15)
        assert parse_quantity(f"{x} mm") == pytest.approx(x * 1e-3, rel=1e-15)
