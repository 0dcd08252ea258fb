"""The exception tree: every failure the pipeline raises on purpose derives from PipelineError.

Subclasses also derive from the matching built-in (ValueError, RuntimeError) so that callers who
do not know this package can still catch them sensibly.
"""

from __future__ import annotations


class PipelineError(Exception):
    """Root of every deliberate pipeline failure."""


class InputError(PipelineError, ValueError):
    """A problem or config file is invalid. Carries every fault found, not only the first.

    Parameters
    ----------
    path : str
        The file the faults belong to.
    faults : list of (key, message)
        ``key`` is a dotted key path such as ``robot.torque_limits[1]``.
    """

    def __init__(self, path: str, faults: list[tuple[str, str]]):
        self.path = str(path)
        self.faults = list(faults)
        super().__init__("\n".join(self.lines()))

    def lines(self) -> list[str]:
        return [f"{self.path}: {key}: {msg}" if key else f"{self.path}: {msg}"
                for key, msg in self.faults]


class InfeasibleError(InputError):
    """The task cannot be done within the limits (diagnosed before any solve)."""


class ModelError(PipelineError, ValueError):
    """A robot model cannot be built from its description."""


class SolverError(PipelineError, RuntimeError):
    """A numerical solver failed; stages turn this into a failed StageResult."""
