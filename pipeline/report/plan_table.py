"""plan.csv: the plan as a table for a robot controller or a simulator.

One row per control instant at a stated rate (default 1 kHz, ``config.report.plan_rate``), plus
two rows at every break of the plan (each switch instant): the left and the right limit, so the
torque steps exactly where the optimum switches. Columns ``t, q_<joint>..., qd_<joint>...,
qdd_<joint>..., tau_<joint>...`` with the model's joint names; SI units (rad or m, s, N m or N).
The same rows go to joint_trajectory.json (pipeline.report.joint_trajectory) for a robot stack.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from pipeline.report.joint_trajectory import write_joint_trajectory
from pipeline.sim.plan import Plan

MAX_ROWS = 2_000_000  # 2e6 rows x 4n columns: a few hundred MB at most; refuse beyond


def plan_rows(plan: Plan, joint_names: Sequence[str], rate: float) -> tuple[list[str], list[list[float]]]:
    """(header, rows) of the plan sampled at ``rate`` Hz with both sides of every break."""
    traj, T = plan.trajectory, plan.T
    count = int(math.floor(T * rate + 1e-9)) + 1
    if count > MAX_ROWS:
        raise ValueError(f"plan.csv would have {count} rows at {rate:g} Hz (> {MAX_ROWS}); lower report.plan_rate")
    breaks = np.asarray(traj.breaks, float)
    grid = np.arange(count) / rate
    pieces = np.minimum(np.searchsorted(breaks, grid, side="right") - 1, len(breaks) - 2)
    points = [(float(t), int(k)) for t, k in zip(grid, pieces) if not np.any(np.isclose(t, breaks[1:-1], rtol=0,
                                                                                        atol=1e-12))]
    for j in range(1, len(breaks) - 1):  # left and right limit at each interior break
        points += [(float(breaks[j]), j - 1), (float(breaks[j]), j)]
    if not np.isclose(grid[-1], T, rtol=0, atol=1e-12):
        points.append((T, len(breaks) - 2))
    points.sort()
    names = list(joint_names)
    header = ["t"] + [f"{p}_{n}" for p in ("q", "qd", "qdd", "tau") for n in names]
    states = _states(traj, points, rate)
    rows = []
    for (t, k), (q, qd, qdd) in zip(points, states):
        tau = np.asarray(plan.schedule(t, k), float).reshape(-1)
        rows.append([t, *np.ravel(q), *np.ravel(qd), *np.ravel(qdd), *tau])
    return header, rows


def _states(traj, points, rate: float) -> list:
    """(q, qd, qdd) at each (t, piece): the grid instants of a piece in one batched integration
    when the trajectory offers one (Trajectory.span), the others one by one."""
    out: dict[int, tuple] = {}
    if traj.span is not None:
        by_piece: dict[int, list[int]] = {}
        for idx, (t, k) in enumerate(points):
            by_piece.setdefault(k, []).append(idx)
        for k, idxs in by_piece.items():
            ts = np.array([points[i][0] for i in idxs])
            run = [i for i, t in zip(idxs, ts) if np.isclose(t * rate, round(t * rate), rtol=0, atol=1e-6)]
            if len(run) >= 2:
                lo, hi = points[run[0]][0], points[run[-1]][0]
                m = int(round((hi - lo) * rate)) + 1
                if m == len(run):  # consecutive grid instants: one span
                    q, qd, qdd, _ = traj.span(lo, hi, m, k)
                    out.update({i: (q[j], qd[j], qdd[j]) for j, i in enumerate(run)})
    return [out[i] if i in out else traj.at(t, k) for i, (t, k) in enumerate(points)]


def write_plan_csv(plan: Plan, joint_names: Sequence[str], rate: float, path: Path) -> None:
    """plan.csv alone (see :func:`write_plan_files` for it and joint_trajectory.json)."""
    header, rows = plan_rows(plan, joint_names, rate)
    _write_csv(header, rows, path)


def write_plan_files(plan: Plan, joint_names: Sequence[str], rate: float, folder: Path) -> None:
    """plan.csv and joint_trajectory.json in ``folder``, from the same rows (sampled once)."""
    header, rows = plan_rows(plan, joint_names, rate)
    _write_csv(header, rows, Path(folder) / "plan.csv")
    write_joint_trajectory(header, rows, joint_names, Path(folder) / "joint_trajectory.json")


def _write_csv(header: list[str], rows: list[list[float]], path: Path) -> None:
    with Path(path).open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows([[repr(float(v)) for v in r] for r in rows])
