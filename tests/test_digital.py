"""Digital control (pipeline.sim.digital): a law sampled at ``rate`` Hz with a zero-order hold,
optional measurement noise and a delay of whole samples.

References: (1) the exact discretisation of a double integrator under a sampled PD law with a
delay, written here as a linear recursion (hand-derived); (2) the first-order expansion of the
ZOH error, e_h = e_0 + C h + O(h^2) (the held output lags the continuous law by h/2 on average),
so successive differences of the final error halve when the rate doubles; (3) hand cases: where
the samples fall, what the wrapped law is shown (noise, piece index, integral state, delay) and
how the fast path splits an interval into DOP853 steps.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

import pipeline
from pipeline.control.settings import Sampling
from pipeline.robots import build_robot
from pipeline.sim.digital import SampledController, dop853_step, sample_breaks, simulate_sampled
from pipeline.sim.trajectory import sample_times
from tests.conftest import PROBLEMS


def _double_integrator(controllers: list[dict]) -> dict:
    return {"title": "double integrator, sampled PD", "source": "test",
            "robot": {"model": "mass_spring_damper", "params": {"m": 1, "c": 0, "k": 0}},
            "task": {"start": {"q": [0.0]}, "goal": {"q": [1.0]}},
            "stages": {"reference": {"kind": "setpoints", "setpoints": [{"q": [1.0], "until": 0.5}]},
                       "track": {"plant": "nominal", "controllers": controllers}}}


def test_sample_breaks_merge_plan_breaks_and_samples():
    # hand: rate 10 Hz on [0, 0.35] with a plan break at 0.2 (= a sample, snapped) and 0.25 (not)
    b, s = sample_breaks(np.array([0.0, 0.2, 0.25, 0.35]), 10.0)
    np.testing.assert_allclose(b, [0.0, 0.1, 0.2, 0.25, 0.3, 0.35], rtol=0, atol=1e-15)
    assert s.tolist() == [True, True, True, False, True]


@pytest.mark.parametrize("delay", [0, 2])
def test_sampled_pd_on_double_integrator_matches_exact_recursion(delay):
    rate, kP, kD = 50.0, 100.0, 12.0
    res = pipeline.run(pipeline.load(_double_integrator(
        [{"name": "pd", "law": "pd", "kP": kP, "kD": kD, "rate": rate, "delay": delay}])))
    got = res.stages["track"].summary["pd"]
    # exact ZOH step of q'' = u: x+ = A x + B u, A = [[1, h], [0, 1]], B = [h^2/2, h];
    # u_k = -kP (q - 1) - kD qd measured at sample k - delay (the sample-0 output before that)
    h = 1 / rate
    A, B = np.array([[1, h], [0, 1]]), np.array([h * h / 2, h])
    x, us = np.array([0.0, 0.0]), []
    for _ in range(int(round(0.5 * rate))):
        us.append(-kP * (x[0] - 1.0) - kD * x[1])
        x = A @ x + B * us[max(len(us) - 1 - delay, 0)]
    # both exact up to DOP853 at rtol 1e-12 over 25 restarts: 1e-9
    np.testing.assert_allclose(got["final_error_q"], x[0] - 1.0, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(got["final_error_qd"], x[1], rtol=1e-9, atol=1e-11)


def test_noise_is_seeded_and_zero_noise_is_exact():
    c = {"law": "pd", "kP": 100.0, "kD": 12.0, "rate": 50.0}
    res = pipeline.run(pipeline.load(_double_integrator([
        {"name": "a", **c, "noise": {"std": 1e-3, "seed": 7}}, {"name": "b", **c, "noise": {"std": 1e-3, "seed": 7}},
        {"name": "c", **c, "noise": {"std": 1e-3, "seed": 8}}, {"name": "d", **c, "noise": {"std": 0.0}},
        {"name": "e", **c}])))
    s = res.stages["track"].summary
    assert s["a"]["final_error_q"] == s["b"]["final_error_q"]           # same seed: the same run, bit for bit
    assert s["a"]["final_error_q"] != s["c"]["final_error_q"]           # another seed: another run
    assert s["d"]["final_error_q"] == s["e"]["final_error_q"]           # std 0: the noiseless run, bit for bit
    # noise of 1e-3 rad through a stable loop moves the final error by O(1e-3) at most (hand bound)
    assert 0 < abs(s["a"]["final_error_q"] - s["e"]["final_error_q"]) < 1e-2


def test_zoh_error_converges_to_continuous_with_first_order():
    d = yaml.safe_load((PROBLEMS / "exercise_06.yaml").read_text())
    d.pop("chapter", None)
    rates = (250, 500, 1000, 2000)
    # a smooth reference (cubic, T = 0.5 s is a multiple of every sample period): a switch between
    # samples would add an O(h) term whose coefficient depends on the switch's phase
    d["stages"] = {"reference": {"kind": "cubic", "duration": 0.5}, "track": {"controllers": [
        {"name": "cont", "law": "ctc", "omega": 20, "xi": 1}] + [
        {"name": f"r{r}", "law": "ctc", "omega": 20, "xi": 1, "rate": r} for r in rates]}}
    s = pipeline.run(pipeline.load(d)).stages["track"].summary
    e = {k: np.r_[s[k]["final_error_q"], s[k]["final_error_qd"]] for k in ["cont"] + [f"r{r}" for r in rates]}
    diff = [e[f"r{a}"] - e[f"r{b}"] for a, b in zip(rates, rates[1:])]
    # first order: successive differences halve (ratio 2); measured 1.96/1.98 on q, 1.6/1.8 on qd
    # (the O(h^2) term still visible at 250 Hz): 0.1 on q, 0.45 on qd
    for a, b in zip(diff, diff[1:]):
        assert abs(a[0] / b[0] - 2) < 0.1 and abs(a[1] / b[1] - 2) < 0.45
    # and the limit is the continuous run: e_2000 - e_cont ~ C h = the last difference (Richardson)
    np.testing.assert_allclose(e["r2000"] - e["cont"], diff[-1], rtol=0.1, atol=0)


@pytest.mark.parametrize("duration", [0.5, 0.25])
def test_fixed_step_sampled_path_agrees_with_adaptive_path(duration):
    """simulate.sampled 'fixed' (DOP853 steps <= 1 ms per held-torque interval, compiled) against
    'adaptive' (scipy solve_ivp DOP853 at rtol 1e-12 restarted at every sample: the reference path),
    at 250 Hz (4 steps per interval) and 1 kHz, for ctc and for qp; at T = 0.25 s the cubic needs
    more than the 120 N m limit, so the QP's bounds are active."""
    d = yaml.safe_load((PROBLEMS / "exercise_06.yaml").read_text())
    d.pop("chapter", None)
    d["stages"] = {"reference": {"kind": "cubic", "duration": duration}, "track": {"controllers": [
        {"name": "ctc250", "law": "ctc", "omega": 20, "xi": 1, "rate": 250},
        {"name": "ctc1k", "law": "ctc", "omega": 20, "xi": 1, "rate": 1000, "delay": 1},
        {"name": "qp1k", "law": "qp", "omega": 20, "xi": 1, "rate": 1000}]}}
    runs = {}
    for mode in ("fixed", "adaptive"):
        runs[mode] = pipeline.run(pipeline.load({**d, "config": {"simulate": {"sampled": mode}}}))
    for name in ("ctc250", "ctc1k", "qp1k"):
        a, b = (runs[m].stages["track"].summary[name] for m in ("fixed", "adaptive"))
        # both integrate the same held torques to ~1e-12 (rtol 1e-12 / the 8th-order step's error at
        # h = 1 ms); measured <= 2e-14 on q and qd (at 1 kHz the adaptive solver takes this same step):
        # 1e-11 absolute
        for k in ("final_error_q", "final_error_qd", "max_abs_error_q", "peak_torque"):
            np.testing.assert_allclose(a[k], b[k], rtol=1e-11, atol=1e-11, err_msg=f"{name} {k}")
        ta, tb = (runs[m].stages["track"].trajectories[name] for m in ("fixed", "adaptive"))
        np.testing.assert_allclose(ta.t, tb.t, rtol=0, atol=1e-15)  # the same output instants
        np.testing.assert_allclose(ta.q, tb.q, rtol=0, atol=1e-11)
        np.testing.assert_allclose(ta.qd, tb.qd, rtol=0, atol=1e-11)
        np.testing.assert_allclose(ta.qdd, tb.qdd, rtol=1e-11, atol=1e-10)
        t = 0.3 * duration  # the dense evaluators inside an interval
        np.testing.assert_allclose(ta.at(t)[0], tb.at(t)[0], rtol=0, atol=1e-11)
    qp = runs["fixed"].stages["track"].summary["qp1k"]
    assert duration > 0.3 or qp["osqp"]["osqp_calls"] > 0  # the bounds were active at T = 0.25 s


