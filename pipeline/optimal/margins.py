"""Planning with a torque margin: the trade-off between the plan's duration and tracking.

For each margin m the time-optimal plan is re-solved with (1 - m) x limits (TimeOptimal, as the
optimal stage does) and tracked by one controller of the track stage, which keeps the FULL limits
(its saturation, or the QP's bounds). Reported per margin: T, the final errors, the peak torque
and the time at the limits. Part of the track stage (``stages.optimal.margin_tradeoff``).
"""

from __future__ import annotations

import numpy as np

from pipeline.control.laws import gains_for, velocity_rows
from pipeline.optimal.solve import TimeOptimal, plan_of
from pipeline.optimal.state_limited import StateLimitedOptimal
from pipeline.sim.plan import Plan
from pipeline.sim.runs import final_errors, run_law
from pipeline.sim.trajectory import Trajectory, peak_abs_torque
from pipeline.util.jsonify import per_joint


def time_at_limit(traj: Trajectory, limits: np.ndarray | None) -> list | float | None:
    """Time (s) each joint's torque spends at or over its limit (sampled), per joint; None without limits."""
    if limits is None:
        return None
    sat = np.abs(traj.Q) >= limits[None, :] * (1 - 1e-9)
    dt = np.gradient(traj.t)
    return per_joint([float(np.sum(dt[sat[:, i]])) for i in range(traj.n)])


def tradeoff(problem, config, plant, x0: np.ndarray, digital_of, stage_plan=None) -> tuple[dict, tuple[list, list]]:
    """Summary per margin and the report table; ``digital_of(c)`` gives a controller's sampling.
    ``stage_plan``: the optimal stage's plan when it was solved with the full limits; margin 0
    is then that plan, not a second solve of the same problem."""

    spec = problem.spec.stages.optimal.margin_tradeoff
    by_name = {c.name: c for c in problem.spec.stages.track.controllers}
    if spec.controller not in by_name:
        raise ValueError(f"margin_tradeoff.controller {spec.controller!r} is not a track controller "
                         f"({', '.join(by_name)})")
    c, robot, limits, n = by_name[spec.controller], problem.robot, problem.limits, problem.robot.nq
    gains = gains_for(c, n)
    out, rows = [], []
    for m in spec.margins:
        if m == 0 and stage_plan is not None:
            plan = stage_plan
        else:
            plan = _plan(problem, config, limits * (1.0 - m) if m else limits)
        traj = run_law(plant, robot, plan, law=c.law, x0=x0, sim=config.simulate, label=f"{c.name}, margin {m:g}",
                       gains=gains, limits=limits, saturate=c.saturate, digital=digital_of(c),
                       **velocity_rows(c, problem.velocity_limits))
        errs = final_errors(traj, plan.trajectory, plant, robot)
        entry = {"margin": m, "T": plan.T, **errs, "peak_torque": per_joint(peak_abs_torque(traj)),
                 "time_at_limit_s": time_at_limit(traj, limits)}
        out.append(entry)
        rows.append([f"{m:g}", f"{plan.T:.10f}", _fmt(errs["final_error_q"]), _fmt(errs["final_error_qd"]),
                     _fmt(entry["peak_torque"]), _fmt(entry["time_at_limit_s"])])
    head = ["margin", "T [s]", f"e(T) {c.name}", f"ed(T) {c.name}", "peak |Q|", "time at the limit [s]"]
    return {"controller": c.name, "rows": out}, (head, rows)


def _plan(problem, config, limits) -> Plan:
    """The time-optimal plan with these torque limits (and the robot's state limits, as the stage plans)."""
    vel, pos = problem.velocity_limits, problem.position_limits
    if problem.spec.stages.optimal.state_limits and (vel is not None or pos is not None):
        return StateLimitedOptimal(problem.robot, limits, problem.x0, problem.xf, vel, pos, config.optimal,
                                   config.simulate).solve().plan()
    return plan_of(TimeOptimal(problem.robot, limits, problem.x0, problem.xf, config.optimal, config.simulate,
                               cubic=False).solve(problem.q0, problem.qf))


def _fmt(v) -> str:
    return ", ".join(f"{x:.4e}" for x in np.atleast_1d(v))
