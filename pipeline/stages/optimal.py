"""Stage ``optimal``: time-optimal, torque-limited rest-to-rest motion with exact switch times.

1. direct multiple shooting with free T (pipeline.ocp) -> grid-resolution optimum;
2. bang-bang structure read off it (pipeline.bangbang.detect);
3. multi-phase shooting on the phase durations (bangbang.refine) -> exact T* and switches;
   if the structure is not bang-bang (an interior arc), the direct solution is kept and the
   report says so instead of forcing a wrong structure;
4. the plan: the nominal model integrated under the resulting torque schedule (DOP853, restarting
   at every switch), whose final state is checked against the goal (independent of the Runge-Kutta schemes used
   in 1-3);
5. the shortest admissible cubic, for comparison.
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.bangbang import detect, refine
from pipeline.cubic import cubic_min_time, cubic_states
from pipeline.errors import SolverError
from pipeline.ocp import solve_direct
from pipeline.results import StageResult, failed, per_joint
from pipeline.simulate import OpenLoop, simulate
from pipeline.trajectory import TorqueSchedule, Trajectory


def _switch_answers(n, per_joint_times) -> dict:
    if n == 1:
        return {"switch_times": per_joint_times[0]}
    return {f"switch_times_q{i + 1}": ts for i, ts in enumerate(per_joint_times)}


def run(problem, inputs: dict, config) -> StageResult:
    tic = time.perf_counter()
    spec = problem.spec.stages.optimal
    cfg = config.optimal
    robot, limits, x0, xf, n = problem.robot, problem.limits, problem.x0, problem.xf, problem.robot.nq
    try:
        direct = solve_direct(robot, x0, xf, limits, N=cfg.grid, M=cfg.rk_steps, tol=cfg.ipopt_tol,
                              max_iter=cfg.max_iter)
    except SolverError as exc:
        return failed("optimal", str(exc), time.perf_counter() - tic)
    if not direct.success:
        return failed("optimal", f"direct OCP did not converge: IPOPT {direct.status} after "
                                 f"{direct.iterations} iterations", time.perf_counter() - tic)
    structure = detect(direct, limits, sat_tol=cfg.saturation_tol, max_transition=cfg.max_transition)
    notes, refined = [], None
    if structure.bang_bang and cfg.refine:
        refined = refine(robot, x0, xf, limits, structure, steps=cfg.refine_steps, tol=cfg.refine_tol)
        if not refined.success:
            notes.append(f"refinement failed (IPOPT {refined.status}, residual {refined.residual:.2e}); "
                         "kept the direct solution")
            refined = None
    elif not structure.bang_bang:
        notes.append(f"not bang-bang: {structure.message}; kept the direct (grid) solution")

    if refined is not None:
        final = refined.structure
        breaks = np.concatenate([[0.0], np.cumsum(final.durations)])
        schedule = TorqueSchedule(breaks, final.signs * limits[None, :])
        T_star, switches, method = refined.T, final.joint_switch_times(), "multi-phase shooting"
    else:
        schedule = TorqueSchedule(direct.t, direct.U)
        T_star, method = direct.T, f"direct, N={cfg.grid}"
        switches = structure.joint_switch_times() if structure.bang_bang else [[] for _ in range(n)]

    sim = config.simulate
    plan = simulate(robot, x0, schedule.breaks, OpenLoop(schedule), rtol=cfg.verify_rtol, atol=sim.atol * 1e-2,
                    method="DOP853", samples=sim.samples, label="plan (time-optimal)")
    residual = np.concatenate(plan.final()) - xf

    answers = {"T_star": T_star, **_switch_answers(n, switches)}
    summary = {
        "method": method,
        "T_star": T_star,
        "direct": {"T": direct.T, "grid": cfg.grid, "rk_substeps": cfg.rk_steps, "iterations": direct.iterations,
                   "status": direct.status, "wall_time_s": direct.wall_time,
                   "switch_times_estimate": structure.joint_switch_times()},
        "bang_bang": structure.bang_bang,
        "structure_message": structure.message,
        "phases": None if refined is None else {"signs": refined.structure.signs.tolist(),
                                                "durations": refined.structure.durations.tolist()},
        "refined": None if refined is None else {
            "T": refined.T, "iterations": refined.iterations, "status": refined.status,
            "wall_time_s": refined.wall_time, "rk6_steps": cfg.refine_steps, "shooting_residual": refined.residual,
            "T_direct_minus_refined": direct.T - refined.T},
        "verification": {"method": f"DOP853 rtol={cfg.verify_rtol:g}, restarted at each switch",
                         "final_state_residual_inf": float(np.max(np.abs(residual)))},
    }
    trajectories = {"plan": plan}
    extras = {"schedule": schedule, "direct": direct, "structure": structure, "refined": refined}
    if spec.cubic:
        try:
            Tc = cubic_min_time(robot, problem.q0, problem.qf, limits, T_star)
            answers["cubic_min_time"] = Tc
            summary["cubic"] = {"T": Tc, "ratio_to_T_star": Tc / T_star}
            trajectories["cubic"] = _cubic_trajectory(robot, problem.q0, problem.qf, Tc, sim.samples)
        except SolverError as exc:
            notes.append(f"cubic: {exc}")
    rows = [[robot.joint_names[i], ", ".join(f"{t:.10f}" for t in switches[i]) or "none",
             ", ".join(f"{t:.6f}" for t in structure.joint_switch_times()[i]) or "none"] for i in range(n)]
    tables = {"switching": (["joint", "switch times (refined) [s]", "direct estimate [s]"], rows)}
    per_joint_peak = np.max(np.abs(plan.Q), axis=0)
    summary["plan_peak_torque"] = per_joint(per_joint_peak)
    return StageResult("optimal", "ok", "; ".join(notes), time.perf_counter() - tic, answers, summary,
                       tables, trajectories, extras)


def _cubic_trajectory(robot, q0, qf, T, samples) -> Trajectory:
    t = np.linspace(0, T, samples)
    q, qd, qdd = cubic_states(q0, qf, T, t / T)
    Q = np.array(robot.fn.id.map(samples)(q.T, qd.T, qdd.T)).T
    ee = np.array(robot.fn.ee.map(samples)(q.T)).T if robot.has_ee else None
    return Trajectory(t, q, qd, qdd, Q, np.array([0.0, T]), None, "cubic (shortest within limits)", ee)
