"""Integrators and transcription pieces against closed forms."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pipeline.optimal.direct import rk_step


def _pendulum_ode():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    return ca.Function("ode", [x, u], [ca.vertcat(x[1], -9.81 * ca.sin(x[0]) + u)])


@pytest.mark.parametrize("scheme, order", [("rk4", 4), ("rk6", 6)])
def test_convergence_order(scheme, order):
    """Halving the step divides the error by 2^order (reference: DOP853 at rtol 1e-13)."""
    ode = _pendulum_ode()
    ref = solve_ivp(lambda t, y: [y[1], -9.81 * np.sin(y[0]) + 0.5], (0, 2), [1.0, 0.0], method="DOP853",
                    rtol=2.5e-14, atol=1e-15).y[:, -1]
    errs = []
    for M in (40, 80, 160):
        x = np.array(rk_step(ode, 2, 1, M, scheme)([1.0, 0.0], 0.5, 2.0)).ravel()
        errs.append(np.max(np.abs(x - ref)))
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - order) < 0.5), rates


def test_double_integrator_is_exact_for_constant_input():
    """x'' = u with constant u is a polynomial of degree 2: both schemes integrate it exactly."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    ode = ca.Function("ode", [x, u], [ca.vertcat(x[1], u)])
    for scheme in ("rk4", "rk6"):
        y = np.array(rk_step(ode, 2, 1, 1, scheme)([0.0, 0.0], 1.0, 1.0)).ravel()
        np.testing.assert_allclose(y, [0.5, 1.0], rtol=0, atol=1e-15)
