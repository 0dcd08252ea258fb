"""Linearisation about an operating point by CasADi automatic differentiation, and stability.

For x' = f(x, u) and a reference (x0, u0) the linear model is

    d(dx)/dt = A dx + B du,   A = df/dx (x0, u0),   B = df/du (x0, u0)     (15.77)-(15.79)

A and B come from casadi.jacobian on SX expressions (no finite differences).  Two systems of
the chapter are provided as builders:

* exercise 4:  x1' = x2^2 + x1 cos x2,  x2' = x2 + (1 + x1 + x2) x1 + x1 sin x2  (no input);
* Example 395: I th'' + c th' + m g l sin th = Q (15.80) with x = (th, th') (15.81)-(15.84).

Note on Example 395: the exact Jacobian is [[0, 1], [-m g l cos(x1)/I, -c/I]], B = [[0], [1/I]].
At the stated reference x = (pi/2, 0), Q = m g l (15.86)-(15.87) the gravity entry vanishes; the
chapter's (15.85)/(15.89) show -m g l/I (the value at th = 0) and -c instead of -c/I.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .second_order import sort_roots

__all__ = [
    "Linearization",
    "Stability",
    "linearize",
    "eigen_stability",
    "pendulum_system",
    "pendulum_reference",
    "pendulum_jacobian_as_printed",
]


@dataclass(frozen=True)
class Linearization:
    """Linear model of x' = f(x, u) about (x0, u0).

    Attributes
    ----------
    A : numpy.ndarray, shape (n, n)
        df/dx at the point (units of xdot / x).
    B : numpy.ndarray, shape (n, p)
        df/du at the point (p = 0 for a system without input).
    f0 : numpy.ndarray, shape (n,)
        f(x0, u0); zero when the point is an equilibrium.
    x0 : numpy.ndarray, shape (n,)
        The state of the operating point.
    u0 : numpy.ndarray, shape (p,)
        The input of the operating point.
    """

    A: np.ndarray
    B: np.ndarray
    f0: np.ndarray
    x0: np.ndarray
    u0: np.ndarray


@dataclass(frozen=True)
class Stability:
    """Eigenvalue stability verdict of x' = A x.

    Attributes
    ----------
    eigenvalues : numpy.ndarray of complex, shape (n,)
        Sorted by (real, imag), in 1/s.
    stable : bool
        Asymptotically stable: every Re(lambda) < -tol.
    marginal : bool
        Marginally stable: no Re(lambda) > tol, at least one abs(Re) <= tol, and the eigenvalues
        on the imaginary axis are semisimple (no Jordan block, so no polynomial growth).
    unstable : bool
        Neither stable nor marginal.
    max_real : float
        Largest real part (the spectral abscissa), 1/s.
    """

    eigenvalues: np.ndarray
    stable: bool
    marginal: bool
    unstable: bool
    max_real: float


def linearize(f, x0, u0=None) -> Linearization:
    """Jacobians A = df/dx and B = df/du of f at (x0, u0) by CasADi AD.

    Parameters
    ----------
    f : casadi.Function or callable
        Either a casadi.Function with inputs (x, u) and output xdot, or a Python callable
        f(x, u) that builds an SX expression (or a list of SX scalars) from SX arguments.
        For a system without input pass u0=None: a casadi.Function then gets an empty (0x1)
        u if its second input is empty, and a Python callable receives an empty SX.
    x0 : array_like, shape (n,)
        State of the operating point.
    u0 : array_like, shape (p,), optional
        Input of the operating point.

    Returns
    -------
    Linearization

    Raises
    ------
    ValueError
        On mismatched dimensions or a non-finite operating point.
    """
    x0 = np.atleast_1d(np.asarray(x0, dtype=float)).ravel()
    u0 = (np.zeros(0) if u0 is None else np.atleast_1d(np.asarray(u0, dtype=float)).ravel())
    if not (np.all(np.isfinite(x0)) and np.all(np.isfinite(u0))):
        raise ValueError("x0, u0: must be finite")
    n, p = x0.size, u0.size
    if isinstance(f, ca.Function):
        if f.n_in() not in (1, 2):
            raise ValueError(f"f: expected 1 or 2 inputs (x, u), got {f.n_in()}")
        if f.numel_in(0) != n:
            raise ValueError(f"x0: f expects {f.numel_in(0)} states, got {n}")
        if f.n_in() == 2 and f.numel_in(1) != p:
            raise ValueError(f"u0: f expects {f.numel_in(1)} inputs, got {p}")
    x = ca.SX.sym("x", n)
    u = ca.SX.sym("u", p)
    if isinstance(f, ca.Function) and f.n_in() == 1:
        expr = f(x)
    else:
        expr = f(x, u)
    if isinstance(expr, (list, tuple)):
        expr = ca.vertcat(*expr)
    expr = ca.SX(expr)
    if expr.numel() != n:
        raise ValueError(f"f: returns {expr.numel()} values for {n} states")
    expr = ca.reshape(expr, n, 1)
    jac = ca.Function("linearization", [x, u], [expr, ca.jacobian(expr, x), ca.jacobian(expr, u)])
    f0, A, B = jac(x0, u0)
    return Linearization(A=np.array(A, dtype=float).reshape(n, n),
                         B=np.array(B, dtype=float).reshape(n, p),
                         f0=np.array(f0, dtype=float).reshape(n),
                         x0=x0, u0=u0)


def eigen_stability(A, tol: float = 1e-9) -> Stability:
    """Eigenvalues of A and the stability of x' = A x.

    Parameters
    ----------
    A : array_like, shape (n, n)
        System matrix (1/s).
    tol : float
        Absolute tolerance (1/s) deciding Re(lambda) == 0, scaled by max(1, norm(A)).

    Returns
    -------
    Stability
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A: must be square, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError("A: must be finite")
    n = A.shape[0]
    if n == 0:
        return Stability(np.zeros(0, dtype=complex), True, False, False, float("-inf"))
    lam = sort_roots(np.linalg.eigvals(A))
    atol = tol * max(1.0, float(np.linalg.norm(A, 2)))
    re = lam.real
    max_real = float(np.max(re))
    stable = bool(max_real < -atol)
    marginal = False
    if not stable and max_real <= atol:
        # semisimple check for each distinct eigenvalue on the imaginary axis:
        # geometric multiplicity n - rank(A - l I) must equal the algebraic multiplicity
        marginal = True
        on_axis = lam[np.abs(re) <= atol]
        seen: list[complex] = []
        for l in on_axis:
            if any(abs(l - s) <= math.sqrt(atol) for s in seen):
                continue
            seen.append(l)
            alg = int(np.sum(np.abs(lam - l) <= math.sqrt(atol)))
            sv = np.linalg.svd(A - l * np.eye(n), compute_uv=False)
            geo = int(np.sum(sv <= math.sqrt(atol) * max(1.0, float(sv[0]))))
            if geo < alg:
                marginal = False
                break
    return Stability(eigenvalues=lam, stable=stable, marginal=marginal,
                     unstable=not (stable or marginal), max_real=max_real)


