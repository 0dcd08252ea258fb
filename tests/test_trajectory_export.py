"""joint_trajectory.json (pipeline.report.joint_trajectory): the plan in the layout of ROS
trajectory_msgs/JointTrajectory, written beside plan.csv from the same rows.

References: the message definitions (trajectory_msgs/JointTrajectory, JointTrajectoryPoint,
builtin_interfaces/Duration {int32 sec, uint32 nanosec}); plan.csv read back with the csv module
(its values are ``repr`` of floats, so a JSON float parsed back must equal the CSV float exactly);
exercise 6's plan is bang-bang with |Q| = 120 N m (the problem's limit), so its torque steps by
240 N m at each switch.
"""

from __future__ import annotations

import csv
import json

import pytest

import pipeline
from pipeline.report.joint_trajectory import duration, joint_trajectory
from pipeline.report.plan_table import plan_rows

POINT_KEYS = {"positions", "velocities", "accelerations", "effort", "time_from_start"}


@pytest.fixture(scope="module")
def ex06_written(tmp_path_factory):
    result = pipeline.run("exercise_06", stages=["optimal"])
    folder = pipeline.write(result, tmp_path_factory.mktemp("out"))
    rows = list(csv.reader((folder / "plan.csv").open()))
    message = json.loads((folder / "joint_trajectory.json").read_text())
    return result, rows, message


def test_layout_is_the_joint_trajectory_message(ex06_written):
    result, rows, message = ex06_written
    assert set(message) == {"header", "joint_names", "points"}
    assert message["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
    # joint names: the model's, as in plan.csv's header (q_<joint> ...)
    assert message["joint_names"] == ["theta"] == [h[2:] for h in rows[0] if h.startswith("q_")]
    for p in message["points"]:
        assert set(p) == POINT_KEYS
        assert all(len(p[k]) == 1 for k in POINT_KEYS - {"time_from_start"})
        d = p["time_from_start"]
        assert set(d) == {"sec", "nanosec"} and isinstance(d["sec"], int) and isinstance(d["nanosec"], int)
        assert 0 <= d["nanosec"] < 1_000_000_000


def test_points_are_plan_csv_one_per_instant_times_to_the_nanosecond(ex06_written):
    _, rows, message = ex06_written
    data = [[float(v) for v in r] for r in rows[1:]]
    last_of_instant = {}  # plan.csv: a switch instant twice, left limit then right limit
    for r in data:
        last_of_instant[r[0]] = r
    points = message["points"]
    assert len(points) == len(last_of_instant)
    ns = [p["time_from_start"]["sec"] * 10**9 + p["time_from_start"]["nanosec"] for p in points]
    assert all(b > a for a, b in zip(ns, ns[1:]))  # strictly increasing, as the message requires
    for p, (t, r) in zip(points, sorted(last_of_instant.items())):
        assert abs(p["time_from_start"]["sec"] + p["time_from_start"]["nanosec"] * 1e-9 - t) <= 0.5e-9 + 1e-15 * t
        # exactly the digits plan.csv wrote (both are repr of the same float)
        assert [*p["positions"], *p["velocities"], *p["accelerations"], *p["effort"]] == r[1:]


def test_a_switch_instant_keeps_the_torque_that_holds_after_it(ex06_written):
    result, _, message = ex06_written
    points = message["points"]
    t = [p["time_from_start"]["sec"] + p["time_from_start"]["nanosec"] * 1e-9 for p in points]
    (switches,) = result.plan.switch_times
    assert switches
    for ts in switches:
        k = min(range(len(t)), key=lambda i: abs(t[i] - ts))
        assert abs(t[k] - ts) <= 0.5e-9
        # bang-bang at |Q| = 120 N m: the switch point carries the new torque, held until the
        # next point, and differs from the previous point's by 2 x 120 N m
        assert points[k]["effort"] == points[k + 1]["effort"]
        assert abs(points[k]["effort"][0] - points[k - 1]["effort"][0]) == pytest.approx(240.0, rel=1e-12)


def test_duration_rounds_to_the_nanosecond_and_carries_into_seconds():
    # hand values: 1.5 s = 1 s + 5e8 ns; 2.9999999999 s rounds up to 3 s exactly; 0.1 s = 1e8 ns
    assert duration(1.5) == {"sec": 1, "nanosec": 500_000_000}
    assert duration(2.9999999999) == {"sec": 3, "nanosec": 0}
    assert duration(0.1) == {"sec": 0, "nanosec": 100_000_000}
    assert duration(0.0) == {"sec": 0, "nanosec": 0}


def test_rows_of_one_nanosecond_collapse_to_the_later_and_a_wrong_header_is_refused():
    header = ["t", "q_a", "qd_a", "qdd_a", "tau_a"]
    rows = [[0.0, 0, 0, 1, 5], [0.1, 1, 2, 1, 5], [0.1, 1, 2, -1, -5], [0.1 + 2e-10, 1, 2, -1, -6], [0.2, 3, 4, -1, -5]]
    msg = joint_trajectory(header, rows, ["a"])
    assert [p["effort"] for p in msg["points"]] == [[5.0], [-6.0], [-5.0]]  # 0.1 and 0.1 + 0.2 ns: one instant
    assert [p["time_from_start"]["nanosec"] for p in msg["points"]] == [0, 100_000_000, 200_000_000]
    with pytest.raises(ValueError, match="does not match the joints"):
        joint_trajectory(header, rows, ["b"])
    with pytest.raises(ValueError, match="times decrease"):
        joint_trajectory(header, [rows[1], rows[0]], ["a"])


def test_urdf_joint_names_name_the_points():
    doc = {"title": "UR5 cubic", "source": "test",
           "robot": {"model": "urdf", "urdf": "example-robot-data:ur_description/urdf/ur5_robot.urdf",
                     "params": {"ee_frame": "tool0"}},
           "task": {"start": {"q": [0, -1.57, 0, -1.57, 0, 0]}, "goal": {"q": [1.2, -1.0, 1.0, -1.2, 1.0, 0.8]}},
           "stages": {"reference": {"kind": "cubic", "duration": 0.5}}}
    result = pipeline.run(doc, stages=["reference"])
    header, rows = plan_rows(result.plan, result.problem.robot.joint_names, 100.0)
    msg = joint_trajectory(header, rows, result.problem.robot.joint_names)
    # the revolute joints of ur5_robot.urdf (example-robot-data), in chain order
    assert msg["joint_names"] == ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                                  "wrist_2_joint", "wrist_3_joint"]
    assert len(msg["points"]) == 51  # 0.5 s at 100 Hz, both ends: a cubic has no interior break
    assert msg["points"][-1]["positions"] == pytest.approx([1.2, -1.0, 1.0, -1.2, 1.0, 0.8], rel=0, abs=1e-12)
