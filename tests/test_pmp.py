"""Pontryagin check (pipeline.optimal.pmp) against closed forms and independent references.

References: the double integrator and the harmonic oscillator in closed form (derived below);
the one-link arm's T* from the energy integral in tests/reference/one_link.py; the 2R costate
from tests/reference/planar_2r.py (scipy fsolve on the switch times, complex-step Jacobians,
no pipeline code); exercise 9's schedule from tests/reference/planar_pr.py (scipy shooting).

A double integrator with non-unit mass and limit gives every number by hand: m x'' = u, |u| <= U:
f = [v, u/m], B = [0, 1/m], the costate lambda1 = mu1, lambda2(t) = mu2 + mu1 (T - t), so
Phi(t, T) = [[1, 0], [T - t, 1]], phi(t) = lambda2(t) / m and H(t) = 1 + mu1 v(t) + lambda2(t) u(t) / m.
The check's conditions (pmp module docstring) are then rows B^T Phi(t_s, T) = [(T - t_s)/m, 1/m]
with right-hand side 0 per switch and f(x(T), u(T-)) with -1 for H(T) = 0, solved by least squares
after scaling rows to unit length and equilibrating columns; everything the check reports follows
from that mu in closed form.

The verdict's thresholds (SWITCH_TOL, HAMILTONIAN_TOL, SIGN_TOL with its window, FINAL_STATE_TOL)
are pinned on exact schedules: a switch moved by 1e-3 s must fail with the named faults, one moved
by 1e-9 s must still pass, and the final-state threshold is bracketed from both sides by the
reference's own replay.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest

from pipeline.optimal.bangbang import detect, refine
from pipeline.optimal.direct import solve_direct
from pipeline.optimal.pmp import PMPCheck, _clean_phases, _probe_offset, _schedule, verify_bang_bang
from pipeline.optimal.structure import Structure
from pipeline.robots import build_robot
from pipeline.robots.chain import ChainRobot
from pipeline.robots.textbook import InvertedPendulum, MassSpringDamper, Planar2R, PlanarPR
from tests.reference import one_link, planar_pr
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


# ---- a double integrator with non-unit mass and limit, every number by hand --------------------------

M, U = 2.0, 3.0
A = U / M  # acceleration at the limit


def _mass(kind="textbook"):
    if kind == "textbook":
        return build_robot("mass_spring_damper", {"m": M})
    return ChainRobot.from_spec({"links": [{"type": "prismatic", "axis": "x", "mass": M}], "gravity": [0, 0, -9.81]})


def _lsq(rows, rhs):
    """The check's least squares: rows to unit length, columns equilibrated (module docstring)."""
    Am, b = np.array(rows, float), np.array(rhs, float)
    rn = np.linalg.norm(Am, axis=1)
    Am, b = Am / rn[:, None], b / rn
    cn = np.linalg.norm(Am, axis=0)
    sv = np.linalg.svd(Am / cn, compute_uv=False)
    y = np.linalg.lstsq(Am / cn, b, rcond=None)[0]
    return y / cn, sv[0] / sv[-1]


@pytest.mark.parametrize("kind", ["textbook", "chain"])
def test_square_extremal_by_hand(kind):
    # rest to rest over d = 3: T = 2 sqrt(m d / U) = 2 sqrt(2), switch at T / 2; mu = (-2m/(U T), m/U)
    d, grid = 3.0, 201
    T = 2 * np.sqrt(M * d / U)
    x0, xf = np.array([1.0, 0.0]), np.array([1.0 + d, 0.0])
    c = verify_bang_bang(_mass(kind), x0, Structure(np.array([[1], [-1]]), np.array([T / 2, T / 2]), True), [U],
                         xf=xf, grid=grid)
    assert c.ok, c.message
    np.testing.assert_allclose(c.costate_final, [-2 * M / (U * T), M / U], rtol=1e-9)
    _, cond = _lsq([[(T / 2) / M, 1 / M], [0.0, -U / M]], [0.0, -1.0])
    assert c.condition_number == pytest.approx(cond, rel=1e-9)
    assert c.T == pytest.approx(T, rel=1e-15) and c.window == pytest.approx(2 * T / (grid - 1), rel=1e-15)
    assert c.residual_switch < 1e-10 and c.hamiltonian_max_dev < 1e-10 and c.sign_agreement == 1.0
    assert c.final_state_error < 1e-10 and not c.missed_switches and not c.extra_switches
    assert c.message.startswith("PMP verified: 1 switch conditions + H(T)=0 for 2 unknowns (cond ")
    assert ("; square: these hold by construction, the sign and goal tests discriminate), normal multiplier; "
            in c.message)
    assert f"on {grid} points" in c.message and "0 missed / 0 extra switches" in c.message
    assert c.integrator == ("CVODES" if kind == "textbook" else
                            "RK6 on Pinocchio's ABA derivatives, one step per test-grid hop")


