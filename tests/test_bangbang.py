"""Bang-bang structure detection and refinement (pipeline.optimal.bangbang), by hand and against
independent references: detection on synthetic direct solutions (the torque sequences are written
by hand) and its estimates on the shipped exercises (within one grid interval of the exact switch
instants of tests/reference); the phase bookkeeping of optimal.structure; the shooting residual
and Jacobian, Newton, IPOPT and SLSQP on a free mass whose optimum is in closed form; the compiled
phase maps built once per robot; and the optimal stage's fallback when the optimum is not
bang-bang."""

from __future__ import annotations

import math
from functools import lru_cache
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from pipeline.optimal.bangbang import detect
from pipeline.optimal.direct import DirectSolution
from pipeline.optimal.structure import MotionTask, RefineSettings, Structure, rk6_steps
from pipeline.stages.inputs import StageInputs
from tests.conftest import PROBLEMS


def _direct(u: np.ndarray, T: float = 1.0) -> DirectSolution:
    u = np.asarray(u, float).reshape(len(u), -1)
    N = len(u)
    return DirectSolution(T, np.linspace(0, T, N + 1), np.zeros((N + 1, 2 * u.shape[1])), u, 10, "ok", 0.0, True)


def test_switch_inside_an_interval_is_placed_by_the_torque_integral():
    # +1 on [0, 0.45), -1 after: interval 4 (0.4-0.5) averages 0.5*1 + 0.5*(-1) ... here 0.0
    u = [1, 1, 1, 1, 0.0, -1, -1, -1, -1, -1]
    st = detect(_direct(u), [1.0], sat_tol=1e-3, max_transition=2)
    assert st.bang_bang
    # mean 0 over [0.4, 0.5] between +1 and -1 -> switch at the middle, 0.45 (hand)
    np.testing.assert_allclose(st.joint_switch_times()[0], [0.45], atol=1e-12)


def test_switch_on_a_grid_point():
    st = detect(_direct([-1, -1, -1, 1, 1, 1]), [1.0], sat_tol=1e-3, max_transition=2)
    np.testing.assert_allclose(st.joint_switch_times()[0], [0.5], atol=1e-12)


def test_pulse_shorter_than_an_interval():
    # interval 2 (0.2-0.3) averages 0.6 between +1 and +1: a -1 pulse of width 0.1*(1-0.6)/2 = 0.02
    st = detect(_direct([1, 1, 0.6, 1, 1, -1, -1, -1, -1, -1]), [1.0], sat_tol=1e-3, max_transition=2)
    t = st.joint_switch_times()[0]
    assert len(t) == 3
    np.testing.assert_allclose(t[1] - t[0], 0.02, atol=1e-12)
    np.testing.assert_allclose(t[2], 0.5, atol=1e-12)


def test_long_interior_arc_is_not_bang_bang():
    u = [1, 1, 0.3, 0.2, 0.1, 0.0, -0.1, -1, -1, -1]
    st = detect(_direct(u), [1.0], sat_tol=1e-3, max_transition=2)
    assert not st.bang_bang
    assert "interior arc over 5 intervals" in st.message


def test_stage_falls_back_to_a_finer_direct_solution_when_not_bang_bang(monkeypatch, tmp_path):
    """Force detect() to report an interior arc: the stage must not refine a structure, must
    re-solve the direct OCP on the fallback grid, and must say so."""
    from pipeline.loading import load_problem
    from pipeline.optimal import bangbang
    from pipeline.stages import optimal
    from tests.conftest import PROBLEMS
    from tests.reference import one_link

    real = bangbang.detect

    def fake(direct, limits, **kw):
        s = real(direct, limits, **kw)
        return bangbang.Structure(s.signs, s.durations, False, "joint 1: interior arc (forced by the test)")

    from pipeline.optimal import solve

    monkeypatch.setattr(solve, "detect", fake)
    text = (PROBLEMS / "exercise_06.yaml").read_text().replace("baselines: [toppra, ruckig]", "baselines: []")
    f = tmp_path / "p.yaml"
    f.write_text(text + "config: {optimal: {fallback_grid: 90}}\n")
    P = load_problem(f)
    res = optimal.run(P, StageInputs(), P.config)
    assert res.ok and res.summary["bang_bang"] is False and res.summary["refined"] is None
    assert "not bang-bang" in res.message and "90-interval grid" in res.message
    assert res.answers["switch_times"] == []
    # the direct optimum on 90 intervals is within the O(T/N) grid error of the exact T* (energy integral)
    assert res.answers["T_star"] == pytest.approx(one_link.time_optimal()["T_star"], rel=1e-3)


