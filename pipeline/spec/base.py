"""The one strict-model base of every schema, the quantity type, and bounded value printing."""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field

from pipeline.spec.units import BOUNDS, parse_quantity


def quantity(kind: str | None) -> Any:
    """The annotated float type of a quantity of ``kind`` (spec.units.KINDS, None: any unit)."""
    return Annotated[float, BeforeValidator(lambda v: parse_quantity(v, kind))]


Quantity = quantity(None)
"""A float in SI units (radians for angles), written as a number or a string such as '45 deg'."""
Param = Annotated[float, BeforeValidator(lambda v: parse_quantity(v, None, bound=math.inf))]
"""A model parameter: finite, any unit here; its kind and bound come from its name (loading.py)."""
Angle, Length, Mass, Torque, Time, Joint = (quantity(k) for k in ("angle", "length", "mass", "torque", "time",
                                                                   "joint"))
Finite = Annotated[float, Field(allow_inf_nan=False, ge=-BOUNDS["number"], le=BOUNDS["number"])]
"""A plain finite number (no unit) of magnitude at most 1e12: gains, coefficients."""
Gain = Annotated[float, Field(allow_inf_nan=False, ge=0, le=1e9)]
"""A non-negative feedback gain or frequency, at most 1e9."""


MAX_TEXT = 4000  # characters of any one text value


class Strict(BaseModel):
    """Unknown keys are errors; validated models are immutable."""

    # str_max_length: no text of a problem file (a title, a note, a name) is longer than a page
    model_config = ConfigDict(extra="forbid", frozen=True, str_max_length=MAX_TEXT)


def short(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, never building more than it prints.

    Containers are walked item by item, so a huge list or string costs O(limit), not its size.
    """
    out: list[str] = []
    budget = [limit + 1]

    def emit(s: str) -> bool:
        out.append(s[: budget[0]])
        budget[0] -= len(s)
        return budget[0] > 0

    def walk(v: Any) -> bool:
        if isinstance(v, str):
            return emit(repr(v[:limit + 2]))
        if isinstance(v, (list, tuple)):
            if not emit("[" if isinstance(v, list) else "("):
                return False
            for k, x in enumerate(v):
                if (k and not emit(", ")) or not walk(x):
                    return False
            return emit("]" if isinstance(v, list) else ")")
        if isinstance(v, dict):
            if not emit("{"):
                return False
            for k, (a, b) in enumerate(v.items()):
                if (k and not emit(", ")) or not walk(a) or not emit(": ") or not walk(b):
                    return False
            return emit("}")
        return emit(repr(v))

    walk(value)
    s = "".join(out)
    return s if len(s) <= limit else s[: limit - 3] + "..."
