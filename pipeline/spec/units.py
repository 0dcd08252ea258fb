"""Quantities written in problem files: plain numbers (SI, radians) or strings such as '45 deg'."""

from __future__ import annotations

import math
import re

_FACTORS = {
    "": 1.0, "rad": 1.0, "deg": math.pi / 180.0, "m": 1.0, "mm": 1e-3, "cm": 1e-2,
    "s": 1.0, "ms": 1e-3, "kg": 1.0, "g": 1e-3, "N": 1.0, "Nm": 1.0, "N m": 1.0,
}
# k: an unsigned number (the sign is the leading group: no "--pi", "*pi"); d: nonzero
_PI = r"(?:(?P<k>(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*\*?\s*)?pi(?:\s*/\s*(?P<d>\d+(?:\.\d+)?))?"
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def parse_quantity(value: float | int | str) -> float:
    """Convert ``value`` to an SI float.

    Accepts numbers, ``'45 deg'``, ``'-0.5 rad'``, ``'pi/2'``, ``'-pi/4'``, ``'2*pi'``.

    Raises
    ------
    ValueError
        With a message naming the accepted forms.
    """
    if isinstance(value, bool):
        raise ValueError(f"expected a number, got {value!r}")
    if isinstance(value, (int, float)):
        if not math.isfinite(value):
            raise ValueError("must be finite")
        return float(value)
    if not isinstance(value, str):
        raise ValueError(f"expected a number or a string like '45 deg', got {value!r}")
    text = value.strip()
    m = re.fullmatch(r"(?P<sign>[-+]?)\s*" + _PI, text)
    if m:
        k = m.group("k")
        k = 1.0 if k is None else float(k)
        d = float(m.group("d")) if m.group("d") else 1.0
        if d == 0:
            raise ValueError(f"cannot read {value!r} as a quantity: division by zero")
        return (-1.0 if m.group("sign") == "-" else 1.0) * k * math.pi / d
    m = re.fullmatch(rf"(?P<num>{_NUM})\s*(?P<unit>[A-Za-z ]*)", text)
    if m and m.group("unit").strip() in _FACTORS:
        return float(m.group("num")) * _FACTORS[m.group("unit").strip()]
    raise ValueError(f"cannot read {value!r} as a quantity (use a number, '45 deg', 'pi/2')")