def test_overdetermined_wrong_structure_every_figure_by_hand():
    # u = +U, -U, +U for 1, 1, 0.5 s from rest: v = 1.5 t, then 1.5 (2 - t), then 1.5 (t - 2); v(T) = 0.75.
    # Two switch rows and the H row: 3 conditions for 2 unknowns, solved in the least-squares sense
    T, grid = 2.5, 101
    c = verify_bang_bang(_mass(), np.zeros(2), Structure(np.array([[1], [-1], [1]]), np.array([1.0, 1.0, 0.5]), True),
                         [U], grid=grid)
    mu, cond = _lsq([[(T - 1) / M, 1 / M], [(T - 2) / M, 1 / M], [0.75, 1.0 * U / M]], [0.0, 0.0, -1.0])
    np.testing.assert_allclose(c.costate_final, mu, rtol=1e-8)
    assert c.condition_number == pytest.approx(cond, rel=1e-8)

    def phi(t):
        return (mu[1] + mu[0] * (T - t)) / M

    tg = np.linspace(0.0, T, grid)
    phase = np.clip(np.searchsorted([0.0, 1.0, 2.0, 2.5], tg, side="right") - 1, 0, 2)
    u = np.array([U, -U, U])[phase]
    v = np.where(tg < 1, A * tg, np.where(tg < 2, A * (2 - tg), A * (tg - 2)))
    H = 1 + mu[0] * v + (mu[1] + mu[0] * (T - tg)) * u / M
    assert c.hamiltonian_max_dev == pytest.approx(np.max(np.abs(H)), rel=1e-7)
    scale = np.max(np.abs(phi(tg)))
    assert c.residual_switch == pytest.approx(max(abs(phi(1.0)), abs(phi(2.0))) / scale, rel=1e-7)
    window = 2 * T / (grid - 1)
    mask = (np.abs(tg - 1.0) > window) & (np.abs(tg - 2.0) > window)
    agree = (np.sign(u) == -np.sign(phi(tg))) & mask
    assert c.sign_agreement == agree.sum() / mask.sum()
    # phi is linear: one zero, at t0 = T + mu2 / mu1; a switch is extra unless t0 lies within its probes
    t0 = T + mu[1] / mu[0]
    extra = [(0, ts) for ts in (1.0, 2.0) if not abs(t0 - ts) < _probe_offset(ts, [1.0, 2.0], T, window)]
    assert c.extra_switches == extra and extra
    missed = [] if not 0 < t0 < T or min(abs(t0 - 1.0), abs(t0 - 2.0)) <= window else [(0, t0)]
    assert [i for i, _ in c.missed_switches] == [i for i, _ in missed]
    for (_, a), (_, b) in zip(c.missed_switches, missed):
        assert a == pytest.approx(b, abs=T / (grid - 1))
    assert not c.ok and "2 switch conditions + H(T)=0 for 2 unknowns" in c.message and "square" not in c.message


def test_abnormal_multiplier_by_hand():
    # from v0 = -U t_s / m the switch row [(T - t_s)/m, 1/m] and the H row [v(T), -U/m] are parallel:
    # t_s = 0.5, T = 2.5: v0 = -0.75, v(T) = -3; rows [1, 0.5] and [-3, -1.5]. Then mu with lambda0 = 0
    # spans their null space, +-(1, -2)/sqrt(5); the signs pick (-1, 2)/sqrt(5): lambda2 = (t - 0.5)/sqrt(5)
    c = verify_bang_bang(_mass(), np.array([0.0, -0.75]), Structure(np.array([[1], [-1]]), np.array([0.5, 2.0]), True),
                         [U], grid=101)
    assert not c.ok and c.condition_number > 1e10
    assert ", abnormal multiplier;" in c.message and "ill-conditioned" in c.message
    np.testing.assert_allclose(c.costate_final, np.array([-1.0, 2.0]) / np.sqrt(5), atol=1e-8)
    assert c.sign_agreement == 1.0


