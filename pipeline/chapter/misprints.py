"""The chapter's misprints, detected numerically rather than copied.

Each check evaluates the formula as printed and the corrected one, and compares both with an
independent reference: Pinocchio (crba, nonLinearEffects), CasADi's AD Jacobian, numpy's
polynomial roots, a simulation of the plant under the control law (scipy solve_ivp), or an
energy balance. A record is ``detected`` when the printed value disagrees with the reference
and the corrected value agrees with it. Pure module: no I/O, deterministic.

Which checks a problem meets, and with which of its data, is declared in its problem file
(``chapter.misprints``) and resolved by :mod:`pipeline.chapter.registry`; the defaults of each
check's keywords are the chapter's own data (:func:`all_misprints` runs them all).
Values below 1e-12 in magnitude are reported as 0; complex values stay complex in the record
and become ``[re, im]`` pairs in :meth:`Misprint.to_dict`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import casadi as ca
import numpy as np

from pipeline.robots.textbook import InvertedPendulum, Pendulum, Planar2R
from pipeline.util.jsonify import to_json

#: Example 394 data (also exercise 5): massive links.
EX394 = dict(m1=1.0, m2=1.0, l1=1.0, l2=1.0, r1=0.5, r2=0.5, I1=1 / 12, I2=1 / 12)
#: Exercise 5's sample state, used for the 2R comparisons.
EX05_Q, EX05_QD = (0.3, -0.5), (0.2, 0.4)
#: Example 395 data (15.88) and operating point (15.86)-(15.87).
EX395 = dict(m=1.0, l=0.35, I=0.07, c=0.01, g=9.81)

RTOL, ATOL = 1e-9, 1e-12  # "agrees with the reference"


@dataclass(frozen=True)
class Misprint:
    """One misprint: the printed and the corrected formula, their values, and the evidence.

    ``printed_value``/``correct_value``/``reference_value`` are floats or tuples of floats
    (complex for poles); ``reference`` names where ``reference_value`` comes from.
    """

    id: str
    where: str
    printed: str
    correct: str
    printed_value: Any
    correct_value: Any
    reference: str
    detected: bool
    reference_value: Any = None
    note: str = ""
    evidence: Mapping[str, Any] = field(default_factory=dict, compare=False)

    def to_dict(self) -> dict:
        """JSON-ready: tuples/arrays -> lists, complex -> [re, im]."""
        return {k: to_json(getattr(self, k)) for k in self.__dataclass_fields__}


def pinocchio_equivalent(robot):
    from pipeline.robots.pin_equivalents import pinocchio_equivalent as pe  # lazy: Pinocchio only when checked

    return pe(robot)


def _solve_ivp(*a, **k):
    from scipy.integrate import solve_ivp  # lazy: only the checks that simulate need it

    return solve_ivp(*a, **k)


def _clean(x):
    """Float(s) with values below 1e-12 in magnitude set to 0 (as tuples for vectors)."""
    a = np.asarray(x)
    if np.iscomplexobj(a):
        a = np.where(abs(a.real) < 1e-12, 0, a.real) + 1j * np.where(abs(a.imag) < 1e-12, 0, a.imag)
    else:
        a = np.where(abs(a) < 1e-12, 0.0, a.astype(float))
    return a.item() if a.ndim == 0 else tuple(a.tolist())


def _agrees(a, b, rtol=RTOL, atol=ATOL) -> bool:
    return bool(np.allclose(np.asarray(a), np.asarray(b), rtol=rtol, atol=atol))


def _detected(printed, correct, ref, rtol=RTOL, atol=ATOL) -> bool:
    return bool(_agrees(correct, ref, rtol, atol) and not _agrees(printed, ref, 1e-6, 1e-9))


# ---- Example 394: 2R with massive links (15.56)-(15.62) ----------------------------------------
def _ex394_printed(p, q, qd):
    """The 2R dynamics exactly as printed in (15.56)-(15.61) (numpy)."""
    m1, m2, l1, r1, r2, I1, I2 = (p[k] for k in ("m1", "m2", "l1", "r1", "r2", "I1", "I2"))
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    D11 = m1 * r1**2 + I1 + m2 * (l1**2 + l1 * r2 * c2 + r2**2) + I2      # (15.56)
    D12 = m2 * l1 * r2 * c2 + m2 * r2**2 + I2                             # (15.57)
    D22 = m2**2 * r2**2 + I2                                              # (15.58)
    a = m2 * l1 * r2 * s2
    C = np.array([[-a * qd[1], a * qd[0]],                                # (15.59), (15.61)
                  [-a * (qd[0] + qd[1]), 0.0]])                           # (15.60), (15.62)
    return np.array([[D11, D12], [D12, D22]]), C


def check_ex394_D11(params=EX394, q=EX05_Q) -> list[Misprint]:
    """(15.56): the cross term of D11 is 2 m2 l1 r2 cos th2 (reference: pin.crba)."""
    tb = Planar2R(dict(params))
    Dp, _ = _ex394_printed(tb.params, q, (0, 0))
    ref = pinocchio_equivalent(tb).D(q)[0, 0]
    corr = tb.D(q)[0, 0]
    return [Misprint(
        "ex394_D11", "(15.56) D11",
        "D11 = m1 r1^2 + I1 + m2 (l1^2 + l1 r2 cos th2 + r2^2) + I2",
        "D11 = m1 r1^2 + I1 + m2 (l1^2 + 2 l1 r2 cos th2 + r2^2) + I2",
        _clean(Dp[0, 0]), _clean(corr), "Pinocchio crba", _detected(Dp[0, 0], corr, ref),
        _clean(ref), note=f"Example 394 data at th = {tuple(q)}; the printed form misses "
        "m2 l1 r2 cos th2.", evidence={"q": tuple(q), "difference": _clean(corr - Dp[0, 0])})]


def check_ex394_D22(params=EX394, q=EX05_Q, m2_probe=2.0) -> list[Misprint]:
    """(15.58): D22 = m2 r2^2 + I2, not m2^2 r2^2 + I2 (reference: pin.crba).

    With m2 = 1 (Example 394) both forms give the same number, so the check probes m2 = 2.
    """
    tb = Planar2R(dict(params))
    at_data = _ex394_printed(tb.params, q, (0, 0))[0][1, 1], tb.D(q)[1, 1]
    probe = tb.with_params(m2=m2_probe)
    Dp, _ = _ex394_printed(probe.params, q, (0, 0))
    ref = pinocchio_equivalent(probe).D(q)[1, 1]
    corr = probe.D(q)[1, 1]
    return [Misprint(
        "ex394_D22", "(15.58) D22", "D22 = m2^2 r2^2 + I2", "D22 = m2 r2^2 + I2",
        _clean(Dp[1, 1]), _clean(corr), "Pinocchio crba", _detected(Dp[1, 1], corr, ref),
        _clean(ref), note=f"indistinguishable at m2 = {tb.params['m2']:g} (Example 394 data: "
        f"both {at_data[1]:.6g}); values shown at the probe m2 = {m2_probe:g}.",
        evidence={"m2_probe": m2_probe, "printed_at_data": _clean(at_data[0]),
                  "correct_at_data": _clean(at_data[1])})]


def check_ex394_C(params=EX394, q=EX05_Q, qd=EX05_QD) -> list[Misprint]:
    """(15.60)/(15.61): C12 and C21 are swapped; compare C qd with pin nonLinearEffects - G.

    (Ddot - 2 C is skew for both, since the swap keeps it skew: it does not discriminate.)
    """
    tb = Planar2R(dict(params))
    _, Cp = _ex394_printed(tb.params, q, qd)
    qs, qds = ca.SX.sym("q", 2), ca.SX.sym("qd", 2)
    C = np.array(ca.Function("C", [qs, qds], [tb.C_sx(qs, qds)])(q, qd))
    ref = pinocchio_equivalent(tb).H(q, qd)  # C qd = nonLinearEffects - G (no damping)
    return [Misprint(
        "ex394_C12_C21", "(15.60)-(15.61) C21, C12",
        "C21 = -m2 l1 r2 (th1' + th2') sin th2,  C12 = m2 l1 r2 th1' sin th2",
        "C12 = -m2 l1 r2 (th1' + th2') sin th2,  C21 = m2 l1 r2 th1' sin th2",
        _clean(Cp @ qd), _clean(C @ qd), "Pinocchio nonLinearEffects - computeGeneralizedGravity",
        _detected(Cp @ qd, C @ qd, ref), _clean(ref),
        note=f"values are C qd at th = {tuple(q)}, th' = {tuple(qd)} (Example 394 data).",
        evidence={"q": tuple(q), "qd": tuple(qd), "C_printed": _clean(Cp.ravel()),
                  "C_correct": _clean(C.ravel()),
                  "printed_minus_pinocchio": _clean(Cp @ qd - ref)})]


# ---- Example 392: (15.48) -----------------------------------------------------------------------
def check_eq15_48(kD=4.0, kP=3.0) -> list[Misprint]:
    """(15.48): the roots of l^2 + kD l + kP = 0 (from (15.46)) are (-kD +- sqrt(kD^2-4kP))/2."""
    disc = np.sqrt(complex(kD**2 - 4 * kP))
    printed = np.array([-kD + disc, -kD - disc])
    correct = (-kD + np.array([disc, -disc])) / 2
    ref = np.roots([1.0, kD, kP])
    ref = ref[np.argsort(-ref.real)]
    vals = [p if np.iscomplexobj(ref) and np.any(ref.imag) else p.real for p in (printed, correct)]
    ref = ref if np.any(ref.imag) else ref.real
    resid = np.abs(np.polyval([1.0, kD, kP], printed))
    return [Misprint(
        "eq15_48_roots", "(15.48) lambda_1,2", "lambda = -kD +- sqrt(kD^2 - 4 kP)",
        "lambda = (-kD +- sqrt(kD^2 - 4 kP)) / 2", _clean(vals[0]), _clean(vals[1]),
        "numpy.roots of lambda^2 + kD lambda + kP", _detected(printed, correct, ref), _clean(ref),
        note=f"sample gains kD = {kD:g}, kP = {kP:g}. (15.49) writes m lambda^2, consistent "
        "with the monic (15.46) only for m = 1.",
        evidence={"kD": kD, "kP": kP, "abs_residual_at_printed_roots": _clean(resid)})]


# ---- Example 395: Jacobian (15.89) --------------------------------------------------------------
def check_ex395_jacobian(params=EX395) -> list[Misprint]:
    """(15.89) at x = (pi/2, 0), Q = m g l: A21 = -m g l cos(pi/2)/I = 0, A22 = -c/I.

    Reference: casadi.jacobian of the pendulum ODE (15.83)-(15.84).
    """
    pend = Pendulum(dict(params))
    p = pend.params
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    f = pend.fn.ode(x, u)
    J = ca.Function("J", [x, u], [ca.jacobian(f, x), ca.jacobian(f, u)])
    xd, Qc = [np.pi / 2, 0.0], p["m"] * p["g"] * p["l"]          # (15.86)-(15.87)
    A, B = (np.array(M) for M in J(xd, Qc))
    mgl_I = p["m"] * p["g"] * p["l"] / p["I"]
    evidence = {"A": _clean(A.ravel()), "B": _clean(B.ravel()), "x_d": tuple(xd), "Q_c": Qc,
                "A21_at_theta_0": _clean(-mgl_I), "B2_printed_(15.90)": 14.286}
    A21 = -mgl_I * np.cos(xd[0])
    A22 = -p["c"] / p["I"]
    return [
        Misprint("ex395_A21", "(15.89) df2/dx1", "df2/dx1 = -49.05  (= -m g l / I)",
                 "df2/dx1 = -m g l cos(x1) / I = 0 at x1 = pi/2",
                 -49.05, _clean(A21), "casadi.jacobian of (15.84)", _detected(-49.05, A21, A[1, 0]),
                 _clean(A[1, 0]), note=f"-m g l / I = {-mgl_I:.6g} is the entry at theta = 0, not "
                 "at the stated operating point pi/2.", evidence=evidence),
        Misprint("ex395_A22", "(15.89) df2/dx2", "df2/dx2 = -c  (-0.01)", "df2/dx2 = -c / I",
                 -0.01, _clean(A22), "casadi.jacobian of (15.84)", _detected(-0.01, A22, A[1, 1]),
                 _clean(A[1, 1]), note="(15.85) prints -c; (15.84) divides by I. The input entry "
                 "1/I = 14.286 of (15.90) is right.", evidence=evidence),
    ]


# ---- (15.100): damping sign ------------------------------------------------------------------------
def check_eq15_100(m=1.0, l=1.0, c=0.1, g=9.81, theta=0.3, theta_d=1.0, t_end=10.0) -> list[Misprint]:
    """(15.100) with '- c th'' pumps energy in: dE/dt = +c th'^2 at Q = 0; a damper gives -c th'^2.

    E = m l^2 th'^2 / 2 + m g l cos th (th from the upward vertical). Evidence: dE/dt at a sample
    state for both forms, and E(t_end) - E(0) from simulating each from that state.
    """
    corr = InvertedPendulum(dict(m=m, l=l, c=c, g=g))                     # + c th'
    acc = {"printed": lambda th, w: (c * w + m * g * l * np.sin(th)) / (m * l**2),
           "correct": lambda th, w: float(corr.forward_dynamics([th], [w], [0.0])[0])}

    def energy(th, w):
        return 0.5 * m * l**2 * w**2 + m * g * l * np.cos(th)

    dE, dE_sim = {}, {}
    for k, a in acc.items():
        dE[k] = m * l**2 * theta_d * a(theta, theta_d) - m * g * l * np.sin(theta) * theta_d
        sol = _solve_ivp(lambda t, x: [x[1], a(x[0], x[1])], (0, t_end), [theta, theta_d],
                        method="DOP853", rtol=1e-10, atol=1e-12)
        dE_sim[k] = energy(*sol.y[:, -1]) - energy(theta, theta_d)
    ref = -c * theta_d**2
    detected = bool(_detected(dE["printed"], dE["correct"], ref)
                    and dE_sim["printed"] > 0 > dE_sim["correct"])
    return [Misprint(
        "eq15_100_damping_sign", "(15.100) damping term",
        "m l^2 th'' - c th' - m g l sin th = Q", "m l^2 th'' + c th' - m g l sin th = Q",
        _clean(dE["printed"]), _clean(dE["correct"]),
        "energy balance of a viscous damper, dE/dt = -c th'^2 (hand derivation), and simulation",
        detected, _clean(ref), note=f"values are dE/dt at Q = 0, th = {theta:g}, th' = {theta_d:g}, "
        f"c = {c:g}; (15.101) inherits the sign. Exercise 6 sets c = 0, where the two coincide.",
        evidence={"c": c, "theta": theta, "theta_d": theta_d, "t_end": t_end,
                  "energy_change_simulated": {k: _clean(v) for k, v in dE_sim.items()}})]


# ---- exercises 2 and 3 ----------------------------------------------------------------------------
def _simulate_msd(m, c, k, law, x0, t_end, n_extra=0):
    """m x'' + c x' + k x = f(t, x, x', z) with z' = extra states (integral of e)."""
    def rhs(t, s):
        f, dz = law(t, s)
        return [s[1], (f - c * s[1] - k * s[0]) / m, *dz]
    return _solve_ivp(rhs, (0, t_end), x0, method="DOP853", rtol=1e-11, atol=1e-13,
                     dense_output=True)


