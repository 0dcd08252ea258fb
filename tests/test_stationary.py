"""Newton on the refinement's KKT conditions (optimal.stationary).

A planar PR arm turned two turns (seed-0 corpus task planar_pr-033: the structure has 8 phases
for 4 end conditions, so 4 durations are free and the optimiser's tolerance decides how close to
the optimality conditions it stops). The refined optimum is moved along its feasible set (the end
conditions still hold, T grows only quadratically) so that the maximum principle's conditions
fail by ~1e-5; Newton must bring them back to ~1e-10, the independent check (costate integration,
optimal.pmp) must then pass, and T must agree with rockit's (benchmarks/corpus_references_seed0.json:
rockit multiple shooting, N = 200, T 0.7497118246968896 s, its error |T_100 - T_200| = 3.40e-05 s).
"""

from __future__ import annotations

import numpy as np
import pytest

import pipeline
from pipeline.optimal.bangbang import _shooting, refine
from pipeline.optimal.direct import DirectOCP, time_estimate
from pipeline.optimal.pmp import verify_bang_bang
from pipeline.optimal.stationary import stationary
from pipeline.optimal.structure import MotionTask, Refined, RefineSettings, Structure, rk6_steps

DOC = {"title": "PR arm, two turns", "source": "seed-0 corpus task planar_pr-033 (benchmarks/corpus.py)",
       "robot": {"model": "planar_pr", "params": {"m1": 1.9766, "m2": 1.6764, "l2": 0.7006},
                 "torque_limits": [90.2564, 44.5109]},
       "task": {"start": {"q": [0.0, -2.853544], "qd": [0.0, 0.0]}, "goal": {"q": [-0.972029, 10.958579], "qd": [0.0, 0.0]}},
       "stages": {"optimal": {}}}
SIGNS = [[1, 1], [-1, 1], [1, 1], [-1, 1], [-1, -1], [1, -1], [-1, -1], [1, -1]]  # read off the direct solution
GUESS = [0.052, 0.174, 0.141, 0.015, 0.0013, 0.049, 0.184, 0.134]  # s, rounded: a guess, not an answer
ROCKIT_T, ROCKIT_ERR = 0.7497118246968896, 3.3959883475431774e-05


@pytest.fixture(scope="module")
def setup():
    p = pipeline.load(DOC)
    c = p.config.optimal
    xs = DirectOCP.state_scale(p.x0, p.xf, time_estimate(p.robot, p.x0, p.xf, p.limits))
    settings = RefineSettings(steps=c.refine_steps, tol=c.refine_tol, max_step=c.refine_max_step, x_scale=xs)
    rf = refine(p.robot, p.x0, p.xf, p.limits, Structure(np.array(SIGNS, float), np.array(GUESS), True),
                steps=c.refine_steps, tol=c.refine_tol, max_step=c.refine_max_step, x_scale=xs)
    assert rf.success, rf.status
    return p, settings, MotionTask.of(p.x0, p.xf, p.limits, xs), rf


def _moved(p, task: MotionTask, settings: RefineSettings, rf: Refined, size: float) -> Refined:
    """rf's durations moved by ``size`` x T along the feasible set: a null-space step of the end
    conditions' Jacobian, then minimum-norm Gauss-Newton steps back onto them."""
    st = rf.structure
    U = st.signs * p.limits[None, :]
    residual, jac = _shooting(p.robot, task, U, rk6_steps(st.durations, settings.steps, settings.max_step))
    _, A = jac(st.durations)
    null = np.linalg.svd(A)[2][-1]  # a direction the 4 end conditions do not see (8 phases)
    tau = st.durations + size * rf.T * null / np.max(np.abs(null))
    for _ in range(8):
        tau = tau - np.linalg.lstsq(jac(tau)[1], residual(tau), rcond=None)[0]
    assert np.all(tau > 0) and np.max(np.abs(residual(tau))) <= 1e-12
    return Refined(Structure(st.signs.copy(), tau, True), float(tau.sum()), float(np.max(np.abs(residual(tau)))),
                   0, "moved", 0.0, True)


def test_newton_restores_the_optimality_conditions(setup):
    p, settings, task, rf = setup
    moved = _moved(p, task, settings, rf, 1e-3)
    before = verify_bang_bang(p.robot, p.x0, moved.structure, p.limits, xf=p.xf)
    assert not before.ok and before.residual_switch > 1e-6  # the precondition: the check sees the move
    assert moved.T > rf.T  # off the optimum along the feasible set, T grows

    polished = stationary(p.robot, task, moved, settings)
    assert polished is not None
    after = verify_bang_bang(p.robot, p.x0, polished.structure, p.limits, xf=p.xf)
    assert after.ok, after.message
    assert after.residual_switch <= 1e-9 and after.hamiltonian_max_dev <= 1e-9
    # T is stationary at the optimum: the refinement's own T (its conditions met to ~1e-6) lies
    # within ~(1e-6)^2 relative of it
    assert abs(polished.T - rf.T) <= 1e-10
    # the independent reference: rockit's T within its own error
    assert abs(polished.T - ROCKIT_T) <= ROCKIT_ERR


def test_square_structure_is_left_alone(setup):
    p, settings, task, rf = setup
    square = Refined(Structure(rf.structure.signs[:4].copy(), rf.structure.durations[:4].copy(), True), rf.T,
                     rf.residual, 0, "four phases", 0.0, True)
    assert stationary(p.robot, task, square, settings) is None  # 4 phases, 4 end conditions: nothing free



def test_the_stage_certifies_through_the_newton_step():
    # the whole optimal stage on the same task: its refinement stops short of the optimality
    # conditions (measured: switching function 1.2e-6 against the check's 1e-6), the Newton step
    # (TimeOptimal.stationary_step) is what certifies it; T against rockit as above
    st = pipeline.run(pipeline.load(DOC), stages=["optimal"]).stages["optimal"]
    assert st is not None and st.status == "ok", st.message
    assert st.plan.verdict.verified
    assert "Newton on its KKT conditions" in st.message
    assert abs(st.plan.T - ROCKIT_T) <= ROCKIT_ERR
