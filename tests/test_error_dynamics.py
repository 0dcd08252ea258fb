"""Error dynamics of computed-torque control, e'' + kD e' + kP e = 0 (15.46): the gains of
(15.40)-(15.41), the roots with a small positive discriminant, and the printed (15.49).

References: quadratic formula l = (-kD +/- sqrt(kD^2 - 4 kP)) / 2 for l^2 + kD l + kP = 0, and
l = (-kD +/- sqrt(kD^2 - 4 m kP)) / (2 m) for the printed m l^2 + kD l + kP = 0 (hand).
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.analysis import error_matrix, example392_roots, gains_from_omega_xi, oscillator_error_roots
from pipeline.analysis.error_dynamics import oscillator_roots_printed_15_49


def test_integer_frequencies_are_squared_in_floating_point():
    # kP = w^2 (15.40): 2**33 squared is 2**66, beyond int64; the gain must still be exact in float
    kP, kD = gains_from_omega_xi([2**33, 3], [1, 0])
    np.testing.assert_allclose(kP, [2.0**66, 9.0], rtol=1e-15)
    np.testing.assert_allclose(kD, [2.0**34, 0.0], rtol=1e-15)  # kD = 2 xi w (15.41)
    assert kP.dtype == np.float64 and kD.dtype == np.float64


def test_real_roots_with_a_discriminant_below_one():
    # kD = 2.5, kP = 1.5: kD^2 - 4 kP = 0.25, l = (-2.5 +/- 0.5)/2 = -1.5, -1 (hand)
    np.testing.assert_allclose(oscillator_error_roots(1.5, 2.5), [-1.5, -1.0], rtol=0, atol=1e-15)


def test_printed_15_49_for_a_light_mass():
    # m = 0.5, kP = 1, kD = 3: disc = 9 - 2 = 7, l = (-3 +/- sqrt 7) / 1 (hand)
    s7 = np.sqrt(7.0)
    np.testing.assert_allclose(oscillator_roots_printed_15_49(0.5, 1.0, 3.0), [-3.0 - s7, -3.0 + s7],
                               rtol=1e-14)


@pytest.mark.parametrize("m", [0.0, -1.0])
def test_printed_15_49_needs_a_positive_mass(m):
    with pytest.raises(ValueError, match=r"^m: must be > 0, got"):
        oscillator_roots_printed_15_49(m, 1.0, 1.0)


def test_example392_printed_15_49_defaults_to_unit_mass():
    # with the default m = 1 the printed (15.49) coincides with the correct roots (its docstring)
    r = example392_roots(4.0, 2.0)  # l = -1 +/- i sqrt 3 (hand)
    np.testing.assert_allclose(r.printed_15_49, r.correct, rtol=0, atol=1e-15)
    np.testing.assert_allclose(r.correct, [-1 - 1j * np.sqrt(3.0), -1 + 1j * np.sqrt(3.0)], rtol=1e-15)


def test_error_matrix_from_scalars_vectors_and_full_matrices():
    # (15.36): [[0, I], [-kP, -kD]]; a scalar is a 1x1 gain, a vector the diagonal (hand)
    np.testing.assert_array_equal(error_matrix(4.0, 2.0), [[0.0, 1.0], [-4.0, -2.0]])
    KP = np.array([[4.0, 1.0], [1.0, 9.0]])
    A = error_matrix(KP, [2.0, 3.0])
    np.testing.assert_array_equal(A, [[0, 0, 1, 0], [0, 0, 0, 1], [-4, -1, -2, 0], [-1, -9, 0, -3]])


@pytest.mark.parametrize("kP, kD, message", [
    (np.ones((2, 3)), np.ones((2, 3)), r"^kP: must be a scalar, a vector of diagonal entries or a square matrix, got shape \(2, 3\)$"),
    (np.ones((2, 2, 2)), np.ones((2, 2)), r"^kP: must be a scalar, .* got shape \(2, 2, 2\)$"),
    ([1.0, 2.0], np.ones((3, 2)), r"^kD: must be a scalar, .* got shape \(3, 2\)$"),
    ([1.0, np.inf], [1.0, 1.0], r"^kP: must be finite$"),
    ([1.0, 1.0], [np.nan, 1.0], r"^kD: must be finite$"),
    ([1.0, 2.0], [1.0, 2.0, 3.0], r"^kP, kD: shapes differ, \(2, 2\) vs \(3, 3\)$"),
])
def test_error_matrix_rejects_bad_gains_by_name(kP, kD, message):
    with pytest.raises(ValueError, match=message):
        error_matrix(kP, kD)
