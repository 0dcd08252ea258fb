"""Reference solution of exercise 6: time-optimal control of the one-link arm.

Model (chapter eq. (15.100) with c = 0), derived here from Lagrange's equations: a point
mass ``m`` on a massless rod of length ``l``; ``theta`` is measured from the *upward*
vertical, so the height of the mass is ``y = l cos(theta)``::

    T = 1/2 m l^2 theta'^2,   V = m g l cos(theta),   L = T - V
    d/dt dL/dtheta' - dL/dtheta = Q   =>   m l^2 theta'' - m g l sin(theta) = Q.

Data: m = 1 kg, l = 1 m, g = 9.81 m/s^2, |Q| <= 120 N m, rest-to-rest
theta: +45 deg -> -45 deg; perturbed plant m = 1.01 kg.

The module also hosts a small, generic n-DOF machinery (``simulate_open_loop``,
``simulate_ctc``, ``peak_abs``) that integrates piecewise with DOP853 (rtol = atol = 1e-12),
restarting at every bang-bang switch (where the torque, hence the feed-forward
acceleration, jumps) and, for the saturated law, at every saturation entry/exit event.
``mass_spring``, ``planar_2r`` and ``planar_pr`` reuse it.

Only numpy and scipy are used; nothing is imported from ``pipeline``.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq, fsolve, minimize_scalar

RTOL = 1e-12
ATOL = 1e-12
ATOL_ERR = 1e-15  # absolute tolerance on the tracking-error states of ``simulate_ctc``
METHOD = "DOP853"

# --------------------------------------------------------------------------------------
# exercise data
# --------------------------------------------------------------------------------------
M = 1.0
L = 1.0
G = 9.81
Q_MAX = 120.0
TH0 = np.pi / 4
THF = -np.pi / 4
M_PLANT = 1.01


# ======================================================================================
# generic n-DOF machinery
# ======================================================================================
@dataclass(frozen=True)
class Model:
    """Joint-space model  D(q) q'' + H(q, q') + G(q) = Q  (eq. (15.33)).

    ``D(q)`` returns the (n, n) mass matrix, ``H(q, qd)`` the Coriolis/centrifugal vector
    and ``G(q)`` the gravity vector.  The callables must accept complex arguments (only
    elementary functions are used) so that the costate equations can be built with a
    complex-step Jacobian.
    """

    D: Callable[[np.ndarray], np.ndarray]
    H: Callable[[np.ndarray, np.ndarray], np.ndarray]
    G: Callable[[np.ndarray], np.ndarray]
    n: int

    def qdd(self, q, qd, Q):
        """Forward dynamics q'' = D^{-1}(Q - H - G)."""
        return np.linalg.solve(self.D(q), np.asarray(Q) - self.H(q, qd) - self.G(q))

    def torque(self, q, qd, qdd):
        """Inverse dynamics Q = D q'' + H + G."""
        return self.D(q) @ qdd + self.H(q, qd) + self.G(q)

    def f(self, x, u):
        """State-space form x' = f(x, u), x = [q, q']."""
        n = self.n
        q, qd = x[:n], x[n:]
        return np.concatenate([qd, self.qdd(q, qd, u)])


def _ivp(fun, t0, t1, x0, dense=False, events=None, atol=ATOL):
    sol = solve_ivp(fun, (t0, t1), x0, method=METHOD, rtol=RTOL, atol=atol,
                    dense_output=dense, events=events)
    if sol.status == -1:
        raise RuntimeError(sol.message)
    return sol


def bang_segments(switch_times: Sequence[Sequence[float]], first_signs: Sequence[int],
                  limits: Sequence[float], T: float):
    """Piecewise-constant bang-bang torque as a list of ``(t_a, t_b, u)`` segments.

    Joint ``i`` starts at ``first_signs[i] * limits[i]`` and flips sign at each time in
    ``switch_times[i]``.  The segment boundaries are the union of all switch times.
    """
    n = len(limits)
    cuts = sorted({0.0, float(T)} | {float(t) for ts in switch_times for t in ts})
    segs = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b - a <= 0:
            continue
        mid = 0.5 * (a + b)
        u = np.array([first_signs[i] * limits[i] * (-1) ** sum(1 for t in switch_times[i] if t < mid)
                      for i in range(n)], dtype=float)
        segs.append((a, b, u))
    return segs


def integrate_bang(model: Model, segments, x0, dense=False):
    """Integrate ``model`` under the piecewise-constant torque ``segments``.

    Integration restarts at every segment boundary (the right-hand side is discontinuous
    there).  Returns the final state and, if ``dense``, the list of (a, b, sol) pieces.
    """
    x = np.asarray(x0, dtype=float)
    pieces = []
    for a, b, u in segments:
        sol = _ivp(lambda t, y, u=u: model.f(y, u), a, b, x, dense=dense)
        x = sol.y[:, -1].copy()
        pieces.append((a, b, sol))
    return x, pieces


def simulate_open_loop(plant: Model, segments, x0):
    """Replay the nominal bang-bang torques unchanged on ``plant``; final state at T."""
    x, _ = integrate_bang(plant, segments, x0)
    return x


def simulate_ctc(nominal: Model, plant: Model, segments, x0, omega=20.0, xi=1.0,
                 saturate=False, limits=None, dense=True):
    """Computed-torque control (15.34) of ``plant`` with the ``nominal`` model.

    The desired trajectory is the nominal time-optimal motion, integrated *together with*
    the plant in one augmented state ``z = [q_d, qd_d, e, e']`` (so no interpolation of
    the desired trajectory is needed, and the small tracking errors are integrated
    directly, i.e. with absolute tolerance 1e-12 on the errors themselves): inside each bang-bang segment ``qdd_d`` is the
    nominal forward dynamics under the constant nominal torque ``u_seg``; the control is::

        Q = D(q) (qdd_d - kD e' - kP e) + H(q, q') + G(q),   e = q - q_d,
        kP = omega^2,  kD = 2 xi omega        (nominal D, H, G),

    optionally clipped to ``+-limits`` per joint.  Integration restarts at every switch
    (``qdd_d`` jumps) and, when saturating, at every saturation entry/exit (event
    location on ``Q_raw_i -+ limit_i`` with directions), so the integrand is smooth on
    each piece.

    Returns dict(z_T, pieces, q_raw, applied) where ``z_T = [q_d, qd_d, e, e'](T)`` and ``pieces`` are (a, b, sol, u_seg, modes).
    """
    n = nominal.n
    kP = omega ** 2
    kD = 2.0 * xi * omega
    lim = np.full(n, np.inf) if limits is None else np.asarray(limits, dtype=float)

    def qdd_des(z, u_seg):
        return nominal.qdd(z[:n], z[n:2 * n], u_seg)

    def q_raw(z, u_seg):
        qd_, vd_, e, ed = z[:n], z[n:2 * n], z[2 * n:3 * n], z[3 * n:]
        a_ref = qdd_des(z, u_seg) - kD * ed - kP * e
        return nominal.torque(qd_ + e, vd_ + ed, a_ref)

    def applied(z, u_seg, modes):
        Q = q_raw(z, u_seg)
        for i, md in enumerate(modes):
            if md == 1:
                Q[i] = lim[i]
            elif md == -1:
                Q[i] = -lim[i]
        return Q

    def rhs(t, z, u_seg, modes):
        qd_, vd_, e, ed = z[:n], z[n:2 * n], z[2 * n:3 * n], z[3 * n:]
        Q = applied(z, u_seg, modes)
        a_d = qdd_des(z, u_seg)
        return np.concatenate([vd_, a_d, ed, plant.qdd(qd_ + e, vd_ + ed, Q) - a_d])

    def initial_modes(z, u_seg):
        if not saturate:
            return [0] * n
        Q = q_raw(z, u_seg)
        # probe the trend with one tiny explicit step of the unsaturated law
        h = 1e-7
        z2 = z + h * rhs(0.0, z, u_seg, [0] * n)
        Q2 = q_raw(z2, u_seg)
        modes = []
        for i in range(n):
            tol = 1e-9 * max(1.0, lim[i])
            if Q[i] > lim[i] + tol or (abs(Q[i] - lim[i]) <= tol and Q2[i] > Q[i]):
                modes.append(1)
            elif Q[i] < -lim[i] - tol or (abs(Q[i] + lim[i]) <= tol and Q2[i] < Q[i]):
                modes.append(-1)
            else:
                modes.append(0)
        return modes

    def make_events(u_seg, modes):
        evs, trans = [], []
        for i, md in enumerate(modes):
            if md == 0:
                e1 = (lambda t, z, i=i: q_raw(z, u_seg)[i] - lim[i])
                e1.terminal, e1.direction = True, 1.0
                e2 = (lambda t, z, i=i: q_raw(z, u_seg)[i] + lim[i])
                e2.terminal, e2.direction = True, -1.0
                evs += [e1, e2]
                trans += [(i, 1), (i, -1)]
            elif md == 1:
                e = (lambda t, z, i=i: q_raw(z, u_seg)[i] - lim[i])
                e.terminal, e.direction = True, -1.0
                evs.append(e)
                trans.append((i, 0))
            else:
                e = (lambda t, z, i=i: q_raw(z, u_seg)[i] + lim[i])
                e.terminal, e.direction = True, 1.0
                evs.append(e)
                trans.append((i, 0))
        return evs, trans

    x0 = np.asarray(x0, dtype=float)
    z = np.concatenate([x0, np.zeros_like(x0)])
    # the error states are small (1e-5 .. 1e-2): give them a tighter absolute tolerance
    atol_vec = np.concatenate([np.full(2 * n, ATOL), np.full(2 * n, ATOL_ERR)])
    pieces = []
    for a, b, u_seg in segments:
        t = a
        modes = initial_modes(z, u_seg)
        guard = 0
        while t < b:
            guard += 1
            if guard > 200:
                raise RuntimeError("too many saturation events")
            evs, trans = make_events(u_seg, modes) if saturate else (None, [])
            sol = _ivp(lambda tt, zz, u=u_seg, md=tuple(modes): rhs(tt, zz, u, md),
                       t, b, z, dense=dense, events=evs, atol=atol_vec)
            z = sol.y[:, -1].copy()
            pieces.append((t, sol.t[-1], sol, u_seg, tuple(modes)))
            if sol.status == 1:  # an event stopped the integration
                hit = [k for k, te in enumerate(sol.t_events) if len(te)]
                k = hit[0]
                i, new = trans[k]
                modes = list(modes)
                modes[i] = new
                t = float(sol.t_events[k][0])
            else:
                t = b
    return dict(z_T=z, pieces=pieces, q_raw=q_raw, applied=applied)


def peak_abs(func, pieces, n_out, n_grid=4001):
    """max_t |func(t)_i| per component over piecewise dense solutions.

    ``func(piece, t)`` evaluates the signal on ``piece`` at time t.  A fine grid locates
    the maximum, then a bounded scalar maximisation refines it; piece end points (where
    the signal may jump) are included exactly.
    """
    best = np.zeros(n_out)
    for pc in pieces:
        a, b = pc[0], pc[1]
        if b <= a:
            continue
        ts = np.linspace(a, b, n_grid)
        vals = np.array([func(pc, t) for t in ts])  # (n_grid, n_out)
        for i in range(n_out):
            v = np.abs(vals[:, i])
            k = int(np.argmax(v))
            cand = v[k]
            lo, hi = ts[max(k - 1, 0)], ts[min(k + 1, n_grid - 1)]
            if hi > lo:
                r = minimize_scalar(lambda t: -abs(func(pc, t)[i]), bounds=(lo, hi),
                                    method="bounded", options=dict(xatol=1e-13))
                cand = max(cand, -r.fun)
            best[i] = max(best[i], cand)
    return best


def ctc_peak_torque(sim, n):
    """Peak |Q_i| (applied torque) of a ``simulate_ctc`` result."""
    applied = sim["applied"]

    def func(pc, t):
        a, b, sol, u_seg, modes = pc
        return applied(sol.sol(t), u_seg, modes)

    return peak_abs(func, sim["pieces"], n)


# ======================================================================================
# exercise 6 model
# ======================================================================================
def make_model(m=M, l=L, g=G) -> Model:
    """One-link arm  m l^2 th'' - m g l sin th = Q  (Lagrange, th from upward vertical)."""
    return Model(D=lambda q: np.array([[m * l * l]]) + 0 * q[0],
                 H=lambda q, qd: 0 * qd,
                 G=lambda q: np.array([-m * g * l * np.sin(q[0])]),
                 n=1)


def _sinc(x):
    return np.sinc(x / np.pi)  # sin(x)/x, exact at 0


@functools.lru_cache(maxsize=None)
def time_optimal_energy(m=M, l=L, g=G, qmax=Q_MAX, th0=TH0, thf=THF):
    """Time-optimal rest-to-rest motion by the energy (first) integral.

    With a constant torque Q the equation of motion integrates once:
    ``(1/2) m l^2 w^2 = Q (th - th0) + m g l (cos th0 - cos th)``.  For th0 > thf the
    optimal torque is -qmax (accelerate) then +qmax (brake).  The accelerating curve
    (from rest at th0) and the braking curve (to rest at thf) meet at the switch angle
    ``th_s`` (root of E_a = E_b; here th_s = 0 by the symmetry of the data).  Times follow
    by quadrature ``t = int dth / |w|``; the 1/sqrt singularities at the rest points are
    handled with ``quad(weight='alg')`` after factoring out ``(th0-th)^(-1/2)`` (resp.
    ``(th-thf)^(-1/2)``), the remaining factor being smooth (written with half-angle
    sines so that no cancellation occurs).

    Returns dict(T_star, switch_times=[t1], theta_switch, omega_switch).
    """
    assert th0 > thf
    I = m * l * l
    mgl = m * g * l

    def E_acc(th):  # Q = -qmax from rest at th0; d = th0 - th
        d = th0 - th
        return qmax * d - 2 * mgl * np.sin(0.5 * (th + th0)) * np.sin(0.5 * d)

    def E_brk(th):  # Q = +qmax to rest at thf; d = th - thf
        d = th - thf
        return qmax * d + 2 * mgl * np.sin(0.5 * (th + thf)) * np.sin(0.5 * d)

    th_s = brentq(lambda th: E_acc(th) - E_brk(th), thf, th0, xtol=1e-15, rtol=1e-15)

    def g_acc(th):  # 1/|w| = g_acc(th) * (th0 - th)^(-1/2)
        d = th0 - th
        ed = qmax - mgl * np.sin(0.5 * (th + th0)) * _sinc(0.5 * d)
        return 1.0 / np.sqrt(2.0 * ed / I)

    def g_brk(th):
        d = th - thf
        ed = qmax + mgl * np.sin(0.5 * (th + thf)) * _sinc(0.5 * d)
        return 1.0 / np.sqrt(2.0 * ed / I)

    t1, _ = quad(g_acc, th_s, th0, weight="alg", wvar=(0.0, -0.5), epsabs=1e-15, epsrel=1e-14)
    t2, _ = quad(g_brk, thf, th_s, weight="alg", wvar=(-0.5, 0.0), epsabs=1e-15, epsrel=1e-14)
    w_s = -np.sqrt(2.0 * E_acc(th_s) / I)
    return dict(T_star=t1 + t2, switch_times=[t1], theta_switch=th_s, omega_switch=w_s)


@functools.lru_cache(maxsize=None)
def time_optimal_shooting(m=M, l=L, g=G, qmax=Q_MAX, th0=TH0, thf=THF):
    """Time-optimal motion by shooting on (t1, T).

    Unknowns: switch time t1 and final time T.  The model is integrated with DOP853
    (rtol = atol = 1e-12) under Q = -qmax on [0, t1] and Q = +qmax on [t1, T], restarting
    at t1; fsolve drives the final state to (thf, 0).  The initial guess is the
    double-integrator (gravity-free) solution.

    Returns dict(T_star, switch_times=[t1]).
    """
    model = make_model(m, l, g)
    x0 = np.array([th0, 0.0])

    def resid(p):
        t1, T = p
        segs = [(0.0, t1, np.array([-qmax])), (t1, T, np.array([qmax]))]
        x, _ = integrate_bang(model, segs, x0)
        return x - np.array([thf, 0.0])

    a = qmax / (m * l * l)
    t1g = np.sqrt((th0 - thf) / a)
    p, info, ier, msg = fsolve(resid, [t1g, 2 * t1g], xtol=1e-14, full_output=True)
    if ier != 1 and np.max(np.abs(resid(p))) > 1e-10:
        raise RuntimeError(msg)
    return dict(T_star=float(p[1]), switch_times=[float(p[0])],
                residual=float(np.max(np.abs(resid(p)))))


def time_optimal():
    """Exercise 6 time-optimal answer (energy-integral method; see ``time_optimal_energy``).

    The shooting method (``time_optimal_shooting``) is the independent cross-check; the
    self-check test asserts that they agree to 1e-9.

    Returns dict(T_star, switch_times=[t1]).
    """
    r = time_optimal_energy()
    return dict(T_star=r["T_star"], switch_times=list(r["switch_times"]))


def nominal_segments():
    """Bang-bang torque of the nominal optimum as (t_a, t_b, u) segments."""
    r = time_optimal()
    t1, T = r["switch_times"][0], r["T_star"]
    return [(0.0, t1, np.array([-Q_MAX])), (t1, T, np.array([Q_MAX]))]


@functools.lru_cache(maxsize=None)
def open_loop_final_errors(m_plant=M_PLANT):
    """Open-loop replay of the time-optimal torque on the perturbed plant (m = m_plant).

    The exact bang-bang torque (switch time from ``time_optimal``) is fed to
    ``m_plant l^2 th'' - m_plant g l sin th = Q`` from the nominal initial state, integrating
    piecewise (restart at the switch).  Errors are actual - desired at t = T_star, the
    desired final state being the goal (thf, 0).

    Returns dict(q=[e], qd=[e'], x_T).
    """
    plant = make_model(m=m_plant)
    x = simulate_open_loop(plant, nominal_segments(), [TH0, 0.0])
    return dict(q=[float(x[0] - THF)], qd=[float(x[1] - 0.0)], x_T=x.tolist())


@functools.lru_cache(maxsize=None)
def ctc_final_errors(m_plant=M_PLANT, omega=20.0, xi=1.0, saturate=False, limit=Q_MAX):
    """Computed-torque control (15.34) of the perturbed plant, tracking the nominal optimum.

    Controller model: nominal (m = 1): ``Q = m l^2 (qdd_d - kD e' - kP e) - m g l sin q`` with
    kP = omega^2, kD = 2 xi omega.  The desired trajectory q_d, qd_d, qdd_d is the exact
    nominal bang-bang motion, integrated alongside the plant (see ``simulate_ctc``;
    restart at the switch where qdd_d jumps).  With ``saturate`` the law is clipped to
    +-limit (saturation entries/exits located as events).

    Returns dict(q=[e(T)], qd=[e'(T)], peak_torque).
    """
    sim = simulate_ctc(make_model(), make_model(m=m_plant), nominal_segments(), [TH0, 0.0],
                       omega=omega, xi=xi, saturate=saturate,
                       limits=[limit] if saturate else None)
    z = sim["z_T"]
    peak = ctc_peak_torque(sim, 1)
    return dict(q=[float(z[2])], qd=[float(z[3])], peak_torque=float(peak[0]),
                desired_T=[float(z[0]), float(z[1])])


# --------------------------------------------------------------------------------------
# cubic path
# --------------------------------------------------------------------------------------
def cubic_torque(t, T, m=M, l=L, g=G, th0=TH0, thf=THF):
    """Torque along th(t) = th0 + (thf-th0)(3s^2 - 2s^3), s = t/T: Q = m l^2 th'' - m g l sin th."""
    s = t / T
    d = thf - th0
    th = th0 + d * (3 * s ** 2 - 2 * s ** 3)
    thdd = d * (6 - 12 * s) / T ** 2
    return m * l * l * thdd - m * g * l * np.sin(th)


def cubic_max_torque(T, n_grid=2001):
    """max_{t in [0,T]} |Q(t)| by a dense grid followed by a bounded refinement."""
    ss = np.linspace(0.0, 1.0, n_grid)
    v = np.abs(cubic_torque(ss * T, T))
    k = int(np.argmax(v))
    best = v[k]
    lo, hi = ss[max(k - 1, 0)], ss[min(k + 1, n_grid - 1)]
    r = minimize_scalar(lambda s: -abs(cubic_torque(s * T, T)), bounds=(lo, hi),
                        method="bounded", options=dict(xatol=1e-14))
    return max(best, -r.fun, abs(cubic_torque(0.0, T)), abs(cubic_torque(T, T)))


@functools.lru_cache(maxsize=None)
def cubic_min_time():
    """Shortest T of the cubic rest-to-rest path whose torque stays within |Q| <= 120.

    max_t |Q(t)| - 120 is decreasing in T; brentq finds its root with a dense + bounded
    maximisation inside.  (For these data the maximum sits at the end points, where both
    |th''| = 6|thf-th0|/T^2 and |sin th| are largest, giving the closed form
    ``T = sqrt(6 |thf-th0| m l^2 / (Qmax - m g l sin 45deg))``; see ``cubic_min_time_closed``.)
    """
    return float(brentq(lambda T: cubic_max_torque(T) - Q_MAX, 0.05, 5.0, xtol=1e-15, rtol=1e-15))


def cubic_min_time_closed():
    """Closed form of ``cubic_min_time`` (end-point maximum; see that docstring)."""
    return float(np.sqrt(6 * abs(THF - TH0) * M * L * L / (Q_MAX - M * G * L * np.sin(TH0))))


if __name__ == "__main__":  # pragma: no cover
    np.set_printoptions(precision=12)
    print("energy  ", time_optimal_energy())
    print("shooting", time_optimal_shooting())
    print("open loop", open_loop_final_errors())
    print("ctc", ctc_final_errors())
    print("ctc sat", ctc_final_errors(saturate=True))
    print("cubic", repr(cubic_min_time()), repr(cubic_min_time_closed()))
