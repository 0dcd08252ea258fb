"""The shortest cubic rest-to-rest motion within the torque limits (what bang-bang buys).

Path q(s) = q0 + (qf - q0)(3 s^2 - 2 s^3), s = t/T. Along it qd = q'(s)/T and qdd = q''(s)/T^2,
and for rigid-body dynamics H is quadratic in qd, so the torque of (15.33) splits as

    Q_i(s; T) = A_i(s) / T^2 + G_i(q(s)),   A_i(s) = Q_i(s; T=1) - G_i(q(s)).

|Q_i| <= Qmax_i for all s then reads, with u = 1/T^2,  u |A_i(s)| <= Qmax_i - sign(A_i) G_i(s),
so the shortest admissible duration is closed form up to a 1-D minimisation over s:

    T_min = 1 / sqrt( min over s, i of (Qmax_i - sign(A_i(s)) G_i(s)) / |A_i(s)| ).

A model with viscous damping breaks the 1/T^2 scaling; it is detected (Q(s; 2) against the
scaling) and handled by bisection on the peak ratio instead.
"""

from __future__ import annotations

import numpy as np

from pipeline.spec.faults import SolverError
from pipeline.util.numerics import zoom_argmax


def cubic_states(q0, qf, T, s):
    """(q, qd, qdd) at normalised times s, shapes (len(s), n)."""
    s = np.atleast_1d(s)[:, None]
    dq = (np.asarray(qf) - np.asarray(q0))[None, :]
    return (q0 + dq * (3 * s**2 - 2 * s**3), dq * (6 * s - 6 * s**2) / T, dq * (6 - 12 * s) / T**2)


def cubic_dense(q0, qf, T):
    """``dense(t, piece) -> (q, qd, qdd)`` of the cubic of duration T (one piece); its
    ``dense.many(ts, piece)`` gives the same for an array of times, shapes (len(ts), n)."""
    def dense(t, piece=0):
        q, qd, qdd = cubic_states(q0, qf, T, [min(max(t / T, 0.0), 1.0)])
        return q[0], qd[0], qdd[0]

    dense.many = lambda ts, piece=0: cubic_states(q0, qf, T, np.clip(np.asarray(ts) / T, 0.0, 1.0))
    return dense


def _torques(robot, q0, qf, T, s):
    q, qd, qdd = cubic_states(q0, qf, T, s)
    Q = np.array(robot.mapped("id", len(s))(q.T, qd.T, qdd.T))
    G = np.array(robot.mapped("G", len(s))(q.T))
    return Q, G  # (n, len(s)) each


def peak_ratio(robot, q0, qf, limits, T) -> float:
    """max over s and joints of |Q_i| / Qmax_i along the cubic of duration T."""
    lim = np.asarray(limits, float)[:, None]
    return zoom_argmax(lambda s: np.max(np.abs(_torques(robot, q0, qf, T, s)[0]) / lim, axis=0), 0.0, 1.0)[1]


def cubic_min_time(robot, q0, qf, limits, T_hint: float) -> float:
    """Shortest T of the cubic with peak |Q_i| <= Qmax_i. Raises SolverError if none exists."""
    lim = np.asarray(limits, float)[:, None]
    s = np.linspace(0, 1, 801)
    Q1, G = _torques(robot, q0, qf, 1.0, s)
    Q2, _ = _torques(robot, q0, qf, 2.0, s)
    if np.any(np.abs(G) > lim * (1 + 1e-12)):
        raise SolverError("the path passes where gravity alone exceeds a torque limit: no duration works")
    if np.allclose(Q2 - G, (Q1 - G) / 4, rtol=1e-10, atol=1e-12 * np.max(np.abs(Q1 - G))):
        def neg_u(ss):  # -(admissible 1/T^2) at each s, worst joint
            Qs, Gs = _torques(robot, q0, qf, 1.0, ss)
            A = Qs - Gs
            with np.errstate(divide="ignore", invalid="ignore"):
                u = np.where(np.abs(A) > 0, (lim - np.sign(A) * Gs) / np.abs(A), np.inf)
            return -np.min(u, axis=0)

        _, m = zoom_argmax(neg_u, 0.0, 1.0)
        if not np.isfinite(m) or m >= 0:
            raise SolverError("no cubic duration within the torque limits")
        return float(1.0 / np.sqrt(-m))
    # damping present: bisection on the (monotone in practice) peak ratio
    lo = hi = T_hint
    for _ in range(60):
        if peak_ratio(robot, q0, qf, limits, hi) <= 1:
            break
        lo, hi = hi, 2 * hi
    else:
        raise SolverError("no cubic duration within the torque limits")
    while peak_ratio(robot, q0, qf, limits, lo) <= 1 and lo > 1e-9:
        hi, lo = lo, lo / 2
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if peak_ratio(robot, q0, qf, limits, mid) > 1 else (lo, mid)
        if hi - lo <= 1e-14 * hi:
            break
    return float(hi)
