"""Direct transcription of the free-final-time, torque-limited, rest-to-rest OCP in CasADi.

    min T   s.t.  x' = f(x, Q) (15.33),  x(0) = x0,  x(T) = xf,  |Q_i| <= Qmax_i

Multiple shooting on N equal intervals of length T/N, piecewise-constant Q, each interval
integrated by M RK4 substeps; the shooting map is one CasADi Function mapped over the intervals,
expanded to SX, and solved by IPOPT with exact Hessians. Its solution locates the switching
structure; bangbang.refine then makes the switch instants exact.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from pipeline.errors import SolverError


@dataclass(frozen=True)
class DirectSolution:
    """Direct-method optimum. ``t`` (N+1,), ``X`` (N+1, 2n), ``U`` (N, n), ``T`` s."""

    T: float
    t: np.ndarray
    X: np.ndarray
    U: np.ndarray
    iterations: int
    status: str
    wall_time: float
    success: bool


# Butcher tableaus of the explicit schemes used here: classical RK4, and Butcher's 7-stage
# sixth-order method (rational coefficients; order 6 verified by a convergence test in
# tests/test_ocp.py). The refinement uses RK6 so that a few hundred steps reach ~1e-13.
TABLEAUS = {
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
        k = []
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
    """Rough rest-to-rest time: each joint as a double integrator with its diagonal inertia and
    the torque left after gravity, the slowest joint deciding. Used only as an initial guess."""
    n = robot.nq
    q0, qf = x0[:n], xf[:n]
    Ts = []
    for q in (q0, qf, (q0 + qf) / 2):
        D, G = np.diag(robot.D(q)), robot.G(q)
        spare = np.maximum(limits - np.abs(G), 0.1 * limits)
        Ts.append(np.max(2 * np.sqrt(np.abs(qf - q0) * D / spare)))
    return float(max(Ts))


def solve_direct(robot, x0, xf, limits, *, N: int, M: int, tol: float, max_iter: int,
                 T_guess: float | None = None, U_guess: np.ndarray | None = None,
                 X_guess: np.ndarray | None = None) -> DirectSolution:
    """Solve the OCP by multiple shooting; see the module docstring."""
    n = robot.nq
    nx = 2 * n
    limits = np.asarray(limits, float)
    F = rk4_step(robot.fn.ode, nx, n, M).map(N)

    T = ca.MX.sym("T")
    X = ca.MX.sym("X", nx, N + 1)
    U = ca.MX.sym("U", n, N)
    gaps = F(X[:, :-1], U, ca.repmat(T / N, 1, N)) - X[:, 1:]
    w = ca.vertcat(T, ca.vec(X), ca.vec(U))
    nlp = {"x": w, "f": T, "g": ca.vec(gaps)}
    opts = {"expand": True, "print_time": False,
            "ipopt": {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": max_iter,
                      "acceptable_tol": tol * 10, "mu_strategy": "adaptive"}}
    solver = ca.nlpsol("direct", "ipopt", nlp, opts)

    T0 = T_guess or 1.3 * time_estimate(robot, x0, xf, limits)
    if X_guess is None:
        s = np.linspace(0, 1, N + 1)
        blend = 3 * s**2 - 2 * s**3  # a rest-to-rest cubic as the state guess
        q = x0[:n][None, :] + blend[:, None] * (xf[:n] - x0[:n])[None, :]
        qd = (6 * s - 6 * s**2)[:, None] * (xf[:n] - x0[:n])[None, :] / T0
        X_guess = np.hstack([q, qd])
    if U_guess is None:
        U_guess = np.array([robot.G(X_guess[k, :n]) for k in range(N)])
        U_guess = np.clip(U_guess, -limits, limits)
    w0 = np.concatenate([[T0], X_guess.T.ravel(order="F"), np.asarray(U_guess).T.ravel(order="F")])

    lbx = np.concatenate([[1e-3 * T0], -np.inf * np.ones(nx * (N + 1)), np.tile(-limits, N)])
    ubx = np.concatenate([[100 * T0], np.inf * np.ones(nx * (N + 1)), np.tile(limits, N)])
    # boundary states fixed through the bounds: columns 0 and N of X
    for j in range(nx):
        lbx[1 + j] = ubx[1 + j] = x0[j]
        lbx[1 + N * nx + j] = ubx[1 + N * nx + j] = xf[j]
    tic = time.perf_counter()
    try:
        sol = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=0, ubg=0)
    except RuntimeError as exc:  # CasADi raises on evaluation errors
        raise SolverError(f"direct OCP: {exc}") from None
    wall = time.perf_counter() - tic
    stats = solver.stats()
    wv = np.array(sol["x"]).ravel()
    Tsol = float(wv[0])
    Xs = wv[1:1 + nx * (N + 1)].reshape(N + 1, nx)
    Us = wv[1 + nx * (N + 1):].reshape(N, n)
    return DirectSolution(Tsol, np.linspace(0, Tsol, N + 1), Xs, Us, int(stats.get("iter_count", -1)),
                          str(stats.get("return_status")), wall, bool(stats.get("success")))
