"""The time-optimal motion within torque, velocity and position limits, as named steps.

1. ``multistart``: the direct OCP with every grid node bounded by the state limits, from the
   same initial guesses as the torque-limited search (optimal.direct), exact Hessian;
2. ``mesh_refined`` (collocation): the best start refined on its own mesh (optimal.mesh: intervals
   added where the collocation defect or a junction says, re-solved warm, until T settles), its arcs
   read on ``fallback_grid`` equal intervals; or ``finer`` (shooting): the best start re-solved on
   ``fallback_grid`` intervals (a state arc's entry and exit take one interval each: a coarse grid
   blurs them into interior runs);
3. ``refine``: the arc structure read off the finer grid (optimal.arcs.detect_arcs) and refined on
   its phase durations (optimal.arcs.refine_arcs), or for a Pinocchio chain on each joint's
   junction instants (optimal.arc_times); a structure with interior (singular or
   constraint-free) arcs is never forced: the finer direct solution is the answer, with its grid
   error estimated from the two grids (the mesh gap on a refined mesh), its free joints' motion made
   unique by the hierarchical second solve (``unique_motion``, optimal.secondary: T held at
   T (1 + 1e-6), least squared torque of the interior joints);
4. ``plan_for``: the schedule integrated on the nominal model (CVODES, restarted at every junction);
5. ``certificate``: the multi-phase problem's KKT conditions (checked apart from the solver),
   every limit along the plan (junction instants included), the goal, and the gap to the finer
   direct solution within its grid error (``direct_grids``), each a named Check of one
   optimal.records.Certificate; for a mesh-refined collocation answer (``mesh_certificate``) the
   final mesh's IPOPT KKT residual, the mesh gap, the limits on dense samples, the goal and the
   re-timing's excess, no junction time claimed. ``verified`` only when all hold.

What it shares with the torque-limited solver (the stopwatch, the direct OCP, one multi-start
row, the finer-grid solve) is optimal.solver_base.SolverBase. A collocation solution's own
motion, re-timed within the limits (``collocation_plan``), is the plan of both solvers when no
structure is refined.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any, Callable

import numpy as np

from pipeline.optimal.arc_times import refine_arc_times
from pipeline.optimal.arcs import ArcRefined, ArcStructure, detect_arcs, mixed_dynamics, phase_params, refine_arcs
from pipeline.optimal.baselines import GeometricPath as _Path
from pipeline.optimal.direct import CollocationOCP, DirectOCP, DirectSolution, cubic_state_guess, initial_guesses, time_estimate
from pipeline.optimal.mesh import MeshHistory, MeshSettings, interval_defects, refine_mesh, uniform_view
from pipeline.optimal.motion import CollocationMotion  # noqa: F401  (re-exported: tests, mesh)
from pipeline.optimal.phase_flow import flow_for
from pipeline.optimal.records import (
    Certificate,
    Check,
    OptimalFailed,
    OptimalTask,
    PlanCandidate,
    Reported,
    StartRow,
    no_convergence,
)
from pipeline.optimal.secondary import SECONDARY_EPS, FixedTimeSettings, Secondary, hierarchical, resolved
from pipeline.optimal.solver_base import FEASIBLE_MARGINS, LIMIT_TOL, SolverBase
from pipeline.optimal.structure import MotionTask
from pipeline.sim.casadi_backend import reference_from_modes, reference_from_retimed, reference_from_schedule
from pipeline.sim.plan import Plan
from pipeline.sim.runs import run_law
from pipeline.sim.trajectory import TorqueSchedule, Trajectory, from_dense
from pipeline.sim.verdict import Verdict, VerdictKind
from pipeline.spec.faults import SolverError
from pipeline.util.parallel import available_workers, fork_map
from pipeline.util.wall import OutOfWallTime, out_of_time_message

KKT_TOL = 1e-6    # the refinements' own bound: they succeed iff KKT < 1e-6 and residual < 1e-8 (optimal.arcs, arc_times)


class ModeSchedule:
    """``schedule(t, piece) -> Q``: the given torques of a mode plan, and on the state arcs the
    torque of the nominal plan there (inverse dynamics of its dense solution): what an open-loop
    replay applies."""

    def __init__(self, robot, breaks, params, trajectory: Trajectory):
        self.robot, self.breaks, self.params, self.trajectory = robot, np.asarray(breaks), np.asarray(params), trajectory
        self.n = robot.nq

    def piece(self, t: float) -> int:
        k = int(np.searchsorted(self.breaks, t, side="right") - 1)
        return min(max(k, 0), len(self.params) - 1)

    def __call__(self, t: float, piece: int | None = None) -> np.ndarray:
        k = self.piece(t) if piece is None else piece
        u, s = self.params[k, :self.n], self.params[k, self.n:]
        if s.all() or self.trajectory.dense is None:
            return u.copy()
        q, qd, qdd = self.trajectory.dense(t, k)
        return np.where(s > 0, u, self.robot.inverse_dynamics(q, qd, qdd))


class _CubicPath(_Path):
    """A CollocationMotion as a TOPP-RA geometric path (optimal.baselines._Path: toppra's
    AbstractGeometricPath interface, duck-typed): s is the motion's own time, q(s) its piecewise cubic."""

    def __init__(self, motion: CollocationMotion):
        self.m = motion

    @property
    def dof(self) -> int:
        return self.m.n

    @property
    def path_interval(self):
        return np.array([self.m.t[0], self.m.t[-1]])

    def __call__(self, s, order=0):
        s = np.atleast_1d(np.asarray(s, float))
        k = np.clip(np.searchsorted(self.m.t, s, side="right") - 1, 0, len(self.m.t) - 2)
        out = np.empty((len(s), self.m.n))
        for kk in np.unique(k):
            idx = k == kk
            if order == 3:
                out[idx] = (self.m.A[kk, 1] - self.m.A[kk, 0]) / (self.m.t[kk + 1] - self.m.t[kk])
            else:
                out[idx] = self.m.many(s[idx], int(kk))[order]
        return out