def test_square_newton_and_the_nlp_refinement_agree_with_the_reference():
    """Exercise 8 (+-/+-+, four phases for four states): the Newton path of ``refine`` and the
    IPOPT path (forced, ``_refine_nlp``) from the same perturbed guess land on the scipy
    shooting solution of tests/reference/planar_2r.py."""
    from pipeline.optimal.bangbang import _refine_nlp, refine
    from pipeline.robots.textbook import Planar2R
    from tests.reference import planar_2r

    ref = planar_2r.time_optimal()
    robot = Planar2R({"m1": 1.0, "m2": 1.0, "l1": 1.0, "l2": 1.0})
    x0, xf, lim = np.zeros(4), np.array([np.pi / 2, 0, 0, 0]), np.array([100.0, 100.0])
    t1, (t2a, t2b) = ref["switch_times_q1"][0], ref["switch_times_q2"]
    edges = np.array([0.0, t2a, t1, t2b, ref["T_star"]])
    assert np.all(np.diff(edges) > 0)  # phases: (+,+) (+,-) (-,-) (-,+)
    signs = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], float)
    guess = Structure(signs, np.diff(edges) * np.array([1.02, 0.97, 1.03, 0.99]), True)
    xs = np.array([np.pi / 2] * 2 + [np.pi / ref["T_star"]] * 2)
    newton = refine(robot, x0, xf, lim, guess, steps=64, tol=1e-13, x_scale=xs)
    assert newton.status.startswith("Newton") and newton.success
    nlp = _refine_nlp(robot, MotionTask.of(x0, xf, lim, xs), guess, rk6_steps(guess.durations, 64, 2.5e-3),
                      RefineSettings(steps=64, tol=1e-13))
    assert nlp.success
    # reference: DOP853 rtol 1e-12 shooting; RK6 with 64 steps per phase is ~1e-14 accurate
    for r in (newton, nlp):
        np.testing.assert_allclose(r.T, ref["T_star"], rtol=1e-10, atol=0)
        np.testing.assert_allclose(np.cumsum(r.structure.durations)[:-1], edges[1:-1], rtol=0, atol=1e-10)
    np.testing.assert_allclose(newton.T, nlp.T, rtol=1e-13, atol=0)


def test_a_fine_grid_still_reveals_the_bang_bang_structure():
    """N = 800 on exercise 8: IPOPT's barrier keeps the bangs ~2e-3 inside the limits and smears
    the switches over tens of intervals; the structure must still be read and refined to the
    scipy shooting reference (tests/reference/planar_2r.py), not reported as an interior arc."""
    from pipeline.loading import load_problem
    from pipeline.stages import optimal
    from tests.conftest import PROBLEMS
    from tests.reference import planar_2r

    pr = load_problem(PROBLEMS / "exercise_08.yaml")
    cfg = pr.config.model_copy(update={"optimal": pr.config.optimal.model_copy(update={"grid": 800})})
    res = optimal.run(pr, StageInputs(), cfg)
    assert res.status == "ok" and res.summary["bang_bang"], res.message
    np.testing.assert_allclose(res.answers["T_star"], planar_2r.time_optimal()["T_star"], rtol=1e-10, atol=0)


# ---- structure bookkeeping, detection branches and the refinement paths, by hand ---------------------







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


