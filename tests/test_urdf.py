"""URDF robots as they come (example-robot-data's UR5 and Panda), checked against Pinocchio
itself and against the URDF text, plus the plan table for a robot or simulator."""

from __future__ import annotations

import csv
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from pipeline.robots.chain import ChainRobot
from pipeline.robots.urdf_source import resolve_urdf

UR5 = "example-robot-data:ur_description/urdf/ur5_robot.urdf"
PANDA = "example-robot-data:panda_description/urdf/panda.urdf"
FINGERS = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}


@pytest.fixture(scope="module")
def ur5():
    return ChainRobot.from_urdf(UR5, {"ee_frame": "tool0"})


def test_casadi_dynamics_match_pinocchio_at_random_states(ur5):
    # reference: Pinocchio's crba / rnea / aba on a model built independently from the same file
    model = pin.buildModelFromUrdf(str(resolve_urdf(UR5)))
    data = model.createData()
    rng = np.random.default_rng(7)
    for _ in range(5):
        q, qd, qdd, tau = (rng.uniform(-2, 2, 6) for _ in range(4))
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(np.array(ur5.fn.D(q)), M, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(np.array(ur5.fn.id(q, qd, qdd)).ravel(), pin.rnea(model, data, q, qd, qdd),
                                   rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(np.array(ur5.fn.fd(q, qd, tau)).ravel(), pin.aba(model, data, q, qd, tau),
                                   rtol=1e-9, atol=1e-8)


@pytest.mark.parametrize("spec, locked", [(UR5, None), (PANDA, FINGERS)])
def test_limits_are_the_urdf_files_own(spec, locked):
    robot = ChainRobot.from_urdf(spec, {}, locked_joints=locked)
    # reference: the <limit> elements read from the file's XML text
    root = ET.parse(resolve_urdf(spec)).getroot()
    limits = {j.get("name"): j.find("limit").attrib for j in root.iter("joint")
              if j.get("type") in ("revolute", "prismatic")}
    for i, name in enumerate(robot.joint_names):
        lim = limits[name]
        assert robot.urdf_limits["torque"][i] == pytest.approx(float(lim["effort"]), rel=0, abs=0)
        assert robot.urdf_limits["velocity"][i] == pytest.approx(float(lim["velocity"]), rel=0, abs=0)
        assert robot.urdf_limits["lower"][i] == pytest.approx(float(lim["lower"]), rel=0, abs=0)
        assert robot.urdf_limits["upper"][i] == pytest.approx(float(lim["upper"]), rel=0, abs=0)


def test_locked_fingers_reduce_the_panda_to_its_arm():
    robot = ChainRobot.from_urdf(PANDA, {}, locked_joints=FINGERS)
    assert robot.nq == 7 and all(n.startswith("panda_joint") for n in robot.joint_names)
    # reference: gravity torques of the full 9-joint model with the fingers at the locked values
    full = pin.buildModelFromUrdf(str(resolve_urdf(PANDA)))
    q = np.array([0.3, -0.5, 0.2, -2.0, 0.1, 1.6, 0.4])
    qf = np.concatenate([q, [0.02, 0.02]])
    G_full = pin.computeGeneralizedGravity(full, full.createData(), qf)
    np.testing.assert_allclose(robot.G(q), G_full[:7], rtol=1e-12, atol=1e-12)
    with pytest.raises(Exception, match="did you mean 'panda_finger_joint1'"):
        ChainRobot.from_urdf(PANDA, {}, locked_joints={"panda_finger_joint_1": 0.0})


def test_payload_adds_the_point_mass_gravity_torque(ur5):
    plant = ur5.with_params(payload=2.0)
    q = np.array([0.4, -1.0, 1.2, -0.7, 0.9, 0.3])
    # reference: a point mass m at the tool frame adds J_p(q)^T (-m g) to G (virtual work)
    data = ur5.model.createData()
    J = pin.computeFrameJacobian(ur5.model, data, q, ur5.ee_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    expected = J.T @ (-2.0 * ur5.gravity)
    np.testing.assert_allclose(plant.G(q) - ur5.G(q), expected, rtol=1e-10, atol=1e-10)


def test_a_urdf_problem_needs_no_torque_limits_and_names_their_source(tmp_path):
    import pipeline

    doc = {"title": "UR5 hold", "source": "test", "robot": {"model": "urdf", "urdf": UR5,
                                                             "params": {"ee_frame": "tool0"}},
           "task": {"start": {"q": [0, -1.57, 0, -1.57, 0, 0]}, "goal": {"q": [0.01, -1.57, 0, -1.57, 0, 0]}},
           "stages": {"analysis": [{"kind": "method_survey"}]}}
    p = pipeline.load(doc)
    np.testing.assert_array_equal(p.limits, [150, 150, 150, 28, 28, 28])  # ur5_robot.urdf <limit effort>
    assert p.limit_sources == ["URDF <limit effort>"] * 6
    doc["robot"]["torque_limits"] = [100] * 6
    assert pipeline.load(doc).limit_sources == ["problem file"] * 6


def test_gravity_free_urdf_is_flagged(tmp_path):
    # a planar 2-link arm in the x-y plane with Pinocchio's gravity along -z: G(q) = 0 for all q
    urdf = tmp_path / "flat.urdf"
    link = ('<link name="{n}"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>'
            '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>')
    joint = ('<joint name="{n}" type="revolute"><parent link="{p}"/><child link="{c}"/><origin xyz="{x} 0 0"/>'
             '<axis xyz="0 0 1"/><limit effort="10" velocity="1" lower="-3" upper="3"/></joint>')
    urdf.write_text('<robot name="flat"><link name="base"/>' + link.format(n="l1") + link.format(n="l2")
                    + joint.format(n="j1", p="base", c="l1", x=0) + joint.format(n="j2", p="l1", c="l2", x=1)
                    + "</robot>")
    robot = ChainRobot.from_urdf(urdf, {})
    assert robot.gravity_free() and "parallel to gravity" in robot.info()["warnings"][0]
    np.testing.assert_allclose(robot.G([0.3, 0.7]), [0, 0], atol=1e-12)
    assert not ChainRobot.from_urdf(urdf, {"gravity": [0, -9.81, 0]}).gravity_free()


def test_plan_csv_has_each_switch_on_both_sides(tmp_path):
    import pipeline

    result = pipeline.run("exercise_08")
    folder = pipeline.write(result, tmp_path)
    rows = list(csv.reader((folder / "plan.csv").open()))
    assert rows[0] == ["t", "q_theta1", "q_theta2", "qd_theta1", "qd_theta2", "qdd_theta1", "qdd_theta2",
                       "tau_theta1", "tau_theta2"]
    data = np.array(rows[1:], float)
    t = data[:, 0]
    assert np.all(np.diff(t) >= 0) and t[0] == 0 and t[-1] == pytest.approx(result.plan.T, abs=0)
    for i, times in enumerate(result.plan.switch_times):
        for ts in times:
            k = np.nonzero(t == ts)[0]
            assert len(k) == 2, ts
            # bang-bang: joint i's torque steps from one limit to the other (|dQ| = 2 x 100 N m)
            assert abs(data[k[1], 7 + i] - data[k[0], 7 + i]) == pytest.approx(200.0, rel=1e-12)
    grid = t[np.isclose(t * 1000, np.round(t * 1000), rtol=0, atol=1e-6)]
    assert len(grid) == int(np.floor(result.plan.T * 1000)) + 1  # 1 kHz rows


def _ur5_cubic(duration=0.5, **robot):
    return {"title": "UR5 cubic", "source": "test",
            "robot": {"model": "urdf", "urdf": UR5, "params": {"ee_frame": "tool0"}, **robot},
            "task": {"start": {"q": [0, -1.57, 0, -1.57, 0, 0]}, "goal": {"q": [1.2, -1.0, 1.0, -1.2, 1.0, 0.8]}},
            "stages": {"reference": {"kind": "cubic", "duration": duration}, "replay": {"plant": "nominal"}}}


def test_velocity_and_position_limits_default_to_the_urdf_and_the_file_overrides_them():
    import pipeline

    p = pipeline.load(_ur5_cubic())
    np.testing.assert_array_equal(p.velocity_limits, [3.15, 3.15, 3.15, 3.2, 3.2, 3.2])  # ur5_robot.urdf
    assert p.velocity_limit_sources == ["URDF <limit velocity>"] * 6
    np.testing.assert_allclose(p.position_limits[2], [-3.14159265359, 3.14159265359], rtol=0, atol=0)
    q = pipeline.load(_ur5_cubic(velocity_limits=[1] * 6, position_limits=[[-1, 2]] * 6))
    assert q.velocity_limit_sources == ["problem file"] * 6 and q.position_limits.tolist() == [[-1, 2]] * 6
    with pytest.raises(pipeline.InputError, match="lower must be below upper"):
        pipeline.load(_ur5_cubic(position_limits=[[1, -1]] * 6))
    with pytest.raises(pipeline.InputError, match=r"robot\.velocity_limits: needs 6 value"):
        pipeline.load(_ur5_cubic(velocity_limits=[1, 2]))


def test_replay_reports_the_time_beyond_the_velocity_limit():
    import pipeline

    T = 0.5
    s = pipeline.run(_ur5_cubic(T)).stages["replay"].summary["time_beyond_velocity_limit_s"]
    # closed form: a rest-to-rest cubic of travel d moves at qd = 6 d (s - s^2) / T, s = t / T, so
    # |qd| > v while s - s^2 > v T / (6 d): for 1 - 4 v T/(6 d) > 0 that lasts T sqrt(1 - 4 v T / (6 d))
    for i, (d, v) in enumerate(zip([1.2, 0.57, 1.0, 0.37, 1.0, 0.8], [3.15, 3.15, 3.15, 3.2, 3.2, 3.2])):
        disc = 1 - 4 * v * T / (6 * d)
        expected = T * np.sqrt(disc) if disc > 0 else 0.0
        assert s[i] == pytest.approx(expected, abs=2 * T / 400), i  # within two of the 400 samples


CONTINUOUS = """<robot name="wheel_arm">
  <link name="base"/>
  <link name="wheel"><inertial><origin xyz="0.3 0.1 0"/><mass value="1.5"/>
    <inertia ixx="0.02" ixy="0.001" ixz="0" iyy="0.03" iyz="0" izz="0.04"/></inertial></link>
  <link name="arm"><inertial><origin xyz="0.4 0 0.1"/><mass value="0.8"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <joint name="spin" type="continuous"><parent link="base"/><child link="wheel"/><axis xyz="0 0 1"/>
    {limit}</joint>
  <joint name="lift" type="revolute"><parent link="wheel"/><child link="arm"/><origin xyz="1 0 0" rpy="0.3 0 0"/>
    <axis xyz="0 1 1"/><limit effort="20" velocity="2" lower="-2" upper="2"/></joint>
</robot>"""


@pytest.mark.parametrize("limit", ['<limit effort="50" velocity="3"/>', ""], ids=["with_limits", "bare"])
def test_a_continuous_joint_is_one_angle_with_the_dynamics_of_pinocchios_unbounded_joint(tmp_path, limit):
    # reference: Pinocchio's own model of the file, where the continuous joint is an unbounded
    # revolute joint (nq = 2: cos th, sin th); at q = (cos th, sin th, q2) its rnea, crba and aba
    # must equal those of the one-angle model at (th, q2), numeric and CasADi paths alike
    urdf = tmp_path / "wheel.urdf"
    urdf.write_text(CONTINUOUS.format(limit=limit))
    reference = pin.buildModelFromUrdf(str(urdf))
    assert (reference.nq, reference.nv) == (3, 2)
    robot = ChainRobot.from_urdf(urdf, {"gravity": [0.0, -9.81, 0.0]})
    reference.gravity.linear = np.array([0.0, -9.81, 0.0])
    data = reference.createData()
    assert robot.nq == 2 and robot.JOINTS == ("revolute", "revolute") and robot.JOINT_NAMES == ("spin", "lift")
    rng = np.random.default_rng(11)
    for _ in range(5):
        q, qd, qdd, tau = rng.uniform(-7, 7, 2), rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
        qc = np.array([np.cos(q[0]), np.sin(q[0]), q[1]])
        ref = pin.rnea(reference, data, qc, qd, qdd)
        np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd), ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.array(robot.fn.id(q, qd, qdd)).ravel(), ref, rtol=1e-10, atol=1e-10)
        M = pin.crba(reference, data, qc)
        np.testing.assert_allclose(robot.D(q), np.triu(M) + np.triu(M, 1).T, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(robot.forward_dynamics(q, qd, tau), pin.aba(reference, data, qc, qd, tau),
                                   rtol=1e-10, atol=1e-10)
    # the angle is unbounded (Pinocchio's "no limit", the largest double); effort and velocity are the file's
    lim = robot.urdf_limits
    assert lim["lower"][0] == -np.finfo(float).max and lim["upper"][0] == np.finfo(float).max
    assert lim["lower"][1] == -2.0 and lim["upper"][1] == 2.0
    want = ([50.0, 20.0], [3.0, 2.0]) if limit else ([0.0, 20.0], [0.0, 2.0])  # 0: "not given"
    np.testing.assert_array_equal(lim["torque"], want[0])
    np.testing.assert_array_equal(lim["velocity"], want[1])


def test_a_problem_moves_a_continuous_joint_past_a_full_turn(tmp_path):
    # the task's angle is the joint's own coordinate, beyond 2 pi too; a continuous joint can be locked
    import pipeline

    urdf = tmp_path / "wheel.urdf"
    urdf.write_text(CONTINUOUS.format(limit='<limit effort="50" velocity="3"/>'))
    doc = {"title": "spin", "source": "test", "robot": {"model": "urdf", "urdf": str(urdf)},
           "task": {"start": {"q": [0, 0]}, "goal": {"q": ["400 deg", 0.5]}},
           "stages": {"analysis": [{"kind": "method_survey"}]}}
    p = pipeline.load(doc)
    np.testing.assert_allclose(p.qf, [400 * np.pi / 180, 0.5], rtol=1e-15)
    assert p.position_limits is None  # no URDF limits for the continuous joint: none are taken from it
    locked = ChainRobot.from_urdf(urdf, locked_joints={"spin": 0.7})
    assert locked.JOINT_NAMES == ("lift",)
    full = ChainRobot.from_urdf(urdf)
    # locking at 0.7 rad: the remaining joint's gravity torque is the full model's at (0.7, q2)
    np.testing.assert_allclose(locked.G([0.4]), full.G([0.7, 0.4])[1:], rtol=1e-12, atol=1e-12)


def test_a_left_over_undeclared_xacro_prefix_is_read_as_urdfdom_reads_it(tmp_path):
    # urdfdom ignores unknown elements and does not process namespaces; the same file without the
    # <gazebo> block is the reference
    with_block, without = tmp_path / "a.urdf", tmp_path / "b.urdf"
    text = CONTINUOUS.format(limit='<limit effort="50" velocity="3"/>')
    with_block.write_text(text.replace("</robot>", "<gazebo><xacro:thing value='1'/></gazebo></robot>"))
    without.write_text(text)
    a, b = ChainRobot.from_urdf(with_block), ChainRobot.from_urdf(without)
    q = np.array([7.0, -0.3])
    np.testing.assert_array_equal(a.D(q), b.D(q))
    np.testing.assert_array_equal(a.G(q), b.G(q))
