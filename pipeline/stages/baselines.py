"""Stage ``baselines``: TOPP-RA and ruckig beside the free-path optimum (an option of ``optimal``).

Asked for by ``stages.optimal.baselines`` in the problem file and fed by the optimal stage's
plan. It is a stage of its own so that the runner can compute it in a forked process while the
plant stages run (importing toppra costs more than the whole optimal stage); its answers do not
depend on that. Each baseline's torques are checked on the true dynamics (pipeline.optimal.baselines).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from pipeline.loading import LoadedProblem
from pipeline.optimal.baselines import run_baselines, table
from pipeline.spec.config import Config
from pipeline.stages.inputs import StageInputs
from pipeline.stages.result import BaselinesResult, StageResult


def run(problem: LoadedProblem, inputs: StageInputs, config: Config) -> StageResult:
    tic = time.perf_counter()
    opt, spec, limits = inputs.need_optimal(), problem.spec.stages.optimal, problem.limits
    # the stage runs after an optimal stage that planned, with limits and its spec
    assert opt.plan is not None and spec is not None and limits is not None
    plan, T_star = opt.plan.trajectory, opt.answers["T_star"]
    # the velocity limits the optimal stage planned within, given to the baselines too
    vel = problem.velocity_limits if spec.state_limits else None
    bl = run_baselines(problem.robot, problem.q0, problem.qf, limits, plan, spec.baselines,
                       gridpoints=config.optimal.baseline_gridpoints, velocity_limits=vel)
    # the dense evaluators are closures (not picklable, not needed by the report)
    bl = [b if b.traj is None else dataclasses.replace(b, traj=dataclasses.replace(b.traj, dense=None)) for b in bl]
    optimum_note = ("free path, within the velocity / position limits" if opt.summary.get("state_limits") else
                    "free path, bang-bang" if opt.summary.get("bang_bang") else "free path, direct grid")
    tables = {"baselines": table(bl, T_star, float(np.max(np.abs(plan.Q) / limits[None, :])), optimum_note)}
    failures = [b.name for b in bl if not b.ok]
    message = f"failed: {', '.join(failures)} (see the table)" if failures else ""
    return BaselinesResult("baselines", "ok", message, time.perf_counter() - tic, {},
                           {"baselines": [b.summary(T_star) for b in bl]}, tables, {}, baselines=tuple(bl))
