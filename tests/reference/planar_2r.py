"""Reference solution of exercise 8: time-optimal control of a 2R planar arm.

Model (derived here by Lagrange).  Point masses m1 at the end of link 1 and m2 at the end
of link 2; th1 from the x axis, th2 relative to link 1; gravity g along -y::

    p1 = l1 (c1, s1),   p2 = p1 + l2 (c12, s12)
    T  = 1/2 m1 l1^2 th1'^2 + 1/2 m2 |p2'|^2
       = 1/2 D11 th1'^2 + D12 th1' th2' + 1/2 D22 th2'^2
    D11 = m1 l1^2 + m2 (l1^2 + l2^2 + 2 l1 l2 c2),  D12 = m2 (l2^2 + l1 l2 c2),  D22 = m2 l2^2
    V  = m1 g l1 s1 + m2 g (l1 s1 + l2 s12)
    H1 = -m2 l1 l2 s2 (2 th1' th2' + th2'^2),      H2 = m2 l1 l2 s2 th1'^2
    G1 = (m1 + m2) g l1 c1 + m2 g l2 c12,          G2 = m2 g l2 c12

(H from the Christoffel symbols of D: only dD11/dth2 = -2 m2 l1 l2 s2 and
dD12/dth2 = -m2 l1 l2 s2 are non-zero.)

Data: m1 = m2 = 1 kg, l1 = l2 = 1 m, g = 9.81, |Q1|, |Q2| <= 100 N m, rest-to-rest
(th1, th2): (0, 0) -> (pi/2, 0); perturbed plant m1 = m2 = 1.1 kg.

Time-optimal control: "shooting on the switching times".  For a bang-bang structure
(first sign and number of switches of each joint) the unknowns are the switch times of
every joint and T; the model is integrated piecewise with DOP853 (rtol = atol = 1e-12),
restarting at every switch, and the final state must equal the goal.

Structure found (see ``STRUCTURE_NOTES``): Q1 = +100 then -100
(one switch), Q2 = +100, -100, +100 (two switches).  3 switch times + T = 4 unknowns for the
4 boundary conditions, so fsolve solves the problem exactly; the Pontryagin conditions
are then verified (``pmp_check``): costate integrated backwards (complex-step Jacobian),
lambda(T) from the linear conditions phi_i(t_switch) = 0 and H(T) = 0, then the check
that u_i = -limit sign(phi_i) holds on the whole interval (no extra sign changes, correct
sign with lambda0 = 1 > 0, i.e. a normal extremal) and that H stays 0.

Only numpy and scipy are used; nothing is imported from ``pipeline``.
"""
from __future__ import annotations

import functools
import itertools

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve, minimize

from .one_link import (
    ATOL,
    METHOD,
    RTOL,
    Model,
    bang_segments,
    ctc_peak_torque,
    integrate_bang,
    simulate_ctc,
    simulate_open_loop,
)

G_ACC = 9.81
M1 = M2 = 1.0
L1 = L2 = 1.0
Q_LIM = (100.0, 100.0)
X0 = np.array([0.0, 0.0, 0.0, 0.0])
QF = np.array([np.pi / 2, 0.0])
M_PLANT = 1.1

#: structure as ((first_sign_joint1, n_switch_joint1), (first_sign_joint2, n_switch_joint2))
STRUCTURE = ((+1, 1), (+1, 2))
#: initial guess (switches joint 1, switches joint 2, T) from a crude direct method
GUESS = (0.229, 0.128, 0.347, 0.3998)

STRUCTURE_NOTES = """
How the structure was determined: a crude direct method (RK4 multiple shooting with 200
and 600 piecewise-constant intervals, minimum T, IPOPT; exploratory only, not part of this
package) gave T ~ 0.39984 with Q1: + on [0, 0.229], - after; Q2: + on [0, 0.127],
- on [0.128, 0.347], + after, and no interior (singular) arcs.  The same structure came out
from a straight-line initial guess and from three random initial torque histories.
Shooting on the switching times then solves it exactly (3 switches + T = 4 unknowns = 4
boundary conditions), and ``pmp_check`` confirms a normal extremal (switching functions of
the right sign everywhere, transversal zeros only at the switches, H = 0).  Along the
optimum th2 swings out to 2.36 rad and th1 first dips to -0.49 rad (a whip-like motion),
which is why the open-loop replay on the heavier plant drifts so far.
``candidate_search`` (all structures with 3 or 4 switches) is provided for completeness,
but an exhaustive run is slow (wild iterates make the integrations stiff: minutes per
structure) and was not completed; it is not run by the tests.
"""


