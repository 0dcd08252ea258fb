"""RK6 phase maps of a Pinocchio chain and their exact derivatives, from Pinocchio's own ABA.

The multi-phase refinement (optimal.bangbang) needs, for every phase j of constant torque u_j and
duration tau_j, the end state of Butcher's RK6 scheme over ``m`` steps and its derivatives with
respect to the start state (Phi_j) and to tau_j (s_j). For the chapter's closed-form models those
come from CasADi's SX virtual machine; for a 6-7 joint URDF chain the SX Jacobian of one RK6
step has ~10^5 instructions, and one Jacobian of a 16-phase schedule took 0.4 s (8 steps per
phase) to 1.5 s. Here each stage calls ``pinocchio.aba`` and ``computeABADerivatives`` (the
analytical derivatives of Carpentier & Mansard 2018, ~15 us for a UR5) and the stage Jacobians
are chained exactly, so the result is the derivative of the same discrete map as the SX version
(same tableau, same steps), ~20x faster.

    f(x, u) = [v; aba(q, v, u - c v)],   A = df/dx = [[0, I], [dqdd/dq, dqdd/dv - Minv c]]

Mixed modes (optimal.arcs: joints A on a velocity or position limit keep qdd_A = 0, the others B get
their torque): M_BB qdd_B = u_B - b_B with b = nle(q, v) + c v, and Q_A = (M qdd + b)_A.
Differentiating the inverse dynamics tau(q, v, qdd) = M qdd + b along the motion (the analytical
RNEA derivatives, one call per stage) gives d qdd_B = -M_BB^-1 (dtau/dq dq + dtau/dv dv)_B and
dQ = dtau/dq dq + dtau/dv dv + M d qdd. A phase with every joint given is the ABA map above. The
CasADi SX form of the same map (optimal.arcs.mixed_dynamics) took 12.6 s to build and run one
refinement of the UR5 with velocity limits.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from pipeline.optimal.direct import TABLEAUS


class PinocchioFlow:
    """``phase(x, u, tau, m)`` and ``phase_sensitivity(x, u, tau, m)`` of a chain robot
    (pipeline.robots.chain.Chain: ``model``, ``damping``), with the RK6 tableau of optimal.direct."""

    def __init__(self, robot):
        self.model = robot.model
        self.data = self.model.createData()
        self.n = int(robot.nq)
        self.c = np.asarray(getattr(robot, "damping", np.zeros(self.n)), float).reshape(self.n)
        A, b = TABLEAUS["rk6"]
        self.a = [np.array(r, float) for r in A]
        self.b = np.array(b, float)
        self._damped = bool(self.c.any())

    def phase(self, x, u, tau: float, m: int) -> np.ndarray:
        """x after tau seconds of torque u: m RK6 steps."""
        x, u, h = np.asarray(x, float).copy(), np.asarray(u, float), float(tau) / m
        n, model, data, damped, c = self.n, self.model, self.data, self._damped, self.c
        K = np.zeros((len(self.b), len(x)))
        for _ in range(m):
            for i, ai in enumerate(self.a):
                y = x + h * (ai @ K[:i]) if i else x
                v = y[n:]
                K[i, :n] = v
                K[i, n:] = pin.aba(model, data, y[:n], v, u - c * v if damped else u)
            x = x + h * (self.b @ K)
        return x

    def _accel(self, q, v, u, s):
        """(qdd, M, B mask) of one mixed mode."""
        model, data, n = self.model, self.data, self.n
        B = s > 0
        if B.all():
            return pin.aba(model, data, q, v, u - self.c * v if self._damped else u), None, B
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        b = pin.nonLinearEffects(model, data, q, v) + self.c * v
        qdd = np.zeros(n)
        if B.any():
            qdd[B] = np.linalg.solve(M[np.ix_(B, B)], u[B] - b[B])
        return qdd, M, B

    def _derivs(self, q, v, u, s):
        """(qdd, dqdd/dq, dqdd/dv) of one mixed mode."""
        B = s > 0
        if B.all():
            dq, dv, Minv = pin.computeABADerivatives(self.model, self.data, q, v, u - self.c * v if self._damped else u)
            return self.data.ddq.copy(), dq, (dv - Minv * self.c[None, :]) if self._damped else dv
        qdd, M, _ = self._accel(q, v, u, s)
        tq, tv, _ = pin.computeRNEADerivatives(self.model, self.data, q, v, qdd)
        tv = tv + np.diag(self.c)
        DQ, DV = np.zeros((self.n, self.n)), np.zeros((self.n, self.n))
        if B.any():
            MBB = M[np.ix_(B, B)]
            DQ[B] = -np.linalg.solve(MBB, tq[B])
            DV[B] = -np.linalg.solve(MBB, tv[B])
        return qdd, DQ, DV

    def torque(self, x, u, s) -> tuple[np.ndarray, np.ndarray]:
        """(Q, dQ/dx): the torque of every joint in the mode at state x (the given ones are u)."""
        n = self.n
        q, v = np.asarray(x, float)[:n], np.asarray(x, float)[n:]
        u, s = np.asarray(u, float), np.asarray(s, float)
        qdd, DQ, DV = self._derivs(q, v, u, s)
        tq, tv, M = pin.computeRNEADerivatives(self.model, self.data, q, v, qdd)
        M = np.triu(M) + np.triu(M, 1).T
        Q = pin.rnea(self.model, self.data, q, v, qdd) + self.c * v
        dQ = np.hstack([tq + M @ DQ, tv + np.diag(self.c) + M @ DV])
        return Q, dQ

    def mixed_phase(self, x, u, s, tau: float, m: int) -> np.ndarray:
        """x after tau seconds in the mode (u, s): m RK6 steps."""
        x, u, s, h = np.asarray(x, float).copy(), np.asarray(u, float), np.asarray(s, float), float(tau) / m
        n = self.n
        K = np.zeros((len(self.b), len(x)))
        for _ in range(m):
            for i, ai in enumerate(self.a):
                y = x + h * (ai @ K[:i]) if i else x
                K[i, :n] = y[n:]
                K[i, n:] = self._accel(y[:n], y[n:], u, s)[0]
            x = x + h * (self.b @ K)
        return x

    def phase_sensitivity(self, x, u, tau: float, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x(tau), dx(tau)/dx, dx(tau)/dtau) of :meth:`phase`: the exact derivatives of the
        discrete map (:meth:`phases_sensitivity` of one phase)."""
        X, P, s = self.phases_sensitivity(np.asarray(x, float)[None, :], np.asarray(u, float)[None, :], [tau], m)
        return X[0], P[0], s[0]

    def phases_sensitivity(self, X0, U, taus, m: int, given=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """End states, dx_end/dx_start and dx_end/dtau of B independent phases (start states X0
        (B, nx), torques U (B, n), durations taus (B,), m RK6 steps each), the exact derivatives
        of the discrete map: per step y_i = x + h sum_j a_ij k_j, k_i = f(y_i), chained stage by
        stage. The derivatives with respect to x and h travel together as one (nx, nx + 1) block
        Z = [dy/dx | dy/dh] per phase, and the numpy work is batched over the phases (one
        Pinocchio call per phase and stage remains): ~3x faster than phase by phase for a
        15-phase schedule whose start states are known from a forward pass. ``given`` (B, n): the
        mixed modes of the phases (1 where the torque is given; None: all given)."""
        X = np.array(X0, float)
        U = np.asarray(U, float)
        B, nx = X.shape
        n, S = self.n, len(self.b)
        h = np.asarray(taus, float) / m
        hb, hz = h[:, None], h[:, None, None]
        Z0 = np.broadcast_to(np.hstack([np.eye(nx), np.zeros((nx, 1))]), (B, nx, nx + 1))
        Phi, s = np.broadcast_to(np.eye(nx), (B, nx, nx)).copy(), np.zeros((B, nx))
        K, KZ = np.zeros((S, B, nx)), np.zeros((S, B, nx, nx + 1))
        DQ, DV, ACC = np.zeros((B, n, n)), np.zeros((B, n, n)), np.zeros((B, n))
        model, data, damped, c = self.model, self.data, self._damped, self.c
        for _ in range(m):
            for i, ai in enumerate(self.a):
                if i:
                    aK = (ai @ K[:i].reshape(i, -1)).reshape(B, nx)
                    Y = X + hb * aK
                    Z = Z0 + hz * (ai @ KZ[:i].reshape(i, -1)).reshape(B, nx, nx + 1)
                    Z[:, :, -1] += aK
                else:
                    Y, Z = X, Z0
                for k in range(B):
                    q, v = Y[k, :n], Y[k, n:]
                    if given is not None and not np.all(given[k] > 0):
                        ACC[k], DQ[k], DV[k] = self._derivs(q, v, U[k], given[k])
                        continue
                    dq, dv, Minv = pin.computeABADerivatives(model, data, q, v, U[k] - c * v if damped else U[k])
                    DQ[k], DV[k], ACC[k] = dq, (dv - Minv * c[None, :]) if damped else dv, data.ddq
                K[i, :, :n], K[i, :, n:] = Y[:, n:], ACC
                KZ[i, :, :n] = Z[:, n:]
                KZ[i, :, n:] = DQ @ Z[:, :n] + DV @ Z[:, n:]
            step = Z0 + hz * (self.b @ KZ.reshape(S, -1)).reshape(B, nx, nx + 1)
            step[:, :, -1] += (self.b @ K.reshape(S, -1)).reshape(B, nx)
            X = X + hb * (self.b @ K.reshape(S, -1)).reshape(B, nx)
            Phi = step[:, :, :nx] @ Phi
            s = (step[:, :, :nx] @ s[:, :, None])[:, :, 0] + step[:, :, -1] / m
        return X, Phi, s


def flow_for(robot) -> PinocchioFlow | None:
    """The Pinocchio flow of a chain robot (one with a ``pinocchio.Model``), else None."""
    return PinocchioFlow(robot) if isinstance(getattr(robot, "model", None), pin.Model) else None
