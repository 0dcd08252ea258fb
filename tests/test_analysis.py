"""Tests of pipeline.analysis against hand-derived closed forms (chapter equations cited (15.N)).

Every reference value says where it comes from; tolerances are explicit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from pipeline.analysis import (
    DAMPING_CLASSES,
    characteristic_roots,
    complex_form_coefficients,
    damping,
    eigen_stability,
    error_eigenvalues,
    error_equation,
    error_equation_rhs,
    error_matrix,
    example392_roots,
    free_response,
    free_response_coefficients,
    free_response_numeric,
    gains_from_omega_xi,
    linearize,
    oscillator_error_roots,
    oscillator_error_roots_as_printed,
    pendulum_jacobian_as_printed,
    pendulum_reference,
    pendulum_system,
    pid_closed_loop_poles,
    pid_from_xi_omega_beta,
    place_pid,
    printed_error_equation_rhs,
    printed_exercise3_roots,
    real_form_coefficients,
    simulate_step_error,
    sort_roots,
    steady_state_error_pd,
    steady_state_error_simulated,
    step_steady_state_error,
)

SQRT3 = math.sqrt(3.0)


# --------------------------------------------------------------------------------------------
# second_order: exercise 1, (15.15)-(15.32)
# --------------------------------------------------------------------------------------------

def test_characteristic_roots_example_389():
    # (15.26)-(15.27): l^2 + 6 l + 10 = 0 -> -3 -/+ i (sorted by imag part)
    r = characteristic_roots([1.0, 6.0, 10.0])
    np.testing.assert_allclose(r, [-3 - 1j, -3 + 1j], rtol=0, atol=1e-12)


def test_sort_roots_is_deterministic():
    # by real part, then imaginary part; a round-off difference in the real part is ignored
    z = [1 + 0j, -1 + 2j + 1e-15, -1 - 2j, -3 + 0j]
    np.testing.assert_array_equal(sort_roots(z), np.array(z)[[3, 2, 1, 0]])


# exercise 1, x(0) = 1, x'(0) = 0; hand derivations:
# (a) l^2 + 2 l + 5: l = -1 +/- 2i (15.16); real form (15.30) with A = x0 = 1,
#     B = (v0 - a x0)/b = (0 + 1)/2 = 0.5 -> x(1) = e^-1 (cos 2 + 0.5 sin 2);
#     omega_n = sqrt 5 (15.22), xi = 2/(2 sqrt 5) = 1/sqrt 5 (15.23)
# (b) l^2 + 2 l + 1: double root -1; x = (1 + t) e^-t -> x(1) = 2/e; omega_n = 1, xi = 1
# (c) l^2 + 4 l + 1: l = -2 +/- sqrt 3; A + B = 1, l1 A + l2 B = 0 (15.24); omega_n = 1, xi = 2
def _x1_c() -> float:
    l1, l2 = -2.0 + SQRT3, -2.0 - SQRT3
    A, B = np.linalg.solve([[1.0, 1.0], [l1, l2]], [1.0, 0.0])
    return float(A * math.exp(l1) + B * math.exp(l2))


EX1 = [
    pytest.param((1.0, 2.0, 5.0), [-1 - 2j, -1 + 2j],
                 math.exp(-1.0) * (math.cos(2.0) + 0.5 * math.sin(2.0)),
                 math.sqrt(5.0), 1.0 / math.sqrt(5.0), "under-damped", id="ex1a"),
    pytest.param((1.0, 2.0, 1.0), [-1.0, -1.0], 2.0 / math.e, 1.0, 1.0,
                 "critically-damped", id="ex1b"),
    pytest.param((1.0, 4.0, 1.0), [-2.0 - SQRT3, -2.0 + SQRT3], _x1_c(), 1.0, 2.0,
                 "over-damped", id="ex1c"),
]


@pytest.mark.parametrize("mck, roots, x1, omega, xi, cls", EX1)
def test_exercise1(mck, roots, x1, omega, xi, cls):
    s = damping(*mck)
    np.testing.assert_allclose(s.roots, roots, rtol=0, atol=1e-12)
    assert s.omega_n == pytest.approx(omega, rel=1e-14)
    assert s.xi == pytest.approx(xi, rel=1e-14)
    assert s.damping_class == cls
    x, _ = free_response(*mck, 1.0, 0.0, 1.0)
    assert float(x) == pytest.approx(x1, rel=1e-13)
    xn, _ = free_response_numeric(*mck, 1.0, 0.0, 1.0)
    assert float(xn) == pytest.approx(x1, rel=1e-10)
    # numpy polynomial roots agree; a double root only to ~sqrt(eps)
    np.testing.assert_allclose(characteristic_roots(mck), roots, rtol=0, atol=1e-7)


def test_exercise1_values_pinned():
    # the closed forms above, evaluated once by hand (calculator) to 6 digits
    assert math.exp(-1.0) * (math.cos(2.0) + 0.5 * math.sin(2.0)) == pytest.approx(
        0.0141640, abs=1e-7)
    assert 2.0 / math.e == pytest.approx(0.735759, abs=1e-6)
    assert _x1_c() == pytest.approx(0.822263, abs=1e-6)


def test_free_response_initial_conditions_and_velocity():
    # x(0) = x0 and x'(0) = v0 in all three forms; xdot equals the derivative of x
    # (central difference, h = 1e-5, truncation error ~ h^2)
    t = np.linspace(0.1, 2.0, 7)
    h = 1e-5
    for mck in [(1.0, 2.0, 5.0), (1.0, 2.0, 1.0), (1.0, 4.0, 1.0), (2.0, 0.0, 3.0),
                (1.0, -0.5, 2.0), (1.0, 1.0, -2.0)]:
        x0, v0 = 0.7, -1.3
        x, xd = free_response(*mck, x0, v0, 0.0)
        assert float(x) == pytest.approx(x0, abs=1e-14)
        assert float(xd) == pytest.approx(v0, abs=1e-13)
        xp, _ = free_response(*mck, x0, v0, t + h)
        xm, _ = free_response(*mck, x0, v0, t - h)
        _, xd = free_response(*mck, x0, v0, t)
        np.testing.assert_allclose((xp - xm) / (2 * h), xd, rtol=1e-8, atol=1e-8)


def test_free_response_forms():
    assert free_response_coefficients(1.0, 2.0, 5.0, 1.0, 0.0).form == "complex"
    assert free_response_coefficients(1.0, 2.0, 1.0, 1.0, 0.0).form == "double"
    assert free_response_coefficients(1.0, 4.0, 1.0, 1.0, 0.0).form == "real"


@settings(max_examples=40, deadline=None)
@given(m=st.floats(0.2, 5.0), c=st.floats(0.05, 8.0), k=st.floats(0.05, 20.0),
       x0=st.floats(-2.0, 2.0), v0=st.floats(-2.0, 2.0))
@example(m=0.25, c=7.0, k=2.0, x0=0.25, v0=0.0)  # overdamped 1:90 roots: once missed by DOP853 at atol 1e-12
def test_free_response_closed_form_matches_numeric(m, c, k, x0, v0):
    # closed form (15.24)/(15.30)/double root vs DOP853 at rtol 1e-12; the absolute tolerance
    # allows for the conditioning of the real form near the critical case
    t = np.linspace(0.0, 3.0, 13)
    x, xd = free_response(m, c, k, x0, v0, t)
    xn, xdn = free_response_numeric(m, c, k, x0, v0, t)
    scale = 1.0 + abs(x0) + abs(v0)
    np.testing.assert_allclose(x, xn, rtol=1e-7, atol=1e-8 * scale)
    np.testing.assert_allclose(xd, xdn, rtol=1e-7, atol=1e-8 * scale * (1 + math.sqrt(k / m)))


def test_free_response_numeric_accepts_unsorted_times():
    t = np.array([2.0, 0.0, 1.0])
    x, _ = free_response_numeric(1.0, 2.0, 5.0, 1.0, 0.0, t)
    xc, _ = free_response(1.0, 2.0, 5.0, 1.0, 0.0, t)
    np.testing.assert_allclose(x, xc, rtol=1e-10, atol=1e-12)
    with pytest.raises(ValueError):
        free_response_numeric(1.0, 2.0, 5.0, 1.0, 0.0, [-1.0])


def test_damping_classes_and_critical_tolerance():
    assert damping(1.0, 0.0, 4.0).damping_class == "undamped"  # xi = 0: roots +/- 2i
    np.testing.assert_allclose(damping(1.0, 0.0, 4.0).roots, [-2j, 2j], atol=1e-15)
    assert damping(1.0, -1.0, 4.0).damping_class == "unstable"  # (15.25): Re > 0
    assert damping(1.0, 1.0, -4.0).damping_class == "unstable"  # a positive real root
    c_crit = 2.0 * math.sqrt(3.0 * 7.0)
    # discriminant (c^2 - 4mk)/c^2 ~ 2e-14 < 1e-12 -> double root; ~2e-6 -> over-damped
    assert damping(3.0, c_crit * (1 + 1e-14), 7.0).damping_class == "critically-damped"
    assert damping(3.0, c_crit * (1 + 1e-6), 7.0).damping_class == "over-damped"
    assert damping(3.0, c_crit * (1 - 1e-6), 7.0).damping_class == "under-damped"
    assert set(DAMPING_CLASSES) == {"undamped", "under-damped", "critically-damped",
                                    "over-damped", "unstable"}
    with pytest.raises(ValueError):
        damping(0.0, 1.0, 1.0)
    with pytest.raises(ValueError):
        damping(1.0, 1.0, 0.0)


def test_real_form_coefficients_15_31_15_32():
    # ex 1(a): A = 1, B = 0.5 -> C1 = (A - iB)/2, C2 = conj(C1); (15.31)-(15.32) round trip
    C1, C2 = complex_form_coefficients(1.0, 0.5)
    assert C2 == pytest.approx(C1.conjugate())
    A, B = real_form_coefficients(C1, C2)
    assert A == pytest.approx(1.0 + 0j, abs=1e-15)
    assert B == pytest.approx(0.5 + 0j, abs=1e-15)
    # the complex form (15.30, first line) equals the real form
    t = np.linspace(0.0, 2.0, 9)
    l1, l2 = -1 + 2j, -1 - 2j
    xc = C1 * np.exp(l1 * t) + C2 * np.exp(l2 * t)
    x, _ = free_response(1.0, 2.0, 5.0, 1.0, 0.0, t)
    np.testing.assert_allclose(xc.imag, 0.0, atol=1e-15)
    np.testing.assert_allclose(xc.real, x, rtol=1e-13, atol=1e-15)


# --------------------------------------------------------------------------------------------
# steady_state: exercise 2
# --------------------------------------------------------------------------------------------

def test_exercise2_closed_form_and_simulation():
    # m x'' + (c+kD) x' + (k+kP) x = kP xd -> e_ss = -k xd/(k+kP) = -4/16 (hand derivation)
    e_ss = steady_state_error_pd(1.0, 1.0, 4.0, 12.0, 4.0, xd=1.0)
    assert e_ss == pytest.approx(-0.25, abs=1e-15)
    # closed-loop poles -2.5 +/- 3.12i: the transient at t = 30 s is ~e^-75, far below 1e-9
    assert steady_state_error_simulated(1.0, 1.0, 4.0, 12.0, 4.0, t=30.0) == pytest.approx(
        -0.25, abs=1e-9)


def test_exercise2_error_equation_rhs_sign():
    eq = error_equation(1.0, 1.0, 4.0, 12.0, 4.0, xd=1.0)
    assert eq.lhs == (1.0, 5.0, 16.0)
    assert eq.rhs == -4.0 == error_equation_rhs(4.0, 1.0)
    assert eq.printed_rhs == 4.0 == printed_error_equation_rhs(4.0, 1.0)  # the misprint


def test_exercise2_rhs_by_sympy():
    # independent derivation: substitute x = e + xd (xd constant) into the closed loop
    sp = pytest.importorskip("sympy")
    t = sp.symbols("t")
    m, c, k, kP, kD, xd = sp.symbols("m c k k_P k_D x_d")
    e = sp.Function("e")(t)
    x = e + xd
    f = -kP * (x - xd) - kD * sp.diff(x, t)
    residual = sp.expand(m * sp.diff(x, t, 2) + c * sp.diff(x, t) + k * x - f)
    # residual = m e'' + (c+kD) e' + (k+kP) e - rhs  ->  rhs = -(residual with e = 0)
    rhs = -residual.subs(e, 0).doit()
    assert sp.simplify(rhs - (-k * xd)) == 0
    assert float(rhs.subs({k: 4, xd: 1})) == error_equation_rhs(4.0, 1.0)


def test_step_steady_state_errors_general():
    # P and PD: -k xd/(k+kP) (same closed loop, c+kD > 0)
    p = step_steady_state_error(1.0, 1.0, 4.0, kP=12.0)
    assert p.controller == "P" and p.stable and p.value == pytest.approx(-0.25)
    pd = step_steady_state_error(1.0, 1.0, 4.0, kP=12.0, kD=4.0)
    assert pd.controller == "PD" and pd.value == pytest.approx(-0.25)
    # stable PID (exercise 3 gains): zero; checked by simulation (slowest pole -7, e^-35 at 5 s)
    d = pid_from_xi_omega_beta(1.0, 1.0, 4.0, 0.7, 10.0, 20.0)
    pid = step_steady_state_error(1.0, 1.0, 4.0, kP=d.kP, kD=d.kD, kI=d.kI)
    assert pid.controller == "PID" and pid.stable and pid.value == 0.0
    e5 = simulate_step_error(1.0, 1.0, 4.0, d.kP, d.kD, 5.0, kI=d.kI)
    assert float(e5) == pytest.approx(0.0, abs=1e-9)
    # Hurwitz fails: (c+kD)(k+kP) = 80 < m kI = 2000 -> no steady state
    bad = step_steady_state_error(1.0, 1.0, 4.0, kP=12.0, kD=4.0, kI=2000.0)
    assert not bad.stable and math.isnan(bad.value)
    with pytest.raises(ValueError):
        steady_state_error_pd(1.0, 1.0, 4.0, 12.0, -10.0)


# --------------------------------------------------------------------------------------------
# pole_placement: exercise 3
# --------------------------------------------------------------------------------------------

EX3_POLES = [-20.0 + 0j, -7.0 - 10 * math.sqrt(0.51) * 1j, -7.0 + 10 * math.sqrt(0.51) * 1j]


def test_exercise3_gains_and_poles():
    # m(l^2 + 2 xi w l + w^2)(l + beta) vs m l^3 + (c+kD) l^2 + (k+kP) l + kI (hand derivation):
    # kD = 1*(14 + 20) - 1 = 33, kP = 1*(100 + 280) - 4 = 376, kI = 1*100*20 = 2000
    d = pid_from_xi_omega_beta(1.0, 1.0, 4.0, 0.7, 10.0, 20.0)
    assert (d.kD, d.kP, d.kI) == (33.0, 376.0, 2000.0)
    assert d.char_poly == (1.0, 34.0, 380.0, 2000.0)
    # poles: -xi w +/- w sqrt(1 - xi^2) i = -7 +/- 7.14143i, and -beta = -20
    np.testing.assert_allclose(d.designed_poles, EX3_POLES, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.closed_loop_poles, EX3_POLES, rtol=0, atol=1e-9)
    assert EX3_POLES[2].imag == pytest.approx(7.14143, abs=1e-5)
    np.testing.assert_allclose(pid_closed_loop_poles(1.0, 1.0, 4.0, 376.0, 33.0, 2000.0),
                               EX3_POLES, atol=1e-9)


def test_exercise3_matching_by_sympy():
    # independent derivation: solve the coefficient match symbolically
    sp = pytest.importorskip("sympy")
    lam, m, c, k, xi, w, beta, kP, kD, kI = sp.symbols("lam m c k xi w beta kP kD kI")
    lhs = sp.Poly(m * lam**3 + (c + kD) * lam**2 + (k + kP) * lam + kI, lam)
    rhs = sp.Poly(sp.expand(m * (lam**2 + 2 * xi * w * lam + w**2) * (lam + beta)), lam)
    sol = sp.solve([a - b for a, b in zip(lhs.all_coeffs(), rhs.all_coeffs())], [kP, kD, kI],
                   dict=True)[0]
    vals = {m: 1, c: 1, k: 4, xi: sp.Rational(7, 10), w: 10, beta: 20}
    assert [sol[g].subs(vals) for g in (kD, kP, kI)] == [33, 376, 2000]


def test_place_pid_round_trip_and_printed_equation():
    d = place_pid(2.0, 0.5, 3.0, [-1.0, -2.0 + 1j, -2.0 - 1j])
    # 2 (l + 1)(l^2 + 4 l + 5) = 2 l^3 + 10 l^2 + 18 l + 10 (hand expansion)
    assert d.kD == pytest.approx(9.5) and d.kP == pytest.approx(15.0)
    assert d.kI == pytest.approx(10.0)
    np.testing.assert_allclose(d.closed_loop_poles, [-2 - 1j, -2 + 1j, -1], atol=1e-9)
    with pytest.raises(ValueError):
        place_pid(1.0, 1.0, 1.0, [-1.0, -2.0 + 1j, -3.0])
    # the printed second-order equation has two roots, neither of them -20
    pr = printed_exercise3_roots(1.0, 1.0, 4.0, 376.0, 33.0, 2000.0)
    assert pr.shape == (2,)
    np.testing.assert_allclose(pr, [-17 - 45.72745346j, -17 + 45.72745346j], atol=1e-7)


# --------------------------------------------------------------------------------------------
# linearize: exercise 4 and Example 395
# --------------------------------------------------------------------------------------------

def exercise4_system():
    """Exercise 4 as its problem file writes it (problems/exercise_04.yaml), parsed from text."""
    from pipeline.loading import load_problem
    from pipeline.spec.expressions import ode_function

    ode = load_problem("exercise_04").spec.stages.analysis[0]["ode"]
    return ode_function(ode["states"], ode["inputs"], ode["rhs"])


def test_exercise4_jacobian_and_stability():
    # hand derivation at the origin: d/dx1 (x2^2 + x1 cos x2) = cos x2 = 1, d/dx2 = 2 x2 -
    # x1 sin x2 = 0; d/dx1 (x2 + x1 + x1^2 + x1 x2 + x1 sin x2) = 1, d/dx2 = 1 + x1 + x1 cos x2 = 1
    lin = linearize(exercise4_system(), [0.0, 0.0])
    np.testing.assert_allclose(lin.A, [[1.0, 0.0], [1.0, 1.0]], rtol=0, atol=1e-15)
    assert lin.B.shape == (2, 0)
    np.testing.assert_allclose(lin.f0, [0.0, 0.0], atol=1e-15)
    s = eigen_stability(lin.A)
    np.testing.assert_allclose(s.eigenvalues, [1.0, 1.0], atol=1e-12)
    assert not s.stable and not s.marginal and s.unstable


def test_exercise4_jacobian_against_finite_differences():
    # independent check at a generic point: central differences (h = 1e-6) on a numpy copy
    def f(x):
        x1, x2 = x
        return np.array([x2**2 + x1 * math.cos(x2), x2 + (1 + x1 + x2) * x1 + x1 * math.sin(x2)])

    p = np.array([0.3, -0.7])
    h = 1e-6
    J = np.column_stack([(f(p + h * e) - f(p - h * e)) / (2 * h) for e in np.eye(2)])
    np.testing.assert_allclose(linearize(exercise4_system(), p).A, J, rtol=1e-8, atol=1e-8)


def test_linearize_python_callable():
    # x' = (x2, -x1^3 + u): A = [[0, 1], [-3 x1^2, 0]], B = [[0], [1]]
    lin = linearize(lambda x, u: [x[1], -x[0] ** 3 + u[0]], [2.0, 0.0], [8.0])
    np.testing.assert_allclose(lin.A, [[0.0, 1.0], [-12.0, 0.0]], atol=1e-14)
    np.testing.assert_allclose(lin.B, [[0.0], [1.0]], atol=1e-14)
    np.testing.assert_allclose(lin.f0, [0.0, 0.0], atol=1e-14)
    with pytest.raises(ValueError):
        linearize(exercise4_system(), [0.0, 0.0, 0.0])


def test_example395_pendulum_jacobian():
    # (15.83)-(15.84): A = [[0, 1], [-m g l cos x1 / I, -c/I]], B = [[0], [1/I]]; data (15.88)
    m, l, I, c, g = 1.0, 0.35, 0.07, 0.01, 9.81
    x0, u0 = pendulum_reference(m, l, g)  # (15.86)-(15.87)
    np.testing.assert_allclose(x0, [math.pi / 2, 0.0], atol=0)
    assert u0[0] == pytest.approx(m * g * l, rel=1e-15)
    lin = linearize(pendulum_system(m, l, I, c, g), x0, u0)
    np.testing.assert_allclose(lin.f0, [0.0, 0.0], atol=1e-12)  # an equilibrium
    np.testing.assert_allclose(lin.A, [[0.0, 1.0], [0.0, -c / I]], rtol=1e-14, atol=1e-12)
    assert lin.A[1, 1] == pytest.approx(-0.142857, abs=1e-6)
    np.testing.assert_allclose(lin.B, [[0.0], [1.0 / I]], rtol=1e-14)
    assert lin.B[1, 0] == pytest.approx(14.2857, abs=1e-4)
    # the printed (15.89): its gravity entry is the value at th = 0, its damping entry is -c
    A_pr, _ = pendulum_jacobian_as_printed(m, l, I, c, g)
    assert A_pr[1, 0] == pytest.approx(-49.05, rel=1e-14)
    assert A_pr[1, 1] == pytest.approx(-0.01, rel=1e-14)
    lin0 = linearize(pendulum_system(m, l, I, c, g), [0.0, 0.0], [0.0])
    assert lin0.A[1, 0] == pytest.approx(-49.05, rel=1e-14)
    # at pi/2 the linear model has a zero eigenvalue and -c/I: marginal, not asymptotic
    s = eigen_stability(lin.A)
    np.testing.assert_allclose(s.eigenvalues, [-c / I, 0.0], atol=1e-12)
    assert s.marginal and not s.stable


def test_eigen_stability_flags():
    assert eigen_stability([[0.0, 1.0], [-1.0, 0.0]]).marginal  # +/- i, semisimple
    jordan = eigen_stability([[0.0, 1.0], [0.0, 0.0]])  # double 0, Jordan block: t growth
    assert jordan.unstable and not jordan.marginal
    assert eigen_stability([[-1.0, 5.0], [0.0, -2.0]]).stable


# --------------------------------------------------------------------------------------------
# error_dynamics: (15.36)-(15.41), Example 392
# --------------------------------------------------------------------------------------------

def test_error_matrix_and_gains():
    kP, kD = gains_from_omega_xi([20.0, 5.0], [1.0, 0.5])
    np.testing.assert_allclose(kP, [400.0, 25.0])  # (15.40) w^2
    np.testing.assert_allclose(kD, [40.0, 5.0])  # (15.41) 2 xi w
    A = error_matrix(kP, kD)
    expected = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-400, 0, -40, 0], [0, -25, 0, -5.0]])
    np.testing.assert_array_equal(A, expected)
    # joint 1: double root -20 (defective, ~sqrt(eps) accuracy); joint 2: -2.5 +/- 4.33i
    lam = error_eigenvalues(kP, kD)
    np.testing.assert_allclose(
        lam, [-20.0, -20.0, -2.5 - 2.5 * SQRT3 * 1j, -2.5 + 2.5 * SQRT3 * 1j], atol=1e-6)
    assert eigen_stability(A).stable


def test_example392_roots_and_misprints():
    # (15.46): l^2 + kD l + kP = 0 -> (-10 +/- sqrt(100 - 400))/2 = -5 +/- 5 sqrt(3) i
    r = example392_roots(100.0, 10.0, m=2.0)
    np.testing.assert_allclose(r.correct, [-5 - 5 * SQRT3 * 1j, -5 + 5 * SQRT3 * 1j], atol=1e-12)
    np.testing.assert_allclose(r.eigenvalues, r.correct, atol=1e-10)
    np.testing.assert_allclose(r.printed_15_48, 2 * r.correct, atol=1e-12)  # missing 1/2
    # (15.49) as printed with m = 2: (-10 +/- sqrt(100 - 800))/4
    np.testing.assert_allclose(
        r.printed_15_49, [-2.5 - math.sqrt(700) / 4 * 1j, -2.5 + math.sqrt(700) / 4 * 1j],
        atol=1e-12)
    # real roots: kP = 3, kD = 4 -> l = -1, -3 (hand factorisation (l+1)(l+3))
    np.testing.assert_allclose(oscillator_error_roots(3.0, 4.0), [-3.0, -1.0], atol=1e-15)
    np.testing.assert_allclose(oscillator_error_roots_as_printed(3.0, 4.0), [-6.0, -2.0],
                               atol=1e-15)
