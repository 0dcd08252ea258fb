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


def _enumerated_row_qp(M, r, A, l, u):
    """Independent reference for ``min 1/2 (x-r)^T M (x-r) s.t. l <= A x <= u``: the minimiser of
    every equality-constrained problem over every choice of active rows and sides, the cheapest
    feasible one kept (the optimum is one of them; no multiplier test needed)."""
    import itertools

    best, best_cost = None, np.inf
    m = len(l)
    for sides in itertools.product((0, -1, 1), repeat=m):
        S = [i for i in range(m) if sides[i]]
        if len(S) > len(r):
            continue
        if S:
            AS, bS = A[S], np.array([u[i] if sides[i] > 0 else l[i] for i in S])
            K = np.block([[M, AS.T], [AS, np.zeros((len(S), len(S)))]])
            try:
                x = np.linalg.solve(K, np.concatenate([M @ r, bS]))[:len(r)]
            except np.linalg.LinAlgError:
                continue
        else:
            x = r.copy()
        if np.all(A @ x <= u + 1e-9) and np.all(A @ x >= l - 1e-9):
            cost = (x - r) @ M @ (x - r)
            if cost < best_cost - 1e-12:
                best, best_cost = x, cost
    return best


@pytest.mark.parametrize("n", [2, 3])
def test_velocity_rows_qp_agrees_with_enumeration(n):
    """The box plus n general rows (law qp's velocity rows D^-1 Q in [lo, hi]) on random instances
    where the rows bind: RowQP (OSQP + exact active set) against exhaustive enumeration, 1e-8."""
    from pipeline.control.qp import RowQP

    rng = np.random.default_rng(100 + n)
    lim = rng.uniform(5, 50, n)
    qp, compared = RowQP(lim), 0
    for _ in range(15):
        M, r = _random_spd(rng, n), rng.uniform(-2, 2, n) * lim
        C = np.linalg.inv(_random_spd(rng, n))
        c0 = C @ np.clip(r, -lim, lim)            # row values at the clipped target: make some rows bind
        lo = c0 - rng.uniform(0.3, 0.8, n) * np.abs(c0) - 1e-3       # lo < hi always
        hi = c0 + rng.uniform(-0.2, 0.5, n) * np.abs(c0) + 1e-3
        x = qp.solve(M, r, C, lo, hi)
        A = np.vstack([np.eye(n), C])
        ref = _enumerated_row_qp(M, r, A, np.concatenate([-lim, lo]), np.concatenate([lim, hi]))
        if ref is None:  # rows incompatible with the box
            assert x is None
            continue
        assert x is not None
        np.testing.assert_allclose(x, ref, rtol=1e-8, atol=1e-8 * np.max(lim))
        compared += 1
    assert compared >= 8


def test_qp_keeps_the_velocity_limits(ex08_robot_plan):
    """Exercise 8 with velocity limits at 80 % of the plan's peak joint speeds: ctc overshoots
    them (it follows the plan), law qp with its velocity rows keeps every joint within them
    (continuous time: the row |qd + h qdd| <= v makes |qd| approach v no faster than exp(-t/h)),
    and with ``velocity_limits: false`` qp is the torque-only QP as before. On the nominal plant,
    since the rows predict the acceleration with the controller's model (on a perturbed plant
    they hold up to the model error)."""
    import pipeline

    robot, plan = ex08_robot_plan
    vpk = np.abs(plan.qd).max(axis=0)
    doc = pipeline.load("exercise_08").spec.model_dump(mode="json", exclude_none=True)
    doc["robot"]["velocity_limits"] = (0.8 * vpk).tolist()
    # the torque-only plan (state_limits: false), which runs beyond the velocity limits: the law
    # alone has to keep them
    doc["stages"] = {"optimal": {"state_limits": False}, "track": {"plant": "nominal", "controllers": [
        {"name": "ctc", "law": "ctc", "omega": 20, "xi": 1},
        {"name": "qp_v", "law": "qp", "omega": 20, "xi": 1},
        {"name": "qp", "law": "qp", "omega": 20, "xi": 1, "velocity_limits": False}]}}
    doc.pop("chapter", None)
    res = pipeline.run(pipeline.load(doc))
    track = res.stages["track"]
    trajs = track.trajectories
    v = 0.8 * vpk
    assert np.any(np.abs(trajs["ctc"].qd).max(axis=0) > v * 1.05)          # ctc breaks the limits
    assert np.all(np.abs(trajs["qp_v"].qd).max(axis=0) <= v * (1 + 1e-9))    # qp with its rows keeps them
    assert track.summary["qp_v"]["osqp"]["velocity_row_calls"] > 0
    assert np.abs(trajs["qp"].qd).max() > v.min()                            # the rows made the difference
    # time beyond the limits as the report states it: zero for qp_v, positive for ctc
    assert track.summary["qp_v"]["time_beyond_velocity_limit_s"] == [0.0, 0.0]
    assert max(track.summary["ctc"]["time_beyond_velocity_limit_s"]) > 0


def test_velocity_row_keys_belong_to_law_qp():
    """``velocity_limits: false`` / ``velocity_horizon`` on another law is refused, naming the controller."""
    import pipeline
    from pipeline.spec.faults import InputError

    doc = pipeline.load("exercise_08").spec.model_dump(mode="json", exclude_none=True)
    doc["stages"]["track"]["controllers"] = [{"name": "ctc", "law": "ctc", "omega": 20, "xi": 1,
                                              "velocity_horizon": 0.01}]
    with pytest.raises(InputError, match=r"controllers\[0\].*settings of law 'qp'"):
        pipeline.load(doc)


def test_velocity_horizon_outside_its_range_is_refused():
    """A horizon of 1e-300 s would overflow (v - qd) / h into non-finite OSQP bounds: refused by name."""
    import pipeline
    from pipeline.spec.faults import InputError

    doc = pipeline.load("exercise_08").spec.model_dump(mode="json", exclude_none=True)
    doc["stages"]["track"]["controllers"] = [{"name": "qp", "law": "qp", "omega": 20, "xi": 1,
                                              "velocity_horizon": 1e-300}]
    with pytest.raises(InputError, match=r"controllers\[0\]\.velocity_horizon: must be >= 1e-06"):
        pipeline.load(doc)
