"""The direct transcriptions (pipeline.optimal.direct) against closed forms: the RK schemes' order
and exactness, the time estimate, state scale, guesses and resampling by hand, and both NLPs
(RK4 multiple shooting and inverse-dynamics collocation) on a free mass, where they are exact.

m x'' = u with u constant per interval: RK4 integrates it exactly, and so does the collocation's
linear-acceleration step (a^L = a^R = u / m). Rest to rest over d with |u| <= Qmax and N even, the
bang-bang optimum switches on the middle node, so both NLPs have T* = 2 sqrt(m d / Qmax) as their
exact optimum, up to IPOPT's bound relaxation (1e-8 relative).
"""

from __future__ import annotations

import time
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pipeline.optimal.direct import CollocationOCP, DirectOCP, cubic_state_guess, initial_guesses, resampled, rk_step, time_estimate
from pipeline.robots import build_robot
from pipeline.robots.chain import ChainRobot


def _pendulum_ode():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    return ca.Function("ode", [x, u], [ca.vertcat(x[1], -9.81 * ca.sin(x[0]) + u)])


@pytest.mark.parametrize("scheme, order", [("rk4", 4), ("rk6", 6)])
def test_convergence_order(scheme, order):
    """Halving the step divides the error by 2^order (reference: DOP853 at rtol 1e-13)."""
    ode = _pendulum_ode()
    ref = solve_ivp(lambda t, y: [y[1], -9.81 * np.sin(y[0]) + 0.5], (0, 2), [1.0, 0.0], method="DOP853",
                    rtol=2.5e-14, atol=1e-15).y[:, -1]
    errs = []
    for M in (40, 80, 160):
        x = np.array(rk_step(ode, 2, 1, M, scheme)([1.0, 0.0], 0.5, 2.0)).ravel()
        errs.append(np.max(np.abs(x - ref)))
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - order) < 0.5), rates


