"""joint_trajectory.json: the plan in the layout of ROS ``trajectory_msgs/JointTrajectory``.

The same rows as plan.csv (pipeline.report.plan_table.plan_rows: the plan rate plus every switch
instant), as the message a robot stack reads::

    {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
     "joint_names": [...],
     "points": [{"positions": [...], "velocities": [...], "accelerations": [...], "effort": [...],
                 "time_from_start": {"sec": s, "nanosec": ns}}, ...]}

Field names and nesting are the message's (ROS 2: ``builtin_interfaces/Duration`` is
``{sec, nanosec}``), so ``rosidl_runtime_py.set_message_fields`` or a YAML/JSON bridge fills a
JointTrajectory from it with no renaming; nothing else is in the file (an unknown field would be
rejected there). A zero stamp means "start on receipt" to ``joint_trajectory_controller``.
SI units: rad or m, rad/s or m/s, rad/s^2 or m/s^2, N m or N (the plan's joints in order).

Switch instants: plan.csv has two rows there (the left and the right limit), but the points of a
JointTrajectory need strictly increasing ``time_from_start``. One point is kept per instant: the
right side, i.e. the accelerations and effort that hold *from* the switch on (positions and
velocities are continuous, both sides agree). A consumer that holds each point's effort until the
next point then applies exactly the plan's piecewise-constant torque; one that interpolates
linearly between points ramps to the new effort over the sample interval before the switch
(at most 1 / plan_rate). Times are rounded to the nanosecond; should two rows round to the same
nanosecond (a break within 0.5 ns of a grid instant), the later row (the right side) is kept.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

NS_PER_S = 1_000_000_000


def duration(t: float) -> dict[str, int]:
    """``builtin_interfaces/Duration`` of ``t`` seconds (t >= 0), rounded to the nanosecond."""
    sec, nanosec = divmod(int(round(float(t) * NS_PER_S)), NS_PER_S)
    return {"sec": sec, "nanosec": nanosec}


def joint_trajectory(header: Sequence[str], rows: Sequence[Sequence[float]],
                     joint_names: Sequence[str]) -> dict[str, Any]:
    """The JointTrajectory message (as a dict) of plan.csv's ``header`` and ``rows``.

    Parameters
    ----------
    header : list of str      ``t, q_<joint>..., qd_<joint>..., qdd_<joint>..., tau_<joint>...``
    rows : list of list       (M, 1 + 4 n) values in SI units, t non-decreasing, a switch instant
                              twice (left limit, then right limit)
    joint_names : list of str (n,) the model's joint names, the suffixes of the header

    Returns
    -------
    dict with ``header``, ``joint_names`` (n,) and ``points``: one per distinct nanosecond of t,
    the last row of that instant (the right side of a switch), values as Python floats.
    """
    names = list(joint_names)
    n = len(names)
    expected = ["t"] + [f"{p}_{j}" for p in ("q", "qd", "qdd", "tau") for j in names]
    if list(header) != expected:
        raise ValueError(f"plan table header {list(header)} does not match the joints {names}")
    points: list[dict[str, Any]] = []
    last_ns = -1
    for row in rows:
        v = [float(x) for x in row]
        stamp = duration(v[0])
        ns = stamp["sec"] * NS_PER_S + stamp["nanosec"]
        point = {"positions": v[1:1 + n], "velocities": v[1 + n:1 + 2 * n],
                 "accelerations": v[1 + 2 * n:1 + 3 * n], "effort": v[1 + 3 * n:1 + 4 * n],
                 "time_from_start": stamp}
        if ns == last_ns:  # the same instant again: the right side replaces the left
            points[-1] = point
        elif ns < last_ns:
            raise ValueError(f"plan table times decrease at t = {v[0]!r} s")
        else:
            points.append(point)
        last_ns = ns
    return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}, "joint_names": names,
            "points": points}


def dumps(message: dict[str, Any]) -> str:
    """JSON text with one point a line (diffs of committed results stay readable); floats as
    ``repr`` writes them, the same digits as plan.csv."""
    head = {k: v for k, v in message.items() if k != "points"}
    body = ",\n".join(json.dumps(p, separators=(",", ":"), allow_nan=False) for p in message["points"])
    text = json.dumps(head, separators=(", ", ": "))[:-1]
    return f'{text}, "points": [\n{body}\n]}}\n'


def write_joint_trajectory(header: Sequence[str], rows: Sequence[Sequence[float]], joint_names: Sequence[str],
                           path: Path) -> None:
    """Write :func:`joint_trajectory` of plan.csv's rows to ``path`` (joint_trajectory.json)."""
    Path(path).write_text(dumps(joint_trajectory(header, rows, joint_names)), encoding="utf-8")
