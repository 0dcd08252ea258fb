"""A feasible plan for a task whose goal moves (issue 30 item 3a): the collocation fallback
(optimal.solver_base.SolverBase.feasible_collocation) and the re-timing that keeps the end
velocities (optimal.state_limited.retimed_pinned).

The failure it fixes: a minimum-time motion rides its limits at the nodes and overshoots them
between; the old plan slowed it uniformly, which also slows a moving goal's velocity, so the plan
missed the goal (3R chains of the corpus with a non-zero goal velocity: exit 3). The tasks here
are a free mass, whose time-optimal motion to a moving goal is known in closed form.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import pipeline
from pipeline.optimal import solver_base
from pipeline.optimal import state_limited as sl
from pipeline.optimal.records import OptimalTask
from pipeline.optimal.solve import TimeOptimal
from pipeline.optimal.state_limited import CollocationMotion, StateLimitedOptimal
from pipeline.optimal.structure import MotionTask
from pipeline.robots.textbook import MassSpringDamper

M, QMAX = 2.0, 8.0  # a free mass: acceleration limit a = QMAX / M = 4


def _bang_bang_T(d: float, vf: float, a: float) -> float:
    """Least time of x'' = f, |f| <= a, from rest at 0 to (d, vf), vf^2 < 2 a d: full thrust to the
    peak speed v1 then full brake to vf, v1^2 = a d + vf^2 / 2 (the two parabolas meet)."""
    v1 = np.sqrt(a * d + vf**2 / 2)
    return float(v1 / a + (v1 - vf) / a)


@pytest.fixture(scope="module")
def problem():
    return pipeline.load("exercise_06")


def test_retimed_pinned_keeps_a_moving_goal_and_the_limits(problem):
    # q = 1.8 t^2 on [0, 1] (qdd = 3.6, 90 % of the limit): from rest to q = 1.8 at qd = 3.6. Along
    # this monotone path the fastest timing is the bang-bang one of the mass, T* = _bang_bang_T
    robot = MassSpringDamper({"m": M, "c": 0.0, "k": 0.0})
    t = np.linspace(0.0, 1.0, 5)
    X = np.column_stack([1.8 * t**2, 3.6 * t])
    direct = SimpleNamespace(t=t, X=X, A=np.full((4, 2, 1), 3.6), U=np.zeros((4, 1)), T=1.0)
    cand, retimed_T, alpha, _ = sl.collocation_plan(robot, direct, MotionTask.of([0.0, 0.0], [1.8, 3.6], [QMAX]),
                                                    400, "test")
    T_star = _bang_bang_T(1.8, 3.6, QMAX / M)
    assert retimed_T is not None and alpha == 1.0  # TOPP-RA's timing, no uniform slow-down (it would slow qd(T))
    # the re-timing is no faster than the optimum and within TOPP-RA's grid error of it (1 %)
    assert T_star * (1 - 1e-9) <= cand.T <= T_star * 1.01
    q, qd = cand.trajectory.final()
    np.testing.assert_allclose([q[0], qd[0]], [1.8, 3.6], rtol=0, atol=1e-8)  # the moving goal itself
    assert np.max(np.abs(cand.trajectory.Q)) <= QMAX * (1 + 1e-9)


def test_a_uniform_slow_down_of_a_moving_start_counts_as_a_miss(problem, monkeypatch):
    # q = 4.4 t - 2.2 t^2 on [0, 1]: the mass from (0, 4.4) to rest at 2.2, braking at qdd = -4.4,
    # i.e. 8.8 N > QMAX = 8: some slow-down alpha > 1 is needed. With TOPP-RA failing (replaced
    # here), the plan is q(t / alpha), which leaves the start at 4.4 / alpha, not 4.4 (the old
    # plan did that unnoticed: corpus task chain_3r-014 began at qd(0) / 2.2). The goal, at rest,
    # is kept, so the whole miss is the start's: (4.4 - 4.4 / alpha) / its velocity scale
    from pipeline.optimal.direct import DirectOCP

    robot = MassSpringDamper({"m": M, "c": 0.0, "k": 0.0})
    t = np.linspace(0.0, 1.0, 5)
    X = np.column_stack([4.4 * t - 2.2 * t**2, 4.4 - 4.4 * t])
    direct = SimpleNamespace(t=t, X=X, A=np.full((4, 2, 1), -4.4), U=np.zeros((4, 1)), T=1.0)
    monkeypatch.setattr(sl, "retimed_within", lambda *a, **k: None)
    cand, retimed_T, alpha, notes = sl.collocation_plan(robot, direct, MotionTask.of([0.0, 4.4], [2.2, 0.0], [QMAX]),
                                                        400, "test")
    assert retimed_T is None and alpha > 1.0
    # the least alpha with 8.8 / alpha^2 <= 8 (1 - 1e-5) (time_scale's margin), bisected to 1e-10
    assert alpha == pytest.approx(np.sqrt(8.8 / (8.0 * (1 - 1e-5))), rel=1e-9)
    assert cand.trajectory.qd[0, 0] == pytest.approx(4.4 / alpha, rel=1e-9)
    xs = DirectOCP.state_scale(np.array([0.0, 4.4]), np.array([2.2, 0.0]), 1.0)
    assert cand.miss == pytest.approx((4.4 - 4.4 / alpha) / xs[1], rel=1e-9)
    assert any("leaves the moving start" in n for n in notes)


def test_a_slowed_own_motion_never_replaces_a_retiming_that_keeps_a_moving_goal(problem):
    # The mass (a = QMAX / M = 4 m/s^2) along a collocation motion accelerating at 4.4 on [0, 0.25]
    # (10 % beyond the limit at the nodes too) and at 2.0 after, to the moving goal x(1) (below). Its
    # own motion holds the limit only slowed by alpha = sqrt(4.4 / (4 (1 - 1e-5))) (time_scale's
    # margin), which ends at qd(T) = 2.6 / alpha; TOPP-RA's re-timing of the path keeps qd(T) = 2.6
    # (sd = 1 at a moving end). With a room so wide that the own motion would be preferred for its
    # smooth torques, the re-timing must still be the plan (corpus ur5-003 missed its goal velocity
    # by 0.02 rad/s so). Reference: the integrals of the piecewise-constant acceleration, by hand
    robot = MassSpringDamper({"m": M, "c": 0.0, "k": 0.0})
    t = np.linspace(0.0, 1.0, 5)
    acc = np.array([4.4, 2.0, 2.0, 2.0])
    qd = np.concatenate([[0.0], np.cumsum(acc * 0.25)])
    q = np.concatenate([[0.0], np.cumsum(qd[:-1] * 0.25 + acc * 0.25**2 / 2)])
    assert (q[-1], qd[-1]) == pytest.approx((1.525, 2.6), rel=1e-12)  # 0.1375 + 0.825 + 0.5625; 1.1 + 1.5
    direct = SimpleNamespace(t=t, X=np.column_stack([q, qd]), A=np.repeat(acc[:, None, None], 2, axis=1),
                             U=np.zeros((4, 1)), T=1.0)
    task = MotionTask.of([0.0, 0.0], [1.525, 2.6], [QMAX])
    own = sl.RetimedMotion(robot, CollocationMotion(robot, direct), t, np.ones(5), np.zeros(4), t)
    assert sl.time_scale(robot, own, [QMAX], None) == pytest.approx(np.sqrt(4.4 / (4 * (1 - 1e-5))), rel=1e-9)
    cand, retimed_T, alpha, _ = sl.collocation_plan(robot, direct, task, 400, "test", smooth_room=1.0)
    assert retimed_T is not None and alpha == 1.0
    qT, qdT = cand.trajectory.final()
    np.testing.assert_allclose([qT[0], qdT[0]], [1.525, 2.6], rtol=0, atol=1e-8)
    assert np.max(np.abs(cand.trajectory.Q)) <= QMAX * (1 + 1e-9)


def _mass_task(vel):
    robot = MassSpringDamper({"m": M, "c": 0.0, "k": 0.0})
    return robot, OptimalTask(robot, [QMAX], [0.0, 0.0], [1.8, 3.6], vel)


def _guess(N: int) -> SimpleNamespace:
    t = np.linspace(0.0, 1.0, N + 1)
    X = np.column_stack([1.8 * t**2, 3.6 * t])
    return SimpleNamespace(t=t, X=X, U=np.full((N, 1), 7.2), A=None, T=1.0)


@pytest.mark.parametrize("solver", ["state_limited", "torque_only"])
def test_feasible_collocation_reaches_a_moving_goal_within_the_limits(problem, solver):
    # the mass to (1.8 m, 3.6 m/s): the minimum-time collocation motion is bang-bang on its limit up
    # to the goal, so no re-timing of it holds the limit between the nodes and keeps qd(T); the
    # fallback tightens the limit until one does. Reference: the closed-form optimum T*
    robot, task = _mass_task([10.0] if solver == "state_limited" else None)
    c = problem.config.optimal.model_copy(update={"grid": 20, "fallback_grid": 20})
    s = (StateLimitedOptimal(task, c, problem.config.simulate) if solver == "state_limited"
         else TimeOptimal(robot, task.limits, task.x0, task.xf, c, problem.config.simulate, cubic=False))
    found = s.feasible_collocation(_guess(20), 20)
    assert found is not None and found.feasible
    cand = found.cand
    q, qd = cand.trajectory.final()
    np.testing.assert_allclose([q[0], qd[0]], [1.8, 3.6], rtol=0, atol=1e-6)
    assert np.max(np.abs(cand.trajectory.Q)) <= QMAX * (1 + solver_base.LIMIT_TOL)
    T_star = _bang_bang_T(1.8, 3.6, QMAX / M)
    # no faster than the optimum; slower by at most the margin's share (T ~ 1 / sqrt(1 - margin))
    # plus the 20-interval grid's error (a switch inside an interval: 1 / N of T*)
    assert T_star * (1 - 1e-9) <= cand.T <= T_star * (1 + found.margin + 1 / 20)
    assert found.T_untightened is None or found.T_untightened >= T_star * (1 - 1 / 20)



def test_feasible_collocation_stays_on_a_refined_mesh(problem):
    # The same moving goal from a collocation solution on an uneven mesh (optimal.mesh.solve_on,
    # 16 intervals, finer towards the goal): the tightened re-solves keep that mesh (resampled onto
    # a uniform grid, a mesh optimum is no longer one, and IPOPT crawled on the UR5: corpus ur5-003),
    # and the plan reaches the goal within the limit. Reference: the closed-form optimum T*
    from pipeline.optimal.mesh import MeshSettings, solve_on

    robot, task = _mass_task([10.0])
    h = np.linspace(2.0, 1.0, 16)
    fractions = h / h.sum()
    guess = _guess(16)
    mesh_t = np.concatenate([[0.0], np.cumsum(fractions)])
    X = np.column_stack([1.8 * mesh_t**2, 3.6 * mesh_t])
    first, _ = solve_on(robot, MotionTask.of(task.x0, task.xf, task.limits, vel=task.vel), None,
                        (X, guess.U, None), 1.0, fractions, MeshSettings(regularization=0.0))
    assert solver_base.on_a_mesh(first.t) and not solver_base.on_a_mesh(guess.t)
    s = StateLimitedOptimal(task, problem.config.optimal, problem.config.simulate)
    found = s.feasible_collocation(first, first=1)
    assert found is not None and found.feasible and found.margin > 0
    np.testing.assert_allclose(np.diff(found.direct.t) / found.direct.T, fractions, rtol=1e-9)
    q, qd = found.cand.trajectory.final()
    np.testing.assert_allclose([q[0], qd[0]], [1.8, 3.6], rtol=0, atol=1e-6)
    assert np.max(np.abs(found.cand.trajectory.Q)) <= QMAX * (1 + solver_base.LIMIT_TOL)
    T_star = _bang_bang_T(1.8, 3.6, QMAX / M)
    # as above: no faster than T*, slower by at most the margin's share and one (largest) interval
    assert T_star * (1 - 1e-9) <= found.cand.T <= T_star * (1 + found.margin + fractions.max())

def test_tightened_limits_keep_the_ends(problem):
    # torque limits x (1 - m); each finite state bound moved in by m x its half-span, never past an end
    robot = MassSpringDamper({"m": M, "c": 0.0, "k": 0.0})
    task = OptimalTask(robot, [QMAX], [0.0, 0.0], [1.0, 3.6], [4.0], [[-2.0, 1.0]])
    s = StateLimitedOptimal(task, problem.config.optimal, problem.config.simulate)
    lim, (lo, hi) = s.tightened(0.1)
    np.testing.assert_allclose(lim, [7.2], rtol=1e-15)
    # position [-2, 1]: half-span 1.5, moved in by 0.15 -> [-1.85, 0.85], but the goal q = 1 stays inside
    # velocity [-4, 4]: half-span 4, moved in by 0.4 -> [-3.6, 3.6], the goal's 3.6 on the bound
    np.testing.assert_allclose(lo, [-1.85, -3.6], rtol=1e-15)
    np.testing.assert_allclose(hi, [1.0, 3.6], rtol=1e-15)
    assert s.tightened(0.0)[1] is s.bounds


def test_moving_ends():
    robot = MassSpringDamper({"m": M, "c": 0.0, "k": 0.0})
    X = np.array([[0.0, 0.0], [1.0, 2.0]])
    m = CollocationMotion(robot, SimpleNamespace(t=np.array([0.0, 1.0]), X=X, A=np.zeros((1, 2, 1))))
    assert sl.moving_ends(m) == (False, True)


# ---- the rounds, with the numerical calls replaced by recorders ---------------------------------

def test_feasible_collocation_tightens_until_a_plan_holds(problem, monkeypatch):
    # rounds: margin 0 (its plan misses), 1e-3 (its path cannot be timed: OptimalFailed), 4e-3 (holds);
    # each solve warm-started from the last round's solution, T_untightened from the margin-0 round
    from pipeline.optimal.records import OptimalFailed

    robot, task = _mass_task([10.0])
    s = StateLimitedOptimal(task, problem.config.optimal, problem.config.simulate)
    calls = []

    def solve(direct, N, margin):
        calls.append((direct.T, N, margin))
        return SimpleNamespace(T=1.0 + margin, U=np.zeros((4, 1)), A=np.zeros((4, 2, 1)))

    def plan(refined, d):
        s.notes.append(f"round {d.T - 1.0:g}")
        if d.T == 1.0 + 1e-3:
            raise OptimalFailed("no slow-down holds them")
        return SimpleNamespace(T=d.T, miss=0.0 if d.T == 1.0 + 4e-3 else 1.0)

    monkeypatch.setattr(s, "collocation_primary", solve)
    monkeypatch.setattr(s, "plan_for", plan)
    monkeypatch.setattr(s, "feasible", lambda cand: cand.miss == 0.0)
    found = s.feasible_collocation(SimpleNamespace(T=0.9), 30)
    assert found is not None and found.feasible and found.margin == 4e-3
    assert calls == [(0.9, 30, 0.0), (1.0, None, 1e-3), (1.001, None, 4e-3)]
    assert found.T_untightened == 1.0 and found.cand.T == 1.004
    assert s.notes == ["round 0.004"]  # the plan notes of the returned round only
    # a tightened solve that fails ends the rounds: the last plan is returned, not feasible
    from pipeline.spec.faults import SolverError

    def failing(direct, N, margin):
        if margin > 0:
            raise SolverError("infeasible")
        return solve(direct, N, margin)

    monkeypatch.setattr(s, "collocation_primary", failing)
    found = s.feasible_collocation(SimpleNamespace(T=0.9), 30)
    assert found is not None and not found.feasible and found.margin == 0.0
    # starting at the second margin (the caller's plan was the untightened round): no T_untightened
    monkeypatch.setattr(s, "collocation_primary", solve)
    calls.clear()
    found = s.feasible_collocation(SimpleNamespace(T=0.9), None, first=2)
    assert [c[2] for c in calls] == [4e-3] and found is not None and found.T_untightened is None


def test_within_speed_raises_T0_to_keep_the_cubic_within_the_velocity_limit(problem):
    # the mass from 0 to 6 m at |qd| <= 2: the cubic's peak speed 1.5 dq / T0 is the limit at
    # T0 = 1.5 * 6 / 2 = 4.5 s; a longer T0 is kept, a shorter raised to it
    robot = MassSpringDamper({"m": M, "c": 0.0, "k": 0.0})
    task = OptimalTask(robot, [QMAX], [0.0, 0.0], [6.0, 0.0], [2.0])
    s = StateLimitedOptimal(task, problem.config.optimal, problem.config.simulate)
    lo, hi = s.bounds
    U = np.zeros((10, 1))
    label, T0, X, _ = s.within_speed("x", 1.0, np.zeros((11, 2)), U, lo, hi)
    assert label == "x" and T0 == pytest.approx(4.5, rel=1e-15)
    assert np.max(np.abs(X[:, 1])) == pytest.approx(2.0, rel=1e-12)  # the peak at the midpoint node
    np.testing.assert_allclose(X[[0, -1], 0], [0.0, 6.0], rtol=0, atol=1e-15)
    assert s.within_speed("x", 5.0, np.ones((11, 2)), U, lo, hi)[1] == 5.0


def test_multistart_by_collocation_when_no_shooting_start_converges(problem, monkeypatch):
    robot, task = _mass_task([10.0])
    s = StateLimitedOptimal(task, problem.config.optimal.model_copy(update={"transcription": "auto"}),
                            problem.config.simulate)
    from pipeline.optimal.direct import CollocationOCP
    from pipeline.optimal.records import StartRow

    kinds = []

    def starts(guesses, ocp):
        kinds.append(isinstance(ocp, CollocationOCP))
        if not kinds[-1]:
            return [StartRow("a", "Maximum_Iterations_Exceeded", direct=SimpleNamespace(success=False, T=1.0))]
        return [StartRow("a", "Solve_Succeeded", direct=SimpleNamespace(success=True, T=1.2))]

    monkeypatch.setattr(s, "solve_starts", starts)
    rows, best = s.multistart()
    assert kinds == [False, True] and best.T == 1.2
    assert "solved by collocation instead" in s.notes[-1]


def _falling_T() -> float:
    """Least time along q from 0 (at rest) to 1 rad at qd = 2 rad/s of the inverted pendulum
    q'' = Q + 9.81 sin q, |Q| <= 5 (m = l = 1): the phase-plane envelope of full thrust from the
    start, v^2 / 2 = 5 q + 9.81 (1 - cos q), and full brake into the goal,
    v^2 / 2 = 2 + 5 (1 - q) - 9.81 (cos q - cos 1), T* = int dq / v, switching where they meet."""
    from scipy.integrate import quad
    from scipy.optimize import brentq

    def v_f(q):
        return np.sqrt(2 * (5 * q + 9.81 * (1 - np.cos(q))))

    def v_b(q):
        return np.sqrt(2 * (2 + 5 * (1 - q) - 9.81 * (np.cos(q) - np.cos(1.0))))

    qs = brentq(lambda q: v_f(q) - v_b(q), 1e-6, 1.0)
    return quad(lambda q: 1 / v_f(q), 0, qs)[0] + quad(lambda q: 1 / v_b(q), qs, 1.0)[0]


def test_a_path_no_slow_down_times_is_retimed_within_the_limits():
    # q = t^2 on [0, 1] for the inverted pendulum, |Q| <= 5 N m: near q = 1 gravity (9.81 sin q up to
    # 8.25 N m) is beyond the limit, so no uniform slow-down holds it (time_scale = inf, the plan
    # failed before: corpus chain_3r-010), but a timing that falls fast enough there does, to the
    # moving goal (1 rad, 2 rad/s). Reference: the phase-plane optimum along the path (_falling_T)
    from pipeline.robots.textbook import InvertedPendulum

    pend = InvertedPendulum({"m": 1.0, "l": 1.0})
    t = np.linspace(0.0, 1.0, 9)
    direct = SimpleNamespace(t=t, X=np.column_stack([t**2, 2 * t]), A=np.full((8, 2, 1), 2.0),
                             U=np.zeros((8, 1)), T=1.0)
    assert sl.time_scale(pend, CollocationMotion(pend, direct), [5.0], None) == float("inf")
    cand, retimed_T, alpha, _ = sl.collocation_plan(pend, direct, MotionTask.of([0.0, 0.0], [1.0, 2.0], [5.0]),
                                                    400, "test")
    assert alpha == 1.0 and retimed_T is not None
    q, qd = cand.trajectory.final()
    np.testing.assert_allclose([q[0], qd[0]], [1.0, 2.0], rtol=0, atol=1e-8)
    assert np.max(np.abs(cand.trajectory.Q)) <= 5.0 * (1 + 1e-9)
    T_star = _falling_T()
    assert T_star * (1 - 1e-9) <= cand.T <= T_star * 1.01  # TOPP-RA's grid: within 1 % of the envelope


def test_torque_only_plan_that_cannot_be_timed_goes_to_the_rounds(problem, monkeypatch):
    # TimeOptimal.plan_or_fallback: a collocation motion whose path no slow-down times (OptimalFailed)
    # is handed to the tightened rounds, starting past the untightened one on its own grid
    from pipeline.optimal.records import OptimalFailed

    robot, task = _mass_task(None)
    c = problem.config.optimal.model_copy(update={"grid": 20, "fallback_grid": 20})
    s = TimeOptimal(robot, task.limits, task.x0, task.xf, c, problem.config.simulate, cubic=False)

    def plan_for(refined, direct=None, key=None):
        raise OptimalFailed("no slow-down up to 1e6 x holds them")

    asked = {}

    def rounds(direct, N=None, first=0):
        asked.update(N=N, first=first)
        return solver_base.FeasibleRound(SimpleNamespace(T=1.1), SimpleNamespace(T=1.05), 1e-3, True, None)

    monkeypatch.setattr(s, "plan_for", plan_for)
    monkeypatch.setattr(s, "feasible_collocation", rounds)
    notes: list[str] = []
    motion = SimpleNamespace(A=np.zeros((20, 2, 1)), U=np.zeros((20, 1)))
    assert s.plan_or_fallback(None, motion, None, notes).T == 1.1
    assert asked == {"N": 20, "first": 1} and "tightened by 0.001" in notes[-1]
    # a shooting motion, or a refined schedule, is not the fallback's: the failure stands
    with pytest.raises(OptimalFailed):
        s.plan_or_fallback(None, SimpleNamespace(A=None, U=np.zeros((20, 1))), None, notes)
