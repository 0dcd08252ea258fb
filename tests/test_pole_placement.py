"""PID pole placement for m x'' + c x' + k x = f (exercise 3): the over-damped and critically
damped target pairs, the input checks and the conjugate-pair tolerance of place_pid.

References: the poles of l^2 + 2 xi w l + w^2 are -xi w +/- w sqrt(xi^2 - 1) (quadratic formula,
(15.16) with m = 1); the gains come from matching m (l^2 + 2 xi w l + w^2)(l + beta) term by term
(module docstring of pipeline.analysis.pole_placement).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.analysis import pid_from_xi_omega_beta, place_pid


def test_overdamped_target_pair_is_real_and_given_by_the_quadratic_formula():
    m, c, k, xi, w, beta = 2.0, 0.5, 3.0, 1.25, 4.0, 7.0
    d = pid_from_xi_omega_beta(m, c, k, xi, w, beta)
    s = w * math.sqrt(xi * xi - 1.0)  # 4 * 0.75 = 3 (hand)
    expected = np.array([-beta, -xi * w - s, -xi * w + s], dtype=complex)  # -7, -8, -2
    expected = expected[np.argsort(expected.real)]
    np.testing.assert_allclose(d.designed_poles, expected, rtol=0, atol=1e-12)
    assert np.all(d.designed_poles.imag == 0.0)
    # the numerically computed closed-loop poles agree (numpy.roots, well-separated roots)
    np.testing.assert_allclose(d.closed_loop_poles, expected, rtol=1e-9, atol=1e-9)
    # gains by hand: kD = m (2 xi w + beta) - c, kP = m (w^2 + 2 xi w beta) - k, kI = m w^2 beta
    assert (d.kD, d.kP, d.kI) == pytest.approx((2 * 17.0 - 0.5, 2 * 86.0 - 3.0, 2 * 112.0), rel=1e-14)


def test_critically_damped_target_has_a_double_real_pole():
    d = pid_from_xi_omega_beta(1.0, 0.0, 0.0, 1.0, 3.0, 5.0)
    # xi = 1: l^2 + 6 l + 9 = (l + 3)^2 (hand)
    np.testing.assert_allclose(d.designed_poles, [-5.0, -3.0, -3.0], rtol=0, atol=1e-15)


@pytest.mark.parametrize("name, args", [("xi", (math.nan, 2.0, 1.0)), ("omega", (0.5, math.inf, 1.0)),
                                        ("beta", (0.5, 2.0, -math.inf))])
def test_non_finite_design_parameters_are_named_in_the_error(name, args):
    with pytest.raises(ValueError, match=rf"^{name}: must be finite, got"):
        pid_from_xi_omega_beta(1.0, 0.1, 2.0, *args)


def test_place_pid_returns_the_requested_poles_and_matching_gains():
    poles = [-1.0 + 2.0j, -1.0 - 2.0j, -4.0]
    d = place_pid(1.5, 0.2, 0.7, poles)
    # (l^2 + 2 l + 5)(l + 4) = l^3 + 6 l^2 + 13 l + 20 (hand); kD = 1.5*6 - 0.2, kP = 1.5*13 - 0.7, kI = 1.5*20
    assert (d.kD, d.kP, d.kI) == pytest.approx((8.8, 18.8, 30.0), rel=1e-13)
    np.testing.assert_allclose(d.designed_poles, [-4.0, -1.0 - 2.0j, -1.0 + 2.0j], rtol=0, atol=1e-15)


@pytest.mark.parametrize("poles", [[-1.0, -2.0], [-1.0, -2.0, math.nan], [-1.0, -2.0, -3.0, -4.0]])
def test_place_pid_needs_exactly_three_finite_poles(poles):
    with pytest.raises(ValueError, match=r"^desired_poles: need 3 finite poles, got"):
        place_pid(1.0, 0.0, 0.0, poles)


def test_conjugate_pair_tolerance_is_1e9_relative_to_the_largest_coefficient():
    # poles -0.1, -0.1 +/- 0.1 i with the lower imaginary part off by eps: the l^2 coefficient of
    # prod(l - p) gets the imaginary part eps (hand), every other |imag| is smaller; the largest
    # |coefficient| is the leading 1, so the tolerance is 1e-9 absolute
    def poles(eps):
        return [-0.1, -0.1 + 0.1j, -0.1 - (0.1 - eps) * 1j]

    with pytest.raises(ValueError, match=r"^desired_poles: complex poles must come in conjugate pairs$"):
        place_pid(1.0, 0.0, 0.0, poles(1.5e-9))
    place_pid(1.0, 0.0, 0.0, poles(0.5e-9))
    # large poles -10, -10 +/- (10 - eps) i: the largest |coefficient| is the constant term, 2000, so
    # the tolerance is 2e-6; the largest imaginary part is the constant term's, 100 eps (hand),
    # so eps = 1e-8 (1e-6) is accepted
    d = place_pid(1.0, 0.0, 0.0, [-10.0, -10.0 + 10.0j, -10.0 - (10.0 - 1e-8) * 1j])
    assert d.kI == pytest.approx(2000.0, rel=1e-9)
