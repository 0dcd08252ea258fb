"""The control laws' settings (pipeline.control.laws): the gains a controller spec gives, the Law
record built from it (law qp's velocity rows, its sampling), and the settings the schema refuses.
Every expected value is derived by hand in the comment beside it.
"""

from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest

from pipeline.control.laws import TrackingController, gains_for, law_of, law_sx
from pipeline.control.settings import Gains, Law, Sampling
from pipeline.spec.faults import SolverError
from pipeline.spec.schema import ControllerSpec


def _spec(**kw) -> ControllerSpec:
    return ControllerSpec(name="c", **kw)


def test_velocity_rows_kept_only_for_law_qp_with_limits_and_the_setting_on():
    v, lim = [1.0, 2.0], [10.0, 10.0]
    # by the definition in law_of's docstring: law qp + velocity_limits: true + limits known
    assert law_of(_spec(law="qp", omega=10, xi=1), 2, lim, v).velocity_limits.tolist() == v
    assert law_of(_spec(law="qp", omega=10, xi=1, velocity_limits=False), 2, lim, v).velocity_limits is None
    assert law_of(_spec(law="qp", omega=10, xi=1), 2, lim, None).velocity_limits is None
    assert law_of(_spec(law="ctc", omega=10, xi=1), 2, lim, v).velocity_limits is None
    assert law_of(_spec(law="qp", omega=10, xi=1, velocity_horizon=0.01), 2, lim, v).velocity_horizon == 0.01


def test_velocity_horizon_defaults_to_the_sample_period_else_5_ms():
    # Law.horizon: the given horizon, else 1 / rate for a sampled law (100 Hz -> 0.01 s), else 0.005 s
    lim = [10.0]
    assert law_of(_spec(law="qp", omega=10, xi=1), 1, lim).horizon == 0.005
    assert law_of(_spec(law="qp", omega=10, xi=1, rate=100.0), 1, lim).horizon == 0.01
    assert law_of(_spec(law="qp", omega=10, xi=1, rate=100.0, velocity_horizon=0.2), 1, lim).horizon == 0.2


def test_law_qp_needs_torque_limits():
    with pytest.raises(SolverError, match=r"^law 'qp' needs robot\.torque_limits$"):
        law_of(_spec(law="qp", omega=10, xi=1), 2, None)
    assert law_of(_spec(law="ctc", omega=10, xi=1), 2, None).limits is None  # the other laws do not


def test_sampling_of_a_spec_spells_out_its_defaults():
    # continuous: no sampling; sampled without noise: std 0, seed 0; noise with its own seed
    assert Sampling.of(_spec(law="pd", kP=1, kD=1)) is None
    assert Sampling.of(_spec(law="pd", kP=1, kD=1, rate=50.0)) == Sampling(50.0, 0, 0.0, 0)
    got = Sampling.of(_spec(law="pd", kP=1, kD=1, rate=50.0, delay=2, noise={"std": 1e-3, "seed": 7}))
    assert got == Sampling(50.0, 2, 1e-3, 7)
    assert got.as_dict() == {"rate": 50.0, "delay": 2, "noise_std": 1e-3, "seed": 7}  # summary.json's sampling


def test_gains_from_omega_xi_and_given_directly():
    # (15.40)-(15.41): kP = omega^2, kD = 2 xi omega; omega 3, xi 0.5 -> 9, 3
    kP, kD, kI = gains_for(_spec(law="ctc", omega=3, xi=0.5), 2)
    assert kP.shape == kD.shape == kI.shape == (2,)  # a scalar setting is one gain per joint
    np.testing.assert_array_equal(kP, [9.0, 9.0])
    np.testing.assert_array_equal(kD, [3.0, 3.0])
    np.testing.assert_array_equal(kI, [0.0, 0.0])
    # per-joint lists, and kD absent -> 0 (a pure P law)
    kP, kD, kI = gains_for(_spec(law="pid", kP=[4, 5], kI=[1, 2]), 2)
    np.testing.assert_array_equal(kP, [4.0, 5.0])
    np.testing.assert_array_equal(kD, [0.0, 0.0])
    np.testing.assert_array_equal(kI, [1.0, 2.0])
    kP, kD, _ = gains_for(_spec(law="pd", kP=[4, 5], kD=[1, 2]), 2)  # kD given: used as given
    np.testing.assert_array_equal(kD, [1.0, 2.0])


