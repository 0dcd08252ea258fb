"""The state-arc pieces of pipeline.optimal.arcs on hand-made inputs: runs, labels and patterns of
a mode structure, the events each joint's torques and state flags give (switches, pulses, entries
to and exits from velocity and position arcs), detect_arcs on a direct solution, the mixed-mode
dynamics, the entry conditions, every row of the multi-phase problem, the KKT residual, Newton and
SLSQP on the phase durations, and refine_arcs on a free mass. Each case is small enough to derive
by hand (or in closed form) in the comment beside it.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.optimal.arcs import ArcStructure, _joint_events, _runs, detect_arcs, kkt_residual
from pipeline.optimal.structure import MotionTask, RefineSettings


def test_runs_are_maximal_constant_blocks():
    # [1 1 0 -1 -1 -1 2] -> (class, first, end) blocks
    assert _runs(np.array([1, 1, 0, -1, -1, -1, 2])) == [(1, 0, 2), (0, 2, 3), (-1, 3, 6), (2, 6, 7)]
    assert _runs(np.array([0])) == [(0, 0, 1)]


def test_arc_labels_and_pattern_for_every_mode():
    # one phase per mode code of the module docstring, 1 s each
    codes = [1, -1, 2, -2, 3, -3, 0]
    s = ArcStructure(np.array(codes)[:, None], np.ones(7), False)
    labels = [a[0] for a in s.arcs()[0]]
    assert labels == ["+max", "-max", "on +v limit", "on -v limit", "on upper q limit", "on lower q limit", "interior"]
    assert [a[1:] for a in s.arcs()[0]][:2] == [(0.0, 1.0), (1.0, 2.0)]
    assert s.pattern() == "+-vVpP?"
    assert s.junction_times() == [[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]]
    assert s.has_state_arcs and not ArcStructure(np.array([[1], [-1]]), np.ones(2), True).has_state_arcs


def test_joint_events_place_a_smeared_switch_by_the_torque_integral():
    # + + + 0 - - - -: one interior interval between two opposite bangs, its scaled torque 0.5:
    # the switch t0 + (mean - after) / (before - after) h = 0.3 + (0.5 + 1) / 2 * 0.1 = 0.375
    cls = np.array([1, 1, 1, 0, -1, -1, -1, -1])
    s = np.array([1, 1, 1, 0.5, -1, -1, -1, -1], float)
    first, events, problems = _joint_events(s, cls, 0.1, 0.8, 1e-3, 2, "j")
    assert first == 1 and problems == []
    assert len(events) == 1 and events[0][1] == -1
    assert events[0][0] == pytest.approx(0.375, abs=1e-15)


def test_joint_events_enter_a_velocity_arc_at_the_middle_of_the_transition():
    # + + 0 v v v: a bang, one transition interval, then the velocity arc (class 2). Not two bangs,
    # so no torque-integral placement: the entry is the transition's midpoint 0.2 + 0.1 / 2 = 0.25
    cls = np.array([1, 1, 0, 2, 2, 2])
    s = np.array([1, 1, 0.5, 0.2, 0.2, 0.2])
    first, events, problems = _joint_events(s, cls, 0.1, 0.6, 1e-3, 2, "j")
    assert first == 1 and problems == []
    assert events == [(pytest.approx(0.25, abs=1e-15), 2)]
    # a change exactly on a node (no transition interval): the node itself
    first, events, _ = _joint_events(np.array([1, 1, 0.2, 0.2]), np.array([1, 1, 2, 2]), 0.1, 0.4, 1e-3, 2, "j")
    assert events == [(pytest.approx(0.2, abs=1e-15), 2)]


def _direct(X, U, T):
    return SimpleNamespace(X=np.asarray(X, float), U=np.asarray(U, float), T=float(T))


def test_detect_arcs_reads_a_cruise_on_the_velocity_limit():
    # one joint, v = 1, 9 intervals of 0.1 s: full torque for 3, on the limit (qd = 1 at nodes 3..6)
    # for 3, full braking for 3 -> modes +max / on +v limit / -max with junctions at 0.3 and 0.6 s
    qd = [0, 1 / 3, 2 / 3, 1, 1, 1, 1, 2 / 3, 1 / 3, 0]
    X = np.c_[np.zeros(10), qd]
    U = np.array([1, 1, 1, 0.2, 0.2, 0.2, -1, -1, -1])[:, None]
    s = detect_arcs(_direct(X, U, 0.9), [1.0], [1.0], None, sat_tol=1e-3, max_transition=2)
    assert s.refinable
    assert s.pattern() == "+v-"
    np.testing.assert_allclose(s.junction_times()[0], [0.3, 0.6], atol=1e-15)
    # the node speed counts as on the limit within state_tol (default 1e-4 relative): 1 - 0.5e-4 is on
    # it, 1 - 1.5e-4 is not (then the cruise is an interior arc, not refinable)
    on = detect_arcs(_direct(np.c_[np.zeros(10), np.where(np.array(qd) == 1, 1 - 0.5e-4, qd)], U, 0.9),
                     [1.0], [1.0], None, sat_tol=1e-3, max_transition=2)
    off = detect_arcs(_direct(np.c_[np.zeros(10), np.where(np.array(qd) == 1, 1 - 1.5e-4, qd)], U, 0.9),
                      [1.0], [1.0], None, sat_tol=1e-3, max_transition=2)
    assert on.pattern() == "+v-" and not off.refinable


def test_kkt_residual_hand_cases():
    z = np.array([0.5, 0.5])
    no_eq, no_in = np.zeros((0, 2)), (np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0))
    # min z1 + z2 s.t. z1 + z2 = 1: grad + lambda [1, 1] = 0 at lambda = -1 -> 0
    assert kkt_residual(np.ones(2), np.array([[1.0, 1.0]]), *no_in, z) == pytest.approx(0.0, abs=1e-12)
    # grad [1, 0] with the inequality z1 <= 1 active (g = 1 = hi): mu >= 0 on +[1, 0] cannot cancel
    # +1 -> residual 1; with z1 >= 1 active (g = lo) the row is -[1, 0] and mu = 1 cancels it -> 0
    Ai = np.array([[1.0, 0.0]])
    g = np.array([1.0])
    assert kkt_residual(np.array([1.0, 0.0]), no_eq, Ai, g, np.array([-5.0]), np.array([1.0]), z) \
        == pytest.approx(1.0, abs=1e-12)
    assert kkt_residual(np.array([1.0, 0.0]), no_eq, Ai, g, np.array([1.0]), np.array([5.0]), z) \
        == pytest.approx(0.0, abs=1e-12)
    # active means within active_tol = 1e-8 of the bound: at hi - 1e-8 it is, at hi - 1.5e-8 it is not
    for gap, active in ((1e-8, True), (1.5e-8, False)):
        r = kkt_residual(np.array([-1.0, 0.0]), no_eq, Ai, np.array([1.0 - gap]), np.array([-5.0]),
                         np.array([1.0]), z)
        # grad [-1, 0] + mu [1, 0] = 0 at mu = 1 when the bound is active, else 1 is left
        assert r == pytest.approx(0.0 if active else 1.0, abs=1e-12)
    # a duration at its bound z1 = 0: the bound's row is -e1, so grad [1, 0] is cancelled (mu = 1) -> 0,
    # while grad [-1, 0] is not -> 1
    z0 = np.array([0.0, 0.5])
    assert kkt_residual(np.array([1.0, 0.0]), no_eq, *no_in, z0) == pytest.approx(0.0, abs=1e-12)
    assert kkt_residual(np.array([-1.0, 0.0]), no_eq, *no_in, z0) == pytest.approx(1.0, abs=1e-12)


# ---- refine_arcs on a free unit mass (closed forms as in test_state_limits.py) --------------------
def _refine(d, v, a, modes, durations):
    from pipeline.optimal.arcs import refine_arcs
    from pipeline.optimal.direct import DirectOCP
    from pipeline.robots import build_robot

    robot = build_robot("mass_spring_damper", {"m": 1.0})
    x0, xf = np.zeros(2), np.array([d, 0.0])
    guess = ArcStructure(np.array(modes), np.array(durations, float), True)
    return refine_arcs(robot, x0, xf, [a], np.array([v]), None, guess, steps=64, tol=1e-13, max_step=2.5e-3,
                       x_scale=DirectOCP.state_scale(x0, xf, sum(durations)))


@pytest.mark.parametrize("d, v, a", [(3.0, 1.0, 1.0), (2.5, 0.8, 2.0)])
def test_refine_accelerate_cruise_brake_from_a_rough_guess(d, v, a):
    # closed form: v/a at +max, (d - v^2/a)/v on the velocity limit, v/a at -max
    rf = _refine(d, v, a, [[1], [2], [-1]], [0.8, 1.5, 1.3])
    assert rf.success and rf.square and rf.dropped == []
    np.testing.assert_allclose(rf.structure.durations, [v / a, d / v - v / a, v / a], rtol=1e-12, atol=1e-13)
    assert rf.T == pytest.approx(d / v + v / a, rel=1e-12)
    assert rf.residual < 1e-12 and rf.kkt_residual < 1e-12 and rf.iterations >= 0


def test_refine_reports_a_wrong_structure_as_failed():
    # +max then the velocity limit and nothing to brake with: the goal at rest cannot be met
    rf = _refine(3.0, 1.0, 1.0, [[1], [2]], [1.0, 2.0])
    assert not rf.success and rf.residual > 1e-6


# ---- the remaining branches of _joint_events, by hand (h = 0.1 s) ---------------------------------
def test_from_rest_onto_a_velocity_limit_and_off_it_to_rest():
    # 0 0 v v v v - -: from rest, accelerate (first = +max) until the arc at 0.2 s; onto -max on a node
    first, ev, pr = _joint_events(np.array([0.3, 0.3, 0.1, 0.1, 0.1, 0.1, -1, -1]),
                                  np.array([0, 0, 2, 2, 2, 2, -1, -1]), 0.1, 0.8, 1e-3, 2, "j")
    assert (first, pr) == (1, [])
    assert ev == [(pytest.approx(0.2, abs=1e-15), 2), (pytest.approx(0.6, abs=1e-15), -1)]
    # the same towards the lower limit: first = -max
    first, ev, _ = _joint_events(np.zeros(4), np.array([0, 0, -2, -2]), 0.1, 0.4, 1e-3, 2, "j")
    assert first == -1 and ev == [(pytest.approx(0.2, abs=1e-15), -2)]
    # + v v v 0 0: off the upper velocity limit to rest at the end: brake (-max) from 0.4 s
    first, ev, pr = _joint_events(np.array([1, 0.1, 0.1, 0.1, 0.0, 0.0]), np.array([1, 2, 2, 2, 0, 0]),
                                  0.1, 0.6, 1e-3, 2, "j")
    assert (first, pr) == (1, [])
    assert ev == [(pytest.approx(0.1, abs=1e-15), 2), (pytest.approx(0.4, abs=1e-15), -1)]
    _, ev, _ = _joint_events(np.zeros(4), np.array([-2, -2, 0, 0]), 0.1, 0.4, 1e-3, 2, "j")
    assert ev == [(pytest.approx(0.2, abs=1e-15), 1)]


def test_position_arcs_from_and_to_rest():
    # 0 0 p p: towards the upper limit from rest (first +max), brake at the middle, on the limit at 0.2
    first, ev, _ = _joint_events(np.zeros(4), np.array([0, 0, 3, 3]), 0.1, 0.4, 1e-3, 2, "j")
    assert first == 1 and ev == [(pytest.approx(0.1, abs=1e-15), -1), (pytest.approx(0.2, abs=1e-15), 3)]
    # P P 0 0: off the lower limit to rest at the end: away (+max) at 0.2, brake at 0.3
    first, ev, _ = _joint_events(np.zeros(4), np.array([-3, -3, 0, 0]), 0.1, 0.4, 1e-3, 2, "j")
    assert first == -3 and ev == [(pytest.approx(0.2, abs=1e-15), 1), (pytest.approx(0.3, abs=1e-15), -1)]


def test_a_long_transition_is_one_switch_only_when_short_and_monotone():
    # N = 12, 3 interior intervals (L = N // 4, longer than max_transition = 2) between + and -
    cls = np.array([1] * 4 + [0] * 3 + [-1] * 5)
    mono = np.array([1] * 4 + [0.5, 0.5, -0.5] + [-1] * 5, float)       # monotone, with a flat step
    first, ev, pr = _joint_events(mono, cls, 0.1, 1.2, 1e-3, 2, "j")
    # one switch where the torque integral matches: 0.4 + (mean + 1) / 2 * 0.3, mean = 1/6
    assert pr == [] and ev == [(pytest.approx(0.4 + (1 / 6 + 1) / 2 * 0.3, abs=1e-15), -1)]
    wavy = np.array([1] * 4 + [0.5, -0.5, 0.5] + [-1] * 5, float)       # not monotone: an interior arc
    _, ev, pr = _joint_events(wavy, cls, 0.1, 1.2, 1e-3, 2, "j")
    assert ev == [] and pr == ["j: interior arc over 3 intervals (t = 0.4 ... 0.7 s)"]
    # L = N // 4 + 1 is too long even when monotone
    cls4 = np.array([1] * 4 + [0] * 4 + [-1] * 4)
    _, ev, pr = _joint_events(np.array([1] * 4 + [0.6, 0.2, -0.2, -0.6] + [-1] * 4, float), cls4, 0.1, 1.2,
                              1e-3, 2, "j")
    assert len(pr) == 1 and ev == []
    # a non-monotone run of exactly max_transition intervals is still one switch
    cls2 = np.array([1] * 4 + [0] * 2 + [-1] * 4)
    _, ev, pr = _joint_events(np.array([1] * 4 + [-0.5, 0.5] + [-1] * 4, float), cls2, 0.1, 1.0, 1e-3, 2, "j")
    assert pr == [] and ev == [(pytest.approx(0.4 + (0.0 + 1) / 2 * 0.2, abs=1e-15), -1)]
    # between two bangs of the same sign it is a pulse, not a switch
    cls_same = np.array([1] * 4 + [0] * 3 + [1] * 5)
    _, ev, pr = _joint_events(np.array([1] * 4 + [0.5, 0.5, 0.5] + [1] * 5, float), cls_same, 0.1, 1.2, 1e-3, 2, "j")
    assert pr == ["j: interior arc over 3 intervals (t = 0.4 ... 0.7 s)"]


def test_state_flags_within_their_tolerance():
    from pipeline.optimal.arcs import _flags

    # q within tol * span of a finite limit is on it; with one limit infinite the span is 1 (absolute)
    tol = 1e-4
    q = np.array([[2.0 - 0.5e-4 * 4, -1.0 + 0.5e-4], [2.0 - 2e-4 * 4, -1.0 + 1.5e-4], [0.0, 0.0]])
    X = np.c_[q, np.zeros_like(q)]
    fv, fp = _flags(_direct(X, np.zeros((3, 2)), 1.0), None, [[-2.0, 2.0], [-1.0, np.inf]], tol)
    assert fp[:, 0].tolist() == [1, 0, 0] and fp[:, 1].tolist() == [-1, 0, 0]
    assert not fv.any()
    qd = np.array([[3.0 * (1 - 0.5e-4)], [-3.0 * (1 - 0.5e-4)], [3.0 * (1 - 1.5e-4)]])
    fv, fp = _flags(_direct(np.c_[np.zeros(3), qd], np.zeros((3, 1)), 1.0), [3.0], None, tol)
    assert fv[:, 0].tolist() == [1, -1, 0] and not fp.any()


def test_detect_arcs_codes_position_arcs_3_and_leaves_unresolved_joints_interior():
    # joint 1: rest -> upper position limit (q = 1 at nodes 4..8) ; joint 2: never at a limit
    q1 = [0, 0.1, 0.4, 0.8, 1, 1, 1, 1, 1]
    X = np.c_[q1, np.zeros(9), np.zeros(9), np.zeros(9)]
    U = np.c_[[1, 1, -1, -1, 0, 0, 0, 0], [0.1] * 8]
    s = detect_arcs(_direct(X, U, 0.8), [1.0, 1.0], None, [[-1.0, 1.0], [-5.0, 5.0]], sat_tol=1e-3,
                    max_transition=2)
    assert 3 in s.modes[:, 0].tolist() and not s.refinable
    assert s.modes[0, 1] == 0 and set(s.modes[:, 1].tolist()) == {0}


def test_newton_by_hand():
    import casadi as ca

    from pipeline.optimal.arcs import _newton
    from pipeline.util.wall import OutOfWallTime, WallGuard

    z = ca.MX.sym("z", 2)
    g = ca.vertcat(z[0] ** 2 - 2, z[1] - 0.5)
    fe = ca.Function("fe", [z], [g, ca.jacobian(g, z)])
    far = WallGuard(60.0, "newton")
    np.testing.assert_allclose(_newton(fe, [1.0, 1.0], far), [np.sqrt(2), 0.5], rtol=0, atol=1e-15)
    # the only root with positive durations... here there is none: z0 = -sqrt(2) is refused
    g2 = ca.vertcat(z[0] + 1, z[1] - 0.5)
    assert _newton(ca.Function("fe", [z], [g2, ca.jacobian(g2, z)]), [1.0, 1.0], far) is None
    # not square (one condition, two durations): no Newton, SLSQP decides
    g3 = z[0] + z[1] - 1
    assert _newton(ca.Function("fe", [z], [g3, ca.jacobian(g3, z)]), [0.4, 0.4], far) is None
    # a guard that has passed stops the iteration with its failure, never with a half-converged root
    with pytest.raises(OutOfWallTime, match=r"newton: out of wall time \(optimal.max_wall_time = 0 s\)"):
        _newton(fe, [1.0, 1.0], WallGuard(0.0, "newton"))


def test_refine_collapses_superfluous_phases_and_solves_what_is_left():
    # +max -max +max -max from rest to rest over 0.5: the optimum is +max -max, T = 2 sqrt(d / a);
    # the two phases that shrink to nothing are dropped and the rest solved again
    rf = _refine(0.5, 1.0, 1.0, [[1], [-1], [1], [-1]], [0.4, 0.3, 0.3, 0.4])
    assert rf.success and rf.dropped == [1, 2]
    assert rf.structure.modes.tolist() == [[1], [-1]]
    np.testing.assert_allclose(rf.structure.durations, [np.sqrt(0.5)] * 2, rtol=1e-12)


def test_mixed_dynamics_on_a_damped_spring_mass():
    # m x'' + c x' + k x = Q: at the given torque (s = 1) x'' = (u - c x' - k x) / m and Q = u; on a
    # state arc (s = 0) x'' = 0 and Q = c x' + k x, the torque that holds the arc
    from pipeline.optimal.arcs import mixed_dynamics
    from pipeline.robots import build_robot

    m, c, k = 2.0, 0.5, 3.0
    f = mixed_dynamics(build_robot("mass_spring_damper", {"m": m, "c": c, "k": k}))
    x, v, u = 0.4, -1.2, 1.5
    np.testing.assert_allclose(np.array(f([x, v], [u, 1.0])).ravel(), [v, (u - c * v - k * x) / m, u], rtol=1e-14)
    np.testing.assert_allclose(np.array(f([x, v], [u, 0.0])).ravel(), [v, 0.0, c * v + k * x], rtol=1e-14)


def test_entry_conditions_of_state_arcs():
    from pipeline.optimal.arcs import _entry_conditions

    vel, pos = [2.0], [[-1.0, 3.0]]
    # onto +v at phase 1 (speed = +v), then onto the upper position limit at phase 2 (q = 3, at rest)
    assert _entry_conditions(np.array([[1], [2], [3]]), vel, pos, 1) == [(1, "qd", 0, 2.0), (2, "q", 0, 3.0),
                                                                       (2, "qd", 0, 0.0)]
    assert _entry_conditions(np.array([[-1], [-2], [-3]]), vel, pos, 1) == [(1, "qd", 0, -2.0), (2, "q", 0, -1.0),
                                                                          (2, "qd", 0, 0.0)]
    # staying on an arc (or a bang) adds nothing
    assert _entry_conditions(np.array([[2], [2], [1]]), vel, pos, 1) == []


# ---- pulses, the lower side of the limits, merged arcs -------------------------------------------------

def test_has_state_arcs_and_merged_arc_sequences():
    t = ArcStructure(np.array([[1, 1], [1, -1], [2, -1]]), np.array([1.0, 1.0, 1.0]), True)
    assert t.has_state_arcs  # a velocity arc (mode 2) counts, not only position arcs
    assert not ArcStructure(np.array([[1], [-1]]), np.array([1.0, 1.0]), True).has_state_arcs
    # joint 1 stays at +max over two phases: one arc [0, 2]
    assert t.arcs() == [[("+max", 0.0, 2.0), ("on +v limit", 2.0, 3.0)], [("+max", 0.0, 1.0), ("-max", 1.0, 3.0)]]


def test_never_at_a_limit_starts_at_plus_max():
    assert _joint_events(np.zeros(4), np.zeros(4, int), 0.1, 0.4, 1e-3, 2, "j") == (1, [], ["j: never at a limit"])


def test_pulses_at_the_start_the_end_and_inside():
    # deficit w = span (b0 - mean) / (2 b0) against the neighbouring bang b0 (h = 0.1)
    first, ev, pr = _joint_events(np.array([0.5, 1, 1, 1.0]), np.array([0, 1, 1, 1]), 0.1, 0.4, 1e-3, 2, "j")
    assert (first, pr) == (-1, []) and ev == [(pytest.approx(0.025, abs=1e-15), 1)]
    first, ev, _ = _joint_events(np.array([1, 1, 1, 0.5]), np.array([1, 1, 1, 0]), 0.1, 0.4, 1e-3, 2, "j")
    assert first == 1 and ev == [(pytest.approx(0.375, abs=1e-15), -1)]
    _, ev, _ = _joint_events(np.array([1, 1, 0.0, 1, 1]), np.array([1, 1, 0, 1, 1]), 0.1, 0.5, 1e-3, 2, "j")
    assert ev == [(pytest.approx(0.225, abs=1e-15), -1), (pytest.approx(0.275, abs=1e-15), 1)]
    # below: b0 = -1, mean -0.5 -> w = 0.025
    _, ev, _ = _joint_events(np.array([-1, -1, -0.5, -1]), np.array([-1, -1, 0, -1]), 0.1, 0.4, 1e-3, 2, "j")
    assert ev == [(pytest.approx(0.2375, abs=1e-15), 1), (pytest.approx(0.2625, abs=1e-15), -1)]


def test_switch_from_minus_to_plus_by_the_torque_integral():
    # -1 -1 (-0.2) 1 1: 0.2 + (mean - after) / (before - after) x 0.1 = 0.2 + 0.06
    first, ev, pr = _joint_events(np.array([-1, -1, -0.2, 1, 1]), np.array([-1, -1, 0, 1, 1]), 0.1, 0.5, 1e-3, 2, "j")
    assert (first, pr) == (-1, []) and ev == [(pytest.approx(0.26, abs=1e-15), 1)]


def test_position_arcs_on_the_other_sides():
    # 0 0 P P: towards the lower limit from rest (first -max), brake at the middle, on the limit at 0.2
    first, ev, _ = _joint_events(np.zeros(4), np.array([0, 0, -3, -3]), 0.1, 0.4, 1e-3, 2, "j")
    assert first == -1 and ev == [(pytest.approx(0.1, abs=1e-15), 1), (pytest.approx(0.2, abs=1e-15), -3)]
    # p p 0 0: off the upper limit to rest: away (-max) at 0.2, brake (+max) at 0.3
    first, ev, _ = _joint_events(np.zeros(4), np.array([3, 3, 0, 0]), 0.1, 0.4, 1e-3, 2, "j")
    assert first == 3 and ev == [(pytest.approx(0.2, abs=1e-15), -1), (pytest.approx(0.3, abs=1e-15), 1)]


def test_state_flags_near_the_lower_limit_scale_with_the_span():
    from pipeline.optimal.arcs import _flags

    # span 4: within 1e-4 x 4 of the lower limit -2 is on it, 2e-4 x 4 away is not
    q = np.array([[-2.0 + 0.5e-4 * 4], [-2.0 + 2e-4 * 4]])
    _, fp = _flags(_direct(np.c_[q, np.zeros_like(q)], np.zeros((2, 1)), 1.0), None, [[-2.0, 2.0]], 1e-4)
    assert fp[:, 0].tolist() == [-1, 0]


# ---- the multi-phase problem itself: every row of _phase_problem in closed form --------------------
# A damped mass m x'' + c x' = Q (k = 0) has closed-form phases: at Q = u from speed v0 the speed
# relaxes to u / c with time constant m / c; on a state arc (s = 0) x'' = 0 and Q = c x'.
_M, _C, _U = 2.0, 0.5, 3.0


def _bang(x, v, u, t):
    """(x, v) after t s at the constant force u, from (x, v): the closed form of m v' = u - c v."""
    vinf, e = u / _C, np.exp(-_C * t / _M)
    return x + vinf * t + (v - vinf) * _M / _C * (1 - e), vinf + (v - vinf) * e


