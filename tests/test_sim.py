"""Trajectory helpers, limit bookkeeping and error curves on hand cases (pipeline.sim.trajectory,
pipeline.sim.limits, pipeline.sim.runs)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from pipeline.control.settings import Gains, Law
from pipeline.robots import build_robot
from pipeline.sim import casadi_backend as cb
from pipeline.sim.limits import beyond_table, time_beyond
from pipeline.sim.runs import error_curves
from pipeline.sim.settings import Integration
from pipeline.sim.trajectory import TorqueSchedule, Trajectory, peak_abs_torque, sample_times


def _traj(t, q, qd=None, dense=None, breaks=None):
    t = np.asarray(t, float)
    q = np.asarray(q, float).reshape(len(t), -1)
    qd = np.zeros_like(q) if qd is None else np.asarray(qd, float).reshape(len(t), -1)
    return Trajectory(t, q, qd, np.zeros_like(q), np.zeros_like(q),
                      np.array([t[0], t[-1]]) if breaks is None else np.asarray(breaks, float), dense)


def test_sample_times_by_hand():
    # breaks 0.5, 0.7, 2.5 (T = 2), 20 samples: piece 1 gets round(20 * 0.2 / 2) + 1 = 3 instants
    # (at least 3), piece 2 round(20 * 1.8 / 2) + 1 = 19
    tts = sample_times(np.array([0.5, 0.7, 2.5]), 20)
    assert [len(tt) for tt in tts] == [3, 19]
    np.testing.assert_allclose(tts[0], [0.5, 0.6, 0.7], rtol=0, atol=1e-15)
    np.testing.assert_allclose(tts[1], np.linspace(0.7, 2.5, 19), rtol=0, atol=0)
    # a piece of 1 % of T still gets 3 instants (its two ends and its middle)
    assert [len(tt) for tt in sample_times(np.array([0.0, 0.01, 1.0]), 20)] == [3, 21]


def test_piece_lookup_and_schedule_sides():
    tr = _traj([0.0, 1.0, 2.0], [0.0, 0.0, 0.0], breaks=[0.0, 1.0, 2.0])
    assert [tr.piece(t) for t in (-1.0, 0.0, 0.5, 1.0, 1.5, 2.0, 5.0)] == [0, 0, 0, 1, 1, 1, 1]
    s = TorqueSchedule(np.array([0.0, 1.0, 2.0]), np.array([[1.0, 2.0], [3.0, 4.0]]))
    assert s(0.5).tolist() == [1.0, 2.0] and s(1.0).tolist() == [3.0, 4.0] and s(7.0).tolist() == [3.0, 4.0]
    assert s(1.0, 0).tolist() == [1.0, 2.0]      # the left side of the break, when asked
    assert s.T == 2.0


def test_records_are_immutable():
    tr = _traj([0.0, 1.0], [0.0, 1.0])
    for rec, name in ((tr, "label"), (TorqueSchedule(np.array([0.0, 1.0]), np.array([[1.0]])), "values")):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(rec, name, None)


def test_peak_torque_between_samples_matches_a_scalar_maximiser():
    # a stiff PD law on a heavier mass than its model: |Q| oscillates and peaks between the output samples; the
    # reference maximises |Q(t)| with scipy's bounded Brent on the exact torque evaluator
    model = build_robot("mass_spring_damper", {"m": 2.0})
    plant = model.with_params(m=3.0)
    breaks = np.array([0.0, 0.4, 1.0])
    ref = cb.reference_from_schedule(model, TorqueSchedule(breaks, np.array([[1.0], [-3.0]])), [0.1, -0.3])
    cl = cb.closed_loop(plant, model, ref, Law("pd", Gains([400.0], [2.0])))
    traj, _ = cb.integrate(cl, [0.1, -0.3, 0.1, -0.3], breaks, ref.params, Integration(1e-12, 1e-12, 12), theta=plant.theta())
    got = peak_abs_torque(traj)[0]
    best = 0.0
    for k, (a, b) in enumerate(zip(breaks[:-1], breaks[1:])):
        grid = np.linspace(a, b, 201)
        vals = np.abs(traj.torque_span(a, b, 201, k)[:, 0])
        j = int(np.argmax(vals))
        lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, 200)]
        r = minimize_scalar(lambda t: -abs(traj.torque_at(t, k)[0]), bounds=(lo, hi), method="bounded",
                            options={"xatol": 1e-12})
        best = max(best, -r.fun, vals.max())
    assert got > np.max(np.abs(traj.Q)) + 1e-6          # the peak lay between samples
    # the zoom (21 instants, 3 zooms from the cell of 2 samples, h = 0.057 s) ends at a spacing of
    # 2 h / 20^4 = 7e-6 s: it under-estimates by at most |Q''| (3.6e-6)^2 / 2 ~ 1e-8 (|Q''| ~ 1400)
    assert best - 1e-8 <= got <= best + 1e-12
    # without an exact evaluator the sampled maximum is all there is
    bare = dataclasses.replace(traj, torque_at=None, torque_span=None)
    assert peak_abs_torque(bare)[0] == np.max(np.abs(traj.Q))
    # the evaluator one instant at a time refines as well (its integrations start elsewhere: 1e-10)
    single = peak_abs_torque(dataclasses.replace(traj, torque_span=None))[0]
    assert best - 1e-8 <= single <= best + 1e-10


def test_time_beyond_the_limits_by_hand():
    # 5 samples 0.1 s apart (each weighs 0.1 s); a value on the limit, or within its 1e-12
    # rounding allowance, does not count; 1 + 1.5e-12 is beyond it
    t = [0.0, 0.1, 0.2, 0.3, 0.4]
    qd = [0.5, 1.0, 1.0 + 1e-13, 1.0 + 1.5e-12, -1.5]
    q = [-1.0, 0.0, 1.0, 1.1, -1.2]
    out = time_beyond(_traj(t, q, qd), [1.0], [[-1.0, 1.0]])
    np.testing.assert_allclose(out["time_beyond_velocity_limit_s"], 0.2, rtol=1e-14)
    np.testing.assert_allclose(out["time_beyond_position_limit_s"], 0.2, rtol=1e-14)
    assert time_beyond(_traj(t, q, qd), None, None) == {}


def test_beyond_table_headers():
    runs = {"a": {"time_beyond_position_limit_s": [0.25, 0.0]}, "b": {"time_beyond_position_limit_s": [0.0, 1.0]}}
    head, rows = beyond_table(runs)
    assert head == ["run", "time beyond the position limits [s]"]
    assert rows == [["a", "0.25, 0"], ["b", "0, 1"]]
    head, _ = beyond_table({"a": {"time_beyond_velocity_limit_s": 0.5}})
    assert head == ["run", "time beyond the velocity limits [s]"]
    assert beyond_table({"a": {}}) is None


def test_error_curves_on_the_same_and_on_other_instants():
    plan = _traj([0.0, 0.5, 1.0], [0.0, 0.25, 1.0], dense=lambda t, piece: (np.array([t * t]), None, None))
    same = _traj([0.0, 0.5, 1.0], [1.0, 1.0, 1.0])
    np.testing.assert_allclose(error_curves(same, plan)[:, 0], [1.0, 0.75, 0.0], rtol=0, atol=0)
    other = _traj([0.0, 0.3, 0.9], [1.0, 1.0, 1.0])     # the plan read at the run's instants
    np.testing.assert_allclose(error_curves(other, plan)[:, 0], [1.0, 0.91, 0.19], rtol=1e-15)
    scaled = _traj([0.0, 0.75, 1.5], [1.0, 1.0, 1.0])   # same count, other instants
    np.testing.assert_allclose(error_curves(scaled, plan)[:, 0], [1.0, 1 - 0.5625, 1 - 2.25], rtol=1e-15)


def test_time_at_the_torque_limit_by_hand():
    from pipeline.optimal.margins import time_at_limit

    # 5 samples 0.1 s apart (0.1 s each): at the limit within 1e-9 relative counts, 2e-9 below does not
    t = np.linspace(0.0, 0.4, 5)
    Q = np.array([[2.0], [2.0 * (1 - 5e-10)], [2.0 * (1 - 2e-9)], [-2.5], [0.0]])
    tr = Trajectory(t, np.zeros((5, 1)), np.zeros((5, 1)), np.zeros((5, 1)), Q, np.array([0.0, 0.4]))
    np.testing.assert_allclose(time_at_limit(tr, np.array([2.0])), 0.3, rtol=1e-14)
    assert time_at_limit(tr, None) is None


def test_dense_lookup_takes_the_piece_asked_for_and_refuses_without_an_evaluator():
    # the evaluator records the piece it is asked for: at the break t = 1 the lookup gives the
    # right-hand piece 1 (side="right"), an explicit piece 0 the left side of the break
    seen = []
    tr = _traj([0.0, 1.0, 2.0], [0.0, 1.0, 2.0], dense=lambda t, k: seen.append((t, k)) or (t, 0.0, 0.0),
               breaks=[0.0, 1.0, 2.0])
    tr.at(1.0)
    tr.at(1.0, 0)
    tr.at(0.5, 1)
    assert seen == [(1.0, 1), (1.0, 0), (0.5, 1)]
    bare = dataclasses.replace(tr, dense=None, label="plan")
    with pytest.raises(ValueError, match=r"^trajectory 'plan' has no dense output$"):
        bare.at(0.5)
