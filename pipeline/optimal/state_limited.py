"""The time-optimal motion within torque, velocity and position limits, as named steps.

1. ``multistart``: the direct OCP with every grid node bounded by the state limits, from the
   same initial guesses as the torque-limited search (optimal.direct), exact Hessian;
2. ``finer``: the best start re-solved on ``fallback_grid`` intervals (a state arc's entry and exit
   take one interval each: a coarse grid blurs them into interior runs);
3. ``refine``: the arc structure read off the finer grid (optimal.arcs.detect_arcs) and refined on
   its phase durations (optimal.arcs.refine_arcs), or for a Pinocchio chain on each joint's
   junction instants (optimal.arc_times); a structure with interior (singular or
   constraint-free) arcs is never forced: the finer direct solution is the answer, with its grid
   error estimated from the two grids;
4. ``plan``: the schedule integrated on the nominal model (CVODES, restarted at every junction);
5. ``certificate``: the multi-phase problem's KKT conditions (checked apart from the solver),
   every limit along the plan (junction instants included), the goal, and the gap to the finer
   direct solution within its grid error. ``verified`` only when all hold.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Callable

import numpy as np

from pipeline.optimal.arc_times import refine_arc_times
from pipeline.optimal.arcs import ArcRefined, ArcStructure, detect_arcs, mixed_dynamics, phase_params, refine_arcs
from pipeline.optimal.baselines import GeometricPath as _Path
from pipeline.optimal.direct import DirectOCP, DirectSolution, direct_ocp, initial_guesses, resampled, time_estimate
from pipeline.optimal.phase_flow import flow_for
from pipeline.optimal.solve import OptimalFailed, PlanCandidate
from pipeline.sim.casadi_backend import reference_from_modes, reference_from_retimed, reference_from_schedule
from pipeline.sim.plan import Plan
from pipeline.sim.runs import run_law
from pipeline.sim.trajectory import TorqueSchedule, Trajectory, from_dense
from pipeline.spec.faults import SolverError
from pipeline.util.parallel import available_workers, fork_map

LIMIT_TOL = 1e-6  # relative: a plan sample beyond a limit by more than this fails the certificate


def state_bounds(n: int, vel, pos) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) bounds of the state [q; qd] from the limits (+-inf where there is none)."""
    lo, hi = np.full(2 * n, -np.inf), np.full(2 * n, np.inf)
    if pos is not None:
        lo[:n], hi[:n] = np.asarray(pos, float)[:, 0], np.asarray(pos, float)[:, 1]
    if vel is not None:
        lo[n:], hi[n:] = -np.asarray(vel, float), np.asarray(vel, float)
    return lo, hi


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


class CollocationMotion:
    """The motion of a collocation solution (optimal.direct.CollocationOCP): on interval k the
    acceleration is linear from aL_k to aR_k, so q, qd are its exact integrals from the node; the
    nodes are matched exactly (the transcription's own constraints). ``motion(t, k)`` and
    ``many(ts, k)``: (q, qd, qdd) on interval k."""

    def __init__(self, robot, direct: DirectSolution):
        self.robot, self.n = robot, robot.nq
        self.t = np.asarray(direct.t, float)
        self.X, self.A = np.asarray(direct.X, float), np.asarray(direct.A, float)

    def many(self, ts, k: int):
        n, h = self.n, self.t[k + 1] - self.t[k]
        tau = np.asarray(ts, float)[:, None] - self.t[k]
        q0, v0, aL, aR = self.X[k, :n], self.X[k, n:], self.A[k, 0], self.A[k, 1]
        j = (aR - aL) / h
        return (q0 + v0 * tau + aL * tau**2 / 2 + j * tau**3 / 6, v0 + aL * tau + j * tau**2 / 2, aL + j * tau)

    def __call__(self, t: float, k: int = 0):
        q, qd, qdd = self.many([t], k)
        return q[0], qd[0], qdd[0]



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


