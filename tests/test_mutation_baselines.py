"""The baselines on a free mass, whose time-optimal straight motion is known (written from mutation
survivors of optimal/baselines.py).

m x'' = Q, |Q| <= Qmax, rest to rest over d: full force then full braking, T* = 2 sqrt(m d / Qmax).
TOPP-RA on the straight path solves exactly that problem on a grid (its 'interpolation'
discretisation is conservative: T >= T*, converging as the grid is refined).
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.optimal.baselines import FEAS_TOL, _StraightPath, toppra_straight
from pipeline.robots import build_robot


def test_straight_path_derivatives():
    p = _StraightPath([0.5, -1.0], [2.0, 1.0])
    np.testing.assert_allclose(p(0.25), [0.875, -0.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(p(np.array([0.0, 1.0]), 1), [[1.5, 2.0], [1.5, 2.0]], rtol=0, atol=0)
    assert p(0.3, 2).tolist() == [0.0, 0.0] and p(0.3, 3).tolist() == [0.0, 0.0]
    assert p.dof == 2 and p.path_interval.tolist() == [0.0, 1.0]
    np.testing.assert_allclose(p.eval(0.5), p.position(0.5), rtol=0, atol=0)
    np.testing.assert_allclose(p.evald(0.5), [1.5, 2.0], rtol=0, atol=0)
    with pytest.raises(ValueError, match="order 4"):
        p(0.5, 4)


@pytest.mark.parametrize("m, d, Qmax", [(1.0, 1.0, 1.0), (2.0, -0.5, 3.0)])
def test_toppra_on_a_free_mass_approaches_bang_bang(m, d, Qmax):
    robot = build_robot("mass_spring_damper", {"m": m})
    b = toppra_straight(robot, np.array([0.2]), np.array([0.2 + d]), [Qmax], gridpoints=400)
    T_star = 2 * np.sqrt(m * abs(d) / Qmax)
    assert b.ok and b.feasible and b.peak_ratio <= 1 + FEAS_TOL
    assert T_star <= b.T <= T_star * (1 + 1e-2)        # conservative grid, 400 points: within 1 %
    tr = b.traj
    np.testing.assert_allclose(tr.q[0], [0.2], atol=1e-12)
    np.testing.assert_allclose(tr.q[-1], [0.2 + d], atol=1e-9)
    np.testing.assert_allclose([tr.qd[0, 0], tr.qd[-1, 0]], [0.0, 0.0], atol=1e-9)
    # the sampled torque is m x'' (the true dynamics of a free mass) and the dense output agrees
    np.testing.assert_allclose(tr.Q[:, 0], m * tr.qdd[:, 0], rtol=1e-12, atol=1e-12)
    # 4 samples per grid interval, at 0, 1/3, 2/3 and 1 of it: the dense output there is the sample
    k = len(tr.breaks) // 2
    t1 = tr.breaks[k] + (tr.breaks[k + 1] - tr.breaks[k]) / 3
    q, qd, qdd = tr.dense(t1, k)
    np.testing.assert_allclose([q[0], qd[0], qdd[0]], [tr.q[4 * k + 1, 0], tr.qd[4 * k + 1, 0], tr.qdd[4 * k + 1, 0]],
                               rtol=1e-12, atol=1e-12)
    assert tr.t[4 * k + 1] == pytest.approx(t1, abs=1e-15)
