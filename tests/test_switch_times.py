"""The switch-instant parametrisation of a bang-bang schedule (optimal.switch_times), by hand and
against finite differences of the shooting map."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.optimal.bangbang import _shooting, _steps_by_position
from pipeline.optimal.structure import MotionTask, Structure
from pipeline.optimal.switch_times import SwitchTimes

# two joints: + + | + - | - - (joint 2 at 1.0 s, joint 1 at 1.5 s), T = 4 s
TWO = Structure(np.array([[1, 1], [1, -1], [-1, -1]], float), np.array([1.0, 0.5, 2.5]), True)


def test_of_lists_each_switch_with_its_joint_and_scales_by_T():
    par, z0 = SwitchTimes.of(TWO)
    assert par.joints.tolist() == [1, 0] and par.first.tolist() == [1, 1] and par.T0 == 4.0
    np.testing.assert_allclose(z0, [1.0 / 4, 1.5 / 4, 1.0], rtol=0, atol=0)
    # a boundary where both joints switch at once is two switches at the same instant
    both = Structure(np.array([[1, 1], [-1, -1]], float), np.array([1.0, 1.0]), True)
    par, z0 = SwitchTimes.of(both)
    assert par.joints.tolist() == [0, 1]
    np.testing.assert_allclose(z0, [0.5, 0.5, 1.0], rtol=0, atol=0)


def test_layout_follows_the_instants_when_two_joints_swap():
    par, _ = SwitchTimes.of(TWO)
    # joint 1's switch (0.5 s) now before joint 2's (2 s), T = 3 s: + + | - + | - -
    order, d, signs = par.layout(np.array([2.0, 0.5, 3.0]) / 4)
    assert order.tolist() == [1, 0]
    np.testing.assert_allclose(d, [0.5, 1.5, 1.0], rtol=1e-15)
    assert signs.tolist() == [[1, 1], [-1, 1], [-1, -1]]
    # at the crossing the middle phase has length zero; ties keep the guess order
    order, d, signs = par.layout(np.array([1.0, 1.0, 3.0]) / 4)
    assert order.tolist() == [0, 1] and d.tolist() == [1.0, 0.0, 2.0]
    assert signs.tolist() == [[1, 1], [1, -1], [-1, -1]]
    st = par.structure(np.array([2.0, 0.5, 3.0]) / 4)
    assert st.joint_switch_times() == [[0.5], [2.0]] and st.bang_bang


def test_ordering_rows_keep_each_joints_switches_in_order_and_before_T():
    # joint 1 switches twice (events 0 and 2), joint 2 once (event 1): rows z2 - z0, z3 - z2, z3 - z1
    st = Structure(np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], float), np.array([1.0, 1.0, 1.0, 1.0]), True)
    par, z0 = SwitchTimes.of(st)
    assert par.joints.tolist() == [0, 1, 0]
    A = par.ordering()
    expected = np.array([[-1, 0, 1, 0], [0, 0, -1, 1], [0, -1, 0, 1]], float)
    np.testing.assert_array_equal(A, expected)
    np.testing.assert_allclose(A @ z0, [0.5, 0.25, 0.5], rtol=1e-15)


def test_steps_by_position_repeat_a_phase_count_for_each_joint_switching_into_it():
    both = Structure(np.array([[1, 1], [-1, -1], [1, -1]], float), np.array([1.0, 1.0, 1.0]), True)
    # phase 1 opens with two switches: a zero-length phase, then phase 1 itself; phase 2 with one
    assert _steps_by_position(both, [8, 16, 32]) == [8, 16, 16, 32]


def test_chain_rule_equals_differences_of_the_shooting_map_in_the_instants():
    # the free mass of tests/test_bangbang.py (m = 2, no spring or damper) under |u| <= 2: the end
    # state after the layout of z, differentiated by central differences in z, against chain() of
    # the duration Jacobian
    from tests.test_bangbang import _mass

    robot = _mass("textbook")
    one = Structure(np.array([[1], [-1], [1]], float), np.array([0.4, 0.7, 0.3]), True)
    par, z0 = SwitchTimes.of(one)
    x0, xf, xs = np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([1.0, 2.0])
    lim = np.array([2.0])

    def end(z):
        _, d, signs = par.layout(z)
        return _shooting(robot, MotionTask.of(x0, xf, lim, xs), signs * lim[None, :], [8] * 3)[0](d)

    order, d, signs = par.layout(z0)
    J_tau = _shooting(robot, MotionTask.of(x0, xf, lim, xs), signs * lim[None, :], [8] * 3)[1](d)[1]
    h = 1e-6
    fd = np.column_stack([(end(z0 + h * e) - end(z0 - h * e)) / (2 * h) for e in np.eye(3)])
    np.testing.assert_allclose(par.chain(order, J_tau), fd, rtol=1e-7, atol=1e-8)
    # by hand: v(T) = sum_p u_p tau_p / m, so moving the +2 -> -2 switch later gives dv/dt_1 =
    # (2 - (-2)) / m = 2, times T0 = 1.4 (z = t / T0) over the speed scale xs_v = 2
    assert par.chain(order, J_tau)[1, 0] == pytest.approx(2.0 * 1.4 / 2.0, rel=1e-12)


def test_a_schedule_shorter_than_a_second_is_scaled_by_its_own_length():
    # T = 0.25 + 0.25 = 0.5 s: T0 is T itself (the 1e-300 floor only guards T = 0), so z0 = [0.5, 1]
    par, z0 = SwitchTimes.of(Structure(np.array([[1.0], [-1.0]]), np.array([0.25, 0.25]), True))
    assert par.T0 == 0.5
    np.testing.assert_allclose(z0, [0.5, 1.0], rtol=0, atol=0)


def test_a_joint_switching_back_gets_its_first_sign_again():
    # joint 1: + -> - at 1 s, - -> + at 3 s; joint 2: + -> - at 2 s. The layout of z0 is the
    # structure itself, so the last phase has joint 1 back at +1 (a flip, not a set to -1)
    signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], float)
    st = Structure(signs, np.array([1.0, 1.0, 1.0, 1.0]), True)
    par, z0 = SwitchTimes.of(st)
    order, d, got = par.layout(z0)
    assert order.tolist() == [0, 1, 2] and got.tolist() == signs.tolist()
    np.testing.assert_allclose(d, [1.0, 1.0, 1.0, 1.0], rtol=1e-15)
    # starting from -1 (mirror image): every sign negated
    _, _, neg = SwitchTimes.of(Structure(-signs, st.durations, True))[0].layout(z0)
    assert neg.tolist() == (-signs).tolist()


def test_ties_keep_the_guess_order_beyond_numpys_small_array_sort():
    # 40 switches of one joint, the first 20 moved to 0.5, the last 20 to 0.25: sorted by instant
    # with ties in guess order (a stable sort) the layout puts events 20..39 first, then 0..19;
    # numpy's default sort is not stable beyond 16 elements
    n_sw = 40
    signs = np.array([[(-1.0) ** k] for k in range(n_sw + 1)])
    par, _ = SwitchTimes.of(Structure(signs, np.ones(n_sw + 1), True))
    z = np.array([0.5] * 20 + [0.25] * 20 + [1.0])
    order, d, _ = par.layout(z)
    assert order.tolist() == list(range(20, 40)) + list(range(20))
    assert d.tolist() == [0.25 * 41] + [0.0] * 19 + [0.25 * 41] + [0.0] * 19 + [0.5 * 41]


def test_a_structure_without_switches_gives_an_integer_index_array():
    # one phase: no switches (E = 0); ``joints`` still indexes arrays (an empty float array would not)
    par, z0 = SwitchTimes.of(Structure(np.array([[1.0, -1.0]]), np.array([2.0]), True))
    assert par.E == 0 and np.zeros(2)[par.joints].shape == (0,)
    np.testing.assert_allclose(z0, [1.0], rtol=0, atol=0)
    assert par.ordering().shape == (0, 1)
