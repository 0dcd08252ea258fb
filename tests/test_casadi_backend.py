"""The CasADi simulation backend (pipeline.sim.casadi_backend) on a mass whose motion is known in
closed form.

Plant and model: m x'' + c x' + k x = Q (textbook (15.6)). Under a piecewise-constant force P
with c = k = 0 the motion is x(t) = x_a + v_a (t - a) + P (t - a)^2 / (2 m) on each piece, which
is what the integration, its dense output, its torque evaluator and its spans must give. The
closed-loop right-hand side is checked term by term against the law's formula (15.91)-(15.93).
"""

from __future__ import annotations

import dataclasses
import shutil

import casadi as ca
import numpy as np
import pytest

from pipeline.control.settings import Gains, Law
from pipeline.robots import build_robot
from pipeline.sim import casadi_backend as cb
from pipeline.sim.settings import Integration
from pipeline.sim.trajectory import TorqueSchedule, sample_times

M = 2.0
TIGHT = dict(rtol=1e-9, atol=1e-10)  # CVODES at rtol = atol = 1e-12 on O(1) states


@pytest.fixture(scope="module")
def mass():
    return build_robot("mass_spring_damper", {"m": M})


def _exact(t, breaks, P, piece=None, x0=0.1, v0=-0.3):
    """x, v, a of the mass under force P[k] on [breaks[k], breaks[k+1]] (closed form); at a
    break the acceleration is that of ``piece`` (default: the earlier one)."""
    x, v = x0, v0
    for k, (a, b) in enumerate(zip(breaks[:-1], breaks[1:])):
        acc = P[k] / M
        if (t <= b and (piece is None or piece == k)) or k == len(P) - 1:
            s = t - a
            return x + v * s + acc * s * s / 2, v + acc * s, acc
        x, v = x + v * (b - a) + acc * (b - a) ** 2 / 2, v + acc * (b - a)
    raise AssertionError


def _rhs(cl, y, P, theta):
    return np.array(cl.rhs(0.0, y, np.r_[P, theta])).ravel()


