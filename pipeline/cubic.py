"""The shortest cubic rest-to-rest motion within the torque limits (what bang-bang buys).

Path q(s) = q0 + (qf - q0)(3 s^2 - 2 s^3), s = t/T. Its torques come from inverse dynamics
(15.33); the required peak max_s |Q_i(s; T)| / Qmax_i falls as T grows, and the shortest
admissible T is where it equals 1 (bracketed, then brentq on a peak found by dense sampling plus
a zoomed rescan around the sampled maximum).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from pipeline.errors import SolverError


def cubic_states(q0, qf, T, s):
    """(q, qd, qdd) at normalised times s, shapes (len(s), n)."""
    s = np.atleast_1d(s)[:, None]
    dq = (np.asarray(qf) - np.asarray(q0))[None, :]
    return (q0 + dq * (3 * s**2 - 2 * s**3), dq * (6 * s - 6 * s**2) / T, dq * (6 - 12 * s) / T**2)


def peak_ratio(robot, q0, qf, limits, T, samples=801, zooms=3) -> float:
    """max over s and joints of |Q_i| / Qmax_i along the cubic of duration T: a vectorised
    scan, then ``zooms`` rescans of the cell around the maximum (each 400x finer)."""
    idf = robot.fn.id.map(samples)
    lo, hi, best = 0.0, 1.0, 0.0
    for _ in range(zooms + 1):
        s = np.linspace(lo, hi, samples)
        q, qd, qdd = cubic_states(q0, qf, T, s)
        R = np.abs(np.array(idf(q.T, qd.T, qdd.T))) / np.asarray(limits)[:, None]
        i, k = np.unravel_index(np.argmax(R), R.shape)
        best = max(best, float(R[i, k]))
        h = s[1] - s[0]
        lo, hi = max(s[k] - h, 0.0), min(s[k] + h, 1.0)
    return best


def cubic_min_time(robot, q0, qf, limits, T_hint: float) -> float:
    """Shortest T of the cubic with peak |Q_i| <= Qmax_i. Raises SolverError if none is found."""
    limits = np.asarray(limits, float)
    f = lambda T: peak_ratio(robot, q0, qf, limits, T) - 1.0  # noqa: E731
    lo = hi = T_hint
    for _ in range(60):
        if f(hi) <= 0:
            break
        lo, hi = hi, 2 * hi
    else:
        raise SolverError("no cubic duration within the torque limits")
    while f(lo) <= 0 and lo > 1e-9:
        hi, lo = lo, lo / 2
    return float(brentq(f, lo, hi, xtol=1e-14, rtol=1e-13))
