"""Planning with a torque margin: the trade-off between the plan's duration and tracking.

For each margin m the time-optimal plan is re-solved with (1 - m) x limits and tracked by one
controller of the track stage, which keeps the FULL limits (its saturation, or the QP's bounds).
Reported per margin: T, the final errors, the peak torque, the time at the limits and how the
plan was solved. Part of the track stage (``stages.optimal.margin_tradeoff``).

The re-solve is a continuation: the previous margin's bang-bang optimum (the optimal stage's to
begin with), its durations stretched by sqrt((1 - m_prev) / (1 - m)) (exact for a free inertia,
T ~ 1 / sqrt(U)), refined with the new limits and accepted only if Pontryagin's check verifies it
(TimeOptimal.continued). Where it does not (the structure changed, a state-limited or a direct
plan), the full multi-start of the optimal stage runs. Measured on exercise 8: the same T as the
multi-start to 1e-12 (tests/test_margin.py) at ~1/20 of its cost.
"""

from __future__ import annotations

import numpy as np

from pipeline.optimal.records import OptimalTask
from pipeline.optimal.solve import TimeOptimal, plan_of
from pipeline.optimal.state_limited import StateLimitedOptimal
from pipeline.optimal.structure import Structure
from pipeline.sim.plan import Plan
from pipeline.sim.runs import final_errors
from pipeline.sim.tracking import Tracking, track_controller
from pipeline.sim.trajectory import TorqueSchedule, Trajectory
from pipeline.util.jsonify import per_joint


def time_at_limit(traj: Trajectory, limits: np.ndarray | None) -> list | float | None:
    """Time (s) each joint's torque spends at or over its limit (sampled), per joint; None without limits."""
    if limits is None:
        return None
    sat = np.abs(traj.Q) >= limits[None, :] * (1 - 1e-9)
    dt = np.gradient(traj.t)
    return per_joint([float(np.sum(dt[sat[:, i]])) for i in range(traj.n)])


def tradeoff(problem, config, plant, x0: np.ndarray, stage_plan=None) -> tuple[dict, tuple[list, list]]:
    """Summary per margin and the report table: the controller runs on ``plant`` from ``x0`` (the
    track stage's initial state) through the track stage's own kernel (sim.tracking.track_controller).
    ``stage_plan``: the optimal stage's plan when it was solved with the full limits; margin 0
    is then that plan, not a second solve of the same problem."""

    spec = problem.spec.stages.optimal.margin_tradeoff
    by_name = {c.name: c for c in problem.spec.stages.track.controllers}
    if spec.controller not in by_name:
        raise ValueError(f"margin_tradeoff.controller {spec.controller!r} is not a track controller "
                         f"({', '.join(by_name)})")
    c, robot, limits = by_name[spec.controller], problem.robot, problem.limits
    setup = Tracking(config.simulate, limits, problem.velocity_limits)
    out, rows = [], []
    base = None if stage_plan is None else (stage_plan, 1.0)  # (plan, its limits / the full limits)
    for m in spec.margins:
        if m == 0 and stage_plan is not None:
            plan, how = stage_plan, "the optimal stage's plan"
        else:
            scaled = limits * (1.0 - m) if m else limits
            plan, how = (None if base is None else _continued(problem, config, scaled, *base, 1.0 - m)), "continuation"
            if plan is None:
                plan, how = _plan(problem, config, scaled), "multi-start"
        base = (plan, 1.0 - m)
        run = track_controller(plant, robot, plan, c, x0, setup, label=f"{c.name}, margin {m:g}")
        traj = run.trajectory
        assert traj is not None  # a single run keeps its trajectory
        errs = final_errors(traj, plan.trajectory, plant, robot)
        # the kernel's peak skips refining a peak already at the clip (exact: a clipped torque never exceeds it)
        entry = {"margin": m, "T": plan.T, **errs, "peak_torque": per_joint(run.peak_torque),
                 "time_at_limit_s": time_at_limit(traj, limits), "solved_by": how}
        out.append(entry)
        rows.append([f"{m:g}", f"{plan.T:.10f}", _fmt(errs["final_error_q"]), _fmt(errs["final_error_qd"]),
                     _fmt(entry["peak_torque"]), _fmt(entry["time_at_limit_s"]), how])
    head = ["margin", "T [s]", f"e(T) {c.name}", f"ed(T) {c.name}", "peak |Q|", "time at the limit [s]", "plan solved by"]
    return {"controller": c.name, "rows": out}, (head, rows)


def _plan(problem, config, limits) -> Plan:
    """The time-optimal plan with these torque limits (and the robot's state limits, as the stage plans)."""
    vel, pos = problem.velocity_limits, problem.position_limits
    if problem.spec.stages.optimal.state_limits and (vel is not None or pos is not None):
        task = OptimalTask(problem.robot, limits, problem.x0, problem.xf, vel, pos)
        return StateLimitedOptimal(task, config.optimal, config.simulate).solve().plan()
    return plan_of(TimeOptimal(problem.robot, limits, problem.x0, problem.xf, config.optimal, config.simulate,
                               cubic=False).solve(problem.q0, problem.qf))


def _continued(problem, config, limits, base: Plan, base_factor: float, factor: float) -> Plan | None:
    """The plan for ``limits`` (= factor x the full limits) continued from ``base``, a plan for
    base_factor x the full limits; None unless ``base`` is a verified bang-bang plan and
    TimeOptimal.continued accepts the result."""
    vel, pos = problem.velocity_limits, problem.position_limits
    if problem.spec.stages.optimal.state_limits and (vel is not None or pos is not None):
        return None  # state-limited plans have arcs on a limit, not a torque sign pattern
    if not any(base.switch_times) or base.verdict is None or not base.verdict.verified or not isinstance(base.schedule, TorqueSchedule):
        return None
    sched = base.schedule
    guess = Structure(np.sign(sched.values), np.diff(sched.breaks) * np.sqrt(base_factor / factor), True)
    sol = TimeOptimal(problem.robot, limits, problem.x0, problem.xf, config.optimal, config.simulate,
                      cubic=False).continued(guess)
    return None if sol is None else plan_of(sol)


def _fmt(v) -> str:
    return ", ".join(f"{x:.4e}" for x in np.atleast_1d(v))