def retimed(robot, motion: CollocationMotion, limits, vel, gridpoints: int = 1000) -> RetimedMotion | None:
    """The motion's path re-timed by TOPP-RA within the torque and velocity limits
    (pipeline.optimal.baselines.toppra_parametrize), on a grid holding every node of the path and
    ``gridpoints`` clustered towards both ends, where the path's speed q'(s) -> 0 (rest) makes the
    path velocity jump within the first interval (as optimal.baselines.toppra_along); None if
    TOPP-RA fails."""
    from pipeline.optimal.baselines import toppra_parametrize

    t = motion.t
    c = t[0] + (t[-1] - t[0]) * 0.5 * (1 - np.cos(np.pi * np.arange(gridpoints) / (gridpoints - 1)))
    near = np.min(np.abs(c[:, None] - t[None, :]), axis=1) <= 1e-9 * (t[-1] - t[0])
    grid = np.unique(np.concatenate([t, c[~near]]))  # every path node kept: no interval spans two pieces
    out = toppra_parametrize(robot, _CubicPath(motion), limits, grid, vel)
    if isinstance(out, str):
        return None
    sd, u, tk = out
    return RetimedMotion(robot, motion, grid, sd, u, tk)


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
    per = max(8, samples // max(len(motion.t) - 1, 1))
    parts = [motion.many(np.linspace(motion.t[k], motion.t[k + 1], per), k) for k in range(len(motion.t) - 1)]
    q, qd, qdd = (np.vstack([p[j] for p in parts]).T for j in range(3))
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


def collocation_plan(robot, direct: DirectSolution, limits, vel, x0, xf, samples: int,
                     within: str) -> tuple[PlanCandidate, float | None, float, list[str]]:
    """(plan, T of the TOPP-RA re-timing or None, time scale, notes) of a collocation solution.

    Its own motion is the plan: integrating its piecewise-constant torques on an open-loop
    unstable arm drifts off the goal by the transcription's error (measured on a Panda whose
    wrist has slack: 7.7e-2 of the state scale at N = 120). The path is re-timed by TOPP-RA within
    the same limits (the grid solution breaks them between its nodes), then slowed by the least
    time scale that holds every limit on dense samples too."""
    notes: list[str] = []
    base = CollocationMotion(robot, direct)
    rt = retimed(robot, base, limits, vel)
    retimed_T = None
    if rt is None:
        notes.append("TOPP-RA could not re-time the direct solution's path; slowed uniformly instead")
        rt = RetimedMotion(robot, base, direct.t, np.ones(len(direct.t)), np.zeros(len(direct.U)), direct.t)
    else:
        retimed_T = rt.T
    alpha = time_scale(robot, rt, limits, vel)
    if not np.isfinite(alpha):
        raise OptimalFailed("the direct solution's path cannot be timed within the limits: no slow-down up to "
                            "1e6 x holds them (gravity alone beyond a torque limit, or a velocity limit too small)")
    motion = rt.scaled(alpha)
    traj = from_dense(robot, motion.t, motion, samples, "plan (time-optimal, direct)")
    reference = reference_from_retimed(robot, motion.t, motion.params())
    residual = np.concatenate(traj.final()) - np.asarray(xf, float)
    xs = DirectOCP.state_scale(np.asarray(x0, float), np.asarray(xf, float), max(direct.T, 1e-300))
    how = f"re-timed by TOPP-RA ({len(motion.t) - 1} intervals, T {retimed_T:.10g} s), " if retimed_T is not None else ""
    limits_held = "torque and velocity limits" if vel is not None else "torque limits"
    feedforward: Any = motion.schedule  # (t, piece) -> Q, as a TorqueSchedule is called
    cand = PlanCandidate(feedforward, motion.T, [[] for _ in range(robot.nq)],
                         f"direct collocation, N={len(direct.U)}, {within}: its path {how}slowed by {alpha:.8f} to "
                         f"hold the {limits_held} between the samples (the path, hence the positions, unchanged; "
                         "torques by inverse dynamics along it)", reference, traj, residual,
                         float(np.max(np.abs(residual) / xs)))
    return cand, retimed_T, alpha, notes


@dataclass
class StateLimitedSolution:
    """What ``StateLimitedOptimal.solve`` found."""

    candidate: PlanCandidate
    coarse: DirectSolution
    fine: DirectSolution
    structure: ArcStructure
    refined: ArcRefined | None
    certificate: dict
    starts: list[dict]
    notes: list[str] = field(default_factory=list)
    clock: dict[str, float] = field(default_factory=dict)

    @property
    def verdict(self) -> str:
        if self.refined is None:
            return (f"direct grid solution (N={len(self.fine.U)}) within the state limits: "
                    "structure not refined, junction times not defined")
        kind = "with arcs on the state limits" if self.refined.structure.has_state_arcs else "bang-bang"
        checks = ("durations fixed by the conditions (square), direct-gap" if self.refined.square
                  else "KKT and direct-gap")
        return f"{kind}, " + (f"{checks} certificate verified" if self.certificate["verified"]
                              else "certificate NOT verified")

    def plan(self) -> Plan:
        c = self.candidate
        return Plan(c.trajectory, c.schedule, c.reference, tuple(tuple(s) for s in c.switches), self.verdict, c.method)


class StateLimitedOptimal:
    """One time-optimal problem with state limits (same parameters as optimal.solve.TimeOptimal,
    plus ``vel`` (n,) or None and ``pos`` (n, 2) or None)."""

    def __init__(self, robot, limits, x0, xf, vel, pos, cfg, sim, progress: Callable[[str], None] | None = None):
        self.robot, self.limits = robot, np.asarray(limits, float)
        self.x0, self.xf = np.asarray(x0, float), np.asarray(xf, float)
        self.vel = None if vel is None else np.asarray(vel, float)
        self.pos = None if pos is None else np.asarray(pos, float)
        self.cfg, self.sim = cfg, sim
        self.say = progress or (lambda line: None)
        self.n = robot.nq
        self.bounds = state_bounds(self.n, self.vel, self.pos)
        self.clock: dict[str, float] = {}
        self.notes: list[str] = []
        self.time_scale = 1.0  # of a direct collocation plan (plan_for)
        self.retimed_T: float | None = None  # T of its TOPP-RA re-timing
        self._mark = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.clock[name] = self.clock.get(name, 0.0) + now - self._mark
        self._mark = now

    def _ocp(self, N: int, tol: float):
        c = self.cfg
        # exact Hessian: with the state bounds L-BFGS stalls (measured on exercise 8 with velocity
        # limits: 300 iterations without converging, against 14-27 with the exact Hessian)
        return direct_ocp(self.robot, self.limits, transcription=c.transcription, N=N, M=c.rk_steps, tol=tol,
                          max_iter=c.max_iter, hessian="exact", max_wall_time=c.max_wall_time,
                          state_bounds=self.bounds)

    def multistart(self) -> tuple[list[dict], DirectSolution]:
        c = self.cfg
        ocp = self._ocp(c.grid, c.ipopt_tol)
        lo, hi = self.bounds
        guesses = [(label, T0, np.clip(X, lo, hi), U)
                   for label, T0, X, U in initial_guesses(self.robot, self.x0, self.xf, self.limits, c.grid, c.multistart)]
        self.say(f"{len(guesses)} starts on a {c.grid}-interval grid within the state limits")

        def start(g):
            label, T0, X, U = g
            try:
                d = ocp.solve(self.x0, self.xf, T0, X, U)
            except SolverError as exc:
                return {"guess": label, "status": f"error: {exc}"}
            return {"guess": label, "status": d.status, "iterations": d.iterations, "T_direct": d.T,
                    "wall_time_s": d.wall_time, "direct": d}

        workers = 1 if self.n == 1 else available_workers(c.workers)
        starts = fork_map(start, guesses, workers, timeout=c.max_wall_time * len(guesses) + 30.0)
        good = [r for r in starts if r.get("direct") is not None and r["direct"].success]
        self.lap("multistart_direct")
        if not good:
            msgs = "; ".join(f"{r['guess']}: {r['status']}" for r in starts)
            raise OptimalFailed(f"direct OCP within the state limits did not converge from any of {len(starts)} "
                                f"guesses ({msgs}); the task may be infeasible within the limits", starts)
        return starts, min(good, key=lambda r: r["direct"].T)["direct"]

    def finer(self, coarse: DirectSolution) -> DirectSolution:
        c = self.cfg
        N = max(c.fallback_grid, c.grid)
        if N == len(coarse.U):
            return coarse
        self.say(f"direct OCP on {N} intervals")
        X, U = resampled(coarse, N)
        try:
            d = self._ocp(N, min(c.ipopt_tol, 1e-8)).solve(self.x0, self.xf, coarse.T, X, U)
        except SolverError as exc:
            d = None
            why = str(exc)
        self.lap("finer_direct")
        if d is None or not d.success:
            self.notes.append(f"the {N}-interval direct OCP failed ({why if d is None else 'IPOPT ' + d.status}); "
                              f"kept the {len(coarse.U)}-interval solution")
            return coarse
        return d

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
            cand, self.retimed_T, self.time_scale, said = collocation_plan(self.robot, direct, self.limits, self.vel,
                                                                           self.x0, self.xf, self.sim.samples,
                                                                           "within the state limits")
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

    def limits_check(self, traj: Trajectory) -> dict:
        """Largest excess over each limit along the plan, relative to the limit (<= 0: within)."""
        out = {"torque": float(np.max(np.abs(traj.Q) / self.limits[None, :]) - 1.0)}
        if self.vel is not None:
            out["velocity"] = float(np.max(np.abs(traj.qd) / self.vel[None, :]) - 1.0)
        if self.pos is not None:
            lo, hi = self.pos[:, 0], self.pos[:, 1]
            span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
            out["position"] = float(np.max(np.maximum(lo - traj.q, traj.q - hi) / span[None, :]))
        return out

    def certificate(self, cand: PlanCandidate, refined: ArcRefined | None, coarse, fine) -> dict:
        """The checks of the module docstring, each with its number; ``verified`` when all hold."""
        Nc, Nf = len(coarse.U), len(fine.U)
        # first-order grid convergence (a junction inside an interval costs O(h)): T_Nf - T* ~ (T_Nc - T_Nf) Nc/(Nf - Nc)
        err = abs(coarse.T - fine.T) * Nc / max(Nf - Nc, 1) if Nf > Nc else float("nan")
        lim = self.limits_check(cand.trajectory)
        out: dict = {"limits_excess": lim, "limits_ok": all(v <= LIMIT_TOL for v in lim.values()),
                     "goal_residual_scaled": cand.miss, "goal_ok": cand.miss <= self.cfg.goal_tol,
                     "direct": {"T_coarse": coarse.T, "N_coarse": Nc, "T_fine": fine.T, "N_fine": Nf,
                                "grid_error_estimate": err, "T_retimed": self.retimed_T,
                                "time_scale": self.time_scale}}
        if refined is None:
            # how far the plan may be from T*: its excess over the fine direct T (the re-timing that holds
            # the limits between the nodes too) plus that T's grid error; from two grids, an estimate only
            gap = cand.T - fine.T
            out["direct"].update(plan_minus_direct=gap, plan_minus_optimum_estimate=gap + err)
            out["verified"] = False
            return out
        gap = fine.T - refined.T
        bound = max(2 * err, 1e-6 * refined.T) if np.isfinite(err) else 1e-6 * refined.T
        # square (as many phases as conditions): the durations are fixed by the conditions and the
        # KKT residual is zero by construction; the optimality evidence is then the direct gap alone
        out.update(multiphase_residual=refined.residual, kkt_residual=refined.kkt_residual,
                   kkt_square=refined.square, kkt_ok=refined.success, direct_gap=gap, direct_gap_bound=bound, direct_gap_ok=abs(gap) <= bound)
        out["verified"] = bool(out["kkt_ok"] and out["limits_ok"] and out["goal_ok"] and out["direct_gap_ok"])
        return out

    def solve(self) -> StateLimitedSolution:
        notes = self.notes
        starts, coarse = self.multistart()
        fine = self.finer(coarse)
        c = self.cfg
        structure = detect_arcs(fine, self.limits, self.vel, self.pos, sat_tol=c.saturation_tol,
                                max_transition=c.max_transition)
        refined = None
        if structure.refinable and c.refine:
            self.say(f"refinement of the structure {structure.pattern()}")
            xs = DirectOCP.state_scale(self.x0, self.xf, max(time_estimate(self.robot, self.x0, self.xf, self.limits),
                                                              1e-300))
            flow = flow_for(self.robot)  # a chain: Pinocchio's derivatives, junctions free to cross (optimal.arc_times)
            how = (partial(refine_arc_times, flow) if flow is not None else partial(refine_arcs, self.robot))
            rf = how(self.x0, self.xf, self.limits, self.vel, self.pos, structure, steps=c.refine_steps,
                     tol=c.refine_tol, max_step=c.refine_max_step, x_scale=xs, max_wall_time=c.max_wall_time)
            if rf.success:
                refined = rf
            else:
                notes.append(f"the refinement of {structure.pattern()} failed ({rf.status}; residual "
                             f"{rf.residual:.1e}, KKT {rf.kkt_residual:.1e}); reported the direct solution")
        elif not structure.refinable:
            notes.append(f"not refinable: {structure.message}; reported the {len(fine.U)}-interval direct solution")
        self.lap("refine")
        cand = self.plan_for(refined, fine)
        self.lap("plan_integration")
        cert = self.certificate(cand, refined, coarse, fine)
        self.lap("certificate")
        return StateLimitedSolution(cand, coarse, fine, structure, refined, cert, starts, notes, self.clock)