def check_exercise_02(m=1.0, c=1.0, k=4.0, kP=12.0, kD=4.0, xd=1.0, t_end=30.0) -> list[Misprint]:
    """Exercise 2: with f = -kP e - kD x', e = x - xd, the error obeys
    m e'' + (c+kD) e' + (k+kP) e = -k xd, so e_ss = -k xd / (k + kP) (printed: + k x_D)."""
    sol = _simulate_msd(m, c, k, lambda t, s: (-kP * (s[0] - xd) - kD * s[1], []), [0.0, 0.0], t_end)
    e_sim = float(sol.y[0, -1] - xd)
    printed, correct = k * xd / (k + kP), -k * xd / (k + kP)
    return [Misprint(
        "ex02_rhs_sign", "exercise 2, error equation",
        "m e'' + (c + kD) e' + (k + kP) e = k x_D", "m e'' + (c + kD) e' + (k + kP) e = -k x_d",
        _clean(printed), _clean(correct), f"simulation of the plant under the law, e(t = {t_end:g} s)",
        _detected(printed, correct, e_sim, rtol=1e-6, atol=1e-8), _clean(e_sim),
        note=f"values are the steady-state error for a step x_d = {xd:g} from rest at 0; "
        f"m = {m:g}, c = {c:g}, k = {k:g}, kP = {kP:g}, kD = {kD:g}.",
        evidence={"e_simulated": _clean(e_sim), "t_end": t_end})]


