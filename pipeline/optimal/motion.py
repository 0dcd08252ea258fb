"""The exact motion of a collocation solution between its nodes (shared by the state-limited
stage's re-timing and the mesh refinement's defects)."""

from __future__ import annotations

import numpy as np

from pipeline.optimal.direct import DirectSolution


class CollocationMotion:
    """The motion of a collocation solution (optimal.direct.CollocationOCP): on interval k the
    acceleration is linear from aL_k to aR_k, so q, qd are its exact integrals from the node; the
    nodes are matched exactly (the transcription's own constraints). ``motion(t, k)`` and
    ``many(ts, k)``: (q, qd, qdd) on interval k."""

    def __init__(self, robot, direct: DirectSolution):
        self.robot, self.n = robot, robot.nq
        self.t = np.asarray(direct.t, float)
        self.X, self.A = np.asarray(direct.X, float), np.asarray(direct.A, float)

    def many(self, ts, k: int):
        n, h = self.n, self.t[k + 1] - self.t[k]
        tau = np.asarray(ts, float)[:, None] - self.t[k]
        q0, v0, aL, aR = self.X[k, :n], self.X[k, n:], self.A[k, 0], self.A[k, 1]
        j = (aR - aL) / h
        return (q0 + v0 * tau + aL * tau**2 / 2 + j * tau**3 / 6, v0 + aL * tau + j * tau**2 / 2, aL + j * tau)

    def __call__(self, t: float, k: int = 0):
        q, qd, qdd = self.many([t], k)
        return q[0], qd[0], qdd[0]
