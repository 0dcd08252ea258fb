"""One test per shipped problem file: every answer it produces against an independent reference.

Each problem in ``problems/`` is run once, in process (``run_cached``, nothing is written into
the tree; the one report check renders into ``tmp_path``).  Every answer key is compared with a
value that does NOT come from the pipeline:

- a closed form derived by hand (the derivation is in the comment next to it), or
- a second numerical method written here or in ``tests/reference`` (numpy / scipy / sympy /
  Pinocchio only; nothing from ``pipeline`` is imported to compute an expected value).

Every comparison carries an explicit rtol/atol and a comment saying where the expected value
comes from.  All comparisons of one problem are collected and reported together (one failing
key does not hide the others), and the test also fails if the problem produced an answer key
that no check looked at, or if a key that problems/README.md lists is missing.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, fsolve, lsq_linear, minimize_scalar

from tests.conftest import PROBLEMS, run_cached
from tests.reference import box_qp, mass_spring, one_link, planar_2r, planar_pr

PROBLEM_IDS = sorted(p.stem for p in PROBLEMS.glob("*.yaml"))
G = 9.81
DEG = math.pi / 180

# --------------------------------------------------------------------------------------------
# the answer keys problems/README.md lists per problem
# --------------------------------------------------------------------------------------------
_EX_0809 = ("T_star", "switch_times_q1", "switch_times_q2", "open_loop_final_error_q",
            "open_loop_final_error_qd", "open_loop_final_error_xy", "ctc_final_error_q",
            "ctc_final_error_qd", "ctc_final_error_xy")
REQUIRED_KEYS = {
    "exercise_01": tuple(f"{k}_{s}" for s in "abc" for k in ("roots", "x1", "xi", "omega", "class")),
    "exercise_02": ("e_ss", "e_ss_simulated"),
    "exercise_03": ("kP", "kD", "kI", "poles"),
    "exercise_04": ("jacobian", "eigenvalues", "stable"),
    "exercise_05": ("Q_sample",),
    "exercise_06": ("T_star", "switch_times", "open_loop_final_error_q", "open_loop_final_error_qd",
                    "ctc_final_error_q", "ctc_final_error_qd", "ctc_peak_torque",
                    "ctc_saturated_final_error_q", "ctc_saturated_final_error_qd", "cubic_min_time",
                    "qp_final_error_q", "qp_final_error_qd", "qp_peak_torque"),
    "exercise_07": ("T_star", "switch_times", "open_loop_final_error_q", "open_loop_final_error_qd",
                    "ctc_final_error_q", "ctc_final_error_qd"),
    "exercise_08": _EX_0809 + ("qp_final_error_q", "qp_final_error_qd", "qp_final_error_xy", "qp_peak_torque"),
    "exercise_09": _EX_0809,
    "exercise_10": ("answer", "open_loop_torque_tracking_error_q"),
}


# --------------------------------------------------------------------------------------------
# soft-assert collector
# --------------------------------------------------------------------------------------------
class Answers:
    """Compares answers with references; collects failures; remembers which keys were checked."""

    def __init__(self, problem_id: str, answers: dict):
        self.pid, self.a, self.checked, self.failures = problem_id, dict(answers), set(), []

    def _get(self, key):
        self.checked.add(key)
        if key not in self.a:
            self.failures.append(f"{key}: missing from the answers")
            return None
        return self.a[key]

    def close(self, key, expected, *, rtol, atol, src):
        """|got - expected| <= atol + rtol |expected| elementwise (numpy.isclose semantics)."""
        got = self._get(key)
        if got is None:
            return
        g, e = np.asarray(got, float), np.asarray(expected, float)
        if g.shape != e.shape:
            self.failures.append(f"{key}: shape {g.shape} != expected {e.shape} ({src})")
        elif not np.all(np.isclose(g, e, rtol=rtol, atol=atol)):
            rel = np.max(np.abs(g - e) / np.maximum(np.abs(e), 1e-300))
            self.failures.append(f"{key}: got {g.tolist()}, expected {e.tolist()} [{src}] "
                                 f"(rtol={rtol:g}, atol={atol:g}; max rel dev {rel:.2e})")

    def roots(self, key, expected, *, atol, src):
        """A list of [re, im] pairs equal, as a multiset, to the complex numbers ``expected``."""
        got = self._get(key)
        if got is None:
            return
        g = np.asarray(got, float)
        if g.ndim != 2 or g.shape[1] != 2 or len(g) != len(expected):
            self.failures.append(f"{key}: not {len(expected)} [re, im] pairs: {got}")
            return
        gs = [complex(r, i) for r, i in g]
        es = [complex(z) for z in expected]
        pool, ok = list(gs), True
        for z in es:  # match each expected root with the nearest unused answer root
            j = int(np.argmin([abs(z - w) for w in pool]))
            ok &= abs(z - pool.pop(j)) <= atol
        if not ok:
            self.failures.append(f"{key}: got {gs}, expected {es} [{src}] (atol={atol:g})")

    def equal(self, key, expected, *, src):
        got = self._get(key)
        if got is None:
            return
        if got != expected or type(got) is not type(expected):
            self.failures.append(f"{key}: got {got!r}, expected {expected!r} [{src}]")

    def that(self, key, ok: bool, msg: str):
        """A property of an answer that has no single expected value (e.g. non-empty list)."""
        if self._get(key) is not None and not ok:
            self.failures.append(f"{key}: {msg} (got {self.a[key]!r})")

    def fact(self, ok: bool, msg: str):
        """A check on something other than an answer key (report content, stage summary)."""
        if not ok:
            self.failures.append(msg)

    def finish(self):
        required = REQUIRED_KEYS.get(self.pid, ())
        missing = [k for k in required if k not in self.a]
        unchecked = sorted(set(self.a) - self.checked)
        msgs = list(self.failures)
        if missing:
            msgs.insert(0, f"keys listed in problems/README.md missing: {missing}")
        if unchecked:
            msgs.append(f"answer keys produced but not checked by this test: {unchecked}")
        if msgs:
            pytest.fail(f"{self.pid}: {len(msgs)} problem(s)\n  " + "\n  ".join(msgs), pytrace=False)


# --------------------------------------------------------------------------------------------
# independent helpers (hand derivations, numpy/scipy only)
# --------------------------------------------------------------------------------------------
def free_response(m, c, k, x0, v0, t):
    """Hand-derived x(t) of m x'' + c x' + k x = 0, x(0) = x0, x'(0) = v0.

    a = c/(2m), d = a^2 - k/m.  d < 0: x = e^{-at}(x0 cos bt + (v0 + a x0)/b sin bt), b = sqrt(-d)
    (x'(0) = -a x0 + b R = v0).  d = 0: x = (x0 + (v0 + a x0) t) e^{-at}.  d > 0: l1,2 = -a +/- sqrt(d),
    x = A e^{l1 t} + B e^{l2 t} with A + B = x0, l1 A + l2 B = v0 -> A = (v0 - l2 x0)/(l1 - l2).
    """
    a, d = c / (2 * m), (c / (2 * m)) ** 2 - k / m
    if abs(d) < 1e-14 * max(1.0, a * a):
        return (x0 + (v0 + a * x0) * t) * np.exp(-a * t)
    if d < 0:
        b = math.sqrt(-d)
        return np.exp(-a * t) * (x0 * np.cos(b * t) + (v0 + a * x0) / b * np.sin(b * t))
    l1, l2 = -a + math.sqrt(d), -a - math.sqrt(d)
    A = (v0 - l2 * x0) / (l1 - l2)
    return A * np.exp(l1 * t) + (x0 - A) * np.exp(l2 * t)


def second_order_facts(m, c, k):
    """Roots of m l^2 + c l + k = 0 (quadratic formula), omega_n = sqrt(k/m), xi = c/(2 sqrt(k m)),
    class by xi (< 1 under, = 1 critical, > 1 over) -- (15.16), (15.22)-(15.23)."""
    disc = complex(c * c - 4 * m * k)
    r = [(-c + disc ** 0.5) / (2 * m), (-c - disc ** 0.5) / (2 * m)]
    xi = c / (2 * math.sqrt(k * m))
    cls = "critically-damped" if abs(xi - 1) < 1e-12 else ("under-damped" if xi < 1 else "over-damped")
    return r, math.sqrt(k / m), xi, cls


def check_second_order(A, label, m, c, k, x0, v0, t_eval, src):
    s = f"_{label}" if label else ""
    r, wn, xi, cls = second_order_facts(m, c, k)
    A.roots(f"roots{s}", r, atol=1e-12, src=f"quadratic formula, {src}")  # round-off only
    A.close(f"x{t_eval:g}{s}", free_response(m, c, k, x0, v0, t_eval), rtol=1e-12, atol=1e-15,
            src=f"hand-derived free response, {src}")  # both closed forms: round-off only
    A.close(f"omega{s}", wn, rtol=1e-14, atol=0, src="sqrt(k/m)")
    A.close(f"xi{s}", xi, rtol=1e-14, atol=0, src="c / (2 sqrt(k m))")
    A.equal(f"class{s}", cls, src="damping class from xi")


def peak_abs(fun, t0, t1, n=4001):
    """max over [t0, t1] of |fun(t)_i| per component: dense grid, then a bounded refinement
    around the grid maximum (end points included exactly)."""
    ts = np.linspace(t0, t1, n)
    vals = np.abs(np.array([np.atleast_1d(fun(t)) for t in ts]))
    best = vals.max(axis=0)
    for i in range(vals.shape[1]):
        j = int(np.argmax(vals[:, i]))
        lo, hi = ts[max(j - 1, 0)], ts[min(j + 1, n - 1)]
        r = minimize_scalar(lambda t: -abs(np.atleast_1d(fun(t))[i]), bounds=(lo, hi), method="bounded",
                            options=dict(xatol=1e-13))
        best[i] = max(best[i], -r.fun)
    return best


def ivp(rhs, t0, t1, y0, **kw):
    sol = solve_ivp(rhs, (t0, t1), y0, method="DOP853", rtol=1e-12, atol=1e-13, dense_output=True, **kw)
    assert sol.status == 0, sol.message
    return sol


# 2R arm with massive links (Example 394 corrected; point masses: r = l, I = 0).  Lagrange with
# centres p1 = r1 (c1, s1), p2 = l1 (c1, s1) + r2 (c12, s12) and link rotations th1, th1 + th2:
#   T = 1/2 (m1 r1^2 + I1) w1^2 + 1/2 m2 |p2'|^2 + 1/2 I2 (w1 + w2)^2,
#   |p2'|^2 = l1^2 w1^2 + r2^2 (w1 + w2)^2 + 2 l1 r2 c2 w1 (w1 + w2)
#   D11 = m1 r1^2 + I1 + m2 (l1^2 + 2 l1 r2 c2 + r2^2) + I2,  D12 = m2 (l1 r2 c2 + r2^2) + I2,
#   D22 = m2 r2^2 + I2;  with h = m2 l1 r2 s2 (Christoffel symbols of D, only dD/dth2 != 0):
#   H1 = -h (2 w1 w2 + w2^2),  H2 = h w1^2
#   V = m1 g r1 s1 + m2 g (l1 s1 + r2 s12):  G1 = (m1 r1 + m2 l1) g c1 + m2 r2 g c12,  G2 = m2 r2 g c12
# (checked against Pinocchio's rnea in the exercise_05 test).
EX394 = dict(m1=1.0, m2=1.0, l1=1.0, l2=1.0, r1=0.5, r2=0.5, I1=1 / 12, I2=1 / 12, g=G)
EX08 = dict(m1=1.0, m2=1.0, l1=1.0, l2=1.0, r1=1.0, r2=1.0, I1=0.0, I2=0.0, g=G)


def r2_D(q, p):
    c2 = np.cos(q[1])
    d11 = p["m1"] * p["r1"] ** 2 + p["I1"] + p["m2"] * (p["l1"] ** 2 + 2 * p["l1"] * p["r2"] * c2
                                                        + p["r2"] ** 2) + p["I2"]
    d12 = p["m2"] * (p["l1"] * p["r2"] * c2 + p["r2"] ** 2) + p["I2"]
    d22 = p["m2"] * p["r2"] ** 2 + p["I2"]
    return np.array([[d11, d12], [d12, d22]])


def r2_H(q, qd, p):
    h = p["m2"] * p["l1"] * p["r2"] * np.sin(q[1])
    return np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])


def r2_G(q, p):
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return p["g"] * np.array([(p["m1"] * p["r1"] + p["m2"] * p["l1"]) * c1 + p["m2"] * p["r2"] * c12,
                              p["m2"] * p["r2"] * c12])


def r2_ee(q, p):
    return np.array([p["l1"] * np.cos(q[0]) + p["l2"] * np.cos(q[0] + q[1]),
                     p["l1"] * np.sin(q[0]) + p["l2"] * np.sin(q[0] + q[1])])


def pr_torque(q, qd, qdd, m1=1.0, m2=1.0, l2=1.0, g=G):
    """PR arm (Lagrange, as derived in tests/reference/planar_pr.py; vectorised over columns):
    F1 = (m1+m2) d'' - m2 l2 s2 th2'' - m2 l2 c2 th2'^2,  Q2 = -m2 l2 s2 d'' + m2 l2^2 th2'' + m2 g l2 c2."""
    s2, c2 = np.sin(q[1]), np.cos(q[1])
    return np.array([(m1 + m2) * qdd[0] - m2 * l2 * s2 * qdd[1] - m2 * l2 * c2 * qd[1] ** 2,
                     -m2 * l2 * s2 * qdd[0] + m2 * l2 ** 2 * qdd[1] + m2 * g * l2 * c2])


def r2_torque_vec(q, qd, qdd, p):
    """Q = D qdd + H + G of the hand 2R model, vectorised over columns."""
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    d11 = p["m1"] * p["r1"] ** 2 + p["I1"] + p["m2"] * (p["l1"] ** 2 + 2 * p["l1"] * p["r2"] * c2
                                                        + p["r2"] ** 2) + p["I2"]
    d12 = p["m2"] * (p["l1"] * p["r2"] * c2 + p["r2"] ** 2) + p["I2"]
    d22 = p["m2"] * p["r2"] ** 2 + p["I2"]
    h = p["m2"] * p["l1"] * p["r2"] * s2
    Gv = r2_G(q, p)
    return np.array([d11 * qdd[0] + d12 * qdd[1] - h * (2 * qd[0] * qd[1] + qd[1] ** 2) + Gv[0],
                     d12 * qdd[0] + d22 * qdd[1] + h * qd[0] ** 2 + Gv[1]])


def cubic(q0, qf, T, t):
    """q0 + (qf - q0)(3 s^2 - 2 s^3), s = t/T, and its first two time derivatives; shapes (n, N)."""
    q0, qf = np.asarray(q0, float)[:, None], np.asarray(qf, float)[:, None]
    s, d = np.asarray(t, float)[None, :] / T, qf - q0
    return q0 + d * (3 * s ** 2 - 2 * s ** 3), d * (6 * s - 6 * s ** 2) / T, d * (6 - 12 * s) / T ** 2


def cubic_min_time(torque, q0, qf, limits, bracket=(0.05, 5.0)):
    """Shortest T with max_t |Q_i(t)| <= limit_i on the cubic, by brentq on the peak ratio - 1.
    Q = A(s)/T^2 + G(q(s)), so the peak decreases with T on the bracket used here."""
    s = np.linspace(0.0, 1.0, 4001)

    def ratio(T):
        q, qd, qdd = cubic(q0, qf, T, s * T)
        Q = np.abs(torque(q, qd, qdd)) / np.asarray(limits, float)[:, None]
        best = Q.max()
        i, j = np.unravel_index(np.argmax(Q), Q.shape)
        lo, hi = s[max(j - 1, 0)], s[min(j + 1, len(s) - 1)]

        def f(ss):
            qq, qqd, qqdd = cubic(q0, qf, T, np.array([ss * T]))
            return -abs(torque(qq, qqd, qqdd)[i, 0]) / limits[i]

        r = minimize_scalar(f, bounds=(lo, hi), method="bounded", options=dict(xatol=1e-15))
        return max(best, -r.fun) - 1.0

    return brentq(ratio, *bracket, xtol=1e-15, rtol=1e-15)


# --------------------------------------------------------------------------------------------
# exercises
# --------------------------------------------------------------------------------------------
def check_exercise_01(A, run, tmp_path):
    e = math.e
    # (a) l^2 + 2 l + 5 = 0 -> l = -1 +/- 2i;  x = e^{-t}(cos 2t + 1/2 sin 2t) (x'(0) = -1 + 2 B = 0)
    A.roots("roots_a", [-1 + 2j, -1 - 2j], atol=1e-12, src="hand: -1 +/- 2i")
    A.close("x1_a", (math.cos(2) + 0.5 * math.sin(2)) / e, rtol=1e-12, atol=1e-15,
            src="hand: e^-1 (cos 2 + 0.5 sin 2)")
    A.close("omega_a", math.sqrt(5), rtol=1e-14, atol=0, src="hand: sqrt 5")
    A.close("xi_a", 1 / math.sqrt(5), rtol=1e-14, atol=0, src="hand: 2 / (2 sqrt 5)")
    A.equal("class_a", "under-damped", src="xi < 1")
    # (b) (l + 1)^2 = 0;  x = (1 + t) e^{-t} (x'(0) = B - 1 = 0)  ->  x(1) = 2/e
    A.roots("roots_b", [-1, -1], atol=1e-7, src="hand: double root -1")  # double root: sqrt(eps)
    A.close("x1_b", 2 / e, rtol=1e-12, atol=1e-15, src="hand: 2/e")
    A.close("omega_b", 1.0, rtol=1e-14, atol=0, src="hand")
    A.close("xi_b", 1.0, rtol=1e-14, atol=0, src="hand")
    A.equal("class_b", "critically-damped", src="xi = 1")
    # (c) l^2 + 4 l + 1 = 0 -> l = -2 +/- sqrt 3;  A + B = 1, l1 A + l2 B = 0 -> A = -l2 / (l1 - l2)
    l1, l2 = -2 + math.sqrt(3), -2 - math.sqrt(3)
    Ac = -l2 / (l1 - l2)
    A.roots("roots_c", [l1, l2], atol=1e-12, src="hand: -2 +/- sqrt 3")
    A.close("x1_c", Ac * math.exp(l1) + (1 - Ac) * math.exp(l2), rtol=1e-12, atol=1e-15,
            src="hand: A e^l1 + B e^l2 from x(0)=1, x'(0)=0")
    A.close("omega_c", 1.0, rtol=1e-14, atol=0, src="hand")
    A.close("xi_c", 2.0, rtol=1e-14, atol=0, src="hand: 4 / 2")
    A.equal("class_c", "over-damped", src="xi > 1")


def check_exercise_02(A, run, tmp_path):
    m, c, k, kP, kD, xd = 1.0, 1.0, 4.0, 12.0, 4.0, 1.0
    # f = -kP (x - xd) - kD x'  =>  m e'' + (c + kD) e' + (k + kP) e = -k xd;  e_ss = -k xd/(k + kP)
    A.close("e_ss", -k * xd / (k + kP), rtol=1e-14, atol=0, src="hand: -4/16 = -0.25")
    A.close("error_equation_rhs", -k * xd, rtol=1e-14, atol=0, src="hand: -k xd (corrected sign)")
    # own DOP853 run of the plant under the law, from rest at x = 0, e(30 s)
    sol = solve_ivp(lambda t, y: [y[1], (-kP * (y[0] - xd) - kD * y[1] - c * y[1] - k * y[0]) / m],
                    (0, 30), [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-14)
    # both integrations at ~1e-12 tolerance; the transient (e^{-2.5 t}) is gone by t = 30 s
    A.close("e_ss_simulated", sol.y[0, -1] - xd, rtol=0, atol=1e-10, src="scipy solve_ivp in this test")


def check_exercise_03(A, run, tmp_path):
    m, c, k, xi, w, beta = 1.0, 1.0, 4.0, 0.7, 10.0, 20.0
    # m e''' + (c + kD) e'' + (k + kP) e' + kI e = 0 matched to m (l^2 + 2 xi w l + w^2)(l + beta):
    # kD = m (2 xi w + beta) - c = 33,  kP = m (w^2 + 2 xi w beta) - k = 376,  kI = m w^2 beta = 2000
    A.close("kD", m * (2 * xi * w + beta) - c, rtol=1e-12, atol=0, src="hand: 33")
    A.close("kP", m * (w**2 + 2 * xi * w * beta) - k, rtol=1e-12, atol=0, src="hand: 376")
    A.close("kI", m * w**2 * beta, rtol=1e-12, atol=0, src="hand: 2000")
    poles = np.roots([m, c + 33.0, k + 376.0, 2000.0])  # the closed-loop polynomial written here
    # ... which is (l + 20)(l^2 + 14 l + 100): -20, -7 +/- i sqrt(51)
    np.testing.assert_allclose(sorted(poles, key=lambda z: (z.real, z.imag)),
                               [-20, -7 - 1j * math.sqrt(51), -7 + 1j * math.sqrt(51)], atol=1e-9)
    A.roots("poles", poles, atol=1e-9, src="numpy.roots of m l^3 + 34 l^2 + 380 l + 2000")  # cubic roots


def check_exercise_04(A, run, tmp_path):
    # f1 = x2^2 + x1 cos x2: (cos x2, 2 x2 - x1 sin x2) = (1, 0) at 0
    # f2 = x2 + (1 + x1 + x2) x1 + x1 sin x2: (1 + 2 x1 + x2 + sin x2, 1 + x1 + x1 cos x2) = (1, 1)
    A.close("jacobian", [[1.0, 0.0], [1.0, 1.0]], rtol=0, atol=1e-14, src="hand derivatives")
    A.roots("eigenvalues", [1.0, 1.0], atol=1e-7, src="triangular matrix: diagonal 1, 1")  # double
    A.equal("stable", False, src="eigenvalues with positive real part")


def pin_2r(p):
    """2R with massive links built directly in Pinocchio: two RZ joints, link i a body with mass
    m_i, centre at (r_i, 0, 0) of its joint frame, central inertia diag(0, I_i, I_i) (a rod along
    x); joint 2 at (l1, 0, 0) of link 1; gravity along -y."""
    import pinocchio as pin

    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, -p["g"], 0.0]), np.zeros(3))
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "theta1")
    model.appendBodyToJoint(j1, pin.Inertia(p["m1"], np.array([p["r1"], 0, 0]), np.diag([0, p["I1"], p["I1"]])),
                            pin.SE3.Identity())
    j2 = model.addJoint(j1, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([p["l1"], 0, 0])), "theta2")
    model.appendBodyToJoint(j2, pin.Inertia(p["m2"], np.array([p["r2"], 0, 0]), np.diag([0, p["I2"], p["I2"]])),
                            pin.SE3.Identity())
    return pin, model, model.createData()


