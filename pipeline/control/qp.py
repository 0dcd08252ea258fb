"""Torque-limited computed torque as a QP solved by OSQP at every control instant (``law: qp``).

At state (q, qd) and time t the controller wants the computed-torque acceleration (15.34)

    qdd_ctc = qdd_d + kD (qd_d - qd) + kP (q_d - q),     Q_ctc = D qdd_ctc + H + G,

of the NOMINAL model, and picks the admissible torque whose acceleration qdd(Q) = D^-1 (Q - H - G)
is closest to it in the weighted norm ||W^(1/2) (qdd(Q) - qdd_ctc)||:

    min_Q  (Q - Q_ctc)^T D^-T W D^-1 (Q - Q_ctc)    s.t.  -limits <= Q <= limits,

since qdd(Q) - qdd_ctc = D^-1 (Q - Q_ctc). The weighting is W = D by default ('inertia'): the
metric is then D^-1, i.e. the acceleration error is measured in kinetic-energy units (Gauss's
principle of least constraint), which is independent of the joint units and makes the cost the
cheapest to form (M = D^-1). ``weight='acceleration'`` takes W = I (metric D^-2). Either way P is
positive definite, so the minimiser is unique and equals Q_ctc whenever Q_ctc is within the limits.

When Q_ctc is within the limits it IS the unique minimiser, and it is returned exactly (no
OSQP call: ADMM alone stops at its tolerance, ~1e-10 relative, and an adaptive integrator at
rtol 1e-12 would see that noise). Otherwise the active set of the previous instant is tried
first: the KKT point on it, if feasible with multipliers of the right sign, is the unique
minimiser (the QP is strictly convex), and along a trajectory the binding bounds rarely change
between instants. When that test fails, one ``osqp.OSQP`` object (serving the whole run) is
called: it updates P (upper triangle, fixed dense pattern) and q, warm-starts from the previous
solution, and the active set it identifies is then solved exactly (polishing, in numpy).
Iterations and solve times of every OSQP call, and the count of calls answered on the previous
active set, are recorded (``TorqueQP.stats``).
"""

from __future__ import annotations

import time
from typing import Literal

import casadi as ca
import numpy as np
import osqp
import scipy.sparse as sp
from scipy.linalg.lapack import dposv as _dposv

from pipeline.control.laws import law_sx
from pipeline.control.settings import Law
from pipeline.spec.faults import SolverError

# OSQP's own polishing prints to stdout (C printf) when it finds no active bound; the active set is
# therefore polished here instead (``_polish``), with the same effect
OSQP_INFTY = 1e30  # osqp's OSQP_INFTY: bounds at or beyond it are treated as absent
SETTINGS = dict(verbose=False, polishing=False, eps_abs=1e-10, eps_rel=1e-10, max_iter=10000, warm_starting=True)


class _UpperCSC:
    """The dense upper triangle of an n x n matrix in CSC order (OSQP's P): its fixed pattern and
    the positions of its entries in M.ravel(), so each update gathers the values with one take."""

    def __init__(self, n: int):
        rows, cols = np.triu_indices(n)
        order = np.lexsort((rows, cols))  # CSC order: by column, then row
        self.n, self.rows = n, rows[order]
        self.flat = self.rows * n + cols[order]  # positions in M.ravel() (row-major)
        self.indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])

    def values(self, M: np.ndarray) -> np.ndarray:
        return M.ravel().take(self.flat)

    def matrix(self, Px: np.ndarray) -> sp.csc_matrix:
        return sp.csc_matrix((Px, self.rows, self.indptr), shape=(self.n, self.n))


