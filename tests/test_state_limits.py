"""The time-optimal solver within velocity and position limits (optimal.state_limited,
StateLimitedOptimal, with optimal.arcs) and the optimal stage that runs it.

First the whole solve, each answer against an independent reference: closed forms, a scipy
shooting solve on numpy dynamics, rockit on a fine grid, the torque-only optimum. Then the
module piece by piece: the collocation interpolants against polynomial motions whose derivatives
are known exactly (q = t^3 has qdd = 6 t, linear, which is what a collocation interval holds, so
every interpolant must reproduce t^3, 3 t^2, 6 t and the jerk 6 to rounding); the time scale of a
free or damped mass from one quadratic; the certificate's checks (optimal.records.Certificate)
derived by hand from the rows given to it; and the solver's steps with their numerical calls
replaced by recorders.
"""

from __future__ import annotations

import copy
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

import pipeline
from pipeline.optimal import solver_base
from pipeline.optimal import state_limited as sl
from pipeline.optimal.arcs import ArcStructure
from pipeline.optimal.records import Certificate, OptimalFailed, OptimalTask, StartRow
from pipeline.optimal.state_limited import (
    KKT_TOL,
    LIMIT_TOL,
    CollocationMotion,
    DirectGrids,
    ModeSchedule,
    RetimedMotion,
    StateLimitedOptimal,
    StateLimitedSolution,
    _CubicPath,
    retimed,
    time_scale,
)
from pipeline.robots.textbook import InvertedPendulum, MassSpringDamper
from pipeline.sim.verdict import VerdictKind
from pipeline.spec.faults import SolverError
from tests.conftest import PROBLEMS
from tests.reference import planar_2r, state_arcs

EX08 = yaml.safe_load((PROBLEMS / "exercise_08.yaml").read_text())


def _problem(robot_extra: dict, base: dict = EX08):
    d = copy.deepcopy(base)
    d["robot"].update(robot_extra)
    return pipeline.load(d)


def _solve(pr):
    task = OptimalTask(pr.robot, pr.limits, pr.x0, pr.xf, pr.velocity_limits, pr.position_limits)
    return StateLimitedOptimal(task, pr.config.optimal, pr.config.simulate).solve()


def _slider(d: float, v: float, a: float):
    """Rest-to-rest motion of a free unit mass (m x'' = f, |f| <= a, |x'| <= v) over d."""
    return pipeline.load({
        "title": "slider", "source": "test: a free unit mass", "robot": {"model": "mass_spring_damper", "params": {"m": 1.0},
                                     "torque_limits": [a], "velocity_limits": [v]},
        "task": {"start": {"q": [0.0], "qd": [0.0]}, "goal": {"q": [d], "qd": [0.0]}},
        "stages": {"optimal": {"cubic": False}}})


@pytest.mark.parametrize("d, v, a", [(3.0, 1.0, 1.0), (2.5, 0.8, 2.0)])
def test_accelerate_cruise_brake_closed_form(d, v, a):
    # closed form (v^2 / a < d): accelerate for v/a, cruise over d - v^2/a at v, brake for v/a:
    # T = d/v + v/a, junctions at v/a and T - v/a
    s = _solve(_slider(d, v, a))
    T = d / v + v / a
    assert s.certificate.verified
    assert s.refined.structure.pattern() == "+v-"
    assert s.candidate.T == pytest.approx(T, rel=1e-12, abs=0)
    np.testing.assert_allclose(s.refined.structure.junction_times()[0], [v / a, T - v / a], rtol=1e-11, atol=0)
    assert s.certificate.check("limits").residual["velocity"] <= 1e-9


def test_cruise_speed_never_reached_closed_form():
    # closed form (v^2 / a >= d): bang-bang, T = 2 sqrt(d / a), the switch at T/2, peak speed sqrt(a d) < v
    d, v, a = 0.5, 1.0, 1.0
    s = _solve(_slider(d, v, a))
    T = 2 * np.sqrt(d / a)
    assert s.certificate.verified and s.refined.structure.pattern() == "+-"
    assert s.candidate.T == pytest.approx(T, rel=1e-12, abs=0)
    np.testing.assert_allclose(s.refined.structure.junction_times()[0], [T / 2], rtol=1e-11)
    assert np.max(np.abs(s.candidate.trajectory.qd)) == pytest.approx(np.sqrt(a * d), rel=1e-9)


def test_2r_velocity_limits_junctions_against_scipy_shooting():
    # the refined structure's junction times against a shooting solve written apart
    # (tests.reference.state_arcs: scipy DOP853 at rtol 1e-13 through tests.reference.planar_2r's
    # hand-written dynamics, fsolve on the goal and the arc entries; square: 6 phases, 4 + 2
    # conditions); agreement to 1e-8 s
    pr = _problem({"velocity_limits": [8, 8]})
    s = _solve(pr)
    st = s.refined.structure
    assert s.certificate.verified, s.certificate
    tau, err = state_arcs.solve_durations(planar_2r.make_model(), st.modes, pr.limits, pr.velocity_limits,
                                          pr.x0, pr.xf, st.durations)
    assert err < 1e-9
    np.testing.assert_allclose(np.cumsum(st.durations)[:-1], np.cumsum(tau)[:-1], rtol=0, atol=1e-8)
    assert s.candidate.T == pytest.approx(tau.sum(), rel=0, abs=1e-8)


def test_2r_velocity_limits_against_rockit_fine_grid():
    # an independent direct solution: rockit, multiple shooting N = 200 (RK4, M = 2), velocity bounds
    # at its nodes; T must lie within its grid error of ours (first order in h: the N = 100 -> 200
    # change) and not below ours beyond what bounding the speed only at the nodes can gain (the speed
    # between nodes of a bang phase entering the limit: O(h^2), below 1e-9 s here)
    rockit = pytest.importorskip("rockit")
    pr = _problem({"velocity_limits": [8, 8]})
    s = _solve(pr)
    Ts = {}
    for N in (100, 200):
        ocp = rockit.Ocp(T=rockit.FreeTime(0.5))
        x, u = ocp.state(4), ocp.control(2)
        ocp.set_der(x, pr.robot.fn.ode(x, u))
        ocp.subject_to(-pr.limits <= (u <= pr.limits))
        ocp.subject_to(-8 <= (x[2:] <= 8))
        ocp.subject_to(ocp.at_t0(x) == pr.x0)
        ocp.subject_to(ocp.at_tf(x) == pr.xf)
        ocp.add_objective(ocp.T)
        ocp.solver("ipopt", {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-10})
        ocp.method(rockit.MultipleShooting(N=N, M=2, intg="rk"))
        ocp.set_initial(x, np.linspace(pr.x0, pr.xf, N + 1).T)
        Ts[N] = float(ocp.solve().value(ocp.T))
    err = abs(Ts[100] - Ts[200])
    assert abs(Ts[200] - s.candidate.T) <= 2 * err
    assert Ts[200] >= s.candidate.T - 1e-9


