"""A feasible plan for a feasible task when no bang-bang structure refines (TimeOptimal.retimed_fallback).

The task: a planar 2R arm (point masses, the chapter's exercise 8 arm) turned one full revolution at
the shoulder, rest to rest. Its direct solutions are bang-bang with short phases that the refinement
did not converge on (here it is switched off, so that the fallback is what runs), and the 120-interval direct torques, integrated open loop, miss the goal by
2.8e-4 of the state scale: before the fallback the stage failed (exit 3) on a feasible task.
"""

from __future__ import annotations

import numpy as np
import pytest

import pipeline

TASK = {
    "title": "2R arm, one full turn of the shoulder", "source": "a user's task (issue 30)",
    "robot": {"model": "planar_2r", "params": {"m1": 1.0, "m2": 1.0, "l1": 1.0, "l2": 1.0},
              "torque_limits": [100, 100]},
    "task": {"start": {"q": [0, 0], "qd": [0, 0]}, "goal": {"q": ["360 deg", 0], "qd": [0, 0]}},
    "stages": {"optimal": {}},
    # no refinement: the path this file tests. With it, the 120-interval grid's structure refines and
    # the task is certified (TimeOptimal.refine_finer after the coarse structure fails)
    "config": {"optimal": {"refine": False}},
}


@pytest.fixture(scope="module")
def solved():
    problem = pipeline.load(TASK)
    return problem, pipeline.run(problem, stages=["optimal"]).stages["optimal"]


def test_full_turn_gets_a_plan_within_the_limits_that_reaches_the_goal(solved):
    problem, st = solved
    assert st.status == "warning", st.message  # a plan, not certified: the message says why
    assert "re-timed within the torque limits" in st.message
    plan = st.plan.trajectory
    # every torque within its limit on the plan's samples (the re-timing's guarantee)
    assert np.all(np.max(np.abs(plan.Q), axis=0) <= problem.limits * (1 + 1e-9))
    # the plan's own motion ends at the goal, at rest
    q, qd = plan.final()
    np.testing.assert_allclose(q, problem.xf[:2], rtol=0, atol=1e-6)
    np.testing.assert_allclose(qd, problem.xf[2:], rtol=0, atol=1e-6)


def test_full_turn_plan_is_within_half_a_percent_of_rockit(solved):
    # an independent direct solution: rockit, multiple shooting (RK4, M = 2) on N = 100 and 200
    # intervals, from the straight-line guess; its grid error is estimated by the N = 100 -> 200
    # change. The fallback's T may exceed the optimum (it is a re-timed direct path, not an
    # optimum) but by at most 0.5 % (issue 30, target 3c), and cannot beat it beyond the grid error.
    rockit = pytest.importorskip("rockit")
    problem, st = solved
    Ts = {}
    for N in (100, 200):
        ocp = rockit.Ocp(T=rockit.FreeTime(0.6))
        x, u = ocp.state(4), ocp.control(2)
        ocp.set_der(x, problem.robot.fn.ode(x, u))
        ocp.subject_to(-problem.limits <= (u <= problem.limits))
        ocp.subject_to(ocp.at_t0(x) == problem.x0)
        ocp.subject_to(ocp.at_tf(x) == problem.xf)
        ocp.add_objective(ocp.T)
        ocp.solver("ipopt", {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-10})
        ocp.method(rockit.MultipleShooting(N=N, M=2, intg="rk"))
        ocp.set_initial(x, np.linspace(problem.x0, problem.xf, N + 1).T)
        Ts[N] = float(ocp.solve().value(ocp.T))
    err = abs(Ts[100] - Ts[200])
    T = st.plan.T
    assert T <= Ts[200] * 1.005 + err
    assert T >= Ts[200] - 2 * err