def check_exercise_05(A, run, tmp_path):
    import sympy as sp

    pin, model, data = pin_2r(EX394)
    q, qd = np.array([0.3, -0.5]), np.array([0.2, 0.4])
    qdd_d, e, ed, k = np.array([1.0, -1.0]), np.array([0.01, -0.02]), np.array([0.05, 0.03]), 10.0
    U = qdd_d - 2 * k * ed - k ** 2 * e  # (15.68) = (1 - 1 - 1, -1 - 0.6 + 2) = (-1, 0.4) by hand
    A.close("U_sample", [-1.0, 0.4], rtol=0, atol=1e-13, src="hand: qdd_d - 2k ed - k^2 e")
    Q_pin = pin.rnea(model, data, q, qd, U)  # D(q) U + C(q, qd) qd + G(q)  (15.67)
    A.close("Q_sample", Q_pin, rtol=1e-12, atol=1e-12, src="Pinocchio rnea(q, qd, U)")  # round-off
    # the hand-written 2R model used by Examples 394/396 below agrees with Pinocchio too
    rng = np.random.default_rng(5)
    for _ in range(3):
        qq, vv, aa = rng.normal(size=(3, 2))
        ok = np.allclose(r2_D(qq, EX394) @ aa + r2_H(qq, vv, EX394) + r2_G(qq, EX394),
                         pin.rnea(model, data, qq, vv, aa), rtol=1e-12, atol=1e-12)
        A.fact(ok, "hand-written 2R D, H, G disagree with Pinocchio (test helper broken)")
    # the report shows the expanded equations; evaluated at the sample they equal Pinocchio's Q
    from pipeline.report.write import summary_dict, write_results

    out = write_results(run, tmp_path)
    md = (out / "report.md").read_text()
    tables = run.stages["analysis"].tables
    name = next((n for n in tables if "expanded control equations" in n), None)
    A.fact(name is not None, f"no 'expanded control equations' table; tables: {list(tables)}")
    A.fact("summary.json" in {p.name for p in out.iterdir()}, "summary.json not written")
    A.fact(summary_dict(run)["answers"].keys() == run.answers.keys(), "summary answers != run answers")
    if name is not None:
        rows = tables[name][1]
        A.fact(len(rows) == 2, f"expected Q1 and Q2 rows, got {rows}")
        syms = {s: sp.Symbol(s) for s in ("m1 m2 l1 l2 r1 r2 I1 I2 g k th1 th2 w1 w2 th1dd_d th2dd_d "
                                          "e1 e2 e1d e2d").split()}
        vals = {**{syms[n]: EX394[n] for n in ("m1", "m2", "l1", "l2", "r1", "r2", "I1", "I2", "g")},
                syms["k"]: k, syms["th1"]: q[0], syms["th2"]: q[1], syms["w1"]: qd[0], syms["w2"]: qd[1],
                syms["th1dd_d"]: qdd_d[0], syms["th2dd_d"]: qdd_d[1], syms["e1"]: e[0], syms["e2"]: e[1],
                syms["e1d"]: ed[0], syms["e2d"]: ed[1]}
        for i, (joint, text) in enumerate(rows[:2]):
            A.fact(text in md, f"report.md does not show the expanded equation of {joint}")
            expr = sp.sympify(text, locals=syms)
            A.fact("k" in text and "cos(th2)" in text, f"{joint} is not expanded in k and th2: {text}")
            val = float(expr.subs(vals))
            # the printed expansion, evaluated by sympy here, vs Pinocchio: round-off only
            A.fact(abs(val - Q_pin[i]) <= 1e-10 * (1 + abs(Q_pin[i])),
                   f"expanded {joint} at the sample = {val}, Pinocchio = {Q_pin[i]}")
    # the report lists Example 394's misprints it corrects (declared under chapter.misprints)
    ids = {m.id for m in run.misprints}
    A.fact({"ex394_D11", "ex394_D22", "ex394_C12_C21"} <= ids and all(m.detected for m in run.misprints),
           f"Example 394 misprints not all listed/detected: {ids}")


