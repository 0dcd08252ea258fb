"""Stage ``track``: closed-loop tracking of the plan on the perturbed plant.

Each controller of the problem (computed torque (15.34), PD (15.93), modified PD (15.97), PID
(15.91)), optionally saturated at the torque limits, uses the nominal model and tracks the plan
from the same initial state. The runs are the controller kernel's (pipeline.sim.tracking, the same
code as both paths of ``pipeline sweep``); the stage returns them as typed records
(``TrackResult.controllers``) and writes summary.json from them. Reported per controller: errors
at T*, maximum errors, peak torque, time spent at the limit, and the eigenvalues of the
error-dynamics matrix (15.36).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from pipeline.analysis.error_dynamics import error_matrix
from pipeline.loading import LoadedProblem
from pipeline.optimal.margins import time_at_limit, tradeoff
from pipeline.sim.engines import engine_record, plant_on
from pipeline.sim.limits import beyond_table, time_beyond
from pipeline.sim.runs import error_curves, final_errors
from pipeline.sim.settle import Window, settle_figures, settle_run
from pipeline.sim.tracking import ControllerFailure, ControllerRun, Tracking, clip_bound, initial_state, track_all
from pipeline.spec.config import Config
from pipeline.spec.faults import SolverError
from pipeline.stages.inputs import StageInputs
from pipeline.stages.result import SimulationResult, StageResult, failed
from pipeline.util.jsonify import per_joint

QP_HEAD = ["controller", "OSQP calls (active set changed)", "calls on the previous active set (exact KKT, no OSQP)",
           "calls with Q_ctc admissible (no QP)", "mean iterations", "max iterations",
           "calls with a velocity row active"]


@dataclass(frozen=True)
class TrackResult(SimulationResult):
    """The track stage's result: per controller that ran, its ControllerRun (final state, peak
    torque, trajectory, OSQP statistics), by name in the problem's order."""

    controllers: dict[str, ControllerRun] = field(default_factory=dict)


def run(problem: LoadedProblem, inputs: StageInputs, config: Config) -> StageResult:
    tic = time.perf_counter()
    pl = inputs.need_plan().plan
    spec = problem.spec.stages.track
    assert pl is not None and spec is not None  # the runner runs this stage only with both
    plant = problem.plant if spec.plant == "perturbed" else problem.robot.with_params()
    x0 = initial_state(problem.x0, spec)
    setup = Tracking(config.simulate, problem.limits, problem.velocity_limits)
    engine_plant = plant_on(plant, spec)
    runs = track_all(engine_plant, problem.robot, pl, spec, problem.x0, setup)
    done = {r.name: r for r in runs if isinstance(r, ControllerRun)}
    failures = [f"{r.name}: {r.message}" for r in runs if isinstance(r, ControllerFailure)]
    window = Window.of(spec, problem.qf)
    settle = _settle(done, engine_plant, problem, pl, window, config.simulate, failures)
    summary: dict = {"plant": plant.describe(), "x0": x0, "settle": _settle_record(window, done)}
    answers, rows, timing = {}, [], {}
    for r in runs:
        if isinstance(r, ControllerFailure):
            rows.append([r.name, r.description, "failed", r.message[:80]] + ["-"] * 5)
            continue
        entry, times = _entry(r, problem, plant, pl.trajectory)
        entry["engine"] = engine_record(spec, config.simulate, r.law)
        if r.name in settle:
            entry.update(settle_figures(settle[r.name], window, clip_bound(r.law)))
        if times is not None:
            timing[r.name] = times
        summary[r.name] = entry
        answers.update(_answers(r.name, entry))
        rows.append(_row(r, entry, problem.limits is not None))
    tables = _tables(rows, summary, done)
    if done and window.S > 0:
        names = {"window_s": "length [s]", "band": "settling band [rad or m]"}
        tables["settle window"] = (["", "after T"], [[names.get(k, k.replace("_", " ")),
                                                      f"{v:g}" if isinstance(v, float) else v]
                                                     for k, v in summary["settle"].items()])
    if done:
        tables["engine"] = (["controller", "engine", "integrator", "timestep [s]"],
                            [[k, summary[k]["engine"]["engine"], summary[k]["engine"]["description"],
                              _fmt(summary[k]["engine"]["timestep"]) if isinstance(summary[k]["engine"]["timestep"],
                                                                                  float) else
                              summary[k]["engine"]["timestep"]] for k in done])
    opt = problem.spec.stages.optimal
    if opt is not None and opt.margin_tradeoff is not None:
        try:
            summary["margin_tradeoff"], tables["torque margin trade-off (plan re-solved per margin)"] = tradeoff(
                problem, config, plant, x0, stage_plan=None if opt.torque_margin else pl)
        except (SolverError, ValueError) as exc:
            failures.append(f"margin trade-off: {exc}")
    if timing:
        summary["timing"] = {"osqp": timing}
    if failures and not done:
        return failed("track", "; ".join(failures), time.perf_counter() - tic)
    # a controller that crashed is a failed stage (exit 3), not a warning: its answers are missing
    status: Literal["ok", "failed"] = "failed" if failures else "ok"
    return TrackResult("track", status, "; ".join(failures), time.perf_counter() - tic,
                       answers, summary, tables, {k: r.trajectory for k, r in done.items()},
                       errors={k: error_curves(r.trajectory, pl.trajectory) for k, r in done.items()}, settle=settle,
                       controllers=done)