def pendulum_system(m: float, l: float, I: float, c: float, g: float = 9.81) -> ca.Function:
    """Example 395's arm, I th'' + c th' + m g l sin th = Q (15.80), as x' = f(x, Q).

        x1' = x2                                                       (15.83)
        x2' = (Q - c x2 - m g l sin x1) / I                            (15.84)

    Parameters
    ----------
    m : float
        Arm mass in kg.
    l : float
        Pivot-to-centre-of-mass distance in m.
    I : float
        Moment of inertia about the pivot in kg m^2 (> 0).
    c : float
        Viscous joint damping in N m s/rad.
    g : float
        Gravitational acceleration in m/s^2.

    Returns
    -------
    casadi.Function
        Inputs x = (th [rad], th' [rad/s]) (2x1), u = Q [N m] (1x1); output xdot (2x1).
    """
    m, l, I, c, g = (float(v) for v in (m, l, I, c, g))
    if not I > 0.0:
        raise ValueError(f"I: must be > 0, got {I!r}")
    x = ca.SX.sym("x", 2)
    Q = ca.SX.sym("Q", 1)
    xdot = ca.vertcat(x[1], (Q - c * x[1] - m * g * l * ca.sin(x[0])) / I)  # (15.83)-(15.84)
    return ca.Function("pendulum", [x, Q], [xdot], ["x", "u"], ["xdot"])


def pendulum_reference(m: float, l: float, g: float = 9.81, theta: float = math.pi / 2
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Operating point of Example 395: x = (theta, 0) held by Q = m g l sin(theta).

    With the default theta = pi/2 this is (15.86)-(15.87): x = (pi/2, 0), Q_c = m g l.

    Parameters
    ----------
    m, l, g : float
        Mass (kg), length (m), gravity (m/s^2).
    theta : float
        Reference angle in rad.

    Returns
    -------
    x0 : numpy.ndarray, shape (2,)
        (theta [rad], 0 [rad/s]).
    u0 : numpy.ndarray, shape (1,)
        Static holding torque in N m.
    """
    return (np.array([float(theta), 0.0]),
            np.array([float(m) * float(g) * float(l) * math.sin(float(theta))]))


def pendulum_jacobian_as_printed(m: float, l: float, I: float, c: float, g: float = 9.81
                                 ) -> tuple[np.ndarray, np.ndarray]:
    """The chapter's printed linear model (15.85)/(15.89)-(15.90), for comparison only.

    Returns A = [[0, 1], [-m g l / I, -c]] and B = [[0], [1/I]] as printed.  The correct
    Jacobian (from :func:`linearize`) has -m g l cos(x1) / I and -c / I in its second row.

    Returns
    -------
    A : numpy.ndarray, shape (2, 2)
    B : numpy.ndarray, shape (2, 1)
    """
    m, l, I, c, g = (float(v) for v in (m, l, I, c, g))
    return (np.array([[0.0, 1.0], [-m * g * l / I, -c]]),
            np.array([[0.0], [1.0 / I]]))
