"""MuJoCo as a second plant (pipeline.sim.mujoco_plant): the MjModel written from a robot's
pinocchio.Model against Pinocchio's ABA, MuJoCo's own URDF importer, the refusal of textbook
models, and the fixed-step simulator against closed forms, its own convergence and the
pipeline's CVODES / DOP853 paths."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

import pipeline
from pipeline.control.laws import TrackingController
from pipeline.control.settings import Gains, Law, Sampling
from pipeline.robots.chain import ChainRobot
from pipeline.robots.textbook import Pendulum
from pipeline.robots.urdf_source import resolve_urdf
from pipeline.sim.digital import SampledController, sample_breaks, simulate_sampled
from pipeline.sim.mujoco_plant import (
    MujocoSettings,
    build_mujoco_plant,
    forward_dynamics_agreement,
    mjcf_from_pinocchio,
    refusal,
    simulate_mujoco,
    steps_per_interval,
)
from pipeline.sim.runs import run_law
from pipeline.sim.scipy_backend import OpenLoop, simulate
from pipeline.sim.settings import Integration
from pipeline.sim.trajectory import TorqueSchedule, from_dense, sample_times
from pipeline.spec.faults import ModelError, SolverError

FD_RTOL = 1e-6  # the bound; measured ~1e-14 (both sides exact up to rounding)

# A spatial chain with every case the MJCF writer handles: an unaligned revolute axis, a
# prismatic joint, rotated joint frames, a full (non-diagonal) inertia, a point-mass link (zero
# rotational inertia, which MuJoCo's compiler refuses: the exact value is written after compiling),
# viscous damping, gravity off the frame axes.
CHAIN = {
    "name": "mixed4",
    "gravity": [0.3, -9.81, 1.0],
    "ee": [0.4, 0.0, 0.1],
    "links": [
        {"type": "revolute", "axis": "z", "mass": 1.3, "com": [0.4, 0.1, 0.05], "inertia": [0.1, 0.2, 0.3],
         "damping": 0.5},
        {"type": "prismatic", "axis": [1, 1, 0.3], "origin": [1, 0.2, 0.1], "rpy": [0.3, -0.2, 0.5],
         "mass": 0.7, "com": [0.1, 0.2, 0.3], "inertia": [[0.05, 0.01, 0], [0.01, 0.06, 0.002], [0, 0.002, 0.07]]},
        {"type": "revolute", "axis": [0.2, -0.5, 1], "origin": [0.3, 0, 0.2], "mass": 0.5, "com": [0.3, 0, 0],
         "damping": 0.2},  # a point mass: inertia 0
        {"type": "revolute", "axis": "-y", "origin": [0.5, 0, 0], "mass": 0.4, "com": [0.25, 0, 0], "inertia": 0.003},
    ],
}


@pytest.fixture(scope="module", params=["ur5_pick_place", "panda_pick_place"])
def arm(request):
    return pipeline.load(request.param)


@pytest.fixture(scope="module")
def ur5():
    """The shipped UR5 problem and its time-optimal plan (the optimal stage only)."""
    problem = pipeline.load("ur5_pick_place")
    return problem, pipeline.run(problem, stages=["optimal"]).plan


# ---- the model --------------------------------------------------------------------------------
def test_forward_dynamics_matches_pinocchio_aba(arm):
    # reference: pin.aba (Featherstone's articulated-body algorithm) on the same parameters;
    # MuJoCo factorises its CRB mass matrix instead: two algorithms, one model
    assert forward_dynamics_agreement(arm.robot, states=40, seed=1) < FD_RTOL


def test_perturbed_plant_matches_aba_of_the_perturbed_model(arm):
    # reference: pin.aba of the plant (payload at the end-effector frame, from the problem file)
    plant = arm.plant
    assert plant.params["payload"] > 0
    assert forward_dynamics_agreement(plant, states=40, seed=2) < FD_RTOL
    # ... and the payload reached MuJoCo: its plant differs from its nominal model by far more
    q = np.asarray(arm.q0, float) + 0.3
    qd, Q = np.full(plant.nq, 0.5), np.zeros(plant.nq)
    nominal, perturbed = (build_mujoco_plant(r).forward_dynamics(q, qd, Q) for r in (arm.robot, plant))
    assert np.max(np.abs(perturbed - nominal)) > 1e-3 * np.max(np.abs(nominal))


def test_mass_scale_and_gravity_change_the_mujoco_model():
    # reference: pin.aba of the same ChainRobot.with_params plants
    ur5 = pipeline.load("ur5_pick_place").robot
    for plant in (ur5.with_params(mass_scale=1.3), ur5.with_params(gravity=[1.0, -2.0, -9.0]), ur5.with_params(m3=4.0)):
        assert forward_dynamics_agreement(plant, states=10, seed=3) < FD_RTOL
    m = build_mujoco_plant(ur5.with_params(gravity=[1.0, -2.0, -9.0])).model
    np.testing.assert_allclose(m.opt.gravity, [1.0, -2.0, -9.0], rtol=0, atol=1e-15)


def test_yaml_chain_with_point_mass_prismatic_and_damping_matches_aba():
    # reference: ChainRobot.forward_dynamics = pin.aba(q, qd, Q - damping qd); MuJoCo's damping
    # is its passive force -c qd
    robot = ChainRobot.from_spec(CHAIN)
    assert forward_dynamics_agreement(robot, states=40, seed=4) < FD_RTOL
    m = build_mujoco_plant(robot).model
    np.testing.assert_array_equal(m.body_inertia[3], [0.0, 0.0, 0.0])  # the exact zero, not the compile floor
    np.testing.assert_allclose(m.dof_damping, [0.5, 0.0, 0.2, 0.0], rtol=0, atol=0)
    assert list(m.jnt_type) == [mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE,
                                mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_HINGE]


def test_mjcf_has_no_geometry_no_contacts_and_the_robot_joint_order(arm):
    text = mjcf_from_pinocchio(arm.robot.model)
    root = ET.fromstring(text)
    assert root.find("option/flag").get("contact") == "disable"
    assert root.findall(".//geom") == [] and root.findall(".//mesh") == []
    plant = build_mujoco_plant(arm.robot)
    names = [plant.model.joint(int(j)).name for j in range(plant.model.njnt)]
    assert names == list(arm.robot.joint_names)  # the Panda's fingers are locked: 7 joints
    np.testing.assert_array_equal(plant.qpos, np.arange(arm.robot.nq))


def test_mujoco_urdf_importer_reads_the_parameters_pinocchio_reads():
    # reference: MuJoCo's own URDF parser (visual/collision elements stripped, limits off) on the
    # file the problem names: an independent reading of the inertial data, compared by forward
    # dynamics against pin.aba of Pinocchio's reading
    robot = pipeline.load("ur5_pick_place").robot
    root = ET.parse(resolve_urdf("example-robot-data:ur_description/urdf/ur5_robot.urdf")).getroot()
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    m = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    m.jnt_limited[:] = 0
    assert [m.joint(j).name for j in range(m.njnt)] == list(robot.joint_names)
    np.testing.assert_allclose(m.body_mass[1:], [robot.model.inertias[i].mass for i in range(1, 7)], rtol=1e-15)
    rng, d = np.random.default_rng(5), mujoco.MjData(m)
    for _ in range(10):
        q, qd, Q = rng.uniform(-np.pi, np.pi, 6), rng.normal(size=6), rng.uniform(-20, 20, 6)
        d.qpos[:], d.qvel[:], d.qfrc_applied[:] = q, qd, Q
        mujoco.mj_forward(m, d)
        ref = robot.forward_dynamics(q, qd, Q)
        np.testing.assert_allclose(d.qacc, ref, rtol=0, atol=FD_RTOL * np.max(np.abs(ref)))


def test_textbook_model_is_refused_with_a_clear_message():
    pendulum = Pendulum(dict(m=1.0, l=1.0))
    expected = "engine mujoco needs a URDF or chain robot; 'pendulum' is a closed-form textbook model"
    assert refusal(pendulum).startswith(expected)
    assert refusal(ChainRobot.from_spec(CHAIN)) is None
    with pytest.raises(ModelError, match="engine mujoco needs a URDF or chain robot; 'pendulum' is a closed-form"):
        build_mujoco_plant(pendulum)
    schedule = OpenLoop(TorqueSchedule(np.array([0.0, 1.0]), np.zeros((1, 1))))
    with pytest.raises(ModelError, match="closed-form textbook model"):
        simulate_mujoco(pendulum, np.zeros(2), np.array([0.0, 1.0]), schedule)


@pytest.mark.parametrize("bad, key", [({"max_step": 0.0}, "max_step"), ({"max_step": math.inf}, "max_step"),
                                      ({"integrator": "rk4"}, "integrator"), ({"hold": "end"}, "hold")])
def test_settings_reject_bad_values(bad, key):
    with pytest.raises(ValueError, match=f"MujocoSettings.{key}"):
        MujocoSettings(**bad)


# ---- stepping ---------------------------------------------------------------------------------
def _slider(mass=2.0):
    """One prismatic joint along x, no gravity: m x'' = F, a double integrator."""
    return ChainRobot.from_spec({"links": [{"type": "prismatic", "axis": "x", "mass": mass}], "gravity": [0, 0, 0]})


def test_steps_land_on_breaks_so_a_bang_bang_force_is_integrated_exactly():
    # reference: the closed form of m x'' = F with F = +F0 on [0, t1), -F0 on [t1, T]: constant
    # acceleration on each piece, which RK4 integrates exactly when no step straddles t1. With
    # max_step far above the piece lengths a single straddling step would miss x(T) by ~F0/m h^2.
    m, F0, t1, T = 2.0, 3.0, 0.3141592653589793, 0.7182818284590452
    breaks = np.array([0.0, t1, T])
    sched = TorqueSchedule(breaks, np.array([[F0], [-F0]]))
    tr = simulate_mujoco(_slider(m), np.zeros(2), breaks, OpenLoop(sched), MujocoSettings(max_step=0.05), samples=20)
    a = F0 / m
    v1, x1 = a * t1, 0.5 * a * t1**2
    xT, vT = x1 + v1 * (T - t1) - 0.5 * a * (T - t1) ** 2, v1 - a * (T - t1)
    np.testing.assert_allclose(tr.final()[0], [xT], rtol=0, atol=1e-14)
    np.testing.assert_allclose(tr.final()[1], [vT], rtol=0, atol=1e-14)
    # the samples are the pipeline's: sample_times of the breaks, each break twice, Q and qdd one-sided
    np.testing.assert_array_equal(tr.t, np.concatenate(sample_times(breaks, 20)))
    k = int(np.flatnonzero(tr.t == t1)[0])
    np.testing.assert_array_equal(tr.Q[k:k + 2, 0], [F0, -F0])
    np.testing.assert_allclose(tr.qdd[k:k + 2, 0], [a, -a], rtol=1e-14)
    # the dense evaluator between samples: the same closed form
    t = 0.5
    q, qd, qdd = tr.at(t)
    np.testing.assert_allclose([q[0], qd[0], qdd[0]], [x1 + v1 * (t - t1) - 0.5 * a * (t - t1) ** 2, v1 - a * (t - t1), -a],
                               rtol=0, atol=1e-14)
    np.testing.assert_allclose(tr.torque_at(t, 1), [-F0], rtol=0, atol=0)


def test_steps_per_interval_covers_the_interval_with_steps_no_longer_than_the_bound():
    for length, h in ((1.0, 0.3), (0.6, 0.2), (1e-5, 1e-4), (0.2370810288140842, 1e-4)):
        n = steps_per_interval(length, h)
        assert length / n <= h * (1 + 1e-9) and (n == 1 or length / (n - 1) > h)


class _PID:
    """Q = -kP (q - q_s) - kD qd - kI z,  z' = q - q_s: a regulator with an integral state."""

    def __init__(self, robot, q_s):
        self.robot, self.q_s, self.n_aux = robot, np.asarray(q_s, float), robot.nq
        self.kP, self.kD, self.kI = 60.0, 8.0, 20.0

    def __call__(self, t, q, qd, z, piece):
        e = q - self.q_s
        return -self.kP * e - self.kD * qd - self.kI * np.asarray(z) + self.robot.G(self.q_s), e


