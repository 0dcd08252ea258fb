"""Tasks off the shipped problems: badly scaled limits, moving boundary states, and a plan that
cannot be verified. References are closed forms derived in the comments."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.loading import load_problem
from pipeline.stages import optimal
from pipeline.stages.inputs import StageInputs

ROOT = Path(__file__).resolve().parent.parent
GOOD = (ROOT / "problems" / "exercise_06.yaml").read_text().replace("baselines: [toppra, ruckig]", "baselines: []")


def _run_optimal(tmp_path, text):
    f = tmp_path / "p.yaml"
    f.write_text(text)
    P = load_problem(f)
    return optimal.run(P, StageInputs(), P.config)


def test_huge_torque_limit_is_solved_in_relative_terms(tmp_path):
    """|Q| <= 1e12 on m l^2 = 1: gravity (~7 N m) is negligible, so the optimum is the double
    integrator's bang-bang: T = 2 sqrt(|dq| / a) with a = 1e12, switch at T/2 (hand)."""
    res = _run_optimal(tmp_path, GOOD.replace("torque_limits: [120]", "torque_limits: [1.0e12]"))
    T = 2 * math.sqrt((math.pi / 2) / 1e12)
    assert res.ok and res.summary["bang_bang"]
    assert res.answers["T_star"] == pytest.approx(T, rel=1e-6)  # gravity changes T by ~1e-11 relative
    assert res.answers["switch_times"] == pytest.approx([T / 2], rel=1e-6)


def test_task_from_a_moving_state_to_rest(tmp_path):
    """Start at q = 0 with qd = 2 rad/s, stop at q = 0: the time estimate must not be zero.
    The exact optimum (brake, come back, brake) must at least exceed the pure braking time
    |qd0| / a_max with a_max = (120 + m g l) / (m l^2) (gravity helps at most that much)."""
    text = GOOD.replace('start: {q: ["45 deg"], qd: [0]}', "start: {q: [0.0], qd: [2.0]}")
    text = text.replace('goal: {q: ["-45 deg"], qd: [0]}', "goal: {q: [0.0], qd: [0]}")
    res = _run_optimal(tmp_path, text.replace("optimal: {cubic: true", "optimal: {cubic: false"))
    assert res.ok, res.message
    assert res.answers["T_star"] > 2.0 / (120 + 9.81)
    np.testing.assert_allclose(res.trajectories["plan"].q[-1], [0.0], atol=1e-7)


def test_limit_near_holding_on_an_unstable_plant_gets_a_feasible_plan(tmp_path):
    """A limit just above the holding torque (6.937 N m) makes the motion last ~6 s on an
    unstable plant (growth ~ exp(3.1 t)): the refined schedule and the direct torques, integrated
    open loop, miss the goal. Issue 30 (3a) asks for a feasible plan, not a failure: the
    collocation solution re-timed within the torque limit, which reaches the goal by construction;
    status warning (no optimality claimed)."""
    text = GOOD.replace("torque_limits: [120]", "torque_limits: [6.94]")
    res = _run_optimal(tmp_path, text)
    assert res.status == "warning", res.message
    assert "re-timed within the torque limits" in res.message
    P = load_problem(tmp_path / "p.yaml")
    q, qd = res.plan.trajectory.final()
    np.testing.assert_allclose(np.concatenate([q, qd]), P.xf, atol=1e-6)  # the goal (problem file)
    assert np.max(np.abs(res.plan.trajectory.Q)) <= 6.94 * (1 + 1e-6)     # within the limit