def check_time_optimal_keys(A, ref_to, keys, rtol_sw, src):
    # T_star is stationary at the optimum and both solutions meet the boundary conditions to 1e-11
    A.close("T_star", ref_to["T_star"], rtol=1e-8, atol=0, src=src)
    for key, rkey in keys:
        A.close(key, ref_to[rkey], rtol=rtol_sw, atol=0, src=src)


def check_exercise_06(A, run, tmp_path):
    r = one_link.time_optimal()  # energy integral + quadrature, cross-checked by shooting (1e-9)
    check_time_optimal_keys(A, r, [("switch_times", "switch_times")], 1e-8, "tests/reference/one_link energy integral")
    ol = one_link.open_loop_final_errors(m_plant=1.01)
    # both DOP853 (pipeline rtol 1e-11, reference 1e-12) from switch times equal to 1e-14: the
    # replay errors (~1e-2) agree to ~1e-10; 1e-7 leaves margin for the pipeline's tolerance
    A.close("open_loop_final_error_q", ol["q"][0], rtol=1e-7, atol=0, src="one_link.open_loop_final_errors")
    A.close("open_loop_final_error_qd", ol["qd"][0], rtol=1e-7, atol=0, src="one_link.open_loop_final_errors")
    ct = one_link.ctc_final_errors(m_plant=1.01, omega=20.0, xi=1.0)
    # reference integrates the error states directly (atol 1e-15); the pipeline integrates absolute
    # states (atol 1e-12) and subtracts, so ~1e-12 absolute on errors of 1e-3..1e-2: rel 1e-6
    A.close("ctc_final_error_q", ct["q"][0], rtol=1e-6, atol=0, src="one_link.ctc_final_errors")
    A.close("ctc_final_error_qd", ct["qd"][0], rtol=1e-6, atol=0, src="one_link.ctc_final_errors")
    # true max over [0, T] (grid + bounded refinement) vs the pipeline's: rel 1e-6 asked for
    A.close("ctc_peak_torque", ct["peak_torque"], rtol=1e-6, atol=0, src="one_link ctc peak (refined max)")
    # modified PD (15.97) with m l^2 = 1, C = 0 is term by term the CTC law (15.34)
    A.close("modified_pd_final_error_q", ct["q"][0], rtol=1e-6, atol=0, src="= CTC reference (D = 1)")
    A.close("modified_pd_final_error_qd", ct["qd"][0], rtol=1e-6, atol=0, src="= CTC reference (D = 1)")
    A.close("modified_pd_peak_torque", ct["peak_torque"], rtol=1e-6, atol=0, src="= CTC reference (D = 1)")
    sat = one_link.ctc_final_errors(m_plant=1.01, omega=20.0, xi=1.0, saturate=True, limit=120.0)
    # the clipped law is only Lipschitz (events located in the reference, not in the pipeline): 1e-6
    A.close("ctc_saturated_final_error_q", sat["q"][0], rtol=1e-6, atol=0, src="one_link saturated CTC")
    A.close("ctc_saturated_final_error_qd", sat["qd"][0], rtol=1e-6, atol=0, src="one_link saturated CTC")
    A.close("ctc_saturated_peak_torque", 120.0, rtol=1e-12, atol=0, src="clipped at |Q| <= 120, reached")
    # law qp, 1 DOF: the minimiser of (Q - Q_ctc)^2 / D on an interval is the clipped Q_ctc (any D > 0),
    # so the reference is the saturated CTC above, same tolerance
    A.close("qp_final_error_q", sat["q"][0], rtol=1e-6, atol=0, src="one_link saturated CTC (1-D QP = clip)")
    A.close("qp_final_error_qd", sat["qd"][0], rtol=1e-6, atol=0, src="one_link saturated CTC (1-D QP = clip)")
    A.close("qp_peak_torque", 120.0, rtol=1e-12, atol=0, src="bounded by |Q| <= 120, reached")
    A.close("cubic_min_time", one_link.cubic_min_time(), rtol=1e-9, atol=0, src="one_link brentq on the cubic")
    # closed form of the same (end-point maximum): sqrt(6 |dth| m l^2 / (Qmax - m g l sin 45 deg))
    A.close("cubic_min_time", math.sqrt(6 * (math.pi / 2) / (120 - G * math.sin(math.pi / 4))),
            rtol=1e-9, atol=0, src="hand closed form")
    # PID (15.91) sign-corrected, Q = Q_c(t) - kD ed - kP e - kI int e, Q_c = the bang-bang torques:
    # own DOP853 run with the nominal optimum integrated alongside (restart at the switch)
    kP, kD, kI, mp = 400.0, 40.0, 1000.0, 1.01
    y = np.array([one_link.TH0, 0.0, one_link.TH0, 0.0, 0.0])
    sols = []
    for a, b, u in one_link.nominal_segments():
        def Qpid(y, u=u[0]):
            return u - kD * (y[3] - y[1]) - kP * (y[2] - y[0]) - kI * y[4]

        def rhs(t, y, u=u[0], Qpid=Qpid):
            thdd_d = (u + G * math.sin(y[0])) / 1.0  # nominal m l^2 th'' - m g l sin th = u
            thdd = (Qpid(y) + mp * G * math.sin(y[2])) / mp  # plant m = 1.01
            return [y[1], thdd_d, y[3], thdd, y[2] - y[0]]

        sol = ivp(rhs, a, b, y)
        sols.append((a, b, sol, Qpid))
        y = sol.y[:, -1]
    A.close("pid_final_error_q", y[2] - y[0], rtol=1e-6, atol=0, src="scipy PID run in this test")
    A.close("pid_final_error_qd", y[3] - y[1], rtol=1e-6, atol=0, src="scipy PID run in this test")
    peak = max(peak_abs(lambda t, s=s, f=f: f(s.sol(t)), a, b)[0] for a, b, s, f in sols)
    A.close("pid_peak_torque", peak, rtol=1e-6, atol=0, src="scipy PID run in this test (refined max)")


