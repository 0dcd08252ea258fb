"""The one JSON converter of the project (summary.json, misprint records, sweep tables)."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np


def to_json(v: Any) -> Any:
    """Plain JSON values: numpy -> Python, tuples -> lists, complex -> [re, im]."""
    if isinstance(v, Mapping):
        return {str(k): to_json(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [to_json(x) for x in v]
    if isinstance(v, np.ndarray):
        return [to_json(x) for x in v.tolist()]
    if isinstance(v, (complex, np.complexfloating)):
        z = complex(v)
        return [z.real, z.imag]
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return float(v)
    return v


def per_joint(v) -> float | list[float]:
    """A 1-DOF problem answers with a number, an n-DOF one with a list in joint order."""
    a = np.atleast_1d(np.asarray(v, float))
    return float(a[0]) if a.size == 1 else [float(x) for x in a]
