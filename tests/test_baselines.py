"""Path-constrained (TOPP-RA) and kinematic (ruckig) baselines against the free-path optimum.

References:
* one-link arm of exercise 6 (m = l = 1, |Q| <= 120 N m, 45 deg -> -45 deg): T* from the energy
  integral plus quadrature, tests/reference/one_link.py (0.2346790400383 s). For one joint the
  straight path is the only path, so TOPP-RA along it must reproduce T* up to its grid.
* 2R of exercise 8 (unit masses and lengths, |Q| <= 100 N m, (0, 0) -> (pi/2, 0)): T* from the
  optimal stage (multi-phase shooting, 0.40376550949 s). Along the optimum's own path TOPP-RA must
  give T* back; along any path it cannot beat T* (the free-path optimum is the minimum over paths).
* a free mass, m x'' = Q, |Q| <= Qmax, rest to rest over d: full force then full braking,
  T* = 2 sqrt(m d / Qmax). TOPP-RA on the straight path solves exactly that problem on a grid (its
  'interpolation' discretisation is conservative: T >= T*, converging as the grid is refined).
Torque feasibility is recomputed here sample by sample with robot.inverse_dynamics and on fresh
instants through each trajectory's dense evaluator, independently of the module's own check; the
feasibility predicate (FEAS_TOL) is bracketed on a unit mass, where Q = qdd by hand.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from pipeline.optimal import baselines as B
from pipeline.optimal.baselines import (
    FEAS_TOL,
    Baseline,
    _failed,
    _PiecewiseHermitePath,
    _StraightPath,
    kinematic_limits,
    run_baselines,
    table,
    toppra_along,
    toppra_straight,
)
from pipeline.robots import build_robot
from pipeline.robots.textbook import InvertedPendulum, Planar2R
from pipeline.sim.trajectory import Trajectory
from pipeline.stages.inputs import StageInputs
from tests.reference import one_link as _ref1  # noqa: E402
from tests.reference import planar_2r as _ref2

# independent references (scipy only): energy integral + quadrature, and shooting on the switch times
T_STAR_ONE_LINK = _ref1.time_optimal()["T_star"]
T_STAR_2R = _ref2.time_optimal()["T_star"]

EX8_YAML = """\
title: "Exercise 8 (baseline test): 2R, time-optimal"
source: "Chapter 15, Exercise 8"
robot:
  model: planar_2r
  params: {m1: 1, m2: 1, l1: 1, l2: 1}
  torque_limits: [100, 100]
task:
  start: {q: [0, 0], qd: [0, 0]}
  goal: {q: ["90 deg", 0], qd: [0, 0]}
perturbation:
  params: {m1: 1.1, m2: 1.1}
  description: "masses +10 %"
stages:
  optimal: {cubic: false}
