"""Closed-form textbook models of the chapter, written once as CasADi expressions.

Each model states the equation it implements, with the chapter's number. Where the chapter
prints a misprint, the code implements the corrected form and ``pipeline.chapter.misprints`` shows the
printed one beside it (cross-checked against Pinocchio in tests).
"""

from __future__ import annotations

import casadi as ca

from pipeline.robots.robot import DERIVED, Robot

G0 = 9.81  # m/s^2, the chapter's default


class MassSpringDamper(Robot):
    """m x'' + c x' + k x = f   (15.6). One prismatic joint x; 'end effector' = [x, 0]."""

    name = "mass_spring_damper"
    PARAMS = {"m": None, "c": 0.0, "k": 0.0}
    JOINTS = ("prismatic",)
    JOINT_NAMES = ("x",)

    def dynamics_sx(self, q, qd):
        p = self.params
        return ca.SX(p["m"]), p["c"] * qd[0], p["k"] * q[0]

    def ee_sx(self, q):
        return ca.vertcat(q[0], 0)


class Pendulum(Robot):
    """I th'' + c th' + m g l sin th = Q   (15.80); th from the downward vertical.

    ``I`` is the moment of inertia about the pivot (defaults to m l^2, a point mass).
    """

    name = "pendulum"
    PARAMS = {"m": None, "l": None, "I": DERIVED, "c": 0.0, "g": G0}
    JOINTS = ("revolute",)
    JOINT_NAMES = ("theta",)

    def _derived(self, p):
        return {"I": p["m"] * p["l"] ** 2}

    def dynamics_sx(self, q, qd):
        p = self.params
        return ca.SX(p["I"]), p["c"] * qd[0], p["m"] * p["g"] * p["l"] * ca.sin(q[0])

    def ee_sx(self, q):
        l = self.params["l"]
        return ca.vertcat(l * ca.sin(q[0]), -l * ca.cos(q[0]))


class InvertedPendulum(Robot):
    """One-link arm with its angle from the UPWARD vertical (Fig. 15.4, 15.6):

        m l^2 th'' + c th' - m g l sin th = Q      (15.50) and (15.100), damping sign corrected.

    The chapter prints (15.100) with ``- c th'``, which would make viscous friction feed energy in;
    a dissipative damper enters with ``+ c th'`` (listed as a misprint in the report).
    """

    name = "inverted_pendulum"
    PARAMS = {"m": None, "l": None, "c": 0.0, "g": G0}
    JOINTS = ("revolute",)
    JOINT_NAMES = ("theta",)

    def dynamics_sx(self, q, qd):
        p = self.params
        return ca.SX(p["m"] * p["l"] ** 2), p["c"] * qd[0], -p["m"] * p["g"] * p["l"] * ca.sin(q[0])

    def ee_sx(self, q):
        l = self.params["l"]
        return ca.vertcat(l * ca.sin(q[0]), l * ca.cos(q[0]))


