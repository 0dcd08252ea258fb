"""What the two time-optimal solvers share (optimal.solve.TimeOptimal, optimal.state_limited.StateLimitedOptimal):
the task and settings, the progress line, the stopwatch of the steps, the direct OCP on a grid,
one multi-start solve as a row, the re-solve of a coarse solution on the finer grid, and the
feasible fallback: a collocation solution's own motion re-timed within the limits, its limits
tightened round by round until the plan holds every limit and reaches the goal (``feasible_collocation``)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from pipeline.optimal.direct import CollocationOCP, CollocationOptions, DirectSolution, direct_ocp, resampled
from pipeline.optimal.mesh import WARM_START
from pipeline.optimal.records import OptimalFailed, OptimalTask, PlanCandidate, StartRow
from pipeline.sim.trajectory import Trajectory
from pipeline.spec.faults import SolverError

LIMIT_TOL = 1e-6  # relative: a plan sample beyond a limit by more than this fails the certificate

#: the collocation solve's limits tightened by these fractions (torque limits, and the state limits'
#: half-span), one round each until the re-timed plan holds every limit and reaches the goal. A
#: minimum-time solution rides its limits at the nodes, so between them it overshoots, and a moving
#: goal cannot be slowed uniformly (its velocity would change): TOPP-RA with the end path speed
#: pinned must then speed up somewhere to make up for a slow-down, which a path on its limits up to
#: the goal cannot (toppra: "not controllable"; seen on 3R chains, issue 30 item 3a). The
#: tightened solution leaves that room; the re-timing, within the true limits, takes most of it back.
FEASIBLE_MARGINS = (0.0, 1e-3, 4e-3, 1.6e-2, 6.4e-2)


def on_a_mesh(t: np.ndarray) -> bool:
    """Are the grid nodes ``t`` unevenly spaced (a refined mesh, optimal.mesh)?"""
    h = np.diff(np.asarray(t, float))
    return bool(h.size > 1 and np.ptp(h) > 1e-9 * float(np.sum(h)))


@dataclass(frozen=True)
class FeasibleRound:
    """The outcome of :meth:`SolverBase.feasible_collocation`: the last plan tried (``cand``), its
    collocation solution (``direct``), the margin its limits were tightened by, whether the plan
    holds every limit and reaches the goal, and ``T_untightened`` (the collocation T within the
    true limits, None if that round was skipped or failed: only it estimates the grid's optimum)."""

    cand: PlanCandidate
    direct: DirectSolution
    margin: float
    feasible: bool
    T_untightened: float | None


class SolverBase:
    """A time-optimal solver's common state and steps.

    Parameters
    ----------
    task : OptimalTask    robot, limits and boundary states
    cfg                   spec.config.OptimalConfig
    sim                   spec.config.SimulateConfig (the plan's integration backend)
    progress : callable   hears one line per step (the CLI prints them), or None
    """

    #: say one line per multi-start solve (the torque-limited search does)
    SAYS_STARTS = False

    def __init__(self, task: OptimalTask, cfg, sim, progress: Callable[[str], None] | None = None):
        self.task = task
        self.robot, self.limits, self.x0, self.xf = task.robot, task.limits, task.x0, task.xf
        self.cfg, self.sim = cfg, sim
        self.say = progress or (lambda line: None)
        self.n = task.robot.nq
        self.clock: dict[str, float] = {}
        self._mark = time.perf_counter()

    # ---- what a subclass chooses --------------------------------------------------------------
    @property
    def hessian(self) -> str:
        """IPOPT's Hessian of the direct OCP: the configured one."""
        return self.cfg.hessian

    @property
    def bounds(self) -> Any:
        """(lower, upper) state bounds at every grid node, or None (torque limits only)."""
        return None

    # ---- bookkeeping --------------------------------------------------------------------------
    def lap(self, name: str) -> None:
        """Add the time since the last lap to ``clock[name]`` [s] (for the benchmarks' breakdown)."""
        now = time.perf_counter()
        self.clock[name] = self.clock.get(name, 0.0) + now - self._mark
        self._mark = now

    # ---- the direct OCP -----------------------------------------------------------------------
    def ocp(self, N: int, tol: float, transcription: str | None = None):
        """The direct OCP (optimal.direct.direct_ocp) on N intervals with IPOPT tolerance ``tol``
        (``transcription`` default: the configured one)."""
        c = self.cfg
        return direct_ocp(self.robot, self.limits, transcription=transcription or c.transcription, N=N, M=c.rk_steps, tol=tol,
                          max_iter=c.max_iter, hessian=self.hessian, max_wall_time=c.max_wall_time,
                          state_bounds=self.bounds)

    def start_row(self, guess, ocp) -> StartRow:
        """One multi-start solve from ``guess`` = (label, T0, X, U) as a row (errors included)."""
        label, T0, X, U = guess
        try:
            d = ocp.solve(self.x0, self.xf, T0, X, U)
        except SolverError as exc:
            if self.SAYS_STARTS:
                self.say(f"start {label}: {exc}")
            return StartRow(label, f"error: {exc}")
        if self.SAYS_STARTS:
            self.say(f"start {label}: {d.status}, T = {d.T:.6g} s, {d.iterations} iterations")
        return StartRow(label, d.status, iterations=d.iterations, T_direct=d.T, wall_time_s=d.wall_time, direct=d)

    @property
    def finer_grid(self) -> int:
        """The finer grid's intervals: ``fallback_grid``, at least the multi-start grid."""
        return max(self.cfg.fallback_grid, self.cfg.grid)

    def solve_finer(self, coarse: DirectSolution) -> DirectSolution:
        """The direct OCP on ``finer_grid`` intervals, warm-started from a coarse solution
        (IPOPT tolerance at most 1e-8); raises SolverError unless IPOPT converges."""
        N = self.finer_grid
        X, U = resampled(coarse, N)
        d = self.ocp(N, min(self.cfg.ipopt_tol, 1e-8)).solve(self.x0, self.xf, coarse.T, X, U)
        if not d.success:
            raise SolverError(f"IPOPT {d.status}")
        return d

    def collocation_primary(self, direct: DirectSolution, N: int | None = None, margin: float = 0.0) -> DirectSolution:
        """The minimum-time collocation solution on N intervals (default: ``direct``'s grid),
        warm-started from ``direct``, within the limits tightened by ``margin`` (:meth:`tightened`):
        the secondary solve's T must be the optimum of its own transcription, and the fallback plan
        follows its motion. Raises SolverError."""
        c = self.cfg
        limits, bounds = self.tightened(margin)
        if N is None and direct.A is not None and on_a_mesh(direct.t):
            # its own mesh, warm (optimal.mesh's solve): resampled onto a uniform grid the mesh
            # solution is no longer a near-optimum, and IPOPT on the degenerate optimum (free
            # joints) crawled: corpus ur5-003, 120 intervals, 3000 iterations, 41 s, not converged
            mesh_ocp = CollocationOCP(self.robot, limits, N=len(direct.U), tol=min(c.ipopt_tol, 1e-8),
                                      max_iter=c.max_iter, max_wall_time=c.max_wall_time, state_bounds=bounds,
                                      options=CollocationOptions(np.diff(direct.t) / direct.T, 0.0, WARM_START))
            d = mesh_ocp.solve(self.x0, self.xf, direct.T, direct.X, direct.U, A_guess=direct.A)
            if not d.success:
                raise SolverError(f"minimum-time collocation on the {len(direct.U)}-interval mesh: IPOPT {d.status}")
            return d
        N = len(direct.U) if N is None else N
        X, U = (direct.X, direct.U) if N == len(direct.U) else resampled(direct, N)
        ocp = direct_ocp(self.robot, limits, transcription="collocation", N=N, M=c.rk_steps,
                         tol=min(c.ipopt_tol, 1e-8), max_iter=c.max_iter, hessian=self.hessian,
                         max_wall_time=c.max_wall_time, state_bounds=bounds)
        d = ocp.solve(self.x0, self.xf, direct.T, X, U)
        if not d.success:
            raise SolverError(f"minimum-time collocation: IPOPT {d.status}")
        return d

    def tightened(self, margin: float) -> tuple[np.ndarray, Any]:
        """(torque limits, state bounds) tightened by ``margin``: the torque limits by that
        fraction, each finite state bound by that fraction of its half-span, never past the start
        or the goal (which the solve pins)."""
        limits = np.asarray(self.limits, float) * (1.0 - margin)
        if self.bounds is None or margin == 0.0:
            return limits, self.bounds
        lo, hi = (np.asarray(b, float) for b in self.bounds)
        half = np.where(np.isfinite(hi - lo), 0.5 * (hi - lo), 0.0)
        ends = np.vstack([self.x0, self.xf])
        return limits, (np.minimum(lo + margin * half, ends.min(axis=0)), np.maximum(hi - margin * half, ends.max(axis=0)))

    # ---- the feasible fallback ----------------------------------------------------------------
    def limits_check(self, traj: Trajectory) -> dict:
        """Largest excess over each limit along the plan, relative to the limit (<= 0: within)."""
        vel, pos = self.task.vel, self.task.pos
        out = {"torque": float(np.max(np.abs(traj.Q) / self.limits[None, :]) - 1.0)}
        if vel is not None:
            out["velocity"] = float(np.max(np.abs(traj.qd) / vel[None, :]) - 1.0)
        if pos is not None:
            lo, hi = pos[:, 0], pos[:, 1]
            span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
            out["position"] = float(np.max(np.maximum(lo - traj.q, traj.q - hi) / span[None, :]))
        return out

    def feasible(self, cand: PlanCandidate) -> bool:
        """The plan reaches the goal (``goal_tol`` of the state scale) and holds every limit on its samples."""
        return bool(cand.miss <= self.cfg.goal_tol
                    and all(v <= LIMIT_TOL for v in self.limits_check(cand.trajectory).values()))

    def plan_for(self, refined: Any, direct: DirectSolution) -> PlanCandidate:
        """The plan of a refined schedule or of a direct solution (each solver's own)."""
        raise NotImplementedError

    def plan_notes_list(self) -> list[str]:
        """The list ``plan_for`` adds its notes to (what re-timing a collocation plan found)."""
        raise NotImplementedError

    def feasible_collocation(self, direct: DirectSolution, N: int | None = None,
                             first: int = 0) -> FeasibleRound | None:
        """The first plan that holds every limit and reaches the goal: the collocation solution on
        N intervals (default ``direct``'s), warm-started, within the limits tightened by
        FEASIBLE_MARGINS[first], FEASIBLE_MARGINS[first + 1], ... (each round warm-started from
        the last), its own motion re-timed within the true limits (``plan_for``). The last round
        tried when none holds them; None if no round gave a plan. A round whose
        tightened solve fails ends the search (a wider margin is tighter still)."""
        out: FeasibleRound | None = None
        start, T0 = direct, None
        notes = self.plan_notes_list()
        kept, said = len(notes), list[str]()  # only the returned round's plan notes are kept
        for margin in FEASIBLE_MARGINS[first:]:
            try:
                d = self.collocation_primary(start, N, margin)
            except SolverError:
                break
            T0 = d.T if margin == 0.0 else T0
            start, N = d, None
            try:
                cand = self.plan_for(None, d)
            except OptimalFailed:  # its path cannot be timed within the limits: a wider margin may
                continue
            finally:
                round_said = notes[kept:]
                del notes[kept:]
            out, said = FeasibleRound(cand, d, margin, self.feasible(cand), T0), round_said
            if out.feasible:
                break
        notes += said
        return out
