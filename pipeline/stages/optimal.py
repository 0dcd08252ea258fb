"""Stage ``optimal``: the time-optimal, torque-limited motion (pipeline.optimal.solve), as a plan
with its answers, tables and a verdict; the shortest admissible cubic beside it. Within velocity
or position limits: pipeline.optimal.state_limited, with its arcs per joint and its certificate.

TOPP-RA / ruckig baselines are the next stage (stages/baselines.py). A task whose goal is its
start at rest has T* = 0 exactly; its plan holds the pose with the holding torque G(q) for
HOLD seconds, so replay and track show whether the plant holds it too.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, Literal

import numpy as np

from pipeline.loading import LoadedProblem
from pipeline.optimal.arcs import LABELS
from pipeline.optimal.cubic import cubic_dense
from pipeline.optimal.records import OptimalTask, StartRow
from pipeline.optimal.solve import OptimalFailed, OptimalSolution, TimeOptimal, pattern, plan_of, verdict
from pipeline.optimal.state_limited import DirectGrids, StateLimitedOptimal, StateLimitedSolution
from pipeline.sim.settle import hold_plan
from pipeline.sim.trajectory import TorqueSchedule, from_dense
from pipeline.sim.verdict import Verdict, VerdictKind
from pipeline.spec.config import Config
from pipeline.stages.inputs import StageInputs
from pipeline.stages.result import OptimalResult, StageResult
from pipeline.util.jsonify import per_joint


def _switch_answers(n: int, per_joint_times) -> dict:
    if n == 1:
        return {"switch_times": per_joint_times[0]}
    return {f"switch_times_q{i + 1}": ts for i, ts in enumerate(per_joint_times)}


def _multistart_table(starts: list[StartRow]) -> tuple[list[str], list[list]]:
    return (["initial guess", "IPOPT status", "iterations", "T direct [s]", "structure", "T refined [s]", "note"],
            [[r.guess, r.status, "-" if r.iterations is None else r.iterations, r.T_direct,
              "-" if r.pattern is None else r.pattern, r.T_refined or "-", r.note or ""] for r in starts])


def _multistart_summary(starts: list[StartRow]) -> list[dict]:
    return [r.to_summary() for r in starts]


def _arc_table(arcs) -> tuple[list[str], list[list]]:
    """The report's table of interior arcs (optimal.structure.InteriorArc)."""
    return (["joint", "start [s]", "end [s]", "share of T", "kind"],
            [[a.joint, a.t0, a.t1, f"{100 * a.fraction:.3g} %", a.kind] for a in arcs])


def _verdict_entries(v: Verdict) -> dict:
    """summary.json's "verdict" (the sentence, as before) and "verdict_kind" (the enum's value)."""
    return {"verdict": str(v), "verdict_kind": v.kind.value}


def _summary(sol: OptimalSolution, cfg, sim, names) -> dict[str, Any]:
    c, refined, direct, pmp = sol.candidate, sol.refined, sol.direct, sol.pmp
    assert direct is not None and sol.certificate is not None  # always, from TimeOptimal.solve
    return {
        "method": c.method, "T_star": c.T, "bang_bang": refined is not None,
        "switch_times_defined": refined is not None, **_verdict_entries(verdict(sol)),
        "certificate": sol.certificate.to_summary(),
        "structure_message": sol.structure.message,
        "interior_arcs": [a.to_summary() for a in sol.interior_arcs],
        "secondary": None if sol.secondary is None else sol.secondary.to_summary(names),
        "pattern": pattern(refined.structure.signs) if refined is not None else None,
        "direct": {"T": direct.T, "grid": len(direct.U), "rk4_substeps": cfg.rk_steps, "iterations": direct.iterations,
                   "status": direct.status, "switch_times_estimate": sol.structure.joint_switch_times()},
        "multistart": _multistart_summary(sol.starts),
        "local_optima": [{"pattern": p, "T": t} for p, t in sol.local_optima],
        "phases": None if refined is None else {"signs": refined.structure.signs.tolist(),
                                                "durations": refined.structure.durations.tolist()},
        "refined": None if refined is None else {
            "T": refined.T, "iterations": refined.iterations, "status": refined.status,
            "rk6_steps": cfg.refine_steps, "shooting_residual": refined.residual,
            "T_direct_minus_refined": direct.T - refined.T},
        # a collocation plan is its own motion (optimal.state_limited.collocation_plan), never integrated
        "verification": {"method": (f"{sim.backend} integration rtol={cfg.verify_rtol:g}, restarted at each switch"
                                    if isinstance(c.schedule, TorqueSchedule) else
                                    "the end state of the plan's own motion (a collocation path, re-timed)"),
                         "final_state_residual_inf": float(np.max(np.abs(c.residual))),
                         "final_state_residual_scaled": c.miss},
        "pmp": None if pmp is None else {
            "ok": pmp.ok, "message": pmp.message, "residual_switch": pmp.residual_switch,
            "hamiltonian_max_dev": pmp.hamiltonian_max_dev, "sign_agreement": pmp.sign_agreement,
            "missed_switches": pmp.missed_switches, "extra_switches": pmp.extra_switches,
            "costate_final": pmp.costate_final, "condition_number": pmp.condition_number},
        "plan_peak_torque": per_joint(np.max(np.abs(c.trajectory.Q), axis=0)),
        # an unverified T: how far above the optimum it may be (optimal.solve.gap_estimate), None when verified
        "T_gap_estimate": None if sol.gap is None else sol.gap.value,
        "T_gap_estimate_method": None if sol.gap is None else sol.gap.method,
    }