def test_position_limit_clips_the_overshoot():
    # the torque-only optimum of exercise 8 swings the elbow beyond |q2| = 1 rad (read off its own
    # plan); within [-1, 1] the plan has an arc on the limit, every limit holds along it, the
    # certificate is verified, and T is longer than the torque-only T (a restriction cannot be faster)
    free = pipeline.run(pipeline.load("exercise_08"), stages=["optimal"]).stages["optimal"]
    assert np.max(np.abs(free.plan.q[:, 1])) > 1.0
    s = _solve(_problem({"position_limits": [[-10, 10], [-1.0, 1.0]]}))
    assert s.certificate.verified, s.certificate
    assert s.refined.structure.has_state_arcs
    assert np.max(np.abs(s.candidate.trajectory.q[:, 1])) <= 1.0 + 1e-9
    assert s.candidate.T > free.plan.T
    # the finer direct solution (node-bounded, N = 120) is within its grid error of the refined T
    gap = s.certificate.check("direct_gap")
    assert abs(gap.residual) <= gap.tolerance and gap.passed


def test_interior_arc_is_not_forced():
    # velocity limit on the shoulder only: the elbow is free while the shoulder cruises (a singular,
    # constraint-free arc), so no structure is refined: the answer is the fine direct solution within
    # the limits, reported as such with its grid error, and the certificate is not claimed
    s = _solve(_problem({"velocity_limits": [7, 100]}))
    assert s.refined is None and not s.certificate.verified
    assert "interior arc" in s.structure.message
    d = s.grids
    assert d.grid_error_estimate > 0
    # the fine direct (shooting) torques, integrated open loop, miss the goal by 1.4e-6 of the state
    # scale (> goal_tol 1e-6): the plan is the collocation solution re-timed within the limits, which
    # holds every limit on the plan's samples and reaches the goal (the certificate's own checks)
    checks = {c.name: c for c in s.certificate.items if hasattr(c, "passed")}
    assert checks["limits"].passed and checks["goal"].passed
    # the re-timing costs a little time over the direct T (0.03 % measured; 0.5 % is mesh.py's stated room)
    assert s.fine.T <= s.candidate.T <= s.fine.T * 1.005
    # its estimated distance from T* is that excess plus the direct T's grid error (definition)
    assert d.plan_minus_direct == pytest.approx(s.candidate.T - s.fine.T, rel=1e-9)
    assert d.plan_minus_optimum_estimate == pytest.approx(d.plan_minus_direct + d.grid_error_estimate, rel=1e-9)


def test_stage_reports_arcs_and_certificate():
    # through the stage: a velocity-limited exercise 8 ends ok with its arcs per joint in the summary
    pr = _problem({"velocity_limits": [8, 8]})
    res = pipeline.run(pr, stages=["optimal"]).stages["optimal"]
    assert res.status == "ok", res.message
    arcs = res.summary["arcs"]
    assert [a["arc"] for a in arcs[1]] == ["-max", "on -v limit", "+max", "on +v limit", "-max"]
    assert res.summary["certificate"]["verified"] and res.summary["verdict_kind"] == VerdictKind.VERIFIED.value
    assert "arcs" in res.tables
    # stages.optimal.state_limits: false plans with the torque limits only (the exercise's own T*)
    d = copy.deepcopy(EX08)
    d["robot"]["velocity_limits"] = [8, 8]
    d["stages"]["optimal"]["state_limits"] = False
    free = pipeline.run(pipeline.load(d), stages=["optimal"]).stages["optimal"]
    assert free.answers["T_star"] < res.answers["T_star"]


def test_baselines_take_the_velocity_limits():
    # TOPP-RA on the slider's straight path (its only path): never below the closed form d/v + v/a
    # (a feasible motion cannot beat the optimum) and converging to it at first order in the grid.
    # ruckig (jerk-limited, both limits reached): T = d/v + v/a + a/j, the closed form of the
    # S-curve with a, j from kinematic_limits (hand: v >= a^2/j and d >= v^2/a + v a/j hold here)
    from pipeline.optimal.baselines import kinematic_limits, ruckig_kinematic, toppra_straight

    d, v, a = 3.0, 1.0, 1.0
    pr = _slider(d, v, a)
    T_star = d / v + v / a
    Tn = {}
    for N in (200, 400):
        b = toppra_straight(pr.robot, pr.q0, pr.qf, pr.limits, N, velocity_limits=pr.velocity_limits)
        assert b.ok and b.feasible
        assert np.max(np.abs(b.traj.qd)) <= v * (1 + 1e-9)
        Tn[N] = b.T
    assert Tn[200] >= T_star - 1e-9 and Tn[400] >= T_star - 1e-9
    assert Tn[200] - T_star <= 3 * (Tn[200] - Tn[400]) + 1e-9  # first order: ~2x the change, 1.5x margin
    lim = kinematic_limits(pr.robot, pr.q0, pr.qf, pr.limits)
    r = ruckig_kinematic(pr.robot, pr.q0, pr.qf, pr.limits, velocity_limits=pr.velocity_limits)
    a_k, j_k = float(lim["a_max"][0]), float(lim["j_max"][0])
    assert a_k == pytest.approx(a, rel=1e-12)  # unit mass, no gravity: a_max = Qmax / m
    assert r.T == pytest.approx(d / v + v / a_k + a_k / j_k, rel=1e-9)
    assert np.max(np.abs(r.traj.qd)) <= v * (1 + 1e-9)


def test_time_scale_against_hand_values():
    # slowing q(t) to q(t / alpha) divides qd by alpha and D qdd + H by alpha^2, gravity stays.
    # A pendulum (I = m l^2 = 1, g = 9.81) held at theta = 90 deg (G = 9.81 N m) and accelerated
    # at a = 40.76 rad/s^2 needs Q = 50.57 N m; with |Q| <= 20 the least alpha solves
    # 9.81 + 40.76 / alpha^2 = 20: alpha = sqrt(40.76 / 10.19) = 2 (hand). With the same motion
    # and |qd| <= 0.25 a t_end instead, alpha = 4 (speed). Gravity beyond the limit: no alpha.
    from pipeline.optimal.direct import DirectSolution
    from pipeline.robots.registry import build_robot

    robot = build_robot("pendulum", {"m": 1.0, "l": 1.0, "g": 9.81})
    a, h = 40.76, 1e-3  # a millisecond: theta stays at 90 deg to 2e-5 rad, G to 2e-9 relative
    q0 = np.pi / 2
    X = np.array([[q0, 0.0], [q0 + a * h**2 / 2, a * h]])
    d = DirectSolution(h, np.array([0.0, h]), X, np.zeros((1, 1)), 0, "", 0.0, True, np.array([[[a], [a]]]))
    m = CollocationMotion(robot, d)
    assert time_scale(robot, m, [20.0], None, margin=0.0) == pytest.approx(2.0, rel=1e-6)
    assert time_scale(robot, m, [100.0], [0.25 * a * h], margin=0.0) == pytest.approx(4.0, rel=1e-12)
    assert time_scale(robot, m, [9.0], None) == float("inf")