def _order(errors, hs):
    return [math.log(e0 / e1) / math.log(h0 / h1) for e0, e1, h0, h1 in zip(errors, errors[1:], hs, hs[1:])]


@pytest.mark.parametrize("hold, order", [("midpoint", 2.0), ("start", 1.0)])
def test_feedback_law_converges_at_the_order_of_its_hold(hold, order):
    # reference: scipy DOP853 at rtol 1e-12 with the law evaluated continuously
    # (pipeline.sim.scipy_backend.simulate); the held torque is exact to O(h^2) at the midpoint,
    # O(h) at the step start, and RK4's own O(h^4) is far below both
    robot = ChainRobot.from_spec(CHAIN)
    ctrl, x0 = _PID(robot, [0.4, 0.1, -0.3, 0.2]), np.zeros(8)
    breaks = np.array([0.0, 0.5])
    ref = simulate(robot, x0, breaks, ctrl, Integration(rtol=1e-12, atol=1e-12, samples=10))
    hs = [1e-3, 5e-4, 2.5e-4]  # the chain's fastest mode needs h < ~2e-3 for RK4 to be stable
    errors = [np.max(np.abs(np.concatenate(simulate_mujoco(robot, x0, breaks, ctrl, MujocoSettings(h, hold=hold),
                                                           samples=10).final()) - np.concatenate(ref.final())))
              for h in hs]
    np.testing.assert_allclose(_order(errors, hs), order, atol=0.3)  # measured 2.24, 2.11 and 1.00, 1.00


