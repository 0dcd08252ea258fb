"""What the two time-optimal solvers share (optimal.solve.TimeOptimal, optimal.state_limited.StateLimitedOptimal):
the task and settings, the progress line, the stopwatch of the steps, the direct OCP on a grid,
one multi-start solve as a row, and the re-solve of a coarse solution on the finer grid."""

from __future__ import annotations

import time
from typing import Any, Callable

from pipeline.optimal.direct import DirectSolution, direct_ocp, resampled
from pipeline.optimal.records import OptimalTask, StartRow
from pipeline.spec.faults import SolverError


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
    def ocp(self, N: int, tol: float):
        """The direct OCP (optimal.direct.direct_ocp) on N intervals with IPOPT tolerance ``tol``."""
        c = self.cfg
        return direct_ocp(self.robot, self.limits, transcription=c.transcription, N=N, M=c.rk_steps, tol=tol,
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

    def collocation_primary(self, direct: DirectSolution, N: int | None = None) -> DirectSolution:
        """The minimum-time collocation solution on N intervals (default: ``direct``'s grid),
        warm-started from ``direct``: the secondary solve's T must be the optimum of its own
        transcription, and the fallback plan follows its motion. Raises SolverError."""
        c = self.cfg
        N = len(direct.U) if N is None else N
        X, U = (direct.X, direct.U) if N == len(direct.U) else resampled(direct, N)
        ocp = direct_ocp(self.robot, self.limits, transcription="collocation", N=N, M=c.rk_steps,
                         tol=min(c.ipopt_tol, 1e-8), max_iter=c.max_iter, hessian=self.hessian,
                         max_wall_time=c.max_wall_time, state_bounds=self.bounds)
        d = ocp.solve(self.x0, self.xf, direct.T, X, U)
        if not d.success:
            raise SolverError(f"minimum-time collocation: IPOPT {d.status}")
        return d