def _timing(sol: OptimalSolution) -> dict:
    """Wall times of the steps and solves (timing.json, never summary.json)."""
    assert sol.direct is not None  # always, from TimeOptimal.solve
    out = {"steps_s": dict(sol.clock), "direct_s": sol.direct.wall_time,
           "multistart_s": [r.wall_time_s for r in sol.starts]}
    if sol.refined is not None:
        out["refine_s"] = sol.refined.wall_time
    return out


def run(problem: LoadedProblem, inputs: StageInputs, config: Config) -> StageResult:
    """``inputs.progress(line)`` hears each step (start k of n, refinement, checks)."""
    progress = inputs.progress
    tic = time.perf_counter()
    spec, cfg, sim = problem.spec.stages.optimal, config.optimal, config.simulate
    assert spec is not None and problem.limits is not None  # the stage runs only when asked for, with limits
    robot, n = problem.robot, problem.robot.nq
    limits = problem.limits * (1.0 - spec.torque_margin) if spec.torque_margin else problem.limits
    if start_is_goal(problem):
        return run_hold(problem, limits, config, tic)
    if has_state_limits(problem):
        return run_state_limited(problem, limits, config, progress, tic)
    solver = TimeOptimal(robot, limits, problem.x0, problem.xf, cfg, sim, cubic=spec.cubic, progress=progress)
    try:
        sol = solver.solve(problem.q0, problem.qf)
    except OptimalFailed as exc:
        tables = {"multi-start": _multistart_table(exc.starts)} if exc.starts else {}
        failed: dict[str, Any] = {"multistart": _multistart_summary(exc.starts)} if exc.starts else {}
        return OptimalResult("optimal", "failed", str(exc), time.perf_counter() - tic, summary=failed, tables=tables)
    c, notes = sol.candidate, list(sol.notes)
    answers = {"T_star": c.T, **_switch_answers(n, c.switches)}
    summary = _summary(sol, cfg, sim, robot.joint_names)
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
    status: Literal["ok", "warning"] = "ok"
    if sol.pmp is not None and not sol.pmp.ok:
        notes.append(f"maximum-principle check not passed: {sol.pmp.message}")
        status = "warning"
    if sol.refined is None:
        status = "warning"  # a grid solution: no exact switch times
    if sol.gap is not None:
        notes.append(sol.gap.sentence())
    rows = [[robot.joint_names[i], ", ".join(f"{t:.10f}" for t in c.switches[i]) or "none",
             ", ".join(f"{t:.6f}" for t in sol.structure.joint_switch_times()[i]) or "none"] for i in range(n)]
    tables = {"switching": (["joint", "switch times (refined) [s]", f"direct estimate, N={cfg.grid} [s]"], rows),
              "multi-start": _multistart_table(sol.starts)}
    if sol.interior_arcs:
        tables["interior arcs"] = _arc_table(sol.interior_arcs)
    plan = plan_of(sol)
    if spec.torque_margin:
        summary["torque_margin"] = {"margin": spec.torque_margin, "planning_limits": per_joint(limits)}
    summary["timing"] = _timing(sol)
    return OptimalResult("optimal", status, "; ".join(notes), time.perf_counter() - tic, answers, summary, tables,
                         trajectories, plan=plan, direct=sol.direct, structure=sol.structure, refined=sol.refined,
                         pmp=sol.pmp)


# ---- start = goal: nothing to move -------------------------------------------------------------
HOLD = 0.5  # s: how long the plan of a start = goal task holds the pose (replay and track run over it)


