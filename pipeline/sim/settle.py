"""The settle window after a plan: replay and track go on for ``settle`` seconds after T.

The window is a second run through the same kernel (pipeline.sim.runs.simulate_law), from the
state the first run reached at T, on a hold plan at rest at the goal: the controllers track
(q_f, 0, 0) with the feedforward G(q_f) of the nominal model (15.37 at rest), the open-loop
replay holds the plan's final torque Q_c(T-). It runs in its own clock [0, S] and is shifted to
[T, T + S] (:func:`shifted`), so a digital controller's sample clock restarts at T and a PID
integral restarts at zero there.

Figures of a window (:func:`settle_figures`): the error at T + S against the goal, the settling
time (first instant after which max_i |e_i| stays below the band, measured from T, refined
between samples on the run's dense output) and the peak torque over the window.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from pipeline.control.settings import Law
from pipeline.sim.casadi_backend import reference_hold
from pipeline.sim.plan import Plan
from pipeline.sim.runs import simulate_law
from pipeline.sim.trajectory import TorqueSchedule, Trajectory, from_dense, peak_abs_torque
from pipeline.util.jsonify import per_joint


@dataclass(frozen=True, eq=False)
class Window:
    """A settle window: ``S`` s after the plan (0: none), holding ``q_goal`` (n,); the settling
    time is taken with ``band`` (rad or m) on max_i |q_i - q_goal_i|."""

    S: float
    q_goal: np.ndarray
    band: float

    @classmethod
    def of(cls, spec, q_goal) -> Window:
        """The window of a replay/track spec (``settle``, ``settle_band``) around the task's goal."""
        return cls(float(spec.settle), np.asarray(q_goal, float), float(spec.settle_band))


def settle_run(plant, model, plan: Plan, law: Law, x_T, window: Window, sim, label: str = "") -> Trajectory | None:
    """The run of ``law`` over ``window`` after ``plan`` from the state ``x_T`` (2n,) it reached
    at T, on [T, T + S], through the kernel of the run itself (same plant, engine, controller
    model); None when the window is off (S = 0). The open-loop replay holds the plan's final
    torque Q_c(T-); a controller holds the goal with the feedforward G(q_goal)."""
    if window.S <= 0:
        return None
    last = len(plan.trajectory.breaks) - 2
    torque = plan.schedule(plan.T, last) if law.kind == "open_loop" else None
    hold = hold_plan(model, window.q_goal, window.S, sim.samples, torque)
    run = simulate_law(plant, model, hold, law, np.asarray(x_T, float), sim, label=f"{label} (settle window)")
    return shifted(run.trajectory, plan.T)


def hold_plan(model, q_goal, S: float, samples: int, torque=None, label: str = "hold the goal") -> Plan:
    """A plan at rest at ``q_goal`` (n,) on [0, S] whose feedforward is ``torque`` (n,), default
    G(q_goal) of ``model`` (the torque that holds the goal at rest on the nominal model)."""
    q_goal = np.asarray(q_goal, float)
    zero = np.zeros_like(q_goal)
    Q = np.asarray(model.G(q_goal) if torque is None else torque, float).reshape(q_goal.shape)
    breaks = np.array([0.0, float(S)])

    def dense(t, piece):
        return q_goal, zero, zero

    traj = from_dense(model, breaks, dense, samples, label)
    traj = dataclasses.replace(traj, Q=np.tile(Q, (len(traj.t), 1)))  # the feedforward held, as the replay applies it
    return Plan(traj, TorqueSchedule(breaks, Q[None, :]), reference_hold(model, breaks, q_goal, Q), method=label)


def shifted(traj: Trajectory, T: float) -> Trajectory:
    """``traj`` of a run on [0, S] moved to [T, T + S] (samples, breaks and evaluators)."""
    def move(f):
        return None if f is None else (lambda t, piece, _f=f: _f(t - T, piece))

    span = None if traj.span is None else (lambda lo, hi, m, piece, _f=traj.span: _f(lo - T, hi - T, m, piece))
    tspan = None if traj.torque_span is None else (
        lambda lo, hi, m, piece, _f=traj.torque_span: _f(lo - T, hi - T, m, piece))
    return dataclasses.replace(traj, t=traj.t + T, breaks=traj.breaks + T, dense=move(traj.dense),
                               torque_at=move(traj.torque_at), torque_span=tspan, span=span)


def settling_time(traj: Trajectory, q_goal, band: float) -> float | None:
    """s after the window's start at which max_i |q_i - q_goal_i| falls below ``band`` for good
    (0 when it starts and stays below; None when it is not below at the window's end). The
    crossing is refined between its two samples by Brent's method on the dense output."""
    start = float(traj.t[0])
    e = np.max(np.abs(traj.q - np.asarray(q_goal, float)), axis=1)
    if e[-1] >= band:
        return None
    above = np.flatnonzero(e >= band)
    if len(above) == 0:
        return 0.0
    k = int(above[-1])
    lo, hi = float(traj.t[k]), float(traj.t[k + 1])
    if traj.dense is None or hi <= lo:
        return hi - start
    piece = traj.piece(0.5 * (lo + hi))  # two neighbouring samples lie in one piece

    def f(t):
        return float(np.max(np.abs(traj.dense(t, piece)[0] - q_goal)) - band)

    if f(lo) < 0 or f(hi) >= 0:  # the samples and the dense output disagree at round-off: keep the sample
        return hi - start
    return brentq(f, lo, hi, xtol=1e-12, rtol=1e-12) - start


def settle_figures(traj: Trajectory, window: Window, bound=None) -> dict:
    """summary.json's figures of one settle window ``traj`` (on [T, T + S]): the error at its
    end ``settled_error_q`` (q - q_goal), ``settled_error_qd``, ``settling_time`` (s from T, or
    None), ``settle_peak_torque`` (n,) (``bound``: the limits a saturated law clips to)."""
    q, qd = traj.final()
    return {"settled_error_q": per_joint(q - window.q_goal), "settled_error_qd": per_joint(qd),
            "settling_time": settling_time(traj, window.q_goal, window.band),
            "settle_peak_torque": per_joint(peak_abs_torque(traj, bound))}
