"""Time-optimal motion with velocity and position limits: arcs on the limits besides bang-bang arcs.

With |qd_i| <= v_i and lo_i <= q_i <= hi_i besides |Q_i| <= Qmax_i, the optimum has arcs where a
joint rides a state limit. On such an arc qdd_i = 0 (constant speed on a velocity limit; at rest
on a position limit), and the joint's torque follows from the dynamics. Each phase j of a
structure holds one mode per joint:

    +1 / -1   torque at +Qmax / -Qmax (given),
    +2 / -2   on the velocity limit +v / -v (qdd = 0, torque from the dynamics),
    +3 / -3   on the upper / lower position limit (qd = qdd = 0, torque from the dynamics).

On a phase the accelerations of the torque-given joints B follow from the others' qdd_A = 0:
D_BB qdd_B = Q_B - b_B with b = H + G, and Q_A = D_AB qdd_B + b_A; written with the mask s
(1 on B): (S D S + I - S) qdd = S (Q - b), one linear solve for any mode.

Detection reads the modes off a direct solution whose grid nodes are bounded by the limits
(optimal.direct, ``state_bounds``); refinement solves the multi-phase problem on the phase
durations, min sum(tau) subject to the goal, the entry conditions of every state arc (qd_i = +-v_i
on a velocity arc; q_i at the limit and qd_i = 0 on a position arc) and the limits at every
phase boundary, each phase integrated by RK6, so junction times are exact to integrator
tolerance. Its KKT residual is part of the certificate (optimal.state_limited).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import casadi as ca
import numpy as np

from pipeline.optimal.compiled import compiled
from pipeline.optimal.direct import DirectSolution, rk_step
from pipeline.optimal.structure import InteriorArc, MotionTask, RefineSettings, merge_phases, rk6_steps
from pipeline.util.wall import WallGuard

LABELS = {1: "+max", -1: "-max", 2: "on +v limit", -2: "on -v limit", 3: "on upper q limit",
          -3: "on lower q limit", 0: "interior"}


@dataclass(frozen=True)
class ArcStructure:
    """Modes per phase (``modes`` (J, n) ints, module docstring) and phase durations (J,) s;
    ``refinable`` False if an interior (singular or constraint-free) arc was found."""

    modes: np.ndarray
    durations: np.ndarray
    refinable: bool
    message: str = ""
    interior: tuple[InteriorArc, ...] = ()  # the interior (singular or slack) arcs, named

    @property
    def breaks(self) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(self.durations)])

    @property
    def has_state_arcs(self) -> bool:
        return bool(np.any(np.abs(self.modes) >= 2))

    def junction_times(self) -> list[list[float]]:
        """Per joint, the instants where its mode changes (switches and arc junctions)."""
        t = self.breaks
        return [[float(t[j + 1]) for j in range(len(self.modes) - 1) if self.modes[j + 1, i] != self.modes[j, i]]
                for i in range(self.modes.shape[1])]

    def arcs(self) -> list[list[tuple[str, float, float]]]:
        """Per joint, its sequence of arcs (label, start, end)."""
        t, out = self.breaks, []
        for i in range(self.modes.shape[1]):
            seq: list[tuple[str, float, float]] = []
            for j, m in enumerate(self.modes[:, i]):
                if seq and seq[-1][0] == LABELS[int(m)]:
                    seq[-1] = (seq[-1][0], seq[-1][1], float(t[j + 1]))
                else:
                    seq.append((LABELS[int(m)], float(t[j]), float(t[j + 1])))
            out.append(seq)
        return out

    def pattern(self) -> str:
        """'+ v - / + -': each joint's arc sequence (v, V: on the +/- velocity limit; p, P: upper/lower q)."""
        sym = {1: "+", -1: "-", 2: "v", -2: "V", 3: "p", -3: "P", 0: "?"}
        out = []
        for i in range(self.modes.shape[1]):
            m = self.modes[:, i]
            seq = [m[0]] + [b for a, b in zip(m[:-1], m[1:]) if b != a]
            out.append("".join(sym[int(v)] for v in seq))
        return "/".join(out)