class RetimedMotion:
    """A piecewise-cubic path q(s) (a CollocationMotion, s its time) followed with the TOPP-RA
    timing: on interval i of the TOPP-RA grid (inside path piece k_i) s = s_i + sd_i tau + u_i tau^2/2,
    so qd = q'(s) sd and qdd = q''(s) sd^2 + q'(s) u_i. ``t`` are the grid instants; ``many``,
    ``params`` (for sim.casadi_backend.reference_from_retimed), ``schedule`` and ``scaled(alpha)``
    (the same motion alpha times slower) as for CollocationMotion."""

    def __init__(self, robot, path: CollocationMotion, s, sd, u, tk):
        self.robot, self.path, self.n = robot, path, robot.nq
        self.s, self.sd, self.u, self.t = (np.asarray(v, float) for v in (s, sd, u, tk))
        self.piece = np.clip(np.searchsorted(path.t, self.s[:-1], side="right") - 1, 0, len(path.t) - 2)

    @property
    def T(self) -> float:
        return float(self.t[-1])

    def scaled(self, alpha: float) -> "RetimedMotion":
        return RetimedMotion(self.robot, self.path, self.s, self.sd / alpha, self.u / alpha**2, self.t * alpha)

    def many(self, ts, i: int):
        tau = np.asarray(ts, float) - self.t[i]
        s = np.clip(self.s[i] + self.sd[i] * tau + 0.5 * self.u[i] * tau**2, self.s[i], self.s[i + 1])
        sdot = (self.sd[i] + self.u[i] * tau)[:, None]
        q, q1, q2 = self.path.many(s, int(self.piece[i]))
        return q, q1 * sdot, q2 * sdot**2 + q1 * self.u[i]

    def __call__(self, t: float, i: int = 0):
        q, qd, qdd = self.many([t], i)
        return q[0], qd[0], qdd[0]

    def params(self) -> np.ndarray:
        P, k = self.path, self.piece
        n = self.n
        return np.hstack([P.X[k, :n], P.X[k, n:], P.A[k, 0], P.A[k, 1], P.t[k, None], (P.t[k + 1] - P.t[k])[:, None],
                          self.s[:-1, None], self.sd[:-1, None], self.u[:, None], self.t[:-1, None]])

    def schedule(self, t: float, piece: int | None = None) -> np.ndarray:
        i = piece if piece is not None else min(max(int(np.searchsorted(self.t, t, side="right") - 1), 0),
                                                len(self.t) - 2)
        return self.robot.inverse_dynamics(*self(t, i))


RETIME_PER_PIECE = 4     # TOPP-RA gridpoints per path piece to start with (the nodes included)
RETIME_ROUNDS = 4        # rounds of bisecting the TOPP-RA intervals whose midpoint breaks a limit
RETIME_EXCESS = 1e-4     # ... by more than this (relative); time_scale's slow-down covers the rest


def retime_grid(t: np.ndarray, gridpoints: int, per_piece: int = RETIME_PER_PIECE) -> np.ndarray:
    """TOPP-RA's grid on a path with nodes ``t``: every node, ``per_piece`` points per piece and
    ``gridpoints`` clustered towards both ends, where the path's speed q'(s) -> 0 (rest) makes the
    path velocity jump within the first interval (as optimal.baselines.toppra_along)."""
    c = t[0] + (t[-1] - t[0]) * 0.5 * (1 - np.cos(np.pi * np.arange(gridpoints) / (gridpoints - 1)))
    per = np.concatenate([np.linspace(t[k], t[k + 1], per_piece + 1)[:-1] for k in range(len(t) - 1)] + [t[-1:]])
    near = np.min(np.abs(c[:, None] - per[None, :]), axis=1) <= 1e-9 * (t[-1] - t[0])
    return np.unique(np.concatenate([per, c[~near]]))  # every path node kept: no interval spans two pieces


def retimed(robot, motion: CollocationMotion, limits, vel, gridpoints: int = 1000,
            grid: np.ndarray | None = None) -> RetimedMotion | None:
    """The motion's path re-timed by TOPP-RA within the torque and velocity limits
    (pipeline.optimal.baselines.toppra_parametrize) on ``grid`` (default :func:`retime_grid` with
    one point per piece); None if TOPP-RA fails."""
    from pipeline.optimal.baselines import toppra_parametrize

    grid = retime_grid(motion.t, gridpoints, 1) if grid is None else grid
    # the path is parametrised by the motion's own time: a moving start or goal keeps its
    # velocity only with sd = 1 there (TOPP-RA's default, sd = 0, would end the plan at rest)
    moving = moving_ends(motion)
    ends = (1.0 if moving[0] else 0.0, 1.0 if moving[1] else 0.0)
    out = toppra_parametrize(robot, _CubicPath(motion), limits, grid, vel, sd_ends=ends)
    if isinstance(out, str):
        return None
    return RetimedMotion(robot, motion, grid, *out)


def moving_ends(motion: CollocationMotion) -> tuple[bool, bool]:
    """Whether the motion starts and ends moving (a velocity not zero)."""
    n = motion.n
    return bool(np.any(motion.X[0, n:] != 0.0)), bool(np.any(motion.X[-1, n:] != 0.0))


PIN_ROUNDS = 3      # re-timings within shrunk limits, in place of a uniform slow-down that cannot serve
SCALE_MARGIN = 1e-5  # time_scale's margin: what a re-timing must leave below each limit


def retimed_pinned(robot, motion: CollocationMotion, limits, vel,
                   found: tuple[RetimedMotion, float]) -> tuple[RetimedMotion, float]:
    """A re-timing that needs no slow-down, if one is found in PIN_ROUNDS, where a uniform
    slow-down alpha > 1 cannot serve: it changes the end velocities (the plan misses a moving
    goal), and none holds a torque limit that gravity alone breaks where the re-timing passes it
    at speed (alpha = inf; corpus task chain_3r-010). TOPP-RA runs again within each limit
    shrunk by the excess of the last re-timing over it on dense samples (and SCALE_MARGIN), its
    slow-down measured within the true limits. The one of least slow-down, then least T (``found``
    included)."""
    lim = np.asarray(limits, float)
    v = None if vel is None else np.asarray(vel, float)
    best, trial = found, found[0]
    shrink_Q, shrink_v = np.ones_like(lim), None if v is None else np.ones_like(v)
    for _ in range(PIN_ROUNDS):
        if best[1] == 1.0:
            break
        eQ, ev = dense_excess(robot, trial, lim, v)
        shrink_Q = shrink_Q * (1 - 2 * SCALE_MARGIN) / (1 + np.maximum(eQ, 0.0))
        if shrink_v is not None and ev is not None:
            shrink_v = shrink_v * (1 - 2 * SCALE_MARGIN) / (1 + np.maximum(ev, 0.0))
        out = retimed_within(robot, motion, lim * shrink_Q, None if v is None else v * shrink_v)
        if out is None:
            break
        trial = out[0]
        alpha = time_scale(robot, trial, lim, v)
        if (alpha, trial.T) < (best[1], best[0].T):
            best = (trial, alpha)
    return best


