"""Exercise 6 against the independent reference in tests/reference/one_link.py.

The reference shares no code with the pipeline: the bang-bang optimum comes from the energy
integral of the one-link arm plus quadrature (cross-checked there by scipy shooting), the replay
and computed-torque runs from scipy DOP853 on hand-written dynamics, the cubic from a root find.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.reference import one_link as ref


def test_time_optimal_matches_energy_integral(ex06):
    a, r = ex06.answers, ref.time_optimal()
    # RK4 refinement (800 steps) vs quadrature: agreement far below the 1e-9 asked for
    assert a["T_star"] == pytest.approx(r["T_star"], rel=1e-9, abs=0)
    assert len(a["switch_times"]) == 1
    assert a["switch_times"][0] == pytest.approx(r["switch_times"][0], rel=1e-9, abs=0)


def test_direct_solution_is_close_but_not_the_answer(ex06):
    s = ex06.stages["optimal"].summary
    # the direct transcription is only grid/RK4 accurate; the refined T is the reference
    assert abs(s["direct"]["T"] - ref.time_optimal()["T_star"]) < 1e-4
    assert s["bang_bang"] is True
    assert s["verification"]["final_state_residual_inf"] < 1e-9


def test_open_loop_replay_errors(ex06):
    a, r = ex06.answers, ref.open_loop_final_errors(m_plant=1.01)
    # both DOP853 at rtol <= 1e-11 from the same switch time: agree to ~1e-9 relative
    assert a["open_loop_final_error_q"] == pytest.approx(r["q"][0], rel=1e-7)
    assert a["open_loop_final_error_qd"] == pytest.approx(r["qd"][0], rel=1e-7)


def test_ctc_errors_and_peak(ex06):
    a, r = ex06.answers, ref.ctc_final_errors(m_plant=1.01, omega=20, xi=1, saturate=False)
    assert a["ctc_final_error_q"] == pytest.approx(r["q"][0], rel=1e-6)
    assert a["ctc_final_error_qd"] == pytest.approx(r["qd"][0], rel=1e-6)
    # the pipeline's peak is taken over its output samples (both sides of the switch included)
    assert a["ctc_peak_torque"] == pytest.approx(r["peak_torque"], rel=1e-6)


def test_saturated_ctc_errors(ex06):
    a, r = ex06.answers, ref.ctc_final_errors(m_plant=1.01, omega=20, xi=1, saturate=True, limit=120)
    # the clipped law is only Lipschitz, adaptive steps land differently at the kinks: 1e-6
    assert a["ctc_saturated_final_error_q"] == pytest.approx(r["q"][0], rel=1e-6)
    assert a["ctc_saturated_final_error_qd"] == pytest.approx(r["qd"][0], rel=1e-6)
    assert ex06.stages["track"].summary["ctc_saturated"]["peak_torque"] <= 120 + 1e-9


def test_cubic_min_time(ex06):
    assert ex06.answers["cubic_min_time"] == pytest.approx(ref.cubic_min_time(), rel=1e-9)
    assert ex06.answers["cubic_min_time"] > ex06.answers["T_star"]


def test_error_matrix_eigenvalues(ex06):
    eig = ex06.stages["track"].summary["ctc"]["error_matrix_eigenvalues"]
    # (15.36) with kP = 400, kD = 40: (l + 20)^2 = 0, a double root at -20 (hand derivation)
    np.testing.assert_allclose(eig, [[-20.0, 0.0], [-20.0, 0.0]], atol=1e-6)


def test_modified_pd_equals_ctc_for_unit_inertia(ex06):
    # with m l^2 = 1 and c = 0, (15.97) and (15.34) are the same law term by term
    s = ex06.stages["track"].summary
    assert s["modified_pd"]["final_error_q"] == pytest.approx(s["ctc"]["final_error_q"], rel=1e-8)
