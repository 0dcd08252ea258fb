"""The records the switching-structure modules share: a bang-bang structure and its refinement,
the task and settings of a refinement, and the rule that gives each phase its RK6 steps.

A leaf module (numpy only), so that detection and refinement (optimal.bangbang), the switch-instant
parametrisation (optimal.switch_times), the state-arc refinements (optimal.arcs, optimal.arc_times),
the margins and the maximum-principle check can all import these types without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SINGULAR_OR_SLACK = "singular or slack"  # an interior arc's kind until a secondary solve tells them apart


@dataclass(frozen=True)
class InteriorArc:
    """An interval [t0, t1] (s) of a motion of duration ``T`` (s) on which joint ``index`` (0-based,
    named ``joint``) keeps its torque off both limits for longer than a smeared switch: a singular
    arc (the switching function vanishes on it) or a slack one (the joint does not decide T, so its
    motion is not unique); ``kind`` says which, when known."""

    index: int
    joint: str
    t0: float
    t1: float
    T: float
    kind: str = SINGULAR_OR_SLACK

    @property
    def fraction(self) -> float:
        """The arc's share of the motion's duration (0..1)."""
        return (self.t1 - self.t0) / self.T if self.T > 0 else 0.0

    def sentence(self) -> str:
        """'joint q2 interior on [0.12, 0.31] s (20 % of T): singular or slack arc'."""
        return (f"joint {self.joint} interior on [{self.t0:.4g}, {self.t1:.4g}] s ({100 * self.fraction:.3g} % of T): "
                f"{self.kind} arc")

    def to_summary(self) -> dict:
        """summary.json's entry (stages.optimal.interior_arcs)."""
        return {"joint": self.joint, "index": self.index, "t_start": self.t0, "t_end": self.t1,
                "fraction_of_T": self.fraction, "kind": self.kind}


@dataclass(frozen=True)
class Structure:
    """Switching structure. ``signs[j]`` (n,) is the torque sign vector on phase j, ``durations``
    (J,) their lengths (s); ``bang_bang`` False if an interior arc was found (``message`` says
    where, ``arcs`` lists them)."""

    signs: np.ndarray
    durations: np.ndarray
    bang_bang: bool
    message: str = ""
    arcs: tuple[InteriorArc, ...] = ()

    def joint_switch_times(self) -> list[list[float]]:
        """Per joint, the instants where its torque changes sign."""
        t = np.concatenate([[0.0], np.cumsum(self.durations)])
        out = []
        for i in range(self.signs.shape[1]):
            s = self.signs[:, i]
            out.append([float(t[j + 1]) for j in range(len(s) - 1) if s[j + 1] != s[j]])
        return out


@dataclass(frozen=True)
class Refined:
    """Exact bang-bang optimum: ``structure`` with refined durations, its final-state residual
    (RK6 shooting, inf-norm relative to the state scale), iterations, wall time."""

    structure: Structure
    T: float
    residual: float
    iterations: int
    status: str
    wall_time: float
    success: bool
    dropped: list = field(default_factory=list)


@dataclass(frozen=True)
class MotionTask:
    """What a refinement must reach: start and goal states ``x0``, ``xf`` (2n,) = [q; qd] (rad,
    rad/s or m, m/s), torque limits ``limits`` (n,) (N m or N), the typical size of each state
    ``x_scale`` (2n,) that the end conditions are divided by, and the optional state limits:
    ``vel`` (n,) bounds |qd_i| and ``pos`` (n, 2) [lower, upper] bounds q_i (+-inf where free)."""

    x0: np.ndarray
    xf: np.ndarray
    limits: np.ndarray
    x_scale: np.ndarray
    vel: np.ndarray | None = None
    pos: np.ndarray | None = None

    @classmethod
    def of(cls, x0, xf, limits, x_scale=None, vel=None, pos=None) -> "MotionTask":
        """The task with every array as float; ``x_scale`` None means ones (absolute tolerances)."""
        x0 = np.asarray(x0, float)
        return cls(x0, np.asarray(xf, float), np.asarray(limits, float),
                   np.ones(len(x0)) if x_scale is None else np.asarray(x_scale, float),
                   None if vel is None else np.asarray(vel, float), None if pos is None else np.asarray(pos, float))

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.limits)


@dataclass(frozen=True)
class RefineSettings:
    """How a refinement integrates and when it stops: ``steps`` RK6 steps per phase (doubled by
    :func:`rk6_steps` for long phases, until a step is below ``max_step`` s), the tolerance
    ``tol`` of the end conditions divided by ``x_scale`` (2n,), the typical size of each state
    (None: ones, so absolute), the iteration budget ``max_iter`` of the optimiser (SLSQP iterations
    summed over its restarts and presolves, or IPOPT's ``max_iter``; None: the method's own cap) and
    the hang guard ``max_wall_time`` (s): past it the refinement raises util.wall.OutOfWallTime,
    it never returns an answer cut short by the clock."""

    steps: int
    tol: float
    max_step: float = 2.5e-3
    x_scale: np.ndarray | None = None
    max_wall_time: float = 600.0
    max_iter: int | None = None


def rk6_steps(durations, steps: int, max_step: float) -> list[int]:
    """RK6 steps per phase: ``steps``, doubled until the step is below ``max_step`` (at most 64x):
    single shooting through a long phase of an unstable plant amplifies the local error, so long
    phases get proportionally more steps."""
    out = []
    for d in durations:
        m = steps
        while d / m > max_step and m < 64 * steps:
            m *= 2
        out.append(m)
    return out


def merge_phases(rows: np.ndarray, durations: np.ndarray, rel: float) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """(rows, durations, dropped): phases shorter than ``rel`` x the total removed (their indices
    in ``dropped``), equal neighbouring rows (sign or mode vectors) merged."""
    keep = durations > rel * max(float(durations.sum()), 1e-300)
    sg, du = rows[keep], durations[keep]
    if len(du) == 0:  # every phase collapsed, or the durations are not finite (a diverged solve): none left
        return rows[:0], durations[:0], list(range(len(durations)))
    ms, md = [sg[0]], [du[0]]
    for s_, d_ in zip(sg[1:], du[1:]):
        if np.array_equal(s_, ms[-1]):
            md[-1] += d_
        else:
            ms.append(s_)
            md.append(d_)
    return np.array(ms), np.array(md), [int(j) for j in np.where(~keep)[0]]
