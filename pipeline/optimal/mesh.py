"""Mesh refinement of a minimum-time collocation solution (issue 31 item 2), in the spirit of GPOPS-II's h method.

The collocation transcription (optimal.direct.CollocationOCP) matches the dynamics at the two ends of
each interval only; between them its motion (the cubic with linear acceleration) needs a torque
ID(q(t), qd(t), qdd(t)) that differs from the interval's constant torque, and may cross a velocity or
position limit. That difference, relative to the limit, is each interval's **defect**: the local error
estimate. It is large where the arcs change (a torque switch, a velocity limit entered or left) and
small on smooth arcs, so the intervals it flags are the junction neighbourhoods.

One mesh step: every interval whose defect exceeds ``defect_tol`` is split into
m = ceil(sqrt(defect / defect_tol)) equal parts (the defect is second order in h), at most
``max_split``, and every interval next to a junction the defect cannot see (a joint's torque class
changing between neighbours, a velocity bound active at one node only: :func:`junctions`) is halved;
the problem is re-solved on the new mesh, warm-started from the previous motion sampled at the new
nodes (exactly: the cubic of the interval holding each node). The loop stops when

- the change of T between two meshes is below ``T_tol`` (relative) and no interval's defect above
  ``defect_tol`` (the re-timed plan's distance from the mesh T follows the defect) (``converged``), or
  no interval is left to split (``converged``), or
- ``max_meshes`` solves or ``max_intervals`` intervals are reached (not converged, said so).

Iteration counts only: no wall-clock limit decides the answer (the solve's own max_wall_time is a
hang guard that raises). Each step's wall time goes to ``MeshHistory.wall_times`` for the timing
files, never to summary.json's answers.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pipeline.optimal.direct import CollocationOCP, CollocationOptions, DirectSolution
from pipeline.optimal.motion import CollocationMotion
from pipeline.optimal.structure import MotionTask
from pipeline.spec.faults import SolverError

DEFECT_SAMPLES = 5  # interior instants per interval at which the defect is evaluated
# a warm start stays one: IPOPT's adaptive barrier starts at mu ~ 1 and leaves the previous mesh's
# motion (measured on the UR5's 192-interval mesh: T 0.4009 -> 0.4028 after 300 iterations); a
# monotone barrier from 1e-6 with the iterate kept at its bounds stays within 3e-4 of it
WARM_START = {"mu_strategy": "monotone", "mu_init": 1e-6, "bound_push": 1e-9, "bound_frac": 1e-9}
# rho: each mesh minimises tau + rho sum_k f_k |Q_k / Qmax|^2 (tau = T / T0), which makes the optimum
# strict where joints are free (IPOPT otherwise crawls along the flat directions: the Panda's
# 103-interval mesh took 299 iterations, 51 s; with rho = 1e-4, 158; UR5: 300 without converging).
# rho = 1e-2 (measured on the shipped Panda task, loaded 2-core machine): 20-40 iterations per mesh
# against 90-300 with 1e-4, the loop converged in 8 meshes (96 intervals) where 1e-4 failed its
# 4th, and a shorter plan (0.5557 s against 0.5593 s); the UR5's converged in 7 meshes. Its cost
# in T, up to rho (n - E) T0 (MeshStep.bias_bound), is removed by the polish (Polish), which
# re-solves the final mesh without it
REGULARIZATION = 1e-2


@dataclass(frozen=True)
class MeshSettings:
    """When to split and when to stop (module docstring), ``sat_tol`` the bang tolerance of
    :func:`junctions` (optimal.saturation_tol); IPOPT's ``tol``, ``max_iter`` and hang guard
    ``max_wall_time`` for every mesh's solve."""

    T_tol: float = 1e-4
    defect_tol: float = 1e-2
    max_split: int = 4
    max_meshes: int = 10
    max_intervals: int = 2000
    sat_tol: float = 2e-2
    tol: float = 1e-8
    max_iter: int = 300
    regularization: float = REGULARIZATION
    max_wall_time: float = 600.0


