"""A collocation solution as the plan (optimal.state_limited.collocation_plan) and the time scale
that holds the limits between its samples, against closed forms and a brute-force bisection."""

from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest

import pipeline
from pipeline.optimal.state_limited import CollocationMotion, time_scale
from pipeline.optimal.structure import MotionTask
from pipeline.robots.pin_equivalents import pinocchio_equivalent
from pipeline.robots.registry import build_robot

# Two decoupled rotors: a yaw joint (z) carrying, 1 m out, a roll joint (x) whose body has its
# centre on the roll axis and isotropic inertia, so the mass matrix is constant and diagonal and
# no Coriolis or gravity torque acts. Yaw inertia by hand: link 1 (Izz 0.1 + 1 kg x 0.5^2) plus
# link 2 (0.01 + 2 kg x 1^2) = 2.36 kg m^2.
ROTORS = {
    "title": "two decoupled rotors", "source": "test: the roll joint is free while the yaw joint decides T",
    "robot": {"model": "chain", "torque_limits": [10, 10],
              "chain": {"links": [
                  {"type": "revolute", "axis": "z", "mass": 1.0, "com": [0.5, 0, 0], "inertia": [0.0, 0.1, 0.1]},
                  {"type": "revolute", "axis": "x", "origin": [1, 0, 0], "mass": 2.0, "com": [0, 0, 0],
                   "inertia": [0.01, 0.01, 0.01]}],
                  "gravity": [0, 0, -9.81], "ee": [0, 0, 0]}},
    "task": {"start": {"q": [0, 0]}, "goal": {"q": [1.0, 0.1]}},
    "config": {"optimal": {"transcription": "collocation"}},
    "stages": {"optimal": {"cubic": False, "baselines": []}},
}


def test_free_joint_plan_is_the_retimed_collocation_motion():
    # the roll joint is free (any motion inside T), so no bang-bang structure is refined and the
    # plan is the collocation motion re-timed by TOPP-RA. The optimum is the yaw joint's own
    # bang-bang, T* = 2 sqrt(d I / Qmax) = 2 sqrt(2.36 / 10) (closed form): a feasible plan is
    # never below it, and the grid and the time scale leave it within 1e-4 relative above
    res = pipeline.run(pipeline.load(ROTORS), stages=["optimal"])
    opt = res.stages["optimal"]
    T_star = 2 * np.sqrt(1.0 * 2.36 / 10)
    assert opt.status == "warning" and "re-timed by TOPP-RA" in opt.summary["method"]
    assert "to hold the torque limits between the samples" in opt.summary["method"]  # no velocity limits here
    # the summary names the 120-interval grid the plan came from, and a check that is no integration
    assert opt.summary["direct"]["grid"] == 120 and opt.summary["direct"]["T"] < T_star * (1 + 1e-4)
    assert opt.summary["verification"]["method"].startswith("the end state of the plan's own motion")
    T = opt.summary["T_star"]
    assert T_star * (1 - 1e-9) <= T <= T_star * (1 + 1e-4)
    plan = opt.plan
    np.testing.assert_allclose(plan.q[-1], [1.0, 0.1], rtol=0, atol=1e-9)  # its own motion ends on the goal
    np.testing.assert_allclose(plan.qd[-1], [0.0, 0.0], rtol=0, atol=1e-9)
    assert np.max(np.abs(plan.trajectory.Q) / 10.0) <= 1.0


