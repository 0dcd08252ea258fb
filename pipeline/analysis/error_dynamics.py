"""Error dynamics of computed-torque control: e'' + kD e' + kP e = 0 (15.38).

In state form d/dt [e; e'] = [[0, I], [-kP, -kD]] [e; e'] (15.36), (15.39).  With diagonal gains
kP = diag(w_i^2) (15.40) and kD = diag(2 xi_i w_i) (15.41) each joint is an independent second
order system with natural frequency w_i and damping ratio xi_i (xi_i = 1: critically damped).

Example 392 (scalar oscillator): e'' + kD e' + kP e = 0 (15.46) has the characteristic equation
l^2 + kD l + kP = 0 with roots l = (-kD +/- sqrt(kD^2 - 4 kP)) / 2.  The chapter's (15.48) drops
the 1/2, and its (15.49) writes m l^2 + kD l + kP = 0 although (15.46) has unit leading
coefficient (the mass was cancelled by the control law (15.44)).

Units: kP in 1/s^2, kD in 1/s, w in rad/s, eigenvalues in 1/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .second_order import sort_roots

__all__ = [
    "Example392Roots",
    "error_matrix",
    "gains_from_omega_xi",
    "error_eigenvalues",
    "oscillator_error_roots",
    "oscillator_error_roots_as_printed",
    "oscillator_roots_printed_15_49",
    "example392_roots",
]


def _gain_matrix(g, name: str) -> np.ndarray:
    g = np.asarray(g, dtype=float)  # mutmut: equivalent(float -> None | dtype=float -> ): int gains give the same float64 np.block
    if g.ndim == 0:
        g = g.reshape(1)
    if g.ndim == 1:
        g = np.diag(g)
    if g.ndim != 2 or g.shape[0] != g.shape[1]:
        raise ValueError(f"{name}: must be a scalar, a vector of diagonal entries or a square "
                         f"matrix, got shape {g.shape}")
    if not np.all(np.isfinite(g)):
        raise ValueError(f"{name}: must be finite")
    return g


def error_matrix(kP, kD) -> np.ndarray:
    """The error-dynamics matrix [[0, I], [-kP, -kD]] of (15.36).

    Parameters
    ----------
    kP : float or array_like, shape (n,) or (n, n)
        Proportional gains (1/s^2): a scalar, the diagonal of kP, or the full matrix.
    kD : float or array_like, shape (n,) or (n, n)
        Derivative gains (1/s), same conventions.

    Returns
    -------
    numpy.ndarray, shape (2n, 2n)
        Acting on the stacked state [e; e'] (15.39).
    """
    KP = _gain_matrix(kP, "kP")
    KD = _gain_matrix(kD, "kD")
    if KP.shape != KD.shape:
        raise ValueError(f"kP, kD: shapes differ, {KP.shape} vs {KD.shape}")
    n = len(KP)  # KP is square (_gain_matrix)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-KP, -KD]])  # (15.36)


def gains_from_omega_xi(omega, xi) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal gains from natural frequencies and damping ratios.

    Parameters
    ----------
    omega : float or array_like, shape (n,)
        Natural frequency of each joint's error, rad/s.
    xi : float or array_like, shape (n,)
        Damping ratio of each joint's error (broadcast against ``omega``).

    Returns
    -------
    kP : numpy.ndarray, shape (n,)
        omega^2 (15.40), in 1/s^2.
    kD : numpy.ndarray, shape (n,)
        2 xi omega (15.41), in 1/s.
    """
    w, z = np.broadcast_arrays(np.atleast_1d(np.asarray(omega, dtype=float)),
                               np.atleast_1d(np.asarray(xi, dtype=float)))  # mutmut: equivalent(float -> None | dtype=float -> ): 2.0 z w is float64
    kP = w ** 2  # (15.40)
    kD = 2.0 * z * w  # (15.41)
    return kP.astype(float).copy(), kD.astype(float).copy()  # mutmut: equivalent(float -> None): astype(None) is astype(float64)


def error_eigenvalues(kP, kD) -> np.ndarray:
    """Eigenvalues (1/s) of :func:`error_matrix`, sorted by (real, imag).

    A repeated eigenvalue (e.g. xi = 1) is only accurate to about sqrt(machine eps) * omega,
    because the matrix is then defective.

    Returns
    -------
    numpy.ndarray of complex, shape (2n,)
    """
    return sort_roots(np.linalg.eigvals(error_matrix(kP, kD)))


def _pair(lead: float, disc: float, half: bool) -> np.ndarray:
    if disc < 0.0:  # mutmut: equivalent(< -> <=): disc = 0 gives r = 0 on both branches
        r = complex(0.0, math.sqrt(-disc))
    else:
        r = complex(math.sqrt(disc), 0.0)  # mutmut: equivalent(0.0 -> ): complex(x) is complex(x, 0.0)
    scale = 0.5 if half else 1.0
    return sort_roots([scale * (lead - r), scale * (lead + r)])


def oscillator_error_roots(kP: float, kD: float) -> np.ndarray:
    """Correct roots of (15.46): l = (-kD +/- sqrt(kD^2 - 4 kP)) / 2, in 1/s.

    Parameters
    ----------
    kP : float
        Proportional gain in 1/s^2.
    kD : float
        Derivative gain in 1/s.

    Returns
    -------
    numpy.ndarray of complex, shape (2,)
        Sorted by (real, imag).
    """
    kP, kD = float(kP), float(kD)
    return _pair(-kD, kD * kD - 4.0 * kP, half=True)  # roots of l^2 + kD l + kP = 0


def oscillator_error_roots_as_printed(kP: float, kD: float) -> np.ndarray:
    """The chapter's (15.48) evaluated as printed: -kD +/- sqrt(kD^2 - 4 kP) (missing 1/2).

    Returns
    -------
    numpy.ndarray of complex, shape (2,)
        Exactly twice :func:`oscillator_error_roots`; sorted by (real, imag).
    """
    kP, kD = float(kP), float(kD)
    return _pair(-kD, kD * kD - 4.0 * kP, half=False)  # (15.48) as printed; mutmut: equivalent(False -> None): None is falsy too


def oscillator_roots_printed_15_49(m: float, kP: float, kD: float) -> np.ndarray:
    """Roots of the chapter's (15.49) as printed, m l^2 + kD l + kP = 0 (extra m).

    Equal to the correct roots only when m = 1.

    Returns
    -------
    numpy.ndarray of complex, shape (2,)
    """
    m, kP, kD = float(m), float(kP), float(kD)
    if m <= 0.0:
        raise ValueError(f"m: must be > 0, got {m!r}")
    return sort_roots(_pair(-kD, kD * kD - 4.0 * m * kP, half=True) / m)


@dataclass(frozen=True)
class Example392Roots:
    """Example 392's characteristic roots, correct and as printed (all in 1/s, sorted).

    Attributes
    ----------
    correct : numpy.ndarray of complex, shape (2,)
        Roots of l^2 + kD l + kP = 0 from (15.46).
    printed_15_48 : numpy.ndarray of complex, shape (2,)
        (15.48) as printed (no 1/2): twice the correct values.
    printed_15_49 : numpy.ndarray of complex, shape (2,)
        Roots of (15.49) as printed, m l^2 + kD l + kP = 0.
    eigenvalues : numpy.ndarray of complex, shape (2,)
        Eigenvalues of [[0, 1], [-kP, -kD]] (15.36), a numerical cross-check of ``correct``.
    """

    correct: np.ndarray
    printed_15_48: np.ndarray
    printed_15_49: np.ndarray
    eigenvalues: np.ndarray


def example392_roots(kP: float, kD: float, m: float = 1.0) -> Example392Roots:
    """All versions of Example 392's roots, for the report's misprint table.

    Parameters
    ----------
    kP : float
        Proportional gain in 1/s^2.
    kD : float
        Derivative gain in 1/s.
    m : float
        Mass in kg used only to evaluate the printed (15.49).

    Returns
    -------
    Example392Roots
    """
    return Example392Roots(correct=oscillator_error_roots(kP, kD),
                           printed_15_48=oscillator_error_roots_as_printed(kP, kD),
                           printed_15_49=oscillator_roots_printed_15_49(m, kP, kD),
                           eigenvalues=error_eigenvalues(kP, kD))
