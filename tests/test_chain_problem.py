"""A kinematic chain written in YAML goes through the same pipeline as a closed-form model.

Exercise 8's 2R (point masses at the link ends) is written as a Pinocchio chain; the optimal,
replay and track answers must agree with the independent scipy reference of exercise 8
(tests/reference/planar_2r.py), which shares no code with either model.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.loading import load_problem
from pipeline.runner import run_problem
from tests.reference import planar_2r

ROOT = Path(__file__).resolve().parent.parent

CHAIN = """
robot:
  model: chain
  chain:
    links:
      - {type: revolute, axis: z, origin: [0, 0, 0], mass: 1.0, com: [1, 0, 0], inertia: 0, name: theta1}
      - {type: revolute, axis: z, origin: [1, 0, 0], mass: 1.0, com: [1, 0, 0], inertia: 0, name: theta2}
    gravity: [0, -9.81, 0]
    ee: [1, 0, 0]
  torque_limits: [100, 100]
"""


@pytest.fixture(scope="module")
def chain_run(tmp_path_factory):
    text = (ROOT / "problems" / "exercise_08.yaml").read_text()
    start, end = text.index("robot:"), text.index("task:")
    text = text[:start] + CHAIN.lstrip() + text[end:]
    text = text.replace("params: {m1: 1.1, m2: 1.1}", "params: {mass_scale: 1.1}")
    text = text.replace("baselines: [toppra, ruckig]", "baselines: []")
    f = tmp_path_factory.mktemp("chain") / "chain_2r.yaml"
    f.write_text(text)
    return run_problem(load_problem(f))


def test_chain_time_optimal_matches_reference(chain_run):
    r = planar_2r.time_optimal()
    a = chain_run.answers
    # same physics, different model code (Pinocchio + CasADi RNEA vs hand-written Lagrange): 1e-8
    assert a["T_star"] == pytest.approx(r["T_star"], rel=1e-8)
    assert a["switch_times_q1"] == pytest.approx(r["switch_times_q1"], rel=1e-8)
    assert a["switch_times_q2"] == pytest.approx(r["switch_times_q2"], rel=1e-8)


def test_chain_replay_and_ctc_match_reference(chain_run):
    a = chain_run.answers
    ol, ctc = planar_2r.open_loop_final_errors(), planar_2r.ctc_final_errors()
    assert a["open_loop_final_error_q"] == pytest.approx(ol["q"], rel=1e-6)
    assert a["open_loop_final_error_xy"] == pytest.approx(ol["xy"], rel=1e-6)
    assert a["ctc_final_error_q"] == pytest.approx(ctc["q"], rel=1e-6)
    assert a["ctc_final_error_xy"] == pytest.approx(ctc["xy"], rel=1e-6)