def test_mesh_refined_plan_states_its_distance_from_the_optimum():
    # the yaw joint within a velocity limit v = 1 rad/s: accelerate, cruise, brake (closed form,
    # decoupled rotors: T* = d/v + v/a, a = Qmax / I = 10 / 2.36); the roll joint is free, so no
    # structure is refined: the collocation solution is refined on its mesh (optimal.mesh), the roll
    # joint's motion picked by the secondary objective, and the re-timed plan certified by the final
    # mesh's KKT residual, the mesh gap, the limits and the goal. The plan is feasible (never below
    # T*) and on this closed form the stated distance (mesh gap + re-timing excess) covers its true one
    import copy

    d = copy.deepcopy(ROTORS)
    d["robot"]["velocity_limits"] = [1.0, 100.0]
    opt = pipeline.run(pipeline.load(d), stages=["optimal"]).stages["optimal"]
    T_star = 1.0 / 1.0 + 1.0 / (10 / 2.36)
    T = opt.summary["T_star"]
    cert = opt.summary["certificate"]
    res, g = cert["residuals"], cert["residuals"]["direct"]
    assert opt.status == "ok" and cert["verified"] and "mesh refinement: T" in opt.message
    assert cert["method"].startswith("the final mesh's minimum-time collocation problem")
    assert res["mesh_gap_ok"] and res["kkt_ok"] and res["retiming_ok"] and res["limits_ok"] and res["goal_ok"]
    assert g["plan_minus_direct"] == pytest.approx(T - opt.summary["direct"]["T"], rel=1e-12, abs=1e-15)
    assert T >= T_star * (1 - 1e-9)
    assert T - T_star <= res["mesh_gap"] + g["plan_minus_direct"]
    mesh = opt.summary["mesh_history"]
    assert mesh["converged"] and mesh["meshes"][0]["intervals"] == 24 and len(mesh["meshes"]) >= 2
    assert opt.summary["secondary"]["joints"] == ["q2"]  # the free roll joint, by the least squared torque
    # no chatter: the yaw torque goes +Qmax -> 0 (cruise) -> -Qmax, total variation 2 Qmax = 20 N m
    # (closed form); the plan keeps the collocation's own torques (SMOOTH_ROOM), not TOPP-RA's timing
    np.testing.assert_allclose(opt.summary["plan_torque_variation"][0], 20.0, rtol=1e-2)
    rows = dict((r[0], r[1]) for r in opt.tables["certificate"][1])
    assert rows["mesh_gap"] == res["mesh_gap"] and opt.tables["mesh history"][1][0][0] == 24


def _brute_force(robot, motion, limits, vel, samples=5000, margin=1e-5):
    """The least alpha by bisection with the inverse dynamics evaluated at every trial (what
    time_scale did before it split the torque into its terms)."""
    lim = np.asarray(limits, float)[:, None]
    per = max(8, samples // max(len(motion.t) - 1, 1))
    parts = [motion.many(np.linspace(motion.t[k], motion.t[k + 1], per), k) for k in range(len(motion.t) - 1)]
    q, qd, qdd = (np.vstack([p[j] for p in parts]).T for j in range(3))
    ID = robot.mapped("id", q.shape[1])

    def ok(a):
        if np.max(np.abs(np.array(ID(q, qd / a, qdd / a**2))) / lim) > 1 - margin:
            return False
        return vel is None or float(np.max(np.abs(qd) / (a * np.asarray(vel, float)[:, None]))) <= 1 - margin

    lo, hi = 1.0, 2.0
    if ok(1.0):
        return 1.0
    while not ok(hi):
        lo, hi = hi, 2 * hi
    while hi / lo - 1 > 1e-10:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def _motion(n, seed=1, nodes=6, T=0.4):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, T, nodes)
    A = rng.normal(size=(nodes - 1, 2, n)) * 40
    A[1:, 0] = A[:-1, 1]  # continuous acceleration
    X = np.zeros((nodes, 2 * n))
    X[0, n:] = rng.normal(size=n) * 3
    for k in range(nodes - 1):  # the exact integrals of the linear acceleration (CollocationMotion)
        h = t[k + 1] - t[k]
        aL, aR = A[k, 0], A[k, 1]
        X[k + 1, :n] = X[k, :n] + X[k, n:] * h + aL * h**2 / 2 + (aR - aL) * h**2 / 6
        X[k + 1, n:] = X[k, n:] + (aL + aR) * h / 2
    return SimpleNamespace(t=t, X=X, A=A)


def _robot(kind):
    if kind == "2r":
        return pinocchio_equivalent(build_robot("planar_2r", {"m1": 1.0, "m2": 1.0, "l1": 1.0, "l2": 1.0}))
    from pipeline.robots.chain import ChainRobot
    from tests.test_arc_times import DAMPED

    return ChainRobot.from_spec(DAMPED)  # a damped spatial 3-joint chain: the term linear in qd too


