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
rtol 1e-12 would see that noise). Otherwise one ``osqp.OSQP`` object serves the whole run: each
call updates P (upper triangle, fixed dense pattern) and q, warm-starts from the previous OSQP
solution, and the active set it identifies is then solved exactly (polishing, in numpy). Iterations and solve times of
every OSQP call are recorded (``TorqueQP.stats``).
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
from pipeline.spec.faults import SolverError

# OSQP's own polishing prints to stdout (C printf) when it finds no active bound; the active set is
# therefore polished here instead (``_polish``), with the same effect
SETTINGS = dict(verbose=False, polishing=False, eps_abs=1e-10, eps_rel=1e-10, max_iter=10000, warm_starting=True)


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
        self._rows, self._cols = np.triu_indices(n)
        order = np.lexsort((self._rows, self._cols))  # CSC order of the upper triangle: by column, then row
        self._rows, self._cols = self._rows[order], self._cols[order]
        self._flat = self._rows * n + self._cols      # their positions in M.ravel() (row-major)
        self._indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])
        self._settings = {**SETTINGS, **settings}
        self._prob: osqp.OSQP | None = None
        self._core = None  # the OSQP extension solver behind self._prob, when usable (_core_of)
        self._x: np.ndarray | None = None
        self._y: np.ndarray | None = None
        self._lo, self._hi = -self.limits, self.limits
        self._lo_tight, self._hi_tight = -self.limits * (1 - 1e-7), self.limits * (1 - 1e-7)
        self._lo_loose, self._hi_loose = -self.limits * (1 - 1e-5), self.limits * (1 - 1e-5)
        self._lim_tol = self.limits * (1 + 1e-12)
        self.iterations: list[int] = []
        self.solve_times: list[float] = []  # OSQP update + warm start + solve, s
        self.interior = 0  # calls answered by Q_ref itself (admissible)
        self.polished = 0  # OSQP calls whose active set was solved exactly

    def _P(self, Px: np.ndarray) -> sp.csc_matrix:
        return sp.csc_matrix((Px, self._rows, self._indptr), shape=(self.n, self.n))

    def solve(self, M, Q_ref: np.ndarray) -> np.ndarray:
        """The minimiser Q (n,) for the metric M (n, n, symmetric positive definite, or a callable
        returning it, called only if Q_ref is outside the box) and target Q_ref (n,).

        Raises SolverError if OSQP does not report 'solved'.
        """
        Q_ref = np.asarray(Q_ref, float)
        if (np.abs(Q_ref) <= self.limits).all():  # the unconstrained minimiser is admissible
            self.interior += 1
            return Q_ref.copy()
        if callable(M):
            M = M()
        M = np.asarray(M, float)
        M = 0.5 * (M + M.T)
        Px = M.ravel().take(self._flat)  # the upper triangle in CSC order (fixed pattern)
        Mr = M @ Q_ref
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
                prob.setup(self._P(Px), qvec, sp.identity(self.n, format="csc"), self._lo, self._hi,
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
        return self._polish(M, Q_ref, x, Mr)

    def _polish(self, M: np.ndarray, r: np.ndarray, x: np.ndarray, Mr: np.ndarray) -> np.ndarray:
        """Solve the KKT system on the active set OSQP found (bounds reached by its x); kept if it
        is feasible and its multipliers have the right signs, else OSQP's x clipped. ``Mr = M r``."""
        tol = 1e-9 * max(1.0, float(np.abs(Mr).max()))
        for lo, hi in ((self._lo_tight, self._hi_tight), (self._lo_loose, self._hi_loose)):
            # bounds reached by OSQP's x, to its tolerance (1e-7 relative), then a looser guess
            side = (x >= hi).astype(float) - (x <= lo)
            xp = self._kkt(M, r, side, Mr, tol)
            if xp is not None:
                self.polished += 1
                return xp
        return np.minimum(np.maximum(x, self._lo), self._hi)

    def _kkt(self, M: np.ndarray, r: np.ndarray, side: np.ndarray, Mr: np.ndarray, tol: float) -> np.ndarray | None:
        """The KKT point with the bounds ``side`` (+1 upper, -1 lower, 0 free) active, or None if
        it is infeasible or a multiplier has the wrong sign (beyond ``tol``)."""
        xp = side * self.limits
        free = np.flatnonzero(side == 0)
        if len(free):
            d = xp - r
            d[free] = 0.0  # the active part of x - r
            Mf = M[free]  # rows of the free joints
            # free block of the stationarity M (x - r) = 0: M_FF (x_F - r_F) = -M_FA (x_A - r_A),
            # by Cholesky (LAPACK dposv: M_FF is a principal block of an SPD matrix)
            _, sol, info = _dposv(Mf[:, free], Mf @ d)
            if info != 0:
                return None
            xp[free] = r[free] - sol
        g = M @ xp - Mr  # the gradient M (x - r)
        # feasible, and multipliers -g * side >= 0 on the active bounds (side = 0 elsewhere)
        if (np.abs(xp) <= self._lim_tol).all() and ((g * side) <= tol).all():
            return np.minimum(np.maximum(xp, self._lo), self._hi)
        return None

    def stats(self) -> dict:
        """Iteration and solve-time figures of all calls so far (times in s)."""
        it, st = np.asarray(self.iterations, float), np.asarray(self.solve_times, float)
        if not len(it):
            return {"osqp_calls": 0, "interior_calls": self.interior}
        return {"osqp_calls": len(it), "interior_calls": self.interior, "polished_calls": self.polished,
                "iterations_mean": float(it.mean()), "iterations_max": int(it.max()),
                "solve_time_mean_s": float(st.mean()), "solve_time_max_s": float(st.max()),
                "solve_time_total_s": float(st.sum())}


_SOLVED = (int(osqp.SolverStatus.OSQP_SOLVED), int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE))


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
    kP, kD : (n,) gains of (15.34)
    limits : (n,) torque limits (N m, N)
    weight : 'inertia' (W = D, metric D^-1; default) or 'acceleration' (W = I, metric D^-2)
    """

    n_aux = 0

    def __init__(self, model, reference, kP, kD, limits, weight: Literal["inertia", "acceleration"] = "inertia",
                 reference_model=None, **settings):
        if limits is None:
            raise ValueError("law 'qp' needs torque limits")
        self.reference, self.weight = reference, weight
        self.qp = TorqueQP(np.asarray(limits, float), **settings)
        n = model.nq
        self._eye = np.eye(n)
        q, qd, qdes, qddes, qdddes = (ca.SX.sym(s, n) for s in ("q", "qd", "q_d", "qd_d", "qdd_d"))
        Q = law_sx("ctc", model, q, qd, qdes, qddes, qdddes, kP, kD)
        # one stacked input and one stacked output [Q_ctc; vec(D)]: each CasADi argument and result
        # costs a numpy <-> DM conversion (~5 us), which dominated the call (60 -> 22 us for n = 6)
        self.n = n
        self._f = ca.Function("qp_data", [ca.vertcat(q, qd, qdes, qddes, qdddes)],
                              [ca.vertcat(Q, ca.vec(model.fn.D(q)))])
        self._g = None
        if reference_model is not None:
            # the plan's own states integrated beside the plant's (as the compiled loops do), so a
            # right-hand side call costs one CasADi call, not a dense re-integration of the plan
            rm = reference_model
            t, z, p = ca.SX.sym("t"), ca.SX.sym("z", rm.nz), ca.SX.sym("p", rm.params.shape[1])
            des = rm.desired(t, z, p)
            Qr = ca.substitute(ca.vertcat(Q, ca.vec(model.fn.D(q))), ca.vertcat(qdes, qddes, qdddes), ca.vertcat(*des))
            self._g = ca.Function("qp_data_ref", [ca.vertcat(t, z, p, q, qd)], [ca.vertcat(Qr, rm.ode(t, z, p))])
            self.n_aux, self.z0, self._params = rm.nz, np.asarray(rm.z0, float), np.asarray(rm.params, float)

    def metric(self, D: np.ndarray) -> np.ndarray:
        """M = D^-T W D^-1 (n, n) for the inertia D (n, n, SPD): one Cholesky solve D X = I
        (LAPACK dposv, ~1 us against ~5 us for np.linalg.inv's wrapper); formed only when OSQP
        is called (``solve`` takes it lazily)."""
        _, Dinv, info = _dposv(D, self._eye)
        if info != 0:
            raise SolverError(f"inertia matrix not positive definite (dposv info {info})")
        return Dinv if self.weight == "inertia" else Dinv.T @ Dinv

    def torque(self, q, qd, qdes, qddes, qdddes) -> tuple[np.ndarray, np.ndarray]:
        """(Q, Q_ctc), both (n,): the QP torque and the unconstrained computed torque."""
        n = self.n
        out = self._f(np.concatenate([q, qd, qdes, qddes, qdddes])).full().ravel()
        Qc, D = out[:n], out[n:].reshape(n, n, order="F")
        # the metric is formed only if Q_ctc is outside the box (then OSQP is called)
        return self.qp.solve(lambda: self.metric(D), Qc), Qc

    def __call__(self, t, q, qd, z, piece):
        if self._g is None:
            qdes, qddes, qdddes = self.reference.at(t, piece)
            return self.torque(q, qd, qdes, qddes, qdddes)[0], None
        n, p = self.n, self._params[piece if len(self._params) > 1 else 0]
        out = self._g(np.concatenate([[t], z, p, q, qd])).full().ravel()
        Qc, D, zdot = out[:n], out[n:n + n * n].reshape(n, n, order="F"), out[n + n * n:]
        return self.qp.solve(lambda: self.metric(D), Qc), (zdot if self.n_aux else None)
