"""Direct transcription of the free-final-time, torque-limited, rest-to-rest OCP in CasADi.

    min T   s.t.  x' = f(x, Q) (15.33),  x(0) = x0,  x(T) = xf,  |Q_i| <= Qmax_i

Multiple shooting on N equal intervals of length T/N, piecewise-constant Q, each interval
integrated by M RK4 substeps; the shooting map is one SX Function mapped over the intervals
(the NLP stays MX: expanding it costs more to build than it saves in a solve), solved by IPOPT
with a quasi-Newton Hessian by default. Its solution locates the switching
structure; bangbang.refine then makes the switch instants exact.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from pipeline.spec.faults import SolverError
from pipeline.util.quiet import nlpsol_options
from pipeline.util.wall import ipopt_status_checked


@dataclass(frozen=True)
class DirectSolution:
    """Direct-method optimum. ``t`` (N+1,), ``X`` (N+1, 2n), ``U`` (N, n), ``T`` s; ``A`` (N, 2, n)
    the accelerations at both ends of each interval (collocation only: the motion is then the
    cubic q_k + v_k tau + aL tau^2/2 + (aR - aL) tau^3/(6 h) on each interval)."""

    T: float
    t: np.ndarray
    X: np.ndarray
    U: np.ndarray
    iterations: int
    status: str
    wall_time: float
    success: bool
    A: np.ndarray | None = None


@dataclass(frozen=True)
class DirectSettings:
    """The transcription's grid and IPOPT's budget: ``N`` intervals, ``M`` RK4 substeps per
    interval (shooting only), IPOPT's ``tol`` and ``max_iter``, its ``hessian`` ('limited-memory'
    or 'exact', shooting only; collocation always uses the exact one) and ``max_wall_time`` (s): a hang
    guard only, a solve that runs past it raises util.wall.OutOfWallTime (never a coarser answer)."""

    N: int
    M: int
    tol: float
    max_iter: int
    hessian: str = "limited-memory"
    max_wall_time: float = 600.0


# Butcher tableaus of the explicit schemes used here: classical RK4, and Butcher's 7-stage
# sixth-order method (rational coefficients; order 6 verified by a convergence test in
# tests/test_ocp.py). The refinement uses RK6 so that a few hundred steps reach ~1e-13.
TABLEAUS: dict[str, tuple[list[list[float]], list[float]]] = {
    "rk4": ([[], [1 / 2], [0, 1 / 2], [0, 0, 1]], [1 / 6, 1 / 3, 1 / 3, 1 / 6]),
    "rk6": ([[], [1 / 3], [0, 2 / 3], [1 / 12, 1 / 3, -1 / 12], [-1 / 16, 9 / 8, -3 / 16, -3 / 8],
             [0, 9 / 8, -3 / 8, -3 / 4, 1 / 2], [9 / 44, -9 / 11, 63 / 44, 18 / 11, 0, -16 / 11]],
            [11 / 120, 0, 27 / 40, 27 / 40, -4 / 15, -4 / 15, 11 / 120]),
}


def rk_step(ode: ca.Function, nx: int, nu: int, M: int, scheme: str = "rk4") -> ca.Function:
    """``F(x, u, h)``: M explicit Runge-Kutta substeps of ``x' = ode(x, u)`` over a time h."""
    A, b = TABLEAUS[scheme]
    x, u, h = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("h")
    dt = h / M
    xk = x
    for _ in range(M):
        k: list = []
        for i in range(len(b)):
            xi = xk
            for j, a in enumerate(A[i]):
                if a:
                    xi = xi + dt * a * k[j]
            k.append(ode(xi, u))
        xk = xk + dt * sum(bi * ki for bi, ki in zip(b, k) if bi)
    return ca.Function("F", [x, u, h], [xk])


def rk4_step(ode: ca.Function, nx: int, nu: int, M: int) -> ca.Function:
    """``F(x, u, h)``: M classical RK4 substeps (the direct transcription's integrator)."""
    return rk_step(ode, nx, nu, M, "rk4")