def exercise_03_gains(m=1.0, c=1.0, k=4.0, xi=0.7, omega=10.0, beta=20.0) -> dict:
    """kP, kD, kI matching (l^2 + 2 xi w l + w^2)(l + beta) with the corrected third-order
    m e''' + (c+kD) e'' + (k+kP) e' + kI e = 0."""
    return {"kD": m * (2 * xi * omega + beta) - c,
            "kP": m * (omega**2 + 2 * xi * omega * beta) - k,
            "kI": m * omega**2 * beta}


def check_exercise_03(m=1.0, c=1.0, k=4.0, xi=0.7, omega=10.0, beta=20.0, xd=1.0,
                      t_end=2.0) -> list[Misprint]:
    """Exercise 3: differentiating the PID closed loop gives m e''' + (c+kD) e'' + (k+kP) e' +
    kI e = 0; the printed second-order form puts kI e beside (k + kP) e.

    Evidence: poles of the simulated closed loop (eigenvalues of the CasADi Jacobian of its
    right-hand side, state x, x', z = int e), and the simulated e(t) against each form's solution.
    """
    gains = exercise_03_gains(m, c, k, xi, omega, beta)
    kP, kD, kI = gains["kP"], gains["kD"], gains["kI"]

    def law(t, s):  # f = -kP e - kD x' - kI int e,  z' = e
        e = s[0] - xd
        return -kP * e - kD * s[1] - kI * s[2], [e]

    s = ca.SX.sym("s", 3)
    f, dz = law(0, [s[0], s[1], s[2]])
    rhs = ca.vertcat(s[1], (f - c * s[1] - k * s[0]) / m, dz[0])
    A = np.array(ca.Function("A", [s], [ca.jacobian(rhs, s)])(np.zeros(3)))
    sim_poles = np.linalg.eigvals(A)
    correct = np.roots([m, c + kD, k + kP, kI])
    printed = np.roots([m, c + kD, k + kP + kI])

    def srt(p):
        return tuple(sorted(np.asarray(p, complex), key=lambda z: (round(z.real, 9), z.imag)))

    sol = _simulate_msd(m, c, k, law, [0.0, 0.0, 0.0], t_end)
    t = np.linspace(0, t_end, 401)
    e_sim = sol.sol(t)[0] - xd
    # each form from the same e(0) = -xd, e'(0) = 0 (and e''(0) = kP xd / m for the third order)
    third = _solve_ivp(lambda t, y: [y[1], y[2], -((c + kD) * y[2] + (k + kP) * y[1] + kI * y[0]) / m],
                      (0, t_end), [-xd, 0.0, kP * xd / m], t_eval=t, method="DOP853",
                      rtol=1e-11, atol=1e-13).y[0]
    second = _solve_ivp(lambda t, y: [y[1], -((c + kD) * y[1] + (k + kP + kI) * y[0]) / m],
                       (0, t_end), [-xd, 0.0], t_eval=t, method="DOP853",
                       rtol=1e-11, atol=1e-13).y[0]
    # the printed form has two poles, the closed loop three: compare as sorted tuples
    printed_ok = len(printed) == len(sim_poles) and _agrees(srt(printed), srt(sim_poles), 1e-6, 1e-6)
    match = _agrees(srt(correct), srt(sim_poles), 1e-8, 1e-8) and not printed_ok
    return [Misprint(
        "ex03_closed_loop", "exercise 3, closed-loop error equation",
        "m e'' + (c + kD) e' + (k + kP) e + kI e = 0",
        "m e''' + (c + kD) e'' + (k + kP) e' + kI e = 0",
        _clean(srt(printed)), _clean(srt(correct)),
        "eigenvalues of the simulated closed loop (CasADi Jacobian) and the simulated e(t)",
        bool(match and np.abs(e_sim - third).max() < 1e-6), _clean(srt(sim_poles)),
        note=f"values are the poles with the matched gains kP = {kP:g}, kD = {kD:g}, kI = {kI:g} "
        f"(m = {m:g}, c = {c:g}, k = {k:g}, xi = {xi:g}, omega = {omega:g}, beta = {beta:g}). "
        "The exercise also calls the law 'modified PD' although it is PID.",
        evidence={**gains, "max_abs_e_sim_minus_third_order": _clean(np.abs(e_sim - third).max()),
                  "max_abs_e_sim_minus_printed": _clean(np.abs(e_sim - second).max()),
                  "t_end": t_end})]


