"""StageResult: what every stage returns, and the JSON conversion of the summary.json contract.

Failure is data: a stage that cannot solve returns ``status='failed'`` with a message; the report
shows it and the CLI exits non-zero. Answers are numbers, lists of numbers, booleans or short
strings; complex numbers become [re, im] pairs (see :func:`to_json`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np


@dataclass(frozen=True)
class StageResult:
    """Outcome of one stage.

    Attributes
    ----------
    stage : str                  'optimal', 'replay', 'track', 'analysis'
    status : 'ok' | 'warning' | 'failed'
        'warning': a result was produced but a check on it did not pass (the message says which);
        the report shows it and ``pipeline run --strict`` exits non-zero on it
    message : str                why it failed, or notes worth reading
    wall_time : float            s, the stage's own computation
    answers : dict               answer keys this stage contributes (exercises.md names)
    summary : dict               JSON-able figures for summary.json (solver stats, errors ...)
    tables : dict                name -> (header list, rows list) for the report
    trajectories : dict          name -> Trajectory, for plots and for later stages (not JSON)
    extras : dict                other typed objects later stages or the report need (not JSON)
    """

    stage: str
    status: Literal["ok", "warning", "failed"]
    message: str = ""
    wall_time: float = 0.0
    answers: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    tables: dict[str, tuple[list[str], list[list[Any]]]] = field(default_factory=dict)
    trajectories: dict[str, Any] = field(default_factory=dict)
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Usable by later stages: 'ok' or 'warning'."""
        return self.status != "failed"


def failed(stage: str, message: str, wall_time: float = 0.0) -> StageResult:
    return StageResult(stage, "failed", message, wall_time)


def to_json(v: Any) -> Any:
    """Numbers, lists, bools and strings; complex -> [re, im]; numpy -> Python; 1-element arrays
    stay lists only if they were lists."""
    if isinstance(v, dict):
        return {str(k): to_json(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [to_json(x) for x in v]
    if isinstance(v, np.ndarray):
        return [to_json(x) for x in v.tolist()]
    if isinstance(v, (complex, np.complexfloating)):
        return [float(np.real(v)), float(np.imag(v))]
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return float(v)
    return v


def per_joint(v) -> float | list[float]:
    """A 1-DOF problem answers with a number, an n-DOF one with a list in joint order."""
    a = np.atleast_1d(np.asarray(v, float))
    return float(a[0]) if a.size == 1 else [float(x) for x in a]