def time_estimate(robot, x0, xf, limits) -> float:
    """Rough motion time: each joint as a double integrator with its diagonal inertia and the
    torque left after gravity, the slowest joint deciding; moving boundary states add the time
    to brake or reach them. Used only as an initial guess and to scale the NLP."""
    n = robot.nq
    q0, qf, v0, vf = x0[:n], xf[:n], x0[n:], xf[n:]
    Ts = []
    for q in (q0, qf, (q0 + qf) / 2):
        D, G = np.diag(robot.D(q)), robot.G(q)
        a = np.maximum(limits - np.abs(G), 0.1 * limits) / D
        Ts.append(np.max(2 * np.sqrt(np.abs(qf - q0) / a) + (np.abs(v0) + np.abs(vf)) / a))
    T = float(max(Ts))
    return T if T > 0 else 1.0


class DirectOCP:
    """The transcribed NLP of one robot, grid and limits, built once and solved from any guess.

    Boundary states and torque limits enter through the variable bounds, so one solver serves
    every initial guess of a multi-start search. ``**settings``: the fields of
    :class:`DirectSettings` (N, M, tol, max_iter required); ``state_bounds`` (lower, upper), each
    (2n,) with +-inf where free, bound the states at every grid node.
    """

    def __init__(self, robot, limits, *, state_bounds=None, **settings: Any):
        cfg = DirectSettings(**settings)
        N, M, tol, max_iter = cfg.N, cfg.M, cfg.tol, cfg.max_iter
        hessian, max_wall_time = cfg.hessian, cfg.max_wall_time
        n = robot.nq
        self.robot, self.n, self.nx, self.N = robot, n, 2 * n, N
        self.limits = np.asarray(limits, float)
        self.state_lo, self.state_hi = _bounds(state_bounds, 2 * n)
        F = rk4_step(robot.fn.ode, self.nx, n, M).map(N)
        # scaled unknowns, so that IPOPT's tolerances are relative whatever the units and sizes:
        # T = Tref tau, X = xs * Xs, U = Qmax * Us, gaps divided by xs; (Tref, xs) are parameters
        tau = ca.MX.sym("tau")
        Xs = ca.MX.sym("X", self.nx, N + 1)
        Us = ca.MX.sym("U", n, N)
        p = ca.MX.sym("p", 1 + self.nx)
        Tref, xs = p[0], p[1:]
        X = Xs * ca.repmat(xs, 1, N + 1)
        U = Us * ca.repmat(ca.DM(self.limits), 1, N)
        gaps = (F(X[:, :-1], U, ca.repmat(Tref * tau / N, 1, N)) - X[:, 1:]) / ca.repmat(xs, 1, N)
        nlp = {"x": ca.vertcat(tau, ca.vec(Xs), ca.vec(Us)), "f": tau, "g": ca.vec(gaps), "p": p}
        # no expand: 6x faster to build, as fast to solve; max_wall_time only a hang guard (util.wall)
        self.max_wall_time = max_wall_time
        opts = nlpsol_options({"tol": tol, "max_iter": max_iter, "acceptable_tol": tol * 10, "mu_strategy": "adaptive",
                               "hessian_approximation": hessian, "max_wall_time": max_wall_time})
        self.solver = ca.nlpsol("direct", "ipopt", nlp, opts)

    @staticmethod
    def state_scale(x0, xf, T0: float) -> np.ndarray:
        """Typical size of each state: the joint's travel (or the largest travel, for a
        joint that returns to where it started, or what a boundary speed covers in T0/2) and the
        speed that covers it in T0/2 (or the largest boundary speed)."""
        n = len(x0) // 2
        x0, xf = np.asarray(x0, float), np.asarray(xf, float)
        dq = np.abs(xf[:n] - x0[:n])
        vb = np.maximum(np.abs(x0[n:]), np.abs(xf[n:]))
        qs = np.maximum.reduce([dq, np.full(n, float(np.max(dq))), vb * T0 / 2])
        qs = np.maximum(qs, max(float(np.max(qs)) * 1e-3, 1e-12))
        return np.concatenate([qs, np.maximum(2 * qs / T0, vb)])

    def solve(self, x0, xf, T0: float, X_guess: np.ndarray, U_guess: np.ndarray) -> DirectSolution:
        """Solve from a guess: ``X_guess`` (N+1, 2n), ``U_guess`` (N, n), ``T0`` s."""
        N, nx, n, lim = self.N, self.nx, self.n, self.limits
        xs = self.state_scale(x0, xf, T0)
        w0 = np.concatenate([[1.0], (X_guess / xs[None, :]).ravel(), (np.asarray(U_guess) / lim[None, :]).ravel()])
        lbx = np.concatenate([[1e-3], np.tile(self.state_lo / xs, N + 1), -np.ones(n * N)])
        ubx = np.concatenate([[100.0], np.tile(self.state_hi / xs, N + 1), np.ones(n * N)])
        lbx[1:1 + nx] = ubx[1:1 + nx] = np.asarray(x0) / xs            # X[:, 0] = x0
        lbx[1 + N * nx:1 + (N + 1) * nx] = ubx[1 + N * nx:1 + (N + 1) * nx] = np.asarray(xf) / xs  # X[:, N] = xf
        tic = time.perf_counter()
        try:
            sol = self.solver(x0=w0, lbx=lbx, ubx=ubx, lbg=0, ubg=0, p=np.concatenate([[T0], xs]))
        except RuntimeError as exc:  # CasADi raises on evaluation errors
            raise SolverError(f"direct OCP: {exc}") from None
        wall = time.perf_counter() - tic
        st = self.solver.stats()
        wv = np.array(sol["x"]).ravel()
        T = float(wv[0]) * T0
        Xs = wv[1:1 + nx * (N + 1)].reshape(N + 1, nx) * xs[None, :]
        Us = wv[1 + nx * (N + 1):].reshape(N, n) * lim[None, :]
        status = ipopt_status_checked(str(st.get("return_status")), f"the {N}-interval direct OCP", self.max_wall_time)
        return DirectSolution(T, np.linspace(0, T, N + 1), Xs, Us, int(st.get("iter_count", -1)),
                              status, wall, bool(st.get("success")))


