"""Issue 14, class 2: diagnostic thresholds nobody pinned.

(a) pipeline.optimal.pmp: SWITCH_TOL, HAMILTONIAN_TOL, SIGN_TOL (with its window), FINAL_STATE_TOL.
    The exact schedules come from the independent references (tests/reference/one_link.py: energy
    integral, exercise 6; tests/reference/planar_pr.py: scipy shooting + PMP, exercise 9); a switch
    moved by 1e-3 s must fail with the named faults, one moved by 1e-9 s must still pass, and the
    final-state threshold is bracketed from both sides by the reference's own replay.
(b) pipeline.optimal.baselines.FEAS_TOL: the feasibility predicate, peak |Q|/Qmax <= 1 + 1e-6
    (module docstring), on a unit mass (Q = qdd by hand).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest

from pipeline.optimal.bangbang import Structure
from pipeline.optimal.pmp import verify_bang_bang
from pipeline.robots.textbook import InvertedPendulum, PlanarPR
from tests.reference import one_link, planar_pr


def _structure(switch_times, first_signs, T) -> Structure:
    """Phases from per-joint switch times (the construction of one_link.bang_segments)."""
    cuts = sorted({0.0, T} | {t for ts in switch_times for t in ts})
    signs = [[first_signs[i] * (-1) ** sum(t < 0.5 * (a + b) for t in switch_times[i]) for i in range(len(first_signs))]
             for a, b in zip(cuts[:-1], cuts[1:])]
    return Structure(np.array(signs, float), np.diff(cuts), True)


# exercise 6: inverted pendulum, m = l = 1, c = 0, |Q| <= 120, 45 deg -> -45 deg at rest
EX6 = InvertedPendulum({"m": 1.0, "l": 1.0, "c": 0.0, "g": 9.81})
EX6_X0, EX6_XF = np.array([math.pi / 4, 0.0]), np.array([-math.pi / 4, 0.0])
# exercise 9: PR arm, m1 = m2 = 1, l2 = 1, |F1|, |Q2| <= 100, (0, 0) -> (1 m, 90 deg) at rest
EX9 = PlanarPR({"m1": 1.0, "m2": 1.0, "l2": 1.0})
EX9_X0, EX9_XF = np.zeros(4), np.array([1.0, math.pi / 2, 0.0, 0.0])
GRID = 1000


@lru_cache(maxsize=None)
def _ex9():
    return planar_pr.time_optimal()


def _ex6_check(shift, xf=EX6_XF):
    r = one_link.time_optimal()
    s = _structure([[r["switch_times"][0] + shift]], [-1], r["T_star"])
    return verify_bang_bang(EX6, EX6_X0, s, [120.0], xf=xf, grid=GRID)


def _ex6_reference_miss(shift):
    """max |x(T) - xf| of the reference replay (one_link.integrate_bang, DOP853) of the shifted schedule."""
    r = one_link.time_optimal()
    t1, T = r["switch_times"][0] + shift, r["T_star"]
    x, _ = one_link.integrate_bang(one_link.make_model(), one_link.bang_segments([[t1]], [-1], [120.0], T),
                                   EX6_X0)
    return float(np.max(np.abs(x - EX6_XF)))


def _ex9_check(shift, with_goal=True):
    r = _ex9()
    sw = [list(r["switch_times_q1"]), list(r["switch_times_q2"])]
    sw[0][2] += shift  # the last switch of the slider force
    return verify_bang_bang(EX9, EX9_X0, _structure(sw, [1, 1], r["T_star"]), [100.0, 100.0],
                            xf=EX9_XF if with_goal else None, grid=GRID)


def test_exact_exercise_6_schedule_passes_and_window_is_documented():
    # reference: one_link energy integral (T*, t1); window = max(2 T/(grid - 1), 1e-6 T) (pmp docstring)
    c = _ex6_check(0.0)
    assert c.ok, c.message
    assert c.message.startswith("PMP verified")
    T = one_link.time_optimal()["T_star"]
    assert c.window == pytest.approx(2 * T / (GRID - 1), rel=1e-12)
    assert c.T == pytest.approx(T, rel=1e-14)
    assert c.sign_agreement == 1.0 and not c.missed_switches and not c.extra_switches


def test_exercise_6_switch_moved_1ms_fails_on_the_goal():
    # reference: the replay of the shifted schedule by tests/reference/one_link.integrate_bang
    # (0.2526 by that replay); the system is square (1 switch + H(T) = 2 unknowns), so the goal is
    # the discriminating test (pmp docstring)
    c = _ex6_check(1e-3)
    assert not c.ok
    assert c.final_state_error == pytest.approx(_ex6_reference_miss(1e-3), rel=1e-6)
    assert "final state misses the goal by" in c.message and "> 1e-06" in c.message
    # without the goal it is an extremal of the endpoint it reaches
    assert _ex6_check(1e-3, xf=None).ok


@pytest.mark.parametrize("shift,passes", [(1e-9, True), (1e-8, False)])
def test_final_state_threshold_is_bracketed(shift, passes):
    # reference: FINAL_STATE_TOL = 1e-6 (pmp docstring); the reference replay misses the goal by
    # ~2.5e-7 (shift 1e-9 s) and ~2.5e-6 (shift 1e-8 s): one on each side of the threshold
    miss = _ex6_reference_miss(shift)
    assert (miss < 1e-6) == passes, miss   # the bracket itself, by the reference
    c = _ex6_check(shift)
    assert c.final_state_error == pytest.approx(miss, rel=1e-2)   # both ~1e-10 from integration noise
    assert c.ok is passes, c.message
    assert ("final state misses the goal" in c.message) is (not passes)


def test_exact_exercise_9_schedule_passes():
    # reference: tests/reference/planar_pr.py (4 switches + T from the boundary conditions and PMP, fsolve)
    c = _ex9_check(0.0)
    assert c.ok, c.message
    assert c.residual_switch < 1e-9 and c.hamiltonian_max_dev < 1e-9 and c.sign_agreement == 1.0
    assert _ex9_check(1e-9).ok   # a 1e-9 s error is below every threshold


def test_exercise_9_switch_moved_1ms_fails_with_named_faults():
    # reference: the exact schedule of tests/reference/planar_pr.py with its last F1 switch moved by
    # 1e-3 s. Exercise 9 has 4 switch conditions + H(T) for 4 unknowns (over-determined), so the
    # switch and H residuals (measured 3e-5, 5e-5: above 1e-6), the sign test (one grid point
    # outside the +-window: 99.95 % < 100 %) and the zero-crossing tests all see it, goal or not
    for with_goal in (True, False):
        c = _ex9_check(1e-3, with_goal)
        assert not c.ok
        m = c.message
        assert "phi(t_s) residual" in m and "> 1e-06" in m, m
        assert "max |H|" in m, m
        assert 1e-6 < c.residual_switch < 1e-3 and 1e-6 < c.hamiltonian_max_dev < 1e-3
        assert "u = -umax sign(phi) on only" in m, m
        assert 0.99 < c.sign_agreement < 1.0
        assert c.missed_switches and all(i == 0 for i, _ in c.missed_switches)
        assert c.extra_switches and all(i == 0 for i, _ in c.extra_switches)
        assert ("final state misses the goal" in m) is with_goal


# ---- (b) the baselines' feasibility tolerance ------------------------------------------------------
@pytest.mark.parametrize("excess,feasible", [(1e-3, False), (2e-6, False), (5e-7, True), (1e-12, True), (0.0, True),
                                             (-0.1, True)])
def test_baseline_feasibility_predicate(excess, feasible):
    # reference (hand): a unit mass (m = 1, c = k = 0) has Q = qdd, so a motion with constant
    # qdd = (1 + excess) Qmax peaks at |Q|/Qmax = 1 + excess; feasible <=> excess <= FEAS_TOL = 1e-6
    from pipeline.optimal.baselines import _finish
    from pipeline.robots.textbook import MassSpringDamper

    robot = MassSpringDamper({"m": 1.0})
    qmax, a = 2.0, 2.0 * (1 + excess)
    t = np.linspace(0.0, 1.0, 11)
    q, qd, qdd = (0.5 * a * t**2)[:, None], (a * t)[:, None], np.full((11, 1), a)
    b = _finish(robot, "probe", [qmax], 1.0, t, q, qd, qdd, [0.0, 1.0], None, "probe", 0.0, {})
    assert b.peak_ratio == pytest.approx(1 + excess, rel=1e-15, abs=1e-15)
    assert b.feasible is feasible
    assert ("within the torque limits" in b.message) is feasible
    assert ("exceeds the torque limit of joint 1" in b.message) is (not feasible)


@pytest.mark.parametrize("peak,cell", [(1 + 1e-3, "no"), (1 + 1e-12, "yes"), (1.0, "yes")])
def test_optimum_row_feasibility_uses_the_same_tolerance(peak, cell):
    # reference (hand): the free-path optimum row says "yes" iff peak <= 1 + 1e-6 (FEAS_TOL)
    from pipeline.optimal.baselines import table

    _, rows = table([], T_star=0.5, optimum_peak=peak)
    assert rows[0][0] == "free-path optimum" and rows[0][5] == cell
