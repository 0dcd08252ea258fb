"""Stage ``track``: closed-loop tracking of the plan on the perturbed plant.

Each controller of the problem (computed torque (15.34), PD (15.93), modified PD (15.97), PID
(15.91)), optionally saturated at the torque limits, uses the nominal model and tracks the plan
from the same initial state. Reported per controller: errors at T*, maximum errors, peak torque,
time spent at the limit, and the eigenvalues of the error-dynamics matrix (15.36).
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.analysis.error_dynamics import error_matrix
from pipeline.control.laws import gains_for, velocity_rows
from pipeline.loading import LoadedProblem
from pipeline.optimal.margins import time_at_limit, tradeoff
from pipeline.sim.limits import beyond_table, time_beyond
from pipeline.sim.runs import error_curves, final_errors, run_law
from pipeline.sim.trajectory import peak_abs_torque
from pipeline.spec.config import Config
from pipeline.spec.faults import SolverError
from pipeline.stages.inputs import StageInputs
from pipeline.stages.result import SimulationResult, StageResult, failed
from pipeline.util.jsonify import per_joint


def run(problem: LoadedProblem, inputs: StageInputs, config: Config) -> StageResult:
    tic = time.perf_counter()
    pl = inputs.need_plan().plan
    plan = pl.trajectory
    spec = problem.spec.stages.track
    sim, limits, n = config.simulate, problem.limits, problem.robot.nq
    plant = problem.plant if spec.plant == "perturbed" else problem.robot.with_params()
    x0 = problem.x0.copy()
    if spec.initial_error is not None:
        x0[:n] += np.asarray(spec.initial_error, float)
    if spec.initial_error_qd is not None:
        x0[n:] += np.asarray(spec.initial_error_qd, float)
    answers, summary, trajectories, errors, rows = {}, {"plant": plant.describe(), "x0": x0}, {}, {}, []
    failures, qp_rows, timing = [], [], {}
    for c in spec.controllers:
        desc, label = describe(c)
        kP, kD, kI = gains_for(c, n)
        info: dict = {}
        try:
            if c.law == "qp" and limits is None:
                raise SolverError("law 'qp' needs robot.torque_limits")
            traj = run_law(plant, problem.robot, pl, law=c.law, x0=x0, sim=sim, label=label, gains=(kP, kD, kI),
                           limits=limits, saturate=c.saturate, info=info, digital=_digital(c),
                           **velocity_rows(c, problem.velocity_limits))
        except SolverError as exc:  # this controller failed; the others still run
            failures.append(f"{c.name}: {exc}")
            rows.append([c.name, desc, "failed", str(exc)[:80], "-", "-"])
            continue
        errs = final_errors(traj, plan, plant, problem.robot)
        e = error_curves(traj, plan)
        peak = peak_abs_torque(traj, clip_bound(c, limits))
        at_limit = time_at_limit(traj, limits)
        # (15.36) is the error dynamics of computed torque with an exact model; other laws differ
        eig = np.linalg.eigvals(error_matrix(kP, kD)) if c.law == "ctc" else None
        eig = None if eig is None else eig[np.lexsort((eig.imag, eig.real))]
        entry = {**errs, "peak_torque": per_joint(peak), "max_abs_error_q": per_joint(np.max(np.abs(e), axis=0)),
                 "time_at_limit_s": at_limit, "kP": per_joint(kP), "kD": per_joint(kD),
                 "error_matrix_eigenvalues": None if eig is None else [[float(z.real), float(z.imag)] for z in eig],
                 "law": c.law, "saturate": c.saturate,
                 **time_beyond(traj, problem.velocity_limits, problem.position_limits)}
        if c.rate is not None:
            entry["sampling"] = _digital(c)
        if c.law == "pid":
            entry["kI"] = per_joint(kI)
        if "qp" in info:
            entry["osqp"], timing[c.name] = _qp_figures(info["qp"])
            o = entry["osqp"]
            qp_rows.append([c.name, o["osqp_calls"], o.get("active_set_reused_calls", 0), o["interior_calls"],
                            o.get("iterations_mean", "-"), o.get("iterations_max", "-"),
                            "off" if "velocity_row_calls" not in o else
                            f"{o['velocity_row_calls']} ({o['velocity_rows_infeasible']} beyond the torque box), "
                            f"h = {o['velocity_horizon_s']:g} s"])
        summary[c.name] = entry
        answers.update({f"{c.name}_{k}": entry[k] for k in ("final_error_q", "final_error_qd", "peak_torque")})
        for key in ("final_error_xy", "final_error_ee"):  # planar (2,) or spatial (3,) end-effector error
            if key in errs:
                answers[f"{c.name}_{key}"] = errs[key]
        trajectories[c.name] = traj
        errors[c.name] = e
        rows.append([c.name, desc, _fmt(errs["final_error_q"]), _fmt(errs["final_error_qd"]), _fmt(entry["peak_torque"]),
                     _fmt(at_limit) if at_limit is not None else "-"])
    tables = {"controllers": (["controller", "law", "e(T)", "ed(T)", "peak |Q|", "time at or over the limit [s]"],
                              rows)}
    beyond = beyond_table({c.name: summary[c.name] for c in spec.controllers if c.name in summary})
    if beyond:
        tables["state limits"] = beyond
    if qp_rows:
        tables["OSQP (law qp; solve times in timing.json)"] = (
            ["controller", "OSQP calls (active set changed)", "calls on the previous active set (exact KKT, no OSQP)",
             "calls with Q_ctc admissible (no QP)", "mean iterations", "max iterations",
             "calls with a velocity row active"], qp_rows)
    opt = problem.spec.stages.optimal
    if opt is not None and opt.margin_tradeoff is not None:
        try:
            summary["margin_tradeoff"], tables["torque margin trade-off (plan re-solved per margin)"] = tradeoff(
                problem, config, plant, x0, _digital, stage_plan=None if opt.torque_margin else pl)
        except (SolverError, ValueError) as exc:
            failures.append(f"margin trade-off: {exc}")
    if timing:
        summary["timing"] = {"osqp": timing}
    if failures and not trajectories:
        return failed("track", "; ".join(failures), time.perf_counter() - tic)
    # a controller that crashed is a failed stage (exit 3), not a warning: its answers are missing
    status = "failed" if failures else "ok"
    return SimulationResult("track", status, "; ".join(failures), time.perf_counter() - tic,
                            answers, summary, tables, trajectories, errors=errors)


def describe(c) -> tuple[str, str]:
    """(description, run label) of controller spec ``c``."""
    desc = c.law + (", saturated" if c.saturate else "") + (" (OSQP, |Q| <= limits)" if c.law == "qp" else "")
    if c.rate is not None:
        desc += f", {c.rate:g} Hz ZOH" + (f", delay {c.delay}" if c.delay else "") + (
            f", noise {c.noise.std:g}" if c.noise else "")
    label = c.name if c.name == c.law else f"{c.name} ({desc})"
    if c.name == c.law and c.saturate:
        label = f"{c.name} (saturated)"
    return desc, label


def clip_bound(c, limits):
    """The limits a run of controller spec ``c`` meets exactly (its torque clipped to them), or
    None: for peak_abs_torque, which needs not refine a peak already at the limit."""
    return np.asarray(limits, float) if c.saturate and c.law != "qp" and limits is not None else None


def _digital(c) -> dict | None:
    """The sampling of controller spec ``c`` for run_law, or None (continuous)."""
    if c.rate is None:
        return None
    noise = c.noise
    return {"rate": c.rate, "delay": c.delay, "noise_std": noise.std if noise else 0.0, "seed": noise.seed if noise else 0}


def _qp_figures(stats: dict) -> tuple[dict, dict]:
    """Split OSQP statistics into deterministic figures (summary.json) and wall times (timing.json)."""
    times = {k: v for k, v in stats.items() if k.startswith("solve_time")}
    return {k: v for k, v in stats.items() if k not in times}, times


def _fmt(v) -> str:
    return ", ".join(f"{x:.4e}" for x in np.atleast_1d(v))
