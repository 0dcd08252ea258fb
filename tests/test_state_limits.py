"""The optimal stage within velocity and position limits (optimal.arcs, optimal.state_limited),
each answer against an independent reference: closed forms, a scipy shooting solve on numpy
dynamics, rockit on a fine grid, the torque-only optimum."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

import pipeline
from pipeline.optimal.state_limited import StateLimitedOptimal
from tests.conftest import PROBLEMS
from tests.reference import planar_2r, state_arcs

EX08 = yaml.safe_load((PROBLEMS / "exercise_08.yaml").read_text())


def _problem(robot_extra: dict, base: dict = EX08):
    d = copy.deepcopy(base)
    d["robot"].update(robot_extra)
    return pipeline.load(d)


def _solve(pr):
    return StateLimitedOptimal(pr.robot, pr.limits, pr.x0, pr.xf, pr.velocity_limits, pr.position_limits,
                               pr.config.optimal, pr.config.simulate).solve()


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
    assert s.certificate["verified"]
    assert s.refined.structure.pattern() == "+v-"
    assert s.candidate.T == pytest.approx(T, rel=1e-12, abs=0)
    np.testing.assert_allclose(s.refined.structure.junction_times()[0], [v / a, T - v / a], rtol=1e-11, atol=0)
    assert s.certificate["limits_excess"]["velocity"] <= 1e-9


def test_cruise_speed_never_reached_closed_form():
    # closed form (v^2 / a >= d): bang-bang, T = 2 sqrt(d / a), the switch at T/2, peak speed sqrt(a d) < v
    d, v, a = 0.5, 1.0, 1.0
    s = _solve(_slider(d, v, a))
    T = 2 * np.sqrt(d / a)
    assert s.certificate["verified"] and s.refined.structure.pattern() == "+-"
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
    assert s.certificate["verified"], s.certificate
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
    assert s.certificate["verified"], s.certificate
    assert s.refined.structure.has_state_arcs
    assert np.max(np.abs(s.candidate.trajectory.q[:, 1])) <= 1.0 + 1e-9
    assert s.candidate.T > free.plan.T
    # the finer direct solution (node-bounded, N = 120) is within its grid error of the refined T
    assert abs(s.certificate["direct_gap"]) <= s.certificate["direct_gap_bound"]


def test_interior_arc_is_not_forced():
    # velocity limit on the shoulder only: the elbow is free while the shoulder cruises (a singular,
    # constraint-free arc), so no structure is refined: the answer is the fine direct solution within
    # the limits, reported as such with its grid error, and the certificate is not claimed
    s = _solve(_problem({"velocity_limits": [7, 100]}))
    assert s.refined is None and not s.certificate["verified"]
    assert "interior arc" in s.structure.message
    d = s.certificate["direct"]
    assert d["grid_error_estimate"] > 0
    assert s.candidate.T == pytest.approx(s.fine.T, rel=1e-12)
    # the plan is the fine direct solution's torques (shooting: no re-timing), so its excess over the
    # direct T is nil and its estimated distance from T* is that T's grid error (definition)
    assert d["plan_minus_direct"] == pytest.approx(0.0, abs=1e-12)
    assert d["plan_minus_optimum_estimate"] == pytest.approx(d["grid_error_estimate"], rel=1e-9)


def test_stage_reports_arcs_and_certificate():
    # through the stage: a velocity-limited exercise 8 ends ok with its arcs per joint in the summary
    pr = _problem({"velocity_limits": [8, 8]})
    res = pipeline.run(pr, stages=["optimal"]).stages["optimal"]
    assert res.status == "ok", res.message
    arcs = res.summary["arcs"]
    assert [a["arc"] for a in arcs[1]] == ["-max", "on -v limit", "+max", "on +v limit", "-max"]
    assert res.summary["certificate"]["verified"]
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
    from pipeline.optimal.state_limited import CollocationMotion, time_scale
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

    d = {"T_coarse": 1.1, "N_coarse": 24, "T_fine": 1.02, "N_fine": 120, "grid_error_estimate": 0.02,
         "plan_minus_direct": 0.0, "plan_minus_optimum_estimate": 0.02}
    assert "plan" not in _direct_note(d) and "grid error ~ 2.0e-02 s" in _direct_note(d)
    assert _direct_note({**d, "plan_minus_direct": 0.01, "plan_minus_optimum_estimate": 0.03}).endswith(
        "is 1.0e-02 s longer: ~3.0e-02 s above the optimum by these two grids (an estimate, not a bound)")
    assert "is 1.0e-03 s shorter:" in _direct_note({**d, "plan_minus_direct": -0.001, "plan_minus_optimum_estimate": 0.019})
    assert _direct_note({**d, "plan_minus_direct": 0.01, "plan_minus_optimum_estimate": float("nan")}).endswith(
        "is 1.0e-02 s longer")