def test_a_second_refine_on_the_same_robot_builds_no_phase_map(monkeypatch):
    # the RK6 phase maps are compiled once per robot and step count and kept on the robot
    # (optimal.compiled): a second refinement, and the IPOPT path after the Newton one, reuse them.
    # Counted at the one place a map is built (rk_step); the answers are the closed form both times
    from pipeline.optimal import bangbang
    from pipeline.optimal.compiled import compiled

    built = []
    real = bangbang.rk_step
    monkeypatch.setattr(bangbang, "rk_step", lambda *a, **k: built.append(a[-1]) or real(*a, **k))
    robot = _mass("textbook")
    first, _ = _refine_mass(robot, [[1], [-1]], [1.0, 1.4])
    n_built = len(built)
    # 16 steps doubled until below 2.5 ms: 1.0 s needs >= 400 steps (512), 1.4 s >= 560 (1024)
    assert set(compiled(robot).phase_maps) == set(compiled(robot).phase_sensitivities) == {512, 1024}
    assert n_built == 2 * 2  # a phase map and its sensitivity for each of the two step counts
    again, _ = _refine_mass(robot, [[1], [-1]], [1.1, 1.3])
    assert len(built) == n_built  # 1.1 s and 1.3 s: the same two step counts
    for rf in (first, again):
        assert rf.T == pytest.approx(T_STAR, rel=1e-12)
    _refine_mass(_mass("textbook"), [[1], [-1]], [1.0, 1.4])  # another robot: its own maps
    assert len(built) == 2 * n_built


def test_a_pickled_robot_arrives_without_its_compiled_functions():
    # compiled CasADi functions never travel with a robot to another process: the copy's cache is
    # empty (and rebuilt there on first use), the original keeps its own. (A robot's own SX
    # functions pickle only inside CasADi's pickle context.)
    import pickle

    import casadi as ca

    from pipeline.optimal.compiled import compiled

    robot = _mass("textbook")
    _refine_mass(robot, [[1], [-1]], [1.0, 1.4])
    assert compiled(robot).phase_maps
    with ca.global_pickle_context():
        data = pickle.dumps(robot)
    with ca.global_unpickle_context():
        copy = pickle.loads(data)
    assert not compiled(copy).phase_maps and not compiled(copy).phase_sensitivities and compiled(robot).phase_maps
    rf, _ = _refine_mass(copy, [[1], [-1]], [1.0, 1.4])
    assert rf.T == pytest.approx(T_STAR, rel=1e-12)


def test_refine_rejects_an_unknown_setting():
    # the settings are the fields of RefineSettings, checked by name (a misspelt one is an error,
    # never silently ignored)
    with pytest.raises(TypeError, match="stepz"):
        _refine_mass(_mass("textbook"), [[1], [-1]], [1.0, 1.4], stepz=3)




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


def test_refine_sqp_out_of_time_stops_the_run_with_a_failure_that_says_so():
    # the guard only raises (util.wall): no failed Refined that a caller could replace by another answer
    from pipeline.util.wall import OutOfWallTime

    with pytest.raises(OutOfWallTime, match=r"switch instants\): out of wall time \(optimal.max_wall_time = 1e-09 s\)"):
        _refine_mass(_mass("chain"), [[1], [-1], [1]], [1.0, 1.2, 0.2], max_wall_time=1e-9)


def test_refine_sqp_iterations_are_bounded_by_max_iter_whatever_the_clock():
    # [+, -, +] from durations far from the optimum (1.0, 1.2, 0.2 against 2 x T*/2): SLSQP needs
    # more than 2 iterations, so a budget of 2 is used up; both presolve levels share it (the sum is
    # at most 2). The same budget twice gives the same iterate bit for bit (no clock in it)
    a, _ = _refine_mass(_mass("chain"), [[1], [-1], [1]], [1.0, 1.2, 0.2], max_iter=2)
    b, _ = _refine_mass(_mass("chain"), [[1], [-1], [1]], [1.0, 1.2, 0.2], max_iter=2)
    full, _ = _refine_mass(_mass("chain"), [[1], [-1], [1]], [1.0, 1.2, 0.2])
    assert a.iterations == 2 and full.iterations > 2
    assert a.T == b.T and np.array_equal(a.structure.durations, b.structure.durations)


