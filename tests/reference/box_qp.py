"""Independent references for the ``qp`` law (nothing from ``pipeline`` is imported).

``solve_box_qp``: min 1/2 (x - r)^T M (x - r) s.t. |x| <= lim by exhaustive active-set
enumeration (every one of the 3^n patterns free / at the lower / at the upper bound: the free
block solved in closed form, the pattern kept if it is feasible and its multipliers have the
right signs). Exact for the small n of the tests; no iterative solver involved.

``planar_2r_qp_final_errors``: the 2R of exercise 8 under that law (W = D, metric M = D^-1),
integrated with DOP853 along the nominal optimum (desired motion integrated alongside, restart
at every switch), like ``one_link.simulate_ctc``.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np
from scipy.integrate import solve_ivp


def solve_box_qp(M: np.ndarray, r: np.ndarray, lim: np.ndarray) -> np.ndarray:
    """Exact minimiser (n,) of 1/2 (x - r)^T M (x - r) on the box |x_i| <= lim_i (M SPD)."""
    M, r, lim = np.asarray(M, float), np.asarray(r, float), np.asarray(lim, float)
    n = len(r)
    best, best_f = None, np.inf
    for pattern in itertools.product((0, -1, 1), repeat=n):
        x = np.zeros(n)
        act = [i for i in range(n) if pattern[i] != 0]
        free = [i for i in range(n) if pattern[i] == 0]
        x[act] = [pattern[i] * lim[i] for i in act]
        if free:  # M_ff (x_f - r_f) + M_fa (x_a - r_a) = 0
            x[free] = r[free] - np.linalg.solve(M[np.ix_(free, free)], M[np.ix_(free, act)] @ (x[act] - r[act]))
        if np.any(np.abs(x) > lim * (1 + 1e-12)):
            continue
        f = 0.5 * (x - r) @ M @ (x - r)
        if f < best_f:
            best, best_f = x, f
    return best


@functools.lru_cache(maxsize=None)
def planar_2r_qp_final_errors(omega: float = 20.0, xi: float = 1.0) -> dict:
    """Errors at T (q, qd, end-effector xy) and the peak |Q| of the 2R under the box-QP law."""
    from tests.reference import planar_2r as p2

    nominal, plant = p2.make_model(), p2.make_model(m1=p2.M_PLANT, m2=p2.M_PLANT)
    lim = np.array(p2.Q_LIM)
    kP, kD = omega ** 2, 2 * xi * omega

    def law(z, u):
        qd_, vd_, e, ed = z[:2], z[2:4], z[4:6], z[6:]
        q, v = qd_ + e, vd_ + ed
        a = nominal.qdd(qd_, vd_, u) - kD * ed - kP * e
        return solve_box_qp(np.linalg.inv(nominal.D(q)), nominal.torque(q, v, a), lim), nominal.qdd(qd_, vd_, u)

    def rhs(t, z, u):
        Q, a_d = law(z, u)
        qd_, vd_, e, ed = z[:2], z[2:4], z[4:6], z[6:]
        return np.concatenate([vd_, a_d, ed, plant.qdd(qd_ + e, vd_ + ed, Q) - a_d])

    z = np.zeros(8)
    peak = np.zeros(2)
    for a, b, u in p2.nominal_segments():
        sol = solve_ivp(rhs, (a, b), z, method="DOP853", rtol=1e-12, atol=1e-13, args=(u,), dense_output=True)
        for t in np.linspace(a, b, 200):
            peak = np.maximum(peak, np.abs(law(sol.sol(t), u)[0]))
        z = sol.y[:, -1]
    qd_, e, ed = z[:2], z[4:6], z[6:]
    return dict(q=e.tolist(), qd=ed.tolist(), peak_torque=peak.tolist(),
                xy=(p2.end_effector(qd_ + e) - p2.end_effector(qd_)).tolist())
