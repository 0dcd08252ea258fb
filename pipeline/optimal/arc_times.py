"""The state-arc refinement of a Pinocchio chain on each joint's junction instants.

The same multi-phase problem as optimal.arcs (min T s.t. the goal, the entry conditions of every
state arc, the velocity and position limits at every junction and the arc torques at both ends
of every arc), with the unknowns of optimal.switch_times: each joint's junction instants and T,
so that junctions of different joints may pass each other, and the RK6 phase maps and their exact
derivatives from Pinocchio (optimal.phase_flow, mixed modes). Every row of the constraints
belongs to one event (a joint entering a mode at an instant), so the rows keep their meaning
when two joints' instants cross. A first SLSQP runs on 1/16 of the RK6 steps, the second on 1/4,
and minimum-norm Gauss-Newton steps on the full counts then make the equality conditions hold to
rounding (T moves by O(their error^2): optimal.bangbang._refine_sqp).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.optimal.arcs import ArcRefined, ArcStructure, kkt_residual, merge_modes, phase_params
from pipeline.optimal.phase_flow import PinocchioFlow
from pipeline.optimal.structure import MotionTask, RefineSettings, rk6_steps
from pipeline.optimal.switch_times import SwitchTimes
from pipeline.util.wall import WallGuard


@dataclass(frozen=True)
class ModeTimes(SwitchTimes):
    """Junction instants of a mode schedule: event e sets joint ``joints[e]`` to mode ``new[e]``."""

    new: np.ndarray = field(default_factory=lambda: np.zeros(0, int))

    @classmethod
    def of_modes(cls, structure: ArcStructure) -> tuple["ModeTimes", np.ndarray]:
        """(parametrisation, z0); a boundary where k joints change becomes k events at one instant."""
        t = structure.breaks
        T0 = max(float(t[-1]), 1e-300)
        times, joints, new = [], [], []
        for j in range(1, len(structure.durations)):
            for i in np.nonzero(structure.modes[j] != structure.modes[j - 1])[0]:
                times.append(t[j])
                joints.append(int(i))
                new.append(int(structure.modes[j, i]))
        z0 = np.array(times + [t[-1]], float) / T0
        return cls(np.array(structure.modes[0], int), np.array(joints, int), T0, np.array(new, int)), z0

    def layout(self, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(order, durations (E + 1,) s, modes (E + 1, n)): events sorted by instant (ties in guess order)."""
        z = np.asarray(z, float)
        order = np.argsort(z[:self.E], kind="stable")
        edges = np.concatenate([[0.0], z[:self.E][order], [z[self.E]]])
        modes = np.empty((self.E + 1, len(self.first)), int)
        modes[0] = self.first
        for p, e in enumerate(order):
            modes[p + 1] = modes[p]
            modes[p + 1, self.joints[e]] = self.new[e]
        return order, np.maximum(np.diff(edges), 0.0) * self.T0, modes

    def arcs(self) -> list[tuple[int, int, int]]:
        """(joint, start event or -1 at t = 0, end event or E at T) of every arc on a velocity or position limit."""
        out = []
        for i in range(len(self.first)):
            seq = list(np.nonzero(self.joints == i)[0])
            starts = [-1] + seq
            modes = [int(self.first[i])] + [int(self.new[e]) for e in seq]
            for k, (a, m) in enumerate(zip(starts, modes)):
                if abs(m) >= 2:
                    out.append((i, int(a), int(seq[k]) if k < len(seq) else self.E))
        return out