def test_no_switch_is_underdetermined_with_no_switch_residual():
    c = verify_bang_bang(_mass(), np.zeros(2), Structure(np.array([[1]]), np.array([1.0]), True), [U], grid=50)
    assert not c.ok and c.residual_switch == 0.0 and c.condition_number == np.inf
    assert "only 1 conditions for 2 costate unknowns" in c.message


def test_input_bounds():
    st = Structure(np.array([[1], [-1]]), np.array([1.0, 1.0]), True)
    with pytest.raises(ValueError, match="positive"):
        verify_bang_bang(_mass(), np.zeros(2), st, [0.0])
    with pytest.raises(ValueError, match="grid: must be >= 10"):
        verify_bang_bang(_mass(), np.zeros(2), st, [U], grid=9)
    assert verify_bang_bang(_mass(), np.zeros(2), st, [U], grid=10).T == 2.0  # 10 is allowed


def test_clean_phases_by_hand():
    s, d = _clean_phases([[1], [1], [-1], [-1], [1]], [1.0, 2.0, 0.0, 3.0, 0.5])
    assert s.tolist() == [[1], [-1], [1]] and d.tolist() == [3.0, 3.0, 0.5]
    with pytest.raises(ValueError, match="negative phase duration"):
        _clean_phases([[1], [-1]], [1.0, -1e-3])
    with pytest.raises(ValueError, match="total duration is zero"):
        _clean_phases([[1], [-1]], [0.0, 0.0])
    with pytest.raises(ValueError, match="2 sign rows but 3 durations"):
        _clean_phases([[1], [-1]], [1.0, 1.0, 1.0])


def test_schedule_and_probes_by_hand():
    # two joints; joint 1 switches at 1 and 1.2, joint 2 at 2; T = 3, grid 31 (spacing 0.1, window 0.2)
    st = Structure(np.array([[1, 1], [-1, 1], [1, 1], [1, -1]]), np.array([1.0, 0.2, 0.8, 1.0]), True)
    sc = _schedule(st, np.array([2.0, 5.0]), 31, 2)
    assert sc.T == 3.0 and sc.window == pytest.approx(0.2, rel=1e-15) and sc.breaks.tolist() == [0, 1, 1.2, 2, 3]
    assert sc.switches == [(0, 1.0, 0), (0, 1.2, 1), (1, 2.0, 2)]
    assert sc.sw_of == [[1.0, 1.2], [2.0]]
    np.testing.assert_allclose(sc.U, [[2, 5], [-2, 5], [2, 5], [2, -5]], rtol=0, atol=0)
    assert sc.phase_g[[0, 9, 10, 11, 12, 19, 20, 30]].tolist() == [0, 0, 1, 1, 2, 2, 3, 3]
    # probe offsets: min(window, a quarter of the distance to the nearest other switch of the joint or an end)
    assert _probe_offset(1.0, [1.0, 1.2], 3.0, 0.2) == pytest.approx(0.05)   # 0.2 / 4
    assert _probe_offset(2.0, [2.0], 3.0, 0.2) == 0.2
    assert _probe_offset(0.1, [0.1], 3.0, 0.2) == pytest.approx(0.025)      # the start, 0.1 away
    assert _probe_offset(2.96, [2.96], 3.0, 0.2) == pytest.approx(0.01)     # the end, 0.04 away
    probes = sorted(sc.probes)
    np.testing.assert_allclose([p[0] for p in probes], [0.95, 1.05, 1.15, 1.25, 1.8, 2.2], rtol=1e-15)
    assert [p[1] for p in probes] == [0, 1, 1, 2, 2, 3]
    # a short motion on the finest grid the config allows: two grid spacings (2e-8 s), far above 1e-6 T
    # (the floor binds only beyond 2e6 instants), and relative to T, not to 1 / T
    sc = _schedule(Structure(np.array([[1], [-1]]), np.array([0.5e-3, 0.5e-3]), True), np.array([1.0]), 100000, 1)
    assert sc.window == pytest.approx(2e-3 / 99999, rel=1e-12)
    # the phase of each instant, a break belonging to the phase it starts: T = 2.5, spacing 0.25, break 0.5
    sc = _schedule(Structure(np.array([[1], [-1]]), np.array([0.5, 2.0]), True), np.array([1.0]), 11, 1)
    assert sc.phase_g.tolist() == [0, 0] + [1] * 9


