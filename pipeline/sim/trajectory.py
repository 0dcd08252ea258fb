"""One trajectory type shared by all stages, and the piecewise-constant torque schedule.

Arrays are time-major: ``t`` has shape (N,), ``q, qd, qdd, Q`` have shape (N, n). Units are SI
(rad, rad/s, rad/s^2, N m for revolute joints; m, m/s, m/s^2, N for prismatic ones).
At a break (a switch instant) the sample time appears twice, once with the values just before
and once just after, so plots and peak searches see the discontinuity of Q and qdd exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class TorqueSchedule:
    """Piecewise-constant torques: ``values[k]`` (shape (n,)) on ``[breaks[k], breaks[k+1])``.

    ``breaks`` has shape (K+1,) with breaks[0] = 0 and breaks[-1] = T; ``values`` (K, n).
    """

    breaks: np.ndarray
    values: np.ndarray

    @property
    def T(self) -> float:
        return float(self.breaks[-1])

    def piece(self, t: float) -> int:
        k = int(np.searchsorted(self.breaks, t, side="right") - 1)
        return min(max(k, 0), len(self.values) - 1)

    def __call__(self, t: float, piece: int | None = None) -> np.ndarray:
        return self.values[self.piece(t) if piece is None else piece]


@dataclass(frozen=True)
class Trajectory:
    """Sampled motion, optionally with an exact dense evaluator.

    Attributes
    ----------
    t : (N,) s
    q, qd, qdd : (N, n) joint positions, velocities, accelerations
    Q : (N, n) joint torques/forces
    breaks : (K+1,) instants that split the motion into smooth pieces (0 ... T)
    dense : callable ``(t, piece) -> (q, qd, qdd)`` exact to integrator tolerance, or None
    label : str, what this is ("plan", "open loop", "ctc" ...)
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    Q: np.ndarray
    breaks: np.ndarray
    dense: Callable | None = field(default=None, repr=False, compare=False)
    label: str = ""
    ee: np.ndarray | None = None  # (N, 2) end-effector path, if the robot has one
    torque_at: Callable | None = field(default=None, repr=False, compare=False)  # (t, piece) -> Q (n,)
    # (lo, hi, m, piece) -> Q at linspace(lo, hi, m), (m, n): the batched form of torque_at
    torque_span: Callable | None = field(default=None, repr=False, compare=False)
    # (lo, hi, m, piece) -> (q, qd, qdd, Q) at linspace(lo, hi, m), each (m, n): batched dense output
    span: Callable | None = field(default=None, repr=False, compare=False)

    @property
    def T(self) -> float:
        return float(self.breaks[-1])

    @property
    def n(self) -> int:
        return self.q.shape[1]

    def final(self) -> tuple[np.ndarray, np.ndarray]:
        return self.q[-1], self.qd[-1]

    def piece(self, t: float) -> int:
        k = int(np.searchsorted(self.breaks, t, side="right") - 1)
        return min(max(k, 0), len(self.breaks) - 2)

    def at(self, t: float, piece: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at time t; ``piece`` picks the side of a break."""
        if self.dense is None:
            raise ValueError(f"trajectory {self.label!r} has no dense output")
        return self.dense(t, self.piece(t) if piece is None else piece)


def sample_times(breaks: np.ndarray, samples: int) -> list[np.ndarray]:
    """Sample instants per piece, proportional to its length, both ends included."""
    T = breaks[-1] - breaks[0]
    out = []
    for a, b in zip(breaks[:-1], breaks[1:]):
        k = max(3, int(round(samples * (b - a) / T)) + 1)
        out.append(np.linspace(a, b, k))
    return out


def peak_abs_torque(traj: Trajectory, bound=None) -> np.ndarray:
    """max_t |Q_i(t)| per joint, shape (n,): the sampled maximum, refined between its neighbouring
    samples with the exact torque evaluator when the trajectory has one (a maximum inside a
    piece would otherwise be under-estimated by ~ h^2 |Q''| / 8).

    ``bound`` (n,): limits the run's torque never exceeds, exactly (a saturated law clips to
    them); a joint whose sampled peak already reaches its bound is not refined, since the
    refinement could only return the same value (so the answer is the same to the bit, with
    8 integrations fewer per joint)."""
    from pipeline.util.numerics import zoom_argmax

    peaks = np.max(np.abs(traj.Q), axis=0)
    if traj.torque_at is None:
        return peaks
    for i in range(traj.n):
        if bound is not None and peaks[i] >= bound[i]:
            continue
        k = int(np.argmax(np.abs(traj.Q[:, i])))
        lo, hi = traj.t[max(k - 1, 0)], traj.t[min(k + 1, len(traj.t) - 1)]
        piece = traj.piece(traj.t[k])
        a, b = traj.breaks[piece], traj.breaks[piece + 1]
        lo, hi = max(lo, a), min(hi, b)
        if hi - lo <= 0:
            continue
        span, at = traj.torque_span, traj.torque_at
        if span is not None:  # zoom_argmax asks for equally spaced instants
            f = lambda ts: np.abs(span(ts[0], ts[-1], len(ts), piece)[:, i])  # noqa: E731
        else:
            f = lambda ts: [abs(at(t, piece)[i]) for t in ts]  # noqa: E731
        peaks[i] = max(peaks[i], zoom_argmax(f, lo, hi, samples=21, zooms=3)[1])
    return peaks


def from_dense(robot, breaks, dense, samples: int, label: str) -> Trajectory:
    """Sample a known motion ``dense(t, piece) -> (q, qd, qdd)`` on its pieces (through
    ``dense.many(ts, piece)`` if it has one), with the torques of the nominal inverse dynamics
    (15.33) and the end-effector path."""
    ts, qs, qds, qdds = [], [], [], []
    for k, tt in enumerate(sample_times(np.asarray(breaks, float), samples)):
        if hasattr(dense, "many"):  # a vectorised evaluator of the same motion
            q, qd, qdd = dense.many(tt, k)
            ts += list(tt)
            qs += list(q)
            qds += list(qd)
            qdds += list(qdd)
            continue
        for t in tt:
            q, qd, qdd = dense(t, k)
            ts.append(t)
            qs.append(q)
            qds.append(qd)
            qdds.append(qdd)
    q, qd, qdd = np.array(qs), np.array(qds), np.array(qdds)
    N = len(ts)
    Q = np.array(robot.mapped("id", N)(q.T, qd.T, qdd.T)).T
    ee = np.array(robot.mapped("ee", N)(q.T)).T if robot.has_ee else None
    return Trajectory(np.array(ts), q, qd, qdd, Q, np.asarray(breaks, float), dense, label, ee)
