"""m x'' + c x' + k x = 0: root ordering, characteristic-polynomial checks, damping classes and
the numerical free response's edge cases (integer and zero times, no times).

References: omega_n = sqrt(k/m) (15.22), xi = c / (2 sqrt(m k)) (15.23), the classes after (15.23),
and the closed forms of pipeline.analysis.second_order.free_response (15.24), (15.30).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from pipeline.analysis import (
    characteristic_roots,
    damping,
    free_response,
    free_response_coefficients,
    free_response_numeric,
    sort_roots,
)
from pipeline.spec.faults import SolverError


def test_sort_roots_returns_complex_for_real_input_and_accepts_no_roots():
    out = sort_roots([3.0, -1.0, 2.0])
    assert out.dtype == np.complex128
    np.testing.assert_array_equal(out, [-1.0, 2.0, 3.0])
    empty = sort_roots([])
    assert empty.shape == (0,) and empty.dtype == np.complex128


def test_sort_roots_tolerance_scales_with_the_largest_modulus():
    # a conjugate pair at |z| ~ 1118 whose real parts differ by 1e-10 (round-off of a root solver):
    # the quantum is 1e-9 * 1118, so the real parts count as equal and the pair is ordered by
    # imaginary part, -500i first (the documented (re - i im, re + i im))
    z = [(-1000.0 - 1e-10) + 500.0j, -1000.0 - 500.0j]
    np.testing.assert_array_equal(sort_roots(z), [z[1], z[0]])


@pytest.mark.parametrize("coeffs", [[[1.0, 2.0], [3.0, 4.0]], [1.0, math.nan, 2.0]])
def test_characteristic_roots_rejects_2d_and_non_finite(coeffs):
    with pytest.raises(ValueError, match=r"^coeffs: must be a finite 1-D sequence, got"):
        characteristic_roots(coeffs)


def test_characteristic_roots_zero_polynomial_and_all_ones():
    with pytest.raises(ValueError, match=r"^coeffs: the polynomial is identically zero$"):
        characteristic_roots([0.0, 0.0])
    np.testing.assert_allclose(characteristic_roots([1.0, 1.0]), [-1.0], rtol=0, atol=1e-15)  # l + 1 = 0


def test_damping_needs_nonzero_stiffness():
    with pytest.raises(ValueError, match=r"^k: must be nonzero \(omega_n = 0"):
        damping(1.0, 1.0, 0.0)


def test_damping_natural_frequency_and_ratio_with_a_non_unit_mass():
    d = damping(2.0, 1.0, 8.0)
    assert d.omega_n == pytest.approx(2.0, rel=1e-15)  # sqrt(8 / 2) (15.22)
    assert d.xi == pytest.approx(0.125, rel=1e-15)  # 1 / (2 sqrt(16)) (15.23)
    assert d.damping_class == "under-damped"


def test_damping_negative_stiffness_has_no_frequency():
    d = damping(1.0, 1.0, -4.0)
    assert math.isnan(d.omega_n) and math.isnan(d.xi)
    assert d.damping_class == "unstable"


@pytest.mark.parametrize("c, cls", [(0.0, "undamped"), (0.5, "under-damped"), (-0.5, "unstable")])
def test_damping_class_near_zero_damping(c, cls):
    # m = 1, k = 4: xi = c / 4; c = 0 is undamped, any c < 0 unstable (after (15.23))
    assert damping(1.0, c, 4.0).damping_class == cls


def test_free_response_numeric_with_integer_times():
    # integer times must not make integer outputs: compare with the closed form at t = 1, 2, 3
    t = [1, 2, 3]
    x, v = free_response_numeric(1.0, 0.4, 2.0, 1.0, 0.0, t)
    xr, vr = free_response(1.0, 0.4, 2.0, 1.0, 0.0, np.array(t, dtype=float))
    np.testing.assert_allclose(x, xr, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(v, vr, rtol=1e-9, atol=1e-11)


def test_free_response_numeric_at_time_zero_and_without_times():
    x, v = free_response_numeric(1.0, 0.4, 2.0, 0.25, -1.5, [0.0, 0.0])
    np.testing.assert_array_equal(x, [0.25, 0.25])  # the initial state itself
    np.testing.assert_array_equal(v, [-1.5, -1.5])
    x, v = free_response_numeric(1.0, 0.4, 2.0, 0.25, -1.5, [])
    assert x.shape == (0,) and v.shape == (0,) and x.dtype == np.float64


@pytest.mark.parametrize("t", [[-1.0, 1.0], [0.0, math.inf]])
def test_free_response_numeric_rejects_negative_or_infinite_times(t):
    with pytest.raises(ValueError, match=r"^t: all times must be finite and >= 0$"):
        free_response_numeric(1.0, 0.4, 2.0, 1.0, 0.0, t)


def test_characteristic_roots_rejects_complex_coefficients():
    # a characteristic polynomial of a real plant has real coefficients
    with pytest.raises(TypeError):
        characteristic_roots([1.0, 1j, 2.0])


@pytest.mark.parametrize("args, name", [((math.inf, 1.0, 1.0), "m"), ((1.0, math.nan, 1.0), "c"),
                                        ((1.0, 1.0, -math.inf), "k")])
def test_non_finite_plant_parameters_are_named(args, name):
    with pytest.raises(ValueError, match=rf"^{name}: must be finite, got"):
        damping(*args)


def test_mass_must_be_positive():
    with pytest.raises(ValueError, match=r"^m: must be > 0, got"):
        damping(0.0, 1.0, 1.0)


@pytest.mark.parametrize("m, c, k", [(1.0, 1e-4, 1e-8), (1e-8, 1e-4, 1.0)])
def test_double_root_tolerance_is_relative_to_c2_and_4mk(m, c, k):
    # xi = c / (2 sqrt(m k)) = 0.5 in both (hand): far from critical, whatever m / k is
    d = damping(m, c, k)
    assert d.xi == pytest.approx(0.5, rel=1e-12)
    assert d.damping_class == "under-damped"


def test_critically_damped_double_root_with_a_non_unit_mass():
    d = damping(2.0, 4.0, 2.0)  # 2 l^2 + 4 l + 2 = 2 (l + 1)^2 (hand)
    assert d.damping_class == "critically-damped"
    assert d.roots == (complex(-1.0, 0.0), complex(-1.0, 0.0))


@pytest.mark.parametrize("c, expected", [(1e8, (-1e8, -1e-8)), (-1e8, (1e-8, 1e8))])
def test_widely_separated_real_roots_have_full_relative_accuracy(c, expected):
    # l^2 + c l + 1 = 0 with |c| = 1e8: roots -c and -1/c to 1e-16 relative (Vieta: product 1, sum -c);
    # the textbook formula (-c + sqrt(c^2 - 4)) / 2 would lose the small root to cancellation
    r = damping(1.0, c, 1.0).roots
    np.testing.assert_allclose([z.real for z in r], expected, rtol=1e-12, atol=0)


def test_unstable_real_roots_one_and_minus_half():
    # l^2 - 0.5 l - 0.5 = (l - 1)(l + 0.5) (hand)
    r = damping(1.0, -0.5, -0.5).roots
    np.testing.assert_allclose([z.real for z in r], [-0.5, 1.0], rtol=0, atol=1e-15)


def test_free_response_coefficients_real_roots_with_a_small_discriminant():
    # m = 1, c = 2.5, k = 1.5: roots -1.5, -1 (disc 0.25); x0 = 1, v0 = 0 gives A + B = 1,
    # -1.5 A - B = 0, so A = -2, B = 3 (hand, (15.24))
    co = free_response_coefficients(1.0, 2.5, 1.5, 1.0, 0.0)
    assert co.form == "real"
    assert (co.A, co.B) == pytest.approx((-2.0, 3.0), rel=1e-14)


def test_free_response_numeric_keeps_the_shape_of_the_times():
    t = np.array([[0.5, 1.0], [1.5, 2.0]])
    x, v = free_response_numeric(1.0, 0.4, 2.0, 1.0, 0.0, t)
    xr, vr = free_response(1.0, 0.4, 2.0, 1.0, 0.0, t)  # closed form (15.30)
    assert x.shape == (2, 2) and v.shape == (2, 2)
    np.testing.assert_allclose(x, xr, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(v, vr, rtol=1e-9, atol=1e-11)


def test_free_response_numeric_diverging_fails_with_one_error_and_no_warnings():
    # x0 = 1e300 growing like e^{50 t}: the state overflows; the caller gets one SolverError
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SolverError, match=r"^solve_ivp failed"):
            free_response_numeric(1.0, -50.0, 0.0, 1e300, 1e300, [20.0])
