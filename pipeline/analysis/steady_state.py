"""Steady-state error of a mass-spring-damper under P / PD / modified-PD / PID feedback.

Plant (15.6), (15.11):  m x'' + c x' + k x = f,  error e = x - xd (15.45), step xd = const.

Exercise 2 (modified PD, derived here, not taken from the chapter):

    f = -kP e - kD x'
    closed loop in x:   m x'' + (c + kD) x' + (k + kP) x = kP xd
    substitute x = e + xd (xd constant, so x' = e', x'' = e''):
                        m e'' + (c + kD) e' + (k + kP) e = kP xd - (k + kP) xd = -k xd
    steady state (e'' = e' = 0, closed loop asymptotically stable):
                        e_ss = -k xd / (k + kP)

The chapter prints the right-hand side of the error equation as "+k x_D"; the sign is wrong
(see :func:`error_equation`, which returns both).  Because xd is constant, the PD law on the
error (15.9), f = -kD e' - kP e, gives the same closed loop as the modified PD law for t > 0.

With an integral term, f = -kP e - kD x' - kI int_0^t e dt, differentiating the closed loop once
gives m e''' + (c + kD) e'' + (k + kP) e' + kI e = 0 (see pole_placement.py), so a stable PID
loop drives a step error to zero.

Units: m kg, c N s/m, k N/m, kP N/m, kD N s/m, kI N/(m s), xd and e in m, t in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.spec.faults import SolverError  # a RuntimeError: callers' except clauses still hold

__all__ = [
    "ErrorEquation",
    "StepError",
    "error_equation",
    "error_equation_rhs",
    "printed_error_equation_rhs",
    "steady_state_error_pd",
    "step_steady_state_error",
    "simulate_step_error",
    "steady_state_error_simulated",
]


# solve_ivp's rtol and atol for simulate_step_error
STEP_TOL = 1e-12


def _finite(**kw) -> None:
    for name, v in kw.items():
        if not math.isfinite(float(v)):
            raise ValueError(f"{name}: must be finite, got {v!r}")


def _check_plant(m, c, k) -> None:
    _finite(m=m, c=c, k=k)
    if float(m) <= 0.0:
        raise ValueError(f"m: must be > 0, got {m!r}")


@dataclass(frozen=True)
class ErrorEquation:
    """Error equation of exercise 2: lhs[0] e'' + lhs[1] e' + lhs[2] e = rhs.

    Attributes
    ----------
    lhs : tuple of float, length 3
        (m, c + kD, k + kP): kg, N s/m, N/m.
    rhs : float
        Correct right-hand side -k xd, in N (derived in the module docstring).
    printed_rhs : float
        The chapter's printed right-hand side "k x_D" evaluated, in N (a misprint).
    """

    lhs: tuple
    rhs: float
    printed_rhs: float


def error_equation_rhs(k: float, xd: float = 1.0) -> float:
    """Correct right-hand side of exercise 2's error equation: -k xd (N).

    Parameters
    ----------
    k : float
        Plant stiffness in N/m.
    xd : float
        Step size of the desired position in m.

    Returns
    -------
    float
        -k * xd, from m e'' + (c+kD) e' + (k+kP) e = kP xd - (k+kP) xd.
    """
    _finite(k=k, xd=xd)
    return -float(k) * float(xd)  # kP xd - (k + kP) xd = -k xd


def printed_error_equation_rhs(k: float, xd: float = 1.0) -> float:
    """The chapter's printed right-hand side of exercise 2, "k x_D", evaluated (N). A misprint.

    Parameters
    ----------
    k : float
        Plant stiffness in N/m.
    xd : float
        Step size in m.

    Returns
    -------
    float
        +k * xd (opposite sign to :func:`error_equation_rhs`).
    """
    _finite(k=k, xd=xd)
    return float(k) * float(xd)


def error_equation(m: float, c: float, k: float, kP: float, kD: float, xd: float = 1.0
                   ) -> ErrorEquation:
    """Coefficients of exercise 2's error equation, correct and as printed.

    Parameters
    ----------
    m, c, k : float
        Plant mass (kg), damping (N s/m), stiffness (N/m).
    kP, kD : float
        Proportional (N/m) and derivative (N s/m) gains of f = -kP e - kD x'.
    xd : float
        Step size in m.

    Returns
    -------
    ErrorEquation
    """
    _check_plant(m, c, k)
    _finite(kP=kP, kD=kD, xd=xd)
    lhs = (float(m), float(c) + float(kD), float(k) + float(kP))
    return ErrorEquation(lhs=lhs, rhs=error_equation_rhs(k, xd),
                         printed_rhs=printed_error_equation_rhs(k, xd))


def _hurwitz(coeffs) -> bool:
    """Routh-Hurwitz test for real polynomials of degree 1..3 (highest power first)."""
    a = [float(v) for v in coeffs]
    if a[0] < 0.0:
        a = [-v for v in a]
    if len(a) == 2:
        return a[0] > 0.0 and a[1] > 0.0
    if len(a) == 3:
        return all(v > 0.0 for v in a)
    if len(a) == 4:
        # a0 s^3 + a1 s^2 + a2 s + a3: all > 0 and a1 a2 > a0 a3
        return all(v > 0.0 for v in a) and a[1] * a[2] > a[0] * a[3]
    raise ValueError("degree 1..3 only")


def steady_state_error_pd(m: float, c: float, k: float, kP: float, kD: float,
                          xd: float = 1.0) -> float:
    """Closed-form steady-state step error of exercise 2: e_ss = -k xd / (k + kP) (m).

    Parameters
    ----------
    m, c, k : float
        Plant mass (kg), damping (N s/m), stiffness (N/m).
    kP, kD : float
        Gains of f = -kP e - kD x' (N/m, N s/m).
    xd : float
        Step size in m.

    Returns
    -------
    float
        e_ss in m; from m e'' + (c+kD) e' + (k+kP) e = -k xd with e'' = e' = 0.

    Raises
    ------
    ValueError
        If the closed loop m s^2 + (c+kD) s + (k+kP) is not asymptotically stable
        (no steady state exists).
    """
    _check_plant(m, c, k)
    _finite(kP=kP, kD=kD, xd=xd)
    a1, a0 = float(c) + float(kD), float(k) + float(kP)
    if not _hurwitz([float(m), a1, a0]):
        raise ValueError(f"closed loop not asymptotically stable: c+kD={a1!r}, k+kP={a0!r}"
                         " (both must be > 0)")
    return -float(k) * float(xd) / a0  # e_ss = kP xd/(k+kP) - xd


@dataclass(frozen=True)
class StepError:
    """Steady-state error of the plant under a feedback law for a step xd.

    Attributes
    ----------
    controller : str
        "P", "PD", "PI", "PID", "D", "I", "ID" or "none" (which gains are nonzero).
    value : float
        e_ss in m; NaN when ``stable`` is False (no steady state).
    stable : bool
        Whether the closed loop is asymptotically stable (Routh-Hurwitz).
    char_poly : tuple of float
        Closed-loop characteristic polynomial, highest power first:
        (m, c+kD, k+kP) without integral action, (m, c+kD, k+kP, kI) with it.
    formula : str
        The expression used for ``value`` (ASCII).
    """

    controller: str
    value: float
    stable: bool
    char_poly: tuple
    formula: str


def step_steady_state_error(m: float, c: float, k: float, kP: float = 0.0, kD: float = 0.0,
                            kI: float = 0.0, xd: float = 1.0) -> StepError:
    """Steady-state step error for f = -kP e - kD x' - kI int e dt (any subset of the terms).

    Parameters
    ----------
    m, c, k : float
        Plant mass (kg), damping (N s/m), stiffness (N/m).
    kP, kD, kI : float
        Gains (N/m, N s/m, N/(m s)); zero means the term is absent.
    xd : float
        Step size in m.

    Returns
    -------
    StepError
        Without integral action e_ss = -k xd / (k + kP) (P, PD, D, none);
        with kI != 0 and a stable loop e_ss = 0 (the integral state absorbs the offset).
    """
    _check_plant(m, c, k)
    _finite(kP=kP, kD=kD, kI=kI, xd=xd)
    m, c, k, kP, kD, kI, xd = (float(v) for v in (m, c, k, kP, kD, kI, xd))
    name = "".join(s for s, g in (("P", kP), ("I", kI), ("D", kD)) if g != 0.0) or "none"
    if kI != 0.0:
        poly: tuple[float, ...] = (m, c + kD, k + kP, kI)  # m e''' + (c+kD) e'' + (k+kP) e' + kI e = 0
        stable = _hurwitz(poly)
        return StepError(name, 0.0 if stable else float("nan"), stable, poly, "0")
    poly = (m, c + kD, k + kP)  # m e'' + (c+kD) e' + (k+kP) e = -k xd
    stable = _hurwitz(poly)
    value = -k * xd / (k + kP) if stable else float("nan")
    return StepError(name, value, stable, poly, "-k*xd/(k+kP)")


def simulate_step_error(m: float, c: float, k: float, kP: float, kD: float, t,
                        kI: float = 0.0, xd: float = 1.0) -> np.ndarray:
    """Simulated error e(t) = x(t) - xd of the closed loop, from rest at x = 0.

    Integrates m x'' + c x' + k x = -kP e - kD x' - kI z, z' = e, with x(0) = x'(0) = z(0) = 0,
    using solve_ivp DOP853 at rtol = atol = 1e-12 (``STEP_TOL``: tight enough that the result
    stands in for the closed form in the tests).

    Parameters
    ----------
    m, c, k : float
        Plant mass (kg), damping (N s/m), stiffness (N/m).
    kP, kD : float
        Gains (N/m, N s/m).
    t : float or array_like, shape (N,)
        Output times in s (>= 0, any order).
    kI : float
        Integral gain N/(m s) (0: modified PD of exercise 2).
    xd : float
        Step size in m.

    Returns
    -------
    numpy.ndarray, same shape as ``t``
        e(t) in m.
    """
    _check_plant(m, c, k)
    _finite(kP=kP, kD=kD, kI=kI, xd=xd)
    m, c, k, kP, kD, kI, xd = (float(v) for v in (m, c, k, kP, kD, kI, xd))
    t_arr = np.asarray(t, dtype=float)
    flat = t_arr.ravel()
    if flat.size == 0:
        return np.empty_like(t_arr)
    if not np.all(np.isfinite(flat)) or np.any(flat < 0.0):
        raise ValueError("t: all times must be finite and >= 0")
    order = np.argsort(flat, kind="stable")
    ts = flat[order]

    def rhs(_t, y):
        x, v, z = y
        e = x - xd  # (15.45)
        f = -kP * e - kD * v - kI * z  # exercise 2 / 3 control law
        return [v, (f - c * v - k * x) / m, e]  # (15.6)

    out = np.empty_like(flat)
    if ts[-1] == 0.0:
        out[:] = -xd
    else:
        from scipy.integrate import solve_ivp  # lazy: the plant stages never need scipy

        with np.errstate(all="ignore"):  # a diverging response fails below, with one message
            sol = solve_ivp(rhs, (0.0, float(ts[-1])), [0.0, 0.0, 0.0], method="DOP853",
                            t_eval=ts, rtol=STEP_TOL, atol=STEP_TOL)
        if not sol.success:
            raise SolverError(f"solve_ivp failed: {sol.message}")
        out[order] = sol.y[0] - xd
    return out.reshape(t_arr.shape)


def steady_state_error_simulated(m: float, c: float, k: float, kP: float, kD: float,
                                 t: float = 30.0, kI: float = 0.0, xd: float = 1.0) -> float:
    """Simulated e(t) at one time ``t`` (s), from rest at x = 0 (exercise 2's e_ss_simulated).

    Parameters
    ----------
    m, c, k, kP, kD, kI, xd : float
        As in :func:`simulate_step_error`.
    t : float
        Evaluation time in s (default 30 s).

    Returns
    -------
    float
        e(t) in m.
    """
    return float(simulate_step_error(m, c, k, kP, kD, float(t), kI=kI, xd=xd))
