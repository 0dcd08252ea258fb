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
from pipeline.control.laws import gains_for
from pipeline.sim.runs import error_curves, final_errors, run_law
from pipeline.sim.trajectory import peak_abs_torque
from pipeline.spec.faults import SolverError
from pipeline.stages.result import SimulationResult, StageResult, failed
from pipeline.util.jsonify import per_joint


def run(problem, inputs: dict, config) -> StageResult:
    tic = time.perf_counter()
    pl = inputs["plan"].plan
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
    failures = []
    for c in spec.controllers:
        desc = c.law + (", saturated" if c.saturate else "")
        label = c.name if c.name == c.law else f"{c.name} ({desc})"
        if c.name == c.law and c.saturate:
            label = f"{c.name} (saturated)"
        kP, kD, kI = gains_for(c, n)
        try:
            traj = run_law(plant, problem.robot, pl, law=c.law, x0=x0, sim=sim, label=label, gains=(kP, kD, kI),
                           limits=limits, saturate=c.saturate)
        except SolverError as exc:  # this controller failed; the others still run
            failures.append(f"{c.name}: {exc}")
            rows.append([c.name, desc, "failed", str(exc)[:80], "-", "-"])
            continue
        errs = final_errors(traj, plan, plant, problem.robot)
        e = error_curves(traj, plan)
        peak = peak_abs_torque(traj)
        at_limit = None
        if limits is not None:
            sat = np.abs(traj.Q) >= limits[None, :] * (1 - 1e-9)
            dt = np.gradient(traj.t)
            at_limit = per_joint([float(np.sum(dt[sat[:, i]])) for i in range(n)])
        # (15.36) is the error dynamics of computed torque with an exact model; other laws differ
        eig = np.linalg.eigvals(error_matrix(kP, kD)) if c.law == "ctc" else None
        eig = None if eig is None else eig[np.lexsort((eig.imag, eig.real))]
        entry = {**errs, "peak_torque": per_joint(peak), "max_abs_error_q": per_joint(np.max(np.abs(e), axis=0)),
                 "time_at_limit_s": at_limit, "kP": per_joint(kP), "kD": per_joint(kD),
                 "error_matrix_eigenvalues": None if eig is None else [[float(z.real), float(z.imag)] for z in eig],
                 "law": c.law, "saturate": c.saturate}
        if c.law == "pid":
            entry["kI"] = per_joint(kI)
        summary[c.name] = entry
        answers.update({f"{c.name}_{k}": entry[k] for k in ("final_error_q", "final_error_qd", "peak_torque")})
        if "final_error_xy" in errs:
            answers[f"{c.name}_final_error_xy"] = errs["final_error_xy"]
        trajectories[c.name] = traj
        errors[c.name] = e
        rows.append([c.name, desc, _fmt(errs["final_error_q"]), _fmt(errs["final_error_qd"]), _fmt(entry["peak_torque"]),
                     _fmt(at_limit) if at_limit is not None else "-"])
    tables = {"controllers": (["controller", "law", "e(T)", "ed(T)", "peak |Q|", "time at or over the limit [s]"],
                              rows)}
    if failures and not trajectories:
        return failed("track", "; ".join(failures), time.perf_counter() - tic)
    # a controller that crashed is a failed stage (exit 3), not a warning: its answers are missing
    status = "failed" if failures else "ok"
    return SimulationResult("track", status, "; ".join(f"failed: {f}" for f in failures), time.perf_counter() - tic,
                            answers, summary, tables, trajectories, errors=errors)


def _fmt(v) -> str:
    return ", ".join(f"{x:.4e}" for x in np.atleast_1d(v))
