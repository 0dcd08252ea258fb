"""What stages return: a frozen StageResult, with typed subclasses for what later stages and
the report consume (the plan, error curves, baselines, analysis curves).

Failure is data: a stage that cannot solve returns ``status='failed'`` with a message; the report
shows it and the CLI exits non-zero. Answers are numbers, lists of numbers, booleans or short
strings (pipeline.util.jsonify converts them for summary.json).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from pipeline.sim.plan import Plan


@dataclass(frozen=True)
class StageResult:
    """Outcome of one stage.

    Attributes
    ----------
    stage : str                  'optimal', 'reference', 'replay', 'track', 'baselines', 'analysis'
    status : 'ok' | 'warning' | 'failed'
        'warning': a result was produced but a check on it did not pass (the message says which);
        the report shows it and ``pipeline run --strict`` exits non-zero on it
    message : str                why it failed, or notes worth reading
    wall_time : float            s, the stage's own computation (goes to timing.json only)
    answers : dict               answer keys this stage contributes (named as in problems/README.md)
    summary : dict               JSON-able figures for summary.json (solver stats, errors ...)
    tables : dict                name -> (header list, rows list) for the report
    trajectories : dict          name -> Trajectory, for plots (not JSON)
    traceback : str | None       an internal error's traceback (shown with --verbose)
    """

    stage: str
    status: Literal["ok", "warning", "failed"]
    message: str = ""
    wall_time: float = 0.0
    answers: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    tables: dict[str, tuple[list[str], list[list[Any]]]] = field(default_factory=dict)
    trajectories: dict[str, Any] = field(default_factory=dict)
    traceback: str | None = None

    @property
    def ok(self) -> bool:
        """Usable by later stages: 'ok' or 'warning'."""
        return self.status != "failed"


@dataclass(frozen=True)
class PlanResult(StageResult):
    """optimal or reference: the plan replay and track consume."""

    plan: Plan | None = None


@dataclass(frozen=True)
class OptimalResult(PlanResult):
    """The optimal stage's plan plus the solver objects behind it (direct solution, detected
    structure, refinement, maximum-principle check), for inspection from Python."""

    direct: Any = None
    structure: Any = None
    refined: Any = None
    pmp: Any = None


@dataclass(frozen=True)
class SimulationResult(StageResult):
    """replay or track: one error curve e(t) = q - q_d, shape (N, n), per simulated run."""

    errors: dict[str, np.ndarray] = field(default_factory=dict)
    settle: dict[str, Any] = field(default_factory=dict)  # run -> its settle-window Trajectory on [T, T + S]


@dataclass(frozen=True)
class BaselinesResult(StageResult):
    """TOPP-RA / ruckig beside the optimum (optimal.baselines.Baseline records)."""

    baselines: tuple = ()


@dataclass(frozen=True)
class AnalysisResult(StageResult):
    """Curves the report plots: dicts with title, xlabel, ylabel, series [(label, t, y, style)]."""

    curves: tuple = ()


def failed(stage: str, message: str, wall_time: float = 0.0, traceback: str | None = None) -> StageResult:
    return StageResult(stage, "failed", message, wall_time, traceback=traceback)