@dataclass(frozen=True)
class MeshStep:
    """One mesh: its ``intervals``, the solved ``T`` [s], ``change`` = T - previous T [s] (nan on the
    first), the largest interval defect ``max_defect`` of that solution, the intervals it splits for
    the next mesh (``split``), IPOPT's ``iterations`` and its KKT residual at the solution ``kkt``
    (max of its final primal and dual infeasibility, scaled NLP; nan where not solved here), and
    ``bias_bound`` [s], how far the regularisation may have put T above that mesh's minimum time:
    tau_r + rho E_r <= tau* + rho E* and E* <= n give T_r - T* <= rho (n - E_r) T0."""

    intervals: int
    T: float
    change: float
    max_defect: float
    split: int
    iterations: int
    kkt: float = float("nan")
    bias_bound: float = 0.0

    def to_summary(self) -> dict:
        return {"intervals": self.intervals, "T": self.T, "change": self.change, "max_defect": self.max_defect,
                "split": self.split, "iterations": self.iterations, "kkt_residual": self.kkt,
                "regularization_bias_bound": self.bias_bound}


@dataclass(frozen=True)
class Polish:
    """The final mesh re-solved without the regularisation, warm-started from its solution:
    ``T_regularized`` and ``T`` [s], IPOPT's ``iterations``, its KKT residual ``kkt`` and ``success``
    (on failure the regularised solution is the answer, its bias bound stated), and the polished
    solution's largest interval defect ``max_defect`` (the mesh was refined on the regularised
    motions: this says whether it resolves the unregularised one too)."""

    T_regularized: float
    T: float
    iterations: int
    kkt: float
    success: bool
    max_defect: float = float("nan")
    #: where the first unregularised solve failed: every rho tried, in order, that one's 0 first (CONTINUATION)
    continuation: tuple[float, ...] = ()
    #: not polished: the least rho that converged (the answer's), its bias bound [s] and T [s] (nan: none did)
    rho: float = float("nan")
    continued_bias_bound: float = float("nan")
    T_continued: float = float("nan")

    @property
    def continued(self) -> bool:
        """Not polished, but a rung below the meshes' rho converged: its solution is the answer."""
        return not self.success and np.isfinite(self.continued_bias_bound)

    def to_summary(self) -> dict:
        return {"T_regularized": self.T_regularized, "T": self.T, "iterations": self.iterations,
                "kkt_residual": self.kkt, "success": self.success, "max_defect": self.max_defect,
                "continuation": list(self.continuation), "rho": self.rho,
                "continued_bias_bound": self.continued_bias_bound, "T_continued": self.T_continued}


@dataclass(frozen=True)
class MeshHistory:
    """Every mesh in order, whether the loop ``converged`` and why it stopped (``reason``), and the
    settings it ran with; ``wall_times`` [s] per mesh solve (timing only)."""

    steps: tuple[MeshStep, ...]
    converged: bool
    reason: str
    settings: MeshSettings
    wall_times: tuple[float, ...] = ()
    polish: Polish | None = None

    @property
    def kkt(self) -> float:
        """IPOPT's KKT residual of the answer's problem: the polished (unregularised) final mesh's,
        or the continuation's last converged rung, else the final mesh's (nan if not solved here)."""
        p = self.polish
        return p.kkt if p is not None and (p.success or p.continued) else self.steps[-1].kkt

    @property
    def bias_bound(self) -> float:
        """How far the answer's T may lie above the final mesh's minimum time from the
        regularisation [s]: 0 once polished, the continuation's rung's bound, else MeshStep.bias_bound."""
        p = self.polish
        if p is not None and p.success:
            return 0.0
        return p.continued_bias_bound if p is not None and p.continued else self.steps[-1].bias_bound

    @property
    def gap(self) -> float:
        """|T change| between the last two meshes [s] (inf with one mesh only): the mesh-convergence gap."""
        return abs(self.steps[-1].change) if len(self.steps) > 1 else float("inf")

    def to_summary(self) -> dict:
        """summary.json's stages.optimal.mesh_history (no wall times: they are not answers)."""
        s = self.settings
        return {"method": "collocation defect between the nodes (relative torque, velocity and position excess): "
                          "intervals above defect_tol split in ceil(sqrt(defect / defect_tol)) parts; intervals "
                          "next to a junction (torque class bang/interior changes, velocity bound entered or left) "
                          "halved",
                "T_tol": s.T_tol, "defect_tol": s.defect_tol, "regularization": s.regularization, "max_split": s.max_split, "max_meshes": s.max_meshes,
                "max_intervals": s.max_intervals, "converged": self.converged, "reason": self.reason,
                "gap": self.gap, "meshes": [m.to_summary() for m in self.steps],
                "polish": None if self.polish is None else self.polish.to_summary()}

    def rows(self) -> list[list]:
        """The report's mesh table: intervals, T, change, largest defect, intervals split."""
        return [[m.intervals, m.T, m.change, m.max_defect, m.split] for m in self.steps]


