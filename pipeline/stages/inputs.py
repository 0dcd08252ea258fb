"""What a stage is handed: the typed results of the stages it consumes, and where to tell its
progress. The runner (pipeline.runner) builds one per stage; stages never look up each other."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping

from pipeline.stages.result import OptimalResult, PlanResult, StageResult


def _quiet(line: str) -> None:
    """The default progress sink: nobody listens."""


@dataclass(frozen=True)
class StageInputs:
    """The inputs of one stage.

    Attributes
    ----------
    plan : PlanResult | None         replay, track: the plan of ``optimal`` or ``reference``
    optimal : OptimalResult | None   baselines: the optimal stage's result
    earlier : Mapping[str, StageResult]
        analysis: every stage that has a result so far (its items may quote their evidence)
    progress : Callable[[str], None]
        hears a line per step of a long stage (start k of n, refinement, checks)
    """

    plan: PlanResult | None = None
    optimal: OptimalResult | None = None
    earlier: Mapping[str, StageResult] = field(default_factory=dict)
    progress: Callable[[str], None] = _quiet

    def need_plan(self) -> PlanResult:
        """The plan, which the runner guarantees for the stages that declare it."""
        if self.plan is None:
            raise ValueError("this stage needs the plan of stage optimal or reference")
        return self.plan

    def need_optimal(self) -> OptimalResult:
        """The optimal stage's result, which the runner guarantees for ``baselines``."""
        if self.optimal is None:
            raise ValueError("this stage needs the result of stage optimal")
        return self.optimal
