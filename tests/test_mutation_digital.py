"""The digital-control pieces on hand cases (written from mutation survivors of sim/digital.py):
where the samples fall, what the wrapped law is shown (noise, piece index, integral state, delay)
and how the fast path splits an interval into DOP853 steps."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.robots import build_robot
from pipeline.sim.digital import SampledController, dop853_step, sample_breaks, simulate_sampled
from pipeline.sim.trajectory import sample_times

EXACT = dict(rtol=0, atol=1e-15)  # instants on a 1/rate grid: rounding only


@pytest.mark.parametrize("plan, rate, tol, merged, flags", [
    # samples 0, .25, .5 (.75 is not < T - tol); .5 is within .25 of .4: all snapped
    ([0.0, 0.4, 1.0], 4.0, 0.25, [0.0, 0.4, 1.0], [True, True]),
    # .25 is exactly tol from the break 0 (and .35 from .6): snapped, the bound is inclusive
    ([0.0, 0.6, 1.0], 4.0, 0.25, [0.0, 0.6, 1.0], [True, True]),
    # tol = 0: only an exact hit snaps, and a piece starting at a sample is still a sample
    ([0.0, 1.0], 2.0, 0.0, [0.0, 0.5, 1.0], [True, True]),
    # the default tol is 1e-12: a break 1.5e-12 after a sample is a separate instant
    ([0.0, 0.25 + 1.5e-12, 1.0], 4.0, None, [0.0, 0.25, 0.25 + 1.5e-12, 0.5, 0.75, 1.0],
     [True, True, False, True, True])])
def test_sample_breaks_by_hand(plan, rate, tol, merged, flags):
    b, s = sample_breaks(np.array(plan), rate, *(() if tol is None else (tol,)))
    np.testing.assert_allclose(b, merged, **EXACT)
    assert s.tolist() == flags


@pytest.mark.parametrize("excess, has_last", [(1e-10, False), (1.5e-9, True)])
def test_sample_count_allows_1e9_of_a_sample_for_rounding(excess, has_last):
    # T * rate = 4 + excess: ceil(T rate - 1e-9) samples, so the sample at t = 1 exists only when
    # the excess is more than 1e-9 of a sample (less is rounding of T, not a real extra sample)
    T = (4.0 + excess) / 4.0
    b, _ = sample_breaks(np.array([0.0, T]), 4.0)
    expected = [0.0, 0.25, 0.5, 0.75] + ([1.0] if has_last else []) + [T]
    np.testing.assert_allclose(b, expected, **EXACT)


class _Recorder:
    """A law that records what it is shown and returns fixed outputs (no n_aux attribute)."""

    def __init__(self, outputs, zdot=None):
        self.seen, self.outputs, self.zdot = [], list(outputs), zdot

    def __call__(self, t, q, qd, z, piece):
        self.seen.append((t, q.copy(), qd.copy(), z.copy(), piece))
        return np.array([self.outputs[len(self.seen) - 1]]), self.zdot


def _drive(ctrl, plan_breaks, rate, y=(0.3, -0.2)):
    breaks, is_sample = sample_breaks(np.array(plan_breaks), rate)
    held = []
    for k, a in enumerate(breaks[:-1]):
        ctrl.sample(k, a, np.array(y))
        held.append(float(ctrl.held[k][0]))
    return breaks, held


def _controller(inner, plan_breaks, rate, **kw):
    breaks, is_sample = sample_breaks(np.array(plan_breaks), rate)
    return SampledController(inner, np.array(plan_breaks), breaks, is_sample, rate, **kw)


def test_defaults_are_exact_measurement_no_delay_and_no_integral_state():
    inner = _Recorder([1.0, 2.0, 3.0, 4.0])
    ctrl = _controller(inner, [0.0, 0.4, 1.0], 4.0)
    _, held = _drive(ctrl, [0.0, 0.4, 1.0], 4.0)
    assert ctrl.z.shape == (0,)                         # inner has no n_aux: no integral state
    assert all(q.tolist() == [0.3] and qd.tolist() == [-0.2] for _, q, qd, _, _ in inner.seen)
    # breaks 0, .25, .4, .5, .75: samples at 0, .25, .5, .75 (not at the plan break .4)
    assert held == [1.0, 2.0, 2.0, 3.0, 4.0]
    # the plan piece of each sample: side='right' at the break .4, clipped to the last piece
    assert [p for *_, p in inner.seen] == [0, 0, 1, 1]


def test_piece_index_is_clipped_at_both_ends():
    ctrl = _controller(_Recorder([0.0]), [0.0, 0.4, 1.0], 4.0)
    assert [ctrl._plan_piece(t) for t in (-0.1, 0.0, 0.4, 0.99, 1.0, 2.0)] == [0, 0, 1, 1, 1, 1]


def test_noise_is_added_to_q_then_qd_from_the_seeded_generator():
    # reference: numpy's generator with the same seed, drawn in the documented order (q, then qd)
    std, n = 1e-2, 1
    for seed, kw in ((0, {}), (5, {"seed": 5})):
        inner = _Recorder([0.0] * 4)
        _drive(_controller(inner, [0.0, 1.0], 4.0, noise_std=std, **kw), [0.0, 1.0], 4.0)
        rng = np.random.default_rng(seed)
        for _, q, qd, _, _ in inner.seen:
            np.testing.assert_allclose(q, 0.3 + rng.normal(0.0, std, n), rtol=0, atol=1e-15)
            np.testing.assert_allclose(qd, -0.2 + rng.normal(0.0, std, n), rtol=0, atol=1e-15)


def test_integral_state_is_a_forward_euler_sum_and_delay_holds_the_first_output():
    inner = _Recorder([1.0, 2.0, 3.0, 4.0], zdot=np.array([0.5]))
    inner.n_aux = 1
    ctrl = _controller(inner, [0.0, 1.0], 4.0, delay=2)
    _, held = _drive(ctrl, [0.0, 1.0], 4.0)
    # z_k = k * 0.5 / rate seen at sample k; outputs applied two samples late, sample 0's before
    np.testing.assert_allclose([z[0] for *_, z, _ in inner.seen], [0.0, 0.125, 0.25, 0.375], **EXACT)
    assert held == [1.0, 1.0, 1.0, 2.0]


@pytest.fixture(scope="module")
def pendulum():
    return build_robot("pendulum", {"m": 1.0, "l": 1.0})


def test_step_is_built_once_per_plant(pendulum):
    assert dop853_step(pendulum) is dop853_step(pendulum)


@pytest.mark.parametrize("h_max", [1e-3, 0.03, 0.2])
def test_fast_path_takes_ceil_length_over_h_max_equal_steps(pendulum, h_max):
    # reference: the documented rule applied by hand with the same step function, so the
    # comparison is exact; intervals 0.25 s (sampled at 4 Hz) and a 0.1 s plan piece
    plan = np.array([0.0, 0.1, 0.5])
    ctrl = _controller(_Recorder([0.5, -1.0, 2.0]), plan, 4.0)
    breaks, _ = sample_breaks(plan, 4.0)
    traj = simulate_sampled(pendulum, np.array([0.2, 0.0]), breaks, ctrl, samples=20, h_max=h_max)
    step, y = dop853_step(pendulum), np.array([0.2, 0.0])
    for k, (a, b) in enumerate(zip(breaks[:-1], breaks[1:])):
        m = int(np.ceil((b - a) / h_max - 1e-9))
        for _ in range(m):
            y = np.array(step(y, ctrl.held[k], (b - a) / m)).ravel()
    np.testing.assert_array_equal(np.concatenate([traj.q[-1], traj.qd[-1]]), y)
    # dense output inside the last piece: the same rule on the partial length
    k, (a, _) = len(breaks) - 2, breaks[-2:]
    t = a + 0.07
    m = int(np.ceil(0.07 / h_max - 1e-9))
    q0, qd0, _ = traj.dense(a, k)  # dt = 0: the stored start of the piece
    ya = np.concatenate([q0, qd0])
    for _ in range(m):
        ya = np.array(step(ya, ctrl.held[k], (t - a) / m)).ravel()
    q, qd, _ = traj.dense(t, k)
    np.testing.assert_array_equal(np.concatenate([q, qd]), ya)
    # every output sample inside an interval: the rule on its distance from the interval's start
    # (samples at an interval's ends are the stored states)
    row = 0
    for k, (a, tt) in enumerate(zip(breaks[:-1], sample_times(breaks, 20))):
        q0, qd0, _ = traj.dense(a, k)
        for j, tj in enumerate(tt[1:-1], start=1):
            yj = np.concatenate([q0, qd0])
            m = int(np.ceil((tj - a) / h_max - 1e-9))
            for _ in range(m):
                yj = np.array(step(yj, ctrl.held[k], (tj - a) / m)).ravel()
            np.testing.assert_array_equal(np.concatenate([traj.q[row + j], traj.qd[row + j]]), yj)
        row += len(tt)