# ---- helpers for the pole / stability checks -----------------------------------------------------
def _sorted_poles(p) -> tuple:
    """Poles sorted by real part, then imaginary part (complex kept only if some are complex)."""
    p = np.asarray(p, complex)
    p = p[np.lexsort((p.imag.round(9), p.real.round(9)))]
    return tuple(p if np.any(np.abs(p.imag) > 1e-12) else p.real)


def _quad_poles(coeffs) -> tuple:
    """Roots of a0 s^2 + a1 s + a2 by the quadratic formula: exact for a double root, where
    numpy.roots / eigvals scatter by ~sqrt(eps)."""
    a0, a1, a2 = (float(np.real(c)) for c in coeffs)
    disc = np.sqrt(complex(a1**2 - 4 * a0 * a2))
    return _sorted_poles([(-a1 + disc) / (2 * a0), (-a1 - disc) / (2 * a0)])


def _charpoly2(B) -> tuple:
    """det(s I - B) = s^2 - tr(B) s + det(B) of a 2x2 matrix, from its entries (numpy.poly goes
    through the eigenvalues and loses ~sqrt(eps) at a double root)."""
    B = np.asarray(B, float)
    return 1.0, -(B[0, 0] + B[1, 1]), B[0, 0] * B[1, 1] - B[0, 1] * B[1, 0]