@dataclass(frozen=True)
class FixedTimeObjective:
    """What a collocation solve with T fixed minimises instead of T (optimal.secondary's second,
    hierarchical solve), in the NLP's scaled unknowns: 'torque_squared' the sum over ``joints`` of
    the integral of (Q_i / Qmax_i)^2 dt / T; 'acceleration_squared' the same of (qdd_i / a_i)^2 (a_i
    the NLP's acceleration scale; qdd linear on each interval, so its square integrates exactly to
    h (aL^2 + aL aR + aR^2) / 3); 'position_integral' ``sign`` x the integral of
    q_i dt / (T q_scale_i) of the one joint in ``joints`` (a probe of how free that joint is)."""

    kind: str
    joints: tuple[int, ...]
    sign: float = 1.0

    def expression(self, Qs: ca.MX, Us: ca.MX, N: int, fractions: np.ndarray | None = None,
                   accelerations: tuple[ca.MX, ca.MX] | None = None) -> ca.MX:
        """The objective of the scaled positions Qs (n, N+1) and torques Us (n, N); ``fractions``
        (N,): each interval's share of T (uniform by default); ``accelerations`` the scaled (AL, AR),
        each (n, N), for 'acceleration_squared'."""
        f = ca.DM(np.full(N, 1.0 / N) if fractions is None else fractions).T  # (1, N) quadrature weights
        if self.kind == "torque_squared":
            return ca.sum1(ca.vertcat(*[ca.sum2(f * Us[i, :] ** 2) for i in self.joints]))
        if self.kind == "acceleration_squared":
            if accelerations is None:
                raise ValueError("acceleration_squared needs the collocation's accelerations")
            aL, aR = accelerations
            return ca.sum1(ca.vertcat(*[ca.sum2(f * (aL[i, :] ** 2 + aL[i, :] * aR[i, :] + aR[i, :] ** 2)) / 3
                                        for i in self.joints]))
        if self.kind == "position_integral":
            (i,) = self.joints
            return self.sign * ca.sum2(f * (Qs[i, :-1] + Qs[i, 1:])) / 2  # trapezoidal
        raise ValueError(f"unknown objective {self.kind!r}")


@dataclass(frozen=True)
class CollocationOptions:
    """What a collocation OCP minimises and on which mesh (optimal.mesh, optimal.secondary):
    ``fractions`` (N,) the intervals' shares of T (None: uniform), ``regularization`` rho of the
    torques' squares, extra IPOPT options (a warm start's), and ``objective`` (None: minimum time;
    a FixedTimeObjective for a fixed-T second solve)."""

    fractions: Any = None
    regularization: float = 0.0
    ipopt_options: dict | None = None
    objective: "FixedTimeObjective | None" = None


