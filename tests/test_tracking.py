"""The controller kernel (pipeline.sim.tracking) on a mass whose tracking error is known in closed form.

Plant and model: m x'' = Q (textbook (15.6) with c = k = 0), m = 2, tracking the plan of a
two-piece force. Computed torque (15.34) with the exact model makes the error obey
e'' + kD e' + kP e = 0 (15.36); with omega, xi = 1 (15.40)-(15.41) and e(0) = e0, e'(0) = 0 it is
e(t) = e0 (1 + omega t) exp(-omega t) (critically damped, by hand), which the kernel's final state
must meet to the integrator's tolerance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.robots import build_robot
from pipeline.sim import casadi_backend as cb
from pipeline.sim.plan import Plan
from pipeline.sim.settings import Integration
from pipeline.sim.tracking import ControllerFailure, ControllerRun, Tracking, initial_state, track_all, track_controller, track_stacked
from pipeline.sim.trajectory import TorqueSchedule
from pipeline.spec.config import SimulateConfig
from pipeline.spec.schema import ControllerSpec, TrackSpec

BREAKS, P, X0 = np.array([0.0, 0.4, 1.0]), [1.0, -3.0], np.array([0.1, -0.3])
SIM = SimulateConfig(backend="casadi", method="DOP853", rtol=1e-12, atol=1e-12, samples=40, max_wall_time=60.0,
                     sampled="fixed")


@pytest.fixture(scope="module")
def setup():
    model = build_robot("mass_spring_damper", {"m": 2.0})
    schedule = TorqueSchedule(BREAKS, np.array([[p] for p in P]))
    ref = cb.reference_from_schedule(model, schedule, X0)
    cl = cb.closed_loop(model, model, ref)
    traj, _ = cb.integrate(cl, np.r_[X0, X0], BREAKS, ref.params, Integration(1e-12, 1e-12, 40), theta=model.theta())
    return model, Plan(traj, schedule, ref)


def _ctc(**kw) -> ControllerSpec:
    return ControllerSpec(**{"name": "ctc", "law": "ctc", "omega": 10.0, "xi": 1.0, **kw})


def test_initial_state_adds_the_track_specs_errors():
    # [q0; qd0] = [0.1, -0.3] plus initial_error 0.05 on q and -0.2 on qd: [0.15, -0.5] by hand
    spec = TrackSpec(controllers=[_ctc()], initial_error=[0.05], initial_error_qd=[-0.2])
    np.testing.assert_allclose(initial_state(X0, spec), [0.15, -0.5], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(initial_state(X0, TrackSpec(controllers=[_ctc()])), X0)


def test_computed_torque_with_the_exact_model_decays_as_the_closed_form(setup):
    model, plan = setup
    e0, w, T = 0.05, 10.0, 1.0
    run = track_controller(model, model, plan, _ctc(), X0 + [e0, 0.0], Tracking(SIM))
    qd_T, vd_T = plan.trajectory.final()
    # e(T) = e0 (1 + w T) e^{-w T}, e'(T) = -e0 w^2 T e^{-w T} (hand derivation, module docstring)
    np.testing.assert_allclose(run.q_final - qd_T, e0 * (1 + w * T) * math.exp(-w * T), rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(run.qd_final - vd_T, -e0 * w * w * T * math.exp(-w * T), rtol=1e-7, atol=1e-12)
    # the record: what ran, its gains by (15.40)-(15.41), its trajectory's own final state
    assert run.law.kind == "ctc" and run.qp_stats is None and run.label == "ctc"
    np.testing.assert_array_equal(run.law.gains.kP, [w * w])
    np.testing.assert_array_equal(run.law.gains.kD, [2 * w])
    assert run.trajectory is not None
    np.testing.assert_array_equal(run.trajectory.final()[0], run.q_final)


def test_a_saturated_peak_is_the_limit(setup):
    # an initial error of 0.5 m at kP = 100 asks for |Q| ~ 2 * 100 * 0.5 = 100 N at t = 0, far over 2 N:
    # the clipped torque sits on the limit, so the peak is the limit itself
    model, plan = setup
    run = track_controller(model, model, plan, _ctc(saturate=True), X0 + [0.5, 0.0], Tracking(SIM, np.array([2.0])))
    np.testing.assert_array_equal(run.peak_torque, [2.0])
    assert run.description == "ctc, saturated" and run.label == "ctc (saturated)"


def test_track_all_records_a_failed_controller_and_runs_the_others(setup):
    # law qp has no box without torque limits: that controller fails, ctc still runs
    model, plan = setup
    qp = ControllerSpec(name="qp", law="qp", omega=10.0, xi=1.0)
    runs = track_all(model, model, plan, TrackSpec(controllers=[qp, _ctc()]), X0, Tracking(SIM))
    assert [type(r) for r in runs] == [ControllerFailure, ControllerRun]
    assert runs[0].name == "qp" and runs[0].message == "law 'qp' needs robot.torque_limits"
    assert runs[1].name == "ctc"


def test_law_qp_hands_back_its_osqp_statistics(setup):
    model, plan = setup
    qp = ControllerSpec(name="qp", law="qp", omega=10.0, xi=1.0)
    run = track_controller(model, model, plan, qp, X0 + [0.5, 0.0], Tracking(SIM, np.array([2.0])))
    assert run.qp_stats is not None
    # every right-hand side call is one of: Q_ctc admissible, the previous active set, an OSQP call
    assert run.qp_stats["osqp_calls"] + run.qp_stats["interior_calls"] + run.qp_stats["active_set_reused_calls"] > 0
    assert np.all(run.peak_torque <= 2.0 * (1 + 1e-9))  # the QP's box


def test_a_stack_equals_single_runs(setup):
    # a stack of one is the single run's own integrator (to the bit); a stack of two shares CVODES's
    # steps, so each sample equals its single run to within the tolerances
    model, plan = setup
    plants = [model.with_params(m=m) for m in (2.2, 1.8)]
    setup_ = Tracking(SIM, np.array([2.0]), ee=False)
    c = _ctc(saturate=True)
    singles = [track_controller(p, model, plan, c, X0 + [0.05, 0.0], setup_) for p in plants]
    one = track_stacked(plants[:1], model, plan, c, X0 + [0.05, 0.0], setup_, stack=8)
    np.testing.assert_array_equal(one[0].q_final, singles[0].q_final)
    np.testing.assert_array_equal(one[0].peak_torque, singles[0].peak_torque)
    two = track_stacked(plants, model, plan, c, X0 + [0.05, 0.0], setup_, stack=8)
    for s, t in zip(singles, two):
        np.testing.assert_allclose(t.q_final, s.q_final, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(t.peak_torque, s.peak_torque, rtol=1e-8, atol=1e-10)
        assert t.trajectory is None