def test_law_of_keeps_saturate_and_stores_float_limits():
    # Law's limits and velocity rows are float arrays (N m, rad/s) even when given as integers
    law = law_of(_spec(law="ctc", omega=10, xi=1, saturate=True), 2, [10, 20])
    assert law.saturate is True and law.limits.dtype == np.float64 and law.limits.tolist() == [10.0, 20.0]
    assert law_of(_spec(law="ctc", omega=10, xi=1), 2, [10, 20]).saturate is False
    rows = law_of(_spec(law="qp", omega=10, xi=1), 2, [10, 20], [3, 4]).velocity_limits
    assert rows.dtype == np.float64 and rows.tolist() == [3.0, 4.0]


@pytest.mark.parametrize("bad", [dict(law="qp", omega=10, xi=1, saturate=True),
                                 dict(law="ctc", omega=10, xi=1, velocity_horizon=0.01),
                                 dict(law="ctc", omega=10, xi=1, velocity_limits=False)])
def test_qp_only_settings_refused_elsewhere(bad):
    with pytest.raises(ValueError):
        _spec(**bad)


# ---- the laws themselves, on a 2-joint toy model whose terms are all distinct --------------------
# D, H, G, C are written twice: as CasADi (the model the law sees) and as numpy (the reference), so
# each expected torque is the module docstring's formula evaluated independently by numpy.
def _D(q):
    return [[3.0 + ca.cos(q[1]), 0.5 + q[0]], [0.5 + q[0], 2.0]]


def _np_D(q):
    return np.array([[3.0 + np.cos(q[1]), 0.5 + q[0]], [0.5 + q[0], 2.0]])


def _np_H(q, qd):
    return np.array([qd[0] * qd[1] + np.sin(q[0]), 2.0 * qd[0] ** 2])


def _np_G(q):
    return np.array([5.0 * np.cos(q[0]), 7.0 + q[1]])


def _np_C(q, qd):
    return np.array([[0.3 * qd[1], qd[0]], [-qd[0], 0.2 * qd[1]]])


def _toy_model():
    q, qd = ca.SX.sym("q", 2), ca.SX.sym("qd", 2)
    D = ca.vertcat(ca.horzcat(*_D(q)[0]), ca.horzcat(*_D(q)[1]))
    H = ca.vertcat(qd[0] * qd[1] + ca.sin(q[0]), 2.0 * qd[0] ** 2)
    G = ca.vertcat(5.0 * ca.cos(q[0]), 7.0 + q[1])
    C = ca.vertcat(ca.horzcat(0.3 * qd[1], qd[0]), ca.horzcat(-qd[0], 0.2 * qd[1]))
    fn = SimpleNamespace(D=ca.Function("D", [q], [D]), H=ca.Function("H", [q, qd], [H]),
                         G=ca.Function("G", [q], [G]), C=ca.Function("C", [q, qd], [C]))
    return SimpleNamespace(nq=2, fn=fn)


KP, KD, KI = np.array([4.0, 9.0]), np.array([1.5, 3.0]), np.array([0.5, 2.0])
Q, QD = np.array([0.3, -0.7]), np.array([1.1, -0.4])
DES = (np.array([0.1, -0.2]), np.array([0.6, 0.25]), np.array([-1.3, 2.2]))  # q_d, qd_d, qdd_d
QC = np.array([10.0, -20.0])  # the plan's feedforward torque
T, PIECE = 0.25, 3  # the time and plan piece queried


def _reference_law(kind):
    """Q of (15.34), (15.97), (15.93) by numpy, e = q - q_d."""
    qdes, qddes, qdddes = DES
    e, ed = Q - qdes, QD - qddes
    fb = -KD * ed - KP * e
    if kind == "ctc":
        return _np_D(Q) @ (qdddes - KD * ed - KP * e) + _np_H(Q, QD) + _np_G(Q)
    if kind == "modified_pd":
        return _np_D(Q) @ qdddes + _np_C(Q, QD) @ qddes + _np_G(Q) + fb
    return fb


