"""PID pole placement for a mass-spring-damper (exercise 3).

Plant m x'' + c x' + k x = f (15.6) with f = -kP e - kD x' - kI int_0^t e dt, e = x - xd and a
constant xd.  Substituting x = e + xd:

    m e'' + (c + kD) e' + (k + kP) e + kI int_0^t e dt = -k xd

and differentiating once (xd constant) removes both the integral and the constant:

    m e''' + (c + kD) e'' + (k + kP) e' + kI e = 0,
    characteristic polynomial  m l^3 + (c + kD) l^2 + (k + kP) l + kI.

The chapter prints this as a second-order expression ending in "+ kI e"; the last term belongs to
the integral state and the equation is of third order.  Matching the polynomial with
m (l^2 + 2 xi w l + w^2)(l + beta) = m [l^3 + (2 xi w + beta) l^2 + (w^2 + 2 xi w beta) l
+ w^2 beta] gives

    kD = m (2 xi w + beta) - c,   kP = m (w^2 + 2 xi w beta) - k,   kI = m w^2 beta.

Units: m kg, c N s/m, k N/m, kP N/m, kD N s/m, kI N/(m s), w and poles in rad/s (1/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .second_order import characteristic_roots, check_mck, sort_roots

__all__ = [
    "PIDDesign",
    "pid_closed_loop_poly",
    "pid_closed_loop_poles",
    "pid_from_xi_omega_beta",
    "place_pid",
    "printed_exercise3_roots",
]


@dataclass(frozen=True)
class PIDDesign:
    """A PID design for m x'' + c x' + k x = f.

    Attributes
    ----------
    kP : float
        Proportional gain, N/m.
    kD : float
        Derivative gain, N s/m.
    kI : float
        Integral gain, N/(m s).
    char_poly : tuple of float, length 4
        (m, c + kD, k + kP, kI): the closed-loop characteristic polynomial, highest power first.
    designed_poles : numpy.ndarray of complex, shape (3,)
        The requested poles (1/s), sorted by (real, imag).
    closed_loop_poles : numpy.ndarray of complex, shape (3,)
        Roots of ``char_poly`` computed numerically (numpy.roots), sorted by (real, imag).
    """

    kP: float
    kD: float
    kI: float
    char_poly: tuple
    designed_poles: np.ndarray
    closed_loop_poles: np.ndarray


def pid_closed_loop_poly(m: float, c: float, k: float, kP: float, kD: float, kI: float
                         ) -> tuple:
    """Closed-loop characteristic polynomial m l^3 + (c+kD) l^2 + (k+kP) l + kI.

    Parameters
    ----------
    m, c, k : float
        Plant mass (kg), damping (N s/m), stiffness (N/m).
    kP, kD, kI : float
        Gains (N/m, N s/m, N/(m s)).

    Returns
    -------
    tuple of float, length 4
        Coefficients, highest power first (from m e''' + (c+kD) e'' + (k+kP) e' + kI e = 0).
    """
    m, c, k = check_mck(m, c, k)
    return (m, c + float(kD), k + float(kP), float(kI))


def pid_closed_loop_poles(m: float, c: float, k: float, kP: float, kD: float, kI: float
                          ) -> np.ndarray:
    """Numerical roots (1/s) of :func:`pid_closed_loop_poly`, sorted by (real, imag).

    Returns
    -------
    numpy.ndarray of complex, shape (3,)
    """
    return characteristic_roots(pid_closed_loop_poly(m, c, k, kP, kD, kI))


def _design(m, c, k, monic, designed) -> PIDDesign:
    # monic = (1, a2, a1, a0) of the desired polynomial; scale by m and subtract the plant
    a2, a1, a0 = (float(v) for v in monic[1:])
    kD = m * a2 - c
    kP = m * a1 - k
    kI = m * a0
    poly = (m, c + kD, k + kP, kI)
    return PIDDesign(kP=kP, kD=kD, kI=kI, char_poly=poly,
                     designed_poles=sort_roots(designed),
                     closed_loop_poles=characteristic_roots(poly))


def pid_from_xi_omega_beta(m: float, c: float, k: float, xi: float, omega: float,
                           beta: float) -> PIDDesign:
    """Exercise 3: PID gains making the characteristic polynomial m (l^2+2 xi w l+w^2)(l+beta).

    Parameters
    ----------
    m, c, k : float
        Plant mass (kg, > 0), damping (N s/m), stiffness (N/m).
    xi : float
        Damping ratio of the dominant pair (dimensionless).
    omega : float
        Natural frequency of the dominant pair in rad/s.
    beta : float
        Location -beta of the third (real) pole, in 1/s.

    Returns
    -------
    PIDDesign
        kD = m (2 xi w + beta) - c, kP = m (w^2 + 2 xi w beta) - k, kI = m w^2 beta;
        designed_poles = roots of l^2 + 2 xi w l + w^2 (closed form) and -beta.
    """
    m, c, k = check_mck(m, c, k)
    xi, w, beta = float(xi), float(omega), float(beta)
    for name, v in (("xi", xi), ("omega", w), ("beta", beta)):
        if not math.isfinite(v):
            raise ValueError(f"{name}: must be finite, got {v!r}")
    # monic target: l^3 + (2 xi w + beta) l^2 + (w^2 + 2 xi w beta) l + w^2 beta
    monic = (1.0, 2.0 * xi * w + beta, w * w + 2.0 * xi * w * beta, w * w * beta)  # mutmut: equivalent(1.0 -> 2.0): _design reads monic[1:]
    # poles of l^2 + 2 xi w l + w^2: -xi w +/- w sqrt(xi^2 - 1)   (cf. (15.16) with m=1)
    disc = xi * xi - 1.0
    if disc < 0.0:  # mutmut: equivalent(< -> <=): at disc = 0 both branches give the double pole -xi w
        pair = [complex(-xi * w, -abs(w) * math.sqrt(-disc)),
                complex(-xi * w, abs(w) * math.sqrt(-disc))]
    else:
        s = abs(w) * math.sqrt(disc)
        pair = [complex(-xi * w - s, 0.0), complex(-xi * w + s, 0.0)]  # mutmut: equivalent(0.0 -> ): complex(x) is complex(x, 0.0)
    return _design(m, c, k, monic, pair + [complex(-beta, 0.0)])  # mutmut: equivalent(0.0 -> ): complex(x) is complex(x, 0.0)


def place_pid(m: float, c: float, k: float, desired_poles) -> PIDDesign:
    """PID gains placing the three closed-loop poles of m x'' + c x' + k x = f anywhere.

    Parameters
    ----------
    m, c, k : float
        Plant mass (kg, > 0), damping (N s/m), stiffness (N/m).
    desired_poles : array_like of complex, shape (3,)
        Poles in 1/s; complex ones must come in conjugate pairs.

    Returns
    -------
    PIDDesign
        From m * prod(l - p_i) = m l^3 + (c+kD) l^2 + (k+kP) l + kI.

    Raises
    ------
    ValueError
        If there are not exactly three finite poles or they are not closed under conjugation.
    """
    m, c, k = check_mck(m, c, k)
    p = np.asarray(desired_poles, dtype=complex).ravel()  # mutmut: equivalent(complex -> None | dtype=complex -> ): np.poly takes real too
    if p.size != 3 or not np.all(np.isfinite(p)):
        raise ValueError(f"desired_poles: need 3 finite poles, got {desired_poles!r}")
    monic = np.poly(p)
    scale = max(1.0, float(np.max(np.abs(monic))))
    if np.max(np.abs(np.imag(monic))) > 1e-9 * scale:  # mutmut: unobservable(> -> >=): the tie of a 1e-9 tolerance
        raise ValueError("desired_poles: complex poles must come in conjugate pairs")
    return _design(m, c, k, np.real(monic), p)


def printed_exercise3_roots(m: float, c: float, k: float, kP: float, kD: float, kI: float
                            ) -> np.ndarray:
    """Roots of the chapter's printed (misprinted) exercise-3 equation, for comparison.

    The printed m e'' + (c+kD) e' + (k+kP) e + kI e = 0 is second order, with characteristic
    polynomial m l^2 + (c+kD) l + (k+kP+kI); it has two roots and cannot be matched to the
    three-pole target.

    Returns
    -------
    numpy.ndarray of complex, shape (2,)
        Sorted by (real, imag), in 1/s.
    """
    m, c, k = check_mck(m, c, k)
    return characteristic_roots([m, c + float(kD), k + float(kP) + float(kI)])
