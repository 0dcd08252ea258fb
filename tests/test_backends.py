"""The simulation backends and the laws under non-default settings.

(a) The scipy simulation backend (``simulate: {backend: scipy}``: pipeline.sim.scipy_backend +
    pipeline.control.laws.TrackingController) with every law the schema allows, saturated or
    not. Reference: the compiled CasADi/CVODES backend (pipeline.sim.casadi_backend), which shares
    no integration or law code with it (pipeline/sim/runs.py docstring), on exercises 6 and 8.
(b) The laws on a mass-spring-damper, where the closed-loop error equation is linear and is
    solved by hand (PD to a set point, underdamped) or by the matrix exponential (scipy.linalg.expm,
    no pipeline code), and a saturated law whose torque stays on the limit (x = t^2 / 2 by hand).
(c) Several refined local optima (exercise 8 with 8 starts): the reported T* is the smallest
    verified one, whatever the start order. Reference: tests/reference/planar_2r.py (shooting on
    the switch times with scipy, no pipeline code).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest
import yaml
from scipy.linalg import expm

from pipeline.control.settings import Gains, Law
from pipeline.sim.settings import Integration
from tests.conftest import PROBLEMS

LAWS = [
    {"name": "ctc", "law": "ctc", "omega": 20, "xi": 1},
    {"name": "pd", "law": "pd", "kP": 400, "kD": 40},
    {"name": "ff_pd", "law": "ff_pd", "kP": 400, "kD": 40},
    {"name": "modified_pd", "law": "modified_pd", "omega": 20, "xi": 1},
    {"name": "pid", "law": "pid", "kP": 400, "kD": 40, "kI": 1000},
    {"name": "ctc_sat", "law": "ctc", "omega": 20, "xi": 1, "saturate": True},
    {"name": "pd_sat", "law": "pd", "kP": 400, "kD": 40, "saturate": True},
    {"name": "ff_pd_sat", "law": "ff_pd", "kP": 400, "kD": 40, "saturate": True},
    {"name": "modified_pd_sat", "law": "modified_pd", "omega": 20, "xi": 1, "saturate": True},
    {"name": "pid_sat", "law": "pid", "kP": 400, "kD": 40, "kI": 1000, "saturate": True},
]


# the 2R arm's scipy runs call the law from Python at every step: a subset of the laws there
# (each still covers a distinct term: H and D of ctc, C qd_d of modified_pd, the integral, a clip)
LAWS_2R = ("ctc", "modified_pd", "pid", "ff_pd_sat", "pd_sat")


def _problem(name: str, backend: str, track: bool = True, **optimal_cfg):
    from pipeline.loading import load_problem

    d = yaml.safe_load((PROBLEMS / f"{name}.yaml").read_text())
    d.pop("chapter", None)
    laws = LAWS if name != "exercise_08" else [c for c in LAWS if c["name"] in LAWS_2R]
    d["stages"] = {"optimal": {"cubic": False}}
    if track:
        d["stages"].update(replay={"plant": "perturbed"}, track={"controllers": laws})
    d["config"] = {"optimal": optimal_cfg} if optimal_cfg else {}
    if name == "exercise_08":
        d["config"]["simulate"] = {"rtol": 1e-10, "atol": 1e-11, "samples": 100}
    p = load_problem(d)
    if backend != p.config.simulate.backend:
        p.config = p.config.model_copy(update={"simulate": p.config.simulate.model_copy(update={"backend": backend})})
    return p


@lru_cache(maxsize=None)
def _run(name: str, backend: str):
    from pipeline.runner import run_problem

    r = run_problem(_problem(name, backend))
    assert all(s.status in ("ok", "warning") for s in r.stages.values()), {k: s.message for k, s in r.stages.items()}
    return r


@pytest.mark.parametrize("name", ["exercise_06", "exercise_08"])
def test_scipy_backend_matches_casadi_for_every_law(name):
    # reference: the CasADi/CVODES backend (independent integrator and law code). Exercise 6 at
    # rtol 1e-12: they agree to ~1e-8 relative, so rtol 1e-6 + atol 1e-9. Exercise 8 at rtol 1e-10
    # (for time): measured gaps up to 7e-7 (saturated PD, qd), 1e-8 elsewhere, scaling with rtol
    # (1e-12: <= 8e-9), so rtol 1e-5 + atol 2e-6. The errors themselves are 1e-3..1, and a changed
    # term or sign of a law moves them by far more than these tolerances
    rtol, atol = (1e-6, 1e-9) if name == "exercise_06" else (1e-5, 2e-6)
    ca_, sp = _run(name, "casadi"), _run(name, "scipy")
    assert sp.problem.config.simulate.backend == "scipy" and ca_.problem.config.simulate.backend == "casadi"
    keys = [k for k in ca_.answers if "final_error" in k or "peak_torque" in k]
    # every law (and the open-loop replay) answered on both backends
    for c in LAWS:
        if name != "exercise_08" or c["name"] in LAWS_2R:
            assert f"{c['name']}_final_error_q" in keys
    assert "open_loop_final_error_q" in keys
    bad = {}
    for k in keys:
        a, b = np.asarray(ca_.answers[k], float), np.asarray(sp.answers[k], float)
        if not np.allclose(b, a, rtol=rtol, atol=atol):
            bad[k] = (a.tolist(), b.tolist())
    assert not bad, bad


@pytest.mark.parametrize("name", ["exercise_06", "exercise_08"])
def test_saturated_laws_respect_the_limits_on_scipy_backend(name):
    # reference: the torque limits of the problem file (120 N m; 100 N m per joint): a saturated
    # law clips Q to them (laws.py docstring); the unsaturated PD with kP = 400 and errors of
    # ~0.1 rad needs more than the limits at some instant on these time-optimal plans
    sp = _run(name, "scipy")
    limits = np.asarray(sp.problem.limits, float)
    for c in LAWS:
        if name == "exercise_08" and c["name"] not in LAWS_2R:
            continue
        peak = np.atleast_1d(np.asarray(sp.answers[f"{c['name']}_peak_torque"], float))
        if c.get("saturate"):
            assert np.all(peak <= limits * (1 + 1e-12)), (c["name"], peak)
    assert np.any(np.atleast_1d(sp.answers["ctc_peak_torque"]) > limits * (1 + 1e-3))


# ---- (b) closed forms on a mass-spring-damper --------------------------------------------------
class _Ref:
    """q_d(t) = a + b sin(w t): (q_d, qd_d, qdd_d) as (1,) arrays."""

    def __init__(self, a, b, w):
        self.a, self.b, self.w = a, b, w

    def at(self, t, piece=None):
        a, b, w = self.a, self.b, self.w
        return (np.array([a + b * math.sin(w * t)]), np.array([b * w * math.cos(w * t)]),
                np.array([-b * w * w * math.sin(w * t)]))


class _Feedforward:
    """Q_c(t) = m qdd_d + c qd_d + k q_d: the exact inverse dynamics of _Ref on the model."""

    def __init__(self, ref, m, c, k):
        self.ref, self.m, self.c, self.k = ref, m, c, k

    def __call__(self, t, piece=None):
        q, qd, qdd = self.ref.at(t)
        return self.m * qdd + self.c * qd + self.k * q


M, C, K = 1.0, 0.5, 2.0
KP, KD, KI = 30.0, 4.0, 20.0


def _simulate(law, ref, schedule, x0, T, *, c=C, limits=None, saturate=False, kI=0.0):
    from pipeline.control.laws import TrackingController
    from pipeline.robots.textbook import MassSpringDamper
    from pipeline.sim.scipy_backend import simulate

    robot = MassSpringDamper({"m": M, "c": c, "k": K})
    ctrl = TrackingController(Law(law, Gains([KP], [KD], [kI]), limits, saturate), robot, ref, schedule)
    traj = simulate(robot, np.asarray(x0, float), np.array([0.0, T]), ctrl, Integration(1e-12, 1e-13, 50))
    q, qd = traj.final()
    return float(q[0]), float(qd[0])


def test_pd_to_a_set_point_hand_closed_form():
    # reference (hand): m x'' + c x' + k x = -kD x' - kP (x - xd), x(0) = x'(0) = 0, xd = 1:
    # x'' + a x' + b x = kP xd / m with a = (c + kD)/m = 4.5, b = (k + kP)/m = 32 (underdamped):
    # x = xs + e^{-s t} (A cos(wd t) + B sin(wd t)), xs = kP xd/(k + kP), s = a/2, wd = sqrt(b - s^2),
    # A = -xs, B = s A / wd (from x(0) = 0, x'(0) = 0)
    T, xd = 0.7, 1.0
    a, b = (C + KD) / M, (K + KP) / M
    xs, s = KP * xd / (K + KP), a / 2
    wd = math.sqrt(b - s * s)
    A, B = -xs, s * (-xs) / wd
    x = xs + math.exp(-s * T) * (A * math.cos(wd * T) + B * math.sin(wd * T))
    v = math.exp(-s * T) * ((-s * A + wd * B) * math.cos(wd * T) + (-s * B - wd * A) * math.sin(wd * T))
    q, qd = _simulate("pd", _Ref(xd, 0.0, 1.0), None, [0.0, 0.0], T)
    assert q == pytest.approx(x, rel=1e-9, abs=1e-11)
    assert qd == pytest.approx(v, rel=1e-9, abs=1e-11)


def _expm_final(Acl, e0, T):
    return expm(np.asarray(Acl, float) * T) @ np.asarray(e0, float)


@pytest.mark.parametrize("law", ["ctc", "ff_pd", "modified_pd", "pid"])
def test_tracking_error_equations_by_matrix_exponential(law):
    # reference: with model = plant the error e = q - q_d obeys a linear ODE (derived by hand
    # from the laws of pipeline/control/laws.py's docstring), solved by scipy's expm:
    #   ctc          e'' + kD e' + kP e = 0                                (15.34)
    #   ff_pd        m e'' + (c + kD) e' + (k + kP) e = 0                   Q_c = inverse dynamics
    #   modified_pd  m e'' + kD e' + kP e = 0   (c = 0: D qdd_d + G(q) cancels m qdd_d + k q) (15.97)
    #   pid          m e'' + (c + kD) e' + (k + kP) e + kI z = 0, z' = e    (15.91), - kI
    ref = _Ref(0.2, 0.3, 3.0)
    c = 0.0 if law == "modified_pd" else C
    ff = _Feedforward(ref, M, c, K)
    qd0, vd0, _ = ref.at(0.0)
    e0 = [0.1 - qd0[0], -0.4 - vd0[0]]
    T = 0.9
    if law == "ctc":
        Acl, z = [[0, 1], [-KP, -KD]], e0
    elif law == "ff_pd":
        Acl, z = [[0, 1], [-(K + KP) / M, -(C + KD) / M]], e0
    elif law == "modified_pd":
        Acl, z = [[0, 1], [-KP / M, -KD / M]], e0
    else:
        Acl, z = [[0, 1, 0], [-(K + KP) / M, -(C + KD) / M, -KI / M], [1, 0, 0]], e0 + [0.0]
    e_T = _expm_final(Acl, z, T)
    q, qd = _simulate(law, ref, ff, [0.1, -0.4], T, c=c, kI=KI if law == "pid" else 0.0)
    qdT, vdT, _ = ref.at(T)
    assert q - qdT[0] == pytest.approx(e_T[0], rel=1e-8, abs=1e-11)
    assert qd - vdT[0] == pytest.approx(e_T[1], rel=1e-8, abs=1e-11)


def test_saturated_law_on_the_limit_hand_closed_form():
    # reference (hand): m = 1, c = k = 0, set point 1 from rest, limit 1 N, kP = 30, kD = 4: the
    # PD demand kP (1 - x) - kD x' stays above 1 on [0, 0.5] (x <= 1/8, x' <= 1/2 there), so
    # Q = +1 throughout: x = t^2 / 2, x' = t; without saturation the demand is used instead.
    from pipeline.control.laws import TrackingController
    from pipeline.robots.textbook import MassSpringDamper
    from pipeline.sim.scipy_backend import simulate

    robot = MassSpringDamper({"m": 1.0})
    T = 0.5
    outs = {}
    for sat in (True, False):
        ctrl = TrackingController(Law("pd", Gains([KP], [KD], [0.0]), np.array([1.0]), sat), robot, _Ref(1.0, 0.0, 1.0),
                                  None)
        q, qd = simulate(robot, np.zeros(2), np.array([0.0, T]), ctrl, Integration(1e-12, 1e-13, 20)).final()
        outs[sat] = (float(q[0]), float(qd[0]))
    assert outs[True][0] == pytest.approx(T**2 / 2, rel=1e-10)
    assert outs[True][1] == pytest.approx(T, rel=1e-10)
    assert outs[False][0] > 2 * T**2 / 2  # unsaturated: the demand is ~30 N at first


# ---- (c) several refined local optima ----------------------------------------------------------
@lru_cache(maxsize=None)
def _ex08_reference():
    from tests.reference import planar_2r

    return planar_2r.time_optimal()


@pytest.mark.parametrize("order", ["as_given", "reversed"])
def test_reported_T_star_is_the_smallest_verified_local_optimum(monkeypatch, order):
    # reference: tests/reference/planar_2r.py (T* = 0.39984265136..., structure Q1 +-, Q2 +-+,
    # scipy shooting); with 8 starts and a 5 % refine margin exercise 8 refines two structures,
    # +-/+-+ (the optimum) and +-+/-+- (T ~ 0.4038 > T*): the smaller must be kept in either start order
    import pipeline.optimal.solve as solve
    from pipeline.runner import run_problem

    if order == "reversed":
        orig = solve.initial_guesses
        monkeypatch.setattr(solve, "initial_guesses", lambda *a, **k: list(reversed(orig(*a, **k))))
    p = _problem("exercise_08", "casadi", track=False, multistart=8, refine_margin=0.05, workers=1)
    r = run_problem(p, stages=["optimal"])
    s = r.stages["optimal"].summary
    optima = [o["T"] for o in s["local_optima"]]
    assert len(optima) >= 2, s["local_optima"]
    assert max(optima) > min(optima) * (1 + 1e-3)   # genuinely different optima
    ref = _ex08_reference()
    assert r.answers["T_star"] == pytest.approx(ref["T_star"], rel=1e-9)
    assert r.answers["T_star"] == pytest.approx(min(optima), rel=0, abs=1e-15)
    assert s["pattern"] == "+-/+-+"
    assert s["pmp"]["ok"]
    np.testing.assert_allclose(r.answers["switch_times_q2"], ref["switch_times_q2"], rtol=1e-7, atol=0)


# ---- (d) every law on the 2R arm against a numpy reference closed loop ---------------------------
class _Ref2:
    """q_d(t) = a + b sin(w t) per joint, (2,) arrays."""

    a, b, w = np.array([0.3, -0.4]), np.array([0.5, 0.7]), np.array([3.0, 5.0])

    def at(self, t, piece=None):
        a, b, w = self.a, self.b, self.w
        return a + b * np.sin(w * t), b * w * np.cos(w * t), -b * w * w * np.sin(w * t)


def _C2(q, qd, m2=1.0, l1=1.0, l2=1.0):
    # Christoffel form of the 2R Coriolis matrix by hand (C qd = H of tests/reference/planar_2r.py):
    # h = m2 l1 l2 sin q2: C = [[-h qd2, -h (qd1 + qd2)], [h qd1, 0]]
    h = m2 * l1 * l2 * math.sin(q[1])
    return np.array([[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]])


KP2, KD2, KI2, LIM2 = np.array([60.0, 90.0]), np.array([12.0, 15.0]), np.array([30.0, 40.0]), np.array([25.0, 3.0])


def _reference_2r(law, saturate, x0, T):
    """Closed loop with numpy dynamics (tests/reference/planar_2r.make_model) and the laws written
    out from the chapter's equations (15.34), (15.93), (15.4), (15.97), (15.91) with e = q - q_d
    and the stabilising signs; scipy DOP853. No pipeline code."""
    from scipy.integrate import solve_ivp

    from tests.reference import planar_2r

    mdl, ref = planar_2r.make_model(), _Ref2()

    def Qc(t):  # feedforward: the model's inverse dynamics along q_d
        q, qd, qdd = ref.at(t)
        return mdl.D(q) @ qdd + mdl.H(q, qd) + mdl.G(q)

    def rhs(t, y):
        q, qd, z = y[:2], y[2:4], y[4:]
        qdes, qddes, qdddes = ref.at(t)
        e, ed = q - qdes, qd - qddes
        fb = -KD2 * ed - KP2 * e
        Q = {"ctc": lambda: mdl.D(q) @ (qdddes - KD2 * ed - KP2 * e) + mdl.H(q, qd) + mdl.G(q),
             "pd": lambda: fb,
             "ff_pd": lambda: Qc(t) + fb,
             "modified_pd": lambda: mdl.D(q) @ qdddes + _C2(q, qd) @ qddes + mdl.G(q) + fb,
             "pid": lambda: Qc(t) + fb - KI2 * z}[law]()
        if saturate:
            Q = np.clip(Q, -LIM2, LIM2)
        qdd = np.linalg.solve(mdl.D(q), Q - mdl.H(q, qd) - mdl.G(q))
        return np.concatenate([qd, qdd, e])

    sol = solve_ivp(rhs, (0.0, T), np.concatenate([x0, np.zeros(2)]), method="DOP853", rtol=1e-12, atol=1e-13)
    assert sol.success
    return sol.y[:4, -1]


@pytest.mark.parametrize("saturate", [False, True], ids=["plain", "saturated"])
@pytest.mark.parametrize("law", ["ctc", "pd", "ff_pd", "modified_pd", "pid"])
def test_every_law_on_the_2r_arm_against_numpy_reference(law, saturate):
    # reference: _reference_2r (numpy 2R dynamics of tests/reference/planar_2r.py, laws written out
    # by hand, scipy DOP853 at rtol 1e-12); both integrate the same ODE (the pipeline at rtol
    # 1e-10): agreement to 1e-7 relative, 1e-8 absolute
    from pipeline.control.laws import TrackingController
    from pipeline.robots.textbook import Planar2R
    from pipeline.sim.scipy_backend import simulate
    from tests.reference import planar_2r

    robot = Planar2R({"m1": 1.0, "m2": 1.0, "l1": 1.0, "l2": 1.0})
    mdl, ref = planar_2r.make_model(), _Ref2()

    def Qc(t, piece=None):
        q, qd, qdd = ref.at(t)
        return mdl.D(q) @ qdd + mdl.H(q, qd) + mdl.G(q)

    x0, T = np.array([0.45, -0.2, 1.0, 2.0]), 0.35
    ctrl = TrackingController(Law(law, Gains(KP2, KD2, KI2 if law == "pid" else np.zeros(2)), LIM2, saturate), robot, ref, Qc)
    q, qd = simulate(robot, x0, np.array([0.0, T]), ctrl, Integration(1e-10, 1e-11, 5)).final()
    expected = _reference_2r(law, saturate, x0, T)
    np.testing.assert_allclose(np.concatenate([q, qd]), expected, rtol=1e-7, atol=1e-8)
    if saturate:  # the limits bite: the unsaturated reference ends elsewhere (not a vacuous clip)
        assert np.max(np.abs(_reference_2r(law, False, x0, T) - expected)) > 1e-3


def test_gains_from_omega_xi_and_direct():
    # reference (hand): (15.40)-(15.41) kP = omega^2, kD = 2 xi omega: omega = 20, xi = 1 -> 400, 40;
    # omega = 3, xi = 0.5 -> 9, 3; given directly they pass through, kD and kI default to 0
    from types import SimpleNamespace

    from pipeline.control.laws import gains_for

    kP, kD, kI = gains_for(SimpleNamespace(omega=20, xi=1, kP=None, kD=None, kI=None), 2)
    np.testing.assert_allclose([kP, kD, kI], [[400, 400], [40, 40], [0, 0]], rtol=1e-15, atol=0)
    kP, kD, kI = gains_for(SimpleNamespace(omega=[20, 3], xi=[1, 0.5], kP=None, kD=None, kI=[5, 6]), 2)
    np.testing.assert_allclose([kP, kD, kI], [[400, 9], [40, 3], [5, 6]], rtol=1e-15, atol=0)
    kP, kD, kI = gains_for(SimpleNamespace(omega=None, xi=None, kP=[7, 8], kD=None, kI=None), 2)
    np.testing.assert_allclose([kP, kD, kI], [[7, 8], [0, 0], [0, 0]], rtol=1e-15, atol=0)
