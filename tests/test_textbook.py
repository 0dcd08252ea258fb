"""The closed-form textbook models (robots/textbook.py) at parameters that are not 1 (with
m = l = 1 a product and a quotient, l^2 and l^3, look alike).

Expected values are the model equations as the chapter writes them (15.6), (15.50), (15.80) and
the PR arm's Lagrange equations in textbook.py's docstring, evaluated by hand; the Pinocchio
twins (pin_equivalents.py) are checked at the same odd parameters as a second derivation, and the
parametric forward dynamics (one compiled function per model class, robot.py) against D^-1 (Q - H - G).
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.robots.pin_equivalents import pinocchio_equivalent
from pipeline.robots.textbook import InvertedPendulum, MassSpringDamper, Pendulum, Planar2R, PlanarPR

TOL = dict(rtol=1e-13, atol=1e-13)
q1, qd1 = 0.7, -1.3


def test_pendulum_defaults_and_derived_inertia():
    # I defaults to m l^2 (a point mass), c to 0, g to the chapter's 9.81
    m, l = 1.7, 0.6
    p = Pendulum(dict(m=m, l=l))
    np.testing.assert_allclose(p.D([q1]), [[m * l**2]], **TOL)
    np.testing.assert_allclose(p.H([q1], [qd1]), [0.0], **TOL)
    np.testing.assert_allclose(p.G([q1]), [m * 9.81 * l * np.sin(q1)], **TOL)
    np.testing.assert_allclose(p.ee([q1]), [l * np.sin(q1), -l * np.cos(q1)], **TOL)


def test_inverted_pendulum_with_odd_parameters():
    m, l, c = 1.7, 0.6, 0.25
    p = InvertedPendulum(dict(m=m, l=l, c=c))
    np.testing.assert_allclose(p.D([q1]), [[m * l**2]], **TOL)                        # (15.50)
    np.testing.assert_allclose(p.H([q1], [qd1]), [c * qd1], **TOL)
    np.testing.assert_allclose(p.G([q1]), [-m * 9.81 * l * np.sin(q1)], **TOL)
    np.testing.assert_allclose(InvertedPendulum(dict(m=m, l=l)).H([q1], [qd1]), [0.0], **TOL)


def test_planar_pr_with_odd_parameters():
    m1, m2, l2, g = 1.4, 0.8, 0.55, 9.81
    q, qd = np.array([0.3, q1]), np.array([0.2, qd1])
    pr = PlanarPR(dict(m1=m1, m2=m2, l2=l2))
    s2, c2 = np.sin(q1), np.cos(q1)
    np.testing.assert_allclose(pr.D(q), [[m1 + m2, -m2 * l2 * s2], [-m2 * l2 * s2, m2 * l2**2]], **TOL)
    np.testing.assert_allclose(pr.H(q, qd), [-m2 * l2 * c2 * qd1**2, 0.0], **TOL)
    np.testing.assert_allclose(pr.G(q), [0.0, m2 * g * l2 * c2], **TOL)


def test_mass_spring_damper_tip_stays_on_the_x_axis():
    msd = MassSpringDamper(dict(m=2.0, c=0.3, k=5.0))
    np.testing.assert_allclose(msd.ee([0.4]), [0.4, 0.0], rtol=0, atol=0)
    np.testing.assert_allclose(msd.G([0.4]), [2.0], **TOL)   # k x
    np.testing.assert_allclose(msd.H([0.4], [1.5]), [0.45], **TOL)   # c x'


@pytest.mark.parametrize("model", [Pendulum(dict(m=1.7, l=0.6, I=0.9, c=0.2)), InvertedPendulum(dict(m=1.7, l=0.6)),
                                   PlanarPR(dict(m1=1.4, m2=0.8, l2=0.55))], ids=lambda m: m.name)
def test_pinocchio_twins_at_odd_parameters(model):
    twin = pinocchio_equivalent(model)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd = rng.uniform(-2, 2, model.nq), rng.uniform(-2, 2, model.nq)
        np.testing.assert_allclose(twin.D(q), model.D(q), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(twin.H(q, qd), model.H(q, qd), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(twin.G(q), model.G(q), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(twin.ee(q), model.ee(q), rtol=1e-10, atol=1e-10)


def test_pendulum_twin_accepts_a_point_mass_within_rounding_and_refuses_less():
    # I = m l^2 - 1e-12 is a point mass up to rounding; I below m l^2 by more is no rigid body
    m, l = 1.0, 1.0
    pinocchio_equivalent(Pendulum(dict(m=m, l=l, I=m * l * l - 1e-12)))
    with pytest.raises(Exception, match="no rigid body"):
        pinocchio_equivalent(Pendulum(dict(m=m, l=l, I=m * l * l - 1.5e-12)))


ODD = [Pendulum(dict(m=1.7, l=0.6, I=0.9, c=0.2)), InvertedPendulum(dict(m=1.7, l=0.6, c=0.1)),
       PlanarPR(dict(m1=1.4, m2=0.8, l2=0.55)), MassSpringDamper(dict(m=2.0, c=0.3, k=5.0)),
       Planar2R(dict(m1=1.3, m2=0.7, l1=0.9, l2=0.6, r1=0.4, r2=0.3, I1=0.05, I2=0.02))]


@pytest.mark.parametrize("model", ODD, ids=lambda m: m.name)
def test_parametric_forward_dynamics_and_coriolis_matrix(model):
    # fd(q, qd, Q, theta) with the model's own theta is its forward dynamics D^-1 (Q - H - G), and
    # C(q, qd) qd = H(q, qd) holds exactly, viscous terms included (robot.py, (15.65))
    fd = model.parametric_fd()
    rng = np.random.default_rng(4)
    for _ in range(4):
        q, qd, Q = (rng.uniform(-2, 2, model.nq) for _ in range(3))
        want = np.linalg.solve(model.D(q), Q - model.H(q, qd) - model.G(q))
        np.testing.assert_allclose(np.array(fd(q, qd, Q, model.theta())).ravel(), want, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(model.forward_dynamics(q, qd, Q), want, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(model.C(q, qd) @ qd, model.H(q, qd), rtol=1e-12, atol=1e-12)


def test_info_states_the_planar_end_effector():
    info = ODD[-1].info()
    assert info == {"joints": ["theta1", "theta2"], "kinds": ["revolute", "revolute"],
                    "ee": "end of the last link, x-y plane (2,)"}
