"""The chapter's misprints, detected numerically rather than copied.

Each check evaluates the formula as printed and the corrected one, and compares both with an
independent reference: Pinocchio (crba, nonLinearEffects), CasADi's AD Jacobian, numpy's
polynomial roots, a simulation of the plant under the control law (scipy solve_ivp), or an
energy balance. A record is ``detected`` when the printed value disagrees with the reference
and the corrected value agrees with it. Pure module: no I/O, deterministic.

Use :func:`misprints_for` with a problem id (the problem file's stem) or :func:`all_misprints`.
Values below 1e-12 in magnitude are reported as 0; complex values stay complex in the record
and become ``[re, im]`` pairs in :meth:`Misprint.to_dict`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Mapping

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from pipeline.robots.pin_equivalents import pinocchio_equivalent
from pipeline.robots.textbook import InvertedPendulum, Pendulum, Planar2R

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
        return {k: _jsonable(getattr(self, k)) for k in self.__dataclass_fields__}


def _jsonable(x):
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (complex, np.complexfloating)):
        return [float(x.real), float(x.imag)]
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    return x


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
        sol = solve_ivp(lambda t, x: [x[1], a(x[0], x[1])], (0, t_end), [theta, theta_d],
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
    return solve_ivp(rhs, (0, t_end), x0, method="DOP853", rtol=1e-11, atol=1e-13,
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
    third = solve_ivp(lambda t, y: [y[1], y[2], -((c + kD) * y[2] + (k + kP) * y[1] + kI * y[0]) / m],
                      (0, t_end), [-xd, 0.0, kP * xd / m], t_eval=t, method="DOP853",
                      rtol=1e-11, atol=1e-13).y[0]
    second = solve_ivp(lambda t, y: [y[1], -((c + kD) * y[1] + (k + kP + kI) * y[0]) / m],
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


# ---- registry -------------------------------------------------------------------------------------
CHECKS = {
    "ex394_D11": check_ex394_D11, "ex394_D22": check_ex394_D22, "ex394_C12_C21": check_ex394_C,
    "eq15_48_roots": check_eq15_48, "ex395_jacobian": check_ex395_jacobian,
    "eq15_100_damping_sign": check_eq15_100, "ex02_rhs_sign": check_exercise_02,
    "ex03_closed_loop": check_exercise_03,
}
"""Check name -> function with default (chapter) data returning a list of Misprint."""

_EX394 = ("ex394_D11", "ex394_D22", "ex394_C12_C21")
PROBLEM_CHECKS = {
    "example_392": ("eq15_48_roots",),
    "example_394": _EX394,
    "exercise_05": _EX394,            # uses the Example 394 form, corrected
    "example_395": ("ex395_jacobian",),
    "exercise_06": ("eq15_100_damping_sign",),
    "exercise_10": ("eq15_100_damping_sign",),  # the manipulator of (15.100), via exercise 6
    "exercise_02": ("ex02_rhs_sign",),
    "exercise_03": ("ex03_closed_loop",),
}
"""Problem id -> checks. Problems not listed (e.g. example_393, whose (15.50)-(15.54) check out)
meet none of the listed misprints."""


@lru_cache(maxsize=None)
def _run(check: str) -> tuple[Misprint, ...]:
    return tuple(CHECKS[check]())


def misprints_for(problem_id: str) -> list[Misprint]:
    """The misprints a problem meets, each checked numerically with the chapter's data.

    Parameters
    ----------
    problem_id : str
        The problem file's stem, e.g. ``'example_394'``; unknown ids give ``[]``.
    """
    return [m for check in PROBLEM_CHECKS.get(problem_id, ()) for m in _run(check)]


def all_misprints() -> list[Misprint]:
    """Every misprint record, once each, in CHECKS order."""
    return [m for check in CHECKS for m in _run(check)]
