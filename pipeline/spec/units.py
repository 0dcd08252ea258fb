"""Quantities written in problem files: plain numbers (SI, radians) or strings such as '45 deg'.

Every quantity has a kind (angle, length, mass, torque, time, or a joint coordinate, which is an
angle or a length); a unit of another kind is an error ('45 mm' for an angle, '100 deg' for a
torque), and so is a value that is not finite or beyond the kind's physical bound.
"""

from __future__ import annotations

import math
import re

_UNITS = {
    "angle": {"rad": 1.0, "deg": math.pi / 180.0},
    "length": {"m": 1.0, "mm": 1e-3, "cm": 1e-2},
    "mass": {"kg": 1.0, "g": 1e-3},
    "torque": {"N m": 1.0, "Nm": 1.0, "N": 1.0},   # a joint's generalised force: N m, or N if prismatic
    "time": {"s": 1.0, "ms": 1e-3},
}
_NAMES = {"angle": "an angle", "length": "a length", "mass": "a mass", "torque": "a torque or force",
          "time": "a time", "joint": "a joint coordinate (angle or length)", "number": "a plain number"}
KINDS = (*_UNITS, "joint", "number")
# the largest magnitude (SI) each kind may have: far beyond any arm, far below overflow
BOUNDS = {"angle": 1e3, "length": 1e3, "mass": 1e5, "torque": 1e12, "time": 1e3, "joint": 1e3, "number": 1e12,
          None: 1e12}
_SI = {"angle": "rad", "length": "m", "mass": "kg", "torque": "N m", "time": "s", "joint": "rad or m",
       "number": "", None: ""}
_FACTORS = {"": 1.0, **{u: f for units in _UNITS.values() for u, f in units.items()}}
_KIND_OF = {u: k for k, units in _UNITS.items() for u in units}
# k: an unsigned number (the sign is the leading group: no "--pi", "*pi"); d: nonzero
_PI = r"(?:(?P<k>(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*\*?\s*)?pi(?:\s*/\s*(?P<d>\d+(?:\.\d+)?))?"
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def allowed_units(kind: str | None) -> tuple[str, ...]:
    if kind is None:
        return tuple(u for u in _FACTORS if u)
    if kind == "joint":
        return (*_UNITS["angle"], *_UNITS["length"])
    return tuple(_UNITS.get(kind, ()))


def _checked(x: float, kind: str | None, value, bound: float | None = None) -> float:
    if not math.isfinite(x):
        raise ValueError("must be finite")
    bound = BOUNDS[kind] if bound is None else bound
    if abs(x) > bound:
        unit = f" {_SI[kind]}" if _SI[kind] else ""
        raise ValueError(f"magnitude must be <= {bound:g}{unit}" + (f" for {_NAMES[kind]}" if kind else ""))
    return float(x)


def parse_quantity(value: float | int | str, kind: str | None = None, bound: float | None = None) -> float:
    """Convert ``value`` to an SI float, checked against ``kind`` (None: any unit) and its bound
    (spec.units.BOUNDS, or ``bound``).

    Accepts numbers, ``'45 deg'``, ``'-0.5 rad'``, ``'pi/2'``, ``'-pi/4'``, ``'2*pi'`` (pi only for
    angles and joint coordinates), ``'20 mm'``, ``'500 g'``, ``'100 N m'``, ``'20 ms'``.

    Raises
    ------
    ValueError
        With a one-line message naming the accepted forms, the expected kind or the bound.
    """
    if isinstance(value, bool):
        raise ValueError("expected a number, not true/false")
    if isinstance(value, (int, float)):
        try:
            x = float(value)
        except OverflowError:  # an int beyond float range
            raise ValueError("must be finite") from None
        return _checked(x, kind, value, bound)
    if not isinstance(value, str):
        raise ValueError("expected a number or a string like '45 deg'")
    text = value.strip()
    m = re.fullmatch(r"(?P<sign>[-+]?)\s*" + _PI, text)
    if m:
        if kind not in (None, "angle", "joint"):
            raise ValueError(f"pi is an angle; expected {_NAMES[kind]}")
        k = float(m.group("k")) if m.group("k") else 1.0
        d = float(m.group("d")) if m.group("d") else 1.0
        if d == 0:
            raise ValueError("division by zero")
        return _checked((-1.0 if m.group("sign") == "-" else 1.0) * k * math.pi / d, kind, value, bound)
    m = re.fullmatch(rf"(?P<num>{_NUM})\s*(?P<unit>[A-Za-z ]*)", text)
    unit = m.group("unit").strip() if m else None
    if m is not None and unit is not None and unit in _FACTORS:
        if unit and kind is not None and unit not in allowed_units(kind):
            hint = ", ".join(allowed_units(kind)) or "no unit"
            raise ValueError(f"unit '{unit}' is {_NAMES[_KIND_OF[unit]]}, expected {_NAMES[kind]} ({hint})")
        return _checked(float(m.group("num")) * _FACTORS[unit], kind, value, bound)
    forms = "a number, '45 deg', 'pi/2'" if kind in (None, "angle", "joint") else \
        f"a number or a number with one of: {', '.join(allowed_units(kind)) or 'no unit'}"
    raise ValueError(f"cannot read {value[:40]!r} as {_NAMES.get(kind or '', 'a quantity')} (use {forms})")
