"""Pulse rounds that follow the switching functions (issue 30, item 3b): a crossing of phi_i near
the end of a joint's last arc asks for one more switch there, the torque flipped until T; a pulse
centred on the crossing (the earlier rule) collapsed in the refinement and the task stayed
uncertified (the seed-0 corpus had 2R and PR arms, rest to rest, failing so).

The tasks are built here (masses, lengths, limits and moves near those of that failure kind, not
corpus tasks). References: rockit (benchmarks/rockit_ocp.py via benchmarks/corpus.py ``reference``:
MultipleShooting RK4 M=2, IPOPT, N = 100 and N = 200, written apart from the pipeline), the N = 200
T with its error |T_100 - T_200|, computed once and copied here.
"""

from __future__ import annotations

import numpy as np

import pipeline


def _doc(model, params, limits, q0, qf):
    n = len(q0)
    return {"title": "pulse rounds", "source": "tests/test_pulse_rounds.py",
            "robot": {"model": model, "params": params, "torque_limits": limits},
            "task": {"start": {"q": q0, "qd": [0.0] * n}, "goal": {"q": qf, "qd": [0.0] * n}},
            "stages": {"optimal": {}}}


def _certified_within(doc, T_ref: float, T_err: float) -> None:
    p = pipeline.load(doc)
    st = pipeline.run(p, stages=["optimal"]).stages["optimal"]
    assert st.status == "ok" and st.plan.verdict.verified, st.message
    # the end pulse was asked for by the switching functions and paid
    assert "inserted 1 pulse(s) asked for by the switching functions" in st.message
    q, qd = st.plan.trajectory.final()
    assert np.max(np.abs(np.concatenate([q, qd]) - p.xf)) < 1e-6
    # a certified T is never above the reference by more than the reference's own error
    assert st.plan.T <= T_ref + T_err
    assert abs(st.plan.T - T_ref) <= T_err


def test_end_pulse_certifies_a_pr_arm():
    # rockit: T_100 = 0.2734066281, T_200 = 0.2733919919 (error 1.46e-5)
    _certified_within(_doc("planar_pr", {"m1": 1.2, "m2": 1.4, "l2": 1.1}, [49.0, 70.0], [0.0, 1.6], [-0.75, 0.35]),
                      0.2733919919147972, 1.4636223514608027e-05)


def test_end_pulse_certifies_a_2r_arm():
    # rockit: T_100 = 0.7374793623, T_200 = 0.7374006678 (error 7.87e-5)
    _certified_within(_doc("planar_2r", {"m1": 1.6, "m2": 1.27, "l1": 1.75, "l2": 0.6}, [86.0, 7.65],
                           [0.63, 0.87], [1.3, 4.62]),
                      0.7374006678451134, 7.869449490127689e-05)
