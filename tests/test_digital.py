"""Digital control (pipeline.sim.digital): a law sampled at ``rate`` Hz with a zero-order hold,
optional measurement noise and a delay of whole samples.

References: (1) the exact discretisation of a double integrator under a sampled PD law with a
delay, written here as a linear recursion (hand-derived); (2) the first-order expansion of the
ZOH error, e_h = e_0 + C h + O(h^2) (the held output lags the continuous law by h/2 on average),
so successive differences of the final error halve when the rate doubles.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

import pipeline
from pipeline.sim.digital import sample_breaks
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