def _jacobian(rhs, s, at) -> np.ndarray:
    """Numeric CasADi Jacobian d rhs / d s at ``at``."""
    return np.array(ca.Function("J", [s], [ca.jacobian(rhs, s)])(at))


def _max_re(p) -> float:
    return float(np.max(np.real(np.asarray(p, complex))))


# ---- (15.4), (15.8), (15.105): sign of the feedback terms (Example 387) ------------------------
#: Example 387 data as chosen in problems/example_387.yaml (the text gives no numbers).
EX387 = dict(m=1.0, c=1.0, k=4.0, kP=100.0, kD=20.0)


def check_eq15_8(m=EX387["m"], c=EX387["c"], k=EX387["k"], kP=EX387["kP"], kD=EX387["kD"],
                 e0=0.01, duration=2.0, t_end=1.0) -> list[Misprint]:
    """(15.8) f = f_c + kD e' + kP e with e = x - x_d is positive feedback: with plant = model the
    error obeys m e'' + (c - kD) e' + (k - kP) e = 0; f = f_c - kD e' - kP e gives
    m e'' + (c + kD) e' + (k + kP) e = 0. (15.4) and (15.105) print the same signs.

    Evidence: closed-loop poles = eigenvalues of the CasADi Jacobian of plant (15.6) + each law
    (f_c from (15.7) on a cubic x_d), checked against the roots of the derived error polynomial
    (quadratic formula); the slope df/dx of each law (the feedback principle after (15.5) wants
    it negative); and the simulated error from e(0) = e0 along the cubic 0 -> 1 in ``duration``.
    Reference: the stability condition stated after (15.39), all poles with Re < 0.
    """
    x, v = ca.SX.sym("x"), ca.SX.sym("v")
    xd, vd, ad = ca.SX.sym("xd"), ca.SX.sym("vd"), ca.SX.sym("ad")
    fc = m * ad + c * vd + k * xd                                            # (15.7)
    e, ed = x - xd, v - vd
    laws = {"printed": fc + kD * ed + kP * e, "correct": fc - kD * ed - kP * e}
    s = ca.vertcat(x, v)
    poles, derived, slope, e_end = {}, {}, {}, {}

    def ref(t):  # cubic x_d = 3 tau^2 - 2 tau^3, tau = t / duration (its derivatives)
        tau = min(t / duration, 1.0)
        inside = t < duration
        return (3 * tau**2 - 2 * tau**3, (6 * tau - 6 * tau**2) / duration * inside,
                (6 - 12 * tau) / duration**2 * inside)

    for name, f in laws.items():
        rhs = ca.vertcat(v, (f - c * v - k * x) / m)                          # (15.6)
        J = ca.Function("J", [s, xd, vd, ad], [ca.jacobian(rhs, s)])
        A = np.array(J([0.3, -0.2], 0.7, 0.1, -0.4))   # any state and x_d: the loop is linear
        poles[name] = _sorted_poles(np.linalg.eigvals(A))
        sign = 1 if name == "printed" else -1
        derived[name] = _quad_poles([m, c - sign * kD, k - sign * kP])
        slope[name] = float(ca.Function("df", [x, v, xd, vd, ad], [ca.jacobian(f, x)])(0, 0, 0, 0, 0))
        law = ca.Function("f", [x, v, xd, vd, ad], [f])

        def rhs_num(t, y, law=law):
            r = ref(t)
            return [y[1], (float(law(y[0], y[1], *r)) - c * y[1] - k * y[0]) / m]

        sol = _solve_ivp(rhs_num, (0, t_end), [e0, 0.0], method="DOP853", rtol=1e-10, atol=1e-12)
        e_end[name] = float(sol.y[0, -1] - ref(t_end)[0])
    consistent = all(_agrees(poles[n], derived[n], 1e-9, 1e-9) for n in laws)
    detected = bool(consistent and _max_re(poles["printed"]) > 0 > _max_re(poles["correct"])
                    and slope["printed"] > 0 > slope["correct"]
                    and abs(e_end["printed"]) > 100 * e0 > 100 * abs(e_end["correct"]))
    return [Misprint(
        "eq15_8_feedback_sign", "(15.4), (15.8), (15.105) feedback terms",
        "f = f_c + kD e' + kP e,  e = x - x_d", "f = f_c - kD e' - kP e,  e = x - x_d",
        _clean(poles["printed"]), _clean(poles["correct"]),
        "stability after (15.39): poles of casadi.jacobian(plant (15.6) + law); simulation",
        detected, None,
        note=f"values are the closed-loop poles with plant = model, m = {m:g}, c = {c:g}, "
        f"k = {k:g}, kP = {kP:g}, kD = {kD:g} (Example 387 data); the printed law gives "
        "m e'' + (c - kD) e' + (k - kP) e = 0. (15.5) and (15.106) inherit the signs.",
        evidence={"poles_from_derived_error_equation": {n: _clean(p) for n, p in derived.items()},
                  "df_dx": slope, "e0": e0, "t_end": t_end,
                  "e_simulated_at_t_end": {n: _clean(v) for n, v in e_end.items()}})]


