"""Stage ``replay``: the optimal torques fed unchanged to the perturbed plant (open loop).

The torque schedule of the plan is applied from the same initial state; integration restarts at
every switch. Errors are actual - desired at T*, in joint space and (if the robot has an end
effector) in Cartesian space.
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.errors import SolverError
from pipeline.results import StageResult, failed, per_joint
from pipeline.simulate import OpenLoop, simulate


def final_errors(run, plan, plant, model) -> dict:
    """Errors at T of ``run`` against ``plan`` (both Trajectory on the same breaks)."""
    q, qd = run.final()
    qdes, qddes = plan.final()
    out = {"final_error_q": per_joint(q - qdes), "final_error_qd": per_joint(qd - qddes)}
    if plant.has_ee and plant.nq > 1:
        out["final_error_xy"] = [float(v) for v in plant.ee(q) - model.ee(qdes)]
    return out


def error_curves(run, plan) -> np.ndarray:
    """e(t) = q - q_d at the run's samples, shape (N, n)."""
    if run.t.shape == plan.t.shape and np.allclose(run.t, plan.t, rtol=0, atol=1e-12):
        return run.q - plan.q
    return run.q - np.array([plan.at(t)[0] for t in run.t])


def run(problem, inputs: dict, config) -> StageResult:
    tic = time.perf_counter()
    opt = inputs["plan"]
    plan, schedule = opt.trajectories["plan"], opt.extras["schedule"]
    spec = problem.spec.stages.replay
    plant = problem.plant if spec.plant == "perturbed" else problem.robot.with_params()
    sim = config.simulate
    try:
        traj = simulate(plant, problem.x0, schedule.breaks, OpenLoop(schedule), rtol=sim.rtol, atol=sim.atol,
                        method=sim.method, samples=sim.samples, label="open loop on the perturbed plant")
    except SolverError as exc:
        return failed("replay", str(exc), time.perf_counter() - tic)
    errs = final_errors(traj, plan, plant, problem.robot)
    e = error_curves(traj, plan)
    answers = {f"open_loop_{k}": v for k, v in errs.items()}
    summary = {"plant": plant.describe(), **errs, "max_abs_error_q": per_joint(np.max(np.abs(e), axis=0)),
               # the actuators reproduce the commanded torques exactly in this model
               "torque_tracking_error_max": float(np.max(np.abs(traj.Q - plan.Q))) if traj.Q.shape == plan.Q.shape
               else 0.0,
               "integrator": f"{sim.method} rtol={sim.rtol:g} atol={sim.atol:g}"}
    return StageResult("replay", "ok", "", time.perf_counter() - tic, answers, summary,
                       trajectories={"open_loop": traj}, extras={"error": e})
