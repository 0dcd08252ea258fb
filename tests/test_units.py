"""spec.units' one-line messages, pinned whole (a problem file's author reads them), and a caller's
own bound on every form of quantity. Each expected message is written by hand from the rules in
parse_quantity's docstring and the module's tables (kind names, SI units, BOUNDS); each bound case
is decided by hand: 2 pi = 6.28 rad and 10 m both exceed a bound of 5, 1.5 rad and 3 m do not.
"""

from __future__ import annotations

import re

import pytest

from pipeline.spec.units import parse_quantity


@pytest.mark.parametrize("value, message", [
    (True, "expected a number, not true/false"),
    (10 ** 400, "must be finite"),                      # an int beyond float range
    ([1.0], "expected a number or a string like '45 deg'"),
    ("pi/0", "division by zero"),
])
def test_messages_for_values_that_are_no_quantity(value, message):
    with pytest.raises(ValueError, match=rf"^{re.escape(message)}$"):
        parse_quantity(value)


@pytest.mark.parametrize("value, kind, message", [
    # no SI unit to name for plain numbers and kind None: nothing between the bound and the end
    (2e12, None, "magnitude must be <= 1e+12"),
    (2e12, "number", "magnitude must be <= 1e+12 for a plain number"),
    (2e3, "angle", "magnitude must be <= 1000 rad for an angle"),
])
def test_bound_messages_name_the_si_unit_only_when_there_is_one(value, kind, message):
    with pytest.raises(ValueError, match=rf"^{re.escape(message)}$"):
        parse_quantity(value, kind)


def test_cannot_read_messages_by_kind():
    # joint coordinates accept pi like angles; kind None names "a quantity"
    with pytest.raises(ValueError, match=r"^cannot read 'abc' as a joint coordinate \(angle or length\) "
                                         r"\(use a number, '45 deg', 'pi/2'\)$"):
        parse_quantity("abc", "joint")
    with pytest.raises(ValueError, match=r"^cannot read 'abc' as a quantity \(use a number, '45 deg', 'pi/2'\)$"):
        parse_quantity("abc")
    # a kind without units: 'no unit' in both the hint of a wrong unit and the forms
    with pytest.raises(ValueError, match=r"^unit 'm' is a length, expected a plain number \(no unit\)$"):
        parse_quantity("3 m", "number")
    with pytest.raises(ValueError, match=r"^cannot read 'abc' as a plain number \(use a number or a number "
                                         r"with one of: no unit\)$"):
        parse_quantity("abc", "number")


def test_cannot_read_quotes_the_first_40_characters():
    text = "x" * 39 + "yz"  # 41 characters: the message quotes 39 x and the y, not the z
    with pytest.raises(ValueError, match=rf"^cannot read '{'x' * 39}y' as a length"):
        parse_quantity(text, "length")


@pytest.mark.parametrize("text, kind, refused", [
    ("2*pi", "angle", True), ("1.5 rad", "angle", False), ("10 m", "length", True), ("3 m", "length", False),
    (10.0, "length", True), (3.0, "length", False),
])
def test_a_callers_bound_applies_to_every_form(text, kind, refused):
    unit = "rad" if kind == "angle" else "m"
    if refused:
        with pytest.raises(ValueError, match=rf"^magnitude must be <= 5 {unit} for a"):
            parse_quantity(text, kind, bound=5.0)
    else:
        assert parse_quantity(text, kind, bound=5.0) == pytest.approx({"1.5 rad": 1.5}.get(str(text), 3.0),
                                                                      rel=1e-15)
