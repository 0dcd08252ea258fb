"""Structure detection on synthetic direct solutions (the torque sequences are written by hand),
and the optimal stage's fallback when the optimum is not bang-bang."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.bangbang import detect
from pipeline.ocp import DirectSolution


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
    from pipeline import bangbang
    from pipeline.problem import load_problem
    from pipeline.stages import optimal
    from tests.conftest import PROBLEMS
    from tests.reference import one_link

    real = bangbang.detect

    def fake(direct, limits, **kw):
        s = real(direct, limits, **kw)
        return bangbang.Structure(s.signs, s.durations, False, "joint 1: interior arc (forced by the test)")

    monkeypatch.setattr(optimal, "detect", fake)
    text = (PROBLEMS / "exercise_06.yaml").read_text().replace("baselines: [toppra, ruckig]", "baselines: []")
    f = tmp_path / "p.yaml"
    f.write_text(text + "config: {optimal: {fallback_grid: 90}}\n")
    P = load_problem(f)
    res = optimal.run(P, {}, P.config)
    assert res.ok and res.summary["bang_bang"] is False and res.summary["refined"] is None
    assert "not bang-bang" in res.message and "90-interval grid" in res.message
    assert res.answers["switch_times"] == []
    # the direct optimum on 90 intervals is within the O(T/N) grid error of the exact T* (energy integral)
    assert res.answers["T_star"] == pytest.approx(one_link.time_optimal()["T_star"], rel=1e-3)