# --------------------------------------------------------------------------------------
# model
# --------------------------------------------------------------------------------------
def make_model(m1=M1, m2=M2, l1=L1, l2=L2, g=G_ACC) -> Model:
    """2R point-mass arm (Lagrange; formulas in the module docstring)."""

    def D(q):
        c2 = np.cos(q[1])
        d12 = m2 * (l2 ** 2 + l1 * l2 * c2)
        return np.array([[m1 * l1 ** 2 + m2 * (l1 ** 2 + l2 ** 2 + 2 * l1 * l2 * c2), d12],
                         [d12, m2 * l2 ** 2 + 0 * c2]])

    def H(q, qd):
        h = m2 * l1 * l2 * np.sin(q[1])
        return np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])

    def G(q):
        c12 = np.cos(q[0] + q[1])
        return np.array([(m1 + m2) * g * l1 * np.cos(q[0]) + m2 * g * l2 * c12, m2 * g * l2 * c12])

    return Model(D=D, H=H, G=G, n=2)


def end_effector(q, l1=L1, l2=L2):
    """x = l1 c1 + l2 c12, y = l1 s1 + l2 s12."""
    return np.array([l1 * np.cos(q[0]) + l2 * np.cos(q[0] + q[1]),
                     l1 * np.sin(q[0]) + l2 * np.sin(q[0] + q[1])])


# ======================================================================================
# generic shooting on switching times + PMP check (reused by planar_pr)
# ======================================================================================
def split_params(p, structure):
    """p = [switches of joint 1, switches of joint 2, ..., T] -> (list of arrays, T)."""
    out, k = [], 0
    for _, ns in structure:
        out.append(np.sort(np.asarray(p[k:k + ns], dtype=float)))
        k += ns
    return out, float(p[k])


def segments_of(p, structure, limits):
    sw, T = split_params(p, structure)
    return bang_segments(sw, [s for s, _ in structure], limits, T)


def final_state(model, p, structure, limits, x0):
    x, _ = integrate_bang(model, segments_of(p, structure, limits), x0)
    return x


def _valid(p, structure):
    sw, T = split_params(p, structure)
    return T > 0 and all(np.all(s > 0) and np.all(s < T) for s in sw)


def solve_square(model, structure, limits, x0, xf, guess, xtol=1e-14):
    """Structures with (#switches + 1) = 2n unknowns: fsolve on x(T) = xf."""
    fun = lambda p: final_state(model, p, structure, limits, x0) - xf
    p, info, ier, msg = fsolve(fun, np.asarray(guess, float), xtol=xtol, full_output=True)
    return p, float(np.max(np.abs(fun(p)))), _valid(p, structure)


def solve_min_time(model, structure, limits, x0, xf, guess):
    """Structures with more unknowns than boundary conditions: SLSQP  min T  s.t. x(T) = xf."""
    npar = len(guess)
    cons = [dict(type="eq", fun=lambda p: final_state(model, p, structure, limits, x0) - xf)]
    bounds = [(0.0, None)] * npar
    r = minimize(lambda p: p[-1], np.asarray(guess, float),
                 jac=lambda p: np.eye(npar)[-1], constraints=cons, bounds=bounds,
                 method="SLSQP", options=dict(ftol=1e-13, maxiter=300))
    p = r.x
    res = float(np.max(np.abs(final_state(model, p, structure, limits, x0) - xf)))
    return p, res, _valid(p, structure)


