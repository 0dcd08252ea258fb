"""Quantities of spec.units: parse_quantity against hand values, and the documented bounds and
messages pinned (README: "a mass <= 1e5 kg, a length <= 1e3 m, a torque <= 1e12 N m, a time <= 1e3
s"; angles and joint coordinates 1e3, plain numbers 1e12). Each bound holds exactly at the bound
and refuses just beyond it.

Reference for the parsed values: each is written by hand from math.pi and the SI unit factors
(1 deg = pi/180 rad, 1 mm = 1e-3 m, 1 ms = 1e-3 s, 1 g = 1e-3 kg); nothing is computed by the
pipeline. Malformed strings must raise ValueError (the loader turns it into an exit-2 fault).
"""

from __future__ import annotations

import math

import pytest

from pipeline.spec.units import allowed_units, parse_quantity

# hand-stated from the README's quantity rules, not read from the module
DOCUMENTED = {"angle": (1e3, "rad"), "length": (1e3, "m"), "mass": (1e5, "kg"), "torque": (1e12, "N m"),
              "time": (1e3, "s"), "joint": (1e3, "rad or m"), "number": (1e12, ""), None: (1e12, "")}


@pytest.mark.parametrize("kind", list(DOCUMENTED))
def test_each_bound_holds_at_the_bound_and_refuses_beyond_it(kind):
    bound, unit = DOCUMENTED[kind]
    assert parse_quantity(bound, kind) == bound and parse_quantity(-bound, kind) == -bound
    with pytest.raises(ValueError) as exc:
        parse_quantity(bound * (1 + 1e-9), kind)
    expected = f"magnitude must be <= {bound:g}" + (f" {unit}" if unit else "")
    assert str(exc.value).startswith(expected), str(exc.value)


def test_messages_name_the_expected_kind_and_its_units():
    with pytest.raises(ValueError, match=r"^unit 'mm' is a length, expected an angle \(rad, deg\)$"):
        parse_quantity("45 mm", "angle")
    with pytest.raises(ValueError, match=r"^unit 'deg' is an angle, expected a torque or force \(N m, Nm, N\)$"):
        parse_quantity("100 deg", "torque")
    with pytest.raises(ValueError, match=r"^cannot read 'abc' as a length \(use a number or a number with one of: m, "
                                         r"mm, cm\)$"):
        parse_quantity("abc", "length")
    with pytest.raises(ValueError, match=r"^cannot read 'abc' as an angle \(use a number, '45 deg', 'pi/2'\)$"):
        parse_quantity("abc", "angle")
    with pytest.raises(ValueError, match=r"for a mass$"):
        parse_quantity("2e5 kg", "mass")


def test_without_a_kind_every_unit_is_allowed():
    # kind None: any known unit converts (hand values: 1 deg = pi/180 rad, 500 g = 0.5 kg)
    assert parse_quantity("180 deg") == pytest.approx(3.141592653589793, rel=1e-15)
    assert parse_quantity("500 g") == 0.5
    assert set(allowed_units(None)) >= {"rad", "deg", "m", "mm", "kg", "g", "N", "s", "ms"}
    assert "" not in allowed_units(None)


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
