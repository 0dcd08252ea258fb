"""The shortest cubic rest-to-rest motion within the torque limits (pipeline.optimal.cubic) on cases
with closed forms.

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


def test_small_accelerations_are_not_mistaken_for_none():
    # m = 0.01: |A| = m |dx| |6 - 12 s| <= 0.06 everywhere, yet T_min = sqrt(6 m |dx| / Qmax) = sqrt(0.3)
    robot = build_robot("mass_spring_damper", {"m": 0.01})
    T = cubic_min_time(robot, np.array([0.0]), np.array([1.0]), [0.2], 1.0)
    assert T == pytest.approx(np.sqrt(0.3), rel=1e-12)


def test_no_motion_has_no_cubic_duration():
    robot = build_robot("mass_spring_damper", {"m": 1.0})
    with pytest.raises(SolverError, match="no cubic duration"):
        cubic_min_time(robot, np.array([0.5]), np.array([0.5]), [1.0], 1.0)


@pytest.mark.parametrize("c, Qmax", [(2.5, 4.0), (0.5, 0.7)])
@pytest.mark.parametrize("hint", [0.1, 1.0, 10.0])
def test_damped_minimum_time_whatever_the_hint(c, Qmax, hint):
    # the bisection brackets T from the hint up (doubling) or down (halving): the same T from any
    # hint, against brentq on the torque of the damped cubic scanned finely (as above)
    m, dx = 1.0, 1.0
    robot = build_robot("mass_spring_damper", {"m": m, "c": c})
    s = np.linspace(0.0, 1.0, 200001)

    def excess(T_):
        return np.max(np.abs(m * dx * (6 - 12 * s) / T_**2 + c * dx * (6 * s - 6 * s**2) / T_)) - Qmax
    ref = brentq(excess, 0.1, 50.0, xtol=1e-14)
    T = cubic_min_time(robot, np.array([0.0]), np.array([dx]), [Qmax], hint)
    assert T == pytest.approx(ref, rel=1e-9)


def test_two_joints_minimum_over_both_against_a_fine_scan():
    # the 2R of exercise 8 (gravity, coupling): T_min = 1 / sqrt(min over s and joints of
    # (Qmax_i - sign(A_i) G_i) / |A_i|), here minimised by brute force on 20001 instants of
    # the model's own inverse dynamics instead of the zoomed search
    robot = build_robot("planar_2r", {"m1": 1.0, "m2": 1.0, "l1": 1.0, "l2": 1.0, "g": 9.81})
    q0, qf, lim = np.array([0.0, 0.0]), np.array([np.pi / 2, np.pi / 3]), np.array([100.0, 60.0])
    T = cubic_min_time(robot, q0, qf, lim, 1.0)
    s = np.linspace(0.0, 1.0, 20001)
    q, qd, qdd = cubic_states(q0, qf, 1.0, s)
    Q = np.array(robot.mapped("id", len(s))(q.T, qd.T, qdd.T)).T
    G = np.array(robot.mapped("G", len(s))(q.T)).T
    A = Q - G
    with np.errstate(divide="ignore"):
        u = np.where(np.abs(A) > 0, (lim - np.sign(A) * G) / np.abs(A), np.inf)
    assert T == pytest.approx(1 / np.sqrt(u.min()), rel=1e-7)


def test_pendulum_whose_worst_instant_is_inside_the_motion():
    # no velocity-dependent torque (the 1/T^2 branch), pendulum m = l = 1 from 0.3 to 3.0 rad with
    # Qmax = 10, just above the peak gravity torque 9.81 on the way: the worst instant is inside
    # the motion (s ~ 0.447, not an end), so the zoomed search must resolve it. Reference: brute
    # force on 200001 instants of the model's inverse dynamics (its own resolution ~1e-10)
    robot = build_robot("pendulum", {"m": 1.0, "l": 1.0})
    q0, qf, L = np.array([0.3]), np.array([3.0]), 10.0
    s = np.linspace(0.0, 1.0, 200001)
    q, qd, qdd = cubic_states(q0, qf, 1.0, s)
    Q = np.array(robot.mapped("id", len(s))(q.T, qd.T, qdd.T)).ravel()
    G = np.array(robot.mapped("G", len(s))(q.T)).ravel()
    A = Q - G
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(np.abs(A) > 0, (L - np.sign(A) * G) / np.abs(A), np.inf)
    assert 0.4 < s[np.argmin(u)] < 0.5
    assert cubic_min_time(robot, q0, qf, [L], 1.0) == pytest.approx(1 / np.sqrt(u.min()), rel=1e-8)
