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
from pipeline.optimal.records import OptimalTask
from pipeline.optimal.state_limited import StateLimitedOptimal
from pipeline.optimal.structure import MotionTask
from pipeline.robots.pin_equivalents import pinocchio_equivalent
from pipeline.robots.registry import build_robot
from pipeline.util.wall import OutOfWallTime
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


def _closed_form(pr, modes, durations):
    """The closed-form model's refinement (optimal.arcs.refine_arcs: CasADi SX, the phase durations
    as unknowns) from a guess; its structure and T are what the twin's refinement is compared with."""
    from types import SimpleNamespace

    from pipeline.optimal.arcs import refine_arcs

    c = pr.config.optimal
    xs = DirectOCP.state_scale(pr.x0, pr.xf, time_estimate(pr.robot, pr.x0, pr.xf, pr.limits))
    rf = refine_arcs(pr.robot, pr.x0, pr.xf, pr.limits, pr.velocity_limits, pr.position_limits,
                     ArcStructure(np.array(modes), np.array(durations), True), steps=c.refine_steps, tol=c.refine_tol,
                     max_step=c.refine_max_step, x_scale=xs)
    assert rf.success, rf
    return SimpleNamespace(refined=rf)


@pytest.fixture(scope="module")
def closed_form_optimum(vel2r):
    """The closed-form 2R's optimum within |qd| <= 8 rad/s, from the structure the pipeline's
    direct solution shows (+-/-V+v-, test_state_limits) with durations rounded to 1 ms as the guess."""
    pr, _ = vel2r
    return _closed_form(pr, [[1, -1], [1, -2], [1, 1], [-1, 1], [-1, 2], [-1, -1]],
                        [0.012, 0.184, 0.092, 0.006, 0.183, 0.027])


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
    assert rf.success and rf.residual <= 1e-13 and rf.kkt_residual < 1e-8, rf
    assert rf.square and rf.iterations > 0  # 6 phases, 4 + 2 conditions (test_state_limits)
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
    s = StateLimitedOptimal(OptimalTask(twin, pr.limits, pr.x0, pr.xf, pr.velocity_limits, pr.position_limits),
                            pr.config.optimal, pr.config.simulate).solve()
    assert s.refined is not None and "junction instants" in s.refined.status
    assert s.certificate.verified, s.certificate
    assert s.candidate.T == pytest.approx(closed_form_optimum.refined.T, rel=0, abs=1e-9)


# ---- the constraint rows of ArcProblem, and the refinement's other branches ------------------------
@pytest.fixture(scope="module")
def pos2r():
    """Exercise 8 with |q2| <= 1 rad (its torque-only optimum swings the elbow beyond), the
    shoulder's range asymmetric and far from the motion (a row whose bounds are not +-): the
    closed-form optimum from the structure the pipeline reads off its direct solution (+-/+-p-+,
    an arc on the elbow's upper limit; durations rounded to 1 ms as the guess), and the twin."""
    pr = _problem({"position_limits": [[-1.5, 18.5], [-1.0, 1.0]]})
    s = _closed_form(pr, [[1, 1], [1, -1], [1, 3], [-1, 3], [-1, -1], [-1, 1]], [0.07, 0.041, 0.212, 0.108, 0.089, 0.029])
    return pr, pinocchio_equivalent(pr.robot), s


def _arc_problem(pr, twin, structure, steps=8):
    from pipeline.optimal.arc_times import ArcProblem

    par, z = ModeTimes.of_modes(structure)
    xs = DirectOCP.state_scale(pr.x0, pr.xf, time_estimate(pr.robot, pr.x0, pr.xf, pr.limits))
    task = MotionTask.of(pr.x0, pr.xf, pr.limits, xs, pr.velocity_limits, pr.position_limits)
    return ArcProblem(PinocchioFlow(twin), par, task, [steps] * (par.E + 1)), par, z, xs


