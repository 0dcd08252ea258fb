"""The direct transcriptions on a free mass, where both are exact (written from mutation survivors
of optimal/direct.py).

m x'' = u with u constant per interval: RK4 integrates it exactly, and so does the collocation's
linear-acceleration step (a^L = a^R = u / m). Rest to rest over d with |u| <= Qmax and N even, the
bang-bang optimum switches on the middle node, so both NLPs have T* = 2 sqrt(m d / Qmax) as their
exact optimum, up to IPOPT's bound relaxation (1e-8 relative).
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.optimal.direct import CollocationOCP, DirectOCP, time_estimate
from pipeline.robots import build_robot
from pipeline.robots.chain import ChainRobot

N = 20


def _guess():
    return np.c_[np.linspace(0.0, 1.0, N + 1), np.full(N + 1, 0.5)], np.zeros((N, 1))


@pytest.mark.parametrize("kind", ["shooting", "collocation"])
def test_free_mass_direct_optimum_is_the_bang_bang_time(kind):
    m, d, Qmax = 1.0, 1.0, 1.0
    if kind == "shooting":
        ocp = DirectOCP(build_robot("mass_spring_damper", {"m": m}), [Qmax], N=N, M=1, tol=1e-12, max_iter=500)
    else:  # a Pinocchio chain: the one-pass RNEA transcription
        chain = ChainRobot.from_spec({"links": [{"type": "prismatic", "axis": "x", "mass": m}], "gravity": [0, 0, -9.81]})
        ocp = CollocationOCP(chain, [Qmax], N=N, tol=1e-12, max_iter=500)
    sol = ocp.solve(np.array([0.0, 0.0]), np.array([d, 0.0]), 2.5, *_guess())
    assert sol.success
    assert sol.T == pytest.approx(2 * np.sqrt(m * d / Qmax), rel=2e-8)
    np.testing.assert_allclose(sol.U[: N // 2, 0], Qmax, rtol=2e-8)
    np.testing.assert_allclose(sol.U[N // 2:, 0], -Qmax, rtol=2e-8)
    np.testing.assert_allclose(sol.X[-1], [d, 0.0], atol=1e-10)
    np.testing.assert_allclose(sol.t, np.linspace(0, sol.T, N + 1), rtol=1e-15)
    # the middle node: half way, at the top speed sqrt(d Qmax / m)
    np.testing.assert_allclose(sol.X[N // 2], [d / 2, np.sqrt(d * Qmax / m)], rtol=1e-7)


def test_time_estimate_and_state_scale_by_hand():
    # a free mass: a = Qmax / m, T = 2 sqrt(d / a) plus (|v0| + |vf|) / a for moving ends
    msd = build_robot("mass_spring_damper", {"m": 2.0})
    assert time_estimate(msd, np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([8.0])) == pytest.approx(1.0)
    assert time_estimate(msd, np.array([0.0, 1.0]), np.array([1.0, -3.0]), np.array([8.0])) == pytest.approx(2.0)
    # gravity leaves max(Qmax - |G|, Qmax / 10) over D = m l^2 = 1: a pendulum (m g l = 9.81) held
    # horizontal, limit 20 -> a = 10.19; limit 10.81 -> 1.0 left, but the floor Qmax / 10 = 1.081 holds
    pend = build_robot("pendulum", {"m": 1.0, "l": 1.0})
    x0, xf = np.array([np.pi / 2, 0.0]), np.array([np.pi / 2 + 1e-9, 0.0])
    assert time_estimate(pend, x0, xf, np.array([20.0])) == pytest.approx(2 * np.sqrt(1e-9 / 10.19), rel=1e-6)
    assert time_estimate(pend, x0, xf, np.array([10.81])) == pytest.approx(2 * np.sqrt(1e-9 / 1.081), rel=1e-6)
    # scales: each joint's travel (at least the largest travel), and the speed covering it in T0/2
    xs = DirectOCP.state_scale(np.array([0.0, 0.5, 0.0, 2.0]), np.array([2.0, 0.5, 0.0, 0.0]), 4.0)
    np.testing.assert_allclose(xs, [2.0, 4.0, 1.0, 2.0], rtol=0, atol=0)
    np.testing.assert_allclose(DirectOCP.state_scale(np.zeros(2), np.array([1.0, 0.0]), 2.0), [1.0, 1.0])