def _phase_rows(modes, durations, vel, pos, xf):
    from pipeline.optimal.arcs import _phase_problem
    from pipeline.robots import build_robot

    robot = build_robot("mass_spring_damper", {"m": _M, "c": _C})
    guess = ArcStructure(np.array(modes), np.array(durations, float), True)
    xs = np.array([1.7, 0.6])  # any state scale: every row is divided by it
    task = MotionTask.of(np.zeros(2), np.array(xf, float), [_U], xs, vel, pos)
    fe, fi, lo, hi, T0 = _phase_problem(robot, task, guess, RefineSettings(steps=64, tol=1e-13, max_step=2.5e-3))
    sigma = np.array(durations) / T0
    return (np.array(fe(sigma)[0]).ravel(), np.array(fi(sigma)[0]).ravel(), lo, hi, T0, xs,
            np.array(fe(sigma)[1]), np.array(fi(sigma)[1]))


def test_phase_problem_rows_on_a_velocity_arc_with_position_limits():
    # +max 0.4 s, on the velocity limit V 1.0 s, -max 0.5 s; q in [-1, 4] (span 5). The phase maps are
    # RK6 with 64+ steps, so the closed form holds to ~1e-12.
    V, d = 0.9, 3.0
    x1, v1 = _bang(0.0, 0.0, _U, 0.4)
    x2, v2 = x1 + v1 * 1.0, v1                      # the arc: x'' = 0
    x3, v3 = _bang(x2, v2, -_U, 0.5)
    ge, gi, lo, hi, T0, xs, Je, Ji = _phase_rows([[1], [2], [-1]], [0.4, 1.0, 0.5], np.array([V]),
                                                 [[-1.0, 4.0]], [d, 0.0])
    assert T0 == pytest.approx(1.9, rel=1e-15)
    # the end state, then the entry to the arc: its speed on V
    np.testing.assert_allclose(ge, [(x3 - d) / xs[0], v3 / xs[1], (v1 - V) / xs[1]], rtol=1e-10, atol=1e-12)
    # phase 0 at its start and end, phase 1 (the arc) at its end with the arc torque c v / U at both
    # ends, phase 2 at its end: each as (speed / V, position / span), the arc torque after the state rows
    Q = _C * v1 / _U
    np.testing.assert_allclose(gi, [0.0, 0.0, v1 / V, x1 / 5, Q, v2 / V, x2 / 5, Q, v3 / V, x3 / 5],
                               rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(lo, [-1, -0.2, -1, -0.2, -1, -1, -0.2, -1, -1, -0.2])
    np.testing.assert_array_equal(hi, [1, 0.8, 1, 0.8, 1, 1, 0.8, 1, 1, 0.8])
    # Jacobians: d(end speed)/d(sigma_2) = T0 x (-U - c v3) / m, by the dynamics at the end
    assert Je.shape == (3, 3) and Ji.shape == (10, 3)
    assert Je[1, 2] == pytest.approx(T0 * (-_U - _C * v3) / _M / xs[1], rel=1e-9)


def test_phase_problem_rows_of_a_position_arc_and_of_missing_limits():
    # +max 0.5 s, -max 0.3 s, then on the upper position limit 2.0 (entry: q = 2.0 and q' = 0)
    x1, v1 = _bang(0.0, 0.0, _U, 0.5)
    x2, v2 = _bang(x1, v1, -_U, 0.3)
    ge, gi, lo, hi, _, xs, *_ = _phase_rows([[1], [-1], [3]], [0.5, 0.3, 0.4], None, [[-1.0, 2.0]], [2.0, 0.0])
    np.testing.assert_allclose(ge, [(x2 + v2 * 0.4 - 2.0) / xs[0], v2 / xs[1], (x2 - 2.0) / xs[0], v2 / xs[1]],
                               rtol=1e-10, atol=1e-12)
    # no velocity rows (vel None); positions / 3 at the phase ends; the arc torque c v / U at both ends
    Q = _C * v2 / _U
    np.testing.assert_allclose(gi, [0.0, x1 / 3, x2 / 3, Q, (x2 + v2 * 0.4) / 3, Q], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(lo, [-1 / 3, -1 / 3, -1 / 3, -1, -1 / 3, -1], rtol=1e-15)
    np.testing.assert_allclose(hi, [2 / 3, 2 / 3, 2 / 3, 1, 2 / 3, 1], rtol=1e-15)
    # a range open on one side is no finite range: no position rows, only the velocity rows
    _, gi, lo, hi, *_ = _phase_rows([[1], [-1]], [0.5, 0.5], np.array([2.0]), [[-np.inf, 2.0]], [1.0, 0.0])
    xa, va = _bang(0.0, 0.0, _U, 0.5)
    _, vb = _bang(xa, va, -_U, 0.5)
    np.testing.assert_allclose(gi, [0.0, va / 2, vb / 2], rtol=1e-10, atol=1e-12)
    assert lo.tolist() == [-1.0] * 3 and hi.tolist() == [1.0] * 3


def _solve(d, V, modes, durations, pos=None, wall=30.0):
    from pipeline.optimal.arcs import _solve_phases
    from pipeline.optimal.direct import DirectOCP
    from pipeline.robots import build_robot

    robot = build_robot("mass_spring_damper", {"m": 1.0})
    x0, xf = np.zeros(2), np.array([d, 0.0])
    guess = ArcStructure(np.array(modes), np.array(durations, float), True)
    task = MotionTask.of(x0, xf, [1.0], DirectOCP.state_scale(x0, xf, sum(durations)), np.array([V]), pos)
    return _solve_phases(robot, task, guess, RefineSettings(steps=64, tol=1e-13, max_step=2.5e-3, max_wall_time=wall))


def test_slsqp_keeps_the_speed_on_its_upper_limit_when_phases_outnumber_conditions():
    # + - + - from rest to d = 1.5 with a = 1 and V = 1 (free unit mass): four durations, two end
    # conditions. The speed zig-zags V -> v1 -> V -> 0 with both peaks on V (the upper limit rows
    # active); the distance V^2 + V^2 - v1^2 = d gives v1 = sqrt(2 V^2 - d) and T = 2 V + 2 (V - v1).
    v1 = np.sqrt(0.5)
    rf = _solve(1.5, 1.0, [[1], [-1], [1], [-1]], [0.9, 0.2, 0.2, 0.9])
    assert rf.success and not rf.square
    np.testing.assert_allclose(rf.structure.durations, [1.0, 1 - v1, 1 - v1, 1.0], rtol=1e-7, atol=1e-8)
    assert rf.T == pytest.approx(4 - 2 * v1, rel=1e-9)
    assert rf.residual < 1e-8 and rf.kkt_residual < 1e-6


def test_residual_counts_position_rows_from_both_sides():
    # accelerate-cruise-brake (closed form as above) inside q in [-1, 4]: every row within its bounds,
    # the residual is the end conditions' (~0) though the positions pass 1/5 of the span
    rf = _solve(3.0, 1.0, [[1], [2], [-1]], [0.8, 1.5, 1.3], pos=[[-1.0, 4.0]])
    np.testing.assert_allclose(rf.structure.durations, [1.0, 2.0, 1.0], rtol=1e-12, atol=1e-13)
    assert rf.success and rf.square and rf.residual < 1e-12


def test_slsqp_out_of_its_wall_time_stops_with_the_failure():
    from pipeline.util.wall import OutOfWallTime

    with pytest.raises(OutOfWallTime, match=r"arc durations\): out of wall time \(optimal.max_wall_time = 0 s\)"):
        _solve(3.0, 1.0, [[1], [2], [-1]], [0.8, 1.5, 1.3], wall=0.0)