class TorqueQP:
    """``min 1/2 (Q - Q_ref)^T M (Q - Q_ref)  s.t. |Q| <= limits`` with one persistent OSQP object.

    The per-call Python work is kept small (benchmarks/qp_step.py): the CSC pattern of P (dense
    upper triangle) and of A = I are built once, each call only gathers the numeric Px (one
    ``take`` on precomputed flat indices) and q and hands them to ``update``; the polish solves
    only the free block of the KKT system. ``solve`` also accepts the metric as a callable, so a
    caller whose target is admissible never forms M (QPController: no inverse of D then).

    Parameters
    ----------
    limits : (n,) torque limits (N m, N), > 0
    settings : OSQP settings overriding ``SETTINGS``
    """

    def __init__(self, limits: np.ndarray, **settings):
        self.limits = np.asarray(limits, float)
        n = self.n = len(self.limits)
        self._pattern = _UpperCSC(n)
        self._settings = {**SETTINGS, **settings}
        self._prob: osqp.OSQP | None = None
        self._core = None  # the OSQP extension solver behind self._prob, when usable (_core_of)
        self._x: np.ndarray | None = None
        self._y: np.ndarray | None = None
        self._lo, self._hi = -self.limits, self.limits
        self._lo_tight, self._hi_tight = -self.limits * (1 - 1e-7), self.limits * (1 - 1e-7)
        self._lo_loose, self._hi_loose = -self.limits * (1 - 1e-5), self.limits * (1 - 1e-5)
        self.iterations: list[int] = []
        self.solve_times: list[float] = []  # OSQP update + warm start + solve, s
        self.interior = 0  # calls answered by Q_ref itself (admissible)
        self.polished = 0  # OSQP calls whose active set was solved exactly
        self.reused = 0  # calls answered exactly on the previous call's active set (no OSQP call)
        self._side: np.ndarray | None = None  # that active set: +1 upper, -1 lower, 0 free

    def solve(self, M, Q_ref: np.ndarray) -> np.ndarray:
        """The minimiser Q (n,) for the metric M (n, n, symmetric positive definite, or a callable
        returning it, called only if Q_ref is outside the box) and target Q_ref (n,).

        Raises SolverError if OSQP does not report 'solved'.
        """
        Q_ref = np.asarray(Q_ref, float)
        # the unconstrained minimiser is admissible (a - b <= 0 iff a <= b in IEEE arithmetic; the
        # reductions go through tolist(): builtin max is ~1 us against ~3-5 us for numpy's on n <= 7)
        if max((abs(Q_ref) - self.limits).tolist()) <= 0.0:
            self.interior += 1
            return Q_ref.copy()
        if callable(M):
            M = M()
        M = np.asarray(M, float)
        if self._side is not None:
            # active-set warm start: along a trajectory the bounds that bind rarely change from one
            # instant to the next, and the KKT point on them, when feasible with multipliers of the
            # right sign, IS the unique minimiser (strictly convex QP: KKT is sufficient), so OSQP
            # is not needed. Written op by op for speed (benchmarks/qp_step.py): ~2-5 us per numpy call.
            x = self._kkt(M, Q_ref)
            if x is not None:
                self.reused += 1
                return x
        M = 0.5 * (M + M.T)
        Mr = M @ Q_ref
        Px = self._pattern.values(M)  # the upper triangle in CSC order (fixed pattern)
        qvec = -Mr
        tic = time.perf_counter()
        core = self._core
        if core is not None:  # warm: update, warm start and solve on the extension object directly
            core.update_data_vec(q=qvec, l=None, u=None)
            core.update_data_mat(P_x=Px, P_i=None, A_x=None, A_i=None)
            core.warm_start(self._x, self._y)
            core.solve()
            info, sol = core.info, core.solution
        else:
            prob = self._prob
            if prob is None:
                prob = self._prob = osqp.OSQP()
                prob.setup(self._pattern.matrix(Px), qvec, sp.identity(self.n, format="csc"), self._lo, self._hi,
                           **self._settings)
                self._core = _core_of(prob)
            else:
                prob.update(Px=Px, q=qvec)
                prob.warm_start(x=self._x, y=self._y)
            sol = prob.solve(raise_error=False)
            info = sol.info
        self.solve_times.append(time.perf_counter() - tic)
        self.iterations.append(int(info.iter))
        if info.status_val not in _SOLVED:
            raise SolverError(f"OSQP: {info.status}")
        x = np.array(sol.x)
        self._x, self._y = x, np.array(sol.y)
        return self._polish(M, Q_ref, x)

    def _polish(self, M: np.ndarray, r: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Solve the KKT system on the active set OSQP found (bounds reached by its x); kept if it
        is feasible and its multipliers have the right signs, else OSQP's x clipped."""
        for lo, hi in ((self._lo_tight, self._hi_tight), (self._lo_loose, self._hi_loose)):
            # bounds reached by OSQP's x, to its tolerance (1e-7 relative), then a looser guess
            self._remember((x >= hi).astype(float) - (x <= lo))
            xp = self._kkt(M, r)
            if xp is not None:
                self.polished += 1
                return xp
        self._side = None
        return np.minimum(np.maximum(x, self._lo), self._hi)

    def _remember(self, side: np.ndarray) -> None:
        """Keep the active set ``side`` (+1 upper, -1 lower, 0 free) and the index arrays its KKT
        system needs (``_kkt``)."""
        free, act = np.flatnonzero(side == 0), np.flatnonzero(side != 0)
        self._side = side
        self._free, self._act = free, act
        self._ixFF, self._ixFA = np.ix_(free, free), np.ix_(free, act)
        self._xfix = side * self.limits                     # x on the active bounds, 0 on the free joints
        self._xA, self._sA = self._xfix[act], side[act]
        self._limF = self.limits[free]

    def _kkt(self, M: np.ndarray, r: np.ndarray) -> np.ndarray | None:
        """The minimiser if the remembered active set is optimal for (M, r), else None.

        Stationarity on the free block: M_FF (x_F - r_F) = -M_FA (x_A - r_A) (Cholesky, LAPACK
        dposv: M_FF is a principal block of an SPD matrix); optimal iff |x_F| is within the limits
        and the multipliers -g_A s_A of the active bounds are >= 0 (to 1e-9 relative), g = M (x - r).
        Written op by op for speed (benchmarks/qp_step.py): ~1-5 us per numpy call here."""
        free, act = self._free, self._act
        x = self._xfix.copy()
        if len(free):
            _, y, info = _dposv(M[self._ixFF], M[self._ixFA] @ (self._xA - r[act]))
            if info != 0:
                return None
            xF = r[free] - y
            if max((abs(xF) - self._limF).tolist()) > 0.0:
                return None
            x[free] = xF
        g = M @ (x - r)
        if len(act) and max((g[act] * self._sA).tolist()) > 1e-9 * max(1.0, max(abs(g).tolist())):
            return None
        self._x, self._y = x, -g  # OSQP's warm start for a later call: y = -(P x + q)
        return x

    def stats(self) -> dict:
        """Iteration and solve-time figures of all calls so far (times in s)."""
        it, st = np.asarray(self.iterations, float), np.asarray(self.solve_times, float)
        if not len(it):
            return {"osqp_calls": 0, "interior_calls": self.interior, "active_set_reused_calls": self.reused}
        return {"osqp_calls": len(it), "interior_calls": self.interior, "polished_calls": self.polished,
                "active_set_reused_calls": self.reused,
                "iterations_mean": float(it.mean()), "iterations_max": int(it.max()),
                "solve_time_mean_s": float(st.mean()), "solve_time_max_s": float(st.max()),
                "solve_time_total_s": float(st.sum())}


class RowQP:
    """``min 1/2 (Q - Q_ref)^T M (Q - Q_ref)  s.t. |Q| <= limits, lo <= C Q <= hi`` (C dense n x n).

    The torque box with n extra rows: law qp's velocity rows (``QPController``), which bound the
    acceleration D^-1 (Q - H - G) of each joint. One persistent OSQP object (A = [I; C] with a
    fixed dense pattern, updated each call); its active set is then solved exactly: with S the
    active rows of [I; C] (bounds b_S), x = r - M^-1 A_S^T lam, lam = (A_S M^-1 A_S^T)^-1 (A_S r - b_S),
    kept if feasible with multipliers of the right sign, else OSQP's x clipped to the box.
    Returns None when OSQP finds the rows incompatible with the box (the caller keeps the
    torque-only solution and counts it).
    """

    def __init__(self, limits: np.ndarray, **settings):
        self.limits = np.asarray(limits, float)
        n = self.n = len(self.limits)
        self._pattern = _UpperCSC(n)
        # A = [I; C] in CSC order: column j holds I[j, j] then C[:, j]
        self._Ai = np.concatenate([np.concatenate([[j], n + np.arange(n)]) for j in range(n)])
        self._Ap = np.arange(0, n * (n + 1) + 1, n + 1)
        self._settings = {**SETTINGS, **settings}
        self._prob: osqp.OSQP | None = None
        self.iterations: list[int] = []
        self.solve_times: list[float] = []
        self.infeasible = 0
        self.cold_restarts = 0

    def _A(self, C: np.ndarray) -> np.ndarray:
        """A's numeric values in CSC order: 1 then C[:, j], column by column."""
        return np.concatenate([np.ones((1, self.n)), C], axis=0).ravel(order="F")

    def solve(self, M: np.ndarray, r: np.ndarray, C: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
        n = self.n
        M = 0.5 * (M + M.T)
        Px = self._pattern.values(M)
        # OSQP's own infinity: a row bound beyond it (an overflow of (v - qd) / h) is no bound
        l = np.concatenate([-self.limits, np.clip(lo, -OSQP_INFTY, OSQP_INFTY)])
        u = np.concatenate([self.limits, np.clip(hi, -OSQP_INFTY, OSQP_INFTY)])
        tic = time.perf_counter()
        for cold in (self._prob is None, True):
            prob = self._prob
            if cold or prob is None:
                prob = self._prob = osqp.OSQP()
                prob.setup(self._pattern.matrix(Px), -M @ r, sp.csc_matrix((self._A(C), self._Ai, self._Ap),
                           shape=(2 * n, n)), l, u, **self._settings)
            else:
                prob.update(Px=Px, q=-M @ r, Ax=self._A(C), l=l, u=u)
            sol = prob.solve(raise_error=False)
            # the persistent solver carries its step size (rho) and iterates from the previous
            # instants; from them ADMM can stall on an instance a cold start solves in a few hundred
            # iterations (measured on exercise 8: 10000 warm vs 300 cold), so a cap gets one cold retry
            if sol.info.status_val != _MAX_ITER or cold:
                break
            self.cold_restarts += 1
        self.solve_times.append(time.perf_counter() - tic)
        self.iterations.append(int(sol.info.iter))
        if sol.info.status_val in _INFEASIBLE:
            self.infeasible += 1
            return None
        capped = sol.info.status_val == _MAX_ITER
        if sol.info.status_val not in _SOLVED and not capped:
            raise SolverError(f"OSQP (velocity rows): {sol.info.status}")
        x = np.array(sol.x)
        A = np.vstack([np.eye(n), C])
        Ax = A @ x
        for rel in (1e-7, 1e-5):  # rows OSQP's x reaches to its tolerance, then a looser guess
            side = ((Ax >= u - np.maximum(1.0, np.abs(u)) * rel).astype(float)
                    - (Ax <= l + np.maximum(1.0, np.abs(l)) * rel))
            xp = _kkt_rows(M, r, A, l, u, side)
            if xp is not None:
                return xp
        if capped:  # OSQP's iterate is then neither converged nor certified by an exact active set
            raise SolverError(f"OSQP (velocity rows): {sol.info.status}, and no active set of its iterate "
                              "satisfies the KKT conditions")
        return np.minimum(np.maximum(x, -self.limits), self.limits)


def _kkt_rows(M, r, A, l, u, side) -> np.ndarray | None:
    """The equality-constrained minimiser on the active rows ``side`` (+1 upper, -1 lower) of
    ``l <= A x <= u``, or None if it is infeasible or a multiplier has the wrong sign."""
    S = np.flatnonzero(side)
    if not len(S):
        x = r.copy()
    else:
        AS, bS = A[S], np.where(side[S] > 0, u[S], l[S])
        Minv_AT = np.linalg.solve(M, AS.T)
        try:
            lam = np.linalg.solve(AS @ Minv_AT, AS @ r - bS)  # multipliers of A_S x = b_S
        except np.linalg.LinAlgError:
            return None
        x = r - Minv_AT @ lam
        if np.any(lam * side[S] < -1e-9 * max(1.0, float(np.abs(lam).max()))):
            return None
    Ax = A @ x
    if np.any(Ax > u + 1e-10 * np.maximum(1.0, np.abs(u))) or np.any(Ax < l - 1e-10 * np.maximum(1.0, np.abs(l))):
        return None
    n = len(r)
    return np.minimum(np.maximum(x, l[:n]), u[:n])


_INFEASIBLE = (int(osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE), int(osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE))
_SOLVED = (int(osqp.SolverStatus.OSQP_SOLVED), int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE))
# at its iteration cap an iterate is still used when the exact active-set solve certifies it (the
# KKT conditions of a convex QP: the global minimiser, whatever OSQP's own convergence)
_MAX_ITER = int(osqp.SolverStatus.OSQP_MAX_ITER_REACHED)


def _core_of(prob: osqp.OSQP):
    """The extension object behind ``osqp.OSQP`` (osqp 1.x: ``prob._solver``), or None.

    osqp's Python ``update``/``solve`` add ~5-10 us per call for n = 7 (argument checks, a
    derivative cache, an info namespace built field by field); the warm steps therefore call the
    extension's update_data_vec / update_data_mat / warm_start / solve directly, exactly what
    those wrappers call. Any other osqp layout falls back to the public API."""
    core = getattr(prob, "_solver", None)
    needed = ("update_data_vec", "update_data_mat", "warm_start", "solve", "info", "solution")
    return core if core is not None and all(hasattr(core, a) for a in needed) else None


class QPController:
    """Callback ``(t, q, qd, z, piece) -> (Q, None)`` for pipeline.sim.scipy_backend.

    Parameters
    ----------
    model : Robot           the nominal model (D, H, G)
    reference : Trajectory  the plan (dense): q_d, qd_d, qdd_d
    law : Law               gains kP, kD of (15.34) (``law.gains``), torque limits (n,) (N m, N;
                            required), velocity limits (n,) or None (no rows) and their horizon
    weight : 'inertia' (W = D, metric D^-1; default) or 'acceleration' (W = I, metric D^-2)
    reference_model : ReferenceModel or None   the plan as CasADi expressions, integrated beside
                            the plant (continuous runs); None: read ``reference`` at each call
    """

    n_aux = 0

    def __init__(self, model, reference, law: Law, weight: Literal["inertia", "acceleration"] = "inertia",
                 reference_model=None, **settings):
        if law.limits is None:
            raise ValueError("law 'qp' needs torque limits")
        limits = np.asarray(law.limits, float)
        self.reference, self.weight = reference, weight
        self.qp = TorqueQP(limits, **settings)
        n = model.nq
        self._eye = np.eye(n)
        # velocity rows: |qd_i + h qdd_i| <= v_i, i.e. the acceleration keeps each joint from
        # crossing its velocity limit within the horizon h (continuous time: |qd_i| -> v_i no
        # faster than exp(-t/h), never beyond it while the torque box allows)
        self.vlim = None if law.velocity_limits is None else np.asarray(law.velocity_limits, float)
        self.horizon = law.horizon
        self.rows = None if self.vlim is None else RowQP(limits, **settings)
        self.row_calls = 0  # calls on which a velocity row was active
        q, qd, qdes, qddes, qdddes = (ca.SX.sym(s, n) for s in ("q", "qd", "q_d", "qd_d", "qdd_d"))
        Q = law_sx("ctc", model, q, qd, (qdes, qddes, qdddes), law.gains)
        # one stacked input and one stacked output [Q_ctc; vec(D); H + G]: each CasADi argument and
        # result costs a numpy <-> DM conversion (~5 us), which dominated the call (60 -> 22 us for n = 6)
        self.n = n
        data = ca.vertcat(Q, ca.vec(model.fn.D(q)), model.fn.H(q, qd) + model.fn.G(q))
        self._f = ca.Function("qp_data", [ca.vertcat(q, qd, qdes, qddes, qdddes)], [data])
        self._g = None
        if reference_model is not None:
            # the plan's own states integrated beside the plant's (as the compiled loops do), so a
            # right-hand side call costs one CasADi call, not a dense re-integration of the plan
            rm = reference_model
            t, z, p = ca.SX.sym("t"), ca.SX.sym("z", rm.nz), ca.SX.sym("p", rm.params.shape[1])
            des = rm.desired(t, z, p)
            Qr = ca.substitute(data, ca.vertcat(qdes, qddes, qdddes), ca.vertcat(*des))
            self._g = ca.Function("qp_data_ref", [ca.vertcat(t, z, p, q, qd)], [ca.vertcat(Qr, rm.ode(t, z, p))])
            self.n_aux, self.z0, self._params = rm.nz, np.asarray(rm.z0, float), np.asarray(rm.params, float)

    def metric(self, D: np.ndarray) -> np.ndarray:
        """M = D^-T W D^-1 (n, n) for the inertia D (n, n, SPD): one Cholesky solve D X = I
        (LAPACK dposv, ~1 us against ~5 us for np.linalg.inv's wrapper); formed only when OSQP
        is called (``solve`` takes it lazily)."""
        return self._metric_of(self._inverse(D))

    def _inverse(self, D: np.ndarray) -> np.ndarray:
        _, Dinv, info = _dposv(D, self._eye)
        if info != 0:
            raise SolverError(f"inertia matrix not positive definite (dposv info {info})")
        return Dinv

    def _metric_of(self, Dinv: np.ndarray) -> np.ndarray:
        return Dinv if self.weight == "inertia" else Dinv.T @ Dinv

    def torque(self, q, qd, qdes, qddes, qdddes) -> tuple[np.ndarray, np.ndarray]:
        """(Q, Q_ctc), both (n,): the QP torque and the unconstrained computed torque."""
        out = self._f(np.concatenate([q, qd, qdes, qddes, qdddes])).full().ravel()
        Qc = out[:self.n]
        return self._solve(out, qd), Qc

    def _solve(self, out: np.ndarray, qd: np.ndarray) -> np.ndarray:
        n = self.n
        Qc, D, h = out[:n], out[n:n + n * n].reshape(n, n, order="F"), out[n + n * n:n + n * n + n]
        if self.vlim is None:
            # the metric is formed only if Q_ctc is outside the box (then OSQP is called)
            return self.qp.solve(lambda: self.metric(D), Qc)
        # the velocity rows need D^-1 anyway: one Cholesky solve serves both
        Dinv = self._inverse(D)
        Q = self.qp.solve(lambda: self._metric_of(Dinv), Qc)
        # the rows only if the torque-box solution breaks one (an inactive constraint does not move
        # the minimiser): lo <= D^-1 Q <= hi with lo, hi = (-+v - qd) / h + D^-1 (H + G)
        a_hi, a_lo = (self.vlim - qd) / self.horizon, (-self.vlim - qd) / self.horizon
        acc = Dinv @ (Q - h)
        if max(max((acc - a_hi).tolist()), max((a_lo - acc).tolist())) <= 0.0:
            return Q
        self.row_calls += 1
        Dh = Dinv @ h
        assert self.rows is not None  # set with vlim
        Qv = self.rows.solve(self._metric_of(Dinv), Qc, Dinv, a_lo + Dh, a_hi + Dh)
        return Q if Qv is None else Qv  # rows incompatible with the box: the torque limits come first

    def stats(self) -> dict:
        """TorqueQP.stats, with the velocity rows' figures when the controller has them."""
        st = self.qp.stats()
        if self.rows is not None:
            st.update({"velocity_row_calls": self.row_calls, "velocity_rows_infeasible": self.rows.infeasible,
                       "velocity_horizon_s": self.horizon})
            if self.rows.solve_times:
                st["solve_time_velocity_rows_total_s"] = float(np.sum(self.rows.solve_times))
        return st

    def __call__(self, t, q, qd, z, piece):
        if self._g is None:
            qdes, qddes, qdddes = self.reference.at(t, piece)
            return self.torque(q, qd, qdes, qddes, qdddes)[0], None
        n, p = self.n, self._params[piece if len(self._params) > 1 else 0]
        out = self._g(np.concatenate([[t], z, p, q, qd])).full().ravel()
        m = n + n * n + n
        return self._solve(out[:m], qd), (out[m:] if self.n_aux else None)
