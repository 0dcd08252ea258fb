"""The folding start for a joint turned far (optimal.fold, issue 30 item 3c).

References: the least inertia of a textbook 2R shoulder in closed form; rockit
(benchmarks/rockit_ocp.py via benchmarks/corpus.py ``reference``: MultipleShooting RK4 M=2,
IPOPT, N = 100 and N = 200, written apart from the pipeline) for a 2R arm built here (not a
corpus task), the N = 200 T with its error |T_100 - T_200|, computed once and copied here.
"""

from __future__ import annotations

import numpy as np
import pytest

import pipeline
from pipeline.optimal import fold
from pipeline.robots.textbook import Planar2R, PlanarPR

P2R = {"m1": 0.9, "m2": 1.3, "l1": 1.4, "l2": 0.8}


def test_the_folded_pose_of_a_2r_shoulder_is_the_closed_form():
    # D11 = m1 l1^2 + m2 (l1^2 + 2 l1 l2 cos th2 + l2^2) (point masses at the link ends): least at
    # th2 = pi, D11 = m1 l1^2 + m2 (l1 - l2)^2; the representative nearest the given th2 = 1.0 is pi
    robot = Planar2R(P2R)
    z, D = fold.folded_pose(robot, np.array([0.3, 1.0]), 0, [1])
    assert z[0] == pytest.approx(np.pi, abs=1e-5)
    assert D == pytest.approx(0.9 * 1.4**2 + 1.3 * (1.4 - 0.8) ** 2, rel=1e-9)
    z, _ = fold.folded_pose(robot, np.array([0.3, -2.0]), 0, [1])
    assert z[0] == pytest.approx(-np.pi, abs=1e-5)  # -pi is nearer -2 than pi is


