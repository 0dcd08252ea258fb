"""Symbolic derivation (sympy) of the 2R arm's dynamics by Lagrange, and the control law
(15.67)-(15.68) expanded term by term (exercise 5).

Independent of the closed forms in robots/textbook.py: D, C, G come from the Lagrangian of two
rigid links, C from the Christoffel symbols of D. Tests compare both with Pinocchio.
"""

from __future__ import annotations

from functools import lru_cache

import sympy as sp

t = sp.Symbol("t")
m1, m2, l1, l2, r1, r2, I1, I2, g, k = sp.symbols("m1 m2 l1 l2 r1 r2 I1 I2 g k", real=True)


@lru_cache(maxsize=1)
def planar_2r_lagrange():
    """D, C, G of the 2R with massive links (centre at r_i, central inertia I_i), th1 from x."""
    th1, th2 = sp.Function("th1")(t), sp.Function("th2")(t)
    q = [th1, th2]
    qd = [sp.diff(v, t) for v in q]
    # centres of mass and link angular velocities
    x1, y1 = r1 * sp.cos(th1), r1 * sp.sin(th1)
    x2 = l1 * sp.cos(th1) + r2 * sp.cos(th1 + th2)
    y2 = l1 * sp.sin(th1) + r2 * sp.sin(th1 + th2)
    T = (m1 * (sp.diff(x1, t) ** 2 + sp.diff(y1, t) ** 2) + I1 * qd[0] ** 2
         + m2 * (sp.diff(x2, t) ** 2 + sp.diff(y2, t) ** 2) + I2 * (qd[0] + qd[1]) ** 2) / 2
    V = m1 * g * y1 + m2 * g * y2
    a1, a2, w1, w2, c1, c2 = sp.symbols("th1 th2 w1 w2 c1 c2")
    subs = {qd[0]: w1, qd[1]: w2, th1: a1, th2: a2}
    Tq = sp.expand(T.subs(subs))
    qs, ws = [a1, a2], [w1, w2]
    D = sp.Matrix(2, 2, lambda i, j: sp.simplify(sp.diff(Tq, ws[i], ws[j])))
    G = sp.Matrix([sp.simplify(sp.diff(V.subs(subs), v)) for v in qs])
    C = sp.zeros(2, 2)
    for i in range(2):
        for j in range(2):
            C[i, j] = sp.simplify(sum(sp.Rational(1, 2) * (sp.diff(D[i, j], qs[kk]) + sp.diff(D[i, kk], qs[j])
                                                           - sp.diff(D[j, kk], qs[i])) * ws[kk] for kk in range(2)))
    return D, C, G, qs, ws


def control_law_symbolic():
    """Q = D(q) U + C(q, qd) qd + G(q), U = qdd_d - 2 k ed - k^2 e   (15.67)-(15.68)."""
    D, C, G, qs, ws = planar_2r_lagrange()
    qdd_d = sp.Matrix(sp.symbols("th1dd_d th2dd_d"))
    e = sp.Matrix(sp.symbols("e1 e2"))
    ed = sp.Matrix(sp.symbols("e1d e2d"))
    U = qdd_d - 2 * k * ed - k**2 * e
    Q = D * U + C * sp.Matrix(ws) + G
    return [sp.expand(v) for v in Q], (qs, ws, qdd_d, e, ed)


def expanded_control_law(robot) -> list[str]:
    """The expanded Q1, Q2 as text, symbolic in the parameters (w_i = d th_i / dt)."""
    if getattr(robot, "name", "") != "planar_2r":
        return ["(symbolic expansion is derived for the planar_2r model only)"]
    Q, _ = control_law_symbolic()
    return [sp.sstr(sp.collect(v, [k**2, k], evaluate=True)) for v in Q]
