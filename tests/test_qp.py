"""law 'qp' (pipeline.control.qp): computed torque projected on the torque box in the metric D^-1.

References: (a) computed torque (15.34) written out by hand with the 2R formulas of
tests/reference/planar_2r.py; (b) the KKT conditions of the box QP, and scipy.optimize.lsq_linear
on the same problem written as bounded least squares, plus exhaustive active-set enumeration
(tests/reference/box_qp.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from pipeline.control.qp import QPController, TorqueQP
from tests.reference import box_qp, planar_2r


def _random_spd(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T + 0.3 * np.eye(n)


def test_qp_equals_ctc_when_ctc_is_admissible(ex08_robot_plan):
    """(a) With generous limits (1e6 N m) the QP torque is computed torque to 1e-9 at random states."""
    robot, plan = ex08_robot_plan
    kP, kD = np.full(2, 400.0), np.full(2, 40.0)
    ctrl = QPController(robot, plan.trajectory, kP, kD, np.full(2, 1e6))
    ref = planar_2r.make_model()  # hand formulas, m1 = m2 = l1 = l2 = 1 (exercise 8's nominal model)
    rng = np.random.default_rng(1)
    for _ in range(50):
        t = rng.uniform(0, plan.T)
        q, qd = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)
        qdes, qddes, qdddes = plan.trajectory.at(t)
        Q, _ = ctrl.torque(q, qd, qdes, qddes, qdddes)
        # (15.34) by hand: Q = D (qdd_d + kD (qd_d - qd) + kP (q_d - q)) + H + G
        Q_ctc = ref.torque(q, qd, qdddes + kD * (qddes - qd) + kP * (qdes - q))
        np.testing.assert_allclose(Q, Q_ctc, rtol=1e-9, atol=1e-9)
    assert ctrl.qp.stats()["interior_calls"] == 50


@pytest.mark.parametrize("n", [2, 3, 7])
def test_osqp_solution_meets_kkt_and_agrees_with_scipy(n):
    """(b) Random SPD metrics, targets outside the box: KKT to OSQP's tolerance, and the same x as
    scipy's lsq_linear (min ||L^T (x - r)|| on the box, M = L L^T) and as active-set enumeration."""
    rng = np.random.default_rng(n)
    lim = rng.uniform(5, 50, n)
    qp = TorqueQP(lim)  # one problem object, updated and warm-started from call to call
    for _ in range(20):
        M, r = _random_spd(rng, n), rng.uniform(-3, 3, n) * lim
        x = qp.solve(M, r)
        g = M @ (x - r)                  # gradient; stationarity: g + y = 0 with y the bound multiplier
        y = -g
        tol = 1e-7 * max(1.0, np.max(np.abs(M @ r)))
        assert np.all(np.abs(x) <= lim + 1e-12)                                # primal feasibility
        up, lo = np.isclose(x, lim, rtol=0, atol=1e-9), np.isclose(x, -lim, rtol=0, atol=1e-9)
        free = ~(up | lo)
        assert np.all(np.abs(y[free]) <= tol)                                  # interior: no multiplier
        assert np.all(y[up] >= -tol) and np.all(y[lo] <= tol)                  # dual signs at the bounds
        L = np.linalg.cholesky(M)
        ref = lsq_linear(L.T, L.T @ r, bounds=(-lim, lim), method="bvls", tol=1e-14).x
        # lsq_linear BVLS (an active-set method, independent of OSQP's ADMM + polish): 1e-8
        np.testing.assert_allclose(x, ref, rtol=1e-8, atol=1e-8 * np.max(lim))
        if n <= 3:  # exhaustive enumeration of the 3^n active sets: exact up to round-off
            np.testing.assert_allclose(x, box_qp.solve_box_qp(M, r, lim), rtol=1e-8, atol=1e-8 * np.max(lim))
    st = qp.stats()
    assert st["osqp_calls"] + st["interior_calls"] + st["active_set_reused_calls"] == 20
    assert st["iterations_max"] >= 1


@pytest.mark.parametrize("n", [3, 7])
def test_active_set_warm_start_agrees_with_scipy_along_a_drifting_sequence(n):
    """(b') A slowly drifting (M, r), as along a trajectory: most calls are answered on the
    previous call's active set without OSQP, and every answer is scipy's BVLS solution (1e-8)."""
    rng = np.random.default_rng(10 + n)
    lim = rng.uniform(5, 50, n)
    M0, r0 = _random_spd(rng, n), rng.uniform(-3, 3, n) * lim
    qp = TorqueQP(lim)
    for k in range(60):
        E = 1e-2 * rng.normal(size=(n, n))
        M, r = M0 + E @ E.T, r0 + 0.3 * lim * np.sin(0.05 * k + np.arange(n))
        x = qp.solve(M, r)
        L = np.linalg.cholesky(M)
        ref = lsq_linear(L.T, L.T @ r, bounds=(-lim, lim), method="bvls", tol=1e-14).x  # independent active set
        np.testing.assert_allclose(x, ref, rtol=1e-8, atol=1e-8 * np.max(lim))
        assert np.all(np.abs(x) <= lim)
    st = qp.stats()
    assert st["active_set_reused_calls"] >= 30 and st["osqp_calls"] >= 1  # both paths were taken


@pytest.fixture(scope="module")
def ex08_robot_plan():
    from tests.conftest import run_cached

    r = run_cached("exercise_08")
    return r.problem.robot, r.plan