def _flags(direct: DirectSolution, vel, pos, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Per node and joint: +1/-1 at the upper/lower velocity limit, and +1/-1 at the position limits."""
    n = direct.U.shape[1]
    q, qd = direct.X[:, :n], direct.X[:, n:]
    fv, fp = np.zeros(q.shape, int), np.zeros(q.shape, int)
    if vel is not None:
        v = np.asarray(vel, float)[None, :]
        fv = np.where(qd >= v * (1 - tol), 1, np.where(qd <= -v * (1 - tol), -1, 0))
    if pos is not None:
        lo, hi = np.asarray(pos, float)[:, 0], np.asarray(pos, float)[:, 1]
        span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)[None, :]
        fp = np.where(q >= hi[None, :] - tol * span, 1, np.where(q <= lo[None, :] + tol * span, -1, 0))
    return fv, fp


def _runs(cls: np.ndarray) -> list[tuple[int, int, int]]:
    out, k = [], 0
    while k < len(cls):
        j = k
        while j < len(cls) and cls[j] == cls[k]:
            j += 1
        out.append((int(cls[k]), k, j))
        k = j
    return out


def _is_interior_arc(s, runs, r: int, sat_tol: float, max_transition: int) -> bool:
    """Run r of ``runs`` (of the scaled torques ``s``) is interior and too long for one junction,
    and not a switch smeared monotonically from one bang to the opposite one (up to N // 4)."""
    c, a, b = runs[r]
    if c != 0:
        return False
    before = runs[r - 1][0] if r > 0 else 0
    after = runs[r + 1][0] if r + 1 < len(runs) else 0
    smeared = (before in (1, -1) and after in (1, -1) and before != after and b - a <= len(s) // 4
               and bool(np.all(np.diff(np.r_[before, s[a:b], after]) * (after - before) >= -sat_tol)))
    return b - a > max_transition and not smeared


def interior_intervals(s, cls, h: float, sat_tol: float, max_transition: int) -> list[tuple[float, float]]:
    """[(t0, t1)] s of one joint's interior arcs, by _joint_events' rule (a joint never at a
    limit: the whole motion)."""
    runs = _runs(cls)
    if all(c == 0 for c, _, _ in runs):
        return [(0.0, len(cls) * h)]
    return [(a * h, b * h) for r, (_, a, b) in enumerate(runs) if _is_interior_arc(s, runs, r, sat_tol, max_transition)]


def _joint_events(s, cls, h: float, T: float, sat_tol: float, max_transition: int, name: str):
    """(first mode, [(time, new mode)], problems) of one joint from its interval classes ``cls``
    (+-1 bang, +-2 / +-3 state arc, 0 interior) and scaled torques ``s``."""
    runs = _runs(cls)
    known = [r for r in runs if r[0] != 0]
    if not known:
        return 1, [], [f"{name}: never at a limit"]
    first: int = known[0][0]
    events: list[tuple[float, int]] = []
    problems: list[str] = []
    for r, (c, a, b) in enumerate(runs):
        if c != 0:
            if r > 0 and runs[r - 1][0] != 0:  # a change exactly on a grid node
                events.append((a * h, c))
            continue
        L, t0, span = b - a, a * h, (b - a) * h
        # the neighbouring classes (0: none, at either end; an interior run's neighbours are never 0)
        before = runs[r - 1][0] if r > 0 else 0
        after = runs[r + 1][0] if r + 1 < len(runs) else 0
        bangs = before in (1, -1) and after in (1, -1)
        if _is_interior_arc(s, runs, r, sat_tol, max_transition):
            problems.append(f"{name}: interior arc over {L} intervals (t = {t0:.4g} ... {t0 + span:.4g} s)")
            continue
        mean = float(np.mean(s[a:b]))
        if bangs and before != after:  # one switch, placed where the torque integral matches
            events.append((t0 + (mean - after) / (before - after) * span, after))
        elif before != 0 and after != 0 and before != after:
            events.append((t0 + span / 2, after))  # the entry to or exit from a state arc
        elif before == 0 and abs(after) == 2:  # from rest onto a velocity limit: accelerate towards it
            first = 1 if after > 0 else -1
            events.append((t0 + span, after))
        elif after == 0 and abs(before) == 2:  # off a velocity limit to rest at the end: brake
            events.append((t0, -1 if before > 0 else 1))
        elif before == 0 and abs(after) == 3:  # from rest onto a position limit: towards it, then brake
            first = 1 if after > 0 else -1
            events += [(t0 + span / 2, -first), (t0 + span, after)]
        elif after == 0 and abs(before) == 3:  # off a position limit to rest at the end: away, then brake
            away = -1 if before > 0 else 1
            events += [(t0, away), (t0 + span / 2, -away)]
        elif (before or after) in (1, -1):  # a short pulse of the opposite sign
            b0 = before or after
            w = span * (b0 - mean) / (2 * b0)
            if w <= 1e-12 * T:
                continue
            if before == 0:
                first = -b0
                events.append((t0 + w, b0))
            elif after == 0:
                events.append((t0 + span - w, -b0))
            else:
                c_ = t0 + span / 2
                events += [(c_ - w / 2, -b0), (c_ + w / 2, b0)]
    return first, events, problems


def detect_arcs(direct: DirectSolution, limits, vel, pos, *, sat_tol: float, max_transition: int,
                state_tol: float = 1e-4, names: Sequence[str] | None = None) -> ArcStructure:
    """Read the modes off a state-bounded direct solution: an interval whose two nodes sit on a
    velocity (position) limit is on that limit; the others are classified by their torque as
    optimal.bangbang.detect does; a short interior run between two classes is one junction.
    Interior arcs (neither at a torque limit nor on a state arc) as ``interior``, joints named by
    ``names`` (default q1, q2, ...)."""
    U = direct.U / np.asarray(limits, float)[None, :]
    N, n = U.shape
    h = direct.T / N
    fv, fp = _flags(direct, vel, pos, state_tol)
    events: list[tuple[float, int, int]] = []
    first = np.zeros(n, int)
    problems: list[str] = []
    names = [f"q{i + 1}" for i in range(n)] if names is None else list(names)
    arcs: list[InteriorArc] = []
    for i in range(n):
        s = U[:, i]
        cls = np.where(s > 1 - sat_tol, 1, np.where(s < -1 + sat_tol, -1, 0))
        for f, code in ((fv[:, i], 2), (fp[:, i], 3)):
            both = (f[:-1] == f[1:]) & (f[:-1] != 0)
            cls = np.where(both, code * f[:-1], cls)
        first[i], ev, pr = _joint_events(s, cls, h, direct.T, sat_tol, max_transition, f"joint {i + 1}")
        arcs += [InteriorArc(i, names[i], t0, t1, float(direct.T))
                 for t0, t1 in interior_intervals(s, cls, h, sat_tol, max_transition)]
        if pr:  # not resolved into arcs: the joint is shown as interior throughout, never guessed
            first[i], ev = 0, []
        events += [(t, i, m) for t, m in ev]
        problems += pr
    events.sort()
    times, modes = [0.0], [first.copy()]
    for t, i, m in events:
        nxt = modes[-1].copy()
        nxt[i] = m
        times.append(t)
        modes.append(nxt)
    times.append(direct.T)
    arcs.sort(key=lambda a: (a.t0, a.index))
    return ArcStructure(np.array(modes), np.maximum(np.diff(times), 0.0), not problems, "; ".join(problems),
                        tuple(arcs))


# ---- phase dynamics --------------------------------------------------------------------------
def mixed_dynamics(robot) -> ca.Function:
    """``f(x, p) -> [xdot; Q]`` with p = [Q_given (n); s (n)]: joints with s_i = 1 get the given
    torque, the others qdd_i = 0 (module docstring); Q is the torque of every joint. Built once
    per model (kept on the robot: optimal.compiled)."""
    cache = compiled(robot)
    if cache.mixed_dynamics is None:
        n = robot.nq
        x, p = ca.SX.sym("x", 2 * n), ca.SX.sym("p", 2 * n)
        q, qd, u, s = x[:n], x[n:], p[:n], p[n:]
        D = robot.fn.D(q)
        b = robot.fn.id(q, qd, ca.SX.zeros(n))
        S = ca.diag(s)
        qdd = ca.solve(S @ D @ S + ca.diag(1 - s), s * (u - b))
        cache.mixed_dynamics = ca.Function("mixed", [x, p], [ca.vertcat(qd, qdd, D @ qdd + b)])
    return cache.mixed_dynamics


def phase_params(modes: np.ndarray, limits) -> np.ndarray:
    """p = [Q_given; s] of every phase (J, 2n)."""
    lim = np.asarray(limits, float)[None, :]
    given = (np.abs(modes) == 1).astype(float)
    return np.hstack([np.where(given > 0, np.sign(modes) * lim, 0.0), given])


def _phase_fn(robot, steps: int) -> ca.Function:
    """``Phi(x, p, tau)``: the state after tau seconds in the mode p (RK6, ``steps``), built once
    per model and step count."""
    cache = compiled(robot).mixed_phase_maps
    if steps not in cache:
        n = robot.nq
        f = mixed_dynamics(robot)
        x, p = ca.SX.sym("x", 2 * n), ca.SX.sym("p", 2 * n)
        ode = ca.Function("ode", [x, p], [f(x, p)[:2 * n]])
        step = rk_step(ode, 2 * n, 2 * n, 1, "rk6")
        xm, pm, tau = ca.MX.sym("x", 2 * n), ca.MX.sym("p", 2 * n), ca.MX.sym("tau")
        cache[steps] = ca.Function("phase", [xm, pm, tau],
                                   [step.fold(steps)(xm, ca.repmat(pm, 1, steps), ca.repmat(tau / steps, 1, steps))])
    return cache[steps]


@dataclass(frozen=True)
class ArcRefined:
    """The refined multi-phase optimum: structure with exact durations, the scaled residual of
    the goal and entry conditions, the KKT stationarity residual (inf-norm, scaled), solver facts."""

    structure: ArcStructure
    T: float
    residual: float
    kkt_residual: float
    iterations: int
    status: str
    wall_time: float
    success: bool
    dropped: list = field(default_factory=list)
    square: bool = False  # as many phases as equality conditions: KKT holds trivially (durations fixed)


def _entry_conditions(modes, vel, pos, n: int):
    """[(phase j, kind, joint i, target)] of every state arc entered at phase j >= 1."""
    out = []
    for j in range(1, len(modes)):
        for i in range(n):
            m = int(modes[j, i])
            if abs(m) < 2 or m == modes[j - 1, i]:
                continue
            if abs(m) == 2:
                out.append((j, "qd", i, float(np.sign(m) * vel[i])))
            else:
                out.append((j, "q", i, float(pos[i][1] if m > 0 else pos[i][0])))
                out.append((j, "qd", i, 0.0))
    return out


def merge_modes(modes: np.ndarray, durations: np.ndarray, rel: float) -> tuple[ArcStructure, list[int]]:
    """Phases shorter than ``rel`` x the total removed, equal neighbours merged."""
    ms, ds, dropped = merge_phases(modes, durations, rel)
    return ArcStructure(ms, ds, True), dropped


def refine_arcs(robot, x0, xf, limits, vel, pos, guess: ArcStructure, **settings: Any) -> ArcRefined:
    """min sum(tau) over the phase durations (module docstring) by Newton (when square) or SLSQP;
    collapsed phases are removed and the problem solved once more on what is left.

    Parameters
    ----------
    robot : Robot
    x0, xf : (2n,) start and goal states [q; qd]
    limits : (n,) torque limits Qmax (N m or N)
    vel : (n,) velocity limits |qd_i| <= vel_i, or None
    pos : (n, 2) position limits [lower, upper] (+-inf where free), or None
    guess : the mode structure to refine
    **settings : the fields of :class:`~pipeline.optimal.structure.RefineSettings` (``steps``,
        ``tol``, ``max_step`` s, ``x_scale`` (2n,), ``max_wall_time`` s: a hang guard that raises
        util.wall.OutOfWallTime); an unknown name raises TypeError.
    """
    cfg = RefineSettings(**settings)
    task = MotionTask.of(x0, xf, limits, cfg.x_scale, vel, pos)
    tic = time.perf_counter()
    structure, dropped, out = guess, [], None
    for _ in range(3):
        out = _solve_phases(robot, task, structure, cfg)
        merged, gone = merge_modes(structure.modes, out.structure.durations, 1e-9)
        if not gone:  # (a failed solve with collapsed phases is retried without them too)
            break
        dropped += gone
        structure = merged
    assert out is not None
    return ArcRefined(out.structure, out.T, out.residual, out.kkt_residual, out.iterations, out.status,
                      time.perf_counter() - tic, out.success, dropped, out.square)


def _phase_problem(robot, task: MotionTask, guess: ArcStructure, settings: RefineSettings):
    """CasADi functions of the scaled durations sigma (tau = T0 sigma): (eq, eq Jacobian, ineq,
    ineq Jacobian, ineq lower, ineq upper, T0) of the multi-phase problem (module docstring)."""
    n, J = robot.nq, len(guess.durations)
    xs, vel, pos, limits = task.x_scale, task.vel, task.pos, task.limits
    qs, vs = xs[:n], xs[n:]
    P = phase_params(guess.modes, limits)
    T0 = max(float(np.sum(guess.durations)), 1e-300)
    phase_steps = rk6_steps(guess.durations, settings.steps, settings.max_step)
    f = mixed_dynamics(robot)
    sigma = ca.MX.sym("sigma", J)
    x: Any = ca.DM(task.x0)
    starts, ends = [], []
    for j in range(J):
        starts.append(x)
        x = _phase_fn(robot, phase_steps[j])(x, ca.DM(P[j]), T0 * sigma[j])
        ends.append(x)
    eq = [(x - ca.DM(task.xf)) / ca.DM(xs)]
    for j, kind, i, target in _entry_conditions(guess.modes, vel, pos, n):
        xj = starts[j]
        eq.append((xj[i] - target) / qs[i] if kind == "q" else (xj[n + i] - target) / vs[i])
    ineq, lo, hi = [], [], []
    for j in range(J):  # the limits at every phase end, the arc torques at both ends of an arc
        arc = np.where(np.abs(guess.modes[j]) >= 2)[0]
        for k, xj in enumerate((starts[j], ends[j])):
            if k == 1 or j == 0:
                if vel is not None:
                    ineq.append(xj[n:] / ca.DM(vel))
                    lo += [-1.0] * n
                    hi += [1.0] * n
                if pos is not None:  # rows only for the joints with a finite range (a continuous joint has none)
                    rng = np.asarray(pos, float)
                    for i in np.where(np.isfinite(rng[:, 1] - rng[:, 0]))[0]:
                        span = max(float(rng[i, 1] - rng[i, 0]), 1e-12)
                        ineq.append(xj[int(i)] / span)
                        lo.append(float(rng[i, 0] / span))
                        hi.append(float(rng[i, 1] / span))
            if len(arc):
                Qj = f(xj, ca.DM(P[j]))[2 * n:]
                ineq.append(ca.vertcat(*[Qj[int(i)] / limits[i] for i in arc]))
                lo += [-1.0] * len(arc)
                hi += [1.0] * len(arc)
    ge, gi = ca.vertcat(*eq), ca.vertcat(*ineq) if ineq else ca.MX(0, 1)
    fe = ca.Function("arc_eq", [sigma], [ge, ca.jacobian(ge, sigma)])
    fi = ca.Function("arc_ineq", [sigma], [gi, ca.jacobian(gi, sigma)])
    return fe, fi, np.array(lo), np.array(hi), T0


def kkt_residual(grad, Ae, Ai, gi, lo, hi, z, active_tol: float = 1e-8) -> float:
    """Stationarity residual of min f s.t. eq = 0, lo <= gi <= hi, z >= 0 at z: the smallest
    |grad f + Ae^T lambda + sum mu_k n_k| over free lambda and mu >= 0 on the active inequalities
    and bounds (n_k the outward normal of each), by bounded least squares (scipy lsq_linear). Sign-
    constrained multipliers make redundant active constraints harmless (an arc's own limit rows)."""
    from scipy.optimize import lsq_linear

    rows, nonneg = [Ae], []
    for k in range(len(gi)):
        if gi[k] >= hi[k] - active_tol:
            rows.append(Ai[k:k + 1])
        elif gi[k] <= lo[k] + active_tol:
            rows.append(-Ai[k:k + 1])
        else:
            continue
        nonneg.append(True)
    for j in np.where(z <= active_tol)[0]:
        e = np.zeros((1, len(z)))
        e[0, j] = -1.0
        rows.append(e)
        nonneg.append(True)
    A = np.vstack(rows)
    lb = np.r_[np.full(Ae.shape[0], -np.inf), np.zeros(len(nonneg))]
    sol = lsq_linear(A.T, -np.asarray(grad, float), bounds=(lb, np.full(len(lb), np.inf)), tol=1e-14,
                     lsmr_tol="auto", max_iter=10000)
    return float(np.max(np.abs(grad + A.T @ sol.x)))


def _newton(fe, z0, guard: WallGuard, max_iter: int = 30):
    """Damped Newton on eq(z) = 0 when it is square (phases = conditions), else None; None too if
    it does not converge with positive durations."""
    z = np.asarray(z0, float).copy()
    g, Jm = (np.array(v) for v in fe(z))
    if Jm.shape[0] != Jm.shape[1]:
        return None
    g = g.reshape(-1)
    for _ in range(max_iter):
        err = float(np.max(np.abs(g)))
        guard.check()  # a hang guard only: it raises, never ends the iteration early
        if err <= 1e-14:
            return z
        try:
            d = np.linalg.solve(Jm, -g)
        except np.linalg.LinAlgError:
            return None
        alpha = 1.0
        while alpha > 1e-4:
            trial = z + alpha * d
            if np.all(trial > 0):
                gt, Jt = (np.array(v) for v in fe(trial))
                if float(np.max(np.abs(gt))) < err:
                    break
            alpha /= 2
        else:
            return None
        z, g, Jm = trial, gt.reshape(-1), Jt
    return z if float(np.max(np.abs(g))) <= 1e-12 else None


def _solve_phases(robot, task: MotionTask, guess: ArcStructure, settings: RefineSettings) -> ArcRefined:
    """SLSQP (scipy) on the scaled durations with CasADi's exact Jacobians of the RK6 maps, then
    the KKT conditions checked independently of the solver (kkt_residual)."""
    from scipy.optimize import minimize

    fe, fi, lo, hi, T0 = _phase_problem(robot, task, guess, settings)
    guard = WallGuard(settings.max_wall_time, "the refinement (SLSQP on the arc durations)")
    tol = settings.tol

    last: dict = {}  # SLSQP asks for a constraint and its Jacobian at the same z: one RK6 pass for both

    def ev(fn, z, k):
        guard.check()
        key = np.asarray(z, float).tobytes()
        if key not in last.setdefault(fn, {}):
            last[fn] = {key: fn(np.maximum(z, 0.0))}
        out = last[fn][key]
        return np.array(out[k]).reshape(-1) if k == 0 else np.array(out[k])

    cons = [{"type": "eq", "fun": lambda z: ev(fe, z, 0), "jac": lambda z: ev(fe, z, 1)}]
    if len(lo):
        cons += [{"type": "ineq", "fun": lambda z: np.r_[ev(fi, z, 0) - lo, hi - ev(fi, z, 0)],
                  "jac": lambda z: np.vstack([ev(fi, z, 1), -ev(fi, z, 1)])}]
    tic = time.perf_counter()
    z0 = guess.durations / T0
    z_newton = _newton(fe, z0, guard)  # as many phases as conditions: the durations are fixed by them
    if z_newton is not None:
        gi = np.array(fi(z_newton)[0]).reshape(-1)
        if np.all(gi >= lo - 1e-12) and np.all(gi <= hi + 1e-12):
            z0 = z_newton
    maxiter = 100 if settings.max_iter is None else max(int(settings.max_iter), 1)
    r = minimize(lambda z: float(np.sum(z)), z0, jac=lambda z: np.ones_like(z), method="SLSQP",
                 bounds=[(0.0, None)] * len(z0), constraints=cons, options={"ftol": max(tol, 1e-15), "maxiter": maxiter})
    z, status, iters = np.maximum(r.x, 0.0), f"SLSQP: {r.message}", int(r.nit)
    wall = time.perf_counter() - tic
    ge, Ae = (np.array(v) for v in fe(z))
    gi, Ai = (np.array(v) for v in fi(z))
    ge, gi = ge.reshape(-1), gi.reshape(-1)
    res = max(float(np.max(np.abs(ge))), float(np.max(np.maximum(lo - gi, gi - hi), initial=0.0)))
    kkt = kkt_residual(np.ones(len(z)), Ae, Ai, gi, lo, hi, z)
    d = z * T0
    ok = iters >= 0 and res < 1e-8 and kkt < 1e-6
    return ArcRefined(ArcStructure(guess.modes.copy(), d, True), float(d.sum()), res, kkt,
                      iters, status, wall, ok, square=Ae.shape[0] >= len(z))
