"""Reference solution of exercise 9: time-optimal control of a PR planar arm.

Model (derived here by Lagrange).  Prismatic joint d along the horizontal x axis carrying
the point mass m1 at (d, 0); revolute joint on the slider, th2 from the x axis, massless
link l2 with the point mass m2 at (d + l2 c2, l2 s2); gravity g along -y::

    T = 1/2 m1 d'^2 + 1/2 m2 [(d' - l2 s2 th2')^2 + (l2 c2 th2')^2]
      = 1/2 (m1 + m2) d'^2 - m2 l2 s2 d' th2' + 1/2 m2 l2^2 th2'^2
    V = m2 g l2 s2
    D = [[m1 + m2, -m2 l2 s2], [-m2 l2 s2, m2 l2^2]]
    H = [-m2 l2 c2 th2'^2, 0]        (d/dt of -m2 l2 s2 th2' in the d equation; the
                                      th2 equation's d' th2' terms cancel)
    G = [0, m2 g l2 c2]

Data: m1 = m2 = 1 kg, l2 = 1 m, g = 9.81, |F1| <= 100 N, |Q2| <= 100 N m, rest-to-rest
(d, th2): (0, 0) -> (1, pi/2); perturbed plant g = 10.791 (+10 %).

Structure found (crude direct method with 200/600 intervals, straight-line and three random
initial guesses, all giving the same structure; exploratory, not part of this package):
F1 = +, -, +, - (three switches, the first two bracketing a *short braking pulse* of
~1.9 ms near t ~ 0.018 s), Q2 = +, - (one switch).  That is 4 switch times + T = 5 unknowns for 4 boundary conditions: the remaining degree of freedom is
fixed by optimality.  The solution is obtained by fsolve on [boundary conditions,
consistency of the Pontryagin conditions] (``planar_2r.solve_pmp_polished``: the 5
linear conditions phi_i(t_switch) = 0, H(T) = 0 on the 4 unknowns lambda(T) must be
compatible), and cross-checked by SLSQP (min T subject to the boundary conditions) and by
the stationary point of T(t_a), t_a the first switch time (``nested_cross_check``).

Only numpy and scipy are used; nothing is imported from ``pipeline``.
"""
from __future__ import annotations

import functools
import warnings

import numpy as np
from scipy.optimize import fsolve

from .one_link import Model, ctc_peak_torque, simulate_ctc, simulate_open_loop
from .planar_2r import (
    final_state,
    pmp_check,
    segments_of,
    solve_min_time,
    solve_pmp_polished,
    split_params,
    structure_string,
)

G_ACC = 9.81
G_PLANT = 10.791
M1 = M2 = 1.0
L2 = 1.0
Q_LIM = (100.0, 100.0)
X0 = np.array([0.0, 0.0, 0.0, 0.0])
QF = np.array([1.0, np.pi / 2])

STRUCTURE = ((+1, 3), (+1, 1))
GUESS = (0.0176, 0.0195, 0.1035, 0.141, 0.20316)


def make_model(m1=M1, m2=M2, l2=L2, g=G_ACC) -> Model:
    """PR point-mass arm (Lagrange; formulas in the module docstring)."""

    def D(q):
        s2 = np.sin(q[1])
        return np.array([[m1 + m2 + 0 * s2, -m2 * l2 * s2], [-m2 * l2 * s2, m2 * l2 ** 2 + 0 * s2]])

    def H(q, qd):
        return np.array([-m2 * l2 * np.cos(q[1]) * qd[1] ** 2, 0 * qd[1]])

    def G(q):
        return np.array([0 * q[1], m2 * g * l2 * np.cos(q[1])])

    return Model(D=D, H=H, G=G, n=2)


def end_effector(q, l2=L2):
    """x = d + l2 c2, y = l2 s2."""
    return np.array([q[0] + l2 * np.cos(q[1]), l2 * np.sin(q[1])])


XF = np.r_[QF, 0.0, 0.0]


@functools.lru_cache(maxsize=None)
def _solution():
    model = make_model()
    p, res, ok = solve_pmp_polished(model, STRUCTURE, Q_LIM, X0, XF, GUESS)
    assert ok and res < 1e-11, (p, res)
    return tuple(p.tolist()), res


