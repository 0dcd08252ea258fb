"""Reference solution of exercise 7: time-optimal control of a mass-spring.

Model (Lagrange): T = 1/2 m x'^2, V = 1/2 k x^2  =>  m x'' + k x = f.
Data: m = 1 kg, k = 1 N/m, |f| <= 1 N, rest-to-rest x: 0 -> 0.5 m; perturbed plant k = 1.1.

Closed form by the phase plane.  With w = sqrt(k/m) and a constant force f = u the motion
is ``x - u/k = A cos(w t + phi)``, i.e. in the (x, x'/w) plane a circle about (u/k, 0)
traversed clockwise at angular rate w.  The time-optimal motion (one switch, since the
total swept angle is < pi) runs on the circle about c1 = +fmax/k through the start, then
on the circle about c2 = -fmax/k through the goal; the switch point is their
intersection in the upper half plane and each time is swept angle / w.

Cross-checks: shooting on (t1, T) with DOP853 + fsolve, and (the system being linear) the
open-loop replay and the CTC closed loop in closed form with the matrix exponential.
Only numpy and scipy are used; nothing is imported from ``pipeline``.
"""
from __future__ import annotations

import functools

import numpy as np
from scipy.linalg import expm
from scipy.optimize import fsolve

from .one_link import Model, ctc_peak_torque, integrate_bang, simulate_ctc, simulate_open_loop

M = 1.0
K = 1.0
F_MAX = 1.0
X0 = 0.0
XF = 0.5
K_PLANT = 1.1


def make_model(m=M, k=K) -> Model:
    """m x'' + k x = f  as a 1-DOF ``Model`` (D = m, H = 0, G = k x)."""
    return Model(D=lambda q: np.array([[m]]) + 0 * q[0],
                 H=lambda q, qd: 0 * qd,
                 G=lambda q: np.array([k * q[0]]),
                 n=1)


@functools.lru_cache(maxsize=None)
def time_optimal_phase_plane(m=M, k=K, fmax=F_MAX, x0=X0, xf=XF):
    """Closed-form time-optimal rest-to-rest motion (geometry of phase-plane circles).

    Circles in the (x, y = x'/w) plane: C1 centre c1 = +fmax/k, radius r1 = |x0 - c1|
    (f = +fmax from rest at x0); C2 centre c2 = -fmax/k, radius r2 = |xf - c2|
    (f = -fmax to rest at xf).  Subtracting the circle equations gives the chord
    ``x_s = (c1 + c2)/2 + (r1^2 - r2^2) / (2 (c2 - c1))``, ``y_s = sqrt(r1^2 - (x_s-c1)^2)``.
    Clockwise sweep angles: on C1 from angle pi to atan2(y_s, x_s - c1), i.e.
    ``pi - atan2(y_s, x_s - c1)``; on C2 from atan2(y_s, x_s - c2) to 0.  For the data:
    t1 = arccos(11/16), T - t1 = arccos(7/8).

    Returns dict(T_star, switch_times=[t1], x_switch, v_switch).
    """
    assert xf > x0
    w = np.sqrt(k / m)
    c1, c2 = fmax / k, -fmax / k
    r1, r2 = abs(x0 - c1), abs(xf - c2)
    xs = 0.5 * (c1 + c2) + (r1 ** 2 - r2 ** 2) / (2 * (c2 - c1))
    ys = np.sqrt(r1 ** 2 - (xs - c1) ** 2)
    a1 = np.pi - np.arctan2(ys, xs - c1)
    a2 = np.arctan2(ys, xs - c2)
    t1 = a1 / w
    return dict(T_star=float(t1 + a2 / w), switch_times=[float(t1)], x_switch=float(xs),
                v_switch=float(ys * w))


@functools.lru_cache(maxsize=None)
def time_optimal_shooting(m=M, k=K, fmax=F_MAX, x0=X0, xf=XF):
    """Shooting on (t1, T): DOP853 (1e-12) piecewise, fsolve on the final state (xf, 0)."""
    model = make_model(m, k)

    def resid(p):
        t1, T = p
        x, _ = integrate_bang(model, [(0.0, t1, np.array([fmax])), (t1, T, np.array([-fmax]))],
                              [x0, 0.0])
        return x - np.array([xf, 0.0])

    a = fmax / m
    tg = np.sqrt((xf - x0) / a)
    p = fsolve(resid, [tg, 2 * tg], xtol=1e-14)
    return dict(T_star=float(p[1]), switch_times=[float(p[0])],
                residual=float(np.max(np.abs(resid(p)))))