def candidate_search(model, limits, x0, xf, T_guesses=(0.2, 0.3, 0.4, 0.6), n_total=(3, 4),
                     max_per_joint=4, feas_tol=1e-8):
    """Try every bang-bang structure with ``n_total`` switches in total.

    For each joint both first signs and 0..max_per_joint switches; starting points are
    uniformly spread switch times for several T guesses.  Returns a list of
    (T, structure, p, residual) for the feasible solutions, best first.  (Slow: tens of
    seconds to minutes; it documents the structure choice and is not run by the tests.)
    """
    n = len(limits)
    found = []
    for ntot in n_total:
        for counts in itertools.product(range(max_per_joint + 1), repeat=n):
            if sum(counts) != ntot:
                continue
            for signs in itertools.product((1, -1), repeat=n):
                structure = tuple(zip(signs, counts))
                for Tg in T_guesses:
                    guess = []
                    for c in counts:
                        guess += list(Tg * (np.arange(1, c + 1) / (c + 1)))
                    guess.append(Tg)
                    try:
                        if ntot + 1 == 2 * n:
                            p, res, ok = solve_square(model, structure, limits, x0, xf, guess,
                                                      xtol=1e-12)
                        else:
                            p, res, ok = solve_min_time(model, structure, limits, x0, xf, guess)
                    except Exception:  # integration blow-ups from wild iterates
                        continue
                    if ok and res < feas_tol:
                        found.append((float(p[-1]), structure, p, res))
    found.sort(key=lambda r: r[0])
    return found


def _jac_x(model, x, u, h=1e-30):
    """df/dx by the complex step (exact to round-off)."""
    nx = len(x)
    J = np.empty((nx, nx))
    for j in range(nx):
        xc = x.astype(complex)
        xc[j] += 1j * h
        J[:, j] = model.f(xc, u.astype(complex)).imag / h
    return J


def costate_sweep(model, p, structure, limits, xf):
    """Integrate state and the costate transition backwards from T.

    The state is integrated backwards from the exact goal x(T) = xf together with
    Psi(t) (4x4), lambda(t) = Psi(t) lambda(T), Psi' = -(df/dx)^T Psi, Psi(T) = I, piecewise
    on the bang-bang segments (restart at every switch).  Returns a list of
    (a, b, u, sol) with dense solutions.
    """
    nx = 2 * model.n
    segs = segments_of(p, structure, limits)
    y = np.concatenate([np.asarray(xf, float), np.eye(nx).ravel()])
    out = []
    for a, b, u in reversed(segs):
        def rhs(t, yy, u=u):
            x = yy[:nx]
            Psi = yy[nx:].reshape(nx, nx)
            A = _jac_x(model, x, u)
            return np.concatenate([model.f(x, u), (-A.T @ Psi).ravel()])

        sol = solve_ivp(rhs, (b, a), y, method=METHOD, rtol=RTOL, atol=ATOL, dense_output=True)
        y = sol.y[:, -1].copy()
        out.append((a, b, u, sol))
    return out[::-1]


def _eval_sweep(model, sweep, t):
    nx = 2 * model.n
    for a, b, u, sol in sweep:
        if a - 1e-15 <= t <= b + 1e-15:
            yy = sol.sol(t)
            return yy[:nx], yy[nx:].reshape(nx, nx), u
    raise ValueError(t)


def _phi_rows(model, x, Psi):
    """Rows r_i with phi_i = r_i . lambda(T): phi = D(q)^{-1} lambda_v."""
    n = model.n
    Dinv = np.linalg.inv(model.D(x[:n]))
    return Dinv @ Psi[n:, :]


def pmp_conditions(model, p, structure, limits, xf, sweep=None):
    """Linear conditions on lambda(T):  A lambda_T = b.

    One row per switch (phi_i(t_switch) = 0) and the Hamiltonian row
    H(T) = 1 + lambda(T)^T f(xf, u(T^-)) = 0 (lambda0 = 1, normal case).  Rows are
    normalised to unit length so that residuals are comparable.
    """
    sweep = sweep if sweep is not None else costate_sweep(model, p, structure, limits, xf)
    sw, T = split_params(p, structure)
    rows, rhs = [], []
    for i, ts in enumerate(sw):
        for t in ts:
            x, Psi, _ = _eval_sweep(model, sweep, t)
            rows.append(_phi_rows(model, x, Psi)[i])
            rhs.append(0.0)
    u_T = sweep[-1][2]
    rows.append(model.f(np.asarray(xf, float), u_T))
    rhs.append(-1.0)
    A = np.array(rows)
    b = np.array(rhs)
    s = np.linalg.norm(A, axis=1)
    return A / s[:, None], b / s, sweep