def test_double_integrator_is_exact_for_constant_input():
    """x'' = u with constant u is a polynomial of degree 2: both schemes integrate it exactly."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    ode = ca.Function("ode", [x, u], [ca.vertcat(x[1], u)])
    for scheme in ("rk4", "rk6"):
        y = np.array(rk_step(ode, 2, 1, 1, scheme)([0.0, 0.0], 1.0, 1.0)).ravel()
        np.testing.assert_allclose(y, [0.5, 1.0], rtol=0, atol=1e-15)


# ---- both transcriptions on a free mass, where they are exact ----------------------------------------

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


@pytest.mark.parametrize("kind", ["shooting", "collocation"])
def test_free_mass_with_scales_away_from_one(kind):
    # m = 2, from 1 to 4 (travel 3), Qmax = 5: T* = 2 sqrt(m d / Qmax) = 2 sqrt(1.2). Every scale of
    # the NLP (travel 3, speed 2 * 3 / T0, acceleration 2 vs / T0, torque 5) differs from 1, so a
    # variable or bound scaled the wrong way changes the problem
    m, d, Qmax, x0 = 2.0, 3.0, 5.0, 1.0
    robot = build_robot("mass_spring_damper", {"m": m})
    if kind == "shooting":
        ocp = DirectOCP(robot, [Qmax], N=N, M=1, tol=1e-12, max_iter=500)
    else:
        ocp = CollocationOCP(robot, [Qmax], N=N, tol=1e-12, max_iter=500)
    X0 = np.c_[np.linspace(x0, x0 + d, N + 1), np.full(N + 1, 1.5)]
    tic = time.perf_counter()
    sol = ocp.solve(np.array([x0, 0.0]), np.array([x0 + d, 0.0]), 3.0, X0, np.zeros((N, 1)))
    elapsed = time.perf_counter() - tic
    assert sol.success and 0.0 <= sol.wall_time <= elapsed
    T = 2 * np.sqrt(m * d / Qmax)
    assert sol.T == pytest.approx(T, rel=2e-8)
    np.testing.assert_allclose(sol.U[: N // 2, 0], Qmax, rtol=2e-8)
    np.testing.assert_allclose(sol.X[N // 2], [x0 + d / 2, Qmax / m * T / 2], rtol=1e-7)
    np.testing.assert_allclose(sol.X[[0, -1]], [[x0, 0.0], [x0 + d, 0.0]], atol=1e-10)
    if kind == "collocation":  # the accelerations of every interval: +-Qmax / m at both ends
        assert sol.A.shape == (N, 2, 1)  # (interval, left/right end, joint)
        np.testing.assert_allclose(sol.A[: N // 2], Qmax / m, rtol=2e-8)
        np.testing.assert_allclose(sol.A[N // 2:], -Qmax / m, rtol=2e-8)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_velocity_bounded_free_mass_accelerate_cruise_brake(sign):
    # m = 1, Qmax = 1, |v| <= 1, d = 3: accelerate 1 s, cruise 2 s, brake 1 s, T* = 4; with N = 20
    # the junctions fall on nodes (h = 0.2) and piecewise-constant torques keep the speed linear
    # between nodes, so the node bounds are the continuous ones and the NLP's optimum is T* itself.
    # Both directions: the upper speed bound, then the lower one, is the active one
    robot = build_robot("mass_spring_damper", {"m": 1.0})
    bounds = (np.array([-np.inf, -1.0]), np.array([np.inf, 1.0]))
    ocp = DirectOCP(robot, [1.0], N=N, M=1, tol=1e-12, max_iter=1000, state_bounds=bounds)
    X0 = np.c_[np.linspace(0.0, 3.0 * sign, N + 1), np.full(N + 1, 0.5 * sign)]
    sol = ocp.solve(np.array([0.0, 0.0]), np.array([3.0 * sign, 0.0]), 5.0, X0, np.zeros((N, 1)))
    assert sol.success and sol.T == pytest.approx(4.0, rel=1e-7)
    np.testing.assert_allclose(sol.X[5:16, 1], sign, rtol=1e-7)   # on the limit from t = 1 to 3
    assert np.max(np.abs(sol.X[:, 1])) <= 1.0 + 2e-8  # IPOPT relaxes bounds by bound_relax_factor = 1e-8


def test_direct_ocp_dispatch(monkeypatch):
    import pipeline.optimal.direct as direct_mod

    made = []
    monkeypatch.setattr(direct_mod, "CollocationOCP", lambda *a, **k: made.append("collocation") or "c")
    monkeypatch.setattr(direct_mod, "DirectOCP", lambda *a, **k: made.append("shooting") or "s")
    kw = dict(N=4, M=1, tol=1e-6, max_iter=10, hessian="exact", max_wall_time=1.0)
    for transcription, nq, want in [("collocation", 1, "collocation"), ("shooting", 7, "shooting"),
                                    ("auto", 4, "collocation"), ("auto", 3, "shooting"), ("auto", 6, "collocation")]:
        made.clear()
        direct_mod.direct_ocp(SimpleNamespace(nq=nq), [1.0] * nq, transcription=transcription, **kw)
        assert made == [want], (transcription, nq)


def test_resampled_by_hand():
    # coarse: 2 intervals on nodes s = 0, 0.5, 1; fine: 4 intervals on s = 0, .25, .5, .75, 1
    coarse = SimpleNamespace(X=np.array([[0.0, 10.0], [2.0, 20.0], [3.0, 0.0]]), U=np.array([[1.0], [-1.0]]))
    X, U = resampled(coarse, 4)
    np.testing.assert_allclose(X, [[0, 10], [1, 15], [2, 20], [2.5, 10], [3, 0]], rtol=0, atol=1e-15)
    assert U[:, 0].tolist() == [1.0, 1.0, -1.0, -1.0]  # midpoints .125, .375 in interval 0; .625, .875 in 1
    X, U = resampled(coarse, 3)  # midpoints 1/6, 1/2, 5/6: the middle one holds interval 1 (s = 0.5 is its start)
    assert U[:, 0].tolist() == [1.0, -1.0, -1.0]


def test_cubic_state_guess_by_hand():
    x0, xf = np.array([1.0, -1.0, 0.0, 0.0]), np.array([3.0, 1.0, 0.0, 0.0])
    X = cubic_state_guess(x0, xf, 4, 2.0)
    s = np.linspace(0, 1, 5)
    for k in range(5):
        p, v = 3 * s[k]**2 - 2 * s[k]**3, (6 * s[k] - 6 * s[k]**2) / 2.0
        np.testing.assert_allclose(X[k], [1 + 2 * p, -1 + 2 * p, 2 * v, 2 * v], rtol=0, atol=1e-15)


def test_initial_guesses_by_hand():
    # 2 joints: joint 1 moves up (+- or G), joint 2 returns to where it started (+-, -+ or G):
    # all bang-bang first (product order), then all holding, then the mixtures
    robot = build_robot("planar_2r", {"m1": 1.0, "m2": 1.0, "l1": 1.0, "l2": 1.0, "g": 9.81})
    x0, xf, lim = np.array([0.0, 0.5, 0.0, 0.0]), np.array([1.0, 0.5, 0.0, 0.0]), np.array([50.0, 20.0])
    g = initial_guesses(robot, x0, xf, lim, 4, 10)
    assert [label for label, *_ in g] == ["+-/+-", "+-/-+", "G/G", "+-/G", "G/+-", "G/-+"]
    T0 = 1.3 * time_estimate(robot, x0, xf, lim)
    assert all(t == T0 for _, t, _, _ in g)
    X = cubic_state_guess(x0, xf, 4, T0)
    np.testing.assert_allclose(g[0][2], X, rtol=0, atol=0)
    hold = np.clip(np.array([robot.G(X[k, :2]) for k in range(4)]), -lim, lim)
    # intervals 0, 1 (midpoints 1/8, 3/8) before the switch at the middle, 2, 3 after it
    np.testing.assert_allclose(g[0][3], [[50, 20], [50, 20], [-50, -20], [-50, -20]], rtol=0, atol=0)
    np.testing.assert_allclose(g[1][3], [[50, -20], [50, -20], [-50, 20], [-50, 20]], rtol=0, atol=0)
    np.testing.assert_allclose(g[2][3], hold, rtol=0, atol=0)
    np.testing.assert_allclose(g[3][3], np.c_[[50, 50, -50, -50], hold[:, 1]], rtol=0, atol=0)
    assert [label for label, *_ in initial_guesses(robot, x0, xf, lim, 4, 2)] == ["+-/+-", "+-/-+"]
    # moving down: "-+" first; a holding torque beyond a limit is clipped to it
    g = initial_guesses(robot, xf, x0, np.array([5.0, 2.0]), 4, 10)
    assert [label for label, *_ in g][:2] == ["-+/+-", "-+/-+"]
    G = g[2][3]
    assert np.all(np.abs(G) <= [5.0, 2.0]) and np.any(np.abs(G) == 5.0)


def test_time_estimate_takes_the_weakest_of_start_goal_and_midpoint():
    # pendulum (D = 1, G = 9.81 sin q) from 1 to 2 rad, limit 20: torque left 20 - |G| at q = 1
    # (11.75), 2 (11.08) and the midpoint 1.5 (10.21, the least): T = 2 sqrt(1 / (20 - 9.81 sin 1.5))
    pend = build_robot("pendulum", {"m": 1.0, "l": 1.0})
    T = time_estimate(pend, np.array([1.0, 0.0]), np.array([2.0, 0.0]), np.array([20.0]))
    assert T == pytest.approx(2 * np.sqrt(1 / (20 - 9.81 * np.sin(1.5))), rel=1e-12)
    # no motion at all: 1 s, not 0 (it scales the NLP)
    assert time_estimate(pend, np.array([1.0, 0.0]), np.array([1.0, 0.0]), np.array([20.0])) == 1.0


def test_state_scale_floors():
    # joint 1 moves at a boundary speed 10 (10 T0 / 2 = 10 rad of scale), joint 2 only 1 mrad: its
    # scale is floored at 1e-3 of the largest, 0.01, and its speed scale 2 qs / T0 = 0.01
    xs = DirectOCP.state_scale(np.array([0.0, 0.0, 10.0, 0.0]), np.array([0.001, 0.001, 10.0, 0.0]), 2.0)
    np.testing.assert_allclose(xs, [10.0, 0.01, 10.0, 0.01], rtol=1e-15)
    # nothing moves: the absolute floor 1e-12
    np.testing.assert_allclose(DirectOCP.state_scale(np.zeros(2), np.zeros(2), 2.0), [1e-12, 1e-12], rtol=1e-15)


class _Recorder:
    """Stands in for the collocation's IPOPT: records the bounds it is given, returns the guess."""

    def __call__(self, **kw):
        self.kw = kw
        return {"x": kw["x0"]}

    def stats(self):
        return {"iter_count": 0, "return_status": "recorded", "success": True}