def test_the_guess_starts_and_ends_at_the_task_and_holds_the_fold_between():
    robot = Planar2R(P2R)
    x0, xf, lim = np.array([0.0, 1.0, 0.0, 0.0]), np.array([-13.0, 1.4, 0.0, 0.0]), np.array([45.0, 25.0])
    label, T0, X, U = fold.fold_guess(robot, x0, xf, lim, 24)
    assert label == "fold for theta1 (exact Hessian)"
    np.testing.assert_allclose(X[0], x0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(X[-1], xf, rtol=0, atol=1e-15)
    np.testing.assert_allclose(X[6:19, 1], np.pi, rtol=0, atol=1e-5)  # s in [1/4, 3/4]: folded
    np.testing.assert_allclose(X[:, 0], np.linspace(0.0, -13.0, 25), rtol=0, atol=1e-12)  # the shoulder's line
    assert np.all(U[:12, 0] == -45.0) and np.all(U[12:, 0] == 45.0)  # towards the goal, then braking
    # T0 = 1.3 x the folded spin 2 sqrt(13 D / 45), D = 0.9 1.4^2 + 1.3 0.6^2 (folding takes less here)
    D = 0.9 * 1.4**2 + 1.3 * 0.6**2
    assert T0 == pytest.approx(1.3 * 2 * np.sqrt(13.0 * D / 45.0), rel=1e-6)


def test_no_fold_where_it_cannot_pay():
    lim = np.array([45.0, 25.0])
    # under half a turn
    assert fold.fold_guess(Planar2R(P2R), np.zeros(4), np.array([3.0, 0.0, 0.0, 0.0]), lim, 24) is None
    # the elbow turned far: no other joint changes its inertia D22 = m2 l2^2
    assert fold.fold_guess(Planar2R(P2R), np.zeros(4), np.array([0.0, 9.0, 0.0, 0.0]), lim, 24) is None
    # a PR arm: the one revolute joint has no revolute joint to fold
    pr = PlanarPR({"m1": 1.0, "m2": 1.0, "l2": 1.0})
    assert fold.fold_guess(pr, np.zeros(4), np.array([0.0, 9.0, 0.0, 0.0]), lim, 24) is None


def test_a_2r_shoulder_turned_twice_gets_rockits_basin():
    # the shoulder turned by 13 rad (2.07 turns), rest to rest. rockit: T_100 = 1.7916745961,
    # T_200 = 1.7914965286 (error 1.78e-4). Without the folding start the stage's answer was 2.2027 s
    # (+23 %, measured on this task): every straight-line and sign-pattern start stops in a basin
    # where the elbow does not fold. Issue 30 item 3c: an uncertified T at most 0.5 % above the reference
    doc = {"title": "fold", "source": "tests/test_fold.py",
           "robot": {"model": "planar_2r", "params": P2R, "torque_limits": [45.0, 25.0]},
           "task": {"start": {"q": [0.0, 1.0], "qd": [0.0, 0.0]}, "goal": {"q": [-13.0, 1.4], "qd": [0.0, 0.0]}},
           "stages": {"optimal": {}}}
    p = pipeline.load(doc)
    st = pipeline.run(p, stages=["optimal"]).stages["optimal"]
    assert st.status in ("ok", "warning") and st.plan is not None
    T_ref, T_err = 1.791496528553235, 0.00017806755815175102
    assert T_ref - T_err <= st.plan.T <= T_ref * 1.005
    q, qd = st.plan.trajectory.final()
    assert np.max(np.abs(np.concatenate([q, qd]) - p.xf)) < 1e-4
    assert np.max(np.abs(st.plan.trajectory.Q) / p.limits) <= 1 + 1e-6
    assert any(r["guess"].startswith("fold for theta1") for r in st.summary["multistart"])


def test_a_collocation_plan_that_loses_time_to_its_path_is_meshed():
    # exercise 8's 2R arm on 8 uniform collocation intervals (from a straight line): a switch
    # falls inside an interval, whose cubic needs more torque there than the limit, so the re-timed
    # plan is longer than its solution by more than PLAN_LOSS. Refined on its own mesh
    # (TimeOptimal.meshed_plan) the plan is shorter, still within the limits at the goal, and never
    # below T* (tests/reference/planar_2r.py: scipy shooting on the switching times, the independent
    # optimum, 0.39984 s); this start's basin lies about 1 % above it (measured: mesh T 0.40383 s)
    from types import SimpleNamespace

    from pipeline.optimal.solve import PLAN_LOSS, TimeOptimal
    from pipeline.optimal.state_limited import collocation_plan
    from pipeline.optimal.structure import MotionTask

    p = pipeline.load("exercise_08")
    x0, xf, lim = p.x0, p.xf, p.limits
    s = TimeOptimal(p.robot, lim, x0, xf, p.config.optimal, p.config.simulate, cubic=False)
    t = np.linspace(0.0, 0.5, 9)
    line = x0[None, :2] + (t / 0.5)[:, None] * (xf - x0)[None, :2]
    X = np.hstack([line, np.tile((xf[:2] - x0[:2]) / 0.5, (9, 1))])
    d = s.collocation_primary(SimpleNamespace(t=t, X=X, U=np.zeros((8, 2)), A=None, T=0.5), 8)
    plain, *_ = collocation_plan(p.robot, d, MotionTask.of(x0, xf, lim), 400, "test")
    assert plain.T > d.T * (1 + PLAN_LOSS)  # the premise: the uniform grid's plan loses time
    cand = s.plan_for(None, d)
    assert any("refined on its own mesh" in n for n in s.plan_notes), s.plan_notes
    from tests.reference import planar_2r

    T_star = planar_2r.time_optimal()["T_star"]
    assert T_star * (1 - 1e-9) <= cand.T < plain.T
    assert cand.T <= T_star * 1.02
    q, qd = cand.trajectory.final()
    np.testing.assert_allclose(np.concatenate([q, qd]), xf, rtol=0, atol=1e-6)
    assert np.max(np.abs(cand.trajectory.Q) / lim) <= 1 + 1e-6
