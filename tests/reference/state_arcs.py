"""Independent reference for a time-optimal structure with velocity arcs: shooting on the phase
durations through hand-written numpy dynamics (tests.reference.planar_2r.make_model, or any
Model with D, H, G), scipy DOP853 at rtol 1e-13 and fsolve on the goal and the arc entries.

A phase holds a mode per joint: +-1 torque at +-Qmax, +-2 on the velocity limit +-v (qdd = 0, the
torque whatever the dynamics need). Written apart from pipeline.optimal.arcs: it shares only the
mode codes, which are what the answer names."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve


def phase_rhs(model, modes_row, limits):
    """x' of one phase: joints at +-Qmax get that torque, the others qdd = 0."""
    n = model.n
    B = np.where(np.abs(np.asarray(modes_row)) == 1)[0]
    lim = np.asarray(limits, float)

    def f(t, x):
        q, qd = x[:n], x[n:]
        D, b = model.D(q), model.H(q, qd) + model.G(q)
        qdd = np.zeros(n)
        if len(B):
            qdd[B] = np.linalg.solve(D[np.ix_(B, B)], np.sign(np.asarray(modes_row)[B]) * lim[B] - b[B])
        return np.r_[qd, qdd]

    return f


def solve_durations(model, modes, limits, vel, x0, xf, guess):
    """Durations that reach xf and enter every velocity arc at its limit (square system):
    returns (durations, max residual)."""
    modes, vel, n = np.asarray(modes), np.asarray(vel, float), model.n
    entries = [(j, i) for j in range(1, len(modes)) for i in range(n)
               if abs(modes[j, i]) == 2 and modes[j, i] != modes[j - 1, i]]
    if len(modes) != 2 * n + len(entries):
        raise ValueError("not a square structure")

    def conditions(tau):
        x, out = np.asarray(x0, float).copy(), []
        for j, tj in enumerate(tau):
            out += [x[n + i] - np.sign(modes[j, i]) * vel[i] for jj, i in entries if jj == j]
            x = solve_ivp(phase_rhs(model, modes[j], limits), (0, tj), x, method="DOP853",
                          rtol=1e-13, atol=1e-13).y[:, -1]
        return np.r_[x - np.asarray(xf, float), out]

    tau = fsolve(conditions, np.asarray(guess, float), xtol=1e-13)
    return tau, float(np.max(np.abs(conditions(tau))))
