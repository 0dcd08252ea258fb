"""Tasks off the shipped problems: badly scaled limits, moving boundary states, and a plan that
cannot be verified. References are closed forms derived in the comments."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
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


def test_unverifiable_plan_fails_the_stage_with_exit_3(tmp_path, capsys):
    """A limit just above the holding torque (6.937 N m) makes the motion last ~6 s on an
    unstable plant (growth ~ exp(3.1 t)): the replay cannot reach the goal to 1e-6, and the
    stage must say so instead of reporting a T."""
    f = tmp_path / "weak.yaml"
    f.write_text(GOOD.replace("torque_limits: [120]", "torque_limits: [6.94]"))
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "-q"]) == 3
    err = capsys.readouterr().err
    assert "stages.optimal: failed: the plan misses the goal" in err