class ArcProblem:
    """Constraints of the multi-phase problem at z (module docstring), with their Jacobians:
    ``task`` the goal, limits and state scale, ``steps`` the RK6 steps of each layout phase."""

    def __init__(self, flow: PinocchioFlow, par: ModeTimes, task: MotionTask, steps: list[int]):
        self.flow, self.par, self.steps = flow, par, steps
        self.x0, self.xf = task.x0, task.xf
        self.limits, self.xs = task.limits, task.x_scale
        self.vel: Any = task.vel
        self.pos: Any = task.pos
        self.n = len(self.limits)
        n = self.n
        self.ranged = [] if self.pos is None else [int(i) for i in np.where(np.isfinite(self.pos[:, 1] - self.pos[:, 0]))[0]]
        lo, hi = [], []
        rng: Any = self.pos
        for _ in range(par.E + 1):  # the limits at every junction and at T
            if self.vel is not None:
                lo += [-1.0] * n
                hi += [1.0] * n
            for i in self.ranged:
                span = max(float(rng[i, 1] - rng[i, 0]), 1e-12)
                lo.append(float(rng[i, 0] / span))
                hi.append(float(rng[i, 1] / span))
        self.arc_list = par.arcs()
        lo += [-1.0] * (2 * len(self.arc_list))
        hi += [1.0] * (2 * len(self.arc_list))
        self.lo, self.hi = np.array(lo), np.array(hi)

    def _boundaries(self, order, d, modes, jac: bool):
        """Boundary states X (E + 2, nx) and, with ``jac``, their Jacobians w.r.t. the durations."""
        P = phase_params(modes, self.limits)
        n, E = self.n, self.par.E
        X = [self.x0]
        for p in range(E + 1):
            X.append(self.flow.mixed_phase(X[-1], P[p, :n], P[p, n:], d[p], self.steps[p]) if d[p] > 0 else X[-1])
        if not jac:
            return np.array(X), None, P
        nx = 2 * n
        Phi, s = np.empty((E + 1, nx, nx)), np.empty((E + 1, nx))
        for m in sorted(set(self.steps)):
            idx = [p for p in range(E + 1) if self.steps[p] == m]
            _, Pm, sm = self.flow.phases_sensitivity(np.array([X[p] for p in idx]), P[idx, :n], d[idx], m,
                                                     given=P[idx, n:])
            Phi[idx], s[idx] = Pm, sm
        D = [np.zeros((nx, E + 1))]
        for p in range(E + 1):
            Dn = Phi[p] @ D[-1]
            Dn[:, p] += s[p]
            D.append(Dn)
        return np.array(X), np.array(D), P

    def evaluate(self, z, jac: bool = True):
        """(eq, d eq/dz, ineq, d ineq/dz) at z (Jacobians None without ``jac``)."""
        par, n = self.par, self.n
        order, d, modes = par.layout(z)
        X, D, P = self._boundaries(order, d, modes, jac)
        pos_of = np.empty(par.E, int)
        pos_of[order] = np.arange(par.E)
        Dz = None if D is None else np.array([par.chain(order, Db) for Db in D])
        eq: list[Any] = []
        Je: list[Any] = []
        gi: list[Any] = []
        Ji: list[Any] = []

        def row(lst, jl, value, grad):
            lst.append(value)
            if Dz is not None:
                jl.append(grad)

        for k in range(2 * n):  # the goal
            row(eq, Je, (X[-1, k] - self.xf[k]) / self.xs[k], None if Dz is None else Dz[-1, k] / self.xs[k])
        for e in range(par.E):  # the entry conditions, in event order
            m, i, b = int(par.new[e]), int(par.joints[e]), int(pos_of[e]) + 1
            if abs(m) == 2:
                row(eq, Je, (X[b, n + i] - np.sign(m) * self.vel[i]) / self.xs[n + i],
                    None if Dz is None else Dz[b, n + i] / self.xs[n + i])
            elif abs(m) == 3:
                target = self.pos[i, 1] if m > 0 else self.pos[i, 0]
                row(eq, Je, (X[b, i] - target) / self.xs[i], None if Dz is None else Dz[b, i] / self.xs[i])
                row(eq, Je, X[b, n + i] / self.xs[n + i], None if Dz is None else Dz[b, n + i] / self.xs[n + i])
        for b in range(1, par.E + 2):
            if self.vel is not None:
                for i in range(n):
                    row(gi, Ji, X[b, n + i] / self.vel[i], None if Dz is None else Dz[b, n + i] / self.vel[i])
            for i in self.ranged:
                span = max(float(self.pos[i, 1] - self.pos[i, 0]), 1e-12)
                row(gi, Ji, X[b, i] / span, None if Dz is None else Dz[b, i] / span)
        for i, a, c in self.arc_list:  # the arc's torque at its two ends, in the arc's own mode
            for b, ph in ((0 if a < 0 else int(pos_of[a]) + 1, None), (par.E + 1 if c >= par.E else int(pos_of[c]) + 1, -1)):
                p = min(b, par.E) if ph is None else b - 1
                Q, dQ = self.flow.torque(X[b], P[p, :n], P[p, n:])
                row(gi, Ji, Q[i] / self.limits[i], None if Dz is None else dQ[i] @ Dz[b] / self.limits[i])
        if Dz is None:
            return np.array(eq), None, np.array(gi), None
        return np.array(eq), np.array(Je), np.array(gi), np.array(Ji).reshape(len(gi), par.E + 1)


