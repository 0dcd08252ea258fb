"""Bang-bang structure bookkeeping by hand (written from mutation survivors of optimal/bangbang.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.optimal.bangbang import Structure, _phase_steps, merge_phases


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


def test_phase_steps_double_until_below_max_step_and_stop_at_64_times():
    # 0.1 s at 16 steps: 6.25 ms > 2.5 ms -> 32 (3.1 ms) -> 64 (1.6 ms); 1 s -> 512 (1.95 ms);
    # 100 s would need 65536: capped at 64 x 16 = 1024; 0.04 s: 16 steps of exactly 2.5 ms stay 16
    assert _phase_steps([0.1, 1.0, 100.0, 0.04], 16, 2.5e-3) == [64, 512, 1024, 16]


def test_switch_times_per_joint_and_immutability():
    s = Structure(np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]), np.array([0.5, 0.25, 1.0, 0.25]), True)
    assert s.joint_switch_times() == [[0.75], [0.5, 1.75]]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.message = "x"  # type: ignore[misc]