def test_collocation_bounds_unscaled_are_the_problems_bounds():
    # two joints with different scales (travel 2 and 0.5 -> q scales [2, 2], speed scales from
    # 2 q / T0 and the boundary speeds): every node's bounds, times its scale, must be the problem's
    # state bounds, and the end nodes are pinned to x0 and xf (nonzero speeds, so a scale applied the
    # wrong way shows)
    robot = ChainRobot.from_spec({"links": [{"type": "prismatic", "axis": "x", "mass": 1.0},
                                            {"type": "prismatic", "axis": "y", "mass": 2.0}],
                                  "gravity": [0, 0, -9.81]})
    lo, hi = np.array([-3.0, -1.0, -4.0, -5.0]), np.array([3.0, 2.5, 4.0, 5.0])
    ocp = CollocationOCP(robot, [1.0, 1.0], N=4, tol=1e-8, max_iter=10, state_bounds=(lo, hi))
    ocp.solver = rec = _Recorder()
    x0, xf, T0 = np.array([0.0, 0.5, 3.0, -1.0]), np.array([2.0, 0.0, 0.5, 2.0]), 2.0
    ocp.solve(x0, xf, T0, np.linspace(x0, xf, 5), np.zeros((4, 2)))
    xs = DirectOCP.state_scale(x0, xf, T0)
    assert not np.allclose(xs, 1.0)
    n, Nn = 2, 5
    lbx, ubx = np.asarray(rec.kw["lbx"]), np.asarray(rec.kw["ubx"])
    q_lo, q_hi = lbx[1:1 + n * Nn].reshape(Nn, n) * xs[:n], ubx[1:1 + n * Nn].reshape(Nn, n) * xs[:n]
    v_lo = lbx[1 + n * Nn:1 + 2 * n * Nn].reshape(Nn, n) * xs[n:]
    v_hi = ubx[1 + n * Nn:1 + 2 * n * Nn].reshape(Nn, n) * xs[n:]
    np.testing.assert_allclose(q_lo[1:-1], np.tile(lo[:n], (3, 1)), rtol=1e-15)
    np.testing.assert_allclose(q_hi[1:-1], np.tile(hi[:n], (3, 1)), rtol=1e-15)
    np.testing.assert_allclose(v_lo[1:-1], np.tile(lo[n:], (3, 1)), rtol=1e-15)
    np.testing.assert_allclose(v_hi[1:-1], np.tile(hi[n:], (3, 1)), rtol=1e-15)
    for b in (q_lo, q_hi):
        np.testing.assert_allclose(b[[0, -1]], [x0[:n], xf[:n]], rtol=1e-15, atol=1e-15)
    for b in (v_lo, v_hi):
        np.testing.assert_allclose(b[[0, -1]], [x0[n:], xf[n:]], rtol=1e-15, atol=1e-15)


def test_rk6_tableau_local_error_is_of_seventh_order():
    # one RK6 step of the pendulum x'' = -9.81 sin x + 0.5 from (1, 0), against DOP853 at 1e-14:
    # halving h divides a sixth-order method's local error by 2^7 = 128 (any wrong coefficient of
    # the tableau leaves a lower order: a ratio of 32 or less)
    import casadi as ca
    from scipy.integrate import solve_ivp

    from pipeline.optimal.direct import rk_step

    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    ode = ca.Function("ode", [x, u], [ca.vertcat(x[1], -9.81 * ca.sin(x[0]) + u)])
    F = rk_step(ode, 2, 1, 1, "rk6")
    errs = []
    for h in (0.2, 0.1):
        ref = solve_ivp(lambda t, y: [y[1], -9.81 * np.sin(y[0]) + 0.5], (0, h), [1.0, 0.0], method="DOP853",
                        rtol=2.5e-14, atol=1e-16).y[:, -1]
        errs.append(np.max(np.abs(np.array(F([1.0, 0.0], 0.5, h)).ravel() - ref)))
    assert errs[0] / errs[1] > 90, errs
