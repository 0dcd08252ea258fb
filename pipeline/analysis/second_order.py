"""Second-order linear oscillators: roots, damping ratio, natural frequency, free response.

The model is the free (or closed-loop) oscillator

    m x'' + c x' + k x = 0                                          (15.13), (15.15)

where, for a closed loop, ``c`` and ``k`` stand for the apparent damping ``c + kD`` and the
apparent stiffness ``k + kP``.  Units: m in kg, c in N s/m, k in N/m, t in s, x in m, xdot in
m/s (or the rotational equivalents).  Everything here is pure numerics: no I/O, no printing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.spec.faults import SolverError  # a RuntimeError: callers' except clauses still hold

__all__ = [
    "DAMPING_CLASSES",
    "CRITICAL_RTOL",
    "SecondOrder",
    "FreeResponseCoefficients",
    "sort_roots",
    "characteristic_roots",
    "damping",
    "free_response_coefficients",
    "free_response",
    "free_response_numeric",
    "real_form_coefficients",
    "complex_form_coefficients",
]

#: The damping classes returned by :func:`damping` (the categories listed after (15.23)).
DAMPING_CLASSES = ("undamped", "under-damped", "critically-damped", "over-damped", "unstable")

#: Relative tolerance on the discriminant c^2 - 4 m k below which the roots count as a double root.
CRITICAL_RTOL = 1e-12


def sort_roots(z, rtol: float = 1e-9) -> np.ndarray:
    """Sort complex numbers deterministically: by real part, then by imaginary part.

    Real parts that agree to ``rtol`` (relative to the largest modulus, at least 1) are treated
    as equal, so that a conjugate pair whose real parts differ by round-off always comes out as
    (re - i im, re + i im).

    Parameters
    ----------
    z : array_like, shape (n,)
        Numbers to sort (real or complex).
    rtol : float
        Relative quantisation of the real parts used for the ordering only.

    Returns
    -------
    numpy.ndarray of complex128, shape (n,)
        The same values (unchanged), sorted ascending by (real, imag).
    """
    z = np.asarray(z, dtype=complex).ravel()
    if z.size == 0:
        return z
    scale = max(1.0, float(np.max(np.abs(z))))  # mutmut: unobservable(1.0 -> 2.0): the ordering quantum x 2 for |z| < 2
    quantum = rtol * scale
    key_re = np.round(z.real / quantum)
    order = np.lexsort((z.imag, key_re))
    return z[order]


def characteristic_roots(coeffs) -> np.ndarray:
    """Roots of a characteristic polynomial, sorted by real then imaginary part.

    Parameters
    ----------
    coeffs : array_like, shape (n+1,)
        Polynomial coefficients, highest power first, e.g. ``[m, c, k]`` for (15.15)
        or ``[1, 6, 10]`` for (15.26).

    Returns
    -------
    numpy.ndarray of complex128, shape (n,)
        The roots (numpy.roots, i.e. companion-matrix eigenvalues), sorted with
        :func:`sort_roots`.  A double root is only accurate to about sqrt(machine eps).

    Raises
    ------
    ValueError
        If the coefficients are not finite or the polynomial is identically zero.
    """
    c = np.atleast_1d(np.asarray(coeffs, dtype=float))
    if c.ndim != 1 or not np.all(np.isfinite(c)):
        raise ValueError(f"coeffs: must be a finite 1-D sequence, got {coeffs!r}")
    if not np.any(c != 0.0):
        raise ValueError("coeffs: the polynomial is identically zero")
    return sort_roots(np.roots(c))


@dataclass(frozen=True)
class SecondOrder:
    """Characteristics of m x'' + c x' + k x = 0.

    Attributes
    ----------
    omega_n : float
        Natural frequency sqrt(k/m) in rad/s, (15.22).  NaN when k < 0.
    xi : float
        Damping ratio c / (2 sqrt(m k)), dimensionless, (15.23).  NaN when k < 0.
    roots : tuple of complex, length 2
        Roots of m lambda^2 + c lambda + k = 0 from (15.16), in 1/s, sorted by (real, imag).
    damping_class : str
        One of :data:`DAMPING_CLASSES`.
    """

    omega_n: float
    xi: float
    roots: tuple
    damping_class: str


def check_mck(m: float, c: float, k: float) -> tuple[float, float, float]:
    """(m, c, k) as floats, after checking that all are finite and the mass m > 0.

    Raises ValueError naming the coefficient (``m: must be > 0, got -1.0``).
    """
    m, c, k = float(m), float(c), float(k)
    for name, v in (("m", m), ("c", c), ("k", k)):
        if not math.isfinite(v):
            raise ValueError(f"{name}: must be finite, got {v!r}")
    if m <= 0.0:
        raise ValueError(f"m: must be > 0, got {m!r}")
    return m, c, k


def _discriminant(m: float, c: float, k: float) -> tuple[float, bool]:
    """Discriminant c^2 - 4 m k of (15.15) and whether it counts as zero (double root)."""
    disc = c * c - 4.0 * m * k
    scale = max(c * c, abs(4.0 * m * k))  # mutmut: unobservable(4.0 -> 5.0): the double-root tolerance's scale x 1.25
    is_double = abs(disc) <= CRITICAL_RTOL * scale  # mutmut: unobservable(<= -> <): the tie of a 1e-12 tolerance
    return disc, is_double


def _roots_mck(m: float, c: float, k: float) -> tuple[complex, complex]:
    """Roots of m l^2 + c l + k = 0, (15.16), computed without cancellation."""
    disc, is_double = _discriminant(m, c, k)
    if is_double:
        r = -c / (2.0 * m)
        return complex(r, 0.0), complex(r, 0.0)  # mutmut: equivalent(0.0 -> ): complex(x) is complex(x, 0.0)
    if disc > 0.0:  # mutmut: equivalent(> -> >=): disc = 0 is a double root, returned above
        # real distinct roots, (15.24): q = -(c + sign(c) sqrt(disc)) / 2, l1 = q/m, l2 = k/q
        sq = math.sqrt(disc)
        # mutmut: equivalent(c != 0.0 -> (c != 0.0) or True | 0.0 -> 1.0 | 1.0 -> 2.0): only the sign is used, +-0.0 give the same pair
        q = -0.5 * (c + math.copysign(sq, c if c != 0.0 else 1.0))
        r1 = q / m
        r2 = k / q if q != 0.0 else 0.0  # mutmut: equivalent(q != 0.0 -> (q != 0.0) or True | 0.0 -> 1.0): q != 0 when disc > 0
        lo, hi = sorted((r1, r2))
        return complex(lo, 0.0), complex(hi, 0.0)  # mutmut: equivalent(0.0 -> ): complex(x) is complex(x, 0.0)
    # complex pair -a +/- b i, (15.17)-(15.19)
    a = -c / (2.0 * m)
    b = math.sqrt(-disc) / (2.0 * m)
    return complex(a, -b), complex(a, b)


def damping(m: float, c: float, k: float) -> SecondOrder:
    """Natural frequency, damping ratio, roots and damping class of m x'' + c x' + k x = 0.

    Parameters
    ----------
    m : float
        Mass in kg (> 0).
    c : float
        Viscous damping in N s/m (for a closed loop pass c + kD).
    k : float
        Stiffness in N/m (for a closed loop pass k + kP); must be nonzero.

    Returns
    -------
    SecondOrder
        omega_n from (15.22), xi from (15.23), the roots from (15.16), and the class:
        "unstable" if a root has a positive real part (c < 0 or k < 0), "undamped" if c == 0,
        "critically-damped" if abs(c^2 - 4 m k) <= 1e-12 * max(c^2, 4 m k), otherwise
        "under-damped" (xi < 1) or "over-damped" (xi > 1).

    Raises
    ------
    ValueError
        If m <= 0, a value is not finite, or k == 0 (omega_n = 0 leaves xi undefined).
    """
    m, c, k = check_mck(m, c, k)
    if k == 0.0:
        raise ValueError("k: must be nonzero (omega_n = 0 leaves the damping ratio undefined)")
    roots = _roots_mck(m, c, k)
    if k > 0.0:  # mutmut: equivalent(> -> >=): k == 0 was rejected above
        omega_n = math.sqrt(k / m)  # (15.22)
        xi = c / (2.0 * math.sqrt(m * k))  # (15.23)
    else:
        omega_n = float("nan")  # mutmut: equivalent("nan" -> "NAN"): float() reads it case-insensitively
        xi = float("nan")  # mutmut: equivalent("nan" -> "NAN"): float() reads it case-insensitively
    _, is_double = _discriminant(m, c, k)
    if c < 0.0 or k < 0.0:  # mutmut: equivalent(< -> <=): k == 0 was rejected above (c <= 0 is killed by a test)
        cls = "unstable"  # (15.25): a root with Re > 0
    elif c == 0.0:
        cls = "undamped"  # xi = 0: purely imaginary roots
    elif is_double:
        cls = "critically-damped"  # xi = 1: double real root
    elif xi < 1.0:  # mutmut: equivalent(< -> <=): xi == 1 is a double root, classified above
        cls = "under-damped"
    else:
        cls = "over-damped"  # (15.24)
    return SecondOrder(omega_n=omega_n, xi=xi, roots=tuple(roots), damping_class=cls)


@dataclass(frozen=True)
class FreeResponseCoefficients:
    """Constants of the closed-form free response fitted to x(0) = x0, x'(0) = v0.

    Attributes
    ----------
    form : str
        "complex"   x = e^{a t} (A cos b t + B sin b t)              (15.30)
        "double"    x = (A + B t) e^{l t}                            (double root)
        "real"      x = A e^{l1 t} + B e^{l2 t}                      (15.24)
    A, B : float
        The real constants of the chosen form (A in m, B in m, or m/s for "double").
    roots : tuple of complex, length 2
        The characteristic roots (l1, l2), sorted by (real, imag).
    """

    form: str
    A: float
    B: float
    roots: tuple


def free_response_coefficients(m: float, c: float, k: float, x0: float, v0: float
                               ) -> FreeResponseCoefficients:
    """Fit the closed-form free response of m x'' + c x' + k x = 0 to the initial state.

    Parameters
    ----------
    m, c, k : float
        Mass (kg, > 0), damping (N s/m), stiffness (N/m); any sign of c and k.
    x0 : float
        Initial position x(0) in m.
    v0 : float
        Initial velocity x'(0) in m/s.

    Returns
    -------
    FreeResponseCoefficients
    """
    m, c, k = check_mck(m, c, k)
    x0, v0 = float(x0), float(v0)
    r1, r2 = _roots_mck(m, c, k)
    disc, is_double = _discriminant(m, c, k)
    if is_double:
        lam = r1.real
        # x = (A + B t) e^{lam t}: x(0) = A, x'(0) = B + lam A
        return FreeResponseCoefficients("double", x0, v0 - lam * x0, (r1, r2))
    if disc > 0.0:  # mutmut: equivalent(> -> >=): disc = 0 is a double root, returned above
        l1, l2 = r1.real, r2.real
        # (15.24): A + B = x0, l1 A + l2 B = v0
        A = (v0 - l2 * x0) / (l1 - l2)
        B = (l1 * x0 - v0) / (l1 - l2)
        return FreeResponseCoefficients("real", A, B, (r1, r2))
    a, b = r2.real, r2.imag
    # (15.30): x(0) = A, x'(0) = a A + b B
    return FreeResponseCoefficients("complex", x0, (v0 - a * x0) / b, (r1, r2))


def free_response(m: float, c: float, k: float, x0: float, v0: float, t
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form free response of m x'' + c x' + k x = 0.

    Covers complex roots (real form (15.30)), the double root of the critically-damped case,
    and distinct real roots (15.24), including unstable systems.

    Parameters
    ----------
    m, c, k : float
        Mass (kg, > 0), damping (N s/m), stiffness (N/m).
    x0, v0 : float
        Initial position (m) and velocity (m/s) at t = 0.
    t : float or array_like, shape (N,)
        Times in s.

    Returns
    -------
    x, xdot : numpy.ndarray, same shape as ``t``
        Position in m and velocity in m/s.
    """
    co = free_response_coefficients(m, c, k, x0, v0)
    t = np.asarray(t, dtype=float)  # mutmut: equivalent: every formula below is float64 for integer times too
    A, B = co.A, co.B
    if co.form == "double":
        lam = co.roots[0].real  # mutmut: equivalent(0 -> 1): a double root's two entries are equal
        e = np.exp(lam * t)
        x = (A + B * t) * e
        xdot = (B + lam * (A + B * t)) * e
    elif co.form == "real":
        l1, l2 = co.roots[0].real, co.roots[1].real
        e1, e2 = np.exp(l1 * t), np.exp(l2 * t)
        x = A * e1 + B * e2  # (15.24)
        xdot = A * l1 * e1 + B * l2 * e2
    else:
        a, b = co.roots[1].real, co.roots[1].imag
        e = np.exp(a * t)
        cs, sn = np.cos(b * t), np.sin(b * t)
        x = e * (A * cs + B * sn)  # (15.30)
        xdot = e * ((a * A + b * B) * cs + (a * B - b * A) * sn)
    return x, xdot