def start_is_goal(problem) -> bool:
    """The goal is the start (to 1e-12, as pipeline.loading compares them), both at rest (the
    loader refuses an equal state in motion)."""
    x0, xf = np.asarray(problem.x0, float), np.asarray(problem.xf, float)
    return bool(np.allclose(x0, xf, rtol=0, atol=1e-12) and not np.any(x0[problem.robot.nq:]))


def run_hold(problem, limits, config, tic: float) -> StageResult:
    """T* = 0: no motion is shorter than none. The plan holds q0 with G(q0) for HOLD s (the
    loader has checked |G(q0)| against the torque limits)."""
    robot, n = problem.robot, problem.robot.nq
    method = f"none needed: the goal is the start, at rest (T* = 0); the plan holds it with G(q) for {HOLD:g} s"
    verdict_ = Verdict(VerdictKind.VERIFIED, "T* = 0: the goal is the start, no motion is shorter than none")
    # the settle window's hold plan (rest at q0, feedforward G(q0) of the model, one piece)
    plan = replace(hold_plan(robot, problem.q0, HOLD, config.simulate.samples, label="plan: hold the start (= the goal)"),
                   switch_times=tuple(() for _ in range(n)), verdict=verdict_, method=method)
    traj = plan.trajectory
    peak = np.max(np.abs(traj.Q), axis=0)
    summary: dict[str, Any] = {
        "method": method, "T_star": 0.0, "bang_bang": False, "switch_times_defined": True,
        **_verdict_entries(verdict_),
        "certificate": {"verified": True, "method": "T* = 0 is the least duration there is (start = goal)"},
        "structure_message": "no motion", "interior_arcs": [], "secondary": None, "pattern": None, "direct": None,
        "multistart": [], "local_optima": [],
        "phases": None, "refined": None, "hold": {"duration": HOLD, "torque": per_joint(traj.Q[0])},
        "state_limits": has_state_limits(problem),  # at rest at a start checked within them: the hold keeps them
        "verification": {"method": "the plan's own state: q = start = goal, qd = 0",
                         "final_state_residual_inf": 0.0, "final_state_residual_scaled": 0.0},
        "plan_peak_torque": per_joint(peak), "timing": {"steps_s": {}}}
    notes = [f"start = goal: T* = 0; the plan holds the pose for {HOLD:g} s with the holding torque G(q) = "
             f"[{', '.join(f'{v:.6g}' for v in traj.Q[0])}]"]
    if problem.spec.stages.optimal.cubic:
        notes.append("cubic: none (nothing to move)")
    if spec_margin := problem.spec.stages.optimal.torque_margin:
        summary["torque_margin"] = {"margin": spec_margin, "planning_limits": per_joint(limits)}
    answers = {"T_star": 0.0, **_switch_answers(n, [[] for _ in range(n)])}
    rows = [[robot.joint_names[i], "none", "none"] for i in range(n)]
    tables = {"switching": (["joint", "switch times (refined) [s]", "direct estimate [s]"], rows)}
    return OptimalResult("optimal", "ok", "; ".join(notes), time.perf_counter() - tic, answers, summary, tables,
                         {"plan": traj}, plan=plan)


# ---- within velocity / position limits (pipeline.optimal.state_limited) ----------------------
def has_state_limits(problem) -> bool:
    """The optimal stage plans within velocity / position limits (robot keys, URDF defaults)."""
    return bool(problem.spec.stages.optimal.state_limits) and (
        problem.velocity_limits is not None or problem.position_limits is not None)


def solve_state_limited(problem, limits, config, progress=None) -> StateLimitedSolution:
    """The state-limited optimum of ``problem`` within the torque ``limits`` (n,) and its own state limits."""
    task = OptimalTask(problem.robot, limits, problem.x0, problem.xf, problem.velocity_limits, problem.position_limits)
    return StateLimitedOptimal(task, config.optimal, config.simulate, progress=progress,
                               secondary=problem.spec.stages.optimal.secondary).solve()


def _arc_rows(sol: StateLimitedSolution, names) -> list[list]:
    st = sol.refined.structure if sol.refined is not None else sol.structure
    rows = []
    for i, seq in enumerate(st.arcs()):
        rows.append([names[i], " | ".join(f"{lab} [{a:.10f}, {b:.10f}]" for lab, a, b in seq)])
    return rows