def check_exercise_07(A, run, tmp_path):
    r = mass_spring.time_optimal_phase_plane()  # phase-plane circles: t1 = acos(11/16), T = t1 + acos(7/8)
    A.close("T_star", math.acos(11 / 16) + math.acos(7 / 8), rtol=1e-12, atol=0, src="hand phase-plane closed form")
    A.close("switch_times", [math.acos(11 / 16)], rtol=1e-8, atol=0, src="hand phase-plane closed form")
    A.close("T_star", r["T_star"], rtol=1e-12, atol=0, src="mass_spring.time_optimal_phase_plane")
    ol = mass_spring.open_loop_final_errors_expm()  # matrix exponential, the system being linear
    A.close("open_loop_final_error_q", ol["q"][0], rtol=1e-7, atol=0, src="mass_spring expm replay")
    A.close("open_loop_final_error_qd", ol["qd"][0], rtol=1e-7, atol=0, src="mass_spring expm replay")
    ct = mass_spring.ctc_final_errors_expm()  # augmented-matrix exponential of the linear closed loop
    # pipeline: absolute states at atol 1e-12, errors 4e-5..1e-4 -> up to ~1e-7 relative; 1e-6
    A.close("ctc_final_error_q", ct["q"][0], rtol=1e-6, atol=0, src="mass_spring expm CTC")
    A.close("ctc_final_error_qd", ct["qd"][0], rtol=1e-6, atol=0, src="mass_spring expm CTC")
    A.close("ctc_peak_torque", mass_spring.ctc_final_errors()["peak_torque"], rtol=1e-6, atol=0,
            src="mass_spring CTC peak (refined max)")
    sim = one_link.simulate_ctc(mass_spring.make_model(), mass_spring.make_model(k=1.1),
                                mass_spring.nominal_segments(), [0.0, 0.0], saturate=True, limits=[1.0])
    A.close("ctc_saturated_final_error_q", sim["z_T"][2], rtol=1e-6, atol=0, src="reference saturated CTC (events)")
    A.close("ctc_saturated_final_error_qd", sim["z_T"][3], rtol=1e-6, atol=0, src="reference saturated CTC (events)")
    A.close("ctc_saturated_peak_torque", 1.0, rtol=1e-12, atol=0, src="clipped at |f| <= 1, reached")
    # cubic x = 0.5 (3 s^2 - 2 s^3): f = xdd + x = 3 (1 - 2 s)/T^2 + x; df/ds = -6/T^2 + 3 s (1 - s) < 0
    # for T^2 < 8 -> |f| peaks at s = 0 with 3/T^2 (s = 1: |-3/T^2 + 0.5| is smaller) -> T = sqrt 3
    A.close("cubic_min_time", math.sqrt(3.0), rtol=1e-9, atol=0, src="hand closed form")


def _check_planar(A, mod, cubic_T):
    r = mod.time_optimal()  # shooting on switching times + PMP check (tests/reference)
    check_time_optimal_keys(A, r, [("switch_times_q1", "switch_times_q1"), ("switch_times_q2", "switch_times_q2")],
                            1e-8, f"{mod.__name__}.time_optimal")
    ol = mod.open_loop_final_errors()
    # large errors (1e-2..0.6), both DOP853 <= 1e-11 from switch times equal to ~1e-9: 1e-7
    for k in ("q", "qd", "xy"):
        A.close(f"open_loop_final_error_{k}", ol[k], rtol=1e-7, atol=1e-12, src=f"{mod.__name__} open loop")
    ct = mod.ctc_final_errors()
    # CTC errors 1e-6..1: pipeline integrates absolute states (atol 1e-12): rel 1e-6, abs 1e-11
    for k in ("q", "qd", "xy"):
        A.close(f"ctc_final_error_{k}", ct[k], rtol=1e-6, atol=1e-11, src=f"{mod.__name__} CTC")
    A.close("ctc_peak_torque", ct["peak_torque"], rtol=1e-6, atol=0, src=f"{mod.__name__} CTC peak (refined max)")
    sat = mod.ctc_final_errors(saturate=True)
    for k in ("q", "qd", "xy"):
        A.close(f"ctc_saturated_final_error_{k}", sat[k], rtol=1e-6, atol=1e-11, src=f"{mod.__name__} saturated CTC")
    A.close("ctc_saturated_peak_torque", [100.0, 100.0], rtol=1e-12, atol=0, src="clipped at 100, reached")
    # own brentq on the cubic's peak torque (vectorised hand dynamics in this file)
    A.close("cubic_min_time", cubic_T(), rtol=1e-9, atol=0, src="brentq in this test")


def check_exercise_08(A, run, tmp_path):
    r = planar_2r.time_optimal()
    A.fact(r["structure"] == "Q1: +-, Q2: +-+", f"reference structure {r['structure']}")
    _check_planar(A, planar_2r, cubic_T=lambda: cubic_min_time(
        lambda q, qd, qdd: r2_torque_vec(q, qd, qdd, EX08), [0.0, 0.0], [math.pi / 2, 0.0], [100.0, 100.0]))
    qp = box_qp.planar_2r_qp_final_errors()
    # law qp: own DOP853 closed loop (rtol 1e-12) with the box QP solved by active-set enumeration
    # (tests/reference/box_qp.py); the law is only Lipschitz at active-set changes: rel 1e-6
    for k in ("q", "qd", "xy"):
        A.close(f"qp_final_error_{k}", qp[k], rtol=1e-6, atol=1e-11, src="box_qp.planar_2r_qp_final_errors")
    A.close("qp_peak_torque", [100.0, 100.0], rtol=1e-12, atol=0, src="bounded by |Q_i| <= 100, reached")


def check_exercise_08_sweep(A, run, tmp_path):
    """The single run of the swept file is exercise 8's plan, replay and CTC runs (the same
    references), without the QP law and the margin trade-off."""
    _check_planar(A, planar_2r, cubic_T=lambda: cubic_min_time(
        lambda q, qd, qdd: r2_torque_vec(q, qd, qdd, EX08), [0.0, 0.0], [math.pi / 2, 0.0], [100.0, 100.0]))


def check_exercise_09(A, run, tmp_path):
    r = planar_pr.time_optimal()
    A.fact(r["structure"] == "Q1: +-+-, Q2: +-", f"reference structure {r['structure']}")

    def cubic_T():
        T = cubic_min_time(pr_torque, [0.0, 0.0], [1.0, math.pi / 2], [100.0, 100.0])
        # at t = 0 (th2 = 0, rest): F1 = (m1 + m2) 6 d/T^2 = 12/T^2 = 100 -> T = sqrt(0.12) (hand);
        # Q2(0) = m2 l2^2 (pi/2) 6/T^2 + m2 g l2 = 88.4 < 100, so F1 binds
        A.fact(abs(T - math.sqrt(0.12)) <= 1e-9 * T, f"brentq cubic time {T} != sqrt(0.12) (test helper)")
        return T

    _check_planar(A, planar_pr, cubic_T=cubic_T)


def check_exercise_10(A, run, tmp_path):
    ol = one_link.open_loop_final_errors(m_plant=1.01)
    # exact torques, perturbed mass: the arm misses the goal by ~1.8e-2 rad >> 1e-6 -> "no"
    A.equal("answer", "no", src="open-loop error 1.75e-2 rad exceeds the 1e-6 tolerance")
    A.close("open_loop_torque_tracking_error_q", ol["q"][0], rtol=1e-7, atol=0, src="one_link open loop")
    A.close("applied_torque_error_max", 0.0, rtol=0, atol=1e-12, src="open loop applies Q_c exactly")
    r = one_link.time_optimal()
    check_time_optimal_keys(A, r, [("switch_times", "switch_times")], 1e-8, "one_link energy integral")
    A.close("open_loop_final_error_q", ol["q"][0], rtol=1e-7, atol=0, src="one_link open loop")
    A.close("open_loop_final_error_qd", ol["qd"][0], rtol=1e-7, atol=0, src="one_link open loop")


# --------------------------------------------------------------------------------------------
# examples
# --------------------------------------------------------------------------------------------
def check_example_387(A, run, tmp_path):
    m_nom, m_p, c, k, kP, kD, T = 1.0, 1.2, 1.0, 4.0, 100.0, 20.0, 2.0

    def ref(t):  # cubic x_d: 0 -> 1 in 2 s
        s = t / T
        return 3 * s ** 2 - 2 * s ** 3, (6 * s - 6 * s ** 2) / T, (6 - 12 * s) / T ** 2

    def fc(t):  # open-loop force (15.7) with the NOMINAL mass
        x, v, a = ref(t)
        return m_nom * a + c * v + k * x

    laws = {"open_loop": lambda t, y: fc(t),
            "ff_pd": lambda t, y: fc(t) - kD * (y[1] - ref(t)[1]) - kP * (y[0] - ref(t)[0]),
            "pd": lambda t, y: -kD * (y[1] - ref(t)[1]) - kP * (y[0] - ref(t)[0])}
    for name, f in laws.items():
        # own DOP853 run of 1.2 x'' + x' + 4 x = f from rest at 0; error at T = 2 s vs (1, 0)
        sol = ivp(lambda t, y, f=f: [y[1], (f(t, y) - c * y[1] - k * y[0]) / m_p], 0.0, T, [0.0, 0.0])
        A.close(f"{name}_final_error_q", sol.y[0, -1] - 1.0, rtol=1e-7, atol=1e-12, src="scipy run in this test")
        A.close(f"{name}_final_error_qd", sol.y[1, -1], rtol=1e-7, atol=1e-12, src="scipy run in this test")
        if name != "open_loop":
            A.close(f"{name}_peak_torque", peak_abs(lambda t, s=sol, f=f: f(t, s.sol(t)), 0.0, T)[0],
                    rtol=1e-6, atol=0, src="refined max of |f| on the scipy run")
    # closed loop (15.13): x'' + 21 x' + 104 x = 0 = (l + 8)(l + 13); x = (13 e^{-8t} - 8 e^{-13t})/5
    A.close("x1_closed_loop", (13 * math.exp(-8) - 8 * math.exp(-13)) / 5, rtol=1e-12, atol=0, src="hand")
    check_second_order(A, "closed_loop", 1.0, 1.0 + kD, 4.0 + kP, 1.0, 0.0, 1, "(15.13) m=1, c+kD=21, k+kP=104")