@pytest.mark.parametrize("kind", ["textbook", "chain"])
def test_shooting_residual_and_jacobian_by_hand(kind):
    # m = 2, Qmax = 5 (a = 2.5) from (1, 0): +a for 0.6 s -> (1.45, 1.5), then -a for 0.3 s ->
    # (1.7875, 0.75). Residual (x_J - xf) / xs; columns d x_J / d tau_1 = f(x_J, u_1) = (0.75, -2.5)
    # and d x_J / d tau_0 = Phi(tau_1) f(x_1, u_0) = [[1, 0.3], [0, 1]] (1.5, 2.5) = (2.25, 2.5).
    # The Jacobian's own residual is the same residual (its callers may use either)
    from pipeline.optimal.bangbang import _shooting

    xs, xf, tau = np.array([3.0, 6.0]), np.array([4.0, 0.0]), np.array([0.6, 0.3])
    task = MotionTask.of(np.array([1.0, 0.0]), xf, [QMAX], xs)
    residual, jac_pair = _shooting(_mass(kind), task, np.array([[QMAX], [-QMAX]]), [16, 16])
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
    rf = _refine_sqp(_mass("chain"), MotionTask.of(x0, xf, [QMAX], np.array([1.25, 2.5])),
                     Structure(np.array([[1], [-1], [1]]), np.array([0.5, 0.2, 0.5]), True),
                     RefineSettings(steps=16, tol=1e-12, max_step=2.5e-3))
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
    task = MotionTask.of(np.zeros(2), np.array([1.0, 0.0]), [QMAX])
    st, iters, msg = bangbang._slsqp(_mass("chain"), task, guess, [4, 4], 1e-12)
    assert len(calls) == 3 and iters == 417 and msg == "Optimization terminated successfully"
    np.testing.assert_allclose(calls[1], [0.6, 1.1], rtol=1e-15)
    np.testing.assert_allclose(calls[2], [0.7, 1.2], rtol=1e-15)
    np.testing.assert_allclose(st.durations, [0.8, 0.5], rtol=1e-14)  # z = (0.8, 1.3)
    assert st.signs.tolist() == [[1], [-1]]
    calls.clear()
    monkeypatch.setattr(scipy.optimize, "minimize", lambda fun, x0, **kw: (calls.append(1), SimpleNamespace(
        x=np.array(x0, float), nit=200, status=9, message="Iteration limit reached"))[1])
    _, iters, msg = bangbang._slsqp(_mass("chain"), task, guess, [4, 4], 1e-12)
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
    bangbang._slsqp(_mass("chain"), MotionTask.of(np.zeros(2), np.array([1.0, 0.0]), [QMAX], np.array([3.0, 6.0])),
                    guess, [16, 16], 1e-12)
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

    budgets = []

    def fake(robot, task, guess, phase_steps, tol, guard=None, budget=None):
        calls.append(list(phase_steps))
        budgets.append(budget)
        return guess, 5, "fake"

    monkeypatch.setattr(bangbang, "_slsqp", fake)
    x0, xf = np.array([1.0, 0.0]), np.array([1.0 + D, 0.0])
    xs = DirectOCP.state_scale(x0, xf, T_STAR)
    guess = Structure(np.array([[1], [-1]]), np.array([T_STAR / 2] * 2), True)
    task = MotionTask.of(x0, xf, [QMAX], xs)
    rf = bangbang._refine_sqp(_mass("chain"), task, guess, RefineSettings(steps=64, tol=1e-12, max_step=1e300))
    # 64 steps per phase: the coarse solve on 64 // 4 = 16, the presolve on 64 // 16 = 4
    assert calls == [[4, 4], [16, 16]] and rf.iterations == 10 and rf.success
    calls.clear()
    # 10 steps: coarse max(2, 10 // 4) = 2, presolve max(2, 10 // 16) = 2, nothing fewer: no presolve
    rf = bangbang._refine_sqp(_mass("chain"), task, guess, RefineSettings(steps=10, tol=1e-12, max_step=1e300))
    assert calls == [[2, 2]] and rf.iterations == 5
    # an iteration budget is shared: 12 in all, the presolve's 5 leave 7 for the coarse solve
    calls.clear()
    budgets.clear()
    rf = bangbang._refine_sqp(_mass("chain"), task, guess, RefineSettings(steps=64, tol=1e-12, max_step=1e300,
                                                                          max_iter=12))
    assert budgets == [12, 7] and rf.iterations == 10


# ---- the direct solution's switch estimates, within one interval of the exact instants ---------------

def _exact(name: str) -> list[list[float]]:
    from tests.reference import one_link, planar_2r, planar_pr

    if name == "exercise_06":
        return [one_link.time_optimal()["switch_times"]]
    if name == "exercise_07":
        return [[math.acos(11 / 16)]]  # phase plane: circles about +-fmax/k meet at cos(w t1) = 11/16
    r = (planar_2r if name == "exercise_08" else planar_pr).time_optimal()
    return [r["switch_times_q1"], r["switch_times_q2"]]