# ---- a switch close to the start: the probes lie between grid points ------------------------------
@pytest.mark.parametrize("kind", ["textbook", "chain"])
def test_switch_before_the_first_grid_spacing_is_read_at_its_own_probes(kind):
    # +U for ts = 0.01 s, then -U to rest at T = 2 (v0 = A (T - 2 ts)): an extremal by construction
    # (square, phi linear with its zero at ts). Grid spacing 0.02 > ts, so the probes ts -+ ts/4 are
    # the only samples of phi near the switch on each side: each must be read on its own phase
    ts, T = 0.01, 2.0
    v0 = A * (T - 2 * ts)
    x1, v1 = v0 * ts + A * ts**2 / 2, v0 + A * ts
    tau = T - ts
    xf = np.array([x1 + v1 * tau - A * tau**2 / 2, v1 - A * tau])
    c = verify_bang_bang(_mass(kind), np.array([0.0, v0]), Structure(np.array([[1], [-1]]), np.array([ts, tau]), True),
                         [U], xf=xf, grid=101)
    assert abs(xf[1]) < 1e-12
    assert c.ok and not c.extra_switches and not c.missed_switches, c.message


# ---- two decoupled joints (prismatic x then y: D = diag(m1 + m2, m2)), costate by hand --------------
M1, M2, U1, U2 = 3.0, 2.0, 3.0, 4.0


def _xy():
    return ChainRobot.from_spec({"links": [{"type": "prismatic", "axis": "x", "mass": 1.0},
                                           {"type": "prismatic", "axis": "y", "mass": 2.0}],
                                 "gravity": [0, 0, -9.81]})


@pytest.mark.parametrize("path", ["RK6", "CVODES"])
def test_two_joints_square_and_underdetermined_by_hand(path, monkeypatch):
    # x = [q1, q2, v1, v2]: lambda_q constant, lambda_v(t) = mu_v + mu_q (T - t), phi_i = lambda_vi / Mi.
    # Joint 1 switches at 0.5, joint 2 at 0.8 and 1.2, T = 1.5: rows [(T - ts)/Mi, 1/Mi] in the
    # joint's (q, v) columns, and H(T): f(x(T), u(T-)) = [v1(T), v2(T), -U1/M1, U2/M2] with
    # v1(T) = 1 (0.5) - 1 (1.0) = -0.5 and v2(T) = 2 (0.8 - 0.4 + 0.3) = 1.4
    import pipeline.optimal.phase_flow as pf

    if path == "CVODES":
        monkeypatch.setattr(pf, "flow_for", lambda robot: None)
    st = Structure(np.array([[1, 1], [-1, 1], [-1, -1], [-1, 1]]), np.array([0.5, 0.3, 0.4, 0.3]), True)
    c = verify_bang_bang(_xy(), np.zeros(4), st, [U1, U2], grid=151)
    rows = [[1.0 / M1, 0, 1 / M1, 0], [0, 0.7 / M2, 0, 1 / M2], [0, 0.3 / M2, 0, 1 / M2], [-0.5, 1.4, -U1 / M1, U2 / M2]]
    mu, cond = _lsq(rows, [0, 0, 0, -1])
    np.testing.assert_allclose(c.costate_final, mu, rtol=1e-8, atol=1e-10)
    assert c.condition_number == pytest.approx(cond, rel=1e-8)
    assert "3 switch conditions + H(T)=0 for 4 unknowns" in c.message
    assert c.integrator == ("CVODES" if path == "CVODES" else "RK6 on Pinocchio's ABA derivatives, one step per test-grid hop")
    # one switch: 2 conditions for 4 unknowns, no condition number
    c = verify_bang_bang(_xy(), np.zeros(4), Structure(np.array([[1, 1], [-1, 1]]), np.array([0.5, 0.5]), True),
                         [U1, U2], grid=51)
    assert c.condition_number == np.inf and not c.ok
    assert "only 2 conditions for 4 costate unknowns" in c.message