class CollocationOCP:
    """The same OCP transcribed through the inverse dynamics, for arms of many joints.

    Per interval k (length h = T/N, torque u_k constant) the acceleration is linear in time from
    a_k^L to a_k^R, so v_{k+1} = v_k + h (a^L + a^R)/2 and q_{k+1} = q_k + h v_k + h^2 (2 a^L + a^R)/6
    hold exactly for it, and the dynamics are imposed at both ends: ID(q_k, v_k, a_k^L) = u_k,
    ID(q_{k+1}, v_{k+1}, a_k^R) = u_k, with ID the model's inverse dynamics (15.33). The torque is
    then exactly piecewise constant, as in the shooting transcription, and no mass matrix is
    inverted: for a UR5 one interval's constraint Jacobian has 1.1e4 SX instructions against
    1.7e5 for an RK4 step of the forward dynamics, and a start solves in ~1 s instead of ~7 s
    (second order in h instead of fourth: the structure is what this solve is for; the
    refinement makes T and the switches exact). Exact Hessian: 24 IPOPT iterations instead of 60.
    Same interface and result as DirectOCP; with ``objective`` (a FixedTimeObjective) it minimises
    that instead of T, and ``solve(..., fixed_T=True)`` holds T at the given T0. ``fractions`` (N,),
    positive: interval k lasts fractions_k T (a non-uniform mesh, optimal.mesh); uniform by default.
    ``regularization`` rho: minimise tau + rho sum_k fractions_k |Q_k / Qmax|^2 (tau = T / T0) instead
    of tau alone, which makes a degenerate optimum (joints free while another decides T) strict and
    moves T by at most rho n T0 (0 by default)."""

    def __init__(self, robot, limits, *, N: int, tol: float, max_iter: int, max_wall_time: float = 600.0,
                 state_bounds=None, options: "CollocationOptions | None" = None):
        o = CollocationOptions() if options is None else options
        fractions, regularization, ipopt_options, objective = o.fractions, o.regularization, o.ipopt_options, o.objective
        n = robot.nq
        self.robot, self.n, self.nx, self.N = robot, n, 2 * n, N
        self.fractions = mesh_fractions(fractions, N)
        self.limits = np.asarray(limits, float)
        self.state_lo, self.state_hi = _bounds(state_bounds, 2 * n)
        qk, vk, q1, v1, aL, aR, u = (ca.SX.sym(s, n) for s in ("qk", "vk", "q1", "v1", "aL", "aR", "u"))
        ID = robot.fn.id
        if hasattr(robot, "inverse_dynamics_sx"):  # a chain: one RNEA pass
            ID = ca.Function("rnea", [qk, vk, aL], [robot.inverse_dynamics_sx(qk, vk, aL)])
        h = ca.SX.sym("h")
        res = ca.vertcat(ID(qk, vk, aL) - u, ID(q1, v1, aR) - u, v1 - vk - h / 2 * (aL + aR),
                         q1 - qk - h * vk - h**2 / 6 * (2 * aL + aR))
        G = ca.Function("interval", [qk, vk, q1, v1, aL, aR, u, h], [res]).map(N)
        # scaled unknowns as in DirectOCP; p = [Tref, q scale, v scale]; accelerations scaled by 2 vs / Tref
        tau = ca.MX.sym("tau")
        Qs, Vs = ca.MX.sym("Q", n, N + 1), ca.MX.sym("V", n, N + 1)
        ALs, ARs, Us = ca.MX.sym("AL", n, N), ca.MX.sym("AR", n, N), ca.MX.sym("U", n, N)
        p = ca.MX.sym("p", 1 + 2 * n)
        Tref, qs, vs = p[0], p[1:1 + n], p[1 + n:]
        as_ = 2 * vs / Tref
        Q, V = Qs * ca.repmat(qs, 1, N + 1), Vs * ca.repmat(vs, 1, N + 1)
        AL, AR = ALs * ca.repmat(as_, 1, N), ARs * ca.repmat(as_, 1, N)
        U = Us * ca.repmat(ca.DM(self.limits), 1, N)
        g = G(Q[:, :-1], V[:, :-1], Q[:, 1:], V[:, 1:], AL, AR, U, Tref * tau * ca.DM(self.fractions).T)
        g = g / ca.repmat(ca.vertcat(ca.DM(self.limits), ca.DM(self.limits), vs, qs), 1, N)
        w = ca.vertcat(tau, ca.vec(Qs), ca.vec(Vs), ca.vec(ALs), ca.vec(ARs), ca.vec(Us))
        self.max_wall_time = max_wall_time
        opts = nlpsol_options({"tol": tol, "max_iter": max_iter, "acceptable_tol": tol * 10, "mu_strategy": "adaptive",
                               "hessian_approximation": "exact", "max_wall_time": max_wall_time,
                               **(ipopt_options or {})})
        f = tau if objective is None else objective.expression(Qs, Us, N, self.fractions, (ALs, ARs))
        if regularization:
            f = f + regularization * FixedTimeObjective("torque_squared", tuple(range(n))).expression(
                Qs, Us, N, self.fractions)
        self.solver = ca.nlpsol("collocation", "ipopt", {"x": w, "f": f, "g": ca.vec(g), "p": p}, opts)

    def solve(self, x0, xf, T0: float, X_guess: np.ndarray, U_guess: np.ndarray, fixed_T: bool = False,
              A_guess: np.ndarray | None = None) -> DirectSolution:
        """Solve from a guess: ``X_guess`` (N+1, 2n), ``U_guess`` (N, n), ``T0`` s, the accelerations
        ``A_guess`` (N, 2, n) at both ends of each interval (default: by differencing the guessed
        velocities); ``fixed_T``: T = T0, not an unknown."""
        N, n, lim = self.N, self.n, self.limits
        xs = DirectOCP.state_scale(x0, xf, T0)
        qs, vs = xs[:n], xs[n:]
        as_ = 2 * vs / T0
        X = np.asarray(X_guess, float)
        A = np.diff(X[:, n:], axis=0) / (T0 * self.fractions[:, None])  # (N, n), one per interval
        AL, AR = (A, A) if A_guess is None else (np.asarray(A_guess, float)[:, 0], np.asarray(A_guess, float)[:, 1])
        w0 = np.concatenate([[1.0], (X[:, :n] / qs).ravel(), (X[:, n:] / vs).ravel(), (AL / as_).ravel(),
                             (AR / as_).ravel(), (np.asarray(U_guess) / lim[None, :]).ravel()])
        nw = w0.size
        lbx, ubx = -np.inf * np.ones(nw), np.inf * np.ones(nw)
        lbx[0], ubx[0] = (1.0, 1.0) if fixed_T else (1e-3, 100.0)
        iQ, iV, iU = 1, 1 + n * (N + 1), 1 + 2 * n * (N + 1) + 2 * n * N
        lbx[iU:], ubx[iU:] = -1.0, 1.0
        lo, hi = self.state_lo, self.state_hi
        lbx[iQ:iV], ubx[iQ:iV] = np.tile(lo[:n] / qs, N + 1), np.tile(hi[:n] / qs, N + 1)
        lbx[iV:iV + n * (N + 1)], ubx[iV:iV + n * (N + 1)] = np.tile(lo[n:] / vs, N + 1), np.tile(hi[n:] / vs, N + 1)
        for i0, vals in ((iQ, np.asarray(x0)[:n] / qs), (iQ + n * N, np.asarray(xf)[:n] / qs),
                         (iV, np.asarray(x0)[n:] / vs), (iV + n * N, np.asarray(xf)[n:] / vs)):
            lbx[i0:i0 + n] = ubx[i0:i0 + n] = vals
        tic = time.perf_counter()
        try:
            sol = self.solver(x0=w0, lbx=lbx, ubx=ubx, lbg=0, ubg=0, p=np.concatenate([[T0], qs, vs]))
        except RuntimeError as exc:
            raise SolverError(f"direct OCP (collocation): {exc}") from None
        wall = time.perf_counter() - tic
        st = self.solver.stats()
        wv = np.array(sol["x"]).ravel()
        T = float(wv[0]) * T0
        Xo = np.hstack([wv[iQ:iV].reshape(N + 1, n) * qs, wv[iV:iV + n * (N + 1)].reshape(N + 1, n) * vs])
        Uo = wv[iU:].reshape(N, n) * lim[None, :]
        iA = 1 + 2 * n * (N + 1)
        a_s = 2 * vs / T0  # the NLP's acceleration scale
        AL = wv[iA:iA + n * N].reshape(N, n) * a_s
        AR = wv[iA + n * N:iA + 2 * n * N].reshape(N, n) * a_s
        status = ipopt_status_checked(str(st.get("return_status")), f"the {N}-interval direct OCP (collocation)",
                                      self.max_wall_time)
        t = T * np.concatenate([[0.0], np.cumsum(self.fractions)])
        t[-1] = T
        return DirectSolution(T, t, Xo, Uo, int(st.get("iter_count", -1)),
                              status, wall, bool(st.get("success")), np.stack([AL, AR], 1))