def free_response_numeric(m: float, c: float, k: float, x0: float, v0: float, t,
                          rtol: float = 1e-12, atol: float = 1e-14
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Numerical free response of m x'' + c x' + k x = 0 (cross-check of :func:`free_response`).

    Integrates the first-order form (x, xdot)' = (xdot, -(c xdot + k x)/m) from t = 0 with
    scipy.integrate.solve_ivp, method DOP853.

    Parameters
    ----------
    m, c, k : float
        Mass (kg, > 0), damping (N s/m), stiffness (N/m).
    x0, v0 : float
        Initial position (m) and velocity (m/s) at t = 0.
    t : float or array_like, shape (N,)
        Output times in s, all >= 0 (any order).
    rtol, atol : float
        Integrator tolerances. atol stays well below rtol: on a strongly overdamped plant (a fast
        root ~100x the slow one) DOP853's step is limited by stability and its error estimate
        misses ~1e-7 at atol 1e-12 (m = 0.25, c = 7, k = 2 against the exact exponentials).

    Returns
    -------
    x, xdot : numpy.ndarray, same shape as ``t``

    Raises
    ------
    ValueError
        If a time is negative or not finite.
    RuntimeError
        If the integrator fails.
    """
    m, c, k = check_mck(m, c, k)
    t_arr = np.asarray(t, dtype=float)
    flat = t_arr.ravel()
    if flat.size == 0:
        return np.empty_like(t_arr), np.empty_like(t_arr)
    if not np.all(np.isfinite(flat)) or np.any(flat < 0.0):
        raise ValueError("t: all times must be finite and >= 0")
    order = np.argsort(flat, kind="stable")  # mutmut: equivalent: equal times get equal values, in any order
    ts = flat[order]
    t_end = float(ts[-1])

    def rhs(_t, y):
        return [y[1], -(c * y[1] + k * y[0]) / m]  # (15.13) in first-order form

    x = np.empty_like(flat)
    xd = np.empty_like(flat)
    if t_end == 0.0:
        x[:] = float(x0)
        xd[:] = float(v0)
    else:
        from scipy.integrate import solve_ivp  # lazy: the plant stages never need scipy

        with np.errstate(all="ignore"):  # a diverging response fails below, with one message
            sol = solve_ivp(rhs, (0.0, t_end), [float(x0), float(v0)], method="DOP853",
                            t_eval=ts, rtol=rtol, atol=atol)
        if not sol.success:
            raise SolverError(f"solve_ivp failed: {sol.message}")
        x[order] = sol.y[0]
        xd[order] = sol.y[1]
    return x.reshape(t_arr.shape), xd.reshape(t_arr.shape)


def real_form_coefficients(C1: complex, C2: complex) -> tuple[complex, complex]:
    """Real-form constants A, B of (15.30) from the complex constants C1, C2.

    x = C1 e^{(a+bi)t} + C2 e^{(a-bi)t} = e^{at} (A cos bt + B sin bt) with

        A = C1 + C2                                                    (15.31)
        B = (C1 - C2) i                                                (15.32)

    Parameters
    ----------
    C1, C2 : complex
        Complex constants (units of x).  For a real x(t), C2 = conj(C1).

    Returns
    -------
    A, B : complex
        Real (zero imaginary part) whenever C2 = conj(C1).
    """
    C1, C2 = complex(C1), complex(C2)
    A = C1 + C2  # (15.31)
    B = (C1 - C2) * 1j  # (15.32)
    return A, B


def complex_form_coefficients(A: complex, B: complex) -> tuple[complex, complex]:
    """Inverse of :func:`real_form_coefficients`: C1 = (A - B i)/2, C2 = (A + B i)/2.

    Parameters
    ----------
    A, B : complex
        Constants of the real form (15.30) (units of x).

    Returns
    -------
    C1, C2 : complex
        The complex constants satisfying (15.31)-(15.32); conjugates when A, B are real.
    """
    A, B = complex(A), complex(B)
    return (A - 1j * B) / 2.0, (A + 1j * B) / 2.0