def pmp_check(model, p, structure, limits, xf, n_grid=4001):
    """Verify Pontryagin's necessary conditions for the bang-bang solution ``p``.

    lambda(T) is the least-squares solution of ``pmp_conditions`` (exactly determined for
    the 2R, one redundant row for the PR).  Reported residuals:

    * ``linear_residual``: max |A lambda_T - b| (normalised rows): switching functions
      vanish at the switch times and H(T) = 0;
    * ``H_max``: max_t |H(t)|, H = 1 + lambda^T f(x, u) on a fine grid (H must stay 0 for a
      free-final-time autonomous problem; tests the integration accuracy);
    * ``sign_violation``: max over the grid of max(0, u_i phi_i) / (|u_i| max|phi_i|),
      i.e. how badly u_i = -limit sign(phi_i) fails (0 when every torque has the sign
      required by the minimum principle everywhere);
    * ``min_margin``: min over the grid, away from the switch times (outside a 1e-3 T
      window), of -sign(u_i) phi_i / max|phi_i| (> 0 means no extra zero of phi_i);
    * ``lambda_T`` and the switching-function slopes at the switches (non-zero: the
      switches are transversal, not touch points).
    """
    A, b, sweep = pmp_conditions(model, p, structure, limits, xf)
    lam, *_ = np.linalg.lstsq(A, b, rcond=None)
    lin_res = float(np.max(np.abs(A @ lam - b)))
    sw, T = split_params(p, structure)
    n = model.n
    ts = np.linspace(0.0, T, n_grid)
    phis, Hs, us = [], [], []
    for t in ts:
        x, Psi, u = _eval_sweep(model, sweep, t)
        lt = Psi @ lam
        phis.append(_phi_rows(model, x, Psi) @ lam)
        Hs.append(1.0 + lt @ model.f(x, u))
        us.append(u)
    phis, Hs, us = np.array(phis), np.array(Hs), np.array(us)
    scale = np.max(np.abs(phis), axis=0)
    viol = np.max(np.maximum(0.0, us * phis) / (np.abs(us) * scale), axis=0)
    margins = []
    for i in range(n):
        mask = np.ones_like(ts, bool)
        for tsw in sw[i]:
            mask &= np.abs(ts - tsw) > 1e-3 * T
        margins.append(float(np.min(-np.sign(us[mask, i]) * phis[mask, i] / scale[i])))
    slopes = []
    for i in range(n):
        for tsw in sw[i]:
            h = 1e-6 * T
            f1 = _phi_rows(model, *_eval_sweep(model, sweep, tsw + h)[:2]) @ lam
            f0 = _phi_rows(model, *_eval_sweep(model, sweep, tsw - h)[:2]) @ lam
            slopes.append(float((f1[i] - f0[i]) / (2 * h)))
    return dict(linear_residual=lin_res, H_max=float(np.max(np.abs(Hs))),
                sign_violation=viol.tolist(), min_margin=margins, lambda_T=lam.tolist(),
                switch_slopes=slopes)


def solve_pmp_polished(model, structure, limits, x0, xf, guess, xtol=1e-14):
    """Over-determined structures (one more unknown than boundary conditions).

    fsolve on the square system [x(T) - xf = 0 (2n eqs), det([A | -b]) = 0], the second
    being the consistency of the (2n+1) x 2n linear PMP conditions on lambda(T) (switching
    functions zero at every switch and H = 0).  Returns (p, bc_residual, valid).
    """
    def fun(p):
        bc = final_state(model, p, structure, limits, x0) - xf
        A, b, _ = pmp_conditions(model, p, structure, limits, xf)
        return np.concatenate([bc, [np.linalg.det(np.column_stack([A, -b]))]])

    p, info, ier, msg = fsolve(fun, np.asarray(guess, float), xtol=xtol, full_output=True)
    res = final_state(model, p, structure, limits, x0) - xf
    return p, float(np.max(np.abs(res))), _valid(p, structure)


