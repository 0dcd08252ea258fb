"""Each joint's switch instants as the unknowns of the bang-bang refinement, so that switches of
different joints may pass each other.

Parametrised by its phase durations, a schedule fixes the order of all switches. When the optimum
has joint a's switch after joint b's but the guess has it before, the phase between them
collapses to zero and the solver stops on that bound: a point stationary for that order, not for
the problem. Measured on the Panda task (problems/panda_pick_place.yaml): 3 such collapsed
phases, Pontryagin's switching conditions off by 6e-2, 10 missed and 10 extra switches, which two
rounds of pulse insertion took 12 s to repair. With the instants as unknowns only a joint's own
switches keep their order (linear rows 0 <= t_i,1 <= t_i,2 <= ... <= T); the phases are the
intervals between the sorted instants. Where two joints' instants cross, the phase between them
has zero length, so the end state is continuous there (its derivative has a kink, as the torque
of the other joint on either side differs); from every start on the Panda the solve converges in
55-57 SLSQP iterations to the verified optimum, with no pulse round.

Unknowns z = (t_e / T0 for each switch e of the guess, T / T0); phase p of the sorted layout ends
at the p-th smallest instant, so d x(T) / d t_e = J[:, p] - J[:, p + 1] for e at position p, and
d x(T) / d T = J[:, E], with J the shooting Jacobian with respect to the phase durations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.optimal.structure import Structure


@dataclass(frozen=True)
class SwitchTimes:
    """A bang-bang schedule as switch instants: ``first`` (n,) the signs on the first phase,
    ``joints`` (E,) the joint each switch flips, ``T0`` (s) the scale of the unknowns."""

    first: np.ndarray
    joints: np.ndarray
    T0: float

    @classmethod
    def of(cls, structure: Structure) -> tuple["SwitchTimes", np.ndarray]:
        """(parametrisation, z0) of a structure. A phase boundary where k joints switch at once
        becomes k switches at the same instant."""
        t = np.concatenate([[0.0], np.cumsum(structure.durations)])
        T0 = max(float(t[-1]), 1e-300)
        times, joints = [], []
        for j in range(1, len(structure.durations)):
            for i in np.nonzero(structure.signs[j] != structure.signs[j - 1])[0]:
                times.append(t[j])
                joints.append(int(i))
        z0 = np.array(times + [t[-1]], float) / T0
        return cls(np.array(structure.signs[0], float), np.array(joints, int), T0), z0

    @property
    def E(self) -> int:
        return len(self.joints)

    def layout(self, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(order, durations (E + 1,) in s, signs (E + 1, n)): the switches sorted by instant
        (ties in guess order), the phases between them, and each phase's torque signs."""
        z = np.asarray(z, float)
        order = np.argsort(z[:self.E], kind="stable")
        edges = np.concatenate([[0.0], z[:self.E][order], [z[self.E]]])
        durations = np.maximum(np.diff(edges), 0.0) * self.T0
        signs = np.empty((self.E + 1, len(self.first)))
        signs[0] = self.first
        for p, e in enumerate(order):
            signs[p + 1] = signs[p]
            signs[p + 1, self.joints[e]] *= -1
        return order, durations, signs

    def chain(self, order: np.ndarray, J_tau: np.ndarray) -> np.ndarray:
        """d x(T) / dz from the shooting Jacobian with respect to the layout's durations."""
        Jz = np.empty((J_tau.shape[0], self.E + 1))
        Jz[:, order] = J_tau[:, :-1] - J_tau[:, 1:]
        Jz[:, self.E] = J_tau[:, self.E]
        return Jz * self.T0

    def ordering(self) -> np.ndarray:
        """A with A z >= 0: each joint's switches in their order, the last one before T (a switch
        at 0 sits on its bound z >= 0)."""
        rows = []
        for i in np.unique(self.joints):
            seq = list(np.nonzero(self.joints == i)[0]) + [self.E]
            for a, b in zip(seq[:-1], seq[1:]):
                r = np.zeros(self.E + 1)
                r[b], r[a] = 1.0, -1.0
                rows.append(r)
        return np.array(rows).reshape(len(rows), self.E + 1)

    def structure(self, z) -> Structure:
        """The layout of z as a phase structure (zero-length phases kept)."""
        _, durations, signs = self.layout(z)
        return Structure(signs, durations, True)
