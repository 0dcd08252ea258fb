"""Pontryagin check (pipeline.optimal.pmp) against closed forms and independent references.

References: the double integrator and the harmonic oscillator in closed form (derived below);
the one-link arm's T* from the energy integral in tests/reference/one_link.py; the 2R costate
from tests/reference/planar_2r.py (scipy fsolve on the switch times, complex-step Jacobians,
no pipeline code).
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.optimal.bangbang import Structure, detect, refine
from pipeline.optimal.direct import solve_direct
from pipeline.optimal.pmp import PMPCheck, verify_bang_bang
from pipeline.robots.textbook import InvertedPendulum, MassSpringDamper, Planar2R
from tests.reference import one_link as ref1
from tests.reference import planar_2r as ref2


def _structure(signs, durations) -> Structure:
    s = np.asarray(signs, float)
    return Structure(s.reshape(len(durations), -1), np.asarray(durations, float), True)


def _solve(robot, x0, xf, limits) -> Structure:
    """ocp -> detect -> refine with the settings of configs/default.yaml, as stages/optimal.py."""
    direct = solve_direct(robot, x0, xf, limits, N=60, M=4, tol=1e-9, max_iter=1000)
    guess = detect(direct, limits, sat_tol=1e-3, max_transition=2)
    assert guess.bang_bang, guess.message
    refined = refine(robot, x0, xf, limits, guess, steps=800, tol=1e-13)
    assert refined.success, refined.status
    return refined.structure


def _report(label, c: PMPCheck):
    print(f"\n[{label}] T={c.T:.12g} mu={np.array2string(c.costate_final, precision=8)} "
          f"residual_switch={c.residual_switch:.2e} hamiltonian_max_dev={c.hamiltonian_max_dev:.2e} "
          f"sign_agreement={c.sign_agreement:.4f} cond={c.condition_number:.3g} "
          f"final_state_error={c.final_state_error:.2e}\n  {c.message}")


# ---- (1) double integrator ------------------------------------------------------------------
DI = MassSpringDamper({"m": 1.0})           # x'' = u  (m = 1, c = k = 0)
DI_X0, DI_XF = np.zeros(2), np.array([1.0, 0.0])


def test_double_integrator_closed_form():
    # Rest-to-rest 0 -> 1 with |u| <= 1: u = +1 on [0, 1), -1 on [1, 2], T = 2 (closed form:
    # accelerate to the midpoint x = 1/2 in t = 1, brake symmetrically).
    # Costate, with f = [x2, u], df/dx = [[0, 1], [0, 0]]:
    #   lambda1' = 0            -> lambda1 = mu1
    #   lambda2' = -lambda1     -> lambda2(t) = mu2 + mu1 (T - t)
    # phi = lambda2. Switch at t = 1: mu2 + mu1 = 0. H(T) = 1 + mu1 x2(T) + mu2 u(T-) = 1 - mu2 = 0
    # (x2(T) = 0, u(T-) = -1) -> mu2 = 1, mu1 = -1, lambda2 = t - 1: negative before the switch
    # (u = +1 = -sign(phi)) and positive after (u = -1). H(0) = 1 + lambda2(0) * 1 = 0.
    c = verify_bang_bang(DI, DI_X0, _structure([[1], [-1]], [1.0, 1.0]), [1.0], xf=DI_XF)
    _report("double integrator", c)
    assert c.ok, c.message
    np.testing.assert_allclose(c.costate_final, [-1.0, 1.0], rtol=0, atol=1e-10)
    assert c.T == pytest.approx(2.0, abs=1e-15)
    assert c.residual_switch < 1e-12 and c.hamiltonian_max_dev < 1e-10
    assert c.sign_agreement == 1.0 and not c.missed_switches and not c.extra_switches
    assert c.final_state_error < 1e-10


# ---- (2) a wrong structure ------------------------------------------------------------------
def test_moved_switch_is_flagged_double_integrator():
    # switch at 1.1 instead of 1 (T = 2 kept): x(T) = (1.19, 0.2) by hand, so it misses the goal
    wrong = _structure([[1], [-1]], [1.1, 0.9])
    c = verify_bang_bang(DI, DI_X0, wrong, [1.0], xf=DI_XF)
    assert not c.ok
    assert c.final_state_error == pytest.approx(0.2, rel=1e-9)
    assert "misses the goal" in c.message
    # Without the goal it is still an extremal (of the endpoint it does reach): any one-switch
    # bang-bang schedule of x'' = u is. This is why verify_bang_bang takes xf.
    assert verify_bang_bang(DI, DI_X0, wrong, [1.0]).ok


ONE_LINK = InvertedPendulum({"m": 1.0, "l": 1.0})
OL_X0, OL_XF, OL_LIM = np.array([np.pi / 4, 0.0]), np.array([-np.pi / 4, 0.0]), np.array([120.0])

TWO_R = Planar2R({"m1": 1.0, "m2": 1.0, "l1": 1.0, "l2": 1.0})
R2_X0, R2_XF, R2_LIM = np.zeros(4), np.array([np.pi / 2, 0.0, 0.0, 0.0]), np.array([100.0, 100.0])


@pytest.fixture(scope="module")
def one_link_structure():
    return _solve(ONE_LINK, OL_X0, OL_XF, OL_LIM)


@pytest.fixture(scope="module")
def two_r_structure():
    return _solve(TWO_R, R2_X0, R2_XF, R2_LIM)


def _move_first_switch(s: Structure, factor: float) -> Structure:
    d = s.durations.copy()
    shift = (factor - 1.0) * d[0]
    d[0] += shift
    d[1] -= shift
    assert d[1] > 0
    return Structure(s.signs, d, True)


@pytest.mark.parametrize("case", ["one_link", "two_r"])
def test_moved_switch_is_flagged_robots(case, one_link_structure, two_r_structure):
    robot, x0, xf, lim, s = {
        "one_link": (ONE_LINK, OL_X0, OL_XF, OL_LIM, one_link_structure),
        "two_r": (TWO_R, R2_X0, R2_XF, R2_LIM, two_r_structure)}[case]
    c = verify_bang_bang(robot, x0, _move_first_switch(s, 1.1), lim, xf=xf)
    assert not c.ok and c.final_state_error > 1e-3, c.message


# ---- (3) exercise 6, one-link arm -----------------------------------------------------------
def test_one_link_arm(one_link_structure):
    c = verify_bang_bang(ONE_LINK, OL_X0, one_link_structure, OL_LIM, xf=OL_XF)
    _report("one-link arm", c)
    assert c.ok, c.message
    # T* against the energy-integral quadrature of the reference (independent of the pipeline)
    assert c.T == pytest.approx(ref1.time_optimal()["T_star"], rel=1e-9)
    assert c.residual_switch < 1e-10 and c.hamiltonian_max_dev < 1e-9
    # Q = -120 first (towards -45 deg): phi = lambda2 / (m l^2) > 0 on [0, t_s)
    assert one_link_structure.signs[0, 0] == -1


# ---- (4) 2R arm, exercise 8 -----------------------------------------------------------------
def test_two_r_arm_pipeline_solution(two_r_structure):
    c = verify_bang_bang(TWO_R, R2_X0, two_r_structure, R2_LIM, xf=R2_XF)
    _report("2R arm (ocp+detect+refine)", c)
    assert c.ok, c.message
    assert c.residual_switch < 1e-9 and c.hamiltonian_max_dev < 1e-9
    # PMP is necessary only: it cannot tell a local from the global optimum. The reference's
    # structure (Q1 +-, Q2 +-+) is the best one known (its candidate_search), so no extremal
    # found by the pipeline may be faster.
    assert c.T >= ref2.time_optimal()["T_star"] - 1e-9


def test_two_r_arm_reference_structure_costate():
    r = ref2.time_optimal()
    ev = sorted([(t, 0) for t in r["switch_times_q1"]] + [(t, 1) for t in r["switch_times_q2"]])
    signs = [np.array([1.0, 1.0])]
    for _, i in ev:
        signs.append(signs[-1] * np.where(np.arange(2) == i, -1.0, 1.0))
    guess = _structure(signs, np.diff([0.0] + [t for t, _ in ev] + [r["T_star"]]))
    exact = refine(TWO_R, R2_X0, R2_XF, R2_LIM, guess, steps=800, tol=1e-13).structure
    c = verify_bang_bang(TWO_R, R2_X0, exact, R2_LIM, xf=R2_XF)
    _report("2R arm (reference structure, refined)", c)
    assert c.ok, c.message
    assert c.T == pytest.approx(r["T_star"], rel=1e-9)
    # lambda(T) of the reference: fsolve switch times (DOP853) + complex-step costate sweep;
    # the two agree to the switch-time accuracy (RK4 refine vs DOP853 fsolve, ~1e-10)
    np.testing.assert_allclose(c.costate_final, ref2.pmp_verification()["lambda_T"], rtol=1e-6, atol=0)


# ---- diagnostics on constructed cases ---------------------------------------------------------
def test_missed_pulse_harmonic_oscillator():
    # x'' + x = u: lambda2'' = -lambda2, so phi = lambda2 = a sin(t - t_s) vanishes every pi s.
    # One switch at t = 1 but T = 4.5 > 1 + pi: the switch at 1 + pi is missing.
    osc = MassSpringDamper({"m": 1.0, "k": 1.0})
    c = verify_bang_bang(osc, np.zeros(2), _structure([[1], [-1]], [1.0, 3.5]), [1.0])
    assert not c.ok
    assert len(c.missed_switches) == 1 and c.missed_switches[0][0] == 0
    assert c.missed_switches[0][1] == pytest.approx(1 + np.pi, abs=1e-6)
    assert c.sign_agreement < 0.95


def test_extra_switch_double_integrator():
    # phi = lambda2 is linear in t for x'' = u: it cannot vanish at both t = 1 and t = 2
    c = verify_bang_bang(DI, DI_X0, _structure([[1], [-1], [1]], [1.0, 1.0, 0.5]), [1.0])
    assert not c.ok
    assert c.residual_switch > 0.1
    assert c.extra_switches  # a torque switch where phi keeps its sign


def test_abnormal_case_is_reported_not_raised():
    # x(0) = (0, -0.5), u = +1 on [0, 0.5), -1 on [0.5, 1.5]: the switch row [T - t_s, 1] = [1, 1]
    # and the H(T) row [x2(T), u(T-)] = [-1, -1] are parallel; mu = (-1, 1)/sqrt(2) with
    # lambda0 = 0 satisfies every condition (phi = (t - 0.5)/sqrt(2)): an abnormal extremal.
    c = verify_bang_bang(DI, np.array([0.0, -0.5]), _structure([[1], [-1]], [0.5, 1.0]), [1.0])
    assert not c.ok and "abnormal" in c.message and "ill-conditioned" in c.message
    assert c.condition_number > 1e10
    np.testing.assert_allclose(c.costate_final, np.array([-1.0, 1.0]) / np.sqrt(2), atol=1e-8)
    assert c.sign_agreement == 1.0 and c.hamiltonian_max_dev < 1e-10


def test_underdetermined_is_reported_not_raised():
    c = verify_bang_bang(DI, DI_X0, _structure([[1]], [1.0]), [1.0])
    assert not c.ok and "not unique" in c.message and c.condition_number == np.inf


def test_bad_input_is_rejected():
    with pytest.raises(ValueError, match="limits"):
        verify_bang_bang(DI, DI_X0, _structure([[1], [-1]], [1.0, 1.0]), [-1.0])
    with pytest.raises(ValueError, match="x0"):
        verify_bang_bang(DI, np.zeros(3), _structure([[1], [-1]], [1.0, 1.0]), [1.0])
