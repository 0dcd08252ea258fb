"""Structure detection on synthetic direct solutions (the torque sequences are written by hand),
and the optimal stage's fallback when the optimum is not bang-bang."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.optimal.bangbang import detect
from pipeline.optimal.direct import DirectSolution
from pipeline.stages.inputs import StageInputs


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
    from pipeline.optimal.bangbang import Structure, _phase_steps, _refine_nlp, refine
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
    nlp = _refine_nlp(robot, x0, xf, lim, guess, _phase_steps(guess.durations, 64, 2.5e-3), xs, 1e-13, 30.0)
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