# ======================================================================================
# exercise 8 answers
# ======================================================================================
@functools.lru_cache(maxsize=None)
def _solution():
    model = make_model()
    p, res, ok = solve_square(model, STRUCTURE, Q_LIM, X0, np.r_[QF, 0, 0], GUESS)
    assert ok and res < 1e-11, (p, res)
    return tuple(p.tolist()), res


def time_optimal():
    """Exercise 8 time-optimal solution (fsolve on the 4 boundary conditions).

    Returns dict(T_star, switch_times_q1, switch_times_q2, structure, bc_residual).
    ``structure`` is a readable string such as "Q1: +-, Q2: +-+".
    """
    p, res = _solution()
    sw, T = split_params(p, STRUCTURE)
    return dict(T_star=T, switch_times_q1=sw[0].tolist(), switch_times_q2=sw[1].tolist(),
                structure=structure_string(STRUCTURE), bc_residual=res)


def structure_string(structure):
    parts = []
    for i, (s, ns) in enumerate(structure):
        signs = "".join("+" if s * (-1) ** k > 0 else "-" for k in range(ns + 1))
        parts.append(f"Q{i + 1}: {signs}")
    return ", ".join(parts)


def nominal_segments():
    p, _ = _solution()
    return segments_of(np.array(p), STRUCTURE, Q_LIM)


@functools.lru_cache(maxsize=None)
def pmp_verification():
    """``pmp_check`` of the exercise-8 optimum (see that function for the residuals)."""
    p, _ = _solution()
    return pmp_check(make_model(), np.array(p), STRUCTURE, Q_LIM, np.r_[QF, 0, 0])


@functools.lru_cache(maxsize=None)
def slsqp_cross_check():
    """Independent second solve: SLSQP min T s.t. x(T) = goal from the crude guess."""
    p, res, ok = solve_min_time(make_model(), STRUCTURE, Q_LIM, X0, np.r_[QF, 0, 0],
                                np.array(GUESS) * 1.02)
    return dict(T_star=float(p[-1]), p=p.tolist(), bc_residual=res, valid=ok)


@functools.lru_cache(maxsize=None)
def open_loop_final_errors(m_plant=M_PLANT):
    """Replay the optimal torques on the plant with m1 = m2 = m_plant (DOP853 piecewise).

    Errors (actual - goal) at T_star: q, qd, and end-effector [dx, dy].
    """
    x = simulate_open_loop(make_model(m1=m_plant, m2=m_plant), nominal_segments(), X0)
    q, qd = x[:2], x[2:]
    return dict(q=(q - QF).tolist(), qd=qd.tolist(),
                xy=(end_effector(q) - end_effector(QF)).tolist())


@functools.lru_cache(maxsize=None)
def ctc_final_errors(m_plant=M_PLANT, omega=20.0, xi=1.0, saturate=False):
    """Computed-torque control (15.34), nominal model, on the m = m_plant plant.

    kP = omega^2, kD = 2 xi omega on both joints; tracking the nominal optimum (integrated
    alongside, restart at every switch).  Errors at T_star: q, qd, end-effector [dx, dy]
    (ee(q_d + e) - ee(q_d)); also the peak |Q_i|.
    """
    sim = simulate_ctc(make_model(), make_model(m1=m_plant, m2=m_plant), nominal_segments(), X0,
                       omega=omega, xi=xi, saturate=saturate,
                       limits=Q_LIM if saturate else None)
    z = sim["z_T"]
    qd_, e, ed = z[:2], z[4:6], z[6:8]
    return dict(q=e.tolist(), qd=ed.tolist(),
                xy=(end_effector(qd_ + e) - end_effector(qd_)).tolist(),
                peak_torque=ctc_peak_torque(sim, 2).tolist())


if __name__ == "__main__":  # pragma: no cover
    import time

    t0 = time.time()
    print(time_optimal(), time.time() - t0)
    print(pmp_verification(), time.time() - t0)
    print(slsqp_cross_check(), time.time() - t0)
    print(open_loop_final_errors())
    print(ctc_final_errors(), time.time() - t0)