def test_position_arc_refined_on_the_instants_equals_the_closed_form(pos2r):
    # the twin's refinement from the closed-form optimum's structure (durations 2 % off) lands on
    # the closed-form model's refined optimum (optimal.arcs on the durations, CasADi; verified by
    # test_state_limits against the torque-only optimum and its own certificate): T and junctions
    # to 1e-9 s, the equality conditions to rounding (the Gauss-Newton polish)
    pr, twin, s = pos2r
    st = s.refined.structure
    guess = ArcStructure(st.modes, st.durations * (1 + 0.02 * np.sin(np.arange(len(st.durations)) + 1)), True)
    rf = _refine_twin(pr, twin, guess)
    assert rf.success and rf.iterations > 0 and rf.kkt_residual < 1e-8 and 0.0 < rf.wall_time < 60.0
    assert rf.residual <= 1e-13
    assert rf.T == pytest.approx(s.refined.T, rel=0, abs=1e-9)
    np.testing.assert_array_equal(rf.structure.modes, st.modes)
    np.testing.assert_allclose(np.cumsum(rf.structure.durations), np.cumsum(st.durations), rtol=0, atol=1e-9)
    assert rf.square == s.refined.square


def _rows_by_hand(pr, twin, st):
    """(problem, z, rows by hand, bounds by hand) at a point 1 % off ``st``'s instants."""
    prob, par, z, xs = _arc_problem(pr, twin, st)
    z = z * (1 + 0.01 * np.cos(np.arange(len(z))))
    order, d, modes = par.layout(z)
    flow, n = PinocchioFlow(twin), 2
    from pipeline.optimal.arcs import phase_params

    P = phase_params(modes, pr.limits)
    X = [np.asarray(pr.x0, float)]
    for p in range(par.E + 1):
        X.append(flow.mixed_phase(X[-1], P[p, :n], P[p, n:], d[p], 8))
    X = np.array(X)
    pos_of = np.argsort(order)
    eq = list((X[-1] - pr.xf) / xs)
    for e in range(par.E):
        m, i, b = par.new[e], par.joints[e], pos_of[e] + 1
        if abs(m) == 2:
            eq.append((X[b, n + i] - np.sign(m) * pr.velocity_limits[i]) / xs[n + i])
        elif abs(m) == 3:
            lim = pr.position_limits[i][1] if m > 0 else pr.position_limits[i][0]
            eq += [(X[b, i] - lim) / xs[i], X[b, n + i] / xs[n + i]]
    gi, lo, hi = [], [], []
    for b in range(1, par.E + 2):
        if pr.velocity_limits is not None:
            gi += list(X[b, n:] / np.asarray(pr.velocity_limits))
            lo += [-1.0] * n
            hi += [1.0] * n
        if pr.position_limits is not None:
            rng = np.asarray(pr.position_limits, float)
            span = rng[:, 1] - rng[:, 0]
            gi += list(X[b, :n] / span)
            lo += list(rng[:, 0] / span)
            hi += list(rng[:, 1] / span)
    for i, a, c in par.arcs():
        b0, b1 = (0 if a < 0 else pos_of[a] + 1), (par.E + 1 if c >= par.E else pos_of[c] + 1)
        for b, p in ((b0, min(b0, par.E)), (b1, b1 - 1)):
            gi.append(flow.torque(X[b], P[p, :n], P[p, n:])[0][i] / pr.limits[i])
            lo.append(-1.0)
            hi.append(1.0)
    return prob, z, eq, gi, lo, hi