def test_two_joints_abnormal_multiplier_by_hand():
    # joint 1 as in test_abnormal_multiplier_by_hand (A1 = U1 / M1 = 1, switch at 0.5, v0 = -A1 0.5):
    # its switch row [2/M1, 1/M1] and the joint-1 part of H(T), [v1(T), -A1] = [-2, -1], are parallel;
    # joint 2 switches at 1 and 2 (its rows span its own two columns). The null space of the four
    # rows is then mu = (1, 0, -2, 0) / sqrt(5) up to sign, and the signs of joint 1 pick -(1, 0, -2, 0)
    st = Structure(np.array([[1, 1], [-1, 1], [-1, -1], [-1, 1]]), np.array([0.5, 0.5, 1.0, 0.5]), True)
    c = verify_bang_bang(_xy(), np.array([0.0, 0.0, -0.5, 0.0]), st, [U1, U2], grid=101)
    assert not c.ok and c.condition_number > 1e10 and ", abnormal multiplier;" in c.message
    np.testing.assert_allclose(c.costate_final, np.array([-1.0, 0.0, 2.0, 0.0]) / np.sqrt(5), atol=1e-7)


# ---- the pieces: orientation, crossings, faults, an MX-only model ---------------------------------
def _sc25():
    # T = 2.5, grid 11 (spacing 0.25, window 0.5, all dyadic: |t - 1| = 0.5 is exact at 0.5 and 1.5)
    return _schedule(Structure(np.array([[1], [-1]]), np.array([1.0, 1.5]), True), np.array([U]), 11, 1)


def test_orient_window_is_inclusive_and_an_abnormal_multiplier_takes_the_signs_side():
    from pipeline.optimal.pmp import _orient

    sc = _sc25()
    tg = sc.tg
    phi = (tg - 1.0)[:, None]  # u = -U sign(phi): +U before 1, -U after, as scheduled
    mu = np.array([0.3, -0.7])
    # within +-0.5 (inclusive) of the switch the sign is not tested: wrong signs there change nothing
    bad = phi.copy()
    bad[[2, 6], 0] *= -1  # t = 0.5 and 1.5, exactly on the window's edge
    assert _orient(sc, bad, mu, 1.0)[2] == 1.0
    # all wrong outside the window (6 instants: 0, 0.25, 1.75 ... 2.5): a normal multiplier keeps its
    # orientation and reports 0; an abnormal one (lambda0 = 0) flips to the signs' side
    m, p, share = _orient(sc, -phi, mu, 1.0)
    assert share == 0.0 and m is mu
    m, p, share = _orient(sc, -phi, mu, 0.0)
    assert share == 1.0
    np.testing.assert_array_equal(m, -mu)
    np.testing.assert_array_equal(p, phi)
    # half wrong: 3 of the 6 agree either way, no flip
    half = phi.copy()
    half[9:, 0] *= -1  # t = 2.25, 2.5
    half[0, 0] *= -1   # t = 0
    assert _orient(sc, half, mu, 0.0)[2] == pytest.approx(3 / 6)


def test_crossings_by_hand():
    from pipeline.optimal.pmp import _crossings

    sc = _sc25()  # the switch at 1.0; its probes at 1 -+ min(0.5, 0.25 x 1.0) = 0.75 and 1.25
    # phi crossing zero at the switch: nothing missed, nothing extra
    assert _crossings(sc, (sc.tg - 1.0)[:, None], lambda t, j: np.array([t - 1.0]), 1) == ([], [])
    # zero at 1.3, beyond the probe at 1.25: the switch is extra; on the grid the crossing between
    # 1.25 and 1.5 at 1.3 lies within the window of the switch, so it is not missed
    missed, extra = _crossings(sc, (sc.tg - 1.3)[:, None], lambda t, j: np.array([t - 1.3]), 1)
    assert extra == [(0, 1.0)] and missed == []
    # a second zero at 2.1 (between 2.0 and 2.25, linear interpolation exact), no switch near it: missed
    phi = ((sc.tg - 1.0) * (sc.tg - 2.1))[:, None]
    missed, _ = _crossings(sc, -phi, lambda t, j: np.array([t - 1.0]), 1)
    assert len(missed) == 1 and missed[0][0] == 0
    # phi = -(t - 1)(t - 2.1) is 0.1 at 2.0 and -0.1875 at 2.25: the interpolated zero
    assert missed[0][1] == pytest.approx(2.0 + 0.25 * 0.1 / (0.1 + 0.1875), rel=1e-12)


