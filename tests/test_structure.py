"""The shared records and rules of the switching-structure modules (pipeline.optimal.structure), by
hand: a structure's switch instants per joint, the merge of short and equal phases, the RK6 steps
each phase gets, and the task record's defaults."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.optimal.structure import MotionTask, RefineSettings, Structure, merge_phases, rk6_steps


def test_merge_phases_drops_short_phases_and_joins_equal_neighbours():
    # phase 2 (1e-10 of the total 6) is dropped; then phases 1 and 3 (both +1) are neighbours: joined
    rows = np.array([[1], [-1], [1], [1], [-1]])
    d = np.array([1.0, 6e-10, 2.0, 1.0, 2.0])
    ms, md, dropped = merge_phases(rows, d, 1e-9)
    assert dropped == [1]
    assert ms.tolist() == [[1], [-1]]
    np.testing.assert_allclose(md, [4.0, 2.0], rtol=0, atol=0)
    # the threshold is relative to the total (6): at rel = 1e-10 the phase sits on it and is dropped
    # (kept only when strictly longer); at 5e-11 it is kept
    assert merge_phases(rows, d, 1e-10)[2] == [1]
    ms, md, dropped = merge_phases(rows, d, 5e-11)
    assert dropped == [] and ms.tolist() == [[1], [-1], [1], [-1]]
    np.testing.assert_allclose(md, [1.0, 6e-10, 3.0, 2.0], rtol=0, atol=0)


def test_rk6_steps_double_until_below_max_step_and_stop_at_64_times():
    # 0.1 s at 16 steps: 6.25 ms > 2.5 ms -> 32 (3.1 ms) -> 64 (1.6 ms); 1 s -> 512 (1.95 ms);
    # 100 s would need 65536: capped at 64 x 16 = 1024; 0.04 s: 16 steps of exactly 2.5 ms stay 16
    assert rk6_steps([0.1, 1.0, 100.0, 0.04], 16, 2.5e-3) == [64, 512, 1024, 16]


def test_switch_times_per_joint_and_immutability():
    s = Structure(np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]), np.array([0.5, 0.25, 1.0, 0.25]), True)
    assert s.joint_switch_times() == [[0.75], [0.5, 1.75]]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.message = "x"  # type: ignore[misc]


def test_a_task_without_a_state_scale_divides_by_one():
    # x_scale None: the end conditions are absolute (ones); every array becomes float, the state
    # limits stay None when not given
    t = MotionTask.of([0, 1], [2, 3], [4])
    np.testing.assert_array_equal(t.x_scale, [1.0, 1.0])
    assert t.x0.dtype == t.xf.dtype == t.limits.dtype == float and t.vel is None and t.pos is None and t.n == 1
    t = MotionTask.of([0, 1], [2, 3], [4], [5, 6], [7], [[-1, 1]])
    np.testing.assert_array_equal(t.x_scale, [5.0, 6.0])
    assert t.vel.tolist() == [7.0] and t.pos.shape == (1, 2)


def test_refine_settings_defaults_and_required_fields():
    # the defaults the refinement documents: steps doubled until below 2.5 ms, a 600 s hang guard
    # (configs/default.yaml's optimal.max_wall_time), no iteration budget of its own
    s = RefineSettings(steps=16, tol=1e-12)
    assert (s.max_step, s.x_scale, s.max_wall_time, s.max_iter) == (2.5e-3, None, 600.0, None)
    with pytest.raises(TypeError):
        RefineSettings(steps=16)  # type: ignore[call-arg]


def test_merge_threshold_is_relative_to_a_total_below_one_second():
    # total 0.1 s, rel 0.1: the threshold is 0.01 s (the 1e-300 floor only guards a zero total),
    # so all three phases (0.05, 0.02, 0.03 s) are kept; an absolute 0.1 s would drop them all
    rows = np.array([[1], [-1], [1]])
    ms, md, dropped = merge_phases(rows, np.array([0.05, 0.02, 0.03]), 0.1)
    assert dropped == [] and ms.tolist() == [[1], [-1], [1]]
    np.testing.assert_allclose(md, [0.05, 0.02, 0.03], rtol=0, atol=0)


def test_a_task_of_integer_lists_holds_every_array_as_float():
    # MotionTask.of documents "every array as float": integer inputs, each array checked
    t = MotionTask.of([0, 1], [2, 3], [4], [5, 6], [7], [[-1, 1]])
    for name in ("x0", "xf", "limits", "x_scale", "vel", "pos"):
        assert getattr(t, name).dtype == np.float64, name
    np.testing.assert_array_equal(t.xf, [2.0, 3.0])
    np.testing.assert_array_equal(t.limits, [4.0])
    np.testing.assert_array_equal(t.pos, [[-1.0, 1.0]])
    # the default scale has one entry per state (2n = len(x0)), not per joint
    assert MotionTask.of([0, 1, 2, 3], [0, 0, 0, 0], [1, 1]).x_scale.tolist() == [1.0, 1.0, 1.0, 1.0]


def test_an_interior_arc_says_where_and_how_much_of_t():
    # joint q2 interior from 0.12 s to 0.32 s of a 0.8 s motion: 0.2 / 0.8 = 25 % of T (by hand)
    from pipeline.optimal.structure import SINGULAR_OR_SLACK, InteriorArc

    arc = InteriorArc(1, "q2", 0.12, 0.32, 0.8)
    assert arc.fraction == pytest.approx(0.25, rel=1e-12)
    assert arc.sentence() == "joint q2 interior on [0.12, 0.32] s (25 % of T): singular or slack arc"
    assert arc.to_summary() == {"joint": "q2", "index": 1, "t_start": 0.12, "t_end": 0.32,
                                "fraction_of_T": pytest.approx(0.25, rel=1e-12), "kind": SINGULAR_OR_SLACK}
    assert InteriorArc(0, "q1", 0.0, 0.0, 0.0, "slack").fraction == 0.0  # a motion of no duration
    assert InteriorArc(0, "q1", 0.0, 0.5, 0.5, "slack").sentence().endswith("(100 % of T): slack arc")


def test_merge_phases_with_nothing_left_returns_no_phase():
    # every phase below rel x the total, or non-finite durations (a diverged solve): by hand, none kept,
    # all dropped, no IndexError (corpus planar_2r-021 failed so inside the SLSQP refinement)
    rows = np.array([[1, 1], [-1, 1]])
    for d in (np.array([0.0, 0.0]), np.array([np.nan, 1.0])):
        ms, md, dropped = merge_phases(rows, d, 1e-9)
        assert ms.shape == (0, 2) and md.shape == (0,) and dropped == [0, 1]
