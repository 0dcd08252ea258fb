"""The wall-clock guard of a solve or a simulation: it may only stop a run, never shape an answer.

Every solve and refinement is bounded by iteration counts (IPOPT ``max_iter``, SLSQP ``maxiter``
and restarts, pulse rounds), so its answer is the same on any machine. ``optimal.max_wall_time``
is a hang guard on top: a solve that runs past it raises :class:`OutOfWallTime`, which is not a
SolverError, so no caller's fallback (a coarser grid, another start, the guess) takes it for a
failed solve and answers otherwise; the stage fails with the message instead. A simulation's
``simulate.max_wall_time`` guards the same way (pipeline.sim): a sweep re-raises it rather than
count a failed sample, so a slow machine never changes a success rate.
"""

from __future__ import annotations

import time

from pipeline.spec.faults import PipelineError

#: IPOPT's status when its own ``max_wall_time`` option stopped it
IPOPT_OUT_OF_TIME = "Maximum_WallTime_Exceeded"


class OutOfWallTime(PipelineError):
    """A solve or a simulation ran past its wall-time guard: the run stops (forked workers re-raise it)."""

    stops_run = True  # util.parallel: a child's exception with this flag is raised in the parent


def out_of_time_message(what: str, limit: float, key: str = "optimal.max_wall_time") -> str:
    """The one wording of the failure (a test and the stage's message rely on it)."""
    return f"{what}: out of wall time ({key} = {limit:g} s); no answer is kept from a cut solve"


class WallGuard:
    """``check()`` raises OutOfWallTime once ``limit`` s have passed since the guard was made."""

    def __init__(self, limit: float, what: str, key: str = "optimal.max_wall_time"):
        self.limit, self.what, self.key = float(limit), what, key
        self._start = time.monotonic()

    def elapsed(self) -> float:
        """Seconds since the guard was made."""
        return time.monotonic() - self._start

    def check(self) -> None:
        """Raise OutOfWallTime if the limit has passed; otherwise nothing (the answer is untouched)."""
        if self.elapsed() > self.limit:
            raise OutOfWallTime(out_of_time_message(self.what, self.limit, self.key))


def ipopt_status_checked(status: str, what: str, limit: float) -> str:
    """``status`` unchanged, unless IPOPT stopped at its wall-time option: then OutOfWallTime."""
    if status == IPOPT_OUT_OF_TIME:
        raise OutOfWallTime(out_of_time_message(what, limit))
    return status
