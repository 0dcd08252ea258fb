"""The state-arc refinement of a Pinocchio chain (optimal.arc_times) and the mixed-mode phase maps
it integrates (optimal.phase_flow), against independent references: the closed-form 2R of
exercise 8 through CasADi (optimal.arcs.mixed_dynamics), central differences, and the scipy
shooting solve of tests.reference.state_arcs on hand-written dynamics."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

import pipeline
from pipeline.optimal.arc_times import ModeTimes, refine_arc_times
from pipeline.optimal.arcs import ArcStructure, mixed_dynamics
from pipeline.optimal.direct import DirectOCP, time_estimate
from pipeline.optimal.phase_flow import PinocchioFlow
from pipeline.optimal.state_limited import StateLimitedOptimal
from pipeline.robots.pin_equivalents import pinocchio_equivalent
from tests.conftest import PROBLEMS
from tests.reference import planar_2r, state_arcs

EX08 = yaml.safe_load((PROBLEMS / "exercise_08.yaml").read_text())


def _problem(robot_extra: dict):
    d = copy.deepcopy(EX08)
    d["robot"].update(robot_extra)
    return pipeline.load(d)


@pytest.fixture(scope="module")
def vel2r():
    """Exercise 8 within |qd| <= 8 rad/s, its closed-form model and its Pinocchio twin."""
    pr = _problem({"velocity_limits": [8, 8]})
    return pr, pinocchio_equivalent(pr.robot)


def test_mixed_mode_dynamics_against_the_closed_form(vel2r):
    # the twin's mixed-mode accelerations and torques against the closed-form model's CasADi
    # expression of the same mode (optimal.arcs.mixed_dynamics: one linear solve on D, b); the
    # derivatives against central differences of the twin's own map
    pr, twin = vel2r
    flow = PinocchioFlow(twin)
    f = mixed_dynamics(pr.robot)
    rng = np.random.default_rng(3)
    for s in ([1.0, 0.0], [0.0, 1.0], [0.0, 0.0]):
        x, u = rng.normal(size=4), rng.normal(size=2) * 30
        ref = np.array(f(x, np.r_[u * np.array(s), s])).ravel()
        qdd = flow._accel(x[:2], x[2:], u, np.array(s))[0]
        np.testing.assert_allclose(qdd, ref[2:4], rtol=0, atol=1e-11)
        Q, dQ = flow.torque(x, u, np.array(s))
        np.testing.assert_allclose(Q, ref[4:], rtol=0, atol=1e-11)
        e = 1e-6
        fd = np.column_stack([(flow.torque(x + e * k, u, np.array(s))[0] - flow.torque(x - e * k, u, np.array(s))[0])
                              / (2 * e) for k in np.eye(4)])
        np.testing.assert_allclose(dQ, fd, rtol=0, atol=1e-6 * np.max(np.abs(fd)))
        X, Phi, sv = flow.phases_sensitivity(x[None], u[None], [0.05], 8, given=np.array([s]))
        np.testing.assert_array_equal(X[0], flow.mixed_phase(x, u, np.array(s), 0.05, 8))
        fd = np.column_stack([(flow.mixed_phase(x + e * k, u, np.array(s), 0.05, 8)
                               - flow.mixed_phase(x - e * k, u, np.array(s), 0.05, 8)) / (2 * e) for k in np.eye(4)])
        np.testing.assert_allclose(Phi[0], fd, rtol=0, atol=1e-7 * np.max(np.abs(fd)))
        fd_t = (flow.mixed_phase(x, u, np.array(s), 0.05 + e, 8) - flow.mixed_phase(x, u, np.array(s), 0.05 - e, 8)) / (2 * e)
        np.testing.assert_allclose(sv[0], fd_t, rtol=0, atol=1e-7 * np.max(np.abs(fd_t)))


def test_all_given_mode_is_the_aba_map(vel2r):
    # a phase with every torque given is the bang-bang map of optimal.phase_flow (ABA), bit for bit
    _, twin = vel2r
    flow = PinocchioFlow(twin)
    x, u = np.array([0.1, -0.2, 0.3, 0.4]), np.array([50.0, -70.0])
    np.testing.assert_array_equal(flow.mixed_phase(x, u, np.ones(2), 0.1, 16), flow.phase(x, u, 0.1, 16))


def test_mode_times_layout_by_hand():
    # joint 0: + then on +v at 0.2; joint 1: - then + at 0.1: sorted events (0.1, 0.2), modes by hand
    st = ArcStructure(np.array([[1, -1], [1, 1], [2, 1]]), np.array([0.1, 0.1, 0.3]), True)
    par, z = ModeTimes.of_modes(st)
    np.testing.assert_allclose(z, [0.2, 0.4, 1.0])
    assert list(par.joints) == [1, 0] and list(par.new) == [1, 2]
    # swap the instants: joint 0 enters its arc at 0.05, before joint 1 switches at 0.25
    order, d, modes = par.layout(np.array([0.5, 0.1, 1.0]))
    assert list(order) == [1, 0]
    np.testing.assert_allclose(d, [0.05, 0.2, 0.25])
    np.testing.assert_array_equal(modes, [[1, -1], [2, -1], [2, 1]])
    # the arc of joint 0 runs from its event (index 1) to T (index E = 2)
    assert par.arcs() == [(0, 1, 2)]


def _reference(pr, modes, guess):
    # tests.reference.state_arcs: scipy DOP853 (rtol 1e-13) on tests.reference.planar_2r's
    # hand-written dynamics, fsolve on the goal and the arc entries (a square structure)
    return state_arcs.solve_durations(planar_2r.make_model(), modes, pr.limits, pr.velocity_limits, pr.x0, pr.xf, guess)


@pytest.fixture(scope="module")
def closed_form_optimum(vel2r):
    """The pipeline's refined optimum of the closed-form model (optimal.arcs: CasADi, durations)."""
    pr, _ = vel2r
    return StateLimitedOptimal(pr.robot, pr.limits, pr.x0, pr.xf, pr.velocity_limits, pr.position_limits,
                               pr.config.optimal, pr.config.simulate).solve()