def time_optimal():
    """Exercise 7 answer (closed form, ``time_optimal_phase_plane``)."""
    r = time_optimal_phase_plane()
    return dict(T_star=r["T_star"], switch_times=list(r["switch_times"]))


def nominal_segments():
    r = time_optimal()
    t1, T = r["switch_times"][0], r["T_star"]
    return [(0.0, t1, np.array([F_MAX])), (t1, T, np.array([-F_MAX]))]


@functools.lru_cache(maxsize=None)
def open_loop_final_errors(k_plant=K_PLANT):
    """Open-loop replay of the optimal force on m x'' + k_plant x = f (DOP853, piecewise).

    Errors = actual - goal (xf, 0) at t = T_star.  Returns dict(q=[e], qd=[e']).
    """
    x = simulate_open_loop(make_model(k=k_plant), nominal_segments(), [X0, 0.0])
    return dict(q=[float(x[0] - XF)], qd=[float(x[1])])


def open_loop_final_errors_expm(k_plant=K_PLANT):
    """Same as ``open_loop_final_errors`` in closed form: x(t) = e^{At}(x0 - x_eq) + x_eq."""
    A = np.array([[0.0, 1.0], [-k_plant / M, 0.0]])
    x = np.array([X0, 0.0])
    for a, b, u in nominal_segments():
        xeq = np.array([u[0] / k_plant, 0.0])
        x = expm(A * (b - a)) @ (x - xeq) + xeq
    return dict(q=[float(x[0] - XF)], qd=[float(x[1])])


@functools.lru_cache(maxsize=None)
def ctc_final_errors(k_plant=K_PLANT, omega=20.0, xi=1.0):
    """Computed-torque (computed-force) control on the stiffer plant.

    Law (nominal model): ``f = m (xdd_d - kD e' - kP e) + k x``, kP = omega^2,
    kD = 2 xi omega; desired = nominal optimum integrated alongside (restart at the
    switch).  Returns dict(q=[e(T)], qd=[e'(T)], peak_torque).
    """
    sim = simulate_ctc(make_model(), make_model(k=k_plant), nominal_segments(), [X0, 0.0],
                       omega=omega, xi=xi)
    z = sim["z_T"]
    return dict(q=[float(z[2])], qd=[float(z[3])],
                peak_torque=float(ctc_peak_torque(sim, 1)[0]))


def ctc_final_errors_expm(k_plant=K_PLANT, omega=20.0, xi=1.0):
    """Closed form of ``ctc_final_errors``: the augmented closed loop is linear.

    z = [x_d, v_d, x, v];  x_d'' = (u - k x_d)/m;
    x'' = (m (x_d'' - kD (v - v_d) - kP (x - x_d)) + k x - k_plant x)/m.
    On each segment z' = A z + b u, solved exactly as z(t) = e^{At} z0 + int e^{As} ds b u
    (via the augmented-matrix exponential).
    """
    m, k = M, K
    kP, kD = omega ** 2, 2 * xi * omega
    A = np.zeros((4, 4))
    b = np.zeros(4)
    A[0, 1] = 1.0
    A[1, 0] = -k / m
    b[1] = 1.0 / m
    A[2, 3] = 1.0
    # x'' = x_d'' - kD (v - v_d) - kP (x - x_d) + (k - k_plant) x / m
    A[3, :] = A[1, :] + np.array([kP, kD, -kP, -kD]) + np.array([0, 0, (k - k_plant) / m, 0])
    b[3] = b[1]
    z = np.array([X0, 0.0, X0, 0.0])
    for a, bb, u in nominal_segments():
        Aug = np.zeros((5, 5))
        Aug[:4, :4] = A
        Aug[:4, 4] = b * u[0]
        E = expm(Aug * (bb - a))
        z = E[:4, :4] @ z + E[:4, 4]
    return dict(q=[float(z[2] - z[0])], qd=[float(z[3] - z[1])])


if __name__ == "__main__":  # pragma: no cover
    print(time_optimal_phase_plane())
    print(time_optimal_shooting())
    print(open_loop_final_errors(), open_loop_final_errors_expm())
    print(ctc_final_errors(), ctc_final_errors_expm())