def _dense(motion, samples: int):
    """(q, qd, qdd), each (n, about ``samples``): the motion on every interval, both ends included."""
    per = max(8, samples // max(len(motion.t) - 1, 1))
    parts = [motion.many(np.linspace(motion.t[k], motion.t[k + 1], per), k) for k in range(len(motion.t) - 1)]
    return tuple(np.vstack([p[j] for p in parts]).T for j in range(3))


def dense_excess(robot, motion, lim: np.ndarray, vel, samples: int = 5000) -> tuple[np.ndarray, np.ndarray | None]:
    """(torque excess (n,), velocity excess (n,) or None): max |Q_i| / Qmax_i - 1 and max |qd_i| / v_i - 1
    on the samples of :func:`_dense`."""
    q, qd, qdd = _dense(motion, samples)
    Q = np.array(robot.mapped("id", q.shape[1])(q, qd, qdd))
    eQ = np.max(np.abs(Q), axis=1) / lim - 1.0
    return eQ, None if vel is None else np.max(np.abs(qd), axis=1) / vel - 1.0


def retimed_within(robot, motion: CollocationMotion, limits, vel,
                   gridpoints: int = 1000) -> tuple[RetimedMotion, float] | None:
    """(re-timing, its time_scale): the TOPP-RA re-timing that, slowed uniformly to hold every
    limit on dense samples, is the shortest of up to RETIME_ROUNDS + 1 grids; None if TOPP-RA fails
    on the first.

    TOPP-RA holds the limits at its gridpoints only: where a path piece bends fast (a junction on
    a coarse mesh) the torque between two of them overshoots (measured: 2.6 % on a 2R arm's full
    turn at N = 120, hence a 2.3 % uniform slow-down, issue 30 item 3a). So the grid starts with
    RETIME_PER_PIECE points per piece (:func:`retime_grid`), and each round bisects the intervals
    whose midpoint breaks a limit by more than RETIME_EXCESS. Every round's result is slowed to
    hold the limits (:func:`time_scale`) and the shortest kept: where both path joints ride their
    limits TOPP-RA's own solution can break them at a gridpoint (seen: 13 % on one 386-interval
    mesh), and bisecting cannot help there."""
    lim = np.asarray(limits, float)
    grid = retime_grid(motion.t, gridpoints)
    best: tuple[RetimedMotion, float] | None = None
    for _ in range(RETIME_ROUNDS + 1):
        rt = retimed(robot, motion, limits, vel, grid=grid)
        if rt is None:
            break
        alpha = time_scale(robot, rt, limits, vel)
        if best is None or rt.T * alpha < best[0].T * best[1]:
            best = (rt, alpha)
        bad = (_midpoint_excess(robot, rt, lim, vel) > RETIME_EXCESS) & (np.diff(grid) > 1e-6 * rt.T)
        if not bad.any() or alpha == 1.0:
            break
        grid = np.unique(np.concatenate([grid, 0.5 * (grid[:-1] + grid[1:])[bad]]))
    return best


def _midpoint_excess(robot, rt: RetimedMotion, lim: np.ndarray, vel) -> np.ndarray:
    """(intervals,) the largest relative excess over a torque or velocity limit at each TOPP-RA interval's midpoint."""
    mid = 0.5 * (rt.t[:-1] + rt.t[1:])
    parts = [rt.many([tm], i) for i, tm in enumerate(mid)]
    q, qd, qdd = (np.vstack([p[j] for p in parts]) for j in range(3))
    Q = np.array(robot.mapped("id", q.shape[0])(q.T, qd.T, qdd.T)).T
    ex = np.max(np.abs(Q) / lim[None, :], axis=1) - 1.0
    if vel is not None:
        ex = np.maximum(ex, np.max(np.abs(qd) / np.asarray(vel, float)[None, :], axis=1) - 1.0)
    return ex


def time_scale(robot, motion, limits, vel, samples: int = 5000, margin: float = 1e-5) -> float:
    """The least alpha >= 1 (to 1e-10 relative) such that q(t / alpha) keeps |Q_i| <= (1 - margin)
    Qmax_i and |qd_i| <= (1 - margin) v_i at about ``samples`` instants (every interval's ends
    included; the margin covers what lies between them). Slowed by alpha, the motion has speed
    qd / alpha and acceleration qdd / alpha^2, so its torque is
        Q(alpha) = G(q) + V2 / alpha^2 + V1 / alpha + A / alpha^2
    (G: terms of q alone, gravity and springs; V2: Coriolis and centrifugal, quadratic in qd; V1:
    damping, linear in qd; A = D(q) qdd), each term from the model's own inverse dynamics at alpha
    = 1 and 2, and checked at alpha = 1.7 (a model not of this form is bisected on its inverse
    dynamics directly). The bisection then needs no dynamics (measured on the Panda's velocity-limited
    plan, 200 TOPP-RA points: 0.4 s instead of 2.1 s). inf if no alpha will do (gravity beyond a limit)."""
    lim = np.asarray(limits, float)[:, None]
    q, qd, qdd = _dense(motion, samples)
    ID = robot.mapped("id", q.shape[1])
    v = None if vel is None else np.asarray(vel, float)[:, None]
    zero = np.zeros_like(qd)
    G = np.array(ID(q, zero, zero))
    W1, W2 = np.array(ID(q, qd, zero)) - G, np.array(ID(q, 2 * qd, zero)) - G
    V2 = (W2 - 2 * W1) / 2
    V1, A = W1 - V2, np.array(ID(q, qd, qdd)) - G - W1

    probe = np.array(ID(q, qd / 1.7, qdd / 1.7**2))
    split = np.max(np.abs(probe - G - (V2 + A) / 1.7**2 - V1 / 1.7)) <= 1e-9 * max(float(np.max(np.abs(probe))), 1.0)

    def torque(alpha: float) -> np.ndarray:
        if split:
            return G + (V2 + A) / alpha**2 + V1 / alpha
        return np.array(ID(q, qd / alpha, qdd / alpha**2))  # not of the rigid-body form: evaluate it

    def ok(alpha: float) -> bool:
        if np.max(np.abs(torque(alpha)) / lim) > 1 - margin:
            return False
        return v is None or float(np.max(np.abs(qd) / (alpha * v))) <= 1 - margin

    if ok(1.0):
        return 1.0
    lo, hi = 1.0, 2.0
    while not ok(hi):
        lo, hi = hi, 2 * hi
        if hi > 1e6:
            return float("inf")
    while hi / lo - 1 > 1e-10:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def collocation_plan(robot, direct: DirectSolution, task: MotionTask, samples: int,
                     within: str, smooth_room: float | None = None) -> tuple[PlanCandidate, float | None, float,
                                                                          list[str]]:
    """(plan, T of the TOPP-RA re-timing or None, time scale, notes) of a collocation solution.

    Its own motion is the plan: integrating its piecewise-constant torques on an open-loop
    unstable arm drifts off the goal by the transcription's error (measured on a Panda whose
    wrist has slack: 7.7e-2 of the state scale at N = 120). The path is re-timed by TOPP-RA within
    the same limits (the grid solution breaks them between its nodes), then slowed by the least
    time scale that holds every limit on dense samples too. With ``smooth_room`` (relative), the
    collocation motion itself, only slowed, is the plan when it is at most that much longer than
    the TOPP-RA one: TOPP-RA's timing chatters where it starts from rest and on the arcs (the
    decoupled rotors' yaw torque: total variation 67.5 N m re-timed against 20 N m of the optimum's
    bang-cruise-bang), the collocation's torques are the optimum's own."""
    limits, vel, x0, xf = task.limits, task.vel, task.x0, task.xf  # vel None: torque limits only
    notes: list[str] = []
    base = CollocationMotion(robot, direct)
    found = retimed_within(robot, base, limits, vel)
    if found is not None and found[1] > 1.0 and (any(moving_ends(base)) or not np.isfinite(found[1])):
        found = retimed_pinned(robot, base, limits, vel, found)
    retimed_T = None
    if found is not None and smooth_room is not None:
        own = RetimedMotion(robot, base, direct.t, np.ones(len(direct.t)), np.zeros(len(direct.U)), direct.t)
        a_own = time_scale(robot, own, limits, vel)
        # slowed, the own motion leaves a moving start or goal at another velocity: it may replace
        # a re-timing only if it needs no slow-down or the re-timing needs one too (corpus ur5-003:
        # own motion slowed by 2.3 % missed its goal velocity by 0.02 rad/s; TOPP-RA's kept it)
        ends_kept = a_own == 1.0 or found[1] > 1.0 or not any(moving_ends(base))
        if ends_kept and own.T * a_own <= found[0].T * found[1] * (1 + smooth_room):
            found = None
    if found is None and smooth_room is not None:
        rt = RetimedMotion(robot, base, direct.t, np.ones(len(direct.t)), np.zeros(len(direct.U)), direct.t)
        alpha = time_scale(robot, rt, limits, vel)
    elif found is None:
        notes.append("TOPP-RA could not re-time the direct solution's path; slowed uniformly instead")
        rt = RetimedMotion(robot, base, direct.t, np.ones(len(direct.t)), np.zeros(len(direct.U)), direct.t)
        alpha = time_scale(robot, rt, limits, vel)
    else:
        rt, alpha = found
        retimed_T = rt.T
    if not np.isfinite(alpha):
        raise OptimalFailed("the direct solution's path cannot be timed within the limits: no slow-down up to "
                            "1e6 x holds them (gravity alone beyond a torque limit, or a velocity limit too small)")
    motion = rt.scaled(alpha)
    traj = from_dense(robot, motion.t, motion, samples, "plan (time-optimal, direct)")
    reference = reference_from_retimed(robot, motion.t, motion.params())
    residual = np.concatenate(traj.final()) - np.asarray(xf, float)
    xs = DirectOCP.state_scale(np.asarray(x0, float), np.asarray(xf, float), max(direct.T, 1e-300))
    # a slow-down scales the velocities: a moving start would begin slower than it is (corpus task
    # chain_3r-014: qd(0) / 2.2), so the start counts in the miss as the goal does
    start_miss = float(np.max(np.abs(np.concatenate([traj.q[0], traj.qd[0]]) - np.asarray(x0, float)) / xs))
    if start_miss > 1e-12:
        notes.append(f"slowed by {alpha:.6g}, the plan leaves the moving start at another velocity "
                     f"(a miss of {start_miss:.2e} of the state scale)")
    how = f"re-timed by TOPP-RA ({len(motion.t) - 1} intervals, T {retimed_T:.10g} s), " if retimed_T is not None else ""
    limits_held = "torque and velocity limits" if vel is not None else "torque limits"
    feedforward: Any = motion.schedule  # (t, piece) -> Q, as a TorqueSchedule is called
    cand = PlanCandidate(feedforward, motion.T, [[] for _ in range(robot.nq)],
                         f"direct collocation, N={len(direct.U)}, {within}: its path {how}slowed by {alpha:.8f} to "
                         f"hold the {limits_held} between the samples (the path, hence the positions, unchanged; "
                         "torques by inverse dynamics along it)", reference, traj, residual,
                         max(float(np.max(np.abs(residual) / xs)), start_miss))
    return cand, retimed_T, alpha, notes


@dataclass(frozen=True)
class DirectGrids:
    """The two direct solutions of a state-limited solve and what they estimate.

    Attributes
    ----------
    T_coarse, T_fine : float           the direct T on the multi-start and the finer grid [s]
    N_coarse, N_fine : int             their intervals
    grid_error_estimate : float        first-order estimate of T_fine - T* [s] (nan: one grid only)
    T_retimed : float or None          T of a collocation plan's TOPP-RA re-timing [s]
    time_scale : float                 the slow-down of a collocation plan that holds every limit
    plan_minus_direct : float or None  (unrefined answers) plan T - T_fine [s]
    plan_minus_optimum_estimate : float or None  (unrefined answers) plan T - T*, estimated [s]
    """

    T_coarse: float
    N_coarse: int
    T_fine: float
    N_fine: int
    grid_error_estimate: float
    T_retimed: float | None
    time_scale: float
    plan_minus_direct: float | None = None
    plan_minus_optimum_estimate: float | None = None

    def to_summary(self) -> dict:
        """The certificate's "direct" entry of summary.json."""
        out = {"T_coarse": self.T_coarse, "N_coarse": self.N_coarse, "T_fine": self.T_fine, "N_fine": self.N_fine,
               "grid_error_estimate": self.grid_error_estimate, "T_retimed": self.T_retimed,
               "time_scale": self.time_scale}
        if self.plan_minus_direct is not None:
            out.update(plan_minus_direct=self.plan_minus_direct,
                       plan_minus_optimum_estimate=self.plan_minus_optimum_estimate)
        return out


CERTIFICATE_METHOD = ("KKT conditions of the multi-phase problem min sum(tau) s.t. goal, arc entry conditions "
                      "and limits at the phase boundaries (multipliers fitted by bounded least squares at the SLSQP "
                      "solution, inequality multipliers >= 0), every limit along the CVODES plan (junction instants included), "
                      "and the gap to the finer direct solution within its grid-error estimate; when the structure "
                      "is square (as many phases as conditions, kkt_square) the KKT conditions hold by construction "
                      "and the evidence of optimality is that gap alone")
MESH_METHOD = ("the final mesh's minimum-time collocation problem (the meshes regularised: tau + rho sum f_k "
               "|Q_k/Qmax|^2, the final one re-solved without it where IPOPT converges): IPOPT's KKT residual "
               "(max of its final primal and dual infeasibility, scaled NLP), what the regularisation leaves "
               "(re-solved: that solution's largest interval defect within the mesh's defect tolerance; else "
               "the bias bound rho (n - E) T0 on T), the mesh-convergence gap (|T change| between the "
               "last two meshes, optimal.mesh), every limit on dense samples of the plan (between the nodes too), the goal, "
               "and the re-timed plan's excess over the mesh T; no junction time is claimed (none refined)")
SMOOTH_ROOM = 1e-4    # relative: the T a mesh answer's plan may give up to keep the collocation's own torques (no chatter)
PLAN_DISTANCE = 5e-3  # relative: a re-timed plan of a converged mesh stays within this of the mesh T (measured <= 1.7e-3)
UNREFINED_METHOD = ("none: no structure was refined (an interior arc, or its refinement failed), so no optimality "
                    "conditions were checked; the plan is checked within every limit along it, and its distance "
                    "from T* is estimated from two direct grids (the direct rows of the certificate), not bounded")


@dataclass
class StateLimitedSolution:
    """What ``StateLimitedOptimal.solve`` found: the plan, both direct solutions, the arc structure
    (refined, or None), the certificate and its direct grids, and the multi-start rows."""

    candidate: PlanCandidate
    coarse: DirectSolution
    fine: DirectSolution
    structure: ArcStructure
    refined: ArcRefined | None
    certificate: Certificate
    grids: DirectGrids
    starts: list[StartRow]
    notes: list[str] = field(default_factory=list)
    clock: dict[str, float] = field(default_factory=dict)
    mesh: MeshHistory | None = None       # a collocation solve's mesh refinement (optimal.mesh)
    secondary: Secondary | None = None    # the hierarchical second solve whose motion the plan follows

    @property
    def verdict(self) -> Verdict:
        """How far the plan is known to be optimal: a kind, and the sentence for the report."""
        if self.refined is None and self.mesh is not None:
            what = (f"mesh-refined collocation ({len(self.fine.U)} intervals) within the state limits"
                    + (", free joints by the secondary objective" if self.secondary is not None else ""))
            if self.certificate.verified:
                return Verdict(VerdictKind.VERIFIED, f"{what}: KKT, mesh-convergence, limits and goal certificate "
                                                     "verified; junction times not refined")
            return Verdict(VerdictKind.DIRECT, f"{what}: certificate NOT verified "
                                               f"({', '.join(self.certificate.failed())}); junction times not refined")
        if self.refined is None:
            return Verdict(VerdictKind.DIRECT, f"direct grid solution (N={len(self.fine.U)}) within the state limits: "
                                               "structure not refined, junction times not defined")
        kind = "with arcs on the state limits" if self.refined.structure.has_state_arcs else "bang-bang"
        checks = ("durations fixed by the conditions (square), direct-gap" if self.refined.square
                  else "KKT and direct-gap")
        if self.certificate.verified:
            return Verdict(VerdictKind.VERIFIED, f"{kind}, {checks} certificate verified")
        return Verdict(VerdictKind.NOT_VERIFIED, f"{kind}, certificate NOT verified")

    def plan(self) -> Plan:
        c = self.candidate
        return Plan(c.trajectory, c.schedule, c.reference, tuple(tuple(s) for s in c.switches),
                    self.verdict, c.method)  # type: ignore[arg-type]  # Plan.verdict becomes a Verdict (sim.plan)


class StateLimitedOptimal(SolverBase):
    """One time-optimal problem with state limits: the task's ``vel`` (n,) and ``pos`` (n, 2),
    either None (parameters as optimal.solver_base.SolverBase)."""

    def __init__(self, task: OptimalTask, cfg, sim, progress: Callable[[str], None] | None = None,
                 secondary: str = "torque"):
        super().__init__(task, cfg, sim, progress)
        self.vel, self.pos = task.vel, task.pos
        self.secondary_objective = secondary  # stages.optimal.secondary: a key of optimal.secondary.OBJECTIVES
        self._bounds = task.state_bounds()
        self.notes: list[str] = []
        self.time_scale = 1.0  # of a direct collocation plan (plan_for)
        self.retimed_T: float | None = None  # T of its TOPP-RA re-timing
        self.mesh: MeshHistory | None = None  # set by mesh_refined
        self.secondary: Secondary | None = None  # set by unique_motion
        self.motion_defect = float("nan")  # the largest interval defect of the motion a mesh answer's plan follows
        self.plan_is_fallback = False  # set by feasible_fallback when its plan replaces the direct motion's

    @property
    def hessian(self) -> str:
        # exact Hessian: with the state bounds L-BFGS stalls (measured on exercise 8 with velocity
        # limits: 300 iterations without converging, against 14-27 with the exact Hessian)
        return "exact"

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper), each (2n,): the state limits, bounding every grid node."""
        return self._bounds

    def multistart(self) -> tuple[list[StartRow], DirectSolution]:
        """Every initial guess (clipped into the bounds) solved on the coarse grid: (rows in guess
        order, the fastest converged solution); OptimalFailed if none converged."""
        c = self.cfg
        ocp = self.ocp(c.grid, c.ipopt_tol)
        lo, hi = self.bounds
        guesses = [self.within_speed(label, T0, X, U, lo, hi)
                   for label, T0, X, U in initial_guesses(self.robot, self.x0, self.xf, self.limits, c.grid, c.multistart)]
        self.say(f"{len(guesses)} starts on a {c.grid}-interval grid within the state limits")
        starts = self.solve_starts(guesses, ocp)
        good = [r for r in starts if r.converged]
        if not good and not isinstance(ocp, CollocationOCP) and c.transcription != "shooting":
            # shooting from every start ran out of iterations (corpus task chain_3r-012: two turns of a
            # velocity-bound joint, T* about 8 s); collocation's sparse NLP converges there in 81-145
            self.say("no shooting start converged: the starts again by collocation")
            self.notes.append(f"the direct OCP by shooting converged from none of {len(starts)} starts "
                              f"({no_convergence(starts)}); solved by collocation instead")
            starts = self.solve_starts(guesses, self.ocp(c.grid, c.ipopt_tol, "collocation"))
            good = [r for r in starts if r.converged]
        self.lap("multistart_direct")
        if not good:
            raise OptimalFailed(f"direct OCP within the state limits did not converge from any of {len(starts)} "
                                f"guesses ({no_convergence(starts)}); the task may be infeasible within the limits",
                                starts)
        return starts, min(good, key=lambda r: r.direct.T).direct

    def solve_starts(self, guesses: list, ocp) -> list[StartRow]:
        """Every guess solved by ``ocp`` (in forked workers), as rows in guess order."""
        c = self.cfg
        workers = 1 if self.n == 1 else available_workers(c.workers)
        return fork_map(partial(self.start_row, ocp=ocp), guesses, workers,
                        timeout=c.max_wall_time * len(guesses) + 30.0,
                        on_timeout=lambda: OutOfWallTime(out_of_time_message("a multi-start worker", c.max_wall_time)))

    def within_speed(self, label: str, T0: float, X: np.ndarray, U: np.ndarray, lo: np.ndarray,
                     hi: np.ndarray) -> tuple[str, float, np.ndarray, np.ndarray]:
        """A multi-start guess clipped into the state bounds, its T0 (from the torque limits alone,
        optimal.direct.time_estimate) raised so that its cubic stays within the velocity limits:
        T0 >= 1.5 max_i |qf_i - q0_i| / v_i (the cubic's peak speed is 1.5 dq / T). A long move at
        a low speed limit is velocity-bound (corpus task chain_3r-012: two turns at 1.6 rad/s, T*
        about 8 s against a torque-only estimate of a few): from the short T0, IPOPT ran out of
        iterations from every start."""
        if self.vel is not None:
            T_speed = 1.5 * float(np.max(np.abs(self.xf[:self.n] - self.x0[:self.n]) / self.vel))
            if T_speed > T0:
                X, T0 = cubic_state_guess(self.x0, self.xf, len(U), T_speed), T_speed
        return label, T0, np.clip(X, lo, hi), U

    def finer(self, coarse: DirectSolution) -> DirectSolution:
        """The best start re-solved on the finer grid; the coarse one if that fails (noted)."""
        N = self.finer_grid
        if N == len(coarse.U):
            return coarse
        self.say(f"direct OCP on {N} intervals")
        try:
            d = self.solve_finer(coarse)
        except SolverError as exc:
            self.lap("finer_direct")
            self.notes.append(f"the {N}-interval direct OCP failed ({exc}); kept the {len(coarse.U)}-interval solution")
            return coarse
        self.lap("finer_direct")
        return d

    def mesh_refined(self, coarse: DirectSolution) -> DirectSolution:
        """The best start's collocation solution refined on its own mesh (optimal.mesh) instead of
        a uniform finer grid: intervals added where the defect or a junction says, until T settles."""
        c = self.cfg
        settings = MeshSettings(tol=min(c.ipopt_tol, 1e-8), max_iter=min(c.max_iter, MeshSettings.max_iter),
                                max_wall_time=c.max_wall_time, sat_tol=c.saturation_tol)
        self.say(f"mesh refinement from the {len(coarse.U)}-interval collocation solution")
        fine, self.mesh = refine_mesh(self.robot, MotionTask.of(self.x0, self.xf, self.limits, vel=self.vel, pos=self.pos),
                                      coarse, state_bounds=self.bounds, settings=settings)
        if not self.mesh.converged:
            self.notes.append(f"mesh refinement not converged ({self.mesh.reason})")
        self.lap("mesh")
        return fine

    def unique_motion(self, structure: ArcStructure, fine: DirectSolution) -> DirectSolution:
        """Where joints are interior (slack while another rides its limit), the hierarchical second
        solve (optimal.secondary) on the final mesh: T held at T_fine (1 + SECONDARY_EPS), least
        squared torque (or acceleration: ``secondary``) of the arc joints, so the free joints' motion is unique. ``fine`` unchanged
        (noted) if it fails."""
        if not structure.interior or fine.A is None:
            return fine
        c = self.cfg
        task = MotionTask.of(self.x0, self.xf, self.limits, vel=self.vel, pos=self.pos)
        self.say(f"secondary solve over the arc joints, T fixed at {fine.T:.10g} s (1 + {SECONDARY_EPS:g})")
        try:
            self.secondary = hierarchical(self.robot, task, fine, structure.interior,
                                          FixedTimeSettings(min(c.ipopt_tol, 1e-8), c.max_iter, c.max_wall_time,
                                                            probe=False, objective=self.secondary_objective),
                                          names=self.robot.joint_names)
        except SolverError as exc:
            self.notes.append(f"the secondary solve failed ({exc}): the minimum-time motion kept, not unique "
                              "where a joint is free")
            self.lap("secondary")
            return fine
        if self.mesh is not None:  # the mesh was refined on the minimum-time motions: resolve this one too
            m = self.mesh.settings
            self.secondary = resolved(self.robot, task, self.secondary,
                                      FixedTimeSettings(min(c.ipopt_tol, 1e-8), c.max_iter, c.max_wall_time,
                                                        probe=False, objective=self.secondary_objective),
                                      m.defect_tol, m.max_split)
        self.lap("secondary")
        return self.secondary.direct

    def plan_for(self, refined: ArcRefined | None, direct: DirectSolution) -> PlanCandidate:
        """The plan: the refined mode schedule (or the direct torques) on the nominal model, CVODES."""
        sim = self.sim.model_copy(update={"backend": "casadi"})  # the mode plan's reference is compiled
        if refined is not None:
            st = refined.structure
            P = phase_params(st.modes, self.limits)
            reference = reference_from_modes(self.robot, st.breaks, P, self.x0, mixed_dynamics(self.robot))
            T, switches, method = refined.T, st.junction_times(), "multi-phase shooting with state arcs (RK6, SLSQP)"
            schedule: Any = TorqueSchedule(st.breaks, P[:, :self.n])
        elif direct.A is not None:
            cand, self.retimed_T, self.time_scale, said = collocation_plan(
                self.robot, direct, MotionTask.of(self.x0, self.xf, self.limits, vel=self.vel), self.sim.samples,
                "within the state limits", smooth_room=SMOOTH_ROOM if self.mesh is not None else None)
            self.notes += said
            return cand
        else:
            schedule = TorqueSchedule(direct.t, direct.U)
            reference = reference_from_schedule(self.robot, schedule, self.x0)
            T, switches = direct.T, [[] for _ in range(self.n)]
            method = f"direct, N={len(direct.U)}, within the state limits (no structure refined)"
        plan_in = Plan(None, schedule, reference)  # type: ignore[arg-type]  # open loop: no trajectory needed
        traj = run_law(self.robot, self.robot, plan_in, law="open_loop", x0=self.x0, sim=sim,
                       label="plan (time-optimal)", rtol=self.cfg.verify_rtol)
        if refined is not None:
            schedule = ModeSchedule(self.robot, refined.structure.breaks, P, traj)
        residual = np.concatenate(traj.final()) - self.xf
        xs = DirectOCP.state_scale(self.x0, self.xf, max(T, 1e-300))
        return PlanCandidate(schedule, T, switches, method, reference, traj, residual,
                             float(np.max(np.abs(residual) / xs)))

    def plan_notes_list(self) -> list[str]:
        return self.notes

    def unrefined_plan(self, direct: DirectSolution) -> PlanCandidate:
        """The plan of the direct solution, re-checked (:meth:`feasible_fallback`)."""
        try:
            first: PlanCandidate | None = self.plan_for(None, direct)
        except OptimalFailed:  # a collocation path that no slow-down times within the limits
            first = None
        return self.feasible_fallback(direct, first)

    def feasible_fallback(self, direct: DirectSolution, cand: PlanCandidate | None) -> PlanCandidate:
        """A plan within every limit that reaches the goal when ``cand`` (the direct torques
        integrated open loop, or a collocation motion re-timed) does not: an open-loop unstable arm
        drifts off (corpus task chain_3r-004 missed its goal by 22 rad and left its position
        limits); a moving goal slowed uniformly misses its velocity; a cubic between two nodes on a
        position limit leaves it. The collocation solution within the state bounds, warm-started
        from ``direct``, its limits tightened round by round, re-timed within the true limits
        (optimal.solver_base.SolverBase.feasible_collocation). ``cand`` is kept, and fails the
        certificate's checks, if no collocation solve converges; OptimalFailed if there is none
        (``cand`` None: the direct path could not be timed within the limits)."""
        if cand is not None and self.feasible(cand):
            return cand
        colloc = direct.A is not None  # its plan is cand: the untightened round is done
        missed = "no timing within the limits" if cand is None else f"a miss of {cand.miss:.2e} of the state scale"
        self.say(f"the plan has {missed} or breaks a limit; collocation, re-timed")
        found = self.feasible_collocation(direct, first=1 if colloc else 0)  # on its own grid or mesh
        what = ("the collocation plan has" if colloc
                else f"the direct torques (N = {len(direct.U)}), integrated open loop, have")
        if found is None:
            if cand is None:
                raise OptimalFailed("the direct solution's path cannot be timed within the limits, nor that of "
                                    "the collocation solution within limits tightened by up to "
                                    f"{FEASIBLE_MARGINS[-1]:g}")
            self.notes.append(f"{what} {missed} or break a limit; the collocation re-solve failed")
            return cand
        d, tight = found.direct, (f", limits tightened by {found.margin:g}" if found.margin else "")
        self.notes.append(f"{what} {missed} or break a limit; the plan is "
                          f"the collocation solution (N = {len(d.U)}{tight}, T {d.T:.10g} s) re-timed within the "
                          f"limits: T {found.cand.T:.10g} s" + ("" if found.feasible else " (still not within them)"))
        self.plan_is_fallback = True
        return found.cand

    def direct_grids(self, cand: PlanCandidate, refined: ArcRefined | None, coarse, fine) -> DirectGrids:
        """The two direct grids, their first-order error estimate and (unrefined) the plan's distance."""
        Nc, Nf = len(coarse.U), len(fine.U)
        # first-order grid convergence (a junction inside an interval costs O(h)): T_Nf - T* ~ (T_Nc - T_Nf) Nc/(Nf - Nc);
        # on a refined mesh: the change of T between its last two meshes (optimal.mesh)
        err = abs(coarse.T - fine.T) * Nc / max(Nf - Nc, 1) if Nf > Nc else float("nan")
        if self.mesh is not None:
            err = self.mesh.gap if len(self.mesh.steps) > 1 else float("nan")
        grids = DirectGrids(coarse.T, Nc, fine.T, Nf, err, self.retimed_T, self.time_scale)
        if refined is not None:
            return grids
        # how far the plan may be from T*: its excess over the fine direct T (the re-timing that holds
        # the limits between the nodes too) plus that T's grid error; from two grids, an estimate only
        gap = cand.T - fine.T
        return DirectGrids(coarse.T, Nc, fine.T, Nf, err, self.retimed_T, self.time_scale, gap, gap + err)

    def certificate(self, cand: PlanCandidate, refined: ArcRefined | None, grids: DirectGrids) -> Certificate:
        """The checks of the module docstring, each with its residual and tolerance; ``verified``
        when a structure was refined and all hold."""
        lim = self.limits_check(cand.trajectory)
        goal_tol = self.cfg.goal_tol
        items: list[Check | Reported] = [
            Check("limits", lim, LIMIT_TOL, all(v <= LIMIT_TOL for v in lim.values()), key="limits_excess",
                  passed_key="limits_ok"),
            Check("goal", cand.miss, goal_tol, cand.miss <= goal_tol, key="goal_residual_scaled", passed_key="goal_ok"),
            Reported("direct", grids.to_summary())]
        if refined is None and self.mesh is not None:
            return self.mesh_certificate(cand, grids, items)
        if refined is None:
            return Certificate(False, UNREFINED_METHOD, tuple(items))
        err = grids.grid_error_estimate
        gap = grids.T_fine - refined.T
        bound = max(2 * err, 1e-6 * refined.T) if np.isfinite(err) else 1e-6 * refined.T
        # square (as many phases as conditions): the durations are fixed by the conditions and the
        # KKT residual is zero by construction; the optimality evidence is then the direct gap alone
        items += [Reported("multiphase_residual", refined.residual),
                  Check("kkt", refined.kkt_residual, KKT_TOL, bool(refined.success), key="kkt_residual",
                        passed_key="kkt_ok", context=(("kkt_square", refined.square),)),
                  Check("direct_gap", gap, bound, abs(gap) <= bound, key="direct_gap", tolerance_key="direct_gap_bound",
                        passed_key="direct_gap_ok")]
        checks = [i for i in items if isinstance(i, Check)]
        return Certificate(bool(all(c.passed for c in checks)), CERTIFICATE_METHOD, tuple(items))

    def mesh_certificate(self, cand: PlanCandidate, grids: DirectGrids, items: list) -> Certificate:
        """MESH_METHOD's checks after ``items`` (limits, goal, direct), each with its residual and tolerance."""
        mesh = self.mesh
        assert mesh is not None
        T = grids.T_fine
        kkt, gap_tol = mesh.kkt, mesh.settings.T_tol * T
        excess = (cand.T - T) / T
        polish = mesh.polish if mesh.polish is not None and mesh.polish.success else None
        # where the second solve's mesh needed its own minimum-time solve (secondary.resolved), the
        # change of T from the final mesh to it is a mesh gap too (the unregularised problem's)
        T_second = self.secondary.T_mesh_primary if self.secondary is not None else float("nan")
        gap = max(mesh.gap, abs(T_second - T)) if np.isfinite(T_second) else mesh.gap
        tolerance_keys = {"limits": "limits_tol", "goal": "goal_tol"}  # every check with its tolerance
        items = [replace(i, tolerance_key=tolerance_keys[i.name]) if isinstance(i, Check) else i for i in items] + [
            Check("kkt", kkt, KKT_TOL, bool(np.isfinite(kkt) and kkt <= KKT_TOL), key="kkt_residual",
                  tolerance_key="kkt_tol", passed_key="kkt_ok"),
            Check("mesh_gap", gap, gap_tol, bool(mesh.converged and gap <= gap_tol), key="mesh_gap",
                  tolerance_key="mesh_gap_tol", passed_key="mesh_gap_ok",
                  context=(("mesh_converged", mesh.converged), ("mesh_reason", mesh.reason),
                           ("second_mesh_T_primary", T_second))),
            self.regularization_check(mesh, polish, gap_tol, self.motion_defect),
            Check("retiming", excess, PLAN_DISTANCE, bool(excess <= PLAN_DISTANCE),
                  key="plan_excess_over_mesh_T", tolerance_key="plan_excess_tol", passed_key="retiming_ok")]
        checks = [i for i in items if isinstance(i, Check)]
        return Certificate(bool(all(c.passed for c in checks)), MESH_METHOD, tuple(items))

    @staticmethod
    def regularization_check(mesh: MeshHistory, polish, gap_tol: float, motion_defect: float) -> Check:
        """What the meshes' regularisation leaves in the answer. Polished: nothing in T (the answer
        is the unregularised problem's), but the mesh was refined on the regularised motions, so it
        must resolve the motion the plan follows (the secondary solve's, else the polished one):
        its largest interval defect ``motion_defect`` within the mesh's defect_tol (the polished
        motion's own is context: its free joints are whatever IPOPT stopped at). On the shipped
        Panda task both are 3.7 %: the unregularised optimum turns sharper at its junctions than
        the regularised motions the mesh was refined on, and a further mesh without the
        regularisation did not converge in 300 iterations (UR5, 168 intervals). Not polished: the bias bound
        rho (n - E) T0 within the gap tolerance; where rho was lowered (optimal.mesh.CONTINUATION:
        the least rung that converged), the motion's defect within defect_tol too (the plan follows a
        motion the mesh was not refined on, as when polished)."""
        rho = ("regularization", mesh.settings.regularization)
        p = mesh.polish
        if p is not None and p.continued:
            tol = mesh.settings.defect_tol
            return Check("regularization", mesh.bias_bound, gap_tol,
                         bool(mesh.bias_bound <= gap_tol and motion_defect <= tol),
                         key="regularization_bias", tolerance_key="regularization_bias_tol",
                         passed_key="regularization_ok",
                         context=(rho, ("polished", False), ("continued_to", p.rho), ("continuation", list(p.continuation)),
                                  ("plan_motion_defect", motion_defect), ("plan_motion_defect_tol", tol)))
        if polish is not None:
            tol = mesh.settings.defect_tol
            return Check("regularization", motion_defect, tol, bool(motion_defect <= tol),
                         key="plan_motion_defect", tolerance_key="plan_motion_defect_tol",
                         passed_key="regularization_ok",
                         context=(rho, ("polished", True), ("T_regularized_minus_T", polish.T_regularized - polish.T),
                                  ("polished_defect", polish.max_defect)))
        return Check("regularization", mesh.bias_bound, gap_tol, bool(mesh.bias_bound <= gap_tol),
                     key="regularization_bias", tolerance_key="regularization_bias_tol", passed_key="regularization_ok",
                     context=(rho, ("polished", False)))

    def refine(self, structure: ArcStructure, fine: DirectSolution) -> ArcRefined | None:
        """The arc structure refined (on its phase durations, or for a Pinocchio chain on the
        junction instants); None, with a note why, unless it is refinable and converges."""
        c = self.cfg
        if not structure.refinable:
            # the interior arcs are listed once, by the stage (optimal.structure.InteriorArc.sentence)
            said = structure.message.split("; ")
            if structure.interior:
                said = [m for m in said if "interior arc" not in m] + ["interior arcs (listed below)"]
            why = "; ".join(said)
            self.notes.append(f"not refinable: {why}; reported the {len(fine.U)}-interval direct solution")
            return None
        if not c.refine:
            return None
        self.say(f"refinement of the structure {structure.pattern()}")
        xs = DirectOCP.state_scale(self.x0, self.xf, max(time_estimate(self.robot, self.x0, self.xf, self.limits),
                                                          1e-300))
        flow = flow_for(self.robot)  # a chain: Pinocchio's derivatives, junctions free to cross (optimal.arc_times)
        how = (partial(refine_arc_times, flow) if flow is not None else partial(refine_arcs, self.robot))
        rf = how(self.x0, self.xf, self.limits, self.vel, self.pos, structure, steps=c.refine_steps,
                 tol=c.refine_tol, max_step=c.refine_max_step, x_scale=xs, max_wall_time=c.max_wall_time)
        if rf.success:
            return rf
        self.notes.append(f"the refinement of {structure.pattern()} failed ({rf.status}; residual "
                          f"{rf.residual:.1e}, KKT {rf.kkt_residual:.1e}); reported the direct solution")
        return None

    def solve(self) -> StateLimitedSolution:
        """Steps 1-5 of the module docstring; raises OptimalFailed when no start converges."""
        starts, coarse = self.multistart()
        c = self.cfg
        # a collocation solution is refined on its own mesh; its arcs are read off the final mesh's
        # motion on a uniform grid (optimal.arcs counts transitions in intervals)
        fine = self.mesh_refined(coarse) if getattr(coarse, "A", None) is not None else self.finer(coarse)
        seen = uniform_view(self.robot, fine, self.finer_grid) if self.mesh is not None else fine
        structure = detect_arcs(seen, self.limits, self.vel, self.pos, sat_tol=c.saturation_tol,
                                max_transition=c.max_transition, names=self.robot.joint_names)
        refined = self.refine(structure, fine)
        self.lap("refine")
        motion = self.unique_motion(structure, fine) if refined is None else fine
        if self.mesh is not None and refined is None and motion.A is not None:
            self.motion_defect = float(np.max(interval_defects(self.robot, motion, self.limits, self.vel, self.pos)))
        cand = self.plan_for(refined, motion) if refined is not None else self.unrefined_plan(motion)
        if self.plan_is_fallback:
            # the plan follows another motion (a uniform tightened solve): the mesh's resolution
            # says nothing of it, so that check cannot pass
            self.motion_defect = float("nan")
        self.lap("plan_integration")
        grids = self.direct_grids(cand, refined, coarse, fine)
        cert = self.certificate(cand, refined, grids)
        self.lap("certificate")
        return StateLimitedSolution(cand, coarse, fine, structure, refined, cert, grids, starts, self.notes,
                                    self.clock, self.mesh, self.secondary)
