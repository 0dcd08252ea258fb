"""The cubic baseline on cases with closed forms (written from mutation survivors of optimal/cubic.py).

A free mass m x'' = Q along x = x0 + dx (3 s^2 - 2 s^3), s = t / T, needs |Q| = m |dx| |6 - 12 s| / T^2,
largest at the ends: T_min = sqrt(6 m |dx| / Qmax). With damping c the torque is
m dx (6 - 12 s) / T^2 + c dx (6 s - 6 s^2) / T, whose shortest admissible T is found here by a
brute-force scan of s and scipy's brentq on T.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from pipeline.optimal.cubic import cubic_dense, cubic_min_time, cubic_states
from pipeline.robots import build_robot
from pipeline.spec.faults import SolverError


def test_cubic_states_by_hand():
    q0, qf, T = np.array([0.5, -1.0]), np.array([2.0, 1.0]), 2.0
    q, qd, qdd = cubic_states(q0, qf, T, [0.0, 0.25, 1.0])
    dq = qf - q0
    for k, s in enumerate((0.0, 0.25, 1.0)):
        np.testing.assert_allclose(q[k], q0 + dq * (3 * s**2 - 2 * s**3), rtol=0, atol=1e-15)
        np.testing.assert_allclose(qd[k], dq * (6 * s - 6 * s**2) / T, rtol=0, atol=1e-15)
        np.testing.assert_allclose(qdd[k], dq * (6 - 12 * s) / T**2, rtol=0, atol=1e-15)


def test_cubic_dense_clips_to_the_motion_and_maps_arrays():
    dense = cubic_dense(np.array([0.0]), np.array([1.0]), 2.0)
    q, qd, qdd = dense(-1.0)
    assert (q[0], qd[0], qdd[0]) == (0.0, 0.0, 1.5)        # s = 0: at rest, q'' = 6 / T^2
    q, qd, qdd = dense(3.0)
    assert (q[0], qd[0], qdd[0]) == (1.0, 0.0, -1.5)       # s = 1
    qs, _, _ = dense.many(np.array([0.0, 1.0, 2.0, 5.0]))
    np.testing.assert_allclose(qs[:, 0], [0.0, 0.5, 1.0, 1.0], rtol=0, atol=1e-15)


@pytest.mark.parametrize("m, dx, Qmax", [(2.0, 1.5, 3.0), (0.5, -2.0, 7.0)])
def test_free_mass_minimum_time_closed_form(m, dx, Qmax):
    robot = build_robot("mass_spring_damper", {"m": m})
    T = cubic_min_time(robot, np.array([0.3]), np.array([0.3 + dx]), [Qmax], 1.0)
    assert T == pytest.approx(np.sqrt(6 * m * abs(dx) / Qmax), rel=1e-12)


def test_damped_mass_minimum_time_against_a_scan():
    m, c, dx, Qmax = 1.0, 2.5, 1.0, 4.0
    robot = build_robot("mass_spring_damper", {"m": m, "c": c})
    T = cubic_min_time(robot, np.array([0.0]), np.array([dx]), [Qmax], 1.0)
    s = np.linspace(0.0, 1.0, 200001)

    def excess(T_):
        return np.max(np.abs(m * dx * (6 - 12 * s) / T_**2 + c * dx * (6 * s - 6 * s**2) / T_)) - Qmax
    ref = brentq(excess, 0.5, 5.0, xtol=1e-14)
    # the scan's grid (5e-6 in s) resolves the peak to ~1e-11 relative
    assert T == pytest.approx(ref, rel=1e-9)


def test_gravity_beyond_the_limit_has_no_cubic():
    # a pendulum (m g l = 9.81) held at 90 deg needs 9.81 N m: a limit of 9 cannot do it at any speed
    robot = build_robot("pendulum", {"m": 1.0, "l": 1.0})
    with pytest.raises(SolverError, match="gravity alone exceeds"):
        cubic_min_time(robot, np.array([0.0]), np.array([np.pi / 2]), [9.0], 1.0)
