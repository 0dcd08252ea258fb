"""law 'qp' (pipeline.control.qp): computed torque projected on the torque box in the metric D^-1.

References: (a) computed torque (15.34) written out by hand with the 2R formulas of
tests/reference/planar_2r.py; (b) the KKT conditions of the box QP, and scipy.optimize.lsq_linear
on the same problem written as bounded least squares, plus exhaustive active-set enumeration
(tests/reference/box_qp.py); (c) small instances whose minimiser is derived by hand, which the
exact active-set solves (``_kkt``, ``_kkt_rows``) must meet to 1e-13 (OSQP's own iterate, at eps
1e-10, would not), and the counters ``stats()`` reports.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from pipeline.control.qp import QPController, RowQP, TorqueQP, _core_of
from pipeline.control.settings import Gains, Law
from pipeline.spec.faults import SolverError
from tests.reference import box_qp, planar_2r


def _random_spd(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T + 0.3 * np.eye(n)


def test_qp_equals_ctc_when_ctc_is_admissible(ex08_robot_plan):
    """(a) With generous limits (1e6 N m) the QP torque is computed torque to 1e-9 at random states."""
    robot, plan = ex08_robot_plan
    kP, kD = np.full(2, 400.0), np.full(2, 40.0)
    ctrl = QPController(robot, plan.trajectory, Law("qp", Gains(kP, kD), np.full(2, 1e6)))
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


# ---- the QPs on instances solved by hand, to machine precision (the exact active-set solves), and their counters ---


EXACT = dict(rtol=0, atol=1e-13)


def test_box_qp_counts_interior_polished_and_reused_calls():
    qp = TorqueQP(np.array([1.0, 1.0]))
    # inside the box (one component exactly on it: |Q| <= limits is admissible): Q_ref itself
    np.testing.assert_array_equal(qp.solve(np.eye(2), np.array([1.0, 0.5])), [1.0, 0.5])
    np.testing.assert_array_equal(qp.solve(np.eye(2), np.array([-1.0, -1.0])), [-1.0, -1.0])
    assert qp.stats() == {"osqp_calls": 0, "interior_calls": 2, "active_set_reused_calls": 0}
    # M = I: the minimiser is the clipped target [1, 0.5]; OSQP, then its active set solved exactly
    np.testing.assert_allclose(qp.solve(np.eye(2), np.array([2.0, 0.5])), [1.0, 0.5], **EXACT)
    # OSQP's warm start y = -(P x + q) = -(x - r) = [1, 0] (P x + q + A^T y = 0, A = I)
    np.testing.assert_allclose(qp._y, [1.0, 0.0], **EXACT)
    # same active set (x1 on its upper bound): answered without OSQP
    np.testing.assert_allclose(qp.solve(np.eye(2), np.array([3.0, -0.25])), [1.0, -0.25], **EXACT)
    st = qp.stats()
    assert (st["osqp_calls"], st["interior_calls"], st["polished_calls"], st["active_set_reused_calls"]) == (1, 2, 1, 1)
    assert 0.0 < st["solve_time_total_s"] < 5.0 and st["iterations_max"] >= 1


def test_box_qp_with_a_coupled_metric():
    # M = [[2, 1], [1, 2]], r = [2, 0], |x| <= 1. With x1 = 1 on its bound, stationarity of the free
    # x2: M21 (x1 - r1) + M22 (x2 - r2) = 0 -> 1 (1 - 2) + 2 x2 = 0 -> x2 = 0.5; the bound's
    # multiplier -g1 = -(2 (1 - 2) + 1 (0.5 - 0)) = 1.5 >= 0: optimal.
    M = np.array([[2.0, 1.0], [1.0, 2.0]])
    qp = TorqueQP(np.array([1.0, 1.0]))
    np.testing.assert_allclose(qp.solve(M, np.array([2.0, 0.0])), [1.0, 0.5], **EXACT)
    # a callable metric is evaluated only when the target is outside the box
    called = []
    qp.solve(lambda: called.append(1) or M, np.array([0.1, 0.1]))
    assert called == []
    # the mirror image of the first case (joints swapped, signs flipped): x2 = -1, x1 = -0.5
    np.testing.assert_allclose(qp.solve(lambda: called.append(1) or M, np.array([0.0, -2.0])), [-0.5, -1.0], **EXACT)
    assert called == [1]


def test_osqp_failure_is_a_solver_error_and_osqp_prints_nothing(capfd):
    qp = TorqueQP(np.array([1.0, 1.0, 1.0]), max_iter=1, polishing=False)
    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, 3))
    with pytest.raises(SolverError, match="OSQP"):
        qp.solve(A @ A.T + np.eye(3), np.array([5.0, -4.0, 3.0]))
    TorqueQP(np.array([1.0, 1.0])).solve(np.eye(2), np.array([2.0, 0.5]))
    assert capfd.readouterr().out == ""   # verbose off, OSQP's own (printing) polish off


def test_core_of_uses_the_extension_object_only_when_complete():
    qp = TorqueQP(np.array([1.0, 1.0]))
    qp.solve(np.eye(2), np.array([2.0, 0.5]))
    assert qp._core is not None and qp._core is qp._prob._solver   # osqp 1.x layout

    class Partial:
        _solver = type("S", (), {"update_data_vec": None})()      # lacks the other entry points
    assert _core_of(Partial()) is None
    assert _core_of(object()) is None


def test_row_qp_hand_solutions():
    lim = np.array([1.0, 1.0])
    C = np.array([[1.0, 1.0], [0.0, 1.0]])
    free = np.array([-10.0, -10.0]), np.array([10.0, 10.0])
    # OSQP at a loose 1e-6 (its iterate is then off by ~1e-11 or more on these): 1e-13 is the exact
    # active-set solve's doing, never OSQP's
    qp = RowQP(lim, eps_abs=1e-6, eps_rel=1e-6)
    # x1 + x2 <= 0.6 binding, M = I: the projection of r = [0.5, 0.5] on the half-plane,
    # r - ((a.r - b) / |a|^2) a = [0.5, 0.5] - 0.2 [1, 1] = [0.3, 0.3]
    np.testing.assert_allclose(qp.solve(np.eye(2), np.array([0.5, 0.5]), C, free[0], np.array([0.6, 10.0])),
                               [0.3, 0.3], **EXACT)
    # the same row as a lower bound, x1 + x2 >= 0.6 from r = [0.2, 0.2]: [0.2, 0.2] + 0.1 [1, 1]
    np.testing.assert_allclose(qp.solve(np.eye(2), np.array([0.2, 0.2]), C, np.array([0.6, -10.0]), free[1]),
                               [0.3, 0.3], **EXACT)
    # box and row together: r = [2, 0], x1 <= 1, x1 + x2 <= 0.5. KKT with x = [1, -0.5]:
    # x - r + lam_box [1, 0] + lam_row [1, 1] = 0 -> lam_row = 0.5, lam_box = 0.5, both >= 0
    np.testing.assert_allclose(qp.solve(np.eye(2), np.array([2.0, 0.0]), C, free[0], np.array([0.5, 10.0])),
                               [1.0, -0.5], **EXACT)
    # rows that the box cannot meet (x1 + x2 >= 5 with |x| <= 1): None, counted
    assert qp.infeasible == 0
    assert qp.solve(np.eye(2), np.array([0.5, 0.5]), C, np.array([5.0, -10.0]), free[1]) is None
    assert qp.infeasible == 1
    assert 0.0 < float(np.sum(qp.solve_times)) < 5.0


class _Diag:
    """A 2-joint model with constant inertia diag(1, 4), H = 0 and G = [1, -1] (CasADi functions
    as Robot.fn provides them): torques and accelerations then follow by hand, and the Cholesky
    factor diag(1, 2) is exact, so D^-1 is too."""

    nq = 2

    def __init__(self):
        import casadi as ca

        q, qd = ca.SX.sym("q", 2), ca.SX.sym("qd", 2)
        D = ca.diag(ca.DM([1.0, 4.0]))
        fn = type("Fn", (), {})()
        fn.D = ca.Function("D", [q], [D + 0 * q[0]])
        fn.H = ca.Function("H", [q, qd], [ca.DM.zeros(2) + 0 * q[0]])
        fn.C = ca.Function("C", [q, qd], [ca.DM.zeros(2, 2) + 0 * q[0]])
        fn.G = ca.Function("G", [q], [ca.DM([1.0, -1.0]) + 0 * q[0]])
        self.fn = fn


def test_qp_controller_metric_defaults_and_velocity_rows():
    model = _Diag()
    kP, kD = np.array([4.0, 4.0]), np.array([0.0, 0.0])
    c = QPController(model, None, Law("qp", Gains(kP, kD), np.array([100.0, 100.0])))
    assert c.n_aux == 0 and c.horizon == 0.005 and c.rows is None
    D = np.diag([1.0, 4.0])
    np.testing.assert_allclose(c.metric(D), np.diag([1.0, 0.25]), **EXACT)           # inertia: D^-1
    a = QPController(model, None, Law("qp", Gains(kP, kD), np.array([100.0, 100.0])), weight="acceleration")
    np.testing.assert_allclose(a.metric(D), np.diag([1.0, 0.0625]), **EXACT)        # D^-2
    # computed torque (15.34) at q = [1, 0], q_d = 0: qdd = -kP q = [-4, 0], Q = D qdd + G = [-3, -1]
    z = np.zeros(2)
    Q, Qc = c.torque(np.array([1.0, 0.0]), z, z, z, z)
    np.testing.assert_allclose(Qc, [-3.0, -1.0], **EXACT)
    np.testing.assert_allclose(Q, [-3.0, -1.0], **EXACT)
    # velocity rows, v = [1, 1], horizon h = 0.5, at qd = [0.5, 0]: joint 1 may accelerate at most
    # (v - qd) / h = 1 rad/s^2. The target qdd = kP (q_d - q) = [4, 0] at q = [-1, 0] breaks it: the
    # row binds, qdd1 = 1 -> Q1 = 1 * 1 + 1 = 2 (a diagonal metric decouples the joints); Q2 = -1.
    rows = Law("qp", Gains(kP, kD), np.array([100.0, 100.0]), velocity_limits=np.array([1.0, 1.0]), velocity_horizon=0.5)
    v = QPController(model, None, rows, eps_abs=1e-6, eps_rel=1e-6)   # loose OSQP: exactness from the active-set solve
    Q, Qc = v.torque(np.array([-1.0, 0.0]), np.array([0.5, 0.0]), z, z, z)
    np.testing.assert_allclose(Qc, [5.0, -1.0], **EXACT)
    np.testing.assert_allclose(Q, [2.0, -1.0], **EXACT)
    # the lower row: qd = [-0.5, 0], target qdd = [-4, 0]: qdd1 >= (-v - qd) / h = -1 -> Q1 = 0
    Q, _ = v.torque(np.array([1.0, 0.0]), np.array([-0.5, 0.0]), z, z, z)
    np.testing.assert_allclose(Q, [0.0, -1.0], **EXACT)
    # exactly on the row (qdd1 = 1 wanted, 1 allowed): the box solution, no row solve
    Q, _ = v.torque(np.array([-0.25, 0.0]), np.array([0.5, 0.0]), z, z, z)
    np.testing.assert_allclose(Q, [2.0, -1.0], **EXACT)
    st = v.stats()
    assert st["velocity_row_calls"] == 2 and st["velocity_rows_infeasible"] == 0 and st["velocity_horizon_s"] == 0.5


def test_kkt_rows_by_hand():
    # min |x - r|^2 / 2 (M = I) in the box [-1, 1]^2 with r = (3, 0): the upper row of x1 is active,
    # multiplier 3 - 1 = 2 >= 0, x = (1, 0). Without it the unconstrained x = r breaks only the upper
    # bound of x1 (which is enough to refuse it); on the lower row instead the multiplier is negative
    from pipeline.control.qp import _kkt_rows

    M, r, A = np.eye(2), np.array([3.0, 0.0]), np.eye(2)
    lo, hi = -np.ones(2), np.ones(2)
    np.testing.assert_allclose(_kkt_rows(M, r, A, lo, hi, np.array([1.0, 0.0])), [1.0, 0.0], rtol=0, atol=1e-15)
    assert _kkt_rows(M, r, A, lo, hi, np.zeros(2)) is None
    assert _kkt_rows(M, -r, A, lo, hi, np.zeros(2)) is None    # only the lower bound broken
    assert _kkt_rows(M, r, A, lo, hi, np.array([-1.0, 0.0])) is None
    np.testing.assert_allclose(_kkt_rows(M, np.array([0.5, -0.2]), A, lo, hi, np.zeros(2)), [0.5, -0.2], rtol=0)


def test_row_qp_without_an_exact_active_set_returns_osqps_iterate_in_the_box(monkeypatch):
    # when no active set passes the exact solve, OSQP's own x is returned, clipped to |Q| <= limits:
    # here the rows and the box are inactive (M = I), so that is r itself, to OSQP's tolerance
    import pipeline.control.qp as qp_mod

    monkeypatch.setattr(qp_mod, "_kkt_rows", lambda *a, **k: None)
    qp = RowQP(np.array([1.0, 2.0]))
    C = np.array([[1.0, 1.0], [0.0, 1.0]])
    x = qp.solve(np.eye(2), np.array([0.2, -0.3]), C, np.array([-10.0, -10.0]), np.array([10.0, 10.0]))
    np.testing.assert_allclose(x, [0.2, -0.3], atol=1e-6)
    # r outside the box on both sides: OSQP's x sits on the box, and the clip keeps it there
    x = qp.solve(np.eye(2), np.array([3.0, -5.0]), C, np.array([-10.0, -10.0]), np.array([10.0, 10.0]))
    np.testing.assert_allclose(x, [1.0, -2.0], atol=1e-6)
    assert np.all(np.abs(x) <= [1.0, 2.0])


def test_row_qp_retries_cold_when_the_warm_solver_hits_its_iteration_cap(monkeypatch):
    # the warm OSQP object is made to report its iteration cap once; the retry on a fresh object
    # solves the instance: the projection of r = [0.5, 0.5] on x1 + x2 <= 0.6 is [0.3, 0.3] (by hand,
    # as in test_row_qp_hand_solutions), and the cold restart is counted
    from types import SimpleNamespace

    import pipeline.control.qp as qp_mod

    lim, C = np.array([1.0, 1.0]), np.array([[1.0, 1.0], [0.0, 1.0]])
    lo, hi = np.array([-10.0, -10.0]), np.array([0.6, 10.0])
    qp = RowQP(lim)
    np.testing.assert_allclose(qp.solve(np.eye(2), np.array([0.5, 0.5]), C, lo, hi), [0.3, 0.3], **EXACT)
    warm = qp._prob
    capped = SimpleNamespace(info=SimpleNamespace(status_val=qp_mod._MAX_ITER, status="maximum iterations reached",
                                                  iter=10000), x=np.zeros(2))
    warm.solve = lambda raise_error=False: capped
    np.testing.assert_allclose(qp.solve(np.eye(2), np.array([0.5, 0.5]), C, lo, hi), [0.3, 0.3], **EXACT)
    assert qp.cold_restarts == 1 and qp._prob is not warm
    # a warm solve that converges keeps its (warm) object and counts no restart
    fresh = qp._prob
    np.testing.assert_allclose(qp.solve(np.eye(2), np.array([0.2, 0.2]), C, lo, hi), [0.2, 0.2], **EXACT)
    assert qp.cold_restarts == 1 and qp._prob is fresh
    # a cap on the cold object too, with no exact active set to certify its iterate: a solver error
    class Capped(qp_mod.osqp.OSQP):
        def solve(self, raise_error=False):
            return capped

    qp2 = RowQP(lim)
    monkeypatch.setattr(qp_mod.osqp, "OSQP", Capped)
    with pytest.raises(qp_mod.SolverError, match="maximum iterations reached, and no active set of its iterate satisfies the KKT conditions$"):
        qp2.solve(np.eye(2), np.array([0.5, 0.5]), C, lo, hi)


def test_kkt_rows_refuses_a_point_half_a_unit_beyond_a_bound():
    # the feasibility test allows round-off (1e-10 relative), not a violation of the size of the
    # bound: r = (-1.5, 0) and r = (1.5, 0) break |x1| <= 1 by 0.5, so no active row is not optimal
    from pipeline.control.qp import _kkt_rows

    M, A, lo, hi = np.eye(2), np.eye(2), -np.ones(2), np.ones(2)
    assert _kkt_rows(M, np.array([-1.5, 0.0]), A, lo, hi, np.zeros(2)) is None
    assert _kkt_rows(M, np.array([1.5, 0.0]), A, lo, hi, np.zeros(2)) is None


def test_row_qp_target_on_a_row_is_returned_exactly():
    # r = [0.3, 0.3] lies on the row x1 + x2 <= 0.6: OSQP's x reaches it, and the active set {row}
    # has the multiplier (a.r - b) / |a|^2 = 0 (by hand), which is optimal (a zero multiplier has
    # the right sign): x = r to 1e-13, though OSQP at 1e-6 is not that close
    lim, C = np.array([1.0, 1.0]), np.array([[1.0, 1.0], [0.0, 1.0]])
    qp = RowQP(lim, eps_abs=1e-6, eps_rel=1e-6)
    x = qp.solve(np.eye(2), np.array([0.3, 0.3]), C, np.array([-10.0, -10.0]), np.array([0.6, 10.0]))
    np.testing.assert_allclose(x, [0.3, 0.3], **EXACT)
