"""Issue 14: law qp's QPs (pipeline.control.qp) on instances solved by hand, to machine precision.

benchmarks/mutation.py found that the QP tests compared with references at 1e-8, which OSQP's own
iterate meets (eps 1e-10) even when the exact active-set solve behind it is broken. The active-set
solve (``_kkt``, ``_kkt_rows``) is exact, so these tests demand 1e-13 on problems whose minimiser is
derived in the comment, and pin the counters that ``stats()`` reports.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.control.qp import QPController, RowQP, TorqueQP, _core_of
from pipeline.spec.faults import SolverError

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
    c = QPController(model, None, kP, kD, np.array([100.0, 100.0]))
    assert c.n_aux == 0 and c.horizon == 0.005 and c.rows is None
    D = np.diag([1.0, 4.0])
    np.testing.assert_allclose(c.metric(D), np.diag([1.0, 0.25]), **EXACT)           # inertia: D^-1
    a = QPController(model, None, kP, kD, np.array([100.0, 100.0]), weight="acceleration")
    np.testing.assert_allclose(a.metric(D), np.diag([1.0, 0.0625]), **EXACT)        # D^-2
    # computed torque (15.34) at q = [1, 0], q_d = 0: qdd = -kP q = [-4, 0], Q = D qdd + G = [-3, -1]
    z = np.zeros(2)
    Q, Qc = c.torque(np.array([1.0, 0.0]), z, z, z, z)
    np.testing.assert_allclose(Qc, [-3.0, -1.0], **EXACT)
    np.testing.assert_allclose(Q, [-3.0, -1.0], **EXACT)
    # velocity rows, v = [1, 1], horizon h = 0.5, at qd = [0.5, 0]: joint 1 may accelerate at most
    # (v - qd) / h = 1 rad/s^2. The target qdd = kP (q_d - q) = [4, 0] at q = [-1, 0] breaks it: the
    # row binds, qdd1 = 1 -> Q1 = 1 * 1 + 1 = 2 (a diagonal metric decouples the joints); Q2 = -1.
    v = QPController(model, None, kP, kD, np.array([100.0, 100.0]), velocity_limits=[1.0, 1.0], velocity_horizon=0.5,
                     eps_abs=1e-6, eps_rel=1e-6)   # loose OSQP: exactness from the active-set solve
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
    with pytest.raises(qp_mod.SolverError, match="maximum iterations reached, and no active set"):
        qp2.solve(np.eye(2), np.array([0.5, 0.5]), C, lo, hi)