def _steps_by_position(structure: ArcStructure, phase_steps: list[int]) -> list[int]:
    """RK6 steps of each layout phase: the count of the guess phase it starts in."""
    out = [phase_steps[0]]
    for j in range(1, len(structure.durations)):
        out += [phase_steps[j]] * int(np.count_nonzero(structure.modes[j] != structure.modes[j - 1]))
    return out


def _slsqp(prob: ArcProblem, z0, tol: float, guard: WallGuard, maxiter: int = 300):
    from scipy.optimize import minimize

    E = prob.par.E
    A = prob.par.ordering()
    memo: dict = {}

    def at(z, jac):
        guard.check()  # a hang guard only: it raises, never returns a cut iterate
        key = np.asarray(z, float).tobytes()
        if key not in memo or (jac and memo[key][1] is None):
            memo.clear()
            memo[key] = prob.evaluate(np.maximum(z, 0.0), jac)
        return memo[key]

    unit = np.eye(E + 1)[E]
    cons = [{"type": "eq", "fun": lambda z: at(z, False)[0], "jac": lambda z: at(z, True)[1]},
            {"type": "ineq", "fun": lambda z: np.r_[at(z, False)[2] - prob.lo, prob.hi - at(z, False)[2], A @ z],
             "jac": lambda z: np.vstack([at(z, True)[3], -at(z, True)[3], A])}]
    r = minimize(lambda z: float(z[E]), z0, jac=lambda z: unit, method="SLSQP", bounds=[(0.0, None)] * (E + 1),
                 constraints=cons, options={"ftol": max(tol, 1e-15), "maxiter": maxiter})
    return np.maximum(r.x, 0.0), int(r.nit), str(r.message), r.status == 0


def refine_arc_times(flow: PinocchioFlow, x0, xf, limits, vel, pos, guess: ArcStructure, **settings: Any) -> ArcRefined:
    """The multi-phase optimum on the junction instants (module docstring), its KKT residual at the
    result (optimal.arcs.kkt_residual) and the structure with collapsed phases removed.

    Arguments as for optimal.arcs.refine_arcs, with the chain's Pinocchio ``flow`` for the robot;
    ``**settings`` the fields of :class:`~pipeline.optimal.structure.RefineSettings`."""
    cfg = RefineSettings(**settings)
    task = MotionTask.of(x0, xf, limits, cfg.x_scale, vel, pos)
    tol = cfg.tol
    tic = time.perf_counter()
    guard = WallGuard(cfg.max_wall_time, "the refinement (SLSQP on the junction instants)")
    par, z = ModeTimes.of_modes(guess)
    full = _steps_by_position(guess, rk6_steps(guess.durations, cfg.steps, cfg.max_step))
    iters, status, ok = 0, "", False
    for div in (16, 4):
        prob = ArcProblem(flow, par, task, [max(2, m // div) for m in full])
        maxiter = 300 if cfg.max_iter is None else cfg.max_iter - iters
        if maxiter <= 0:
            break
        z, its, status, ok = _slsqp(prob, z, tol, guard, maxiter)
        iters += its
    prob = ArcProblem(flow, par, task, full)
    chord = ArcProblem(flow, par, task, [max(2, m // 4) for m in full])
    Je = chord.evaluate(z)[1]
    g = prob.evaluate(z, jac=False)[0]
    for _ in range(6):  # minimum-norm Gauss-Newton on the equality conditions (full RK6 steps)
        if float(np.max(np.abs(g))) <= tol:
            break
        trial = np.maximum(z - np.linalg.lstsq(Je, g, rcond=None)[0], 0.0)
        gt = prob.evaluate(trial, jac=False)[0]
        if float(np.max(np.abs(gt))) >= float(np.max(np.abs(g))):
            break
        z, g = trial, gt
    ge, Ae, gi, Ai = prob.evaluate(z)
    A = par.ordering()
    lo, hi = np.r_[prob.lo, np.zeros(len(A))], np.r_[prob.hi, np.full(len(A), np.inf)]
    gall, Aall = np.r_[gi, A @ z], np.vstack([Ai, A])
    res = max(float(np.max(np.abs(ge))), float(np.max(np.maximum(prob.lo - gi, gi - prob.hi), initial=0.0)))
    kkt = kkt_residual(np.eye(par.E + 1)[par.E], Ae, Aall, gall, lo, hi, z)
    _, d, modes = par.layout(z)
    structure, dropped = merge_modes(modes, d, 1e-9)
    success = ok and res < 1e-8 and kkt < 1e-6
    return ArcRefined(structure, float(d.sum()), res, kkt, iters, f"SLSQP on the junction instants: {status}",
                      time.perf_counter() - tic, success, dropped, Ae.shape[0] >= len(z))