def interval_defects(robot, d: DirectSolution, limits, vel=None, pos=None, samples: int = DEFECT_SAMPLES) -> np.ndarray:
    """(N,) each interval's largest relative excess between its nodes: |ID(motion) - u_k| / Qmax
    (the torque the cubic needs against the one the transcription holds), and the velocity and
    position excess over their limits, at ``samples`` interior instants."""
    if d.A is None:
        raise ValueError("interval_defects needs a collocation solution (accelerations at the interval ends)")
    m, n, N = CollocationMotion(robot, d), robot.nq, len(d.U)
    frac = (np.arange(1, samples + 1) / (samples + 1))
    ts = d.t[:-1, None] + frac[None, :] * np.diff(d.t)[:, None]          # (N, samples)
    parts = [m.many(ts[k], k) for k in range(N)]
    q, qd, qdd = (np.vstack([p[j] for p in parts]) for j in range(3))      # (N samples, n)
    ID = robot.mapped("id", q.shape[0])
    Q = np.array(ID(q.T, qd.T, qdd.T)).T
    lim = np.asarray(limits, float)
    worst = np.abs(Q - np.repeat(d.U, samples, axis=0)) / lim
    if vel is not None:
        worst = np.maximum(worst, np.abs(qd) / np.asarray(vel, float) - 1.0)
    if pos is not None:
        P = np.asarray(pos, float)
        span = np.where(np.isfinite(P[:, 1] - P[:, 0]), P[:, 1] - P[:, 0], 1.0)
        worst = np.maximum(worst, np.maximum(P[:, 0] - q, q - P[:, 1]) / span)
    return np.max(worst.reshape(N, samples * n), axis=1)


def split_counts(defects: np.ndarray, defect_tol: float, max_split: int) -> np.ndarray:
    """(N,) parts per interval: 1 where the defect is within ``defect_tol``, else
    ceil(sqrt(defect / defect_tol)) (a second-order defect falls by m^2 when h does by m), in [2, max_split]."""
    d = np.asarray(defects, float)
    m = np.ceil(np.sqrt(np.maximum(d, 0.0) / defect_tol))
    return np.where(d > defect_tol, np.clip(m, 2, max_split), 1).astype(int)


def junctions(d: DirectSolution, limits, vel=None, sat_tol: float = 2e-2, active_tol: float = 1e-6) -> np.ndarray:
    """(N,) bool: the intervals next to a junction, which the defect does not see (a double
    integrator's collocation is exact on every interval, the switch one included): where a joint's
    torque class changes between neighbouring intervals (+ bang, - bang, interior: |u| / limit within
    1 - ``sat_tol``, as optimal.arcs reads them; an interior joint's chatter is no junction), or a
    velocity bound is active at one node of the interval and not at the other (a velocity arc entered or left)."""
    s = d.U / np.asarray(limits, float)[None, :]
    cls = np.where(s > 1 - sat_tol, 1, np.where(s < -1 + sat_tol, -1, 0))
    jump = np.any(cls[:-1] != cls[1:], axis=1)                                  # (N-1,) between k and k+1
    out = np.zeros(len(d.U), bool)
    out[:-1] |= jump
    out[1:] |= jump
    if vel is not None:
        n = s.shape[1]
        on = np.abs(d.X[:, n:]) >= (1 - active_tol) * np.asarray(vel, float)[None, :]  # (N+1, n)
        out |= np.any(on[:-1] != on[1:], axis=1)
    return out