def direct_ocp(robot, limits, *, transcription: str, state_bounds=None, **settings: Any) -> "DirectOCP | CollocationOCP":
    """The direct OCP of ``optimal.transcription``: 'shooting' (RK4 multiple shooting),
    'collocation' (inverse dynamics), or 'auto' (collocation from 4 joints on). ``**settings``:
    the fields of :class:`DirectSettings`, all given; ``state_bounds`` (lower, upper), each (2n,)
    with +-inf where free, bound the states at every grid node."""
    cfg = DirectSettings(**settings)
    if transcription == "collocation" or (transcription == "auto" and robot.nq >= 4):
        return CollocationOCP(robot, limits, N=cfg.N, tol=cfg.tol, max_iter=cfg.max_iter,
                              max_wall_time=cfg.max_wall_time, state_bounds=state_bounds)
    return DirectOCP(robot, limits, N=cfg.N, M=cfg.M, tol=cfg.tol, max_iter=cfg.max_iter, hessian=cfg.hessian,
                     max_wall_time=cfg.max_wall_time, state_bounds=state_bounds)


def mesh_fractions(fractions, N: int) -> np.ndarray:
    """(N,) positive shares of T summing to 1: ``fractions`` normalised, or the uniform mesh if None."""
    if fractions is None:
        return np.full(N, 1.0 / N)
    f = np.asarray(fractions, float).reshape(-1)
    if f.size != N or not np.all(f > 0):
        raise ValueError(f"mesh fractions: {N} positive values expected, got {f.size}")
    return f / f.sum()