def time_optimal():
    """Exercise 9 time-optimal solution (boundary conditions + PMP consistency, fsolve).

    Returns dict(T_star, switch_times_q1, switch_times_q2, structure, bc_residual);
    ``_q1`` is the slider force F1.
    """
    p, res = _solution()
    sw, T = split_params(p, STRUCTURE)
    return dict(T_star=T, switch_times_q1=sw[0].tolist(), switch_times_q2=sw[1].tolist(),
                structure=structure_string(STRUCTURE), bc_residual=res)


def nominal_segments():
    p, _ = _solution()
    return segments_of(np.array(p), STRUCTURE, Q_LIM)


@functools.lru_cache(maxsize=None)
def pmp_verification():
    """``planar_2r.pmp_check`` of the exercise-9 optimum."""
    p, _ = _solution()
    return pmp_check(make_model(), np.array(p), STRUCTURE, Q_LIM, XF)


@functools.lru_cache(maxsize=None)
def slsqp_cross_check():
    """Second solve without PMP: SLSQP min T s.t. x(T) = goal, 5 unknowns."""
    p, res, ok = solve_min_time(make_model(), STRUCTURE, Q_LIM, X0, XF, np.array(GUESS) * 1.01)
    return dict(T_star=float(p[-1]), p=p.tolist(), bc_residual=res, valid=ok)


@functools.lru_cache(maxsize=None)
def nested_cross_check(delta=1e-4):
    """Third solve, PMP-free: the minimiser of T(t_a) located by a polynomial fit.

    T(t_a) = final time when the first slider switch is fixed at t_a and the other 4
    unknowns solve the 4 boundary conditions (fsolve).  T is evaluated at
    t_a* + k delta, k = -2..2 (t_a* from the PMP solution) and fitted by a cubic; the
    stationary point of the fit estimates the true minimiser far better than a direct
    1-D minimisation (T is flat, so a minimiser is located only to ~sqrt(eps/T'')).
    Returns dict(T_star (T at t_a*), t_a (vertex), curvature (T''/2)).
    """
    model = make_model()
    p_opt = np.array(_solution()[0])
    ta0 = p_opt[0]

    def T_of(ta):
        def fun(rest):
            return final_state(model, np.r_[ta, rest], STRUCTURE, Q_LIM, X0) - XF
        with warnings.catch_warnings():  # "xtol too small": already at round-off level
            warnings.simplefilter("ignore", RuntimeWarning)
            rest = fsolve(fun, p_opt[1:], xtol=1e-14)
        assert np.max(np.abs(fun(rest))) < 1e-11
        return rest[-1]

    ks = np.arange(-2, 3)
    Ts = np.array([T_of(ta0 + k * delta) for k in ks])
    c = np.polyfit(ks * delta, Ts - Ts[2], 3)
    roots = np.roots([3 * c[0], 2 * c[1], c[2]])
    v = float(np.real(roots[np.argmin(np.abs(roots))]))
    return dict(T_star=float(Ts[2]), t_a=float(ta0 + v), curvature=float(c[1]))


@functools.lru_cache(maxsize=None)
def open_loop_final_errors(g_plant=G_PLANT):
    """Replay the optimal F1, Q2 on the plant with g = g_plant; errors at T_star (q, qd, xy)."""
    x = simulate_open_loop(make_model(g=g_plant), nominal_segments(), X0)
    q, qd = x[:2], x[2:]
    return dict(q=(q - QF).tolist(), qd=qd.tolist(),
                xy=(end_effector(q) - end_effector(QF)).tolist())


@functools.lru_cache(maxsize=None)
def ctc_final_errors(g_plant=G_PLANT, omega=20.0, xi=1.0, saturate=False):
    """CTC (15.34) with the nominal model (g = 9.81) on the g = g_plant plant; errors at T_star."""
    sim = simulate_ctc(make_model(), make_model(g=g_plant), nominal_segments(), X0,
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
    print(nested_cross_check(), time.time() - t0)
    print(open_loop_final_errors())
    print(ctc_final_errors(), time.time() - t0)