def check_example_388(A, run, tmp_path):
    for label, kP, kD in (("open", 0, 0), ("under", 12, 4), ("critical", 12, 7), ("over", 12, 20)):
        check_second_order(A, label, 1.0, 1.0 + kD, 4.0 + kP, 1.0, 0.0, 1, "(15.13)")
    A.roots("roots_open", [-0.5 + 1j * math.sqrt(15) / 2, -0.5 - 1j * math.sqrt(15) / 2], atol=1e-12,
            src="hand: -1/2 +/- i sqrt(15)/2")
    A.roots("roots_critical", [-4.0, -4.0], atol=1e-7, src="hand: (l + 4)^2")
    # the four classes, one per gain pair
    for label, cls in (("open", "under-damped"), ("under", "under-damped"), ("critical", "critically-damped"),
                       ("over", "over-damped")):
        A.equal(f"class_{label}", cls, src="xi = 0.25, 0.625, 1, 2.625")


def check_example_389(A, run, tmp_path):
    # l^2 + 6 l + 10 = 0 -> -3 +/- i; x = e^{-3t}(cos t + 3 sin t)
    A.roots("roots", [-3 + 1j, -3 - 1j], atol=1e-12, src="hand (15.27)")
    A.close("x1", math.exp(-3) * (math.cos(1) + 3 * math.sin(1)), rtol=1e-12, atol=0, src="hand")
    A.close("omega", math.sqrt(10), rtol=1e-14, atol=0, src="hand")
    A.close("xi", 3 / math.sqrt(10), rtol=1e-14, atol=0, src="hand: 6 / (2 sqrt 10)")
    A.equal("class", "under-damped", src="xi < 1")


def check_example_390(A, run, tmp_path):
    # C1 + C2 = 1, l1 C1 + l2 C2 = 0 with l1 = -3 + i, C2 = conj(C1): Re(l1 C1) = 0 -> C1 = 1/2 - 3/2 i
    A.roots("roots", [-3 + 1j, -3 - 1j], atol=1e-12, src="hand")
    A.close("C1", [0.5, -1.5], rtol=0, atol=1e-12, src="hand")
    A.close("C2", [0.5, 1.5], rtol=0, atol=1e-12, src="hand")
    A.close("A", 1.0, rtol=0, atol=1e-12, src="hand: C1 + C2")
    A.close("B", 3.0, rtol=0, atol=1e-12, src="hand: (C1 - C2) i = (-3i) i")
    A.close("A_imag", 0.0, rtol=0, atol=1e-12, src="A is real")
    A.close("B_imag", 0.0, rtol=0, atol=1e-12, src="B is real")
    A.close("real_form_max_deviation", 0.0, rtol=0, atol=1e-12, src="real form == complex form")
    t = np.linspace(0, 3, 301)  # own check that the hand real form is the response
    l1 = -3 + 1j
    xc = np.real((0.5 - 1.5j) * np.exp(l1 * t) + (0.5 + 1.5j) * np.exp(np.conj(l1) * t))
    A.fact(np.allclose(xc, np.exp(-3 * t) * (np.cos(t) + 3 * np.sin(t)), atol=1e-14), "hand real form wrong")


def check_example_391(A, run, tmp_path):
    A.that("methods", isinstance(run.answers.get("methods"), list) and len(run.answers["methods"]) >= 2
           and all(isinstance(m, str) and m for m in run.answers["methods"]), "a non-empty list of names")
    A.that("methods", any("computed torque" in m.lower() for m in run.answers.get("methods", [])),
           "lists computed torque (the method the chapter develops)")


def check_example_392(A, run, tmp_path):
    m, c, k, kP, kD, T, e0 = 1.0, 0.5, 4.0, 100.0, 10.0, 2.0, 0.1
    # e'' + 10 e' + 100 e = 0 (15.46), e(0) = 0.1, e'(0) = 0: zeta wn = 5, wd = sqrt(75)
    # e = e0 e^{-5t}(cos wd t + 5/wd sin wd t),  e' = -e0 (wn^2/wd) e^{-5t} sin wd t
    wd = math.sqrt(75.0)
    e = lambda t: e0 * np.exp(-5 * t) * (np.cos(wd * t) + 5 / wd * np.sin(wd * t))  # noqa: E731
    ed = lambda t: -e0 * 100 / wd * np.exp(-5 * t) * np.sin(wd * t)  # noqa: E731
    # pipeline integrates absolute states at atol 1e-12; values ~1e-6..1e-4
    A.close("cfc_final_error_q", e(T), rtol=1e-6, atol=1e-11, src="hand closed form of (15.46)")
    A.close("cfc_final_error_qd", ed(T), rtol=1e-6, atol=1e-11, src="hand closed form of (15.46)")

    def f(t):  # (15.44) along the closed-form motion x = x_d + e (plant = model)
        s = t / T
        xd, vd, ad = 3 * s ** 2 - 2 * s ** 3, (6 * s - 6 * s ** 2) / T, (6 - 12 * s) / T ** 2
        return m * (ad - kD * ed(t) - kP * e(t)) + c * (vd + ed(t)) + k * (xd + e(t))

    # at t = 0: 1.5 - 100 * 0.1 + 4 * 0.1 = -8.1 (hand); refined max over [0, 2]
    A.close("cfc_peak_torque", peak_abs(f, 0.0, T)[0], rtol=1e-6, atol=0, src="closed-form force, refined max")
    A.close("cfc_peak_torque", 8.1, rtol=1e-9, atol=0, src="hand: |f(0)| = |1.5 - 10 + 0.4|")
    z = [-5 + 1j * wd, -5 - 1j * wd]  # roots of l^2 + kD l + kP = 0
    A.roots("error_eigenvalues", z, atol=1e-9, src="hand: (-kD +/- sqrt(kD^2 - 4 kP))/2")
    A.roots("roots_correct", z, atol=1e-12, src="hand")
    A.roots("roots_printed_15_48", [-10 + 2j * wd, -10 - 2j * wd], atol=1e-12, src="(15.48) as printed, no 1/2")


def check_example_393(A, run, tmp_path):
    th0, thd, kP, kD = 30 * DEG, 20 * DEG, 25.0, 10.0
    # (15.52) e'' + 10 e' + 25 e = 0: critically damped, e = (A + B t) e^{-5t}, B = e'(0) + 5 A
    def crit(A0, V0, t):
        B = V0 + 5 * A0
        return (A0 + B * t) * math.exp(-5 * t), (V0 - 5 * B * t) * math.exp(-5 * t)

    th3, w3 = crit(th0, 0.0, 3.0)  # phase 1, 0-3 s: from 30 deg at rest to 0
    e6, ed6 = crit(th3 - thd, w3, 3.0)  # phase 2, 3-6 s: set point 20 deg
    # pipeline: absolute states at atol 1e-12; values ~1e-6
    A.close("pd_gravity_final_error_q", e6, rtol=1e-6, atol=1e-11, src="hand closed form, two phases")
    A.close("pd_gravity_final_error_qd", ed6, rtol=1e-6, atol=1e-11, src="hand closed form, two phases")

    def Q(t):  # (15.51)/(15.53): Q = -kD th' - kP (th - th_d) - m g l sin th along the closed form
        if t <= 3.0:
            th, w = crit(th0, 0.0, t)
            return -kD * w - kP * th - G * math.sin(th)
        e, w = crit(th3 - thd, w3, t - 3.0)
        return -kD * w - kP * e - G * math.sin(e + thd)

    A.close("pd_gravity_peak_torque", max(peak_abs(Q, 0.0, 3.0)[0], peak_abs(Q, 3.0, 6.0)[0]), rtol=1e-6,
            atol=0, src="closed-form torque, refined max")
    A.close("pd_gravity_peak_torque", kP * th0 + G * 0.5, rtol=1e-9, atol=0, src="hand: |Q(0)| = 25 pi/6 + 9.81/2")
    A.close("x3_closed_loop", th0 * 16 * math.exp(-15), rtol=1e-10, atol=0, src="hand: x0 (1 + 5 t) e^{-5t}")
    check_second_order(A, "closed_loop", 1.0, kD, kP, th0, 0.0, 3, "(15.52)")


def check_example_394(A, run, tmp_path):
    p, k, T = EX394, 10.0, 2.0
    q0, qf, e0 = np.array([0.0, 0.0]), np.array([90 * DEG, -45 * DEG]), np.array([0.05, -0.05])
    # (15.70): e'' + 2k e' + k^2 e = 0 from e0, e'(0) = 0: e = e0 (1 + k t) e^{-kt}, e' = -e0 k^2 t e^{-kt}
    e = lambda t: e0 * (1 + k * t) * math.exp(-k * t)  # noqa: E731
    ed = lambda t: -e0 * k ** 2 * t * math.exp(-k * t)  # noqa: E731
    # values ~2e-9 / 2e-8; pipeline absolute states at atol 1e-12 -> atol 1e-11
    A.close("law_15_67_final_error_q", e(T), rtol=1e-6, atol=1e-11, src="hand closed form")
    A.close("law_15_67_final_error_qd", ed(T), rtol=1e-6, atol=1e-11, src="hand closed form")
    A.close("law_15_67_final_error_xy", r2_ee(qf + e(T), p) - r2_ee(qf, p), rtol=1e-6, atol=1e-11,
            src="hand end-effector formula")

    def Q(t):  # (15.67) along the exact closed-loop motion q = q_d + e (plant = model)
        qd_, vd_, ad_ = (v[:, 0] for v in cubic(q0, qf, T, np.array([t])))
        q, v = qd_ + e(t), vd_ + ed(t)
        U = ad_ - 2 * k * ed(t) - k ** 2 * e(t)
        return r2_D(q, p) @ U + r2_H(q, v, p) + r2_G(q, p)

    A.close("law_15_67_peak_torque", peak_abs(Q, 0.0, T), rtol=1e-6, atol=0, src="closed-form torque, refined max")
    A.roots("error_eigenvalues", [-10.0] * 4, atol=1e-6, src="(l + 10)^2 per joint (double roots)")


