"""The chain refinement's building blocks against second methods: Pinocchio-derivative RK6
sensitivities vs CasADi's SX derivatives of the same map and vs finite differences; SLSQP on
the Pinocchio map vs IPOPT on the CasADi map; inverse-dynamics collocation vs RK4 shooting."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.optimal.bangbang import _phase_sensitivity, _refine_nlp, _refine_sqp, detect, phase_map
from pipeline.optimal.direct import CollocationOCP, DirectOCP, initial_guesses, time_estimate
from pipeline.optimal.phase_flow import flow_for
from pipeline.optimal.structure import MotionTask, RefineSettings, Structure
from pipeline.robots.chain import ChainRobot

UR5 = "example-robot-data:ur_description/urdf/ur5_robot.urdf"
WRISTS = {"wrist_1_joint": -1.57, "wrist_2_joint": 0.0, "wrist_3_joint": 0.0}


@pytest.fixture(scope="module")
def ur5():
    return ChainRobot.from_urdf(UR5, {"ee_frame": "tool0"})


@pytest.fixture(scope="module")
def arm3():
    """The UR5 with its wrist locked: a 3-joint spatial arm whose refinement IPOPT does quickly."""
    return ChainRobot.from_urdf(UR5, {"ee_frame": "tool0"}, locked_joints=WRISTS)


def test_pinocchio_sensitivities_equal_casadi_and_finite_differences(ur5):
    flow = flow_for(ur5)
    rng = np.random.default_rng(3)
    x, u, tau, m = rng.uniform(-1, 1, 12), rng.uniform(-20, 20, 6), 0.03, 8
    xe, P, s = flow.phase_sensitivity(x, u, tau, m)
    # reference 1: CasADi's SX derivative of the same RK6 map (the closed-form models' path)
    xc, Pc, sc = (np.array(v) for v in _phase_sensitivity(ur5, m)(x, u, tau))
    np.testing.assert_allclose(xe, xc.ravel(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(P, Pc, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(s, sc.ravel(), rtol=1e-10, atol=1e-10)
    # reference 2: central differences of flow.phase (error ~ eps^2 |x'''| + 1e-16 / eps: 1e-6)
    eps = 1e-6
    fd_s = (flow.phase(x, u, tau + eps, m) - flow.phase(x, u, tau - eps, m)) / (2 * eps)
    np.testing.assert_allclose(s, fd_s, rtol=1e-6, atol=1e-6)
    for k in (0, 5, 11):
        e = np.zeros(12)
        e[k] = eps
        fd = (flow.phase(x + e, u, tau, m) - flow.phase(x - e, u, tau, m)) / (2 * eps)
        np.testing.assert_allclose(P[:, k], fd, rtol=1e-6, atol=1e-6)


def _task(robot):
    q0, qf = np.array([0.0, -1.57, 0.0]), np.array([1.0, -1.0, 0.9])
    x0, xf = np.concatenate([q0, np.zeros(3)]), np.concatenate([qf, np.zeros(3)])
    lim = np.asarray(robot.urdf_limits["torque"], float)
    return x0, xf, lim, DirectOCP.state_scale(x0, xf, time_estimate(robot, x0, xf, lim))


def test_collocation_finds_the_shooting_structure_and_time(arm3):
    x0, xf, lim, _ = _task(arm3)
    label, T0, X, U = initial_guesses(arm3, x0, xf, lim, 24, 1)[0]
    col = CollocationOCP(arm3, lim, N=24, tol=1e-8, max_iter=300).solve(x0, xf, T0, X, U)
    sh = DirectOCP(arm3, lim, N=24, M=1, tol=1e-8, max_iter=300).solve(x0, xf, T0, X, U)
    assert col.success and sh.success
    # two transcriptions of one OCP on one grid: T within their O(h^2) grid errors (0.5 %)
    assert col.T == pytest.approx(sh.T, rel=5e-3)
    # the same torque on the same grid, interval by interval: at +limit / -limit / inside (this task's
    # shoulder-pan torque leaves its limits for the last third in both: neither is bang-bang there)
    s_col, s_sh = (detect(d, lim, sat_tol=0.02, max_transition=2) for d in (col, sh))
    assert s_col.bang_bang == s_sh.bang_bang
    cls = [np.where(d.U / lim > 0.98, 1, np.where(d.U / lim < -0.98, -1, 0)) for d in (col, sh)]
    assert np.mean(cls[0] == cls[1]) >= 0.9
    np.testing.assert_allclose(col.U, sh.U, rtol=0, atol=0.35 * lim.max())


def test_slsqp_on_pinocchio_equals_ipopt_on_casadi(arm3):
    x0, xf, lim, xs = _task(arm3)
    label, T0, X, U = initial_guesses(arm3, x0, xf, lim, 24, 1)[0]
    d = CollocationOCP(arm3, lim, N=24, tol=1e-8, max_iter=300).solve(x0, xf, T0, X, U)
    st = detect(d, lim, sat_tol=0.02, max_transition=2)
    # a short opposite pulse of joint 1 in the middle of a phase: more phases than states, so
    # both solvers have to optimise (this task's optimum has an interior arc of joint 1 at T
    # ~0.2601 s: with the order free, the pulse is used, not collapsed)
    j = int(np.argmax(st.durations))
    a = st.durations[j] / 2
    pulse = st.signs[j].copy()
    pulse[0] = -pulse[0]
    signs = np.vstack([st.signs[:j + 1], pulse[None, :], st.signs[j:]])
    durs = np.concatenate([st.durations[:j], [a - 5e-4, 1e-3, a - 5e-4], st.durations[j + 1:]])
    guess = Structure(signs, durs, True)
    steps = [64] * len(durs)
    task, settings = MotionTask.of(x0, xf, lim, xs), RefineSettings(steps=64, tol=1e-13, max_step=1e300, max_wall_time=60.0)
    fixed = _refine_nlp(arm3, task, guess, steps, settings)  # IPOPT on the guess's order
    got = _refine_sqp(arm3, task, guess, settings)
    assert fixed.success and got.success, (fixed.status, got.status)
    # SLSQP's switch instants may change the order of two joints' switches, which the durations
    # cannot: its optimum is no longer than the fixed-order one (here 0.26048 < 0.26147 s)
    assert got.T <= fixed.T * (1 + 1e-12)
    assert got.residual < 1e-12
    # reference: IPOPT on the CasADi RK6 map with durations as the unknowns, started 1 % off on the
    # order SLSQP found; the optimum of that order is the same point to the solvers' tolerance
    start = Structure(got.structure.signs, got.structure.durations * np.linspace(0.99, 1.01, len(got.structure.durations)),
                      True)
    ref = _refine_nlp(arm3, task, start, [64] * len(start.durations), settings)
    assert ref.success, ref.status
    assert got.T == pytest.approx(ref.T, rel=1e-11)
    np.testing.assert_allclose(got.structure.durations, ref.structure.durations, rtol=1e-7, atol=1e-9)


def test_pmp_transition_by_rk6_hops_equals_cvodes(arm3):
    from pipeline.optimal import pmp

    x0, xf, lim, xs = _task(arm3)
    label, T0, X, U = initial_guesses(arm3, x0, xf, lim, 24, 1)[0]
    d = CollocationOCP(arm3, lim, N=24, tol=1e-8, max_iter=300).solve(x0, xf, T0, X, U)
    st = detect(d, lim, sat_tol=0.02, max_transition=2)
    sc = pmp._schedule(st, lim, 400, 3)
    # reference: the closed-form models' path, CVODES on x and Phi' = -A^T Phi at rtol 1e-12
    xb_c, Pb_c, smp_c = pmp._state_and_transition(pmp._functions(arm3), sc, x0, 1e-12, 1e-13)
    xb_f, Pb_f, smp_f = pmp._state_and_transition_flow(flow_for(arm3), sc, x0)
    np.testing.assert_allclose(np.array(xb_f), np.array(xb_c), rtol=0, atol=1e-9)
    for j in range(sc.J):
        scale = max(np.abs(Pb_c[j]).max(), 1.0)
        np.testing.assert_allclose(Pb_f[j], Pb_c[j], rtol=0, atol=1e-8 * scale)
        tc, Xc, Pc = smp_c[j]
        tf, Xf, Pf = smp_f[j]
        np.testing.assert_allclose(tf, tc, rtol=0, atol=1e-15)
        np.testing.assert_allclose(Xf, Xc, rtol=0, atol=1e-9)
        np.testing.assert_allclose(Pf, Pc, rtol=0, atol=1e-8 * scale)


# ---- the Pinocchio phase maps against the CasADi ones, damping included ------------------------------

DAMPED = ChainRobot.from_spec({"links": [
    {"type": "revolute", "mass": 1.2, "com": [0.4, 0.05, 0], "inertia": 0.02, "damping": 0.3},
    {"type": "revolute", "origin": [0.8, 0, 0], "mass": 0.7, "com": [0.3, 0, 0], "inertia": 0.01, "damping": 0.1}]})
X0, U, TAU, M = np.array([0.3, -0.5, 0.8, -0.4]), np.array([2.0, -1.0]), 0.37, 8


def test_phase_matches_the_casadi_map_of_the_same_chain():
    flow = flow_for(DAMPED)
    assert flow is not None and flow._damped
    ref = np.array(phase_map(DAMPED, M)(X0, U, TAU)).ravel()
    np.testing.assert_allclose(flow.phase(X0, U, TAU, M), ref, rtol=1e-12, atol=1e-12)


def test_sensitivities_match_central_differences():
    flow = flow_for(DAMPED)
    x, P, s = flow.phase_sensitivity(X0, U, TAU, M)
    np.testing.assert_allclose(x, flow.phase(X0, U, TAU, M), rtol=1e-13, atol=1e-13)
    eps = 1e-6
    P_fd = np.column_stack([(flow.phase(X0 + eps * e, U, TAU, M) - flow.phase(X0 - eps * e, U, TAU, M)) / (2 * eps)
                            for e in np.eye(4)])
    s_fd = (flow.phase(X0, U, TAU + eps, M) - flow.phase(X0, U, TAU - eps, M)) / (2 * eps)
    # central differences: error ~ eps^2 |x'''| ~ 1e-10 (rounding ~ 1e-16 / eps = 1e-10)
    np.testing.assert_allclose(P, P_fd, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(s, s_fd, rtol=1e-7, atol=1e-8)
    # several phases at once equal one by one
    X, Ps, ss = flow.phases_sensitivity(np.vstack([X0, X0 * 0.5]), np.vstack([U, -U]), [TAU, 0.2], M)
    x2, P2, s2 = flow.phase_sensitivity(X0 * 0.5, -U, 0.2, M)
    np.testing.assert_allclose(X[1], x2, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(Ps[1], P2, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(ss[1], s2, rtol=1e-13, atol=1e-13)


def test_textbook_models_have_no_flow():
    from pipeline.robots import build_robot

    assert flow_for(build_robot("pendulum", {"m": 1.0, "l": 1.0})) is None