def _state_summary(sol: StateLimitedSolution, cfg, names) -> dict[str, Any]:
    c, rf = sol.candidate, sol.refined
    st = rf.structure if rf is not None else sol.structure
    return {
        "method": c.method, "T_star": c.T, "bang_bang": False, "switch_times_defined": rf is not None,
        **_verdict_entries(sol.verdict), "state_limits": True,
        "certificate": sol.certificate.to_summary(),
        "structure_message": sol.structure.message, "pattern": st.pattern(),
        "interior_arcs": [a.to_summary() for a in sol.structure.interior],
        "arcs": [[{"arc": lab, "start": a, "end": b} for lab, a, b in seq] for seq in st.arcs()],
        "direct": {"T": sol.fine.T, "grid": len(sol.fine.U), "T_coarse": sol.coarse.T, "grid_coarse": len(sol.coarse.U),
                   "status": sol.fine.status, "iterations": sol.fine.iterations,
                   "junction_times_estimate": sol.structure.junction_times()},
        "local_optima": [],
        "multistart": _multistart_summary(sol.starts),
        "phases": None if rf is None else {"modes": rf.structure.modes.tolist(),
                                           "mode_codes": {str(k): v for k, v in LABELS.items()},
                                           "durations": rf.structure.durations.tolist()},
        "refined": None if rf is None else {"T": rf.T, "iterations": rf.iterations, "status": rf.status,
                                            "residual": rf.residual, "kkt_residual": rf.kkt_residual,
                                            "T_direct_minus_refined": sol.fine.T - rf.T},
        "verification": {"method": (f"casadi (CVODES) integration rtol={cfg.verify_rtol:g}, restarted at each junction"
                                    if rf is not None or sol.fine.A is None else
                                    "the end state of the plan's own motion (a collocation path, re-timed)"),
                         "final_state_residual_inf": float(np.max(np.abs(c.residual))),
                         "final_state_residual_scaled": c.miss},
        "plan_peak_torque": per_joint(np.max(np.abs(c.trajectory.Q), axis=0)),
        "plan_peak_speed": per_joint(np.max(np.abs(c.trajectory.qd), axis=0)),
        # node-to-node chatter shows here: sum over the plan's samples of |Q(t_k+1) - Q(t_k)| (issue 31 item 5)
        "plan_torque_variation": per_joint(np.sum(np.abs(np.diff(c.trajectory.Q, axis=0)), axis=0)),
        "mesh_history": None if sol.mesh is None else sol.mesh.to_summary(),
        "secondary": None if sol.secondary is None else sol.secondary.to_summary(names),
    }


def _direct_note(d: DirectGrids) -> str:
    """The message of an unrefined answer: the two grids, and how far above T* the plan may be."""
    out = (f"direct solution: T {d.T_coarse:.8g} s (N={d.N_coarse}) -> {d.T_fine:.8g} s "
           f"(N={d.N_fine}), grid error ~ {d.grid_error_estimate:.1e} s")
    gap, est = d.plan_minus_direct, d.plan_minus_optimum_estimate
    if gap:  # a re-timed collocation path (a shooting plan is the direct solution itself)
        out += (f"; the plan, timed within the limits between the nodes too, is {abs(gap):.1e} s "
                f"{'longer' if gap > 0 else 'shorter'}")
        if est is not None and np.isfinite(est):
            out += f": ~{est:.1e} s above the optimum by these two grids (an estimate, not a bound)"
    return out


def _mesh_note(sol: StateLimitedSolution, names) -> str:
    """The message of a mesh-refined answer: its meshes, the gap, the secondary solve, the plan's excess."""
    m, d = sol.mesh, sol.grids
    assert m is not None
    Ts = " -> ".join(f"{s.T:.8g} s (N={s.intervals})" for s in m.steps)
    out = f"mesh refinement: T {Ts}; {'converged' if m.converged else 'NOT converged'}: {m.reason}"
    p = m.polish
    if p is not None and p.success:
        out += f"; the final mesh without the regularisation: T {p.T:.10g} s"
    elif p is not None and p.continued:
        out += (f"; the final mesh without the regularisation failed, with it lowered to {p.rho:g}: T "
                f"{p.T_continued:.10g} s, at most {p.continued_bias_bound:.1e} s above that mesh's minimum time")
    elif p is not None:
        out += "; the final mesh without the regularisation failed (nor with it lowered): the regularised T stands"
    if sol.secondary is not None:
        sec = sol.secondary
        joints = ", ".join(names[i] for i in sec.joints)
        out += (f"; the interior joints ({joints}) by the secondary objective ({sec.objective}), T held at "
                f"{sec.direct.T:.10g} s (1 + {sec.eps:g})")
        if len(sec.meshes) > 1:
            steps = " -> ".join(f"{n} ({w:.2g})" for n, w in sec.meshes)
            out += f", its mesh split where its own motion's defect exceeded {m.settings.defect_tol:g}: {steps}"
    if d.plan_minus_direct is not None:
        out += f"; the plan, timed within the limits between the nodes too, is {d.plan_minus_direct:.1e} s longer"
    return out