def _refine_twin(pr, twin, guess):
    c = pr.config.optimal
    xs = DirectOCP.state_scale(pr.x0, pr.xf, time_estimate(pr.robot, pr.x0, pr.xf, pr.limits))
    return refine_arc_times(PinocchioFlow(twin), pr.x0, pr.xf, pr.limits, pr.velocity_limits, pr.position_limits,
                            guess, steps=c.refine_steps, tol=c.refine_tol, max_step=c.refine_max_step, x_scale=xs)


def test_junction_instants_against_scipy_shooting(vel2r, closed_form_optimum):
    # from the closed-form optimum's structure with every duration 3 % off, the twin's refinement
    # lands on the scipy shooting reference: junction times and T to 1e-8 s, KKT and goal to 1e-8
    pr, twin = vel2r
    st = closed_form_optimum.refined.structure
    guess = ArcStructure(st.modes, st.durations * (1 + 0.03 * np.cos(np.arange(len(st.durations)))), True)
    rf = _refine_twin(pr, twin, guess)
    assert rf.success and rf.residual < 1e-8 and rf.kkt_residual < 1e-8, rf
    tau, err = _reference(pr, st.modes, st.durations)
    assert err < 1e-9
    np.testing.assert_array_equal(rf.structure.modes, st.modes)
    np.testing.assert_allclose(np.cumsum(rf.structure.durations)[:-1], np.cumsum(tau)[:-1], rtol=0, atol=1e-8)
    assert rf.T == pytest.approx(tau.sum(), rel=0, abs=1e-8)


def test_junctions_of_two_joints_may_cross(vel2r, closed_form_optimum):
    # the guess puts joint 1's switch (0.288 s at the optimum) after joint 2's next junction
    # (0.293 s): with the durations as unknowns the phase between them would have to pass through
    # zero; on the instants the refinement reaches the same optimum (scipy reference, 1e-8 s)
    pr, twin = vel2r
    st = closed_form_optimum.refined.structure
    j1 = st.junction_times()[0][0]
    later = [t for t in st.junction_times()[1] if t > j1][0]
    par, z = ModeTimes.of_modes(st)
    e1 = int(np.nonzero(par.joints == 0)[0][0])
    z = z.copy()
    z[e1] = (later + 0.01) / par.T0  # joint 1's switch moved past joint 2's next junction
    order, d, modes = par.layout(z)
    rf = _refine_twin(pr, twin, ArcStructure(modes, d, True))
    assert rf.success, rf
    tau, _ = _reference(pr, st.modes, st.durations)
    assert rf.T == pytest.approx(tau.sum(), rel=0, abs=1e-8)
    np.testing.assert_array_equal(rf.structure.modes, st.modes)  # the crossed phase is gone again
    np.testing.assert_allclose(np.cumsum(rf.structure.durations)[:-1], np.cumsum(tau)[:-1], rtol=0, atol=1e-8)


def test_state_limited_stage_uses_the_instants_on_a_chain(vel2r, closed_form_optimum):
    # the whole state-limited solve on the twin: refined on the instants, verified, and the same T
    # as the closed-form model's refinement on the durations (two dynamics, two parametrisations)
    pr, twin = vel2r
    s = StateLimitedOptimal(twin, pr.limits, pr.x0, pr.xf, pr.velocity_limits, pr.position_limits,
                            pr.config.optimal, pr.config.simulate).solve()
    assert s.refined is not None and "junction instants" in s.refined.status
    assert s.certificate["verified"], s.certificate
    assert s.candidate.T == pytest.approx(closed_form_optimum.candidate.T, rel=0, abs=1e-9)