@pytest.mark.parametrize("law", ["open_loop", "pd", "ff_pd", "pid", "ctc"])
def test_closed_loop_rhs_is_the_law_by_hand(law):
    c, k = 0.5, 3.0
    plant = build_robot("mass_spring_damper", {"m": M, "c": c, "k": k})
    ref = cb.reference_from_schedule(plant, TorqueSchedule(np.array([0.0, 1.0]), np.array([[1.5]])), [0.0, 0.0])
    kP, kD, kI = [40.0], [9.0], [7.0]
    cl = cb.closed_loop(plant, plant, ref, Law(law, Gains(kP, kD, kI)))
    assert (cl.n, cl.nz, cl.n_int) == (1, 2, 1 if law == "pid" else 0)
    q, qd, zq, zqd, xi, P = 0.2, -0.4, 0.05, 0.3, 0.02, 1.5
    zacc = (P - c * zqd - k * zq) / M                       # the plan: the model under P
    e, ed = q - zq, qd - zqd
    Q = {"open_loop": P, "pd": -kD[0] * ed - kP[0] * e, "ff_pd": -kD[0] * ed - kP[0] * e + P,
         "pid": -kD[0] * ed - kP[0] * e + P - kI[0] * xi,
         "ctc": M * (zacc - kD[0] * ed - kP[0] * e) + c * qd + k * q}[law]      # (15.34)
    y = [q, qd, zq, zqd] + ([xi] if law == "pid" else [])
    want = [qd, (Q - c * qd - k * q) / M, zqd, zacc] + ([q - zq] if law == "pid" else [])
    theta = plant.theta() if cl.n_theta else []
    np.testing.assert_allclose(_rhs(cl, y, P, theta), want, rtol=1e-14, atol=1e-14)
    out = [np.array(v).item() for v in cl.outputs(0.0, y, np.r_[P, theta])]
    np.testing.assert_allclose(out, [Q, (Q - c * qd - k * q) / M, zq, zqd], rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("saturate, expected", [(None, 5.0), (False, 5.0), (True, 2.0)])
def test_saturation_only_when_asked(mass, saturate, expected):
    ref = cb.reference_from_schedule(mass, TorqueSchedule(np.array([0.0, 1.0]), np.array([[5.0]])), [0.0, 0.0])
    kw = {} if saturate is None else {"saturate": saturate}
    cl = cb.closed_loop(mass, mass, ref, Law("open_loop", limits=np.array([2.0]), **kw))
    theta = mass.theta() if cl.n_theta else []
    assert np.array(cl.outputs(0.0, [0.0] * 4, np.r_[5.0, theta])[0]).item() == expected


def test_cubic_reference_by_hand(mass):
    # q0 + dq (3 s^2 - 2 s^3), one piece [0, T] without parameters
    T, q0, qf = 2.0, 0.5, -1.5
    ref = cb.reference_from_cubic(mass, [q0], [qf], T)
    assert ref.nz == 0 and ref.params.shape == (1, 0) and ref.breaks.tolist() == [0.0, T]
    for t in (0.0, 0.7, 2.0):
        s, dq = t / T, qf - q0
        got = [np.array(v).item() for v in ref.desired(t, [], [])]
        want = [q0 + dq * (3 * s**2 - 2 * s**3), dq * (6 * s - 6 * s**2) / T, dq * (6 - 12 * s) / T**2]
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(np.array(ref.feedforward(t, [], [])).item(), M * want[2], rtol=1e-14)


def test_modes_reference_splits_the_mixed_function(mass):
    # mixed(x, p) -> [xdot (2n); Q (n)]: the ode is the first 2n, Q the feedforward
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    mixed = ca.Function("mixed", [x, p], [ca.vertcat(x[1], p[0] * x[0], 3 * p[1])])
    ref = cb.reference_from_modes(mass, [0.0, 1.0], [[2.0, 5.0]], [0.4, -0.1], mixed)
    z, pk = [0.4, -0.1], [2.0, 5.0]
    np.testing.assert_allclose(np.array(ref.ode(0.0, z, pk)).ravel(), [-0.1, 0.8], rtol=1e-15)
    np.testing.assert_allclose([np.array(v).item() for v in ref.desired(0.0, z, pk)], [0.4, -0.1, 0.8], rtol=1e-15)
    assert np.array(ref.feedforward(0.0, z, pk)).item() == 15.0


def test_backend_records_are_immutable(mass):
    ref = cb.reference_from_cubic(mass, [0.0], [1.0], 1.0)
    cl = cb.closed_loop(mass, mass, ref, "open_loop")
    for rec in (ref, cl):
        with pytest.raises(dataclasses.FrozenInstanceError):
            rec.nz = 3  # type: ignore[misc]


@pytest.fixture(scope="module")
def replay(mass):
    """Open-loop replay of a two-piece force schedule (plant = model): both halves of the state
    follow the closed form."""
    breaks, P = np.array([0.0, 0.4, 1.0]), [1.0, -3.0]
    ref = cb.reference_from_schedule(mass, TorqueSchedule(breaks, np.array([[p] for p in P])), [0.1, -0.3])
    cl = cb.closed_loop(mass, mass, ref, "open_loop")
    traj, yT = cb.integrate(cl, [0.1, -0.3, 0.1, -0.3], breaks, ref.params, Integration(1e-12, 1e-12, 20), robot_for_ee=mass, theta=mass.theta())
    return traj, yT, breaks, P


def test_integration_matches_the_closed_form(replay, mass):
    traj, yT, breaks, P = replay
    pieces = np.concatenate([[k] * len(tt) for k, tt in enumerate(sample_times(breaks, 20))])
    assert len(pieces) == len(traj.t)
    for t, k, q, qd, qdd, Q in zip(traj.t, pieces, traj.q[:, 0], traj.qd[:, 0], traj.qdd[:, 0], traj.Q[:, 0]):
        np.testing.assert_allclose([q, qd, qdd], _exact(t, breaks, P, k), **TIGHT)
        assert Q == P[k]
    np.testing.assert_allclose(yT, list(_exact(1.0, breaks, P)[:2]) * 2, **TIGHT)
    np.testing.assert_allclose(traj.ee[:, 0], traj.q[:, 0], rtol=0, atol=0)   # ee = [x, 0]
    assert traj.ee.shape == (len(traj.t), 2)


@pytest.mark.parametrize("t, piece", [(0.0, 0), (0.123, 0), (0.4, 1), (0.777, 1), (1.0, 1)])
def test_dense_and_torque_between_samples(replay, t, piece):
    traj, _, breaks, P = replay
    q, qd, qdd = traj.dense(t, piece)
    np.testing.assert_allclose([q[0], qd[0], qdd[0]], _exact(t, breaks, P, piece), **TIGHT)
    assert traj.torque_at(t, piece).tolist() == [P[piece]]


@pytest.mark.parametrize("m", [1, 2, 5])
def test_span_gives_m_instants(replay, m):
    traj, _, breaks, P = replay
    lo, hi = 0.45, 0.9
    q, qd, qdd, Q = traj.span(lo, hi, m, 1)
    assert q.shape == qd.shape == qdd.shape == Q.shape == (m, 1)
    for j, t in enumerate(np.linspace(lo, hi, m)):
        np.testing.assert_allclose([q[j, 0], qd[j, 0], qdd[j, 0]], _exact(t, breaks, P, 1), **TIGHT)
        assert Q[j, 0] == P[1]


def test_one_parameter_row_serves_every_piece(mass):
    breaks = np.array([0.0, 0.5, 1.0])
    ref = cb.reference_from_schedule(mass, TorqueSchedule(np.array([0.0, 1.0]), np.array([[2.0]])), [0.1, -0.3])
    cl = cb.closed_loop(mass, mass, ref, "open_loop")
    traj, yT = cb.integrate(cl, [0.1, -0.3, 0.1, -0.3], breaks, ref.params, Integration(1e-12, 1e-12, 10), theta=mass.theta())
    np.testing.assert_allclose(yT[:2], _exact(1.0, [0.0, 1.0], [2.0])[:2], **TIGHT)
    assert traj.ee is None   # no robot_for_ee given


def test_jit_path_gives_the_same_numbers(mass, monkeypatch):
    # set_jit's promise: the compiled right-hand side performs the same operations (bit-equal);
    # a cubic reference (explicit t) split at 0.3 checks the compiled time map a + h tau too,
    # against the PD loop written out by hand (scipy DOP853)
    from scipy.integrate import solve_ivp

    # (without a C compiler the JIT path falls back to the interpreted one: equal numbers still)
    registered = []
    monkeypatch.setattr(cb, "_JIT_DIR", [])
    monkeypatch.setattr("atexit.register", lambda *a: registered.append(a))
    breaks = np.array([0.0, 0.3, 0.8])
    ref = cb.reference_from_cubic(mass, [0.0], [1.0], 0.8)
    cl = cb.closed_loop(mass, mass, ref, Law("pd", Gains([30.0], [5.0])))
    run = lambda: cb.integrate(cl, [0.2, 0.0], breaks, ref.params, Integration(1e-11, 1e-11, 10),  # noqa: E731
                               theta=mass.theta())
    old = cb.set_jit(False)
    try:
        plain, _ = run()
        cb.set_jit(True)
        jitted, _ = run()
    finally:
        cb.set_jit(old)
    np.testing.assert_array_equal(jitted.q, plain.q)
    np.testing.assert_array_equal(jitted.qd, plain.qd)
    assert registered == [(shutil.rmtree, cb._JIT_DIR[0], True)]   # the folder goes at exit, errors ignored

    def pd(t, y):
        s = t / 0.8
        qd_, vd = 3 * s**2 - 2 * s**3, (6 * s - 6 * s**2) / 0.8
        return [y[1], (-5.0 * (y[1] - vd) - 30.0 * (y[0] - qd_)) / M]
    ref_end = solve_ivp(pd, (0.0, 0.8), [0.2, 0.0], method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
    np.testing.assert_allclose([jitted.q[-1, 0], jitted.qd[-1, 0]], ref_end, rtol=1e-8, atol=1e-9)
