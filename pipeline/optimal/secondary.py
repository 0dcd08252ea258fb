"""Hierarchical (lexicographic) minimum time: T* first, then one motion among those of that duration.

Where a joint's torque is interior over an arc, the time-optimal motion may not be unique: a joint
that does not decide T (slack) can move in many ways at no cost in T, and the direct solution's
motion of it is whatever the solver stopped at. The second solve fixes the duration at
T_primary (1 + eps) and minimises a secondary objective, the integral of the arc joints' squared
torque relative to their limits, which picks one motion (for a free rotor, the linear torque of
the minimum-energy rest-to-rest motion). Probes tell a slack joint from a singular one: the same
problem, minimising the integral of that joint's position instead. If the probe's motion of the
joint differs from the secondary's by more than SLACK_TOL (relative), and still does with
1 / PROBE_SHRINK of the room eps in T, motions of the same duration differ: the joint is slack. If
the difference shrinks with the room (near a singular arc it goes as sqrt(eps): 9e-4 at eps = 1e-6
on a UR5 task), the motion is unique in the limit: singular. Evidence on the grid, not a proof.

Built on the collocation transcription (optimal.direct.CollocationOCP with a FixedTimeObjective)
within the task's velocity / position limits too (MotionTask.vel, .pos as node bounds), so that a
state-limited solve can ask the same question (issue 31).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from pipeline.optimal.direct import CollocationOCP, CollocationOptions, DirectOCP, DirectSolution, FixedTimeObjective
from pipeline.optimal.structure import SINGULAR_OR_SLACK, InteriorArc, MotionTask
from pipeline.spec.faults import SolverError

SECONDARY_EPS = 1e-6  # T = T_primary (1 + eps): the second solve's room above the first one's optimum
SLACK_TOL = 1e-3      # a probe moving the joint by more than this (relative to its scale) shows it slack ...
PROBE_SHRINK = 100.0  # ... if it still does with 1 / PROBE_SHRINK of the room in T
OBJECTIVE = "integral of (Q_i / Qmax_i)^2 dt over the arc joints"
OBJECTIVES = {"torque": ("torque_squared", OBJECTIVE),  # stages.optimal.secondary -> (FixedTimeObjective kind, words)
              "acceleration": ("acceleration_squared", "integral of (qdd_i / a_i)^2 dt over the arc joints "
                                                       "(a_i the transcription's acceleration scale)")}


@dataclass(frozen=True)
class Probe:
    """One joint's probes: ``spread`` = |int q_i dt (probe) - int q_i dt (secondary)| / (T q_scale_i)
    with T = T_primary (1 + eps), ``spread_narrow`` the same with T = T_primary (1 + eps /
    PROBE_SHRINK) (nan where a solve did not converge), and the arc ``kind`` they imply."""

    index: int
    joint: str
    spread: float
    spread_narrow: float
    kind: str

    def to_summary(self) -> dict:
        return {"joint": self.joint, "index": self.index, "spread": self.spread, "spread_narrow": self.spread_narrow,
                "kind": self.kind}


@dataclass(frozen=True)
class Secondary:
    """The second solve's motion ``direct`` (T fixed at ``T_primary`` (1 + ``eps``)), the joints
    its objective covers, the objective's value ``value`` (s: the integral of the squared torque
    ratios) and the probes that named each arc slack or singular."""

    direct: DirectSolution
    T_primary: float
    eps: float
    joints: tuple[int, ...]
    value: float
    probes: tuple[Probe, ...]
    objective: str = OBJECTIVE
    #: (intervals, largest defect) of each mesh the motion was solved on (:func:`resolved`), the first the primary's
    meshes: tuple[tuple[int, float], ...] = ()
    #: the minimum time on the last mesh where the fixed T was infeasible there and the primary was
    #: solved again on it (:func:`resolved`) [s]; nan if not
    T_mesh_primary: float = float("nan")

    def kinds(self) -> dict[int, str]:
        """Arc kind per joint index."""
        return {p.index: p.kind for p in self.probes}

    def to_summary(self, names: Sequence[str]) -> dict:
        """summary.json's stages.optimal.secondary."""
        return {"objective": self.objective, "joints": [names[i] for i in self.joints], "eps": self.eps,
                "T_primary": self.T_primary, "T": self.direct.T, "value": self.value, "grid": len(self.direct.U),
                "iterations": self.direct.iterations, "status": self.direct.status,
                "probes": [p.to_summary() for p in self.probes],
                "meshes": [{"intervals": n, "max_defect": d} for n, d in self.meshes],
                "T_mesh_primary": self.T_mesh_primary}


