"""The documented bounds and messages of spec.units, pinned (README: 'a mass <= 1e5 kg, a length
<= 1e3 m, a torque <= 1e12 N m, a time <= 1e3 s'; angles and joint coordinates 1e3, plain numbers
1e12). Each bound holds exactly at the bound and refuses just beyond it."""

from __future__ import annotations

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
