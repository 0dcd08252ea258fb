"""The frozen records both time-optimal solvers hand on (optimal.solve, optimal.state_limited).

A leaf module (it imports no solver), so that both solvers and the optimal stage share them
without importing one another:

- ``OptimalTask``: the problem data, the robot, its limits and the boundary states;
- ``StartRow``: one start of the multi-start, what it found, and (after the refinement step)
  what its structure refined to; a later step makes a new row with ``dataclasses.replace``;
- ``Check`` and ``Certificate``: the named conditions a solution was checked against, each with
  its residual, its tolerance and whether it passed, plus the solver's conclusion ``verified``;
- ``PlanCandidate``: a schedule integrated on the nominal model, with its miss of the goal;
- ``GapEstimate``: how far an unverified T may be above the optimum, with its method;
- ``OptimalFailed``: the error of a solve that produced no trusted plan.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from pipeline.sim.trajectory import TorqueSchedule, Trajectory
from pipeline.spec.faults import SolverError


@dataclass(frozen=True)
class OptimalTask:
    """A rest-to-rest (or state-to-state) time-optimal problem.

    Attributes
    ----------
    robot : Robot               the nominal model (n joints)
    limits : (n,) array         torque limits |Q_i| <= limits_i [N m or N]
    x0, xf : (2n,) arrays       start and goal states [q; qd]
    vel : (n,) array or None    velocity limits |qd_i| <= vel_i (None: none)
    pos : (n, 2) array or None  position limits lo_i <= q_i <= hi_i (None: none)
    """

    robot: Any
    limits: np.ndarray
    x0: np.ndarray
    xf: np.ndarray
    vel: np.ndarray | None = None
    pos: np.ndarray | None = None

    def __post_init__(self):
        # lists (from a problem file or a test) become float arrays; None stays None
        for name in ("limits", "x0", "xf", "vel", "pos"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, np.asarray(v, float))

    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper), each (2n,): the bounds of the state [q; qd] (+-inf where there is none)."""
        n = self.robot.nq
        lo, hi = np.full(2 * n, -np.inf), np.full(2 * n, np.inf)
        if self.pos is not None:
            lo[:n], hi[:n] = self.pos[:, 0], self.pos[:, 1]
        if self.vel is not None:
            lo[n:], hi[n:] = -self.vel, self.vel
        return lo, hi


@dataclass(frozen=True)
class StartRow:
    """One start of the multi-start.

    Attributes
    ----------
    guess : str                      the initial guess's label
    status : str                     IPOPT's status, or 'error: ...'
    iterations : int or None         IPOPT iterations (None: the solve raised)
    T_direct : float or None         the direct T on the coarse grid [s]
    wall_time_s : float or None      the solve's wall time [s] (timing.json only)
    direct : DirectSolution or None  the coarse-grid solution
    structure : Structure or None    its switching structure (converged starts of the torque-limited search)
    pattern : str or None            that structure's sign pattern, e.g. '+-/-+'
    bang_bang : bool or None         whether it is bang-bang
    T_refined : float or None        the refined T of its structure (None: not refined, or failed)
    refined : Refined or None        that refinement
    refined_from : int or None       the start (0-based) its structure was refined from
    note : str or None               why it was not refined
    """

    guess: str
    status: str
    iterations: int | None = None
    T_direct: float | None = None
    wall_time_s: float | None = None
    direct: Any = None
    structure: Any = None
    pattern: str | None = None
    bang_bang: bool | None = None
    T_refined: float | None = None
    refined: Any = None
    refined_from: int | None = None
    note: str | None = None

    @property
    def converged(self) -> bool:
        """The direct OCP converged from this start."""
        return self.direct is not None and bool(self.direct.success)

    @property
    def considered(self) -> bool:
        """The refinement step looked at this row (refined it, or said why not)."""
        return self.refined_from is not None or self.note is not None

    def to_summary(self) -> dict:
        """The row as summary.json's "multistart" shows it (no solver objects, no wall time)."""
        out: dict = {"guess": self.guess, "status": self.status}
        if self.iterations is not None:
            out.update(iterations=self.iterations, T_direct=self.T_direct)
        if self.structure is not None:
            out.update(pattern=self.pattern, bang_bang=self.bang_bang)
        if self.considered:
            out["T_refined"] = self.T_refined
        if self.refined_from is not None:
            out["refined_from"] = self.refined_from
        if self.note is not None:
            out["note"] = self.note
        return out


