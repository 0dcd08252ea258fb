"""Stage ``reference``: a given desired motion instead of an optimised one.

``cubic``: the rest-to-rest cubic q0 + (qf - q0)(3 s^2 - 2 s^3), s = t/T, of the task.
``setpoints``: constant set points held in turn (regulation, as in Examples 393, 395, 396).
The feedforward Q_c(t) of (15.37) is the nominal inverse dynamics along it, so replay and
track consume this stage exactly as they consume ``optimal``.
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.loading import LoadedProblem
from pipeline.optimal.cubic import cubic_dense
from pipeline.sim import verdict
from pipeline.sim.casadi_backend import reference_from_cubic, reference_from_setpoints
from pipeline.sim.plan import Plan
from pipeline.sim.trajectory import Trajectory, from_dense
from pipeline.spec.config import Config
from pipeline.stages.inputs import StageInputs
from pipeline.stages.result import PlanResult, StageResult
from pipeline.util.jsonify import per_joint


class Feedforward:
    """Q_c(t) = D(q_d) qdd_d + H(q_d, qd_d) + G(q_d)  (15.37), along a dense reference."""

    def __init__(self, robot, plan: Trajectory):
        self.robot, self.plan, self.breaks = robot, plan, plan.breaks

    def __call__(self, t, piece=None):
        q, qd, qdd = self.plan.at(t, piece)
        return self.robot.inverse_dynamics(q, qd, qdd)


def _setpoints(sps):
    breaks = np.array([0.0] + [sp.until for sp in sps])
    qs = [np.asarray(sp.q, float) for sp in sps]

    def dense(t, piece):
        z = np.zeros_like(qs[0])
        return qs[piece], z, z

    return breaks, dense


def run(problem: LoadedProblem, inputs: StageInputs, config: Config) -> StageResult:
    tic = time.perf_counter()
    spec, robot = problem.spec.stages.reference, problem.robot
    assert spec is not None  # the runner runs this stage only when the problem names it
    if spec.kind == "cubic":
        breaks, dense = np.array([0.0, spec.duration]), cubic_dense(problem.q0, problem.qf, spec.duration)
        label = f"cubic reference, T = {spec.duration:g} s"
        ref = reference_from_cubic(robot, problem.q0, problem.qf, spec.duration)
    else:
        sps = spec.setpoints or []  # the schema requires them for kind setpoints
        breaks, dense = _setpoints(sps)
        ref = reference_from_setpoints(robot, breaks, [sp.q for sp in sps])
        label = "set points " + ", ".join(f"{per_joint(sp.q)} until {sp.until:g} s" for sp in sps)
    plan = from_dense(robot, breaks, dense, config.simulate.samples, label)
    Q = plan.Q
    summary = {"kind": spec.kind, "T": float(breaks[-1]), "feedforward_peak": per_joint(np.max(np.abs(Q), axis=0))}
    if problem.limits is not None:
        summary["feedforward_within_limits"] = bool(np.all(np.max(np.abs(Q), axis=0) <= problem.limits * (1 + 1e-9)))
    return PlanResult("reference", "ok", "", time.perf_counter() - tic, {}, summary, trajectories={"plan": plan},
                      plan=Plan(plan, Feedforward(robot, plan), ref, verdict=verdict.GIVEN_REFERENCE, method=label))