def test_sampled_qp_converges_to_continuous_qp_with_first_order():
    """law qp sampled at rate r -> continuous qp as r rises, with the error of the ZOH first order
    in h = 1/r (reference (2) above). The cubic of 0.25 s needs more than exercise 6's 120 N m, so
    the QP's bounds are active on part of the motion: the projected law is continuous and piecewise
    smooth in t, its kinks add O(h^2) only, and the expansion e_h = e_0 + C h + O(h^2) still holds."""
    d = yaml.safe_load((PROBLEMS / "exercise_06.yaml").read_text())
    d.pop("chapter", None)
    rates = (400, 800, 1600, 3200)  # T = 0.25 s is a multiple of every sample period
    d["stages"] = {"reference": {"kind": "cubic", "duration": 0.25}, "track": {"controllers": [
        {"name": "cont", "law": "qp", "omega": 20, "xi": 1}] + [
        {"name": f"r{r}", "law": "qp", "omega": 20, "xi": 1, "rate": r} for r in rates]}}
    s = pipeline.run(pipeline.load(d)).stages["track"].summary
    assert all(s[k]["osqp"]["osqp_calls"] > 0 for k in ["cont"] + [f"r{r}" for r in rates])  # bounds active
    e = {k: np.r_[s[k]["final_error_q"], s[k]["final_error_qd"]] for k in ["cont"] + [f"r{r}" for r in rates]}
    diff = [e[f"r{a}"] - e[f"r{b}"] for a, b in zip(rates, rates[1:])]
    # first order: successive differences halve (ratio 2); measured 1.98/1.99 on q, 2.13/2.03 on qd
    # (the O(h^2) term): 0.05 on q, 0.25 on qd
    for a, b in zip(diff, diff[1:]):
        assert abs(a[0] / b[0] - 2) < 0.05 and abs(a[1] / b[1] - 2) < 0.25
    # the limit is the continuous qp run: e_3200 - e_cont ~ C h = the last difference (Richardson);
    # measured 1.002 and 0.981 of it
    np.testing.assert_allclose(e["r3200"] - e["cont"], diff[-1], rtol=0.05, atol=0)


# ---- the pieces on hand cases: where the samples fall, what the wrapped law is shown, how the fast path steps ---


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
    return SampledController(inner, np.array(plan_breaks), breaks, is_sample, Sampling(rate, **kw))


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