def _direct_rows(d: DirectGrids) -> list[list]:
    """Certificate rows of an unrefined answer: the direct T, its grid error, the plan's excess over it."""
    return [[f"direct T, N = {d.N_coarse} [s]", d.T_coarse], [f"direct T, N = {d.N_fine} [s]", d.T_fine],
            ["grid-error estimate of that T [s]", d.grid_error_estimate],
            ["plan T - direct T [s]", d.plan_minus_direct],
            ["plan T - T*, estimated from the two grids (not a bound) [s]", d.plan_minus_optimum_estimate]]


def _certificate_rows(sol: StateLimitedSolution) -> list[list]:
    """The certificate table: the excess over each limit, the refinement's checks, the grids, verified."""
    cert = sol.certificate
    res = cert.residuals()
    rows = [[f"largest excess over the {k} limit (relative)", v] for k, v in cert.check("limits").residual.items()]
    rows += [[k, res[k]] for k in ("kkt_residual", "kkt_square", "multiphase_residual", "direct_gap",
                                   "direct_gap_bound", "mesh_gap", "mesh_gap_tol", "regularization_bias",
                                   "plan_motion_defect", "plan_motion_defect_tol",
                                   "plan_excess_over_mesh_T",
                                   "plan_excess_tol") if k in res]
    if sol.refined is None:
        rows += _direct_rows(sol.grids)
    return rows + [["verified", cert.verified]]


def run_state_limited(problem, limits, config, progress, tic: float) -> StageResult:
    spec, robot, n = problem.spec.stages.optimal, problem.robot, problem.robot.nq
    try:
        sol = solve_state_limited(problem, limits, config, progress)
    except OptimalFailed as exc:
        return OptimalResult("optimal", "failed", str(exc), time.perf_counter() - tic)
    c, notes, cert = sol.candidate, list(sol.notes), sol.certificate
    if spec.cubic:
        notes.append("cubic: not computed within velocity / position limits")
    answers: dict = {"T_star": c.T}
    if sol.refined is not None:
        times = sol.refined.structure.junction_times()
        answers.update({"junction_times": times[0]} if n == 1 else
                       {f"junction_times_q{i + 1}": ts for i, ts in enumerate(times)})
    status: Literal["ok", "warning"] = "ok" if cert.verified else "warning"
    if sol.refined is not None and not cert.verified:
        failed = cert.failed()
        notes.append("certificate not verified: " + ", ".join(
            f"{name}_ok" for name in ("kkt", "limits", "goal", "direct_gap") if name in failed))
    if sol.refined is None and sol.mesh is not None and not cert.verified:
        notes.append("certificate not verified: " + ", ".join(f"{name}_ok" for name in cert.failed()))
    if sol.structure.interior:
        where = (f"the {len(sol.fine.U)}-interval grid" if sol.mesh is None else
                 f"the {len(sol.fine.U)}-interval mesh (read on {config.optimal.fallback_grid} equal intervals)")
        notes.append(f"interior arcs on {where}: " + "; ".join(a.sentence() for a in sol.structure.interior))
    if sol.refined is None and sol.mesh is not None:
        notes.append(_mesh_note(sol, robot.joint_names))
    elif sol.refined is None:
        notes.append(_direct_note(sol.grids))
    summary = _state_summary(sol, config.optimal, robot.joint_names)
    if spec.torque_margin:
        summary["torque_margin"] = {"margin": spec.torque_margin, "planning_limits": per_joint(limits)}
    summary["timing"] = {"steps_s": dict(sol.clock)}
    tables = {"arcs": (["joint", "arcs [s]"], _arc_rows(sol, robot.joint_names)),
              "certificate": (["check", "value"], _certificate_rows(sol))}
    if sol.mesh is not None:
        tables["mesh history"] = (["intervals", "T [s]", "change [s]", "largest defect", "intervals split"],
                                  sol.mesh.rows())
        summary["timing"]["mesh_s"] = list(sol.mesh.wall_times)
    if sol.structure.interior:
        tables["interior arcs"] = _arc_table(sol.structure.interior)
    return OptimalResult("optimal", status, "; ".join(notes), time.perf_counter() - tic, answers, summary, tables,
                         {"plan": c.trajectory}, plan=sol.plan(), direct=sol.fine, structure=sol.structure,
                         refined=sol.refined)