def check_example_395(A, run, tmp_path):
    m, l, I, c = 1.0, 0.35, 0.07, 0.01
    # (15.84) x2' = (Q - c x2 - m g l sin x1)/I at x1 = pi/2: d/dx1 = -m g l cos(pi/2)/I = 0, d/dx2 = -c/I
    A.close("jacobian", [[0.0, 1.0], [0.0, -c / I]], rtol=1e-12, atol=1e-14, src="hand")
    A.close("input_matrix", [[0.0], [1 / I]], rtol=1e-12, atol=0, src="hand: dx2'/dQ = 1/I")
    A.close("equilibrium_residual", abs(3.4335 - m * G * l) / I, rtol=0, atol=1e-12,
            src="hand: Q_c = m g l = 3.4335 holds x = (pi/2, 0)")
    A.roots("eigenvalues", [0.0, -c / I], atol=1e-12, src="triangular Jacobian")
    A.equal("stable", False, src="eigenvalue 0: not asymptotically stable")
    # I e''' + (c + kD) e'' + kP e' + kI e = 0 matched to I (l^2 + 2 xi w l + w^2)(l + beta)
    xi, w, beta = 0.7, 10.0, 20.0
    kP, kD, kI = I * (w ** 2 + 2 * xi * w * beta), I * (2 * xi * w + beta) - c, I * w ** 2 * beta
    A.close("kP", 26.6, rtol=1e-12, atol=0, src="hand: 0.07 * 380")
    A.close("kD", 2.37, rtol=1e-12, atol=0, src="hand: 0.07 * 34 - 0.01")
    A.close("kI", 140.0, rtol=1e-12, atol=0, src="hand: 0.07 * 2000")
    A.roots("poles", np.roots([I, c + kD, kP, kI]), atol=1e-9, src="numpy.roots of the polynomial written here")
    A.roots("poles", [-20, -7 + 1j * math.sqrt(51), -7 - 1j * math.sqrt(51)], atol=1e-9, src="hand")
    # own run of the NONLINEAR pendulum under Q = m g l - kD th' - kP e - kI int e from pi/2 - 0.1
    kP, kD, kI = 26.6, 2.37, 140.0

    def Qpid(y):
        return m * G * l - kD * y[1] - kP * (y[0] - math.pi / 2) - kI * y[2]

    sol = ivp(lambda t, y: [y[1], (Qpid(y) - c * y[1] - m * G * l * math.sin(y[0])) / I, y[0] - math.pi / 2],
              0.0, 3.0, [math.pi / 2 - 0.1, 0.0, 0.0])
    # final errors ~1e-10 / 1e-9 (poles -7, -20 at t = 3 s); both integrators ~1e-12 absolute
    A.close("pid_final_error_q", sol.y[0, -1] - math.pi / 2, rtol=1e-4, atol=1e-11, src="scipy run in this test")
    A.close("pid_final_error_qd", sol.y[1, -1], rtol=1e-4, atol=1e-11, src="scipy run in this test")
    A.close("pid_peak_torque", peak_abs(lambda t: Qpid(sol.sol(t)), 0.0, 3.0)[0], rtol=1e-6, atol=0,
            src="refined max of |Q| on the scipy run")
    A.close("pid_peak_torque", m * G * l + 0.1 * kP, rtol=1e-9, atol=0, src="hand: |Q(0)| = 3.4335 + 2.66")


def check_example_396(A, run, tmp_path):
    p, kP, kD, T = EX394, 100.0, 20.0, 5.0
    q_set = np.array([45 * DEG, 45 * DEG])
    laws = {"pd": lambda q, v: -kD * v - kP * (q - q_set),                       # (15.93)
            "modified_pd": lambda q, v: r2_G(q, p) - kD * v - kP * (q - q_set)}  # (15.97), qd_d = qdd_d = 0
    for name, law in laws.items():
        def rhs(t, y, law=law):  # own DOP853 run of the hand-written massive 2R (plant = model)
            q, v = y[:2], y[2:]
            return np.r_[v, np.linalg.solve(r2_D(q, p), law(q, v) - r2_H(q, v, p) - r2_G(q, p))]

        sol = ivp(rhs, 0.0, T, np.zeros(4))
        qT, vT = sol.y[:2, -1], sol.y[2:, -1]
        A.close(f"{name}_final_error_q", qT - q_set, rtol=1e-7, atol=1e-10, src="scipy run in this test")
        A.close(f"{name}_final_error_qd", vT, rtol=1e-4, atol=1e-10, src="scipy run in this test")
        A.close(f"{name}_final_error_xy", r2_ee(qT, p) - r2_ee(q_set, p), rtol=1e-7, atol=1e-10,
                src="hand end effector on the scipy run")
        A.close(f"{name}_peak_torque", peak_abs(lambda t, s=sol, law=law: law(s.sol(t)[:2], s.sol(t)[2:]), 0.0, T),
                rtol=1e-6, atol=0, src="refined max of |Q| on the scipy run")
    # PD at rest settles where G(q*) = -kP (q* - q_d) (15.93)-(15.95): fsolve on the hand gravity vector
    q_star = fsolve(lambda q: r2_G(q, p) + kP * (q - q_set), q_set, xtol=1e-14)
    # at t = 5 s the transient is ~1e-8 (final rate ~2e-8 rad/s); 1e-6 absolute
    A.close("pd_final_error_q", q_star - q_set, rtol=0, atol=1e-6, src="fsolve on G(q*) = -kP (q* - q_d)")
    A.close("modified_pd_final_error_q", [0.0, 0.0], rtol=0, atol=1e-6, src="(15.98): e -> 0")


def _check_arm_tracking(A, problem, edges, u_of, *, omega: float, xi: float, frame: str, motion=None,
                        laws=("open_loop", "ctc", "ctc_saturated", "qp"), engine_atol: float = 0.0):
    """Replay and computed torque (15.34) of a URDF arm re-simulated on Pinocchio alone: the plant
    (the perturbed model) and the plan (the nominal model under the bang-bang schedule u_of) as
    one scipy DOP853 system restarted at every switch; CTC as M(q) (qdd_d - kD ed - kP e) +
    h(q, qd) = pin.rnea(nominal, q, qd, .), clipped for the saturated law. Peak torques sampled
    at 400 points per piece (under-estimate ~ (dt)^2 |Q''|/8: rtol 1e-4). ``motion(t, k) -> (q,
    qd, qdd)``, if given, is the plan itself on piece k of ``edges`` (a plan given as a motion, not
    as torques): the feedforward is then pin.rnea along it and only the plant is integrated.
    ``laws``: the runs to check; ``engine_atol``: added to the tolerances for a run on another engine
    (MuJoCo's fixed steps: its own error bound, stated by the caller)."""
    import pinocchio as pin

    nom, plant = problem.robot.model, problem.plant.model
    dn, dp = nom.createData(), plant.createData()
    n, lim = problem.robot.nq, problem.limits
    kP, kD = omega**2, 2 * xi * omega

    def reference(t, k, y, u):
        if motion is not None:
            qr, vr, ar = motion(t, k)
            return qr, vr, ar, pin.rnea(nom, dn, qr, vr, ar)
        qr, vr = y[2 * n:3 * n], y[3 * n:]
        return qr, vr, pin.aba(nom, dn, qr, vr, u), u

    def torque(law, t, k, y, u):
        q, v = y[:n], y[n:2 * n]
        qr, vr, ar, ff = reference(t, k, y, u)
        if law == "open_loop":
            return ff
        Q = pin.rnea(nom, dn, q, v, ar - kD * (v - vr) - kP * (q - qr))
        if law == "qp":  # min (Q - Q_ctc)^T D^-1 (Q - Q_ctc) on the box: BVLS on ||L^-1 (Q - Q_ctc)||, D = L L^T
            if np.all(np.abs(Q) <= lim):
                return Q
            M = pin.crba(nom, dn, q)
            Linv = np.linalg.inv(np.linalg.cholesky(np.triu(M) + np.triu(M, 1).T))
            return lsq_linear(Linv, Linv @ Q, bounds=(-lim, lim), method="bvls", tol=1e-15).x
        return np.clip(Q, -lim, lim) if law == "ctc_saturated" else Q

    def ee(model, data, q):
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[model.getFrameId(frame)].translation.copy()

    x0 = problem.x0
    for law in laws:
        y, peak = (x0.copy() if motion is not None else np.concatenate([x0, x0])), np.zeros(n)
        for k, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
            u = None if motion is not None else u_of(0.5 * (a + b))

            def rhs(t, y, u=u, law=law, k=k):
                Q = torque(law, t, k, y, u)
                out = [y[n:2 * n], pin.aba(plant, dp, y[:n], y[n:2 * n], Q)]
                if motion is None:
                    out += [y[3 * n:], pin.aba(nom, dn, y[2 * n:3 * n], y[3 * n:], u)]
                return np.concatenate(out)

            sol = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
            for tk in np.linspace(a, b, 400 if motion is None else 40):
                peak = np.maximum(peak, np.abs(torque(law, tk, k, sol.sol(tk), u)))
            y = sol.y[:, -1]
        q, v = y[:n], y[n:2 * n]
        qr, vr = (motion(edges[-1], len(edges) - 2)[:2] if motion is not None else (y[2 * n:3 * n], y[3 * n:]))
        src = f"pin.aba/pin.rnea + DOP853 {law}" + (" + scipy BVLS" if law == "qp" else "")
        # errors 1e-4..1 rad: both integrations at ~1e-11 relative: rtol 1e-6, atol 1e-9; qp: the
        # law is only Lipschitz where the active set changes and OSQP stops at its tolerance: 1e-5
        tol = 1e-5 if law == "qp" else 1e-6
        at = 1e-9 + engine_atol
        A.close(f"{law}_final_error_q", q - qr, rtol=tol, atol=at, src=src)
        A.close(f"{law}_final_error_qd", v - vr, rtol=tol, atol=at, src=src)
        A.close(f"{law}_final_error_ee", ee(plant, dp, q) - ee(nom, dn, qr), rtol=tol, atol=at, src=src)
        if law != "open_loop":
            A.close(f"{law}_peak_torque", peak, rtol=1e-4, atol=0, src=src + " (sampled max)")


def _replay_switches(problem, T, sw, first):
    """(edges, u_of): the answered bang-bang schedule replayed on Pinocchio's own forward dynamics
    (pin.aba, scipy DOP853, no CasADi), which must reach the goal."""
    import pinocchio as pin

    robot, lim, n = problem.robot, problem.limits, problem.robot.nq
    edges = np.unique(np.concatenate([[0.0, T]] + [np.asarray(s, float) for s in sw]))
    data = robot.model.createData()

    def u_of(t):
        return np.array([first[i] * (-1.0) ** int(np.sum(np.asarray(sw[i]) <= t)) for i in range(n)]) * lim

    x = problem.x0.copy()
    for a, b in zip(edges[:-1], edges[1:]):
        u = u_of(0.5 * (a + b))
        sol = solve_ivp(lambda t, y, u=u: np.concatenate([y[n:], pin.aba(robot.model, data, y[:n], y[n:], u)]),
                        (a, b), x, method="DOP853", rtol=1e-12, atol=1e-12)
        x = sol.y[:, -1]
    # switch times exact to ~1e-12 s; DOP853 at 1e-12 over 15-30 pieces: the goal within 1e-7 rad, rad/s
    assert np.max(np.abs(x - problem.xf)) < 1e-7, f"independent replay misses the goal by {np.abs(x - problem.xf).max():.2e}"
    return edges, u_of