# ---- (15.91): sign of the integral term (Example 395) --------------------------------------------
def check_eq15_91(params=EX395, xi=0.7, omega=10.0, beta=20.0, de0=-0.1, t_end=3.0) -> list[Misprint]:
    """(15.91) Q = Q_c - kD e' - kP e + kI int(e), e = q - q_d: the integral enters with the
    opposite sign of the P and D terms. Linearised at pi/2 (zero gravity stiffness) the closed
    loop is I s^3 + (c + kD) s^2 + kP s - kI (printed), a root in the right half plane; with
    - kI int(e) it is I s^3 + (c + kD) s^2 + kP s + kI.

    Evidence: poles = eigenvalues of the CasADi Jacobian of the nonlinear pendulum (15.83)-(15.84)
    under each law, state (x1, x2, int e), at (pi/2, 0, 0); checked against numpy.roots of the
    cubic; and a nonlinear simulation from 0.1 rad below pi/2. Gains by pole placement
    (exercise_03_gains with m = I, k = 0): kP = 26.6, kD = 2.37, kI = 140.
    """
    pend = Pendulum(dict(params))
    p = pend.params
    gains = exercise_03_gains(p["I"], p["c"], 0.0, xi, omega, beta)
    kP, kD, kI = gains["kP"], gains["kD"], gains["kI"]
    Qc = p["m"] * p["g"] * p["l"]                                            # (15.87)
    s = ca.SX.sym("s", 3)
    e, ed, z = s[0] - np.pi / 2, s[1], s[2]                                  # (15.92)
    poles, cubic, e_end = {}, {}, {}
    for name, sign in (("printed", +1), ("correct", -1)):
        Q = Qc - kD * ed - kP * e + sign * kI * z
        rhs = ca.vertcat(pend.fn.ode(s[:2], Q), e)
        poles[name] = _sorted_poles(np.linalg.eigvals(_jacobian(rhs, s, [np.pi / 2, 0, 0])))
        cubic[name] = _sorted_poles(np.roots([p["I"], p["c"] + kD, kP, -sign * kI]))
        f = ca.Function("f", [s], [rhs])
        sol = _solve_ivp(lambda t, y, f=f: np.array(f(y)).ravel(), (0, t_end),
                        [np.pi / 2 + de0, 0.0, 0.0], method="DOP853", rtol=1e-10, atol=1e-12)
        e_end[name] = float(sol.y[0, -1] - np.pi / 2)
    consistent = all(_agrees(poles[n], cubic[n], 1e-8, 1e-8) for n in poles)
    detected = bool(consistent and _max_re(poles["printed"]) > 0 > _max_re(poles["correct"])
                    and abs(e_end["printed"]) > abs(de0) > 1e3 * abs(e_end["correct"]))
    return [Misprint(
        "eq15_91_integral_sign", "(15.91) integral term",
        "Q = Q_c - kD e' - kP e + kI int(e)", "Q = Q_c - kD e' - kP e - kI int(e)",
        _clean(poles["printed"]), _clean(poles["correct"]),
        "stability after (15.39): poles of casadi.jacobian((15.83)-(15.84) + law); simulation",
        detected, None,
        note=f"values are the closed-loop poles at the operating point (15.86)-(15.87) with the "
        f"data (15.88), kP = {kP:.4g}, kD = {kD:.4g}, kI = {kI:.4g} (poles placed at -20, "
        "-7 +- 7.14i).",
        evidence={**{k_: _clean(v) for k_, v in gains.items()},
                  "poles_from_cubic": {n: _clean(v) for n, v in cubic.items()},
                  "initial_error": de0, "t_end": t_end,
                  "e_simulated_at_t_end": {n: _clean(v) for n, v in e_end.items()}})]