@pytest.mark.parametrize("kind", ["ctc", "modified_pd", "pd", "pid", "ff_pd"])
def test_law_sx_is_the_chapter_formula(kind):
    got = ca.Function("f", [], [law_sx(kind, _toy_model(), ca.DM(Q), ca.DM(QD), tuple(ca.DM(d) for d in DES),
                                       Gains(KP, KD))])()["o0"]
    np.testing.assert_allclose(np.array(got).ravel(), _reference_law(kind), rtol=1e-12, atol=1e-12)


def test_law_sx_refuses_an_unknown_law():
    with pytest.raises(ValueError, match="unknown law 'pdq'"):
        law_sx("pdq", _toy_model(), ca.DM(Q), ca.DM(QD), tuple(ca.DM(d) for d in DES), Gains(KP, KD))


def _controller(kind, *, kI=KI, limits=None, saturate=False):
    def at_the_query(value):  # the plan is read at the controller's own (t, piece), nothing else
        return lambda t, piece: value if (t, piece) == (T, PIECE) else pytest.fail(f"queried at {(t, piece)}")

    ref = SimpleNamespace(at=at_the_query(DES))
    return TrackingController(Law(kind, Gains(KP, KD, kI), limits, saturate), _toy_model(), ref, at_the_query(QC))


@pytest.mark.parametrize("kind, feedforward, aux", [("ctc", False, 0), ("modified_pd", False, 0), ("pd", False, 0),
                                                    ("ff_pd", True, 0), ("pid", True, 2)])
def test_tracking_controller_adds_feedforward_and_integral_by_law(kind, feedforward, aux):
    z = np.array([0.4, -0.8])  # the integral of e so far (pid's auxiliary state)
    ctrl = _controller(kind)
    got, zdot = ctrl(T, Q, QD, z, PIECE)
    # (15.91): pid = feedback + Q_c - kI int(e); (15.4)/(15.8) ff_pd = feedback + Q_c; the rest no Q_c
    want = _reference_law(kind) + (QC if feedforward else 0.0) - (KI * z if kind == "pid" else 0.0)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert ctrl.n_aux == aux
    if kind == "pid":
        np.testing.assert_allclose(zdot, Q - DES[0], rtol=0, atol=1e-15)  # d/dt int(e) = e = q - q_d
    else:
        assert zdot is None


def test_tracking_controller_without_ki_has_no_integral_action():
    got, _ = _controller("pid", kI=None)(T, Q, QD, np.array([0.4, -0.8]), PIECE)
    np.testing.assert_allclose(got, _reference_law("pid") + QC, rtol=1e-12, atol=1e-12)


def test_tracking_controller_clips_only_when_saturating_with_limits():
    free = _reference_law("ff_pd") + QC  # [8.45, -13.55] by hand from the numbers above
    lim = np.array([5.0, 30.0])          # clips joint 1 only, from both sides' rule |Q| <= lim
    got, _ = _controller("ff_pd", limits=lim, saturate=True)(T, Q, QD, None, PIECE)
    np.testing.assert_allclose(got, np.clip(free, -lim, lim), rtol=1e-12, atol=1e-12)
    assert got[0] == 5.0 and got[1] == free[1]
    got, _ = _controller("ff_pd", limits=np.array([5.0, 5.0]), saturate=True)(T, Q, QD, None, PIECE)
    np.testing.assert_allclose(got, [5.0, -5.0], rtol=0, atol=0)  # the lower bound is -lim
    got, _ = _controller("ff_pd", limits=lim, saturate=False)(T, Q, QD, None, PIECE)
    np.testing.assert_allclose(got, free, rtol=1e-12, atol=1e-12)
    got, _ = _controller("ff_pd", limits=None, saturate=True)(T, Q, QD, None, PIECE)
    np.testing.assert_allclose(got, free, rtol=1e-12, atol=1e-12)