def _check_urdf_bang_bang(A, run, problem_id: str, expected_limits: list, frame: str):
    """A URDF arm's torque-limited optimum: an independent replay of the answered switch times on
    Pinocchio's own forward dynamics (pin.aba, scipy DOP853, no CasADi) must reach the goal, the
    certificate must hold, and replay and computed torque are re-simulated on Pinocchio alone
    (_check_arm_tracking). Returns (problem, T, switch times per joint)."""

    from pipeline.loading import load_problem

    problem = load_problem(PROBLEMS / f"{problem_id}.yaml")
    lim, n = problem.limits, problem.robot.nq
    opt = run.stages["optimal"].summary
    assert opt["certificate"]["verified"], opt["pmp"]["message"]
    T = run.answers["T_star"]
    sw = [run.answers[f"switch_times_q{i + 1}"] for i in range(n)]
    first = np.array(opt["phases"]["signs"][0])
    np.testing.assert_allclose(lim, expected_limits, rtol=0, atol=0)  # the URDF's <limit effort>, by hand
    np.testing.assert_allclose(opt["plan_peak_torque"], lim, rtol=1e-12, atol=0)  # bang-bang: at the limits
    edges, u_of = _replay_switches(problem, T, sw, first)
    # the direct (collocation, N = 24) optimum over-estimates T by its grid error, never under by more
    assert opt["direct"]["T"] > T and opt["direct"]["T"] < T * 1.01, (opt["direct"]["T"], T)
    A.that("T_star", 0 < T < run.answers["cubic_min_time"], "the time-optimal motion is faster than the best cubic")
    A.that("cubic_min_time", run.answers["cubic_min_time"] < 2 * T, "the best cubic within 2 T* (1.65-1.83 T* seen)")
    _check_arm_tracking(A, problem, edges, u_of, omega=20.0, xi=1.0, frame=frame)
    for i in range(n):
        A.that(f"switch_times_q{i + 1}", all(0 < t < T for t in sw[i]), "switches inside (0, T)")
    return problem, T, sw


def check_ur5_pick_place(A, run, tmp_path):
    """The UR5 of example-robot-data, torque limits from its URDF (ur5_robot.urdf: 150 N m
    shoulder and elbow, 28 N m wrists)."""
    problem, T, sw = _check_urdf_bang_bang(A, run, "ur5_pick_place", [150.0] * 3 + [28.0] * 3, "tool0")
    _check_margin_rows(A, run, problem, T, [0.0, 0.1, 0.2])


def _check_margin_rows(A, run, problem, T, margins):
    """Planning with a margin: margin 0 is the plan of T*; less torque can only slow the optimum;
    the saturated law stays within the full limits."""
    lim = problem.limits
    rows = run.stages["track"].summary["margin_tradeoff"]["rows"]
    A.fact([r["margin"] for r in rows] == margins, "margin trade-off rows for the file's margins")
    A.fact(abs(rows[0]["T"] - T) <= 1e-12 * T, f"margin 0 is the plan of T* ({rows[0]['T']} vs {T})")
    A.fact(all(a["T"] < b["T"] for a, b in zip(rows, rows[1:])), "T grows with the margin")
    A.fact(all(np.all(np.asarray(r["peak_torque"]) <= lim * (1 + 1e-9)) for r in rows), "saturated law within the limits")


def check_ur5_mujoco(A, run, tmp_path):
    """ur5_pick_place's task with replay and track on MuJoCo: the same optimum (its switch times
    replayed on pin.aba reach the goal); the replay on MuJoCo's nominal model ends at the goal within
    MuJoCo's RK4 error (torque constant on pieces whose ends are steps: O(h^4), h <= 1e-4 s, 5.4e-11
    measured: 1e-8 allowed); computed torque on MuJoCo's perturbed model against its re-simulation on
    Pinocchio alone (its held midpoint torque: O(h^2) ~ 1e-6 rad measured between engines: 2e-5 allowed)."""
    from pipeline.loading import load_problem

    problem = load_problem(PROBLEMS / "ur5_mujoco.yaml")
    n, T = problem.robot.nq, run.answers["T_star"]
    opt = run.stages["optimal"].summary
    assert opt["certificate"]["verified"], opt["pmp"]["message"]
    sw = [run.answers[f"switch_times_q{i + 1}"] for i in range(n)]
    edges, u_of = _replay_switches(problem, T, sw, np.array(opt["phases"]["signs"][0]))
    for k in ("q", "qd", "ee"):
        A.close(f"open_loop_final_error_{k}", np.zeros(3 if k == "ee" else n), rtol=0, atol=1e-8,
                src="the goal itself: the nominal plant under the plan's torques (MuJoCo RK4)")
    rep = run.stages["replay"].summary
    A.fact(rep["engine"]["engine"] == "mujoco" and rep["engine"]["integrator"] == "RK4", "the replay ran on MuJoCo RK4")
    # the report's stated check: MuJoCo's miss of the goal within its Richardson bound (half step)
    A.fact(rep["engine_check"]["goal_error_inf"] <= rep["engine_check"]["bound_inf"], "the goal error within the bound")
    _check_arm_tracking(A, problem, edges, u_of, omega=20.0, xi=1.0, frame="tool0", laws=("ctc",), engine_atol=2e-5)
    for i in range(n):
        A.that(f"switch_times_q{i + 1}", all(0 < t < T for t in sw[i]), "switches inside (0, T)")
    A.that("T_star", T > 0, "the switch times above reach the goal at T (independent replay)")


def check_panda_pick_place(A, run, tmp_path):
    """The Franka Panda of example-robot-data, fingers locked through a reduced Pinocchio model,
    torque limits from its URDF (panda.urdf: 87 N m joints 1-4, 12 N m joints 5-7)."""
    problem, T, sw = _check_urdf_bang_bang(A, run, "panda_pick_place", [87.0] * 4 + [12.0] * 3, "panda_hand")
    A.fact(problem.robot.nq == 7, "the two finger joints are locked: 7 joints remain")
    A.fact(problem.robot.joint_names[-1] == "panda_joint7", "the arm's joints, fingers removed")
    _check_margin_rows(A, run, problem, T, [0.0, 0.1])


def check_ur5_pick_place_velocity_limits(A, run, tmp_path):
    """The UR5 within its URDF's torque and velocity limits (ur5_robot.urdf: 150 / 28 N m,
    3.15 / 3.2 rad/s)."""
    _check_urdf_velocity_limited(A, run, "ur5_pick_place_velocity_limits", [150.0] * 3 + [28.0] * 3,
                                 [3.15] * 3 + [3.2] * 3, "tool0")


def check_panda_pick_place_velocity_limits(A, run, tmp_path):
    """The Panda within its URDF's torque, velocity and position limits (panda.urdf: 87 / 12 N m,
    2.175 / 2.61 rad/s)."""
    _check_urdf_velocity_limited(A, run, "panda_pick_place_velocity_limits", [87.0] * 4 + [12.0] * 3,
                                 [2.175] * 4 + [2.61] * 3, "panda_hand")


def _check_urdf_velocity_limited(A, run, problem_id: str, expected_limits: list, expected_vel: list, frame: str):
    """A URDF arm within its torque and velocity limits: the answer is the direct collocation
    solution (its free joints make the optimum non-unique: no structure refined), checked by
    bounds and a second method rather than an exact reference: T above the hand bound
    max_i |dq_i| / v_i, below TOPP-RA's straight path (a feasible motion within the same limits);
    the nodes within the limits; plan.csv within every limit with pin.rnea's torques; replay and
    tracking re-simulated on Pinocchio alone along the plan's motion."""
    from pipeline.loading import load_problem

    problem = load_problem(PROBLEMS / f"{problem_id}.yaml")
    res, T, n = run.stages["optimal"], run.answers["T_star"], problem.robot.nq
    v = np.asarray(problem.velocity_limits)
    np.testing.assert_allclose(v, expected_vel, rtol=0, atol=0)  # the URDF's <limit velocity>, by hand
    np.testing.assert_allclose(problem.limits, expected_limits, rtol=0, atol=0)
    A.that("T_star", T >= float(np.max(np.abs(problem.qf - problem.q0) / v)), "above max |dq_i| / v_i")
    rows = {r[0]: r for r in run.stages["baselines"].tables["baselines"][1]}
    A.that("T_star", T < float(rows["toppra_straight"][2]), "faster than TOPP-RA's straight path")
    d = res.direct
    A.fact(np.all(np.abs(d.X[:, n:]) <= v * (1 + 1e-6)), "nodes beyond the velocity limits")
    A.fact(np.all(np.abs(d.U) <= problem.limits * (1 + 1e-6)), "node torques beyond the limits")
    A.fact(bool(np.allclose(np.concatenate(res.plan.trajectory.final()), problem.xf, rtol=0, atol=1e-9)),
           "the plan misses the goal")
    # the plan: the collocation path re-timed by TOPP-RA and slowed a little; plan.csv (1 kHz and
    # both sides of every break) within every limit, positions included (the path is unchanged)
    alpha = res.summary["certificate"]["residuals"]["direct"]["time_scale"]
    A.fact(1.0 <= alpha < 1.01, f"time scale {alpha}")
    from pipeline.report.plan_table import plan_rows

    _, rows = plan_rows(res.plan, problem.robot.joint_names, 1000.0)
    a = np.array(rows)
    A.fact(bool(np.all(np.abs(a[:, 1 + n:1 + 2 * n]) <= v * (1 + 1e-6))), "plan.csv beyond the velocity limits")
    A.fact(bool(np.all(np.abs(a[:, 1 + 3 * n:]) <= problem.limits * (1 + 1e-6))), "plan.csv beyond the torque limits")
    if problem.position_limits is not None:
        lo, hi = problem.position_limits[:, 0], problem.position_limits[:, 1]
        A.fact(bool(np.all((a[:, 1:1 + n] >= lo) & (a[:, 1:1 + n] <= hi))), "plan.csv beyond the position limits")
    # plan.csv's torque is the inverse dynamics along the plan: pin.rnea on its own rows
    import pinocchio as pin

    data = problem.robot.model.createData()
    k = np.linspace(0, len(a) - 1, 25).astype(int)
    rnea = np.array([pin.rnea(problem.robot.model, data, r[1:1 + n], r[1 + n:1 + 2 * n], r[1 + 2 * n:1 + 3 * n])
                     for r in a[k]])
    A.fact(bool(np.allclose(rnea, a[k, 1 + 3 * n:], rtol=1e-9, atol=1e-9)), "plan.csv torque is not pin.rnea")
    traj = res.plan.trajectory
    _check_arm_tracking(A, problem, np.asarray(traj.breaks), None, omega=20.0, xi=1.0, frame=frame,
                        motion=traj.dense)


