"""How long a simulated run spends beyond the arm's velocity and position limits (sampled)."""

from __future__ import annotations

import numpy as np

from pipeline.sim.trajectory import Trajectory
from pipeline.util.jsonify import per_joint


def _time_where(traj: Trajectory, mask: np.ndarray) -> list[float]:
    """Seconds each column of ``mask`` (N, n) is true, each sample weighing its share of time."""
    dt = np.gradient(traj.t)
    return [float(np.sum(dt[mask[:, i]])) for i in range(mask.shape[1])]


def beyond_table(runs: dict[str, dict]) -> tuple[list[str], list[list]] | None:
    """Report table: per run, the time beyond the velocity and the position limits (per joint)."""
    keys = [k for k in ("time_beyond_velocity_limit_s", "time_beyond_position_limit_s")
            if any(k in r for r in runs.values())]
    if not keys:
        return None
    head = ["run"] + ["time beyond the velocity limits [s]" if "velocity" in k else "time beyond the position limits [s]"
                      for k in keys]
    fmt = lambda v: ", ".join(f"{x:.4g}" for x in np.atleast_1d(v))  # noqa: E731
    return head, [[name] + [fmt(r[k]) for k in keys] for name, r in runs.items()]


def time_beyond(traj: Trajectory, velocity_limits, position_limits) -> dict:
    """``time_beyond_velocity_limit_s`` and ``time_beyond_position_limit_s`` per joint (those
    the problem has), from the run's samples; a sample exactly on a limit does not count."""
    out = {}
    if velocity_limits is not None:
        out["time_beyond_velocity_limit_s"] = per_joint(
            _time_where(traj, np.abs(traj.qd) > np.asarray(velocity_limits, float)[None, :] * (1 + 1e-12)))
    if position_limits is not None:
        lim = np.asarray(position_limits, float)
        out["time_beyond_position_limit_s"] = per_joint(
            _time_where(traj, (traj.q < lim[None, :, 0]) | (traj.q > lim[None, :, 1])))
    return out
