"""Stage ``optimal``: the time-optimal, torque-limited motion (pipeline.optimal.solve), as a plan
with its answers, tables and a verdict; the shortest admissible cubic beside it.

TOPP-RA / ruckig baselines are the next stage (stages/baselines.py).
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.optimal.cubic import cubic_dense
from pipeline.optimal.solve import OptimalFailed, OptimalSolution, TimeOptimal, pattern, plan_of, verdict
from pipeline.sim.trajectory import from_dense
from pipeline.stages.optimal_state import has_state_limits, run_state_limited
from pipeline.stages.result import OptimalResult, StageResult
from pipeline.util.jsonify import per_joint


def _switch_answers(n: int, per_joint_times) -> dict:
    if n == 1:
        return {"switch_times": per_joint_times[0]}
    return {f"switch_times_q{i + 1}": ts for i, ts in enumerate(per_joint_times)}


def _multistart_table(starts: list[dict]) -> tuple[list[str], list[list]]:
    return (["initial guess", "IPOPT status", "iterations", "T direct [s]", "structure", "T refined [s]", "note"],
            [[r["guess"], r["status"], r.get("iterations", "-"), r.get("T_direct"), r.get("pattern", "-"),
              r.get("T_refined") or "-", r.get("note", "")] for r in starts])


def _multistart_summary(starts: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in ("direct", "structure", "refined", "wall_time_s")} for r in starts]


PMP_METHOD = ("Pontryagin's minimum principle for min T s.t. |Q_i| <= Qmax_i: the costate lambda(t) = "
              "Phi(t, T)^T mu integrated backwards (CVODES) along the refined schedule, mu from the switch "
              "and H(T) = 0 conditions; checked: phi_i = B_i^T lambda vanishes at every switch of joint i, "
              "Q_i = -Qmax_i sign(phi_i) on the test grid, H = 0 along the motion, no sign change of phi_i "
              "without a switch (missed pulse) and none of a switch without one, goal reached")


def certificate(sol: OptimalSolution) -> dict:
    """Which necessary conditions of optimality were checked, whether they hold, and their residuals."""
    c, pmp = sol.candidate, sol.pmp
    if sol.refined is None:
        return {"verified": False, "method": "none: a direct-grid solution has no switching structure to check",
                "residuals": {"final_state_scaled": c.miss}}
    if pmp is None:
        return {"verified": False, "method": "not checked (config optimal.pmp_check is false)",
                "residuals": {"final_state_scaled": c.miss}}
    return {"verified": bool(pmp.ok), "method": PMP_METHOD.replace("(CVODES)", f"({pmp.integrator})"),
            "residuals": {"switching_function_at_switches": pmp.residual_switch,
                          "hamiltonian_max_abs": pmp.hamiltonian_max_dev,
                          "sign_agreement": pmp.sign_agreement, "missed_switches": len(pmp.missed_switches),
                          "extra_switches": len(pmp.extra_switches), "final_state_scaled": c.miss,
                          "condition_number": pmp.condition_number}}


def _summary(sol: OptimalSolution, cfg, sim) -> dict:
    c, refined, direct, pmp = sol.candidate, sol.refined, sol.direct, sol.pmp
    return {
        "method": c.method, "T_star": c.T, "bang_bang": refined is not None,
        "switch_times_defined": refined is not None, "verdict": verdict(sol), "certificate": certificate(sol),
        "structure_message": sol.structure.message,
        "pattern": pattern(refined.structure.signs) if refined is not None else None,
        "direct": {"T": direct.T, "grid": cfg.grid, "rk4_substeps": cfg.rk_steps, "iterations": direct.iterations,
                   "status": direct.status, "switch_times_estimate": sol.structure.joint_switch_times()},
        "multistart": _multistart_summary(sol.starts),
        "local_optima": [{"pattern": p, "T": t} for p, t in sol.local_optima],
        "phases": None if refined is None else {"signs": refined.structure.signs.tolist(),
                                                "durations": refined.structure.durations.tolist()},
        "refined": None if refined is None else {
            "T": refined.T, "iterations": refined.iterations, "status": refined.status,
            "rk6_steps": cfg.refine_steps, "shooting_residual": refined.residual,
            "T_direct_minus_refined": direct.T - refined.T},
        "verification": {"method": f"{sim.backend} integration rtol={cfg.verify_rtol:g}, restarted at each switch",
                         "final_state_residual_inf": float(np.max(np.abs(c.residual))),
                         "final_state_residual_scaled": c.miss},
        "pmp": None if pmp is None else {
            "ok": pmp.ok, "message": pmp.message, "residual_switch": pmp.residual_switch,
            "hamiltonian_max_dev": pmp.hamiltonian_max_dev, "sign_agreement": pmp.sign_agreement,
            "missed_switches": pmp.missed_switches, "extra_switches": pmp.extra_switches,
            "costate_final": pmp.costate_final, "condition_number": pmp.condition_number},
        "plan_peak_torque": per_joint(np.max(np.abs(c.trajectory.Q), axis=0)),
    }


def _timing(sol: OptimalSolution) -> dict:
    """Wall times of the steps and solves (timing.json, never summary.json)."""
    out = {"steps_s": dict(sol.clock), "direct_s": sol.direct.wall_time,
           "multistart_s": [r.get("wall_time_s") for r in sol.starts]}
    if sol.refined is not None:
        out["refine_s"] = sol.refined.wall_time
    return out


def run(problem, inputs: dict, config, progress=None) -> StageResult:
    """``progress(line)``, if given, hears each step (start k of n, refinement, checks)."""
    tic = time.perf_counter()
    spec, cfg, sim = problem.spec.stages.optimal, config.optimal, config.simulate
    robot, n = problem.robot, problem.robot.nq
    limits = problem.limits * (1.0 - spec.torque_margin) if spec.torque_margin else problem.limits
    if has_state_limits(problem):
        return run_state_limited(problem, limits, config, progress, tic)
    solver = TimeOptimal(robot, limits, problem.x0, problem.xf, cfg, sim, cubic=spec.cubic, progress=progress)
    try:
        sol = solver.solve(problem.q0, problem.qf)
    except OptimalFailed as exc:
        tables = {"multi-start": _multistart_table(exc.starts)} if exc.starts else {}
        summary = {"multistart": _multistart_summary(exc.starts)} if exc.starts else {}
        return OptimalResult("optimal", "failed", str(exc), time.perf_counter() - tic, summary=summary, tables=tables)
    c, notes = sol.candidate, list(sol.notes)
    answers = {"T_star": c.T, **_switch_answers(n, c.switches)}
    summary = _summary(sol, cfg, sim)
    trajectories = {"plan": c.trajectory}
    if isinstance(sol.cubic_T, float):
        Tc = sol.cubic_T
        trajectories["cubic"] = from_dense(robot, [0.0, Tc], cubic_dense(problem.q0, problem.qf, Tc), sim.samples,
                                           "cubic (shortest within limits)")
        solver.lap("cubic")
        answers["cubic_min_time"] = Tc
        summary["cubic"] = {"T": Tc, "ratio_to_T_star": Tc / c.T}
    elif sol.cubic_T is not None:
        notes.append(f"cubic: {sol.cubic_T}")
    status = "ok"
    if sol.pmp is not None and not sol.pmp.ok:
        notes.append(f"maximum-principle check not passed: {sol.pmp.message}")
        status = "warning"
    if sol.refined is None:
        status = "warning"  # a grid solution: no exact switch times
    rows = [[robot.joint_names[i], ", ".join(f"{t:.10f}" for t in c.switches[i]) or "none",
             ", ".join(f"{t:.6f}" for t in sol.structure.joint_switch_times()[i]) or "none"] for i in range(n)]
    tables = {"switching": (["joint", "switch times (refined) [s]", f"direct estimate, N={cfg.grid} [s]"], rows),
              "multi-start": _multistart_table(sol.starts)}
    plan = plan_of(sol)
    if spec.torque_margin:
        summary["torque_margin"] = {"margin": spec.torque_margin, "planning_limits": per_joint(limits)}
    summary["timing"] = _timing(sol)
    return OptimalResult("optimal", status, "; ".join(notes), time.perf_counter() - tic, answers, summary, tables,
                         trajectories, plan=plan, direct=sol.direct, structure=sol.structure, refined=sol.refined,
                         pmp=sol.pmp)
