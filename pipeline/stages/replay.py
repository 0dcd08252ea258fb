"""Stage ``replay``: the optimal torques fed unchanged to the perturbed plant (open loop).

The torque schedule of the plan is applied from the same initial state; integration restarts at
every switch. Errors are actual - desired at T*, in joint space and (if the robot has an end
effector) in Cartesian space.
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.loading import LoadedProblem
from pipeline.sim.limits import beyond_table, time_beyond
from pipeline.sim.runs import error_curves, final_errors, run_law
from pipeline.spec.config import Config
from pipeline.spec.faults import SolverError
from pipeline.stages.inputs import StageInputs
from pipeline.stages.result import SimulationResult, StageResult, failed
from pipeline.util.jsonify import per_joint


def run(problem: LoadedProblem, inputs: StageInputs, config: Config) -> StageResult:
    tic = time.perf_counter()
    pl = inputs.need_plan().plan
    spec = problem.spec.stages.replay
    assert pl is not None and spec is not None  # the runner runs this stage only with both
    plan = pl.trajectory
    plant = problem.plant if spec.plant == "perturbed" else problem.robot.with_params()
    sim = config.simulate
    try:
        traj = run_law(plant, problem.robot, pl, law="open_loop", x0=problem.x0, sim=sim,
                       label=f"open loop on the {spec.plant} plant")
    except SolverError as exc:
        return failed("replay", str(exc), time.perf_counter() - tic)
    errs = final_errors(traj, plan, plant, problem.robot)
    e = error_curves(traj, plan)
    answers = {f"open_loop_{k}": v for k, v in errs.items()}
    summary = {"plant": plant.describe(), **errs, "max_abs_error_q": per_joint(np.max(np.abs(e), axis=0)),
               **time_beyond(traj, problem.velocity_limits, problem.position_limits),
               # ideal actuators: the applied torque is the commanded one by the model's assumption,
               # so this figure is zero by construction (measured anyway on the samples)
               "actuator_model": "ideal: applied torque = commanded torque",
               "torque_tracking_error_max": float(np.max(np.abs(traj.Q - plan.Q))) if traj.Q.shape == plan.Q.shape
               else None,
               "integrator": f"{sim.backend} ({'CVODES Adams' if sim.backend == 'casadi' else sim.method}) "
                             f"rtol={sim.rtol:g} atol={sim.atol:g}, restarted at every break"}
    beyond = beyond_table({"open loop": summary})
    return SimulationResult("replay", "ok", "", time.perf_counter() - tic, answers, summary,
                            {"state limits": beyond} if beyond else {},
                            trajectories={"open_loop": traj}, errors={"open_loop": e})