@dataclass(frozen=True)
class FixedTimeSettings:
    """IPOPT's tolerance ``tol`` and iteration cap ``max_iter`` for the second solve and its probes,
    and the hang guard ``max_wall_time`` (s; util.wall: never an answer cut short)."""

    tol: float
    max_iter: int
    max_wall_time: float = 600.0
    probe: bool = True           # the per-joint probes (slack or singular) after the second solve
    objective: str = "torque"    # the secondary objective: "torque" or "acceleration" (squared, integrated)


def state_bounds(task: MotionTask):
    """(lower, upper) (2n,) node bounds of the task's velocity / position limits, or None."""
    if task.vel is None and task.pos is None:
        return None
    inf = np.full(task.n, np.inf)
    v = inf if task.vel is None else np.asarray(task.vel, float)
    lo, hi = (-inf, inf) if task.pos is None else (np.asarray(task.pos, float)[:, 0], np.asarray(task.pos, float)[:, 1])
    return np.concatenate([lo, -v]), np.concatenate([hi, v])


def fixed_time_solve(robot, task: MotionTask, guess: DirectSolution, T: float, objective: FixedTimeObjective,
                     settings: FixedTimeSettings) -> DirectSolution:
    """The collocation OCP of ``task`` (its state limits too) on ``guess``'s grid with the duration
    held at ``T``, minimising ``objective``, warm-started from ``guess``; raises SolverError unless
    IPOPT converges."""
    ocp = CollocationOCP(robot, task.limits, N=len(guess.U), tol=settings.tol, max_iter=settings.max_iter,
                         max_wall_time=settings.max_wall_time, state_bounds=state_bounds(task),
                         options=CollocationOptions(np.diff(guess.t) / guess.T, objective=objective))  # guess's mesh, uniform or not (optimal.mesh)
    d = ocp.solve(task.x0, task.xf, T, guess.X, guess.U, fixed_T=True)
    if not d.success:
        raise SolverError(f"IPOPT {d.status}")
    return d


def energy_value(d: DirectSolution, joints, limits) -> float:
    """sum_k h_k |U_kj / Qmax_j|^2 over ``joints`` [s]: the squared-torque objective's value on ``d``'s mesh."""
    j = list(joints)
    return float(np.sum(np.diff(d.t)[:, None] * (d.U[:, j] / np.asarray(limits, float)[j]) ** 2))


def position_integral(d: DirectSolution, i: int) -> float:
    """int q_i dt of a grid solution (trapezoidal, as the probe's objective)."""
    q = d.X[:, i]
    return float(np.sum((q[:-1] + q[1:]) * np.diff(d.t)) / 2)


def hierarchical(robot, task: MotionTask, primary: DirectSolution, arcs: Sequence[InteriorArc],
                 settings: FixedTimeSettings, eps: float = SECONDARY_EPS,
                 names: Sequence[str] | None = None) -> Secondary:
    """The second solve of ``task`` over the arc joints of ``arcs`` from the minimum-time grid
    solution ``primary``, and the probes per joint (module docstring; ``probe`` False: none, each
    arc left 'singular or slack', 2 + 2 x joints solves fewer); raises SolverError if the
    second solve does not converge (a probe that does not leaves its arc 'singular or slack').
    ``objective``: a key of OBJECTIVES (stages.optimal.secondary)."""
    probe, objective = settings.probe, settings.objective
    limits = task.limits
    joints = tuple(sorted({a.index for a in arcs}))
    names = list(names) if names is not None else [f"q{i + 1}" for i in range(robot.nq)]
    T = primary.T * (1 + eps)
    kind, words = OBJECTIVES[objective]
    energy = FixedTimeObjective(kind, joints)
    sec = fixed_time_solve(robot, task, primary, T, energy, settings)
    value = energy_value(sec, joints, limits)
    if not probe:
        return Secondary(sec, primary.T, eps, joints, value, (), words)
    q_scale = DirectOCP.state_scale(task.x0, task.xf, T)[:robot.nq]
    wide = _spreads(robot, task, sec, joints, q_scale, settings)
    # the same with 1 / PROBE_SHRINK of the room in T: a unique motion's spread shrinks with it
    # (as sqrt(eps) near a singular arc), a slack joint's freedom does not
    try:
        narrow_sec = fixed_time_solve(robot, task, sec, primary.T * (1 + eps / PROBE_SHRINK), energy, settings)
        narrow = _spreads(robot, task, narrow_sec, joints, q_scale, settings)
    except SolverError:
        narrow = {i: float("nan") for i in joints}
    probes = tuple(Probe(i, names[i], wide[i], narrow[i], _kind(wide[i], narrow[i])) for i in joints)
    return Secondary(sec, primary.T, eps, joints, value, probes, words)