def _bounds(state_bounds, nx: int) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) state bounds of the grid nodes, unbounded by default."""
    if state_bounds is None:
        return np.full(nx, -np.inf), np.full(nx, np.inf)
    lo, hi = (np.asarray(b, float).reshape(nx) for b in state_bounds)
    return lo, hi


def resampled(coarse: DirectSolution, N: int) -> tuple[np.ndarray, np.ndarray]:
    """(X (N+1, 2n), U (N, n)): a coarse solution on an N-interval grid, to warm-start a finer solve
    (states interpolated linearly, each interval's torque that of the coarse interval holding its midpoint)."""
    s_c, s_f = np.linspace(0, 1, len(coarse.X)), np.linspace(0, 1, N + 1)
    X = np.column_stack([np.interp(s_f, s_c, coarse.X[:, j]) for j in range(coarse.X.shape[1])])
    k = np.minimum(((np.arange(N) + 0.5) / N * len(coarse.U)).astype(int), len(coarse.U) - 1)
    return X, coarse.U[k]


def cubic_state_guess(x0, xf, N: int, T0: float) -> np.ndarray:
    """States of the rest-to-rest cubic on the grid, shape (N+1, 2n)."""
    n = len(x0) // 2
    s = np.linspace(0, 1, N + 1)
    dq = (xf[:n] - x0[:n])[None, :]
    return np.hstack([x0[:n][None, :] + (3 * s**2 - 2 * s**3)[:, None] * dq,
                      (6 * s - 6 * s**2)[:, None] * dq / T0])


def initial_guesses(robot, x0, xf, limits, N: int, count: int) -> list[tuple[str, float, np.ndarray, np.ndarray]]:
    """Distinct starting points for a multi-start search: ``(label, T0, X, U)``.

    Per joint the torque guess is either the holding torque along the cubic ('G') or a
    bang-bang sign pattern: accelerate towards the goal then brake for a joint that moves, and
    both one-switch patterns for a joint that starts and ends at the same place (it must swing
    out and back, the direction being what the search decides). Patterns are combined across
    joints; the first guesses are the most different ones: every joint bang-bang (each
    combination), then every joint holding, then the mixtures, up to ``count`` guesses.
    """
    import itertools

    n = robot.nq
    limits = np.asarray(limits, float)
    T0 = 1.3 * time_estimate(robot, x0, xf, limits)
    X = cubic_state_guess(x0, xf, N, T0)
    G = np.clip(np.array([robot.G(X[k, :n]) for k in range(N)]), -limits, limits)
    tm = (np.arange(N) + 0.5) / N
    options = []
    for i in range(n):
        d = np.sign(xf[i] - x0[i])
        pats = ([("+-" if d > 0 else "-+")] if d != 0 else ["+-", "-+"]) + ["G"]
        options.append(pats)
    def rank(combo):  # every joint bang-bang first, then all holding, then the mixtures
        g = sum(p == "G" for p in combo)
        return 0 if g == 0 else 1 if g == n else 2

    out = []
    for combo in sorted(itertools.product(*options), key=rank):  # stable: product order within a rank
        U = G.copy()
        for i, p in enumerate(combo):
            if p != "G":
                seg = np.minimum((tm * len(p)).astype(int), len(p) - 1)
                U[:, i] = [limits[i] * (1.0 if p[j] == "+" else -1.0) for j in seg]
        out.append(("/".join(combo), T0, X, U))
    return out[:count]


PUMP_MARGIN = 2.0  # a joint whose limit is below this x its largest holding torque on the cubic may pump
PUMP_PATTERNS = ("+-+", "-+-", "+-+-", "-+-+", "+-+-+", "-+-+-")  # 2-4 switches, both first signs


def near_holding(robot, x0, xf, limits, N: int) -> list[int]:
    """The joints whose torque limit is below PUMP_MARGIN x the largest holding torque |G_i| along
    the cubic: little torque is left to accelerate against gravity, and the fastest motion may
    swing back and forth to gain energy (a pendulum at 1.03 x its holding torque turned by 370
    degrees: 3 switches, 9 % faster than one; seed-0 corpus task pendulum-005)."""
    n = robot.nq
    X = cubic_state_guess(x0, xf, N, 1.0)
    G = np.max(np.abs(np.array([robot.G(X[k, :n]) for k in range(N + 1)])), axis=0)
    return [i for i in range(n) if np.asarray(limits, float)[i] < PUMP_MARGIN * G[i]]


def pumping_guesses(robot, x0, xf, limits, N: int, base: tuple[str, float, np.ndarray, np.ndarray]):
    """Guesses beyond :func:`initial_guesses`: for each joint :func:`near_holding`, every sign
    pattern of PUMP_PATTERNS for that joint, the other joints as in ``base`` (the first guess),
    on 1.5 x its time (a pumping motion is slower than the direct guess assumes)."""
    label, T0, X, U = base
    lim = np.asarray(limits, float)
    tm = (np.arange(N) + 0.5) / N
    out = []
    for i in near_holding(robot, x0, xf, lim, N):
        for p in PUMP_PATTERNS:
            seg = np.minimum((tm * len(p)).astype(int), len(p) - 1)
            Ui = np.array(U, float)
            Ui[:, i] = [lim[i] * (1.0 if p[j] == "+" else -1.0) for j in seg]
            parts = label.split("/")
            parts[i] = p
            out.append(("/".join(parts), 1.5 * T0, cubic_state_guess(x0, xf, N, 1.5 * T0), Ui))
    return out


def solve_direct(robot, x0, xf, limits, *, T_guess: float | None = None, U_guess: np.ndarray | None = None,
                 X_guess: np.ndarray | None = None, **settings: Any) -> DirectSolution:
    """One shooting solve from a guess: by default the cubic's states, the holding torques along
    them and 1.3 x :func:`time_estimate`. ``**settings``: the fields of :class:`DirectSettings`
    (N, M, tol, max_iter required)."""
    ocp = DirectOCP(robot, limits, **settings)
    N = ocp.N
    T0 = T_guess or 1.3 * time_estimate(robot, x0, xf, limits)
    if X_guess is None:
        X_guess = cubic_state_guess(x0, xf, N, T0)
    if U_guess is None:
        U_guess = np.clip(np.array([robot.G(X_guess[k, :robot.nq]) for k in range(N)]),
                          -np.asarray(limits), np.asarray(limits))
    return ocp.solve(x0, xf, T0, X_guess, U_guess)