def test_computed_torque_with_a_perfect_model_tracks_a_closed_form_motion():
    # reference: q_d(t) = a sin(w t) in closed form; CTC (15.34) with the plant's own model and
    # e(0) = 0 keeps e = 0 exactly in continuous time, so what remains is the midpoint hold's
    # O(h^2) (3e-7 rad measured at h = 4e-4 s, 8e-8 at 2e-4)
    robot = ChainRobot.from_spec(CHAIN)
    amp, w = np.array([0.5, 0.1, -0.4, 0.3]), np.array([3.0, 5.0, 4.0, 6.0])

    def desired(t, piece):
        return amp * np.sin(w * t), amp * w * np.cos(w * t), -amp * w**2 * np.sin(w * t)

    breaks = np.array([0.0, 0.25, 0.5])
    ctrl = TrackingController(Law("ctc", Gains(np.full(4, 400.0), np.full(4, 40.0), np.zeros(4))), robot,
                              from_dense(robot, breaks, desired, 20, "sine"), None)
    tr = simulate_mujoco(robot, np.concatenate(desired(0.0, 0)[:2]), breaks, ctrl, MujocoSettings(4e-4), samples=20)
    np.testing.assert_allclose(tr.q, [desired(t, 0)[0] for t in tr.t], rtol=0, atol=1e-6)
    q, qd, _ = tr.at(0.3109)  # the dense evaluator between samples, the law's torque there
    np.testing.assert_allclose(q, desired(0.3109, 1)[0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(tr.torque_at(0.3109, 1), ctrl(0.3109, q, qd, np.zeros(0), 1)[0], rtol=0, atol=1e-12)


def test_a_diverging_run_stops_with_a_solver_error():
    # RK4 at h = 8e-3 s is outside the stability region of this loop's fastest mode (stable at
    # h <= 1e-3, test above); MuJoCo would reset its state and go on: the simulator stops instead
    robot = ChainRobot.from_spec(CHAIN)
    with pytest.raises(SolverError, match="MuJoCo reports mjWARN_BAD"):
        simulate_mujoco(robot, np.zeros(8), np.array([0.0, 0.5]), _PID(robot, [0.4, 0.1, -0.3, 0.2]),
                        MujocoSettings(8e-3), samples=10)


def test_digital_controller_is_held_exactly_between_its_samples():
    # reference: pipeline.sim.digital.simulate_sampled (fixed DOP853 steps, 8th order) on the same
    # sample breaks: the held torque is constant on each interval, so MuJoCo's RK4 error is all
    # (1 kHz: at 200 Hz this stiff loop is unstable and amplifies any difference)
    robot = ChainRobot.from_spec(CHAIN)
    plan_breaks = np.array([0.0, 0.4])
    breaks, is_sample = sample_breaks(plan_breaks, 1000.0)

    def digital():
        return SampledController(_PID(robot, [0.4, 0.1, -0.3, 0.2]), plan_breaks, breaks, is_sample, Sampling(1000.0))

    ref = simulate_sampled(robot, np.zeros(8), breaks, digital(), samples=40)
    tr = simulate_mujoco(robot, np.zeros(8), breaks, digital(), MujocoSettings(5e-4), samples=40)
    np.testing.assert_array_equal(tr.t, ref.t)
    np.testing.assert_allclose(tr.q, ref.q, rtol=0, atol=1e-9)  # RK4 at h <= 5e-4 s: 4e-12 measured
    np.testing.assert_allclose(tr.Q, ref.Q, rtol=0, atol=1e-6)  # gains x that: 3e-9 measured


# ---- the shipped UR5 plan ---------------------------------------------------------------------
def _final(traj):
    return np.concatenate(traj.final())


def test_ur5_plan_replay_converges_at_fourth_order(ur5):
    # reference: RK4's global error O(h^4) (classical); with 10 output samples the steps halve
    # exactly with max_step, so successive differences of the final state fall ~16x
    problem, plan = ur5
    nominal, breaks = problem.robot.with_params(), plan.trajectory.breaks
    finals = [_final(simulate_mujoco(nominal, problem.x0, breaks, OpenLoop(plan.schedule), MujocoSettings(h), samples=10))
              for h in (1e-3, 5e-4, 2.5e-4)]
    d1, d2 = (np.max(np.abs(a - b)) for a, b in zip(finals, finals[1:]))
    assert 3.5 < math.log2(d1 / d2) < 4.5


def test_ur5_plan_replayed_on_nominal_mujoco_reaches_the_goal_as_our_replay_does(ur5):
    # reference: our replay (the replay stage's call, CVODES at the config's rtol 1e-12) on the
    # nominal plant. Bound: MuJoCo's error at the default step, by Richardson from h and h/2
    # (error(h) ~ 16/15 |x(h) - x(h/2)| <= 2 |x(h) - x(h/2)|), plus CVODES' own error, estimated
    # against a run at rtol 1e-13 (doubled likewise), plus round-off over ~2400 steps (1e-12).
    problem, plan = ur5
    nominal, breaks, sim = problem.robot.with_params(), plan.trajectory.breaks, problem.config.simulate
    ours = run_law(nominal, problem.robot, plan, law="open_loop", x0=problem.x0, sim=sim, label="ours")
    tighter = run_law(nominal, problem.robot, plan, law="open_loop", x0=problem.x0, label="tighter",
                      sim=sim.model_copy(update={"rtol": sim.rtol / 10, "atol": sim.atol / 10}))
    mj = simulate_mujoco(nominal, problem.x0, breaks, OpenLoop(plan.schedule), MujocoSettings(), samples=sim.samples)
    half = simulate_mujoco(nominal, problem.x0, breaks, OpenLoop(plan.schedule), MujocoSettings(5e-5), samples=sim.samples)
    bound = 2 * np.abs(_final(mj) - _final(half)) + 2 * np.abs(_final(ours) - _final(tighter)) + 1e-12
    assert np.all(np.abs(_final(mj) - _final(ours)) <= bound)
    goal = np.concatenate([problem.qf, problem.qdf])
    assert np.all(np.abs(_final(mj) - goal) <= np.abs(_final(ours) - goal) + bound)
    assert np.max(np.abs(_final(mj) - goal)) < 1e-9  # the stated tolerance: rad, rad/s
    np.testing.assert_array_equal(mj.t, ours.t)  # same sample instants: error curves compare row by row


def test_ur5_plan_replayed_on_the_perturbed_plant_agrees_with_our_replay(ur5):
    # reference: our replay on the 2 kg payload plant (CVODES, rtol 1e-12); the payload drives the
    # arm far from the goal (cm), on both engines alike to RK4 accuracy (1e-9 bound, ~1e-11 measured)
    problem, plan = ur5
    sim = problem.config.simulate
    ours = run_law(problem.plant, problem.robot, plan, law="open_loop", x0=problem.x0, sim=sim, label="ours")
    mj = simulate_mujoco(problem.plant, problem.x0, plan.trajectory.breaks, OpenLoop(plan.schedule), samples=sim.samples)
    assert np.max(np.abs(ours.final()[0] - problem.qf)) > 1e-3
    np.testing.assert_allclose(mj.q, ours.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(mj.ee, ours.ee, rtol=0, atol=1e-9)