# ---- (15.96): sign of kP after substituting (15.93) into (15.95) (Example 396) -------------------
def check_eq15_96(kP=100.0, kD=20.0, q_set=1.0, params=EX394,
                  q2r=EX05_Q, qd2r=EX05_QD, q2r_set=(np.pi / 4, np.pi / 4)) -> list[Misprint]:
    """(15.96) prints D q'' + C q' + G + kD (q' - q_d') - kP (q - q_d) = 0; (15.93) in (15.95)
    gives + kP (q - q_d).

    Evidence: (a) a unit mass with no gravity or spring (MassSpringDamper m = 1, c = k = 0) under
    the law (15.93) at a set point: the true closed-loop poles (eigenvalues of the CasADi Jacobian,
    the reference) against the poles of each form of (15.96); (b) on Example 396's 2R arm
    (Example 394 data, gravity), the residual of each form of (15.96) with q'' from the arm's
    forward dynamics under (15.93): the corrected form is satisfied, the printed one is off by
    2 kP (q - q_d).
    """
    from pipeline.robots.textbook import MassSpringDamper

    unit = MassSpringDamper(dict(m=1.0, c=0.0, k=0.0))
    s = ca.SX.sym("s", 2)
    Q = -kD * s[1] - kP * (s[0] - q_set)                                     # (15.93), q_d' = 0
    A = _jacobian(unit.fn.ode(s, Q), s, [q_set, 0.0])
    ref = _quad_poles(_charpoly2(A))
    printed, correct = _quad_poles([1.0, kD, -kP]), _quad_poles([1.0, kD, kP])

    arm = Planar2R(dict(params))
    q, qd, qs = (np.asarray(v, float) for v in (q2r, qd2r, q2r_set))
    Q2 = -kD * qd - kP * (q - qs)                                            # (15.93)
    qdd = arm.forward_dynamics(q, qd, Q2)
    lhs = arm.D(q) @ qdd + arm.C(q, qd) @ qd + arm.G(q) + kD * qd            # (15.95) + kD e'
    resid = {"printed": lhs - kP * (q - qs), "correct": lhs + kP * (q - qs)}
    detected = bool(_detected(printed, correct, ref)
                    and _max_re(printed) > 0 > _max_re(correct)
                    and np.abs(resid["correct"]).max() < 1e-9
                    and np.abs(resid["printed"]).max() > 1e-3)
    return [Misprint(
        "eq15_96_kP_sign", "(15.96) proportional term",
        "D q'' + C q' + G + kD (q' - q_d') - kP (q - q_d) = 0",
        "D q'' + C q' + G + kD (q' - q_d') + kP (q - q_d) = 0",
        _clean(printed), _clean(correct),
        "eigenvalues of the casadi.jacobian of a unit mass under (15.93); residual on the 2R arm",
        detected, _clean(ref),
        note=f"values are the poles of each form for a unit mass without gravity, kP = {kP:g}, "
        f"kD = {kD:g}: the printed form makes q_d unstable. On Example 396's arm the printed "
        "form's residual is 2 kP (q - q_d).",
        evidence={"2r_q": _clean(q), "2r_qd": _clean(qd), "2r_q_d": _clean(qs),
                  "2r_residual": {n: _clean(r) for n, r in resid.items()},
                  "2r_minus_2kP_e": _clean(-2 * kP * (q - qs))})]


# ---- text after (15.41): the critically damped choice is xi_i = 1 --------------------------------
def check_eq15_41_xi(omega=(20.0,), t_end=1.0) -> list[Misprint]:
    """After (15.41) the text picks xi_i = 0 for a critically damped joint; xi_i = 1 is.

    Evidence: the xi at which the two eigenvalues of each joint's block of (15.36) (with (15.40),
    (15.41)) coincide, found by scipy brentq on the discriminant of det(s I - A) (the
    reference); the eigenvalues for xi = 0 (purely imaginary: undamped) and xi = 1 (a double
    real root -omega); and the simulated error of (15.38) with xi = 0, which does not decay.
    """
    from scipy.optimize import brentq

    w = np.asarray(omega, float)
    n = len(w)

    def A_of(xi):                                                            # (15.36)
        return np.block([[np.zeros((n, n)), np.eye(n)],
                         [-np.diag(w**2), -np.diag(2 * xi * w)]])

    def block_poly(xi, i):  # characteristic polynomial of joint i's 2x2 block of (15.36)
        idx = [i, n + i]
        return _charpoly2(A_of(xi)[np.ix_(idx, idx)])

    def disc(xi, i):
        _, a1, a2 = block_poly(xi, i)
        return a1**2 - 4 * a2

    xi_crit = [brentq(disc, 0.0, 10.0, args=(i,), xtol=1e-15, rtol=1e-15) for i in range(n)]
    eig = {x: [_quad_poles(block_poly(x, i)) for i in range(n)] for x in (0.0, 1.0)}
    eig_full = {x: _sorted_poles(np.linalg.eigvals(A_of(x))) for x in (0.0, 1.0)}
    period = 2 * np.pi / w.min()
    t_end = max(t_end, 2 * period)  # at least two periods of the slowest joint
    sol = _solve_ivp(lambda t, y: A_of(0.0) @ y, (0, t_end), np.r_[np.ones(n), np.zeros(n)],
                    method="DOP853", rtol=1e-11, atol=1e-13, dense_output=True)
    tail = sol.sol(np.linspace(t_end - period, t_end, 2001))[:n]
    amp_ratio = float(np.abs(tail).max(axis=1).min())     # e(0) = 1: no decay means ~1
    detected = bool(_detected(0.0, 1.0, xi_crit)
                    and all(_max_re(p) == 0 for p in eig[0.0])
                    and all(abs(disc(1.0, i)) <= 1e-12 * (2 * w[i]) ** 2      # double root
                            and _agrees(np.real(eig[1.0][i]), -w[i]) for i in range(n))
                    and amp_ratio > 0.999)
    return [Misprint(
        "eq15_41_critical_xi", "text after (15.41), critical damping",
        "xi_i = 0 (critically damped)", "xi_i = 1 (critically damped)",
        0.0, 1.0, "scipy brentq: xi where the eigenvalues of (15.36) coincide", detected,
        _clean(xi_crit if n > 1 else xi_crit[0]),
        note=f"omega = {tuple(w.tolist())}; xi = 0 gives eigenvalues +-i omega (an undamped, "
        "never decaying error), xi = 1 the double eigenvalue -omega.",
        evidence={"eigenvalues_xi_0": [_clean(p) for p in eig[0.0]],
                  "eigenvalues_xi_1": [_clean(p) for p in eig[1.0]],
                  "numpy_eigvals_xi_0": _clean(eig_full[0.0]),
                  "numpy_eigvals_xi_1": _clean(eig_full[1.0]),
                  "xi_0_error_amplitude_last_period_over_e0": _clean(amp_ratio),
                  "t_end": float(t_end)})]


