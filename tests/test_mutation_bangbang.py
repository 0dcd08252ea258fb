"""Bang-bang structure bookkeeping by hand (written from mutation survivors of optimal/bangbang.py)."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.optimal.bangbang import Structure, _phase_steps, merge_phases


def test_merge_phases_drops_short_phases_and_joins_equal_neighbours():
    # phase 2 (1e-10 of the total 6) is dropped; then phases 1 and 3 (both +1) are neighbours: joined
    rows = np.array([[1], [-1], [1], [1], [-1]])
    d = np.array([1.0, 6e-10, 2.0, 1.0, 2.0])
    ms, md, dropped = merge_phases(rows, d, 1e-9)
    assert dropped == [1]
    assert ms.tolist() == [[1], [-1]]
    np.testing.assert_allclose(md, [4.0, 2.0], rtol=0, atol=0)
    # the threshold is relative to the total (6): at rel = 1e-10 the phase sits on it and is dropped
    # (kept only when strictly longer); at 5e-11 it is kept
    assert merge_phases(rows, d, 1e-10)[2] == [1]
    ms, md, dropped = merge_phases(rows, d, 5e-11)
    assert dropped == [] and ms.tolist() == [[1], [-1], [1], [-1]]
    np.testing.assert_allclose(md, [1.0, 6e-10, 3.0, 2.0], rtol=0, atol=0)


def test_phase_steps_double_until_below_max_step_and_stop_at_64_times():
    # 0.1 s at 16 steps: 6.25 ms > 2.5 ms -> 32 (3.1 ms) -> 64 (1.6 ms); 1 s -> 512 (1.95 ms);
    # 100 s would need 65536: capped at 64 x 16 = 1024; 0.04 s: 16 steps of exactly 2.5 ms stay 16
    assert _phase_steps([0.1, 1.0, 100.0, 0.04], 16, 2.5e-3) == [64, 512, 1024, 16]


def test_switch_times_per_joint_and_immutability():
    s = Structure(np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]), np.array([0.5, 0.25, 1.0, 0.25]), True)
    assert s.joint_switch_times() == [[0.75], [0.5, 1.75]]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.message = "x"  # type: ignore[misc]


# ---- detect: every branch of the reader, by hand (T = 1, N = 10 unless said: h = 0.1; limit 2) ----------------

def _detect(s, T=1.0, limit=2.0, max_transition=2):
    from pipeline.optimal.bangbang import detect
    from pipeline.optimal.direct import DirectSolution

    s = np.asarray(s, float).reshape(len(s), -1)
    N = len(s)
    d = DirectSolution(T, np.linspace(0, T, N + 1), np.zeros((N + 1, 2 * s.shape[1])), limit * s, 0, "", 0.0, True)
    return detect(d, [limit] * s.shape[1], sat_tol=0.02, max_transition=max_transition)


def _is(st, signs, durations, bang_bang=True):
    assert st.bang_bang is bang_bang
    assert st.signs.tolist() == signs
    np.testing.assert_allclose(st.durations, durations, rtol=0, atol=1e-12)


def test_detect_switch_on_a_node_and_inside_an_interval():
    _is(_detect([1] * 5 + [-1] * 5), [[1], [-1]], [0.5, 0.5])
    # one interior interval (0.2) between +1 and -1: switch where the mean torque puts it,
    # 0.4 + 0.1 (0.2 + 1) / 2 = 0.46
    _is(_detect([1] * 4 + [0.2] + [-1] * 5), [[1], [-1]], [0.46, 0.54])
    # two interior intervals (= max_transition), not monotone: still one switch, at 0.3 + 0.2 (0.55 + 1) / 2
    _is(_detect([1] * 3 + [0.5, 0.6] + [-1] * 5), [[1], [-1]], [0.455, 0.545])


def test_detect_pulses_at_the_start_the_end_and_inside():
    # deficit of a run against its bang: w = span (b0 - mean) / (2 b0)
    _is(_detect([0.5] + [1] * 9), [[-1], [1]], [0.025, 0.975])        # at the start: -1 on [0, w]
    _is(_detect([1] * 9 + [0.5]), [[1], [-1]], [0.975, 0.025])        # at the end: -1 on [T - w, T]
    _is(_detect([-1] * 9 + [-0.5]), [[-1], [1]], [0.975, 0.025])      # the same below
    _is(_detect([1] * 4 + [0.0] + [1] * 5), [[1], [-1], [1]], [0.425, 0.05, 0.525])  # centred, w = 0.05


def test_detect_interior_arcs_and_a_joint_never_at_its_limit():
    st = _detect([1, 1, 0.3, 0.2, 0.1, 0.0] + [-1] * 4)
    assert not st.bang_bang and st.message == "joint 1: interior arc over 4 intervals (t = 0.2 ... 0.6 s)"
    st = _detect([0.5] * 10)
    assert not st.bang_bang and st.message == "joint 1: never at its limit" and st.signs.tolist() == [[1]]


def test_detect_a_smeared_monotone_switch_is_one_switch():
    # N = 40, T = 4 (h = 0.1): a monotone run of 10 intervals (= N // 4) from +1 to -1, mean 0: the
    # switch at 1.0 + 0.5 x 1.0 = 1.5; a flat step inside is still monotone
    run = [0.8, 0.6, 0.6, 0.4, 0.2, -0.2, -0.4, -0.6, -0.6, -0.8]
    _is(_detect([1] * 10 + run + [-1] * 20, T=4.0), [[1], [-1]], [1.5, 2.5])
    # a bump of 0.02 (in units of the limit) against the direction breaks monotonicity (its diff times
    # (after - before) = -0.04 < -sat_tol): an interior arc
    bumped = [0.8, 0.6, 0.62, 0.4, 0.2, -0.2, -0.4, -0.6, -0.6, -0.8]
    assert not _detect([1] * 10 + bumped + [-1] * 20, T=4.0).bang_bang
    # one interval longer than N // 4: an interior arc even when monotone
    assert not _detect([1] * 10 + [0.9] + run + [-1] * 19, T=4.0).bang_bang
    # between two bangs of the same sign a long run is an interior arc, never a switch
    assert not _detect([1] * 10 + [0.5] * 10 + [1] * 20, T=4.0).bang_bang


def test_detect_two_joints_events_in_time_order():
    s = np.c_[[1] * 3 + [-1] * 7, [1] * 6 + [-1] * 4]
    _is(_detect(s), [[1, 1], [-1, 1], [-1, -1]], [0.3, 0.3, 0.4])


def test_switch_times_ignore_the_first_edge():
    s = Structure(np.array([[1], [-1], [1]]), np.array([0.25, 0.5, 0.25]), True)
    assert s.joint_switch_times() == [[0.25, 0.75]]


# ---- refine: the free mass, whose optimum is closed form ---------------------------------------------------

M, D, QMAX = 2.0, 3.0, 5.0
T_STAR = 2 * np.sqrt(M * D / QMAX)


def _refine_mass(robot, signs, durations, **kw):
    import time

    from pipeline.optimal.bangbang import refine
    from pipeline.optimal.direct import DirectOCP

    x0, xf = np.array([1.0, 0.0]), np.array([1.0 + D, 0.0])
    xs = DirectOCP.state_scale(x0, xf, T_STAR)  # [3, ...]: away from 1
    tic = time.perf_counter()
    rf = refine(robot, x0, xf, [QMAX], Structure(np.array(signs), np.array(durations), True), steps=16, tol=1e-13,
                x_scale=xs, **kw)
    return rf, time.perf_counter() - tic


def _mass(kind):
    from pipeline.robots import build_robot
    from pipeline.robots.chain import ChainRobot

    if kind == "textbook":
        return build_robot("mass_spring_damper", {"m": M})
    return ChainRobot.from_spec({"links": [{"type": "prismatic", "axis": "x", "mass": M}], "gravity": [0, 0, -9.81]})


@pytest.mark.parametrize("kind", ["textbook", "chain"])
def test_refine_square_is_newton_to_the_closed_form(kind):
    rf, elapsed = _refine_mass(_mass(kind), [[1], [-1]], [1.0, 1.4])
    assert rf.success and rf.status == "Newton (square: phases = states)" and rf.structure.bang_bang
    assert rf.T == pytest.approx(T_STAR, rel=1e-12)
    np.testing.assert_allclose(rf.structure.durations, [T_STAR / 2] * 2, rtol=1e-12)
    assert rf.residual < 1e-12 and 1 <= rf.iterations <= 40 and 0 <= rf.wall_time <= elapsed  # 40: its cap
    # started at the optimum: no Newton step at all
    rf, _ = _refine_mass(_mass(kind), [[1], [-1]], [T_STAR / 2, T_STAR / 2])
    assert rf.iterations == 0 and rf.success


def test_refine_square_newton_with_phases_shorter_than_a_second():
    # m = 2, d = 3, Qmax = 24: T* = 1, phases of 0.5 s (durations must stay positive, not above 1)
    from pipeline.optimal.bangbang import refine

    robot = _mass("textbook")
    x0, xf = np.array([1.0, 0.0]), np.array([1.0 + D, 0.0])
    rf = refine(robot, x0, xf, [24.0], Structure(np.array([[1], [-1]]), np.array([0.4, 0.7]), True), steps=16,
                tol=1e-13, x_scale=np.array([3.0, 6.0]))
    assert rf.status == "Newton (square: phases = states)" and rf.T == pytest.approx(1.0, rel=1e-12)
    np.testing.assert_allclose(rf.structure.durations, [0.5, 0.5], rtol=1e-12)




@pytest.mark.parametrize("kind", ["textbook", "chain"])
def test_refine_more_phases_than_states_collapses_the_extra_one(kind):
    # [+, -, +]: the optimum has no last phase; IPOPT (closed-form model) or SLSQP (chain) drives it
    # to 0, it is dropped, and the two others are the closed form
    rf, elapsed = _refine_mass(_mass(kind), [[1], [-1], [1]], [1.0, 1.2, 0.2])
    assert rf.success and rf.structure.bang_bang and rf.dropped == [2]
    assert rf.structure.signs.tolist() == [[1], [-1]]
    assert rf.T == pytest.approx(T_STAR, rel=1e-9)
    np.testing.assert_allclose(rf.structure.durations, [T_STAR / 2] * 2, rtol=1e-8)
    assert rf.residual < 1e-8 and 0 <= rf.wall_time <= elapsed


def test_refine_sqp_out_of_time_is_a_failure_that_says_so():
    rf, elapsed = _refine_mass(_mass("chain"), [[1], [-1], [1]], [1.0, 1.2, 0.2], max_wall_time=1e-9)
    assert not rf.success and rf.status == "SLSQP stopped: out of its wall time (optimal.max_wall_time)"
    assert 0 <= rf.wall_time <= elapsed and rf.iterations == 0
    assert rf.residual == float("inf") and rf.T == pytest.approx(2.4, rel=1e-15)


@pytest.mark.parametrize("kind", ["textbook", "chain"])
def test_shooting_residual_and_jacobian_by_hand(kind):
    # m = 2, Qmax = 5 (a = 2.5) from (1, 0): +a for 0.6 s -> (1.45, 1.5), then -a for 0.3 s ->
    # (1.7875, 0.75). Residual (x_J - xf) / xs; columns d x_J / d tau_1 = f(x_J, u_1) = (0.75, -2.5)
    # and d x_J / d tau_0 = Phi(tau_1) f(x_1, u_0) = [[1, 0.3], [0, 1]] (1.5, 2.5) = (2.25, 2.5).
    # The Jacobian's own residual is the same residual (its callers may use either)
    from pipeline.optimal.bangbang import _shooting

    xs, xf, tau = np.array([3.0, 6.0]), np.array([4.0, 0.0]), np.array([0.6, 0.3])
    residual, jac_pair = _shooting(_mass(kind), np.array([1.0, 0.0]), xf, np.array([[QMAX], [-QMAX]]), [16, 16], xs)
    r_expected = (np.array([1.7875, 0.75]) - xf) / xs
    r_jac, Jm = jac_pair(tau)  # first, before any residual call
    np.testing.assert_allclose(r_jac, r_expected, rtol=1e-13)
    np.testing.assert_allclose(residual(tau), r_expected, rtol=1e-13)
    np.testing.assert_allclose(jac_pair(tau)[0], r_expected, rtol=1e-13)
    np.testing.assert_allclose(Jm, np.array([[2.25, 0.75], [2.5, -2.5]]) / xs[:, None], rtol=1e-12)


def test_chain_sqp_that_collapses_below_the_end_conditions_says_so():
    # from (1, 0), +Qmax alone for 1 s reaches (1 + a/2, a) = (2.25, 2.5): guessed [+, -, +] the
    # middle phase collapses and the two + phases merge into one, too few for two end conditions
    import time

    from pipeline.optimal.bangbang import _refine_sqp

    x0, xf = np.array([1.0, 0.0]), np.array([2.25, 2.5])
    tic = time.perf_counter()
    rf = _refine_sqp(_mass("chain"), x0, xf, [QMAX], Structure(np.array([[1], [-1], [1]]), np.array([0.5, 0.2, 0.5]), True),
                     16, 2.5e-3, np.array([1.25, 2.5]), 1e-12, 30.0)
    elapsed = time.perf_counter() - tic
    assert rf.status == "SLSQP: 1 phases collapsed, 1 left for 2 end conditions"
    assert not rf.success and rf.residual == float("inf") and rf.dropped == [1] and rf.iterations > 0
    assert rf.structure.signs.tolist() == [[1]] and rf.T == pytest.approx(1.0, rel=1e-6)
    assert 0 <= rf.wall_time <= elapsed


def test_slsqp_restarts_from_where_its_iteration_limit_stopped_it(monkeypatch):
    # SLSQP is made to stop at its iteration limit (status 9) twice, then to converge: each restart
    # starts from the previous x, the iterations add up, and the last message is reported; after
    # RESTARTS restarts the last capped result stands
    import scipy.optimize

    from pipeline.optimal import bangbang

    calls = []

    def fake(fun, x0, **kw):
        calls.append(np.array(x0, float))
        k = len(calls)
        done = k == 3
        return SimpleNamespace(x=np.array(x0, float) + 0.1, nit=200 if not done else 17, status=0 if done else 9,
                               message="Optimization terminated successfully" if done else "Iteration limit reached")

    monkeypatch.setattr(scipy.optimize, "minimize", fake)
    guess = Structure(np.array([[1], [-1]]), np.array([0.5, 0.5]), True)  # z = (t_1, T) / T0 = (0.5, 1)
    st, iters, msg = bangbang._slsqp(_mass("chain"), np.zeros(2), np.array([1.0, 0.0]), [QMAX], guess, [4, 4],
                                     np.ones(2), 1e-12)
    assert len(calls) == 3 and iters == 417 and msg == "Optimization terminated successfully"
    np.testing.assert_allclose(calls[1], [0.6, 1.1], rtol=1e-15)
    np.testing.assert_allclose(calls[2], [0.7, 1.2], rtol=1e-15)
    np.testing.assert_allclose(st.durations, [0.8, 0.5], rtol=1e-14)  # z = (0.8, 1.3)
    assert st.signs.tolist() == [[1], [-1]]
    calls.clear()
    monkeypatch.setattr(scipy.optimize, "minimize", lambda fun, x0, **kw: (calls.append(1), SimpleNamespace(
        x=np.array(x0, float), nit=200, status=9, message="Iteration limit reached"))[1])
    _, iters, msg = bangbang._slsqp(_mass("chain"), np.zeros(2), np.array([1.0, 0.0]), [QMAX], guess, [4, 4],
                                    np.ones(2), 1e-12)
    assert len(calls) == bangbang.RESTARTS + 1 == 5 and iters == 1000 and msg == "Iteration limit reached"


def test_slsqp_is_given_the_derivative_of_its_constraint(monkeypatch):
    # the Jacobian handed to SLSQP must be d(constraint)/dz of the constraint handed to it (the
    # unknowns are the switch instants and T over T0, so the shooting Jacobian is chained and scaled
    # by T0): checked against central differences of that constraint at the start, with T0 = 2.5
    # away from 1; the inequality rows keep the switch before T (z_1 <= z_2)
    import scipy.optimize

    from pipeline.optimal import bangbang

    seen = {}

    def fake(fun, x0, constraints, jac, **kw):
        c = constraints[0]
        z = np.array(x0, float)
        seen["f"], seen["grad"] = fun(z), np.array(jac(z))  # the objective T / T0 and its gradient
        J = np.array(c["jac"](z))
        h = 1e-6
        fd = np.column_stack([(c["fun"](z + h * e) - c["fun"](z - h * e)) / (2 * h) for e in np.eye(len(z))])
        seen["J"], seen["fd"], seen["z"] = J, fd, z
        seen["A"] = np.array(constraints[1]["jac"](z))
        return SimpleNamespace(x=z, nit=0, status=0, message="checked")

    monkeypatch.setattr(scipy.optimize, "minimize", fake)
    guess = Structure(np.array([[1], [-1]]), np.array([1.0, 1.5]), True)
    bangbang._slsqp(_mass("chain"), np.zeros(2), np.array([1.0, 0.0]), [QMAX], guess, [16, 16], np.array([3.0, 6.0]),
                    1e-12)
    np.testing.assert_allclose(seen["z"], [0.4, 1.0], rtol=1e-15)
    np.testing.assert_array_equal(seen["A"], [[-1.0, 1.0]])
    assert seen["f"] == 1.0
    np.testing.assert_array_equal(seen["grad"], [0.0, 1.0])
    np.testing.assert_allclose(seen["J"], seen["fd"], rtol=1e-7, atol=1e-9)


def test_refine_sqp_presolves_on_fewer_steps_only_when_there_are_fewer(monkeypatch):
    # SLSQP itself stood in for (it returns its start and 5 iterations): which step counts each
    # solve gets, and the iterations of both added up. The free mass's closed-form optimum is the
    # start, so the Gauss-Newton polish has nothing to do
    from pipeline.optimal import bangbang
    from pipeline.optimal.direct import DirectOCP

    calls = []

    def fake(robot, x0, xf, limits, guess, phase_steps, xs, tol, deadline=np.inf):
        calls.append(list(phase_steps))
        return guess, 5, "fake"

    monkeypatch.setattr(bangbang, "_slsqp", fake)
    x0, xf = np.array([1.0, 0.0]), np.array([1.0 + D, 0.0])
    xs = DirectOCP.state_scale(x0, xf, T_STAR)
    guess = Structure(np.array([[1], [-1]]), np.array([T_STAR / 2] * 2), True)
    rf = bangbang._refine_sqp(_mass("chain"), x0, xf, [QMAX], guess, 64, 1e300, xs, 1e-12, 30.0)
    # 64 steps per phase: the coarse solve on 64 // 4 = 16, the presolve on 64 // 16 = 4
    assert calls == [[4, 4], [16, 16]] and rf.iterations == 10 and rf.success
    calls.clear()
    # 10 steps: coarse max(2, 10 // 4) = 2, presolve max(2, 10 // 16) = 2, nothing fewer: no presolve
    rf = bangbang._refine_sqp(_mass("chain"), x0, xf, [QMAX], guess, 10, 1e300, xs, 1e-12, 30.0)
    assert calls == [[2, 2]] and rf.iterations == 5
