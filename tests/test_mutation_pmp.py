"""Pontryagin's check on a double integrator with non-unit mass and limit, every number by hand
(written from mutation survivors of optimal/pmp.py).

m x'' = u, |u| <= U: f = [v, u/m], B = [0, 1/m], the costate lambda1 = mu1, lambda2(t) = mu2 +
mu1 (T - t), so Phi(t, T) = [[1, 0], [T - t, 1]], phi(t) = lambda2(t) / m and
H(t) = 1 + mu1 v(t) + lambda2(t) u(t) / m. The check's conditions (pmp module docstring) are then
rows B^T Phi(t_s, T) = [(T - t_s)/m, 1/m] with right-hand side 0 per switch and f(x(T), u(T-)) with
-1 for H(T) = 0, solved by least squares after scaling rows to unit length and equilibrating
columns; everything the check reports follows from that mu in closed form.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.optimal.bangbang import Structure
from pipeline.optimal.pmp import _clean_phases, _probe_offset, _schedule, verify_bang_bang
from pipeline.robots import build_robot
from pipeline.robots.chain import ChainRobot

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
    from pipeline.optimal.pmp import _faults

    sc = _schedule(Structure(np.array([[1, 1, 1], [-1, -1, -1]]), np.array([1.0, 1.0]), True), np.ones(3), 11, 3)
    assert _faults(sc, 6, True, 1.0, [0, 2], 0.0, 0.0, 1.0, [], [], None) == \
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