@pytest.mark.parametrize("kind, Qmax", [("2r", 30.0), ("2r", 80.0), ("damped", 12.0), ("damped", 20.0)])
def test_time_scale_split_equals_bisection_on_the_dynamics(kind, Qmax):
    # a Pinocchio chain (Coriolis quadratic in qd, gravity in q, damping linear in qd) moving fast:
    # the split torque G + (V2 + A) / alpha^2 + V1 / alpha gives the alpha of the brute-force
    # bisection to 1e-10
    robot = _robot(kind)
    n = robot.nq
    motion = CollocationMotion(robot, _motion(n))
    got, want = time_scale(robot, motion, [Qmax] * n, [20.0] * n), _brute_force(robot, motion, [Qmax] * n, [20.0] * n)
    assert want > 1.0
    assert got == pytest.approx(want, rel=2e-10)


class _Cubic:
    """A 1-DOF model whose torque has a term cubic in the speed: not of the rigid-body form."""

    nq = 1

    def mapped(self, name, N):
        q, qd, qdd = ca.SX.sym("q", 1, N), ca.SX.sym("qd", 1, N), ca.SX.sym("qdd", 1, N)
        return ca.Function("id", [q, qd, qdd], [qdd + 0.5 * qd**3 + 2.0 * qd**2])


def test_time_scale_evaluates_a_model_not_of_rigid_body_form():
    # the alpha = 1.7 probe finds the cubic term and the bisection evaluates the model at every
    # trial: the same alpha as the brute force
    robot = _Cubic()
    motion = CollocationMotion(SimpleNamespace(nq=1), _motion(1, seed=4))
    got, want = time_scale(robot, motion, [5.0], None), _brute_force(robot, motion, [5.0], None)
    assert want > 1.0
    assert got == pytest.approx(want, rel=2e-10)


def _rotors_direct():
    """(problem, torque-only solver, its selection: refined (None here) and the direct solution)."""
    from pipeline.optimal.solve import TimeOptimal

    pr = pipeline.load(ROTORS)
    opt = TimeOptimal(pr.robot, pr.limits, pr.x0, pr.xf, pr.config.optimal, pr.config.simulate, cubic=False)
    starts, _ = opt.multistart(pr.q0, pr.qf)
    starts = opt.refine_candidates(starts)
    refined, direct, _, _ = opt.select(starts, [])
    return pr, opt, refined, direct


def test_collocation_plan_is_memoised_by_its_key():
    # the torque-only solver plans a candidate once per key (the check and the report reuse it)
    _, opt, refined, direct = _rotors_direct()
    assert refined is None and direct.A is not None
    first = opt.plan_for(None, direct, key="k")
    assert opt.plan_for(None, direct, key="k") is first
    assert opt.plan_for(None, direct) is not first  # no key: planned afresh


class _Counting:
    """A robot whose inverse-dynamics map counts its calls."""

    def __init__(self, robot):
        self.robot, self.nq, self.calls = robot, robot.nq, 0

    def mapped(self, name, N):
        fn = self.robot.mapped(name, N)

        def call(*args):
            self.calls += 1
            return fn(*args)

        return call


def test_time_scale_evaluates_a_rigid_body_model_five_times():
    # the split form is used for a rigid-body model: G, two speed probes, the full torque and the
    # check at alpha = 1.7, then the bisection without the dynamics (a model not of that form is
    # evaluated at every trial: more calls)
    for kind, Qmax in (("2r", 30.0), ("damped", 20.0)):
        robot = _Counting(_robot(kind))
        n = robot.nq
        motion = CollocationMotion(robot.robot, _motion(n))
        assert 1.0 < time_scale(robot, motion, [Qmax] * n, [20.0] * n) < np.inf
        assert robot.calls == 5
    cubic = _Counting(_Cubic())
    cubic.nq = 1
    assert time_scale(cubic, CollocationMotion(SimpleNamespace(nq=1), _motion(1, seed=4)), [5.0], None) > 1.0
    assert cubic.calls > 20


def test_a_path_that_no_slow_down_can_time_is_refused_with_the_reason():
    # a velocity limit of 1e-300 rad/s on the yaw joint: TOPP-RA cannot re-time the path, no uniform
    # slow-down up to 1e6 x holds the limit, and the stage says so instead of planning beyond it
    from pipeline.optimal.solve import OptimalFailed
    from pipeline.optimal.state_limited import collocation_plan

    pr, _, _, direct = _rotors_direct()
    with pytest.raises(OptimalFailed, match="velocity limit too small"):
        collocation_plan(pr.robot, direct, MotionTask.of(pr.x0, pr.xf, pr.limits, vel=np.array([1e-300, 10.0])), 100, "test")
