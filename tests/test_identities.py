"""Identities that need no stored numbers: exact replay, exact tracking, closed-form error decay."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.control.laws import TrackingController
from pipeline.control.settings import Gains, Law
from pipeline.sim.scipy_backend import OpenLoop, simulate
from pipeline.sim.settings import Integration


def test_replay_on_nominal_plant_reaches_the_goal(ex06):
    """The refined torques (found with RK4) replayed by DOP853 on the unperturbed plant."""
    p = ex06.problem
    sched = ex06.stages["optimal"].plan.schedule
    tr = simulate(p.robot.with_params(), p.x0, sched.breaks, OpenLoop(sched), Integration(1e-12, 1e-13))
    np.testing.assert_allclose(np.concatenate(tr.final()), p.xf, rtol=0, atol=1e-8)


def test_ctc_with_exact_model_tracks_to_integrator_precision(ex06):
    p = ex06.problem
    plan = ex06.stages["optimal"].trajectories["plan"]
    sched = ex06.stages["optimal"].plan.schedule
    ctrl = TrackingController(Law("ctc", Gains([400.0], [40.0], [0.0])), p.robot, plan, sched)
    tr = simulate(p.robot.with_params(), p.x0, plan.breaks, ctrl, Integration(1e-12, 1e-13))
    assert np.max(np.abs(tr.q - plan.q)) <= 1e-8
    assert np.max(np.abs(tr.qd - plan.qd)) <= 1e-8


@pytest.mark.parametrize("e0", [0.01, -0.02])
def test_ctc_error_decays_as_critically_damped_closed_form(ex06, e0):
    """(15.38) with kP = w^2, kD = 2w: e(t) = e0 (1 + w t) exp(-w t) from ed(0) = 0."""
    p = ex06.problem
    plan = ex06.stages["optimal"].trajectories["plan"]
    sched = ex06.stages["optimal"].plan.schedule
    w = 20.0
    ctrl = TrackingController(Law("ctc", Gains([w**2], [2 * w], [0.0])), p.robot, plan, sched)
    x0 = p.x0 + np.array([e0, 0.0])
    tr = simulate(p.robot.with_params(), x0, plan.breaks, ctrl, Integration(1e-12, 1e-13))
    e = (tr.q - plan.q)[:, 0]
    np.testing.assert_allclose(e, e0 * (1 + w * tr.t) * np.exp(-w * tr.t), rtol=0, atol=1e-9)


def test_compiled_and_scipy_backends_agree(tmp_path):
    """The CVODES closed loop (one CasADi ODE) and scipy DOP853 with Python callbacks share no
    integration code; their answers for the 2R of exercise 8 agree to integrator tolerance."""
    from pipeline.loading import load_problem
    from pipeline.runner import run_problem
    from tests.conftest import PROBLEMS, run_cached

    text = (PROBLEMS / "exercise_08.yaml").read_text() + "config: {simulate: {backend: scipy}}\n"
    f = tmp_path / "exercise_08.yaml"
    f.write_text(text)
    a_scipy = run_problem(load_problem(f)).answers
    a_casadi = run_cached("exercise_08").answers
    for k in ("open_loop_final_error_q", "open_loop_final_error_qd", "ctc_final_error_q", "ctc_final_error_qd",
              "ctc_saturated_final_error_q", "ctc_saturated_final_error_qd", "open_loop_final_error_xy"):
        # both integrate at rtol 1e-12 (atol 1e-13); the saturated law is only Lipschitz at its
        # kinks, where adaptive steps land differently, hence 1e-7 rather than ~1e-10
        np.testing.assert_allclose(a_casadi[k], a_scipy[k], rtol=1e-7, atol=1e-10, err_msg=k)
