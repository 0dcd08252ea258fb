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