def test_direct_note_names_the_plan_excess_only_when_there_is_one():
    # the message of an unrefined answer (stages.optimal._direct_note), by hand: a shooting plan is the
    # direct solution itself (no excess named); a re-timed one names its excess and the estimate;
    # a shorter re-timing says so; one grid only (no grid error) gives no estimate
    from pipeline.stages.optimal import _direct_note

    d = DirectGrids(1.1, 24, 1.02, 120, 0.02, None, 1.0, 0.0, 0.02)

    def with_plan(gap, est):
        return DirectGrids(1.1, 24, 1.02, 120, 0.02, None, 1.0, gap, est)

    assert "plan" not in _direct_note(d) and "grid error ~ 2.0e-02 s" in _direct_note(d)
    assert _direct_note(with_plan(0.01, 0.03)).endswith(
        "is 1.0e-02 s longer: ~3.0e-02 s above the optimum by these two grids (an estimate, not a bound)")
    assert "is 1.0e-03 s shorter:" in _direct_note(with_plan(-0.001, 0.019))
    assert _direct_note(with_plan(0.01, float("nan"))).endswith("is 1.0e-02 s longer")


# ---- the module piece by piece -------------------------------------------------------------------
MARGIN = 1e-5  # time_scale's default margin


def _cubic_motion(nodes=(0.0, 1.0, 2.0)):
    """Joint 1: q = t^3 (X = [t^3, 3 t^2], A = [6 t_k, 6 t_k+1]); joint 2: q = t^2 (acceleration 2)."""
    t = np.asarray(nodes, float)
    X = np.column_stack([t**3, t**2, 3 * t**2, 2 * t])
    A = np.array([[[6 * a, 2.0], [6 * b, 2.0]] for a, b in zip(t[:-1], t[1:])])
    return CollocationMotion(SimpleNamespace(nq=2), SimpleNamespace(t=t, X=X, A=A))


def _mass_motion(m=2.0, c=0.0, nodes=(0.0, 1.0, 2.0)):
    """q = t^3 on a mass (1 joint), as a CollocationMotion."""
    t = np.asarray(nodes, float)
    robot = MassSpringDamper({"m": m, "c": c, "k": 0.0})
    X = np.column_stack([t**3, 3 * t**2])
    A = np.array([[[6 * a], [6 * b]] for a, b in zip(t[:-1], t[1:])])
    return robot, CollocationMotion(robot, SimpleNamespace(t=t, X=X, A=A))


# ---- interpolants --------------------------------------------------------------------------------

def test_state_bounds_from_the_limits():
    task = OptimalTask(SimpleNamespace(nq=2), [1.0, 1.0], [0.0] * 4, [0.0] * 4, [3.0, 4.0], [[-1.0, 2.0], [-np.inf, 5.0]])
    lo, hi = task.state_bounds()
    assert lo.tolist() == [-1.0, -np.inf, -3.0, -4.0] and hi.tolist() == [2.0, 5.0, 3.0, 4.0]
    lo, hi = OptimalTask(SimpleNamespace(nq=1), [1.0], [0.0] * 2, [0.0] * 2).state_bounds()
    assert lo.tolist() == [-np.inf, -np.inf] and hi.tolist() == [np.inf, np.inf]