"""


def _plan(path):
    from pipeline.loading import load_problem
    from pipeline.stages import optimal

    P = load_problem(path)
    res = optimal.run(P, StageInputs(), P.config)
    assert res.ok, res.message
    return P, res.answers["T_star"], res.trajectories["plan"]


@pytest.fixture(scope="module")
def one_link():
    P, T_star, plan = _plan(Path(__file__).resolve().parent.parent / "problems" / "exercise_06.yaml")
    assert isinstance(P.robot, InvertedPendulum)
    assert T_star == pytest.approx(T_STAR_ONE_LINK, rel=1e-9)
    return dict(robot=P.robot, q0=P.q0, qf=P.qf, limits=P.limits, T_star=T_star, plan=plan,
                out=B.run_baselines(P.robot, P.q0, P.qf, P.limits, plan, ["toppra", "ruckig"]))


@pytest.fixture(scope="module")
def two_r(tmp_path_factory):
    path = tmp_path_factory.mktemp("ex8") / "exercise_08.yaml"
    path.write_text(EX8_YAML)
    P, T_star, plan = _plan(path)
    assert isinstance(P.robot, Planar2R)
    assert T_star == pytest.approx(T_STAR_2R, rel=1e-9)
    return dict(robot=P.robot, q0=P.q0, qf=P.qf, limits=P.limits, T_star=T_star, plan=plan,
                out=B.run_baselines(P.robot, P.q0, P.qf, P.limits, plan, ["toppra", "ruckig"]))


@pytest.fixture(params=["one_link", "two_r"])
def case(request):
    return request.getfixturevalue(request.param)


def _by_name(case):
    return {b.name: b for b in case["out"]}


def _independent_peak(robot, b, limits, extra=2001):
    """max |Q_i|/Qmax_i by robot.inverse_dynamics on the samples and on fresh dense instants."""
    tr = b.traj
    Q = np.array([robot.inverse_dynamics(q, qd, qdd) for q, qd, qdd in zip(tr.q, tr.qd, tr.qdd)])
    np.testing.assert_allclose(tr.Q, Q, rtol=1e-12, atol=1e-9)  # traj.Q is the true dynamics
    peak = np.max(np.abs(Q) / limits)
    for t in np.linspace(0.0, tr.T, extra):
        q, qd, qdd = tr.at(t)
        peak = max(peak, np.max(np.abs(robot.inverse_dynamics(q, qd, qdd)) / limits))
    return float(peak)


def test_names_and_statuses(case):
    out = case["out"]
    assert [b.name for b in out] == ["toppra_straight", "toppra_along_optimum", "ruckig_kinematic"]
    for b in out:
        assert b.status == "ok", b.message
        assert b.wall_time > 0 and np.isfinite(b.T) and b.traj is not None
        assert b.traj.T == pytest.approx(b.T, rel=1e-12)
        # rest to rest between the task's end points
        np.testing.assert_allclose(b.traj.q[0], case["q0"], atol=1e-9)
        np.testing.assert_allclose(b.traj.q[-1], case["qf"], atol=1e-6)
        np.testing.assert_allclose(b.traj.qd[[0, -1]], 0.0, atol=1e-6)


def test_toppra_straight_is_the_free_optimum_for_one_joint(one_link):
    r, T_star = one_link, one_link["T_star"]
    errs = []
    for g in (100, 200, 400, 800):
        b = B.toppra_straight(r["robot"], r["q0"], r["qf"], r["limits"], gridpoints=g)
        assert b.ok, b.message
        errs.append((b.T - T_star) / T_star)
    # the grid costs O(1/N): 2.5e-4 at N = 100 here, far inside the 1e-2 asked for at 200 points
    assert abs(errs[1]) < 1e-2
    assert all(e >= -1e-3 for e in errs)
    assert all(abs(b) < abs(a) for a, b in zip(errs, errs[1:])), errs  # converges with the grid
    assert abs(errs[-1]) < 1e-4


def test_toppra_along_optimum_gives_T_star_back(case):
    b = _by_name(case)["toppra_along_optimum"]
    # s = plan time is admissible, so TOPP-RA recovers T* up to the grid (cosine-clustered ends)
    assert b.T == pytest.approx(case["T_star"], rel=1e-3)
    assert b.notes["plan_T"] == pytest.approx(case["T_star"], rel=1e-12)


def test_along_optimum_converges_with_grid(two_r):
    r = two_r
    errs = [abs(B.toppra_along(r["robot"], r["plan"], r["limits"], g).T - r["T_star"]) for g in (100, 200, 400)]
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] / r["T_star"] < 2e-4


def test_path_constrained_never_beats_free_optimum(case):
    for name in ("toppra_straight", "toppra_along_optimum"):
        assert _by_name(case)[name].T >= case["T_star"] * (1 - 1e-3), name


def test_2r_straight_path_is_much_slower(two_r):
    # the free optimum bends the elbow on the way; holding theta2 = 0 costs about 50 %
    b = _by_name(two_r)["toppra_straight"]
    ratio = b.T / two_r["T_star"]
    assert ratio > 1.3 and ratio < 1.7, ratio


def test_toppra_torques_within_limits(case):
    for name in ("toppra_straight", "toppra_along_optimum"):
        b = _by_name(case)[name]
        peak = _independent_peak(case["robot"], b, case["limits"])
        # interpolation discretisation: limits hold at the grid; between, O(ds^2) excess at most
        assert peak <= 1 + 1e-2, (name, peak)
        assert b.peak_ratio == pytest.approx(peak, abs=1e-3)
        assert b.feasible == (b.peak_ratio <= 1 + 1e-6)


def test_ruckig_feasibility_flag_is_honest(case):
    b = _by_name(case)["ruckig_kinematic"]
    peak = _independent_peak(case["robot"], b, case["limits"])
    assert b.peak_ratio == pytest.approx(peak, rel=1e-5)
    assert b.feasible == (peak <= 1 + 1e-6)
    if b.feasible:  # any torque-feasible rest-to-rest motion takes at least T*
        assert b.T >= case["T_star"] * (1 - 1e-9)


def test_ruckig_limits_one_link_closed_form(one_link):
    # Q = m l^2 qdd - m g l sin(q): on [-45, 45] deg, max|G| = g sin 45, D = 1
    lim = B.kinematic_limits(one_link["robot"], one_link["q0"], one_link["qf"], one_link["limits"])
    a = 120 - 9.81 * np.sin(np.pi / 4)
    assert lim["a_max"][0] == pytest.approx(a, rel=1e-12)
    assert lim["v_max"][0] == pytest.approx(np.sqrt(a * np.pi / 2), rel=1e-12)
    T_bb = 2 * np.sqrt((np.pi / 2) / a)
    assert lim["j_max"][0] == pytest.approx(a / (0.1 * T_bb), rel=1e-12)
    b = _by_name(one_link)["ruckig_kinematic"]
    # jerk ramps make it slower than the double-integrator bang-bang with the same a_max
    assert b.T > T_bb


def test_failures_are_data():
    robot = InvertedPendulum({"m": 1, "l": 1})
    q0, qf = np.radians([45.0]), np.radians([-45.0])
    # gravity (9.81 sin 45 = 6.94 N m) cannot even be held with 5 N m
    out = B.run_baselines(robot, q0, qf, np.array([5.0]), None, ["toppra", "ruckig"])
    assert [b.status for b in out] == ["failed"] * 3
    assert all(b.message and b.traj is None and np.isnan(b.T) and not b.feasible for b in out)
    assert "not controllable" in out[0].message
    assert "no plan" in out[1].message
    assert "joint 1" in out[2].message
    assert B.toppra_straight(robot, q0, q0, [120.0]).status == "failed"
    with pytest.raises(ValueError, match="unknown baseline"):
        B.run_baselines(robot, q0, qf, [120.0], None, ["topp"])


def test_table_rows(one_link):
    head, rows = B.table(one_link["out"], one_link["T_star"], optimum_peak=1.0)
    assert len(head) == 7 and len(rows) == 4
    assert rows[0][0] == "free-path optimum"
    assert [r[0] for r in rows[1:]] == ["toppra_straight", "toppra_along_optimum", "ruckig_kinematic"]
    assert all(len(r) == len(head) for r in rows)


# ---- closed forms of a free mass ---------------------------------------------------------------------

def test_straight_path_derivatives():
    p = _StraightPath([0.5, -1.0], [2.0, 1.0])
    np.testing.assert_allclose(p(0.25), [0.875, -0.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(p(np.array([0.0, 1.0]), 1), [[1.5, 2.0], [1.5, 2.0]], rtol=0, atol=0)
    assert p(0.3, 2).tolist() == [0.0, 0.0] and p(0.3, 3).tolist() == [0.0, 0.0]
    assert p.dof == 2 and p.path_interval.tolist() == [0.0, 1.0]
    np.testing.assert_allclose(p.eval(0.5), p.position(0.5), rtol=0, atol=0)
    np.testing.assert_allclose(p.evald(0.5), [1.5, 2.0], rtol=0, atol=0)
    with pytest.raises(ValueError, match="order 4"):
        p(0.5, 4)


@pytest.mark.parametrize("m, d, Qmax", [(1.0, 1.0, 1.0), (2.0, -0.5, 3.0)])
def test_toppra_on_a_free_mass_approaches_bang_bang(m, d, Qmax):
    robot = build_robot("mass_spring_damper", {"m": m})
    b = toppra_straight(robot, np.array([0.2]), np.array([0.2 + d]), [Qmax], gridpoints=400)
    T_star = 2 * np.sqrt(m * abs(d) / Qmax)
    assert b.ok and b.feasible and b.peak_ratio <= 1 + FEAS_TOL
    assert T_star <= b.T <= T_star * (1 + 1e-2)        # conservative grid, 400 points: within 1 %
    tr = b.traj
    np.testing.assert_allclose(tr.q[0], [0.2], atol=1e-12)
    np.testing.assert_allclose(tr.q[-1], [0.2 + d], atol=1e-9)
    np.testing.assert_allclose([tr.qd[0, 0], tr.qd[-1, 0]], [0.0, 0.0], atol=1e-9)
    # the sampled torque is m x'' (the true dynamics of a free mass) and the dense output agrees
    np.testing.assert_allclose(tr.Q[:, 0], m * tr.qdd[:, 0], rtol=1e-12, atol=1e-12)
    # 4 samples per grid interval, at 0, 1/3, 2/3 and 1 of it: the dense output there is the sample
    k = len(tr.breaks) // 2
    t1 = tr.breaks[k] + (tr.breaks[k + 1] - tr.breaks[k]) / 3
    q, qd, qdd = tr.dense(t1, k)
    np.testing.assert_allclose([q[0], qd[0], qdd[0]], [tr.q[4 * k + 1, 0], tr.qd[4 * k + 1, 0], tr.qdd[4 * k + 1, 0]],
                               rtol=1e-12, atol=1e-12)
    assert tr.t[4 * k + 1] == pytest.approx(t1, abs=1e-15)


# ---- more closed forms and hand checks --------------------------------------------------------------------

def _mass_plan(m, d, Qmax, k=40):
    """The bang-bang optimum of a free mass as a sampled Trajectory (the switch instant twice)."""
    T = 2 * np.sqrt(m * d / Qmax)
    a = Qmax / m
    t1, t2 = np.linspace(0, T / 2, k), np.linspace(T / 2, T, k)
    q = np.r_[a * t1**2 / 2, d - a * (T - t2) ** 2 / 2][:, None]
    qd = np.r_[a * t1, a * (T - t2)][:, None]
    qdd = np.r_[np.full(k, a), np.full(k, -a)][:, None]
    return Trajectory(np.r_[t1, t2], q, qd, qdd, m * qdd, np.array([0.0, T / 2, T])), T


def test_hermite_path_splits_at_repeated_instants():
    # q = t^2 on [0, 0.5], then 0.25 + (t - 0.5) - (t - 0.5)^2: q and qd continuous, qdd jumps from 2 to -2;
    # the quintic Hermite pieces reproduce both quadratics exactly; at the break the right piece holds
    t1, t2 = np.array([0.0, 0.5]), np.array([0.5, 1.0])
    q = np.r_[t1**2, 0.25 + (t2 - 0.5) - (t2 - 0.5) ** 2][:, None]
    qd = np.r_[2 * t1, 1 - 2 * (t2 - 0.5)][:, None]
    qdd = np.r_[2.0, 2.0, -2.0, -2.0][:, None]
    p = _PiecewiseHermitePath(Trajectory(np.r_[t1, t2], q, qd, qdd, qdd, np.array([0.0, 0.5, 1.0])))
    assert p.starts.tolist() == [0.0, 0.5] and p.dof == 1 and p.path_interval.tolist() == [0.0, 1.0]
    s = np.array([0.1, 0.3, 0.5, 0.8])
    want = np.where(s < 0.5, s**2, 0.25 + (s - 0.5) - (s - 0.5) ** 2)
    np.testing.assert_allclose(p(s)[:, 0], want, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(p(s, 2)[:, 0], np.where(s < 0.5, 2.0, -2.0), rtol=1e-12)
    assert p(0.3).shape == (1,) and p(0.3)[0] == pytest.approx(0.09, rel=1e-13)
    assert p(np.array([[0.1, 0.8]])).shape == (1, 2, 1)
    # an instant repeated three times leaves a one-sample piece between, which is skipped
    t = np.r_[0.0, 0.5, 0.5, 0.5, 1.0]
    q3, qd3, qdd3 = np.r_[q[:2, 0], 0.25, q[2:, 0]][:, None], np.r_[qd[:2, 0], 1, qd[2:, 0]][:, None], \
        np.r_[qdd[:2, 0], 0, qdd[2:, 0]][:, None]
    p = _PiecewiseHermitePath(Trajectory(t, q3, qd3, qdd3, qdd3, np.array([0.0, 0.5, 1.0])))
    assert p.starts.tolist() == [0.0, 0.5] and len(p.pieces) == 2


def test_toppra_along_the_optimum_of_a_mass_is_the_optimum():
    # along its own path the bang-bang optimum cannot be beaten, and TOPP-RA's clustered grid
    # reaches it to ~1e-3 (toppra_along's docstring)
    plan, T = _mass_plan(2.0, 1.5, 3.0)
    robot = build_robot("mass_spring_damper", {"m": 2.0})
    tic = time.perf_counter()
    b = toppra_along(robot, plan, [3.0], gridpoints=150)
    elapsed = time.perf_counter() - tic
    assert b.ok and b.feasible and T * (1 - 1e-6) <= b.T <= T * (1 + 2e-3)
    assert 0 <= b.wall_time <= elapsed and b.notes["gridpoints"] == 150
    tr = b.traj
    assert tr.breaks[0] == 0.0 and tr.breaks[-1] == pytest.approx(b.T, rel=1e-15)
    # the dense evaluator agrees with the samples (both from the same timing law); sample row r
    # belongs to grid interval r // m (m samples per interval, both ends included: qdd jumps there)
    m = b.notes["samples_per_interval"]
    for row in (1, 7, 100, 301):
        q, qd, qdd = tr.dense(tr.t[row], row // m)
        np.testing.assert_allclose(np.r_[q, qd, qdd], np.r_[tr.q[row], tr.qd[row], tr.qdd[row]], rtol=1e-9, atol=1e-9)
    # nothing to follow
    assert toppra_along(robot, None, [3.0]).status == "failed"
    one = Trajectory(np.array([0.0]), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)),
                     np.array([0.0]))
    assert toppra_along(robot, one, [3.0]).message == "no plan to follow (the optimal stage gave no trajectory)"
    # a two-sample plan (one quintic piece) is still a path
    two = Trajectory(np.array([0.0, 1.0]), np.array([[0.0], [1.0]]), np.zeros((2, 1)), np.array([[6.0], [-6.0]]),
                     np.zeros((2, 1)), np.array([0.0, 1.0]))
    assert toppra_along(robot, two, [100.0], gridpoints=50).ok


def test_toppra_straight_with_a_speed_limit_accelerates_cruises_brakes():
    # m = 1, Qmax = 1, |v| <= 0.5, d = 2: T = d / v + v m / Qmax = 4.5 (the cruise is reached: v^2 m / Q < d)
    robot = build_robot("mass_spring_damper", {"m": 1.0})
    b = toppra_straight(robot, np.array([0.0]), np.array([2.0]), [1.0], gridpoints=400, velocity_limits=[0.5])
    assert b.ok and 4.5 <= b.T <= 4.5 * (1 + 1e-2)
    assert b.notes["velocity_limits"] == [0.5] and np.max(np.abs(b.traj.qd)) <= 0.5 * (1 + 1e-9)
    assert "velocity_limits" not in toppra_straight(robot, np.array([0.0]), np.array([2.0]), [1.0]).notes


def test_kinematic_limits_by_hand():
    # pendulum, m = 1, l = 1.5 (D = 2.25, G = 14.715 sin q), from 2.0 to 2.8 rad: |G| is largest at the
    # start (sin decreasing there); a = (Qmax - 14.715 sin 2) / 2.25, v = sqrt(a d), T_bb = 2 sqrt(d / a)
    pend = build_robot("pendulum", {"m": 1.0, "l": 1.5})
    lim = kinematic_limits(pend, [2.0], [2.8], [30.0])
    a = (30.0 - 14.715 * np.sin(2.0)) / 2.25
    np.testing.assert_allclose(lim["a_max"], [a], rtol=1e-12)
    np.testing.assert_allclose(lim["v_max"], [np.sqrt(a * 0.8)], rtol=1e-12)
    assert lim["T_bb"] == pytest.approx(2 * np.sqrt(0.8 / a), rel=1e-12)
    np.testing.assert_allclose(lim["j_max"], [a / (0.1 * lim["T_bb"])], rtol=1e-12)
    # exactly no acceleration left (G(pi/2) = 9.81 = Qmax for m = l = 1) is refused, and named
    with pytest.raises(ValueError, match="joint 1: gravity load"):
        kinematic_limits(build_robot("pendulum", {"m": 1.0, "l": 1.0}), [0.0], [np.pi / 2], [9.81])
    with pytest.raises(ValueError, match="start and goal coincide"):
        kinematic_limits(pend, [2.0], [2.0], [30.0])


def test_kinematic_limits_two_joints_one_still():
    # gravity-free 2R, joint 2 held at 0.5: D11(q2) is constant along the path; a_i = Qmax_i / D_ii;
    # joint 2 does not move and gets joint 1's speed
    robot = build_robot("planar_2r", {"m1": 1.0, "m2": 1.0, "l1": 1.0, "l2": 1.0, "g": 0.0})
    lim = kinematic_limits(robot, [0.0, 0.5], [0.8, 0.5], [10.0, 4.0])
    D = np.diag(robot.D([0.0, 0.5]))
    a = np.array([10.0, 4.0]) / D
    np.testing.assert_allclose(lim["a_max"], a, rtol=1e-12)
    np.testing.assert_allclose(lim["v_max"], [np.sqrt(a[0] * 0.8)] * 2, rtol=1e-12)
    with pytest.raises(ValueError, match="joint 2: gravity load"):
        kinematic_limits(build_robot("planar_2r", {"m1": 1.0, "m2": 1.0, "l1": 1.0, "l2": 1.0, "g": 9.81}),
                         [0.0, 0.0], [0.1, 0.1], [100.0, 1.0])


def test_ruckig_samples_the_uniform_grid_and_every_phase_boundary():
    robot = build_robot("mass_spring_damper", {"m": 1.0})
    tic = time.perf_counter()
    (b,) = run_baselines(robot, np.array([0.0]), np.array([1.0]), [1.0], None, names=["ruckig"])
    elapsed = time.perf_counter() - tic
    assert b.ok and 0 <= b.wall_time <= elapsed and b.notes["jerk_fraction"] == 0.1
    t = b.traj.t
    assert np.all(np.isin(np.linspace(0.0, b.T, 2001), t))
    assert b.traj.breaks.tolist() == [0.0, b.T]
    # the phase boundaries ruckig reports for the same input (rest to rest: no brake phase)
    from ruckig import InputParameter, Ruckig
    from ruckig import Trajectory as RTrajectory

    inp = InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [1.0]
    inp.max_velocity, inp.max_acceleration = [b.notes["v_max"][0]], [b.notes["a_max"][0]]
    inp.max_jerk = [b.notes["j_max"][0]]
    rt = RTrajectory(1)
    Ruckig(1).calculate(inp, rt)
    bounds = np.clip(np.cumsum(rt.profiles[0][0].t), 0.0, rt.duration)
    assert np.all(np.min(np.abs(t[None, :] - bounds[:, None]), axis=1) == 0.0)
    # the dense motion there: position and speed of the samples
    q, qd, _ = b.traj.dense(t[500])
    assert (q[0], qd[0]) == pytest.approx((b.traj.q[500, 0], b.traj.qd[500, 0]), rel=1e-12)


def test_summary_table_and_failures_by_hand():
    b = Baseline("x", 2.0, "ok", "fine", 0.1, None, True, 0.5)
    assert b.summary(4.0)["ratio_to_T_star"] == 0.5 and "ratio_to_T_star" not in b.summary()
    f = _failed("y", "broke", time.perf_counter())
    assert f.status == "failed" and np.isnan(f.T) and 0 <= f.wall_time < 1.0 and not f.feasible
    head, rows = table([b, f], T_star=4.0, optimum_peak=1 + FEAS_TOL, optimum_note="n")
    assert rows[0] == ["free-path optimum", "ok", "4.0000000000", "1", f"{1 + FEAS_TOL:.6f}", "yes", "n"]
    assert rows[1] == ["x", "ok", "2.0000000000", "0.500000", "0.500000", "yes", "fine"]
    assert rows[2] == ["y", "failed", "-", "-", "-", "-", "broke"]
    _, rows = table([b])
    assert rows == [["x", "ok", "2.0000000000", "-", "0.500000", "yes", "fine"]]
    _, rows = table([], T_star=4.0)
    assert rows[0][4:6] == ["", ""]
    _, rows = table([], T_star=4.0, optimum_peak=1 + 2 * FEAS_TOL)
    assert rows[0][5] == "no"


def test_kinematic_limits_names_the_joint_without_acceleration_among_two():
    # prismatic x then z (D = diag(m1 + m2, m2) = diag(3, 2), G = (0, m2 g)): joint 1 keeps
    # a = 1.5 / 3 = 0.5 (positive but below 1), joint 2 holds exactly its weight 2 x 9.81 = its limit
    from pipeline.robots.chain import ChainRobot

    robot = ChainRobot.from_spec({"links": [{"type": "prismatic", "axis": "x", "mass": 1.0},
                                            {"type": "prismatic", "axis": "z", "mass": 2.0}],
                                  "gravity": [0, 0, -9.81]})
    with pytest.raises(ValueError, match=r"joint 2: gravity load 19\.62 reaches the torque limit 19\.62"):
        kinematic_limits(robot, [0.0, 0.0], [1.0, 1.0], [1.5, 19.62])


# ---- the feasibility tolerance FEAS_TOL: peak |Q|/Qmax <= 1 + 1e-6 (module docstring) ---------------------
@pytest.mark.parametrize("excess,feasible", [(1e-3, False), (2e-6, False), (5e-7, True), (1e-12, True), (0.0, True),
                                             (-0.1, True)])
def test_baseline_feasibility_predicate(excess, feasible):
    # reference (hand): a unit mass (m = 1, c = k = 0) has Q = qdd, so a motion with constant
    # qdd = (1 + excess) Qmax peaks at |Q|/Qmax = 1 + excess; feasible <=> excess <= FEAS_TOL = 1e-6
    from pipeline.optimal.baselines import Motion, _finish
    from pipeline.robots.textbook import MassSpringDamper

    robot = MassSpringDamper({"m": 1.0})
    qmax, a = 2.0, 2.0 * (1 + excess)
    t = np.linspace(0.0, 1.0, 11)
    q, qd, qdd = (0.5 * a * t**2)[:, None], (a * t)[:, None], np.full((11, 1), a)
    b = _finish(robot, "probe", [qmax], Motion(1.0, t, q, qd, qdd, np.array([0.0, 1.0]), None, "probe"), 0.0, {})
    assert b.peak_ratio == pytest.approx(1 + excess, rel=1e-15, abs=1e-15)
    assert b.feasible is feasible
    assert ("within the torque limits" in b.message) is feasible
    assert ("exceeds the torque limit of joint 1" in b.message) is (not feasible)


@pytest.mark.parametrize("peak,cell", [(1 + 1e-3, "no"), (1 + 1e-12, "yes"), (1.0, "yes")])
def test_optimum_row_feasibility_uses_the_same_tolerance(peak, cell):
    # reference (hand): the free-path optimum row says "yes" iff peak <= 1 + 1e-6 (FEAS_TOL)
    from pipeline.optimal.baselines import table

    _, rows = table([], T_star=0.5, optimum_peak=peak)
    assert rows[0][0] == "free-path optimum" and rows[0][5] == cell
