"""A goal equal to the start, at rest, is a task (issue 32 item 7): T* = 0 and a plan that holds
the pose with the holding torque G(q) for stages.optimal.HOLD seconds; replay and track run on it.

References: exercise 8's 2R (point masses of 1 kg at the ends of links of 1 m, g = 9.81, gravity
along -y) held at q = (0, 0), arm horizontal: G = ((m1 + m2) g l1 + m2 g l2, m2 g l2) =
(29.43, 9.81) N m by hand. On the nominal model that torque is an equilibrium (replay and
computed torque stay at the pose); on the plant with masses +10 % the arm sags, and the open-loop
replay must match an independent scipy integration of the hand-written Lagrange model
(tests/reference/planar_2r.py) under the same constant torque.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import pipeline
from pipeline.cli import main
from pipeline.stages.optimal import HOLD
from tests.reference import planar_2r

ROOT = Path(__file__).resolve().parent.parent
EX08 = (ROOT / "problems" / "exercise_08.yaml").read_text()


def _held(plant: str = "perturbed", margin: bool = False, qd: str = "[0, 0]") -> str:
    text = EX08.replace('goal: {q: ["90 deg", 0], qd: [0, 0]}', f"goal: {{q: [0, 0], qd: {qd}}}")
    text = text.replace("start: {q: [0, 0], qd: [0, 0]}", f"start: {{q: [0, 0], qd: {qd}}}")
    text = text.replace("replay: {plant: perturbed}", f"replay: {{plant: {plant}}}")
    text = text.replace("  track:\n", f"  track:\n    plant: {plant}\n")
    if not margin:
        text = re.sub(r",\s*margin_tradeoff: \{[^}]*\}", "", text)
    text = text.replace("baselines: [toppra, ruckig]", "baselines: []")
    assert "goal: {q: [0, 0]" in text and f"track:\n    plant: {plant}" in text and ("margin_tradeoff: {" in text) == margin
    return text


@pytest.fixture(scope="module")
def held(tmp_path_factory):
    f = tmp_path_factory.mktemp("held") / "held.yaml"
    f.write_text(_held())
    return pipeline.run(f)


def test_the_cli_runs_it_and_writes_t_star_zero(tmp_path, capsys):
    f = tmp_path / "held.yaml"
    f.write_text(_held(plant="nominal"))
    code = main(["run", str(f), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 0, err
    summary = json.loads((tmp_path / "out" / "held" / "summary.json").read_text())
    assert summary["answers"]["T_star"] == 0.0
    assert summary["answers"]["switch_times_q1"] == [] and summary["answers"]["switch_times_q2"] == []
    assert summary["stages"]["optimal"]["verdict_kind"] == "verified"
    # on the nominal model the holding torque is an equilibrium: nothing moves (closed form)
    for run in ("open_loop", "ctc", "ctc_saturated", "qp"):
        np.testing.assert_allclose(summary["answers"][f"{run}_final_error_q"], 0.0, atol=1e-9)
        np.testing.assert_allclose(summary["answers"][f"{run}_final_error_qd"], 0.0, atol=1e-9)
    md = (tmp_path / "out" / "held" / "report.md").read_text()
    assert "start = goal: T* = 0; the plan holds the pose for 0.5 s with the holding torque G(q) = [29.43, 9.81]" in md
    assert "No 3-D view of the motion: the robot is the closed-form model 'planar_2r'" in md  # exercise 8's model


def test_a_chain_holding_its_pose_is_shown_holding_it(tmp_path):
    from pipeline.report.view3d import run_view
    from tests.test_report_view3d import CHAIN

    f = tmp_path / "chain_held.yaml"
    f.write_text(CHAIN.replace('goal: {q: ["90 deg", 0], qd: [0, 0]}', "goal: {q: [0, 0], qd: [0, 0]}"))
    result = pipeline.run(f)
    assert result.ok and result.answers["T_star"] == 0.0
    view = run_view(result)
    assert view is not None and view.fragment is not None
    assert "(simple link shapes) holding the pose of the plan (the goal is the start: T* = 0), with the " in view.sentence


def test_the_plan_holds_the_pose_with_the_holding_torque(held):
    assert held.ok and held.answers["T_star"] == 0.0
    plan = held.plan
    assert plan is not None and plan.T == HOLD and plan.switch_times == ((), ())
    assert np.array_equal(plan.q, np.zeros_like(plan.q)) and not np.any(plan.qd) and not np.any(plan.qdd)
    # G(0, 0) of the 2R by hand (module docstring)
    np.testing.assert_allclose(plan.tau, np.tile([29.43, 9.81], (len(plan.t), 1)), rtol=1e-12)
    np.testing.assert_allclose(plan.schedule(0.3), [29.43, 9.81], rtol=1e-12)


def test_the_heavier_plant_sags_as_an_independent_integration_says(held):
    # reference: the Lagrange model of tests/reference/planar_2r.py with masses 1.1 kg, from rest at
    # (0, 0) under the constant torque G_nominal(0, 0) = (29.43, 9.81), integrated by scipy for HOLD s
    plant = planar_2r.make_model(m1=1.1, m2=1.1)
    tau = np.array([29.43, 9.81])

    def f(t, x):
        q, qd = x[:2], x[2:]
        return np.r_[qd, np.linalg.solve(plant.D(q), tau - plant.H(q, qd) - plant.G(q))]

    sol = solve_ivp(f, (0.0, HOLD), np.zeros(4), method="DOP853", rtol=1e-12, atol=1e-12)
    q_end, qd_end = sol.y[:2, -1], sol.y[2:, -1]
    assert q_end[0] < -0.01  # it does sag: the arm falls under -y gravity
    a = held.answers
    np.testing.assert_allclose(a["open_loop_final_error_q"], q_end, rtol=1e-6)  # plan q = 0: the error is q
    np.testing.assert_allclose(a["open_loop_final_error_qd"], qd_end, rtol=1e-6)


@pytest.mark.parametrize("edit, key, pattern", [
    ({"qd": "[0.5, 0]"}, r"task\.goal", r"equals the start in motion .*must be at rest"),
    ({"margin": True}, r"stages\.optimal\.margin_tradeoff", r"the goal is the start: T\* = 0 with every margin"),
])
def test_what_it_cannot_be_is_one_line_exit_2(tmp_path, capsys, edit, key, pattern):
    f = tmp_path / "held.yaml"
    f.write_text(_held(**edit))
    code = main(["run", str(f), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and not (tmp_path / "out").exists()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    hit = [ln for ln in lines if re.match(rf"{re.escape(str(f))}: {key}: ", ln)]
    assert hit and re.search(pattern, hit[0]), err


def test_within_velocity_limits_the_hold_is_planned_within_them(tmp_path):
    # the hold has qd = 0 at a start inside every limit (the loader checks it): within the limits by hand
    from pipeline.report.wording import state_limits_in_the_optimum

    text = (ROOT / "problems" / "planar_2r_velocity_limits.yaml").read_text()
    f = tmp_path / "held_vl.yaml"
    f.write_text(text.replace('goal: {q: ["90 deg", 0], qd: [0, 0]}', "goal: {q: [0, 0], qd: [0, 0]}"))
    result = pipeline.run(f, stages=["optimal"])
    assert result.answers["T_star"] == 0.0 and result.stages["optimal"].summary["state_limits"] is True
    assert state_limits_in_the_optimum(result) == \
        "enforced: the optimal stage plans within the torque and velocity limits"