def test_collocation_motion_is_the_exact_cubic():
    m = _cubic_motion()
    ts = np.array([1.0, 1.25, 1.7, 2.0])
    q, qd, qdd = m.many(ts, 1)
    np.testing.assert_allclose(q, np.column_stack([ts**3, ts**2]), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(qd, np.column_stack([3 * ts**2, 2 * ts]), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(qdd, np.column_stack([6 * ts, 2 + 0 * ts]), rtol=1e-14, atol=1e-14)
    q, qd, qdd = m(0.5, 0)
    np.testing.assert_allclose([q, qd, qdd], [[0.125, 0.25], [0.75, 1.0], [3.0, 2.0]], rtol=1e-14, atol=1e-15)
    # unequal intervals: the jerk (aR - aL) / h uses the interval's own length h = 1.5
    q, qd, qdd = _cubic_motion((0.0, 0.5, 2.0)).many(np.array([1.25]), 1)
    np.testing.assert_allclose([q[0, 0], qd[0, 0], qdd[0, 0]], [1.25**3, 3 * 1.25**2, 6 * 1.25], rtol=1e-14)


def test_cubic_path_orders_and_pieces():
    p = _CubicPath(_cubic_motion())
    assert p.dof == 2 and p.path_interval.tolist() == [0.0, 2.0]
    s = np.array([0.0, 0.5, 1.0, 1.5, 2.0])  # 1.0 is piece 1 (right side); 2.0 clipped into the last piece
    np.testing.assert_allclose(p(s), np.column_stack([s**3, s**2]), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(p(s, 1), np.column_stack([3 * s**2, 2 * s]), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(p(s, 2), np.column_stack([6 * s, 2 + 0 * s]), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(p(s, 3), np.column_stack([6 + 0 * s, 0 * s]), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(p(0.5), [[0.125, 0.25]], rtol=1e-14)
    # unequal pieces: the jerk is (aR - aL) / h with h the piece's own length
    p = _CubicPath(_cubic_motion((0.0, 0.5, 2.0)))
    np.testing.assert_allclose(p(np.array([0.25, 1.0]), 3), [[6.0, 0.0], [6.0, 0.0]], rtol=1e-14, atol=1e-14)


def test_retimed_motion_follows_its_path_with_the_timing():
    robot, path = _mass_motion(m=2.0, c=0.5)
    # s = 2 t on [0, 1] (sd = 2, u = 0) with the grid s = 0, 0.5, 1.5, 2 (crossing the path node at 1)
    s = np.array([0.0, 0.5, 1.5, 2.0])
    rm = RetimedMotion(robot, path, s, 2 * np.ones(4), np.zeros(3), s / 2)
    assert rm.piece.tolist() == [0, 0, 1] and rm.T == 1.0
    # grid interval 1 (t in [0.25, 0.75]) starts in path piece 0, whose cubic it reads (here the one
    # polynomial t^3 everywhere, so reading past the node is still exact)
    tt = np.array([0.25, 0.5])
    q, qd, qdd = rm.many(tt, 1)
    ss = 2 * tt
    np.testing.assert_allclose(q[:, 0], ss**3, rtol=1e-14)
    np.testing.assert_allclose(qd[:, 0], 2 * 3 * ss**2, rtol=1e-14)
    np.testing.assert_allclose(qdd[:, 0], 4 * 6 * ss, rtol=1e-14)
    # the schedule is the inverse dynamics there: m qdd + c qd; t = 0.9 is in interval 2 (t >= 0.75)
    Q = rm.schedule(0.9)
    assert Q[0] == pytest.approx(2.0 * 4 * 6 * 1.8 + 0.5 * 2 * 3 * 1.8**2, rel=1e-13)
    np.testing.assert_allclose(rm.schedule(0.9, 2), Q, rtol=1e-15)
    # the interval of t found by itself, first and last intervals included (t = T: the last one)
    for t in (0.0, 0.1, 0.5, 1.0):
        ss = 2 * t
        assert rm.schedule(t)[0] == pytest.approx(2.0 * 4 * 6 * ss + 0.5 * 2 * 3 * ss**2, rel=1e-13, abs=1e-13)
    q, qd, qdd = rm(0.9, 2)
    assert q[0] == pytest.approx(1.8**3, rel=1e-14)
    # with acceleration u: s = s_i + sd tau + u tau^2 / 2, so qd = q' (sd + u tau), qdd = q'' sd^2 + q' u
    rm = RetimedMotion(robot, path, np.array([0.0, 2.0]), np.array([0.0, 2.0]), np.array([1.0]), np.array([0.0, 2.0]))
    q, qd, qdd = rm.many(np.array([1.0]), 0)  # s = 0.5, sd = 1
    assert (q[0, 0], qd[0, 0], qdd[0, 0]) == pytest.approx((0.125, 0.75, 3.0 + 0.75), rel=1e-14)
    # s is clipped to its interval (rounding of a long tau never leaves the path)
    q, _, _ = rm.many(np.array([3.0]), 0)
    assert q[0, 0] == pytest.approx(8.0, rel=1e-14)


def test_retimed_motion_scaled_is_the_same_path_slower():
    robot, path = _mass_motion()
    s = np.array([0.0, 1.0, 2.0])
    rm = RetimedMotion(robot, path, s, np.array([1.0, 1.0, 1.0]), np.zeros(2), s)
    sc = rm.scaled(2.0)
    assert sc.T == 4.0
    q, qd, qdd = sc.many(np.array([3.0]), 1)  # at t = 3 it is where rm is at 1.5, half as fast
    assert (q[0, 0], qd[0, 0], qdd[0, 0]) == pytest.approx((1.5**3, 3 * 1.5**2 / 2, 6 * 1.5 / 4), rel=1e-14)
    # params(): one row per grid interval, the path piece's data then the timing
    P = rm.params()
    assert P.shape == (2, 2 + 1 + 1 + 1 + 1 + 4)
    np.testing.assert_allclose(P[1], [1.0, 3.0, 6.0, 12.0, 1.0, 1.0, 1.0, 1.0, 0.0, 1.0], rtol=0, atol=0)


def test_mode_schedule_pieces_and_state_arcs():
    robot = SimpleNamespace(nq=2, inverse_dynamics=lambda q, qd, qdd: np.array([0.0, 200 + q[0] + 10 * q[1]]))
    traj = SimpleNamespace(dense=lambda t, k: (np.array([t, k]), np.zeros(2), np.zeros(2)))
    # piece 0: both joints on given torques; piece 1: joint 2 on a state arc (flag 0)
    params = np.array([[1.0, 2.0, 1, 1], [3.0, 4.0, 1, 0]])
    ms = ModeSchedule(robot, [0.0, 1.0, 2.0], params, traj)
    assert [ms.piece(t) for t in (-1.0, 0.0, 0.5, 1.0, 1.5, 2.0, 5.0)] == [0, 0, 0, 1, 1, 1, 1]
    np.testing.assert_allclose(ms(0.5), [1.0, 2.0], rtol=0, atol=0)
    np.testing.assert_allclose(ms(1.5), [3.0, 211.5], rtol=0, atol=0)  # ID of the dense state at (1.5, piece 1)
    np.testing.assert_allclose(ms(0.5, 1), [3.0, 210.5], rtol=0, atol=0)  # the piece given wins over t
    out = ms(0.5)
    out[0] = 99.0
    assert params[0, 0] == 1.0  # a copy, not a view of the plan
    ms = ModeSchedule(robot, [0.0, 1.0, 2.0], params, SimpleNamespace(dense=None))
    np.testing.assert_allclose(ms(1.5), [3.0, 4.0], rtol=0, atol=0)  # no dense solution: the given torques


# ---- retiming grid and time scale --------------------------------------------------------------------

def test_retimed_grid_keeps_every_node_and_drops_coinciding_cluster_points(monkeypatch):
    robot, path = _mass_motion(nodes=(0.0, 0.5, 1.0, 1.5, 2.0))
    seen = {}

    def fake_toppra(robot, p, limits, grid, vel, **_):
        seen["grid"] = grid
        return "failed"

    import pipeline.optimal.baselines as bl
    monkeypatch.setattr(bl, "toppra_parametrize", fake_toppra)
    assert retimed(robot, path, [10.0], [5.0], gridpoints=5) is None
    # cos-clustered points on [0, 2]: 0, 1 - cos(pi/4), 1, 1 + cos(pi/4), 2; 0, 1, 2 coincide with nodes
    r = np.cos(np.pi / 4)
    np.testing.assert_allclose(seen["grid"], [0.0, 1 - r, 0.5, 1.0, 1.5, 1 + r, 2.0], rtol=0, atol=1e-15)


def test_retimed_hands_toppras_timing_on():
    robot, path = _mass_motion(m=1.0)
    rt = retimed(robot, path, [1e3], [1e3], gridpoints=20)
    assert isinstance(rt, RetimedMotion) and rt.s[0] == 0.0 and rt.s[-1] == 2.0
    assert set(path.t.tolist()) <= set(rt.s.tolist())


def _least_alpha(m, c, Qmax, v=None):
    # q = t^3 on [0, 2]: qdd = 6 t and qd = 3 t^2 are largest at t = 2 (12 each), so the torque of the
    # slowed motion, m qdd / a^2 + c qd / a, is largest there; with x = 1/a the least a solves
    # 12 m x^2 + 12 c x - (1 - margin) Qmax = 0; and the speed 12 / a <= (1 - margin) v
    Qm = (1 - MARGIN) * Qmax
    x = (-12 * c + np.sqrt(144 * c**2 + 48 * m * Qm)) / (24 * m)
    alpha = max(1.0, 1 / x)
    if v is not None:
        alpha = max(alpha, 12 / ((1 - MARGIN) * v))
    return alpha


@pytest.mark.parametrize("m, c, Qmax, v", [
    (2.0, 0.0, 6.0, None),    # torque decides: a = sqrt(4 / (1 - margin)) ~ 2
    (2.0, 0.0, 12.0, None),   # a in (1, 2): inside the first bracket
    (2.0, 0.0, 6.0, 3.0),     # speed decides: 4 / (1 - margin)
    (2.0, 1.0, 6.0, None),    # damped: the quadratic's root
    (2.0, 1.0, 1e-3, 1e3),    # a far beyond the first brackets
])
def test_time_scale_is_the_least_alpha_within_the_limits(m, c, Qmax, v):
    robot, motion = _mass_motion(m, c)
    want = _least_alpha(m, c, Qmax, v)
    got = time_scale(robot, motion, [Qmax], None if v is None else [v])
    assert got >= want * (1 - 1e-12)           # the bisection returns the feasible end ...
    assert got == pytest.approx(want, rel=1e-10)  # ... to 1e-10 relative (the docstring's promise)


def test_time_scale_reads_each_interval_with_its_own_cubic():
    # q = t^3 on [0, 1], then the cubic with qdd = 6 - 12 (t - 1) on [1, 2] (q, qd continuous at 1):
    # |qdd| <= 6, reached at the nodes t = 1 and 2; a free mass m = 2 then needs a = sqrt(12 / (1 - margin) Qmax)
    t = np.array([0.0, 1.0, 2.0])
    X = np.array([[0.0, 0.0], [1.0, 3.0], [2.0, 3.0]])
    A = np.array([[[0.0], [6.0]], [[6.0], [-6.0]]])
    robot = MassSpringDamper({"m": 2.0, "c": 0.0, "k": 0.0})
    motion = CollocationMotion(robot, SimpleNamespace(t=t, X=X, A=A))
    want = np.sqrt(12.0 / ((1 - MARGIN) * 3.0))
    assert time_scale(robot, motion, [3.0], None) == pytest.approx(want, rel=1e-10)


def test_time_scale_one_when_within_and_inf_when_gravity_alone_breaks_a_limit():
    robot, motion = _mass_motion()
    assert time_scale(robot, motion, [1e3], [1e3]) == 1.0
    # inverted pendulum, m l^2 = 1, m g l = 9.81: through q = t^3 (0 .. 8 rad) gravity reaches
    # 9.81 |sin q| > 1 N m whatever the speed
    pend = InvertedPendulum({"m": 1.0, "l": 1.0})
    motion = CollocationMotion(pend, SimpleNamespace(t=motion.t, X=motion.X, A=motion.A))
    assert time_scale(pend, motion, [1.0], None) == float("inf")


# ---- the solver's steps -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def problem():
    return pipeline.load("exercise_06")


def _solver(p, vel=(10.0,), pos=None, progress=None, **cfg):
    c = p.config.optimal.model_copy(update=cfg)
    task = OptimalTask(p.robot, p.limits, p.x0, p.xf, None if vel is None else list(vel), pos)
    return StateLimitedOptimal(task, c, p.config.simulate, progress=progress)


def test_limits_check_relative_excess(problem):
    s = _solver(problem, vel=(4.0,), pos=[[-1.0, 1.0]])
    traj = SimpleNamespace(Q=np.array([[60.0], [-132.0]]), qd=np.array([[-2.0], [5.0]]), q=np.array([[0.5], [1.5]]))
    out = s.limits_check(traj)
    # torque 132 / 120 - 1 = 0.1; speed 5 / 4 - 1 = 0.25; position (1.5 - 1) / span 2 = 0.25
    assert out == pytest.approx({"torque": 0.1, "velocity": 0.25, "position": 0.25}, rel=1e-14)
    # above the upper limit by 0.5 of the span 3 (the lower side, lo - q, is the one that is negative)
    s = _solver(problem, vel=None, pos=[[-1.0, 2.0]])
    out = s.limits_check(SimpleNamespace(Q=np.array([[60.0]]), qd=np.array([[9.0]]), q=np.array([[0.5], [2.5]])))
    assert out["position"] == pytest.approx(0.5 / 3, rel=1e-14)
    s = _solver(problem, vel=None, pos=[[-np.inf, 1.0]])
    out = s.limits_check(SimpleNamespace(Q=np.array([[60.0]]), qd=np.array([[9.0]]), q=np.array([[-3.0]])))
    # no speed limit; an infinite span counts as 1: max(-inf - q, q - 1) = -4
    assert out == pytest.approx({"torque": -0.5, "position": -4.0}, rel=1e-14)


def _cand(Q=120.0, miss=0.0, T=1.03):
    traj = SimpleNamespace(Q=np.array([[Q]]), qd=np.array([[1.0]]), q=np.array([[0.0]]))
    return SimpleNamespace(trajectory=traj, miss=miss, T=T)


def _rf(T, success=True, square=False):
    return SimpleNamespace(T=T, residual=1e-14, kkt_residual=1e-12, square=square, success=success)


def _certify(s, cand, rf, coarse, fine):
    """(the direct grids, the certificate) of a plan, as StateLimitedOptimal.solve makes them."""
    grids = s.direct_grids(cand, rf, coarse, fine)
    return grids, s.certificate(cand, rf, grids)


def _passes(s, name, cand, rf, coarse, fine) -> bool:
    return _certify(s, cand, rf, coarse, fine)[1].check(name).passed


def _verified(s, cand, rf, coarse, fine) -> bool:
    return _certify(s, cand, rf, coarse, fine)[1].verified


def test_certificate_by_hand(problem):
    s = _solver(problem, goal_tol=1e-6)
    coarse, fine = SimpleNamespace(T=1.1, U=np.zeros((24, 1))), SimpleNamespace(T=1.02, U=np.zeros((120, 1)))
    # grid error (1.1 - 1.02) 24 / 96 = 0.02; bound max(2 err, 1e-6 T) = 0.04; gap 1.02 - 0.99 = 0.03
    g, cert = _certify(s, _cand(), _rf(0.99), coarse, fine)
    gap = cert.check("direct_gap")
    assert g.grid_error_estimate == pytest.approx(0.02, rel=1e-12)
    assert gap.residual == pytest.approx(0.03, rel=1e-12)
    assert gap.tolerance == pytest.approx(0.04, rel=1e-12)
    assert g.time_scale == 1.0 and g.T_retimed is None
    assert cert.failed() == [] and cert.verified
    assert [c.name for c in cert.checks] == ["limits", "goal", "kkt", "direct_gap"]
    assert g.N_coarse == 24 and g.N_fine == 120
    # gap 0.05 beyond the bound 0.04 (the exact tie is in test_certificate_gap_on_its_bound)
    assert _passes(s, "direct_gap", _cand(), _rf(0.97), coarse, fine) is False
    # a plan within LIMIT_TOL of the torque limit holds, 1.5 LIMIT_TOL beyond it not; the goal on goal_tol holds
    assert _passes(s, "limits", _cand(Q=120.0 * (1 + 0.5 * LIMIT_TOL)), _rf(0.99), coarse, fine)
    assert not _verified(s, _cand(Q=120.0 * (1 + 1.5 * LIMIT_TOL)), _rf(0.99), coarse, fine)
    assert _passes(s, "goal", _cand(miss=1e-6), _rf(0.99), coarse, fine)
    assert not _verified(s, _cand(miss=2e-6), _rf(0.99), coarse, fine)
    assert _verified(s, _cand(), _rf(0.99, success=False), coarse, fine) is False
    # one grid only: no grid error; the bound is 1e-6 T (a gap of 1.0e-6 T' holds, 1.5e-6 does not)
    g, cert = _certify(s, _cand(), _rf(1.1 - 1.0e-6), coarse, coarse)
    assert np.isnan(g.grid_error_estimate)
    assert cert.check("direct_gap").tolerance == pytest.approx(1e-6 * (1.1 - 1e-6), rel=1e-12)
    assert cert.check("direct_gap").passed
    assert not _passes(s, "direct_gap", _cand(), _rf(1.1 - 1.5e-6), coarse, coarse)
    # tiny grid error (2.5e-10): the bound is still 1e-6 T
    fine2 = SimpleNamespace(T=1.1 - 1e-9, U=np.zeros((120, 1)))
    g, cert = _certify(s, _cand(), _rf(fine2.T - 1.0e-6), coarse, fine2)
    assert g.grid_error_estimate == pytest.approx(2.5e-10, rel=1e-6)
    assert cert.check("direct_gap").tolerance == pytest.approx(1e-6 * (fine2.T - 1e-6), rel=1e-12)
    assert cert.check("direct_gap").passed
    assert not _passes(s, "direct_gap", _cand(), _rf(fine2.T - 1.5e-6), coarse, fine2)
    # grids one interval apart: err = |dT| Nc / 1
    g, _ = _certify(s, _cand(), _rf(0.9), SimpleNamespace(T=1.0, U=np.zeros((4, 1))),
                    SimpleNamespace(T=0.99, U=np.zeros((5, 1))))
    assert g.grid_error_estimate == pytest.approx(0.04, rel=1e-12)
    # without a refinement: never verified; the plan (T 1.03) is 0.01 above the fine direct T, and
    # with the grid error 0.02 an estimated 0.03 above T*
    g, cert = _certify(s, _cand(), None, coarse, fine)
    assert cert.verified is False and [c.name for c in cert.checks] == ["limits", "goal"]
    assert g.plan_minus_direct == pytest.approx(0.01, rel=1e-12)
    assert g.plan_minus_optimum_estimate == pytest.approx(0.03, rel=1e-12)
    assert cert.residuals()["direct"] == g.to_summary()  # summary.json's "direct" rows of the certificate


def test_certificate_summary_keys_as_summary_json_has_them(problem):
    # the layout summary.json has always had: limits, goal, the direct grids, then the refinement's
    # checks; an unrefined answer adds the plan's distance to the grids and has no refinement rows
    s = _solver(problem, goal_tol=1e-6)
    coarse, fine = SimpleNamespace(T=1.1, U=np.zeros((24, 1))), SimpleNamespace(T=1.02, U=np.zeros((120, 1)))
    _, cert = _certify(s, _cand(), _rf(0.99, square=True), coarse, fine)
    assert list(cert.residuals()) == ["limits_excess", "limits_ok", "goal_residual_scaled", "goal_ok", "direct",
                                      "multiphase_residual", "kkt_residual", "kkt_square", "kkt_ok", "direct_gap",
                                      "direct_gap_bound", "direct_gap_ok"]
    assert list(cert.residuals()["direct"]) == ["T_coarse", "N_coarse", "T_fine", "N_fine", "grid_error_estimate",
                                                "T_retimed", "time_scale"]
    assert cert.residuals()["kkt_square"] is True and cert.check("kkt").tolerance == KKT_TOL
    _, cert = _certify(s, _cand(), None, coarse, fine)
    assert list(cert.residuals()) == ["limits_excess", "limits_ok", "goal_residual_scaled", "goal_ok", "direct"]
    assert list(cert.residuals()["direct"])[-2:] == ["plan_minus_direct", "plan_minus_optimum_estimate"]
    assert cert.method.startswith("none: no structure was refined")


def test_certificate_gap_on_its_bound(problem):
    s = _solver(problem)
    # err = (1.5 - 1.25) 4 / 4 = 0.25 (exact in binary); bound 0.5; refined T 0.75: gap 0.5 on the bound
    coarse, fine = SimpleNamespace(T=1.5, U=np.zeros((4, 1))), SimpleNamespace(T=1.25, U=np.zeros((8, 1)))
    gap = _certify(s, _cand(), _rf(0.75), coarse, fine)[1].check("direct_gap")
    assert gap.residual == 0.5 and gap.tolerance == 0.5 and gap.passed
    assert _passes(s, "direct_gap", _cand(), _rf(1.25 + 0.5), coarse, fine)  # |gap|: a T above fine too
    assert not _passes(s, "direct_gap", _cand(), _rf(0.74), coarse, fine)


def test_verdict_kind_and_words():
    fine = SimpleNamespace(U=np.zeros((120, 1)))
    sol = StateLimitedSolution(None, None, fine, None, None, Certificate(False, "m"), None, [])
    assert sol.verdict.kind is VerdictKind.DIRECT
    assert str(sol.verdict) == ("direct grid solution (N=120) within the state limits: structure not refined, "
                                "junction times not defined")
    arcs = SimpleNamespace(has_state_arcs=True)
    sol = StateLimitedSolution(None, None, fine, None, SimpleNamespace(structure=arcs, square=False),
                               Certificate(True, "m"), None, [])
    assert sol.verdict.kind is VerdictKind.VERIFIED
    assert str(sol.verdict) == "with arcs on the state limits, KKT and direct-gap certificate verified"
    sol = StateLimitedSolution(None, None, fine, None,
                               SimpleNamespace(structure=SimpleNamespace(has_state_arcs=False), square=True),
                               Certificate(False, "m"), None, [])
    assert sol.verdict.kind is VerdictKind.NOT_VERIFIED and str(sol.verdict) == "bang-bang, certificate NOT verified"
    sol.certificate = Certificate(True, "m")
    assert sol.verdict.kind is VerdictKind.VERIFIED
    assert str(sol.verdict) == "bang-bang, durations fixed by the conditions (square), direct-gap certificate verified"


def test_multistart_picks_the_fastest_converged_start(problem, monkeypatch):
    seen = {}

    def fake_map(fn, items, workers, timeout, on_timeout):
        seen["timeout"], seen["n"], seen["on_timeout"] = timeout, len(items), on_timeout
        return [StartRow("a", "error: x"),
                StartRow("b", "ok", direct=SimpleNamespace(success=True, T=2.0)),
                StartRow("c", "ok", direct=SimpleNamespace(success=True, T=1.5)),
                StartRow("d", "Infeasible", direct=SimpleNamespace(success=False, T=1.0))]

    monkeypatch.setattr(sl, "fork_map", fake_map)
    s = _solver(problem, multistart=2, max_wall_time=100.0)
    starts, best = s.multistart()
    assert best.T == 1.5 and len(starts) == 4
    assert seen["timeout"] >= 100.0 * seen["n"]  # never cut a start IPOPT itself would let run
    # a worker that outlives it stops the run with the wall-time failure, never a lost start
    assert "out of wall time (optimal.max_wall_time = 100 s)" in str(seen["on_timeout"]())
    monkeypatch.setattr(sl, "fork_map", lambda fn, items, workers, timeout, on_timeout: [
        StartRow("a", "error: x"), StartRow("b", "Infeasible", direct=SimpleNamespace(success=False, T=1.0))])
    with pytest.raises(OptimalFailed, match=r"did not converge from any of 2 guesses \(a: error: x; b: Infeasible\)"):
        s.multistart()


def test_finer_keeps_the_coarse_solution_when_it_fails_or_is_already_fine(problem, monkeypatch):
    coarse = SimpleNamespace(T=1.0, U=np.zeros((24, 1)), t=np.linspace(0, 1, 25), X=np.zeros((25, 2)), A=None)
    s = _solver(problem, fallback_grid=24, grid=24)
    assert s.finer(coarse) is coarse and s.notes == []
    monkeypatch.setattr(solver_base, "resampled", lambda d, N: (None, None))
    for outcome, why in [(SolverError("boom"), "boom"), (SimpleNamespace(success=False, status="Infeasible"),
                                                          "IPOPT Infeasible")]:
        s = _solver(problem, fallback_grid=60, grid=24)

        def solve(*a, outcome=outcome):
            if isinstance(outcome, Exception):
                raise outcome
            return outcome

        s.ocp = lambda N, tol, solve=solve: SimpleNamespace(solve=solve)
        assert s.finer(coarse) is coarse
        assert s.notes == [f"the 60-interval direct OCP failed ({why}); kept the 24-interval solution"]
    s = _solver(problem, fallback_grid=60, grid=24)
    good = SimpleNamespace(success=True)
    s.ocp = lambda N, tol: SimpleNamespace(solve=lambda *a: good)
    assert s.finer(coarse) is good and s.notes == []


def _solve_with(problem, monkeypatch, refinable, refine_on=True, success=True):
    s = _solver(problem, refine=refine_on)
    log = []
    st = ArcStructure(np.array([[1], [-1]]), np.array([0.5, 0.5]), refinable, "" if refinable else "interior arc")
    fine = SimpleNamespace(T=1.0, U=np.zeros((120, 1)))
    s.multistart = lambda: ([], fine)
    s.finer = lambda coarse: fine
    monkeypatch.setattr(sl, "detect_arcs", lambda *a, **k: st)
    rf = SimpleNamespace(success=success, status="Solve_Succeeded" if success else "Infeasible", residual=1e-3,
                         kkt_residual=2e-2)
    monkeypatch.setattr(sl, "refine_arcs", lambda *a, **k: log.append("refine") or rf)
    s.plan_for = lambda refined, direct: log.append(("plan", refined)) or "cand"
    s.feasible_fallback = lambda direct, cand: cand  # exercised by test_interior_arc_is_not_forced
    s.direct_grids = lambda cand, refined, coarse, f: None
    s.certificate = lambda cand, refined, grids: Certificate(refined is not None, "m")
    return s.solve(), rf, log


def test_solve_refines_only_a_refinable_structure(problem, monkeypatch):
    sol, rf, log = _solve_with(problem, monkeypatch, True)
    assert sol.refined is rf and log == ["refine", ("plan", rf)] and sol.notes == []
    sol, rf, log = _solve_with(problem, monkeypatch, False)
    assert sol.refined is None and log == [("plan", None)]
    assert sol.notes == ["not refinable: interior arc; reported the 120-interval direct solution"]
    sol, rf, log = _solve_with(problem, monkeypatch, True, refine_on=False)
    assert sol.refined is None and log == [("plan", None)] and sol.notes == []
    sol, rf, log = _solve_with(problem, monkeypatch, True, success=False)
    assert sol.refined is None and log == ["refine", ("plan", None)]
    assert sol.notes == ["the refinement of +- failed (Infeasible; residual 1.0e-03, KKT 2.0e-02); reported the "
                         "direct solution"]


# ---- plan_for: the direct-solution branches on a free mass ---------------------------------------------------

def _mass_solver(problem, Qmax, vel):
    robot = MassSpringDamper({"m": 2.0, "c": 0.0, "k": 0.0})
    c = problem.config.optimal
    return StateLimitedOptimal(OptimalTask(robot, [Qmax], [0.0, 0.0], [4.0, 0.0], vel), c, problem.config.simulate)


def test_plan_of_a_collocation_solution_is_its_path_retimed_near_the_bang_bang_time(problem):
    # q = 3 t^2 - t^3 on [0, 2] (qdd = 6 - 6 t, linear: a collocation motion), rest to rest from 0 to 4.
    # Along this (monotone) path of one joint the fastest timing is the bang-bang one of the mass:
    # T* = 2 sqrt(D m / Qmax) = 2 sqrt(4 * 2 / 8) = 2 s, which TOPP-RA approaches from above
    s = _mass_solver(problem, 8.0, [100.0])
    t = np.array([0.0, 1.0, 2.0])
    X = np.column_stack([3 * t**2 - t**3, 6 * t - 3 * t**2])
    A = np.array([[[6.0], [0.0]], [[0.0], [-6.0]]])
    direct = SimpleNamespace(t=t, X=X, A=A, U=np.zeros((2, 1)), T=2.5)
    cand = s.plan_for(None, direct)
    assert 2.0 <= cand.T <= 2.0 * 1.02
    assert cand.miss < 1e-9 and np.max(np.abs(cand.residual)) < 1e-9
    assert s.retimed_T is not None and cand.T == pytest.approx(s.retimed_T * s.time_scale, rel=1e-12)
    assert f"re-timed by TOPP-RA ({len(cand.trajectory.breaks) - 1} intervals, T {s.retimed_T:.10g} s)" in cand.method
    assert np.max(np.abs(cand.trajectory.Q)) <= 8.0 * (1 + 1e-9)


def test_plan_of_direct_torques_integrates_them(problem):
    # +8 then -8 N on m = 2 for 1 s each: from rest at 0 to rest at 4 exactly
    s = _mass_solver(problem, 8.0, None)
    direct = SimpleNamespace(t=np.array([0.0, 1.0, 2.0]), U=np.array([[8.0], [-8.0]]), A=None, T=2.0)
    cand = s.plan_for(None, direct)
    assert cand.T == 2.0 and cand.method == "direct, N=2, within the state limits (no structure refined)"
    np.testing.assert_allclose(cand.residual, 0.0, atol=1e-9)
    xs = sl.DirectOCP.state_scale(s.x0, s.xf, 2.0)
    assert cand.miss == pytest.approx(float(np.max(np.abs(cand.residual) / xs)), rel=1e-12, abs=1e-300)


def test_retimed_reference_in_casadi_is_the_retimed_motion():
    # sim.casadi_backend.reference_from_retimed writes RetimedMotion.many (and the inverse dynamics
    # m qdd + c qd) as CasADi expressions of t and the piece's parameters: both against the hand
    # values of q = s^3 with s = s_i + sd_i tau + u_i tau^2 / 2 (q' = 3 s^2, q'' = 6 s)
    from pipeline.sim.casadi_backend import reference_from_retimed

    robot, path = _mass_motion(m=2.0, c=0.5, nodes=(0.0, 0.5, 2.0))  # unequal pieces: h = 0.5, 1.5
    s = np.array([0.0, 0.3, 1.1, 2.0])
    sd, u = np.array([0.5, 1.0, 1.4, 0.0]), np.array([1.0, 0.6, -2.0])
    tk = np.array([0.0, 0.4, 1.0, 1.6])
    rm = RetimedMotion(robot, path, s, sd, u, tk)
    ref = reference_from_retimed(robot, rm.t, rm.params())
    assert ref.nz == 0 and ref.params.shape == (3, 10) and ref.breaks.tolist() == tk.tolist()
    for i, t in ((0, 0.3), (1, 0.7), (2, 1.2)):
        tau = t - tk[i]
        si, sdot = s[i] + sd[i] * tau + u[i] * tau**2 / 2, sd[i] + u[i] * tau
        q, qd, qdd = si**3, 3 * si**2 * sdot, 6 * si * sdot**2 + 3 * si**2 * u[i]
        d = [float(v) for v in ref.desired(t, [], rm.params()[i])]
        np.testing.assert_allclose(d, [q, qd, qdd], rtol=1e-12, atol=1e-14, err_msg=f"interval {i}")
        np.testing.assert_allclose([v[0, 0] for v in rm.many([t], i)], [q, qd, qdd], rtol=1e-12, atol=1e-14)
        ff = float(ref.feedforward(t, [], rm.params()[i]))
        np.testing.assert_allclose(ff, 2.0 * qdd + 0.5 * qd, rtol=1e-12, atol=1e-13)


def test_cubic_path_reads_the_piece_of_s():
    # two different cubics: q = s^3 on [0, 1] and the straight line q = 1 + 3 (s - 1) on [1, 2]
    # (node 1 shared: q = 1, q' = 3; piece 1 has zero acceleration): each s reads its own piece,
    # s = 2 the last one (clipped), s < 0 the first
    t = np.array([0.0, 1.0, 2.0])
    X = np.array([[0.0, 0.0], [1.0, 3.0], [4.0, 3.0]])
    A = np.array([[[0.0], [6.0]], [[0.0], [0.0]]])
    p = _CubicPath(CollocationMotion(SimpleNamespace(nq=1), SimpleNamespace(t=t, X=X, A=A)))
    s = np.array([-0.5, 0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(p(s)[:, 0], [-0.125, 0.125, 1.0, 2.5, 4.0], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(p(s, 2)[:, 0], [-3.0, 3.0, 0.0, 0.0, 0.0], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(p(s, 3)[:, 0], [6.0, 6.0, 0.0, 0.0, 0.0], rtol=1e-14, atol=1e-14)


def test_retimed_motion_scaled_divides_the_path_acceleration_by_alpha_squared():
    # s = s_i + sd tau + u tau^2 / 2: alpha times slower is sd / alpha, u / alpha^2 at t alpha;
    # on q = s^3 at s = 0.5 (tau = 1 for sd = 0, u = 1: sdot = 1): qd = q' sdot = 0.75 and
    # qdd = q'' sdot^2 + q' u = 3 + 0.75; alpha = 3 (so that alpha^2, 2 alpha and alpha^3 differ)
    robot, path = _mass_motion()
    rm = RetimedMotion(robot, path, np.array([0.0, 2.0]), np.array([0.0, 2.0]), np.array([1.0]), np.array([0.0, 2.0]))
    sc = rm.scaled(3.0)
    q, qd, qdd = sc.many(np.array([3.0]), 0)  # tau = 3 here is tau = 1 of rm
    assert (q[0, 0], qd[0, 0], qdd[0, 0]) == pytest.approx((0.125, 0.75 / 3, 3.0 / 9 + 0.75 / 9), rel=1e-14)


def test_retimed_reference_of_two_joints_indexes_its_parameters():
    # two joints (q1 = s^3, q2 = s^2 of _cubic_motion): the timing sits after the 4 n = 8 path
    # entries; no reference states (z0 empty, zdot 0 x 1); feedforward of a stand-in model
    # Q = 2 qdd + 0.5 qd, by hand
    from pipeline.sim.casadi_backend import reference_from_retimed

    path = _cubic_motion()
    model = SimpleNamespace(nq=2, fn=SimpleNamespace(id=lambda q, qd, qdd: 2 * qdd + 0.5 * qd))
    rm = RetimedMotion(SimpleNamespace(nq=2), path, np.array([0.0, 0.5, 2.0]), np.array([0.5, 1.0, 2.0]),
                       np.array([1.0, 0.4]), np.array([0.0, 0.5, 1.5]))
    ref = reference_from_retimed(model, rm.t, rm.params())
    assert ref.z0.shape == (0,) and ref.ode.size_out(0) == (0, 1)
    i, t = 1, 0.9
    tau = t - 0.5
    s, sdot, u = 0.5 + tau + 0.4 * tau**2 / 2, 1.0 + 0.4 * tau, 0.4
    want_q = [s**3, s**2]
    want_qd = [3 * s**2 * sdot, 2 * s * sdot]
    want_qdd = [6 * s * sdot**2 + 3 * s**2 * u, 2 * sdot**2 + 2 * s * u]
    q, qd, qdd = (np.array(v).ravel() for v in ref.desired(t, [], rm.params()[i]))
    np.testing.assert_allclose(q, want_q, rtol=1e-12)
    np.testing.assert_allclose(qd, want_qd, rtol=1e-12)
    np.testing.assert_allclose(qdd, want_qdd, rtol=1e-12)
    ff = np.array(ref.feedforward(t, [], rm.params()[i])).ravel()
    np.testing.assert_allclose(ff, 2 * np.array(want_qdd) + 0.5 * np.array(want_qd), rtol=1e-12)