def _spreads(robot, task: MotionTask, sec: DirectSolution, joints, q_scale, settings) -> dict[int, float]:
    """Per joint, |int q_i dt (probe) - int q_i dt (sec)| / (T q_scale_i) at sec's T (nan: the
    probe did not converge)."""
    out = {}
    for i in joints:
        # minimise int q_i if the joint moves up, else maximise it: either way away from the
        # minimum-energy motion, which a slack joint can leave at no cost in T
        sign = 1.0 if task.xf[i] >= task.x0[i] else -1.0
        try:
            pr = fixed_time_solve(robot, task, sec, sec.T, FixedTimeObjective("position_integral", (i,), sign), settings)
            out[i] = float(abs(position_integral(pr, i) - position_integral(sec, i)) / (sec.T * q_scale[i]))
        except SolverError:
            out[i] = float("nan")
    return out


def _kind(wide: float, narrow: float) -> str:
    """Slack: the probe's spread exceeds SLACK_TOL and does not shrink (by half) with the room in T;
    singular: it shrinks; otherwise (a probe failed, or a small spread that does not shrink) undecided."""
    if not (np.isfinite(wide) and np.isfinite(narrow)):
        return SINGULAR_OR_SLACK
    if narrow > SLACK_TOL and narrow > wide / 2:
        return "slack"
    if narrow <= wide / 2:
        return "singular"
    return SINGULAR_OR_SLACK


def named(arcs: Sequence[InteriorArc], secondary: Secondary) -> tuple[InteriorArc, ...]:
    """The arcs with the kind their joint's probe found."""
    kinds = secondary.kinds()
    return tuple(replace(a, kind=kinds.get(a.index, a.kind)) for a in arcs)


SECONDARY_MESHES = 2  # at most this many splits of the second solve's mesh (:func:`resolved`)


def resolved(robot, task: MotionTask, sec: Secondary, settings: FixedTimeSettings, defect_tol: float,
             max_split: int = 4, rounds: int = SECONDARY_MESHES) -> Secondary:
    """``sec`` with its motion on a mesh that resolves it: the primary's mesh was refined on the
    minimum-time motions (optimal.mesh), but the plan follows this one, whose free joints move
    otherwise (the shipped UR5's: largest interval defect 0.0101 > 0.01). Each round splits the
    intervals whose defect exceeds ``defect_tol`` (optimal.mesh.split_counts) and solves the same
    fixed-T problem warm from the motion sampled at the new nodes. Where that T is infeasible on the
    new mesh (its minimum time lies higher: the shipped Panda's 96 -> 112 intervals, the mesh
    converged on regularised motions did not resolve the unregularised one), the minimum-time problem
    is solved there first (unregularised, warm; ``T_mesh_primary``) and the second solve held at that
    T (1 + eps). A round that fails keeps the last motion (its defect then says so). ``meshes``
    records every mesh and its largest defect."""
    from pipeline.optimal.mesh import (
        MeshSettings,
        interval_defects,
        sampled_with_accelerations,
        solve_on,
        split_counts,
        split_mesh,
    )

    limits, vel, pos = task.limits, task.vel, task.pos
    d = sec.direct
    worst = interval_defects(robot, d, limits, vel, pos)
    meshes = [(len(d.U), float(np.max(worst)))]
    kind, _ = OBJECTIVES[settings.objective]
    energy = FixedTimeObjective(kind, sec.joints)
    T_primary = float("nan")
    for _ in range(rounds):
        counts = split_counts(worst, defect_tol, max_split)
        if not np.any(counts > 1):
            break
        t_new = split_mesh(d.t, counts)
        X, U, A = sampled_with_accelerations(robot, d, t_new)
        guess = replace(d, t=t_new, X=X, U=U, A=A)
        try:
            d = fixed_time_solve(robot, task, guess, d.T, energy, settings)
        except SolverError:
            primary = MeshSettings(tol=settings.tol, max_iter=min(settings.max_iter, MeshSettings.max_iter),
                                   max_wall_time=settings.max_wall_time, regularization=0.0)
            try:
                p, _ = solve_on(robot, task, state_bounds(task), (X, U, A), d.T, np.diff(t_new) / d.T, primary)
                d = fixed_time_solve(robot, task, p, p.T * (1 + sec.eps), energy, settings)
            except SolverError:
                break
            T_primary = p.T
        worst = interval_defects(robot, d, limits, vel, pos)
        meshes.append((len(d.U), float(np.max(worst))))
    value = energy_value(d, sec.joints, limits)
    return replace(sec, direct=d, value=value, meshes=tuple(meshes), T_mesh_primary=T_primary)
