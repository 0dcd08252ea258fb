"""Pinocchio's RK6 phase maps against the CasADi ones of the same chain, damping included, and
their derivatives against central differences (written from mutation survivors of
optimal/phase_flow.py). The CasADi map (optimal.bangbang._phase_map) is a separate implementation
of the same discrete map: the same tableau and steps, on the CasADi RNEA instead of pin.aba."""

from __future__ import annotations

import numpy as np

from pipeline.optimal.bangbang import _phase_map
from pipeline.optimal.phase_flow import flow_for
from pipeline.robots.chain import ChainRobot

DAMPED = ChainRobot.from_spec({"links": [
    {"type": "revolute", "mass": 1.2, "com": [0.4, 0.05, 0], "inertia": 0.02, "damping": 0.3},
    {"type": "revolute", "origin": [0.8, 0, 0], "mass": 0.7, "com": [0.3, 0, 0], "inertia": 0.01, "damping": 0.1}]})
X0, U, TAU, M = np.array([0.3, -0.5, 0.8, -0.4]), np.array([2.0, -1.0]), 0.37, 8


def test_phase_matches_the_casadi_map_of_the_same_chain():
    flow = flow_for(DAMPED)
    assert flow is not None and flow._damped
    ref = np.array(_phase_map(DAMPED, M)(X0, U, TAU)).ravel()
    np.testing.assert_allclose(flow.phase(X0, U, TAU, M), ref, rtol=1e-12, atol=1e-12)


def test_sensitivities_match_central_differences():
    flow = flow_for(DAMPED)
    x, P, s = flow.phase_sensitivity(X0, U, TAU, M)
    np.testing.assert_allclose(x, flow.phase(X0, U, TAU, M), rtol=1e-13, atol=1e-13)
    eps = 1e-6
    P_fd = np.column_stack([(flow.phase(X0 + eps * e, U, TAU, M) - flow.phase(X0 - eps * e, U, TAU, M)) / (2 * eps)
                            for e in np.eye(4)])
    s_fd = (flow.phase(X0, U, TAU + eps, M) - flow.phase(X0, U, TAU - eps, M)) / (2 * eps)
    # central differences: error ~ eps^2 |x'''| ~ 1e-10 (rounding ~ 1e-16 / eps = 1e-10)
    np.testing.assert_allclose(P, P_fd, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(s, s_fd, rtol=1e-7, atol=1e-8)
    # several phases at once equal one by one
    X, Ps, ss = flow.phases_sensitivity(np.vstack([X0, X0 * 0.5]), np.vstack([U, -U]), [TAU, 0.2], M)
    x2, P2, s2 = flow.phase_sensitivity(X0 * 0.5, -U, 0.2, M)
    np.testing.assert_allclose(X[1], x2, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(Ps[1], P2, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(ss[1], s2, rtol=1e-13, atol=1e-13)


def test_textbook_models_have_no_flow():
    from pipeline.robots import build_robot

    assert flow_for(build_robot("pendulum", {"m": 1.0, "l": 1.0})) is None