# ---- (15.49): m lambda^2 against the monic (15.46) (Example 392) ---------------------------------
def check_eq15_49(m_probe=2.0, c=0.5, k=4.0, kD=4.0, kP=3.0) -> list[Misprint]:
    """(15.49) m l^2 + kD l + kP = 0 is not the characteristic equation of (15.46), which is
    monic: the computed force law (15.44) cancels the mass. Identical only for m = 1.

    Reference: eigenvalues of the CasADi Jacobian of plant (15.43) with mass ``m_probe`` under
    (15.44) (plant = model), in the error state (e, e').
    """
    def poles(m):
        x, v, xd, vd, ad = (ca.SX.sym(n_) for n_ in ("x", "v", "xd", "vd", "ad"))
        e, ed = x - xd, v - vd
        f = m * (ad - kD * ed - kP * e) + c * v + k * x                     # (15.44)
        acc = (f - c * v - k * x) / m                                        # (15.43)
        es, eds = ca.SX.sym("e"), ca.SX.sym("ed")
        # error state: x = xd + e, v = vd + ed;  e'' = acc - ad
        rhs = ca.substitute(ca.vertcat(v - vd, acc - ad), ca.vertcat(x, v),
                            ca.vertcat(xd + es, vd + eds))
        s = ca.vertcat(es, eds)
        J = ca.Function("J", [s, xd, vd, ad], [ca.jacobian(rhs, s)])
        A = np.array(J([0.1, 0.0], 0.5, 0.2, -0.3))
        return _quad_poles(_charpoly2(A)), _quad_poles([m, kD, kP]), _quad_poles([1.0, kD, kP])

    ref, printed, correct = poles(m_probe)
    ref1, printed1, correct1 = poles(1.0)
    detected = bool(_detected(printed, correct, ref) and _agrees(printed1, ref1)
                    and _agrees(correct1, ref1))
    return [Misprint(
        "eq15_49_monic", "(15.49) characteristic equation",
        "m lambda^2 + kD lambda + kP = 0", "lambda^2 + kD lambda + kP = 0",
        _clean(printed), _clean(correct),
        "eigenvalues of the casadi.jacobian of plant (15.43) under (15.44), error state",
        detected, _clean(ref),
        note=f"values are the roots at the probe m = {m_probe:g} (kD = {kD:g}, kP = {kP:g}); "
        "for m = 1, as in our Example 392 data, both forms give the same roots.",
        evidence={"m_probe": m_probe, "roots_at_m_1": {"printed": _clean(printed1),
                  "correct": _clean(correct1), "reference": _clean(ref1)}})]


# ---- registry -------------------------------------------------------------------------------------
CHECKS: dict[str, Callable[..., list[Misprint]]] = {
    "ex394_D11": check_ex394_D11, "ex394_D22": check_ex394_D22, "ex394_C12_C21": check_ex394_C,
    "eq15_48_roots": check_eq15_48, "ex395_jacobian": check_ex395_jacobian,
    "eq15_100_damping_sign": check_eq15_100, "ex02_rhs_sign": check_exercise_02,
    "ex03_closed_loop": check_exercise_03, "eq15_8_feedback_sign": check_eq15_8,
    "eq15_91_integral_sign": check_eq15_91, "eq15_96_kP_sign": check_eq15_96,
    "eq15_41_critical_xi": check_eq15_41_xi, "eq15_49_monic": check_eq15_49,
}
"""Check name -> function with default (chapter) data returning a list of Misprint."""


def all_misprints() -> list[Misprint]:
    """Every misprint record with the chapter's data, once each, in CHECKS order."""
    return [m for fn in CHECKS.values() for m in fn()]
