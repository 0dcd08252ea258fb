"""Stage ``optimal`` when the robot has velocity or position limits (pipeline.optimal.state_limited):
the plan within every limit, its arcs per joint, and its certificate."""

from __future__ import annotations

import time
from typing import Literal

import numpy as np

from pipeline.optimal.arcs import LABELS
from pipeline.optimal.solve import OptimalFailed
from pipeline.optimal.state_limited import StateLimitedOptimal, StateLimitedSolution
from pipeline.stages.result import OptimalResult, StageResult
from pipeline.util.jsonify import per_joint

CERTIFICATE_METHOD = ("KKT conditions of the multi-phase problem min sum(tau) s.t. goal, arc entry conditions "
                      "and limits at the phase boundaries (multipliers fitted by bounded least squares at the SLSQP "
                      "solution, inequality multipliers >= 0), every limit along the CVODES plan (junction instants included), "
                      "and the gap to the finer direct solution within its grid-error estimate")


def has_state_limits(problem) -> bool:
    """The optimal stage plans within velocity / position limits (robot keys, URDF defaults)."""
    return bool(problem.spec.stages.optimal.state_limits) and (
        problem.velocity_limits is not None or problem.position_limits is not None)


def solve_state_limited(problem, limits, config, progress=None) -> StateLimitedSolution:
    return StateLimitedOptimal(problem.robot, limits, problem.x0, problem.xf, problem.velocity_limits,
                               problem.position_limits, config.optimal, config.simulate, progress=progress).solve()


def _arc_rows(sol: StateLimitedSolution, names) -> list[list]:
    st = sol.refined.structure if sol.refined is not None else sol.structure
    rows = []
    for i, seq in enumerate(st.arcs()):
        rows.append([names[i], " | ".join(f"{lab} [{a:.10f}, {b:.10f}]" for lab, a, b in seq)])
    return rows


def _summary(sol: StateLimitedSolution, cfg) -> dict:
    c, rf = sol.candidate, sol.refined
    st = rf.structure if rf is not None else sol.structure
    return {
        "method": c.method, "T_star": c.T, "bang_bang": False, "switch_times_defined": rf is not None,
        "verdict": sol.verdict, "state_limits": True,
        "certificate": {"verified": bool(sol.certificate["verified"]), "method": CERTIFICATE_METHOD,
                        "residuals": {k: v for k, v in sol.certificate.items() if k != "verified"}},
        "structure_message": sol.structure.message, "pattern": st.pattern(),
        "arcs": [[{"arc": lab, "start": a, "end": b} for lab, a, b in seq] for seq in st.arcs()],
        "direct": {"T": sol.fine.T, "grid": len(sol.fine.U), "T_coarse": sol.coarse.T, "grid_coarse": len(sol.coarse.U),
                   "status": sol.fine.status, "iterations": sol.fine.iterations,
                   "junction_times_estimate": sol.structure.junction_times()},
        "local_optima": [],
        "multistart": [{k: v for k, v in r.items() if k not in ("direct", "wall_time_s")} for r in sol.starts],
        "phases": None if rf is None else {"modes": rf.structure.modes.tolist(),
                                           "mode_codes": {str(k): v for k, v in LABELS.items()},
                                           "durations": rf.structure.durations.tolist()},
        "refined": None if rf is None else {"T": rf.T, "iterations": rf.iterations, "status": rf.status,
                                            "residual": rf.residual, "kkt_residual": rf.kkt_residual,
                                            "T_direct_minus_refined": sol.fine.T - rf.T},
        "verification": {"method": f"casadi (CVODES) integration rtol={cfg.verify_rtol:g}, restarted at each junction",
                         "final_state_residual_inf": float(np.max(np.abs(c.residual))),
                         "final_state_residual_scaled": c.miss},
        "plan_peak_torque": per_joint(np.max(np.abs(c.trajectory.Q), axis=0)),
        "plan_peak_speed": per_joint(np.max(np.abs(c.trajectory.qd), axis=0)),
    }


def run_state_limited(problem, limits, config, progress, tic: float) -> StageResult:
    spec, robot, n = problem.spec.stages.optimal, problem.robot, problem.robot.nq
    try:
        sol = solve_state_limited(problem, limits, config, progress)
    except OptimalFailed as exc:
        return OptimalResult("optimal", "failed", str(exc), time.perf_counter() - tic)
    c, notes = sol.candidate, list(sol.notes)
    if spec.cubic:
        notes.append("cubic: not computed within velocity / position limits")
    answers: dict = {"T_star": c.T}
    if sol.refined is not None:
        times = sol.refined.structure.junction_times()
        answers.update({"junction_times": times[0]} if n == 1 else
                       {f"junction_times_q{i + 1}": ts for i, ts in enumerate(times)})
    status: Literal["ok", "warning"] = "ok" if sol.certificate["verified"] else "warning"
    if sol.refined is not None and not sol.certificate["verified"]:
        notes.append("certificate not verified: " + ", ".join(
            k for k in ("kkt_ok", "limits_ok", "goal_ok", "direct_gap_ok") if not sol.certificate.get(k, True)))
    if sol.refined is None:
        d = sol.certificate["direct"]
        notes.append(f"direct solution: T {d['T_coarse']:.8g} s (N={d['N_coarse']}) -> {d['T_fine']:.8g} s "
                     f"(N={d['N_fine']}), grid error ~ {d['grid_error_estimate']:.1e} s")
    summary = _summary(sol, config.optimal)
    if spec.torque_margin:
        summary["torque_margin"] = {"margin": spec.torque_margin, "planning_limits": per_joint(limits)}
    summary["timing"] = {"steps_s": dict(sol.clock)}
    lim = sol.certificate["limits_excess"]
    tables = {"arcs": (["joint", "arcs [s]"], _arc_rows(sol, robot.joint_names)),
              "certificate": (["check", "value"], [[f"largest excess over the {k} limit (relative)", v]
                                                   for k, v in lim.items()] +
                              [[k, sol.certificate[k]] for k in ("kkt_residual", "multiphase_residual", "direct_gap",
                                                                 "direct_gap_bound") if k in sol.certificate] +
                              [["verified", sol.certificate["verified"]]])}
    return OptimalResult("optimal", status, "; ".join(notes), time.perf_counter() - tic, answers, summary, tables,
                         {"plan": c.trajectory}, plan=sol.plan(), direct=sol.fine, structure=sol.structure,
                         refined=sol.refined)