def _entry(r: ControllerRun, problem: LoadedProblem, plant, plan) -> tuple[dict, dict | None]:
    """summary.json's figures of one controller, and its OSQP wall times (timing.json; None but for law qp)."""
    traj, law, g = r.trajectory, r.law, r.law.gains
    assert traj is not None  # a single run keeps its trajectory
    # (15.36) is the error dynamics of computed torque with an exact model; other laws differ
    eig = np.linalg.eigvals(error_matrix(g.kP, g.kD)) if law.kind == "ctc" else None
    eig = None if eig is None else eig[np.lexsort((eig.imag, eig.real))]
    entry = {**final_errors(traj, plan, plant, problem.robot), "peak_torque": per_joint(r.peak_torque),
             "max_abs_error_q": per_joint(np.max(np.abs(error_curves(traj, plan)), axis=0)),
             "time_at_limit_s": time_at_limit(traj, problem.limits), "kP": per_joint(g.kP), "kD": per_joint(g.kD),
             "error_matrix_eigenvalues": None if eig is None else [[float(z.real), float(z.imag)] for z in eig],
             "law": law.kind, "saturate": law.saturate,
             **time_beyond(traj, problem.velocity_limits, problem.position_limits)}
    if law.sampling is not None:
        entry["sampling"] = law.sampling.as_dict()
    if law.kind == "pid":
        entry["kI"] = per_joint(g.kI)
    times = None
    if r.qp_stats is not None:
        entry["osqp"], times = _qp_figures(r.qp_stats)
    return entry, times


def _settle(done: dict[str, ControllerRun], plant, problem: LoadedProblem, pl, window: Window, sim,
            failures: list[str]) -> dict:
    """Each controller's settle window after T (pipeline.sim.settle), from the state it reached
    at T; a window that fails is a failure of the stage, its controller's answers at T stay."""
    out = {}
    for name, r in done.items():
        try:
            tr = settle_run(plant, problem.robot, pl, r.law, np.concatenate([r.q_final, r.qd_final]), window, sim,
                            r.label)
        except SolverError as exc:
            failures.append(f"{name} settle window: {exc}")
            continue
        if tr is not None:
            out[name] = tr
    return out


def _settle_record(window: Window, done: dict[str, ControllerRun]) -> dict:
    """summary.json's account of the settle window: its length, band, what the laws hold."""
    rec: dict = {"window_s": window.S, "band": window.band,
                 "holds": "the goal (q_f, 0, 0), feedforward G(q_f) of the nominal model",
                 "settling_time": f"from T, until max_i |q_i - q_goal_i| stays below {window.band:g} (rad or m)"}
    if any(r.law.kind == "pid" for r in done.values()):
        rec["pid_integral"] = "restarts at zero at T"
    if any(r.law.sampling is not None for r in done.values()):
        rec["sample_clock"] = "restarts at T"
    return rec


def _row(r: ControllerRun, entry: dict, limits: bool) -> list:
    """A controller's row of the controllers table."""
    ts = entry.get("settling_time", "-")
    return [r.name, r.description, _fmt(entry["final_error_q"]), _fmt(entry["final_error_qd"]),
            _fmt(entry["peak_torque"]), _fmt(entry["time_at_limit_s"]) if limits else "-",
            _fmt(entry["settled_error_q"]) if "settled_error_q" in entry else "-",
            "never" if ts is None else ts if ts == "-" else f"{ts:.4g}",
            _fmt(entry["settle_peak_torque"]) if "settle_peak_torque" in entry else "-"]


def _answers(name: str, entry: dict) -> dict:
    """The answers of one controller: its final errors (joint space, and the planar (2,) or
    spatial (3,) end-effector error when the robot has one), its peak torque and, with a settle
    window, its error at the window's end, settling time and peak torque over the window."""
    keys = ("final_error_q", "final_error_qd", "peak_torque", "final_error_xy", "final_error_ee",
            "settled_error_q", "settling_time", "settle_peak_torque")
    return {f"{name}_{k}": entry[k] for k in keys if k in entry}


def _tables(rows: list, summary: dict, done: dict[str, ControllerRun]) -> dict:
    """The report's tables: the controllers, the state limits (when any), law qp's OSQP figures."""
    tables = {"controllers": (["controller", "law", "e(T)", "ed(T)", "peak |Q|", "time at or over the limit [s]",
                               "e(T + settle)", "settling time after T [s]", "peak |Q| in the settle window"],
                              rows)}
    beyond = beyond_table({k: summary[k] for k in done})
    if beyond:
        tables["state limits"] = beyond
    qp_rows = [_qp_row(k, summary[k]["osqp"]) for k in done if "osqp" in summary[k]]
    if qp_rows:
        tables["OSQP (law qp; solve times in timing.json)"] = (QP_HEAD, qp_rows)
    return tables


def _qp_row(name: str, o: dict) -> list:
    return [name, o["osqp_calls"], o.get("active_set_reused_calls", 0), o["interior_calls"],
            o.get("iterations_mean", "-"), o.get("iterations_max", "-"),
            "off" if "velocity_row_calls" not in o else
            f"{o['velocity_row_calls']} ({o['velocity_rows_infeasible']} beyond the torque box), "
            f"h = {o['velocity_horizon_s']:g} s"]


def _qp_figures(stats: dict) -> tuple[dict, dict]:
    """Split OSQP statistics into deterministic figures (summary.json) and wall times (timing.json)."""
    times = {k: v for k, v in stats.items() if k.startswith("solve_time")}
    return {k: v for k, v in stats.items() if k not in times}, times


def _fmt(v) -> str:
    return ", ".join(f"{x:.4e}" for x in np.atleast_1d(v))