class Planar2R(Robot):
    """2R planar arm (Fig. 15.5), th1 from the x axis, th2 relative, gravity along -y.

    Link i has mass m_i with its centre at distance r_i from its joint and central inertia I_i.
    Point masses at the link ends are r_i = l_i, I_i = 0 (the defaults). Corrected (15.56)-(15.64):

        D11 = m1 r1^2 + I1 + m2 (l1^2 + 2 l1 r2 cos th2 + r2^2) + I2
        D12 = D21 = m2 (l1 r2 cos th2 + r2^2) + I2
        D22 = m2 r2^2 + I2
        C11 = -m2 l1 r2 th2' sin th2,  C12 = -m2 l1 r2 (th1' + th2') sin th2
        C21 =  m2 l1 r2 th1' sin th2,  C22 = 0,     H = C qd
        G1 = m1 g r1 cos th1 + m2 g (l1 cos th1 + r2 cos(th1 + th2)),  G2 = m2 g r2 cos(th1 + th2)
    """

    name = "planar_2r"
    PARAMS = {"m1": None, "m2": None, "l1": None, "l2": None, "r1": DERIVED, "r2": DERIVED,
              "I1": 0.0, "I2": 0.0, "g": G0}
    JOINTS = ("revolute", "revolute")
    JOINT_NAMES = ("theta1", "theta2")

    def _derived(self, p):
        return {"r1": p["l1"], "r2": p["l2"]}  # point masses at the link ends by default

    def C_sx(self, q, qd):
        """Coriolis/centrifugal matrix C(q, qd) of (15.65), corrected (15.59)-(15.62)."""
        p = self.params
        a = p["m2"] * p["l1"] * p["r2"] * ca.sin(q[1])
        return ca.vertcat(ca.horzcat(-a * qd[1], -a * (qd[0] + qd[1])),
                          ca.horzcat(a * qd[0], 0))

    def dynamics_sx(self, q, qd):
        p = self.params
        m1, m2, l1, r1, r2, I1, I2, g = (p[k] for k in ("m1", "m2", "l1", "r1", "r2", "I1", "I2", "g"))
        c2 = ca.cos(q[1])
        D11 = m1 * r1**2 + I1 + m2 * (l1**2 + 2 * l1 * r2 * c2 + r2**2) + I2
        D12 = m2 * (l1 * r2 * c2 + r2**2) + I2
        D22 = m2 * r2**2 + I2
        D = ca.vertcat(ca.horzcat(D11, D12), ca.horzcat(D12, D22))
        H = ca.mtimes(self.C_sx(q, qd), qd)
        G = ca.vertcat(m1 * g * r1 * ca.cos(q[0]) + m2 * g * (l1 * ca.cos(q[0]) + r2 * ca.cos(q[0] + q[1])),
                       m2 * g * r2 * ca.cos(q[0] + q[1]))
        return D, H, G

    def ee_sx(self, q):
        p = self.params
        return ca.vertcat(p["l1"] * ca.cos(q[0]) + p["l2"] * ca.cos(q[0] + q[1]),
                          p["l1"] * ca.sin(q[0]) + p["l2"] * ca.sin(q[0] + q[1]))


class PlanarPR(Robot):
    """PR planar arm: slider d along x carrying point mass m1; revolute joint on the slider with
    th2 from the x axis and a point mass m2 at distance l2; gravity along -y. From Lagrange with
    T = (m1+m2) d'^2/2 - m2 l2 sin th2 d' th2' + m2 l2^2 th2'^2/2,  V = m2 g l2 sin th2:

        (m1+m2) d'' - m2 l2 sin th2 th2'' - m2 l2 cos th2 th2'^2 = F1
        -m2 l2 sin th2 d'' + m2 l2^2 th2'' + m2 g l2 cos th2     = Q2
    """

    name = "planar_pr"
    PARAMS = {"m1": None, "m2": None, "l2": None, "g": G0}
    JOINTS = ("prismatic", "revolute")
    JOINT_NAMES = ("d", "theta2")

    def dynamics_sx(self, q, qd):
        p = self.params
        m1, m2, l2, g = p["m1"], p["m2"], p["l2"], p["g"]
        s2, c2 = ca.sin(q[1]), ca.cos(q[1])
        D = ca.vertcat(ca.horzcat(m1 + m2, -m2 * l2 * s2), ca.horzcat(-m2 * l2 * s2, m2 * l2**2))
        H = ca.vertcat(-m2 * l2 * c2 * qd[1] ** 2, 0)
        G = ca.vertcat(0, m2 * g * l2 * c2)
        return D, H, G

    def ee_sx(self, q):
        l2 = self.params["l2"]
        return ca.vertcat(q[0] + l2 * ca.cos(q[1]), l2 * ca.sin(q[1]))


TEXTBOOK_MODELS = {cls.name: cls for cls in (MassSpringDamper, Pendulum, InvertedPendulum, Planar2R, PlanarPR)}