def no_convergence(starts: Sequence[StartRow]) -> str:
    """'a: error: ...; b: Infeasible': every start's status, for the error of a failed multi-start."""
    return "; ".join(f"{r.guess}: {r.status}" for r in starts)


@dataclass(frozen=True)
class Check:
    """One condition of a certificate.

    Attributes
    ----------
    name : str                    what is checked, e.g. 'goal', 'hamiltonian'
    residual : Any                its measured value (a float; a count; a mapping of floats, e.g.
                                  the excess over each kind of limit)
    tolerance : float or None     the bound the residual is held to (None: the condition is a
                                  solver's own convergence, or has no single bound)
    passed : bool                 whether it holds
    key : str                     summary.json's key of the residual
    tolerance_key : str or None   summary.json's key of the tolerance (None: not written)
    passed_key : str or None      summary.json's key of ``passed`` (None: not written)
    context : tuple of (key, value)  numbers written beside it (between the tolerance and ``passed``)
    """

    name: str
    residual: Any
    tolerance: float | None
    passed: bool
    key: str
    tolerance_key: str | None = None
    passed_key: str | None = None
    context: tuple[tuple[str, Any], ...] = ()

    def entries(self) -> list[tuple[str, Any]]:
        """(summary key, value) pairs, in summary.json's order."""
        out = [(self.key, self.residual)]
        if self.tolerance_key is not None:
            out.append((self.tolerance_key, self.tolerance))
        out += list(self.context)
        if self.passed_key is not None:
            out.append((self.passed_key, self.passed))
        return out


@dataclass(frozen=True)
class Reported:
    """A number written with a certificate that is no condition (e.g. the direct grids' T)."""

    key: str
    value: Any

    def entries(self) -> list[tuple[str, Any]]:
        return [(self.key, self.value)]


@dataclass(frozen=True)
class Certificate:
    """Which conditions of optimality (and of the plan) were checked, and whether they hold.

    Attributes
    ----------
    verified : bool                  the solver's conclusion: optimality shown (False when
                                     nothing was checked)
    method : str                     what was checked, in words
    items : tuple of Check | Reported  in summary.json's order
    """

    verified: bool
    method: str
    items: tuple[Check | Reported, ...] = ()

    @property
    def checks(self) -> tuple[Check, ...]:
        return tuple(i for i in self.items if isinstance(i, Check))

    def check(self, name: str) -> Check:
        """The check called ``name`` (KeyError if there is none)."""
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(name)

    def failed(self) -> list[str]:
        """The names of the checks that did not pass, in order."""
        return [c.name for c in self.checks if not c.passed]

    def residuals(self) -> dict:
        """summary.json's "residuals": every check's and reported number by its key."""
        return {k: v for item in self.items for k, v in item.entries()}

    def to_summary(self) -> dict:
        """summary.json's "certificate": {"verified", "method", "residuals"}."""
        return {"verified": bool(self.verified), "method": self.method, "residuals": self.residuals()}


@dataclass(frozen=True)
class GapEstimate:
    """How far above the optimum an unverified T may be: an estimate, not a bound.

    Attributes
    ----------
    value : float   seconds (>= 0)
    method : str    how it was computed, in words
    """

    value: float
    method: str

    def sentence(self) -> str:
        return f"T may be up to ~{self.value:.2e} s above the optimum ({self.method}; an estimate, not a bound)"


@dataclass
class PlanCandidate:
    """A torque schedule integrated on the nominal model, with its miss of the goal.

    ``schedule`` is a TorqueSchedule, or a callable ``(t, piece) -> Q`` of the same form (a mode
    plan's or a re-timed collocation path's feedforward); ``switches`` per joint [s].
    """

    schedule: TorqueSchedule | Any
    T: float
    switches: list[list[float]]
    method: str
    reference: Any
    trajectory: Trajectory
    residual: np.ndarray
    miss: float  # max |x(T) - xf| / state scale (and |x(0) - x0|: a re-timed motion can leave another start)


class OptimalFailed(SolverError):
    """The optimal stage could not produce a trusted plan; ``starts`` keeps the multi-start rows."""

    def __init__(self, message: str, starts: Sequence[StartRow] | None = None):
        super().__init__(message)
        self.starts: list[StartRow] = list(starts or [])
