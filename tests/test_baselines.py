"""Path-constrained (TOPP-RA) and kinematic (ruckig) baselines against the free-path optimum.

References:
* one-link arm of exercise 6 (m = l = 1, |Q| <= 120 N m, 45 deg -> -45 deg): T* from the energy
  integral plus quadrature, tests/reference/one_link.py (0.2346790400383 s). For one joint the
  straight path is the only path, so TOPP-RA along it must reproduce T* up to its grid.
* 2R of exercise 8 (unit masses and lengths, |Q| <= 100 N m, (0, 0) -> (pi/2, 0)): T* from the
  optimal stage (multi-phase shooting, 0.40376550949 s). Along the optimum's own path TOPP-RA must
  give T* back; along any path it cannot beat T* (the free-path optimum is the minimum over paths).
Torque feasibility is recomputed here sample by sample with robot.inverse_dynamics and on fresh
instants through each trajectory's dense evaluator, independently of the module's own check.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.optimal import baselines as B
from pipeline.robots.textbook import InvertedPendulum, Planar2R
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
