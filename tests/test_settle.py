"""The settle window after T (pipeline.sim.settle; stages.replay/track.settle) against closed forms.

The plant is a YAML chain of one prismatic joint along x without gravity, m x'' = F (a double
integrator), so every run has a closed form:

- PD regulation (law pd, Q = -kP e - kD ed) to a set point held over [0, T]: the error obeys
  m e'' + kD e' + kP e = 0 (pipeline.analysis.second_order.free_response) on [0, T + S], the
  window continuing the same law on the same goal, so e(T + S) and the settling time come from
  that one closed form;
- the open-loop replay of a cubic q0 + dq (3 s^2 - 2 s^3) on a plant of mass m' = 1.25 m: the
  feedforward m qdd_d(t) gives x'' = (m / m') qdd_d(t), x(T) = q0 + (m / m') dq, v(T) = 0; the
  window holds the plan's final torque m qdd_d(T) = -6 m dq / T^2, so x drifts as
  x(T + tau) = x(T) - 3 (m / m') dq tau^2 / T^2 (hand derivation).
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.optimize import brentq

import pipeline
from pipeline.analysis.second_order import free_response
from pipeline.spec.faults import InputError

M, KP, KD = 2.0, 200.0, 8.0   # kg, N/m, N s/m: omega = 10 rad/s, zeta = 0.2
X0, XG, T = 0.0, 0.1, 0.3     # m, m, s
S, BAND = 3.0, 1e-3           # s, m

SLIDER = {
    "title": "slider", "source": "tests/test_settle.py",
    "robot": {"model": "chain", "chain": {"links": [{"type": "prismatic", "axis": "x", "mass": M, "name": "x"}],
                                          "gravity": [0, 0, 0]}},
    "task": {"start": {"q": [X0], "qd": [0]}, "goal": {"q": [XG], "qd": [0]}},
    "stages": {"reference": {"kind": "setpoints", "setpoints": [{"q": [XG], "until": T}]},
               "track": {"plant": "nominal", "settle": S, "settle_band": BAND,
                         "controllers": [{"name": "pd", "law": "pd", "kP": KP, "kD": KD}]}},
}


def _doc(**track):
    doc = copy.deepcopy(SLIDER)
    doc["stages"]["track"].update(track)
    return doc


def _settling_closed_form(e0: float) -> float:
    """Last instant at which |e(t)| = BAND for the closed-form free response from e(0) = e0,
    e'(0) = 0: scanned on a 0.1 ms grid, the crossing refined by Brent's method."""
    t = np.linspace(0.0, T + S, 400001)
    e = free_response(M, KD, KP, e0, 0.0, t)[0]
    k = int(np.flatnonzero(np.abs(e) >= BAND)[-1])
    return brentq(lambda s: abs(float(free_response(M, KD, KP, e0, 0.0, s)[0])) - BAND, t[k], t[k + 1], xtol=1e-14)


@pytest.fixture(scope="module")
def pd_run():
    return pipeline.run(_doc())


def test_pd_window_follows_the_second_order_closed_form(pd_run):
    # reference: free_response of m e'' + kD e' + kP e = 0 from e(0) = X0 - XG, e'(0) = 0 (closed form
    # (15.30)); CVODES at rtol 1e-12 is far below the 1e-9 m tolerance
    a, e0 = pd_run.answers, X0 - XG
    eT, edT = free_response(M, KD, KP, e0, 0.0, T)
    np.testing.assert_allclose(a["pd_final_error_q"], eT, rtol=0, atol=1e-9)
    eS, edS = free_response(M, KD, KP, e0, 0.0, T + S)
    np.testing.assert_allclose(a["pd_settled_error_q"], eS, rtol=1e-6, atol=1e-12)
    win = pd_run.stages["track"].settle["pd"]
    np.testing.assert_allclose(win.t[[0, -1]], [T, T + S], rtol=0, atol=1e-12)
    np.testing.assert_allclose(win.q[:, 0] - XG, free_response(M, KD, KP, e0, 0.0, win.t)[0], rtol=0, atol=1e-9)
    # PD at rest at the goal: Q = -kP e - kD ed, its peak over the window on a 1e-5 s grid of the closed form
    e, ed = free_response(M, KD, KP, e0, 0.0, np.linspace(T, T + S, 300001))
    assert a["pd_settle_peak_torque"] == pytest.approx(np.max(np.abs(-KP * e - KD * ed)), rel=1e-6)


def test_pd_settling_time_is_the_closed_form_last_band_crossing(pd_run):
    # reference: the last crossing of |e| = BAND of the closed form, from T (the answer's origin)
    ts = _settling_closed_form(X0 - XG) - T
    assert 1.0 < ts < S  # the band is crossed inside the window, not at its ends
    assert pd_run.answers["pd_settling_time"] == pytest.approx(ts, rel=0, abs=1e-7)


def test_settling_time_is_none_when_the_window_ends_outside_the_band():
    # reference: the closed form at T + 0.25 s: |e| = 1.56e-2 m > BAND (checked here), so no settling time
    eS = float(free_response(M, KD, KP, X0 - XG, 0.0, T + 0.25)[0])
    assert abs(eS) > 10 * BAND
    run = pipeline.run(_doc(settle=0.25))
    assert run.answers["pd_settling_time"] is None
    np.testing.assert_allclose(run.answers["pd_settled_error_q"], eS, rtol=1e-6, atol=1e-12)


def test_settle_zero_turns_the_window_off_and_keeps_the_answers_at_T(pd_run):
    run = pipeline.run(_doc(settle=0))
    assert not any("settl" in k for k in run.answers)
    assert run.stages["track"].settle == {}
    # the answers at T do not depend on the window (same run, to the bit)
    assert run.answers["pd_final_error_q"] == pd_run.answers["pd_final_error_q"]


CUBIC = {"reference": {"kind": "cubic", "duration": T},
         "replay": {"plant": "perturbed", "settle": 0.5}}


@pytest.mark.parametrize("engine", ["default", "mujoco"])
def test_open_loop_window_holds_the_final_torque_closed_form_drift(engine):
    # reference: the hand derivation of the module docstring (m' = 1.25 m). Tolerance: default engine
    # (CVODES, rtol 1e-12) 1e-10 m. MuJoCo holds the force of each step at the step's midpoint: exact
    # for the velocity of a force linear in t (the cubic's), off by b h^3 / 12 in position per step,
    # b = (m / m') 12 dq / T^3, so by T (b / 12) h^2 T = (m / m') dq h^2 / T^2 = 8.9e-9 m at h = 1e-4 s
    # (twice that allowed); in the window the force is constant and held exactly, the error stays
    doc = copy.deepcopy(SLIDER)
    doc["stages"] = copy.deepcopy(CUBIC)
    doc["stages"]["replay"]["engine"] = engine
    doc["perturbation"] = {"params": {"mass_scale": 1.25}}
    run = pipeline.run(doc)
    r, dq = 1 / 1.25, XG - X0
    xT = X0 + r * dq
    tol = 1e-10 if engine == "default" else 2 * r * dq * 1e-4**2 / T**2
    win = run.stages["replay"].settle["open_loop"]
    tau = win.t - T
    np.testing.assert_allclose(win.q[:, 0], xT - 3 * r * dq * tau**2 / T**2, rtol=0, atol=tol)
    np.testing.assert_allclose(run.answers["open_loop_settled_error_q"], xT - 3 * r * dq * 0.25 / T**2 - XG,
                               rtol=0, atol=tol)
    assert run.answers["open_loop_settling_time"] is None
    np.testing.assert_allclose(run.answers["open_loop_settle_peak_torque"], 6 * M * dq / T**2, rtol=1e-12)
    assert run.stages["replay"].summary["engine"]["engine"] == ("mujoco" if engine == "mujoco" else "casadi")


@pytest.mark.parametrize("value, message", [(-0.1, r"must be >= 0 \(got -0\.1\)"), (1e3, r"must be <= 100 \(got 1000")])
def test_settle_is_validated(value, message):
    with pytest.raises(InputError, match=rf"stages\.track\.settle: {message}"):
        pipeline.load(_doc(settle=value))


def test_settle_band_must_be_positive():
    with pytest.raises(InputError, match=r"stages\.track\.settle_band: must be > 0 \(got 0\)"):
        pipeline.load(_doc(settle_band=0))


def test_pid_window_states_that_its_integral_restarts():
    doc = _doc(settle=0.1)
    doc["stages"]["track"]["controllers"].append({"name": "pid", "law": "pid", "kP": KP, "kD": KD, "kI": 10.0})
    run = pipeline.run(doc)
    assert run.stages["track"].summary["settle"]["pid_integral"] == "restarts at zero at T"
    assert "pid_integral" not in pipeline.run(_doc(settle=0.1)).stages["track"].summary["settle"]
    # the window's first torque has no integral term: Q = -kP e - kD ed (+ G = 0) at T, while the
    # run's last torque before T carries -kI int(e) dt != 0
    win, main = run.stages["track"].settle["pid"], run.stages["track"].trajectories["pid"]
    np.testing.assert_allclose(win.Q[0], -KP * (win.q[0] - XG) - KD * win.qd[0], rtol=1e-12, atol=1e-12)
    assert abs(main.Q[-1, 0] - (-KP * (main.q[-1, 0] - XG) - KD * main.qd[-1, 0])) > 1e-3