def test_faults_name_singular_joints_from_one():
    from pipeline.optimal.pmp import _faults, _Findings

    sc = _schedule(Structure(np.array([[1, 1, 1], [-1, -1, -1]]), np.array([1.0, 1.0]), True), np.ones(3), 11, 3)
    found = _Findings(m_rows=6, normal=True, cond=1.0, singular=[0, 2], res_sw=0.0, H_dev=0.0, sign_agreement=1.0,
                      missed=[], extra=[], final_err=None)
    assert _faults(sc, found) == \
        ["phi vanishes identically for joint(s) 1, 3 (singular arc?)"]


def test_functions_of_an_mx_only_model():
    # a model whose ode accepts only MX (as a Pinocchio-CasADi model may): f = [v, u / m] for two joints
    from types import SimpleNamespace

    import casadi as ca

    from pipeline.optimal.pmp import _Functions

    def ode(x, u):
        if isinstance(x, ca.SX):
            raise NotImplementedError("MX only")
        return ca.vertcat(x[2:], u / ca.DM([2.0, 4.0]))

    fns = _Functions(SimpleNamespace(nq=2, fn=SimpleNamespace(ode=ode)))
    assert (fns.nx, fns.nu) == (4, 2)
    np.testing.assert_allclose(np.array(fns.f([1, 2, 3, 4], [2, 8])).ravel(), [3, 4, 1, 2], rtol=1e-15)
    np.testing.assert_allclose(np.array(fns.B([1, 2, 3, 4], [2, 8])), [[0, 0], [0, 0], [0.5, 0], [0, 0.25]], rtol=1e-15)


# ---- the thresholds of the verdict, bracketed on exact schedules -------------------------------------

def _schedule_from_switches(switch_times, first_signs, T) -> Structure:
    """Phases from per-joint switch times (the construction of one_link.bang_segments)."""
    cuts = sorted({0.0, T} | {t for ts in switch_times for t in ts})
    signs = [[first_signs[i] * (-1) ** sum(t < 0.5 * (a + b) for t in switch_times[i]) for i in range(len(first_signs))]
             for a, b in zip(cuts[:-1], cuts[1:])]
    return Structure(np.array(signs, float), np.diff(cuts), True)


# exercise 6: inverted pendulum, m = l = 1, c = 0, |Q| <= 120, 45 deg -> -45 deg at rest
EX6 = InvertedPendulum({"m": 1.0, "l": 1.0, "c": 0.0, "g": 9.81})
EX6_X0, EX6_XF = np.array([math.pi / 4, 0.0]), np.array([-math.pi / 4, 0.0])
# exercise 9: PR arm, m1 = m2 = 1, l2 = 1, |F1|, |Q2| <= 100, (0, 0) -> (1 m, 90 deg) at rest
EX9 = PlanarPR({"m1": 1.0, "m2": 1.0, "l2": 1.0})
EX9_X0, EX9_XF = np.zeros(4), np.array([1.0, math.pi / 2, 0.0, 0.0])
GRID = 1000


@lru_cache(maxsize=None)
def _ex9():
    return planar_pr.time_optimal()


def _ex6_check(shift, xf=EX6_XF):
    r = one_link.time_optimal()
    s = _schedule_from_switches([[r["switch_times"][0] + shift]], [-1], r["T_star"])
    return verify_bang_bang(EX6, EX6_X0, s, [120.0], xf=xf, grid=GRID)


def _ex6_reference_miss(shift):
    """max |x(T) - xf| of the reference replay (one_link.integrate_bang, DOP853) of the shifted schedule."""
    r = one_link.time_optimal()
    t1, T = r["switch_times"][0] + shift, r["T_star"]
    x, _ = one_link.integrate_bang(one_link.make_model(), one_link.bang_segments([[t1]], [-1], [120.0], T),
                                   EX6_X0)
    return float(np.max(np.abs(x - EX6_XF)))