def check_planar_2r_velocity_limits(A, run, tmp_path):
    from tests.reference import state_arcs

    res = run.stages["optimal"]
    A.fact(res.summary["certificate"]["verified"], "certificate not verified")
    modes = np.array(res.summary["phases"]["modes"])
    # the structure the answer names, shot through tests.reference.planar_2r's own dynamics (scipy DOP853)
    tau, err = state_arcs.solve_durations(planar_2r.make_model(), modes, [100.0, 100.0], [8.0, 8.0],
                                          np.zeros(4), [math.pi / 2, 0, 0, 0], res.summary["phases"]["durations"])
    A.fact(err < 1e-9, f"reference shooting residual {err:.1e}")
    A.close("T_star", float(tau.sum()), rtol=0, atol=1e-8, src="tests.reference.state_arcs (scipy shooting)")
    t = np.cumsum(tau)
    for i in range(2):
        ref = [float(t[j]) for j in range(len(modes) - 1) if modes[j + 1, i] != modes[j, i]]
        A.close(f"junction_times_q{i + 1}", ref, rtol=0, atol=1e-8, src="tests.reference.state_arcs (scipy shooting)")
    # on the velocity limit along the arcs, never beyond it (the plan's own samples)
    A.fact(float(np.max(np.abs(res.plan.qd))) <= 8.0 * (1 + 1e-9), "plan beyond the velocity limit")
    A.fact([a["arc"] for a in res.summary["arcs"][1]].count("on -v limit") == 1, "elbow arcs")
    # plan.csv (both sides of every junction as rows): within 8 rad/s and 100 N m, and on the elbow's
    # velocity arcs qdd2 = 0 with the torque that holds it (the hand-written dynamics' row 2)
    from pipeline.report.plan_table import plan_rows

    _, rows = plan_rows(res.plan, ["q1", "q2"], 1000.0)
    a = np.array(rows)
    A.fact(float(np.max(np.abs(a[:, 3:5]))) <= 8.0 * (1 + 1e-9), "plan.csv beyond 8 rad/s")
    A.fact(float(np.max(np.abs(a[:, 7:9]))) <= 100.0 * (1 + 1e-12), "plan.csv beyond 100 N m")
    model = planar_2r.make_model()
    # rows on the elbow's velocity arcs, the junction rows (both sides of a break) left out: the
    # left side of an arc's entry is still the bang phase, at the same speed
    breaks = np.asarray(res.plan.trajectory.breaks)
    at_break = np.min(np.abs(a[:, :1] - breaks[None, :]), axis=1) < 1e-12
    on_arc = (np.abs(np.abs(a[:, 4]) - 8.0) < 1e-9) & ~at_break
    tau2 = [model.D(r[1:3])[1] @ r[5:7] + (model.H(r[1:3], r[3:5]) + model.G(r[1:3]))[1] for r in a[on_arc]]
    A.fact(bool(on_arc.sum() > 50) and float(np.max(np.abs(a[on_arc, 6]))) <= 1e-9, "qdd2 != 0 on the elbow's arcs")
    A.fact(np.allclose(tau2, a[on_arc, 8], rtol=1e-9, atol=1e-9),
           "elbow torque on its velocity arcs is not the inverse dynamics with qdd2 = 0")


# --------------------------------------------------------------------------------------------
# the settle window after T: every run's window re-simulated by scipy DOP853 with the laws
# written here in numpy (the plant's D, H, G; no CasADi integrator, no pipeline law code)
# --------------------------------------------------------------------------------------------
def _window_torque(law, nominal, q_goal, y, n: int) -> np.ndarray:
    """The torque of ``law`` (a pipeline Law record: kind, gains, limits, saturate) holding the
    goal at rest: q_d = q_goal, qd_d = qdd_d = 0, feedforward Q_c = G_nominal(q_goal) (15.37);
    ``y`` = [q, qd, z] (z the PID integral, restarted at T)."""
    q, v, z = y[:n], y[n:2 * n], y[2 * n:]
    g = law.gains
    e, kP, kD = q - q_goal, np.asarray(g.kP, float), np.asarray(g.kD, float)
    if law.kind in ("ctc", "qp"):                                          # (15.34) with qdd_d = 0
        Q = nominal.D(q) @ (-kD * v - kP * e) + nominal.H(q, v) + nominal.G(q)
    elif law.kind == "modified_pd":                                        # (15.97) with qd_d = qdd_d = 0
        Q = nominal.G(q) - kD * v - kP * e
    elif law.kind == "pd":                                                 # (15.93)
        Q = -kD * v - kP * e
    else:                                                                  # ff_pd (15.4), pid (15.91)
        Q = nominal.G(q_goal) - kD * v - kP * e - (np.asarray(g.kI, float) * z if law.kind == "pid" else 0.0)
    if law.kind == "qp" and not np.all(np.abs(Q) <= law.limits):  # BVLS on ||L^-1 (Q - Q_ctc)||, D = L L^T
        Linv = np.linalg.inv(np.linalg.cholesky(nominal.D(q)))
        return lsq_linear(Linv, Linv @ Q, bounds=(-law.limits, law.limits), method="bvls", tol=1e-15).x
    return np.clip(Q, -law.limits, law.limits) if law.saturate else Q


def _window_peak(torque, sol, ts, n: int) -> np.ndarray:
    """max_t |Q_i(t)| per joint: the largest of the samples ``ts``, refined by a bounded scalar
    search between its two neighbours (a kink of a clipped or QP torque is found to ~1e-10 s)."""
    Qs = np.abs(np.array([torque(sol.sol(t)) for t in ts]))
    peak = Qs.max(axis=0)
    for i in range(n):
        k = int(np.argmax(Qs[:, i]))
        lo, hi = ts[max(k - 1, 0)], ts[min(k + 1, len(ts) - 1)]
        best = minimize_scalar(lambda t: -abs(torque(sol.sol(t))[i]), bounds=(lo, hi), method="bounded",
                               options={"xatol": 1e-10})
        peak[i] = max(peak[i], -best.fun)
    return peak


def _check_settle(A, run) -> None:
    """``<run>_settled_error_q``, ``_settling_time`` and ``_settle_peak_torque`` of every run
    with a settle window, against the window re-simulated from the run's own state at T."""
    problem = run.problem
    if problem.robot is None or problem.spec.task is None:
        return
    n, q_goal = problem.robot.nq, np.asarray(problem.qf, float)

    def pj(x):  # answers give one joint's value as a number (util.jsonify.per_joint)
        return x[0] if n == 1 else x

    for stage in ("replay", "track"):
        spec, res = getattr(problem.spec.stages, stage), run.stages.get(stage)
        if spec is None or res is None or spec.settle <= 0:
            continue
        plant = problem.plant if spec.plant == "perturbed" else problem.robot.with_params()
        T, S = run.plan.T, spec.settle
        for name, traj in res.trajectories.items():
            law = None if stage == "replay" else res.controllers[name].law
            if law is None:  # the open-loop replay holds the plan's final torque
                hold = run.plan.schedule(T, len(run.plan.trajectory.breaks) - 2)
            nz = n if law is not None and law.kind == "pid" else 0

            def torque(y, law=law, hold=hold if law is None else None):
                return hold if law is None else _window_torque(law, problem.robot, q_goal, y, n)

            def rhs(t, y, torque=torque, nz=nz):
                q, v = y[:n], y[n:2 * n]
                out = [v, plant.forward_dynamics(q, v, torque(y))]
                return np.concatenate(out + ([q - q_goal] if nz else []))

            y0 = np.concatenate([*traj.final(), np.zeros(nz)])
            sol = solve_ivp(rhs, (T, T + S), y0, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
            ts = np.linspace(T, T + S, 2001)
            Y = sol.sol(ts)
            src = f"scipy DOP853 of the {name} window, law in numpy"
            # the closed loop through T is the pipeline's (its answers at T are checked above); the
            # window's errors 1e-9..1: both integrations ~1e-11 relative: rtol 1e-6; qp: OSQP's
            # tolerance; the open loop: the held final torque of a bang-bang plan spins the arm
            # (the Panda's last joint 225 rad in 0.5 s), neighbouring motions diverge and a 1e-11
            # integration error grows to 4e-6 relative there: 1e-5 for both
            tol = 1e-5 if law is None or law.kind == "qp" else 1e-6
            if spec.engine == "mujoco":  # fixed steps h <= 1e-4 s, the torque held at the midpoint:
                tol = max(tol, 2e-5)     # O(h^2), 1.7e-6 relative measured on the UR5's ctc window
            A.close(f"{name}_settled_error_q", pj(sol.y[:n, -1] - q_goal), rtol=tol, atol=1e-9, src=src)
            A.close(f"{name}_settle_peak_torque", pj(_window_peak(torque, sol, ts, n)), rtol=tol, atol=1e-9,
                    src=src + " (max refined between samples)")
            err = np.max(np.abs(Y[:n].T - q_goal), axis=1)
            band, key = spec.settle_band, f"{name}_settling_time"
            if err[-1] >= band:
                A.equal(key, None, src=src + ": outside the band at the window's end")
                continue
            above = np.flatnonzero(err >= band)
            if len(above) == 0:
                A.close(key, 0.0, rtol=0, atol=0, src=src + ": inside the band throughout")
                continue
            k = int(above[-1])
            t_s = brentq(lambda t: float(np.max(np.abs(sol.sol(t)[:n] - q_goal))) - band, ts[k], ts[k + 1], xtol=1e-13)
            A.close(key, t_s - T, rtol=0, atol=1e-5, src=src + ": last band crossing")


CHECKS = {name[len("check_"):]: fn for name, fn in list(globals().items()) if name.startswith("check_")
          and name[6:].startswith(("exercise_", "example_", "ur5_", "panda_", "planar_"))}


@pytest.mark.parametrize("problem_id", PROBLEM_IDS, ids=PROBLEM_IDS)
def test_problem(problem_id, tmp_path):
    assert problem_id in CHECKS, f"no check written for {problem_id}"
    run = run_cached(problem_id)
    failed = {n: r.message for n, r in run.stages.items() if not r.ok}
    assert not failed, f"stages failed: {failed}"
    A = Answers(problem_id, run.answers)
    CHECKS[problem_id](A, run, tmp_path)
    _check_settle(A, run)
    A.finish()


def test_every_exercise_has_required_keys_listed():
    # exercise_01..10 all exist as problem files and each has its key list here (problems/README.md)
    assert sorted(REQUIRED_KEYS) == [f"exercise_{i:02d}" for i in range(1, 11)]
    assert set(REQUIRED_KEYS) <= set(PROBLEM_IDS)
    assert set(CHECKS) == set(PROBLEM_IDS)
