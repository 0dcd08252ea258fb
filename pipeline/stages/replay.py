"""Stage ``replay``: the optimal torques fed unchanged to the perturbed plant (open loop).

The torque schedule of the plan is applied from the same initial state; integration restarts at
every switch. Errors are actual - desired at T*, in joint space and (if the robot has an end
effector) in Cartesian space. After T the replay goes on for the settle window holding the
plan's final torque (pipeline.sim.settle). With ``engine: mujoco`` the plant is MuJoCo's model of
it (pipeline.sim.mujoco_plant), and the stage also replays at half the step and on the default
engine, so the report can say how much of the difference the integrator explains.
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.control.settings import Law
from pipeline.loading import LoadedProblem
from pipeline.sim.engines import engine_record, plant_on
from pipeline.sim.limits import beyond_table, time_beyond
from pipeline.sim.runs import error_curves, final_errors, run_law
from pipeline.sim.settle import Window, settle_figures, settle_run
from pipeline.spec.config import Config
from pipeline.spec.faults import SolverError
from pipeline.stages.inputs import StageInputs
from pipeline.stages.result import SimulationResult, StageResult, failed
from pipeline.util.jsonify import per_joint

SETTLE_KEYS = ("settled_error_q", "settling_time", "settle_peak_torque")
# error(h) ~ 4/3 |x(h) - x(h/2)| for a global error O(h^2) (MuJoCo's midpoint hold of a torque that
# varies within a step; a torque constant on the steps is integrated at RK4's O(h^4): 16/15, covered)
RICHARDSON = 4 / 3
ROUND_OFF = 1e-12  # rad, rad/s: round-off of a few thousand steps


def run(problem: LoadedProblem, inputs: StageInputs, config: Config) -> StageResult:
    tic = time.perf_counter()
    pl = inputs.need_plan().plan
    spec = problem.spec.stages.replay
    assert pl is not None and spec is not None  # the runner runs this stage only with both
    plan = pl.trajectory
    plant = problem.plant if spec.plant == "perturbed" else problem.robot.with_params()
    sim, label = config.simulate, f"open loop on the {spec.plant} plant"
    window = Window.of(spec, problem.qf)
    try:
        engine_plant = plant_on(plant, spec)
        traj = run_law(engine_plant, problem.robot, pl, law="open_loop", x0=problem.x0, sim=sim, label=label)
        settle = settle_run(engine_plant, problem.robot, pl, Law("open_loop"), np.concatenate(traj.final()),
                            window, sim, label)
        check = _engine_check(problem, pl, plant, spec, sim, traj) if spec.engine == "mujoco" else None
    except SolverError as exc:
        return failed("replay", str(exc), time.perf_counter() - tic)
    errs = final_errors(traj, plan, plant, problem.robot)
    e = error_curves(traj, plan)
    answers = {f"open_loop_{k}": v for k, v in errs.items()}
    engine = engine_record(spec, sim)
    summary = {"plant": plant.describe(), **errs, "max_abs_error_q": per_joint(np.max(np.abs(e), axis=0)),
               **time_beyond(traj, problem.velocity_limits, problem.position_limits),
               # ideal actuators: the applied torque is the commanded one by the model's assumption,
               # so this figure is zero by construction (measured anyway on the samples)
               "actuator_model": "ideal: applied torque = commanded torque",
               "torque_tracking_error_max": float(np.max(np.abs(traj.Q - plan.Q))) if traj.Q.shape == plan.Q.shape
               else None,
               "integrator": engine["description"], "engine": engine,
               "settle": {"window_s": window.S, "band": window.band, "holds": "the plan's final torque Q_c(T-)"}}
    tables = {"engine": _engine_table(engine, check, window)}
    if settle is not None:
        figs = settle_figures(settle, window)
        summary.update(figs)
        answers.update({f"open_loop_{k}": figs[k] for k in SETTLE_KEYS})
    if check is not None:
        summary["engine_check"] = check
    beyond = beyond_table({"open loop": summary})
    if beyond:
        tables["state limits"] = beyond
    return SimulationResult("replay", "ok", "", time.perf_counter() - tic, answers, summary, tables,
                            trajectories={"open_loop": traj}, errors={"open_loop": e},
                            settle={} if settle is None else {"open_loop": settle})


def _engine_check(problem: LoadedProblem, pl, plant, spec, sim, traj) -> dict:
    """What the integrators explain of a MuJoCo replay: its final state against the same replay
    at half the step (the difference estimates MuJoCo's error, :data:`RICHARDSON`), and against
    the default engine's replay (config.simulate), whose own error is estimated likewise against
    a run at tolerances ten times tighter (doubled: CVODES' error is not of a known order)."""
    def final(p, s, label):
        return np.concatenate(run_law(p, problem.robot, pl, law="open_loop", x0=problem.x0, sim=s, label=label).final())

    half = final(plant_on(plant, spec, half_step=True), sim, "open loop, MuJoCo at half the step")
    ours = final(plant, sim, "open loop, default engine")
    tight = final(plant, sim.model_copy(update={"rtol": sim.rtol / 10, "atol": sim.atol / 10}),
                  "open loop, default engine at tighter tolerances")
    x, goal = np.concatenate(traj.final()), np.concatenate([problem.qf, problem.qdf])
    step_err, own_err = (float(np.max(np.abs(a - b))) for a, b in ((x, half), (ours, tight)))
    return {"goal_error_inf": float(np.max(np.abs(x - goal))), "half_step_difference_inf": step_err,
            "default_engine_goal_error_inf": float(np.max(np.abs(ours - goal))),
            "default_engine_tolerance_difference_inf": own_err,
            "engine_difference_inf": float(np.max(np.abs(x - ours))),
            "bound_inf": 2 * RICHARDSON * step_err + 2 * own_err + ROUND_OFF,
            "bound": "2 x 4/3 x the half-step difference (MuJoCo's error at its step, by Richardson for the "
                     "midpoint hold's O(h^2)) + 2 x the default engine's change at 10x tighter tolerances "
                     f"+ {ROUND_OFF:g} (round-off)"}


def _engine_table(engine: dict, check: dict | None, window: Window) -> tuple[list[str], list[list]]:
    """The report's rows: the engine of the replay and, on MuJoCo, what its integrator explains."""
    rows = [["engine", engine["engine"]], ["integrator", engine["description"]],
            ["settle window", f"{window.S:g} s after T holding the plan's final torque; settling band "
                              f"{window.band:g} (rad or m)" if window.S > 0 else "off (settle: 0)"]]
    if check is not None:
        agree = check["engine_difference_inf"] <= check["bound_inf"]
        rows += [["goal error |x(T) - x_goal| (MuJoCo)", f"{check['goal_error_inf']:.3e}"],
                 ["same replay at half the step differs by (the integrator's error estimate)",
                  f"{check['half_step_difference_inf']:.3e}"],
                 ["goal error of the default engine's replay", f"{check['default_engine_goal_error_inf']:.3e} "
                  f"(changes by {check['default_engine_tolerance_difference_inf']:.3e} at 10x tighter tolerances)"],
                 ["MuJoCo - default engine at T", f"{check['engine_difference_inf']:.3e}: "
                  + ("within" if agree else "beyond") + f" {check['bound_inf']:.3e} ({check['bound']})"]]
    return ["", "replay"], rows