def split_mesh(t: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The nodes of a mesh whose interval k (``t`` (N+1,) its nodes) is cut into counts_k equal parts."""
    out = [np.linspace(t[k], t[k + 1], int(c) + 1)[:-1] for k, c in enumerate(counts)]
    return np.concatenate(out + [t[-1:]])


def sampled(robot, d: DirectSolution, t_new: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(X (M+1, 2n), U (M, n)): ``d``'s motion at the nodes ``t_new`` (each a refinement of d.t) and
    the torque of the old interval holding each new one: the warm start of the next mesh."""
    X, U, _ = sampled_with_accelerations(robot, d, t_new)
    return X, U


def sampled_with_accelerations(robot, d: DirectSolution, t_new: np.ndarray):
    """:func:`sampled` and (M, 2, n) the old motion's accelerations at both ends of each new interval
    (from the old interval holding it: exact where the new mesh refines the old one)."""
    m = CollocationMotion(robot, d)
    k = np.clip(np.searchsorted(d.t, t_new, side="right") - 1, 0, len(d.U) - 1)
    X = np.vstack([np.concatenate([v[0] for v in m.many([t], int(kk))[:2]]) for t, kk in zip(t_new, k)])
    mid = 0.5 * (t_new[:-1] + t_new[1:])
    km = np.clip(np.searchsorted(d.t, mid, side="right") - 1, 0, len(d.U) - 1)
    A = np.stack([np.vstack([m.many([a, b], int(kk))[2] for a, b, kk in zip(t_new[:-1], t_new[1:], km)])[0::2],
                  np.vstack([m.many([a, b], int(kk))[2] for a, b, kk in zip(t_new[:-1], t_new[1:], km)])[1::2]], 1)
    return X, d.U[km], A


def solve_on(robot, task: MotionTask, state_bounds, guess: tuple, T0: float, fractions,
             s: MeshSettings) -> tuple[DirectSolution, float]:
    """(solution, IPOPT's KKT residual: max of its final primal and dual infeasibility) of the
    minimum-time collocation OCP on the mesh ``fractions`` from a warm start (WARM_START; the
    accelerations ``guess_A`` (N, 2, n) too if given); ``guess`` = (X, U, A or None); SolverError
    unless IPOPT converges."""
    guess_X, guess_U, guess_A = guess
    ocp = CollocationOCP(robot, task.limits, N=len(fractions), tol=s.tol, max_iter=s.max_iter,
                         max_wall_time=s.max_wall_time, state_bounds=state_bounds,
                         options=CollocationOptions(fractions, s.regularization, WARM_START))
    d = ocp.solve(task.x0, task.xf, T0, guess_X, guess_U, A_guess=guess_A)
    if not d.success:
        raise SolverError(f"the {len(fractions)}-interval mesh: IPOPT {d.status}")
    it = ocp.solver.stats().get("iterations") or {}
    kkt = max(float(it["inf_pr"][-1]), float(it["inf_du"][-1])) if it.get("inf_pr") else float("nan")
    return d, kkt


def bias_bound(d: DirectSolution, limits, rho: float, T0: float) -> float:
    """rho (n - E) T0 [s], E = sum_k f_k |Q_k / Qmax|^2 of ``d``: how far the regularised T may lie
    above the mesh's minimum time (MeshStep.bias_bound)."""
    E = float(np.sum(np.diff(d.t)[:, None] / d.T * (d.U / np.asarray(limits, float)[None, :]) ** 2))
    return rho * max(d.U.shape[1] - E, 0.0) * T0


def refine_mesh(robot, task: MotionTask, first: DirectSolution, *, state_bounds=None,
                settings: MeshSettings = MeshSettings()) -> tuple[DirectSolution, MeshHistory]:
    """The module docstring's loop from the collocation solution ``first`` (its mesh is mesh 0):
    (the last converged mesh's solution, its history). A mesh whose solve fails ends the loop with
    the previous solution (reason says so) after one retry with smaller splits (:func:`_next_mesh`). ``task``: limits, ends and state limits (vel, pos)."""
    s = settings
    limits, vel, pos = task.limits, task.vel, task.pos
    d, steps, walls = first, [], [first.wall_time]
    prev_T, kkt, bias = float("nan"), float("nan"), 0.0
    reason, converged = "", False
    while True:
        defects = interval_defects(robot, d, limits, vel, pos)
        counts = split_counts(defects, s.defect_tol, s.max_split)
        counts = np.where(junctions(d, limits, vel, s.sat_tol) & (counts < 2), 2, counts)  # a junction interval halved
        change = d.T - prev_T
        split = int(np.count_nonzero(counts > 1))
        steps.append(MeshStep(len(d.U), d.T, change, float(np.max(defects)), split, d.iterations, kkt, bias))
        if np.isfinite(change) and abs(change) <= s.T_tol * d.T and steps[-1].max_defect <= s.defect_tol:
            reason, converged = f"|dT| {abs(change):.1e} s <= {s.T_tol:g} T, every defect <= {s.defect_tol:g}", True
            break
        if split == 0:
            reason, converged = f"every interval's defect <= {s.defect_tol:g}", True
            break
        if len(steps) >= s.max_meshes:
            reason = f"mesh cap: {s.max_meshes} meshes (last |dT| {abs(change):.1e} s)"
            break
        if int(counts.sum()) > s.max_intervals:
            reason = f"interval cap: the next mesh would have {int(counts.sum())} > {s.max_intervals} intervals"
            break
        try:
            nxt, kkt = _next_mesh(robot, task, state_bounds, d, counts, s)
        except SolverError as exc:
            reason = f"{exc}; kept the {len(d.U)}-interval solution"
            break
        walls.append(nxt.wall_time)
        bias = bias_bound(nxt, limits, s.regularization, d.T)
        prev_T, d = d.T, nxt
    polish = None
    if s.regularization > 0 and len(steps) > 1:  # the answer is the unregularised problem's, where IPOPT gets there
        d, polish = _polished(robot, task, state_bounds, d, s, walls)
    return d, MeshHistory(tuple(steps), converged, reason, s, tuple(walls), polish)


#: where the final mesh re-solved without the regularisation fails (IPOPT crawls along the free
#: joints' flat directions: the shipped UR5 task, 300 iterations), rho is lowered by these factors,
#: each solve warm from the last: the bias bound rho (n - E) T0 falls with rho (MeshStep.bias_bound)
CONTINUATION = (1e-1, 1e-2, 1e-3)


def _polished(robot, task: MotionTask, state_bounds, d: DirectSolution, s: MeshSettings,
              walls: list) -> tuple[DirectSolution, "Polish"]:
    """(the answer on the final mesh, its Polish): the solve without the regularisation from ``d``;
    if that fails, the continuation rho x CONTINUATION, then rho = 0 once more from the last
    converged rung. The least rho that converged is the answer (its bias bound stated)."""
    limits, vel, pos = task.limits, task.vel, task.pos
    frac = np.diff(d.t) / d.T

    def attempt(start: DirectSolution, rho: float):
        try:
            out, kkt = solve_on(robot, task, state_bounds, (start.X, start.U, start.A), start.T, frac,
                                replace(s, regularization=rho))
        except SolverError:
            return None
        walls.append(out.wall_time)
        return out, kkt

    first = attempt(d, 0.0)
    if first is not None:
        p, kkt = first
        return p, Polish(d.T, p.T, p.iterations, kkt, True, float(np.max(interval_defects(robot, p, limits, vel, pos))))
    best, rho_best, kkt_best, tried = d, s.regularization, float("nan"), [0.0]
    for factor in CONTINUATION:
        rho = s.regularization * factor
        tried.append(rho)
        got = attempt(best, rho)
        if got is None:
            break
        (best, kkt_best), rho_best = got, rho
    if rho_best < s.regularization:
        tried.append(0.0)
        last = attempt(best, 0.0)
        if last is not None:
            p, kkt = last
            return p, Polish(d.T, p.T, p.iterations, kkt, True, float(np.max(interval_defects(robot, p, limits, vel, pos))),
                             tuple(tried))
    bias = bias_bound(best, limits, rho_best, d.T) if rho_best < s.regularization else float("nan")
    return best, Polish(d.T, float("nan"), s.max_iter, kkt_best, False, float("nan"), tuple(tried), rho_best, bias,
                        best.T)


def _next_mesh(robot, task: MotionTask, state_bounds, d: DirectSolution, counts: np.ndarray,
               s: MeshSettings) -> tuple[DirectSolution, float]:
    """``d``'s mesh split by ``counts`` and solved warm (:func:`solve_on`); if IPOPT fails there, once
    more with every split at most halving (a smaller step from the same motion: a failed mesh would
    otherwise end the loop on a coarser mesh than a uniform grid gives, seen on a held-out UR5 task,
    +1.4 % in T). SolverError naming both meshes if that fails too."""
    tries = [counts] + ([np.minimum(counts, 2)] if np.any(counts > 2) else [])
    said = []
    for c in tries:
        t_new = split_mesh(d.t, c)
        X, U, A = sampled_with_accelerations(robot, d, t_new)
        try:
            return solve_on(robot, task, state_bounds, (X, U, A), d.T, np.diff(t_new) / d.T, s)
        except SolverError as exc:
            said.append(str(exc))
    raise SolverError("the next mesh failed (" + "; then ".join(said) + ")")


def uniform_view(robot, d: DirectSolution, N: int) -> DirectSolution:
    """``d``'s motion on N uniform intervals (nodes sampled exactly, each interval's torque that of
    the mesh interval holding its midpoint, no accelerations): what optimal.arcs.detect_arcs, which
    counts junction transitions in equal intervals, reads the arcs from."""
    t = np.linspace(0.0, d.T, N + 1)
    X, U = sampled(robot, d, t)
    return DirectSolution(d.T, t, X, U, d.iterations, d.status, d.wall_time, d.success)