@lru_cache(maxsize=None)
def _optimal(name: str):
    from pipeline.loading import load_problem
    from pipeline.runner import run_problem

    d = yaml.safe_load((PROBLEMS / f"{name}.yaml").read_text())
    d.pop("chapter", None)
    d["stages"] = {"optimal": {"cubic": False}}
    return run_problem(load_problem(d)).stages["optimal"]


NAMES = ["exercise_06", "exercise_07", "exercise_08", "exercise_09"]


@pytest.mark.parametrize("name", NAMES)
def test_direct_switch_estimate_within_one_grid_interval(name):
    # reference: the exact switch times of the module docstring; tolerance one grid interval T/N
    st = _optimal(name)
    d = st.summary["direct"]
    h = d["T"] / d["grid"]
    est, exact = d["switch_times_estimate"], _exact(name)
    assert [len(e) for e in est] == [len(x) for x in exact], (est, exact)
    for e_j, x_j in zip(est, exact):
        np.testing.assert_allclose(e_j, x_j, rtol=0, atol=h)
    # the refined answers, for contrast, are exact to 1e-8 (tests/test_problems.py)
    for i, x_j in enumerate(exact):
        key = "switch_times" if len(exact) == 1 else f"switch_times_q{i + 1}"
        np.testing.assert_allclose(st.answers[key], x_j, rtol=1e-8, atol=0)


@pytest.mark.parametrize("name", NAMES)
def test_report_table_shows_the_direct_estimate(name):
    # reference: the same exact switch times; the table's third column is the direct estimate
    # (within T/N of them, printed with 6 decimals), the second the refined one (10 decimals)
    st = _optimal(name)
    head, rows = st.tables["switching"]
    assert head[2].startswith("direct estimate, N=24")
    d = st.summary["direct"]
    h = d["T"] / d["grid"]
    for row, x_j in zip(rows, _exact(name)):
        direct = [float(v) for v in row[2].split(", ")]
        refined = [float(v) for v in row[1].split(", ")]
        np.testing.assert_allclose(direct, x_j, rtol=0, atol=h + 5e-7)
        np.testing.assert_allclose(refined, x_j, rtol=0, atol=1e-9)


def test_the_estimates_are_the_direct_ones_not_the_refined():
    # reference: on exercises 7-9 the direct T over-estimates T* by O(T/N) (0.05..0.2 %, against the
    # exact T* of the references), so its switch instants cannot all coincide with the exact ones; a
    # column that copied the refined times would agree to 1e-8 everywhere. (Exercise 6's symmetric
    # optimum is met by the grid to ~1e-8 and is left out here.)
    gaps = [abs(e - x) for n in NAMES[1:] for e_j, x_j in zip(_optimal(n).summary["direct"]["switch_times_estimate"],
                                                              _exact(n)) for e, x in zip(e_j, x_j)]
    assert max(gaps) > 1e-5
    T_exact = {"exercise_07": math.acos(11 / 16) + math.acos(7 / 8)}
    for n in NAMES[1:]:
        from tests.reference import planar_2r, planar_pr

        T = T_exact.get(n) or (planar_2r if n == "exercise_08" else planar_pr).time_optimal()["T_star"]
        assert _optimal(n).summary["direct"]["T"] > T * (1 + 1e-4)   # the grid solution is slower


def test_a_diverged_slsqp_refinement_is_a_failure_not_an_index_error(monkeypatch):
    # corpus planar_2r-021 in a dask worker: SLSQP's switch instants came back non-finite and the
    # phase merge raised IndexError (an internal error for the whole stage). Now a failed refinement:
    # success False, residual inf, the guess's structure and T (the caller then keeps its other result)
    from pipeline.optimal import bangbang

    guess = Structure(np.array([[1.0], [-1.0]]), np.array([0.5, 0.5]), True)
    monkeypatch.setattr(bangbang, "_presolved", lambda *a, **k: (Structure(guess.signs, np.array([np.nan, 0.3]), True),
                                                                 7, "Iteration limit reached"))
    task = MotionTask.of(np.zeros(2), np.array([1.0, 0.0]), np.array([1.0]), np.ones(2))
    out = bangbang._refine_sqp(None, task, guess, RefineSettings(steps=8, tol=1e-10))
    assert out.success is False and math.isinf(out.residual) and out.T == pytest.approx(1.0, abs=1e-15)
    assert out.iterations == 7 and "not finite" in out.status