def _ex9_check(shift, with_goal=True):
    r = _ex9()
    sw = [list(r["switch_times_q1"]), list(r["switch_times_q2"])]
    sw[0][2] += shift  # the last switch of the slider force
    return verify_bang_bang(EX9, EX9_X0, _schedule_from_switches(sw, [1, 1], r["T_star"]), [100.0, 100.0],
                            xf=EX9_XF if with_goal else None, grid=GRID)


def test_exact_exercise_6_schedule_passes_and_window_is_documented():
    # reference: one_link energy integral (T*, t1); window = max(2 T/(grid - 1), 1e-6 T) (pmp docstring)
    c = _ex6_check(0.0)
    assert c.ok, c.message
    assert c.message.startswith("PMP verified")
    T = one_link.time_optimal()["T_star"]
    assert c.window == pytest.approx(2 * T / (GRID - 1), rel=1e-12)
    assert c.T == pytest.approx(T, rel=1e-14)
    assert c.sign_agreement == 1.0 and not c.missed_switches and not c.extra_switches


def test_exercise_6_switch_moved_1ms_fails_on_the_goal():
    # reference: the replay of the shifted schedule by tests/reference/one_link.integrate_bang
    # (0.2526 by that replay); the system is square (1 switch + H(T) = 2 unknowns), so the goal is
    # the discriminating test (pmp docstring)
    c = _ex6_check(1e-3)
    assert not c.ok
    assert c.final_state_error == pytest.approx(_ex6_reference_miss(1e-3), rel=1e-6)
    assert "final state misses the goal by" in c.message and "> 1e-06" in c.message
    # without the goal it is an extremal of the endpoint it reaches
    assert _ex6_check(1e-3, xf=None).ok


@pytest.mark.parametrize("shift,passes", [(1e-9, True), (1e-8, False)])
def test_final_state_threshold_is_bracketed(shift, passes):
    # reference: FINAL_STATE_TOL = 1e-6 (pmp docstring); the reference replay misses the goal by
    # ~2.5e-7 (shift 1e-9 s) and ~2.5e-6 (shift 1e-8 s): one on each side of the threshold
    miss = _ex6_reference_miss(shift)
    assert (miss < 1e-6) == passes, miss   # the bracket itself, by the reference
    c = _ex6_check(shift)
    assert c.final_state_error == pytest.approx(miss, rel=1e-2)   # both ~1e-10 from integration noise
    assert c.ok is passes, c.message
    assert ("final state misses the goal" in c.message) is (not passes)


def test_exact_exercise_9_schedule_passes():
    # reference: tests/reference/planar_pr.py (4 switches + T from the boundary conditions and PMP, fsolve)
    c = _ex9_check(0.0)
    assert c.ok, c.message
    assert c.residual_switch < 1e-9 and c.hamiltonian_max_dev < 1e-9 and c.sign_agreement == 1.0
    assert _ex9_check(1e-9).ok   # a 1e-9 s error is below every threshold


def test_exercise_9_switch_moved_1ms_fails_with_named_faults():
    # reference: the exact schedule of tests/reference/planar_pr.py with its last F1 switch moved by
    # 1e-3 s. Exercise 9 has 4 switch conditions + H(T) for 4 unknowns (over-determined), so the
    # switch and H residuals (measured 3e-5, 5e-5: above 1e-6), the sign test (one grid point
    # outside the +-window: 99.95 % < 100 %) and the zero-crossing tests all see it, goal or not
    for with_goal in (True, False):
        c = _ex9_check(1e-3, with_goal)
        assert not c.ok
        m = c.message
        assert "phi(t_s) residual" in m and "> 1e-06" in m, m
        assert "max |H|" in m, m
        assert 1e-6 < c.residual_switch < 1e-3 and 1e-6 < c.hamiltonian_max_dev < 1e-3
        assert "u = -umax sign(phi) on only" in m, m
        assert 0.99 < c.sign_agreement < 1.0
        assert c.missed_switches and all(i == 0 for i, _ in c.missed_switches)
        assert c.extra_switches and all(i == 0 for i, _ in c.extra_switches)
        assert ("final state misses the goal" in m) is with_goal