@pytest.mark.parametrize("case", ["velocity", "position", "lower position"])
def test_constraint_rows_by_hand_and_their_jacobians(case, vel2r, closed_form_optimum, pos2r):
    # at a point off the optimum: every row against its definition from the boundary states (the
    # goal over the state scale, each entry condition, the velocity and position rows at every
    # junction, the arc torques at both ends in the arc's own mode), the bounds, and the Jacobians
    # against central differences of the rows themselves
    if case == "velocity":
        (pr, twin), st = vel2r, closed_form_optimum.refined.structure
    else:
        pr, twin, s = pos2r
        st = s.refined.structure
        if case == "lower position":  # the mirrored schedule: the elbow's arc on its lower limit
            st = ArcStructure(-st.modes, st.durations, True)
            assert np.any(st.modes == -3)
    prob, z, want_eq, want_gi, lo, hi = _rows_by_hand(pr, twin, st)
    eq, Je, gi, Ji = prob.evaluate(z)
    np.testing.assert_allclose(eq, want_eq, rtol=0, atol=1e-13)
    np.testing.assert_allclose(gi, want_gi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(prob.lo, lo, rtol=0, atol=1e-15)
    np.testing.assert_allclose(prob.hi, hi, rtol=0, atol=1e-15)
    h = 1e-7
    fd_e = np.column_stack([(prob.evaluate(z + h * u, False)[0] - prob.evaluate(z - h * u, False)[0]) / (2 * h)
                            for u in np.eye(len(z))])
    fd_i = np.column_stack([(prob.evaluate(z + h * u, False)[2] - prob.evaluate(z - h * u, False)[2]) / (2 * h)
                            for u in np.eye(len(z))])
    np.testing.assert_allclose(Je, fd_e, rtol=0, atol=1e-6 * np.max(np.abs(fd_e)))
    np.testing.assert_allclose(Ji, fd_i, rtol=0, atol=1e-6 * np.max(np.abs(fd_i)))


def test_arc_rows_at_both_ends_by_hand(vel2r):
    # joint 1 on +v from t = 0 to event 1, joint 2 on -v from event 0 to T (no fixture solve: cheap)
    pr, twin = vel2r
    st = ArcStructure(np.array([[2, 1], [2, -2], [-1, -2]]), np.array([0.1, 0.15, 0.2]), True)
    prob, z, want_eq, want_gi, lo, hi = _rows_by_hand(pr, twin, st)
    eq, _, gi, _ = prob.evaluate(z)
    np.testing.assert_allclose(eq, want_eq, rtol=0, atol=1e-13)
    np.testing.assert_allclose(gi, want_gi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(prob.lo, lo, rtol=0, atol=1e-15)


def test_coinciding_instants_are_a_phase_of_zero_length(vel2r, closed_form_optimum):
    # two events at one instant: the phase between them has zero length and the states on either
    # side are the same, so the rows equal those of the structure without it
    pr, twin = vel2r
    st = closed_form_optimum.refined.structure
    prob, par, z, xs = _arc_problem(pr, twin, st)
    z = z.copy()
    z[3] = z[2]  # the fourth event moved onto the third (a zero-length phase after the second)
    order, d, modes = par.layout(z)
    assert np.min(d) == 0.0
    eq = prob.evaluate(z, False)[0]
    # the end state integrated phase by phase over the phases of nonzero length only
    from pipeline.optimal.arcs import phase_params

    flow, P, x = PinocchioFlow(twin), phase_params(modes, pr.limits), np.asarray(pr.x0, float)
    for p in np.nonzero(d > 0)[0]:
        x = flow.mixed_phase(x, P[p, :2], P[p, 2:], d[p], 8)
    np.testing.assert_allclose(eq[:4], (x - pr.xf) / xs, rtol=0, atol=1e-13)


def test_arc_from_the_start_and_to_the_end_by_hand():
    # joint 0 starts on its +v limit (a moving start) and leaves it at event 0; joint 1 enters -v at
    # event 1 and stays to T: the arcs are (0, -1 (t = 0), 0) and (1, 1, E = 2)
    st = ArcStructure(np.array([[2, 1], [-1, 1], [-1, -2]]), np.array([0.1, 0.2, 0.3]), True)
    par, _ = ModeTimes.of_modes(st)
    assert par.arcs() == [(0, -1, 0), (1, 1, 2)]


def test_out_of_wall_time_stops_with_the_failure_never_a_cut_iterate(vel2r, closed_form_optimum):
    # a zero guard has passed at SLSQP's first evaluation: the refinement raises (util.wall), it
    # does not hand back the guess or a partial iterate as a failed refinement a caller could replace
    pr, twin = vel2r
    st = closed_form_optimum.refined.structure
    c = pr.config.optimal
    xs = DirectOCP.state_scale(pr.x0, pr.xf, time_estimate(pr.robot, pr.x0, pr.xf, pr.limits))
    with pytest.raises(OutOfWallTime, match=r"junction instants\): out of wall time \(optimal.max_wall_time = 0 s\)"):
        refine_arc_times(PinocchioFlow(twin), pr.x0, pr.xf, pr.limits, pr.velocity_limits, None, st,
                         steps=c.refine_steps, tol=c.refine_tol, max_step=c.refine_max_step, x_scale=xs,
                         max_wall_time=0.0)


# A damped spatial 3-joint chain (z, y, y axes, offsets): two given joints and one on an arc
# exercise the off-diagonal mass matrix and the damping in every mixed-mode formula
DAMPED = {"name": "damped_3r", "gravity": [0.0, 0.0, -9.81], "ee": [0.3, 0.0, 0.0], "links": [
    {"type": "revolute", "axis": "z", "mass": 2.0, "com": [0.0, 0.0, 0.1], "inertia": [0.02, 0.02, 0.01],
     "damping": 0.7},
    {"type": "revolute", "axis": "y", "origin": [0.0, 0.1, 0.2], "mass": 1.5, "com": [0.2, 0.0, 0.0],
     "inertia": [0.01, 0.03, 0.03], "damping": 0.3},
    {"type": "revolute", "axis": "y", "origin": [0.4, 0.0, 0.0], "mass": 1.0, "com": [0.15, 0.02, 0.0],
     "inertia": [0.005, 0.01, 0.01], "damping": 0.2}]}


@pytest.mark.parametrize("given", [[1, 1, 0], [1, 0, 1], [0, 1, 1], [0, 0, 0], [1, 1, 1]])
def test_mixed_modes_of_a_damped_chain_against_its_casadi_model(given):
    # the chain's CasADi model (its own RNEA transcription plus damping, optimal.arcs.mixed_dynamics)
    # against the numeric Pinocchio flow: accelerations and torques to 1e-11, the torque's state
    # derivative and the phase map's derivatives against central differences; with every torque
    # given, the torque rows are the given torques (zero derivative) and the map is the ABA one
    from pipeline.robots.chain import ChainRobot

    robot = ChainRobot.from_spec(DAMPED)
    flow, f = PinocchioFlow(robot), mixed_dynamics(robot)
    s = np.array(given, float)
    rng = np.random.default_rng(7)
    x, u = rng.normal(size=6), rng.normal(size=3) * 10
    ref = np.array(f(x, np.r_[u * s, s])).ravel()
    np.testing.assert_allclose(flow._accel(x[:3], x[3:], u, s)[0], ref[3:6], rtol=0, atol=1e-11)
    Q, dQ = flow.torque(x, u, s)
    np.testing.assert_allclose(Q, ref[6:], rtol=0, atol=1e-11)
    e = 1e-6
    fd = np.column_stack([(flow.torque(x + e * k, u, s)[0] - flow.torque(x - e * k, u, s)[0]) / (2 * e)
                          for k in np.eye(6)])
    np.testing.assert_allclose(dQ, fd, rtol=0, atol=1e-6 * max(np.max(np.abs(fd)), 1.0))
    X, Phi, sv = flow.phases_sensitivity(x[None], u[None], [0.04], 6, given=s[None])
    np.testing.assert_allclose(X[0], flow.mixed_phase(x, u, s, 0.04, 6), rtol=1e-14, atol=1e-14)  # rounding
    fd = np.column_stack([(flow.mixed_phase(x + e * k, u, s, 0.04, 6) - flow.mixed_phase(x - e * k, u, s, 0.04, 6))
                          / (2 * e) for k in np.eye(6)])
    np.testing.assert_allclose(Phi[0], fd, rtol=0, atol=1e-7 * np.max(np.abs(fd)))
    if s.all():
        np.testing.assert_allclose(Q, u, rtol=1e-13, atol=0)  # the inverse dynamics of the ABA acceleration
        np.testing.assert_allclose(dQ, 0.0, atol=1e-12)
        np.testing.assert_array_equal(flow.mixed_phase(x, u, s, 0.04, 6), flow.phase(x, u, 0.04, 6))


def test_an_extra_pulse_is_not_square_and_never_beats_the_optimum(vel2r, closed_form_optimum):
    # two extra events (a 1 ms pulse of the opposite torque in joint 1's first phase): 8 unknowns for
    # 6 conditions, so not square. SLSQP drives the pulse towards zero length, the bound of its two
    # ordered instants; where it stops depends on its path (measured: at 0.18 ms with the KKT
    # residual 0.26, reported as no success; or at ~1e-7 s, T 5e-9 s above the optimum, KKT 3e-8).
    # Either way the schedule is feasible and never shorter than the optimum
    pr, twin = vel2r
    st = closed_form_optimum.refined.structure
    modes = [st.modes[0].copy(), st.modes[0].copy(), st.modes[0].copy()] + [m.copy() for m in st.modes[1:]]
    modes[1][0] = -modes[1][0]
    d0 = st.durations[0]
    guess = ArcStructure(np.array(modes), np.r_[0.4 * d0, 1e-3, 0.6 * d0 - 1e-3, st.durations[1:]], True)
    rf = _refine_twin(pr, twin, guess)
    T_opt = closed_form_optimum.refined.T
    assert not rf.square
    assert rf.residual < 1e-12  # the goal and the entries hold: a feasible schedule
    assert T_opt - 1e-12 <= rf.T <= T_opt + 1e-3
    assert rf.success == (rf.kkt_residual < 1e-6)
    if rf.success:
        assert rf.T <= T_opt + 1e-8


def test_a_structure_that_cannot_reach_the_goal_is_not_a_success(vel2r, closed_form_optimum):
    # joint 1 never brakes: no durations reach the goal, whatever the solver's KKT fit says
    pr, twin = vel2r
    st = closed_form_optimum.refined.structure
    modes = st.modes.copy()
    modes[:, 0] = modes[0, 0]
    rf = _refine_twin(pr, twin, ArcStructure(modes, st.durations, True))
    assert not rf.success and rf.residual > 1e-3


def test_infinite_ranges_have_no_rows():
    # a continuous joint (an infinite range) and one bounded on one side get no position rows; a
    # finite one gets one per junction
    from pipeline.optimal.arc_times import ArcProblem

    st = ArcStructure(np.array([[1, 1], [-1, 1], [-1, -1]]), np.array([0.1, 0.1, 0.1]), True)
    par, _ = ModeTimes.of_modes(st)
    twin = pinocchio_equivalent(build_robot("planar_2r", {"m1": 1.0, "m2": 1.0, "l1": 1.0, "l2": 1.0}))
    task = MotionTask.of(np.zeros(4), np.zeros(4), [10.0, 10.0], np.ones(4), None, [[-np.inf, np.inf], [-1.0, 3.0]])
    prob = ArcProblem(PinocchioFlow(twin), par, task, [4, 4, 4])
    assert prob.ranged == [1]
    np.testing.assert_allclose(prob.lo, [-0.25] * 3)
    np.testing.assert_allclose(prob.hi, [0.75] * 3)
    task = MotionTask.of(np.zeros(4), np.zeros(4), [10.0, 10.0], np.ones(4), None, [[-1.0, 3.0], [-np.inf, 3.0]])
    prob = ArcProblem(PinocchioFlow(twin), par, task, [4, 4, 4])
    assert prob.ranged == [0]


def test_steps_by_position_by_hand():
    # phases with 8, 16, 32 steps; both joints change at the second boundary: the layout has the
    # zero-length phase between those two events, counted as the phase it starts in
    from pipeline.optimal.arc_times import _steps_by_position

    st = ArcStructure(np.array([[1, 1], [-1, 1], [1, -1]]), np.array([0.1, 0.2, 0.3]), True)
    assert _steps_by_position(st, [8, 16, 32]) == [8, 16, 32, 32]
