"""The plan: the motion every later stage replays or tracks, whichever stage made it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from pipeline.sim.trajectory import Trajectory
from pipeline.sim.verdict import Verdict


@dataclass(frozen=True)
class Plan:
    """A desired motion with its torques, as the optimal or the reference stage hands it on.

    Attributes
    ----------
    trajectory : Trajectory
        The plan sampled on its pieces: t (N,), q, qd, qdd, Q (N, n), SI units; ``breaks`` are
        the instants where the torque may jump (switch times included).
    schedule : callable
        ``schedule(t, piece) -> Q (n,)``, the feedforward torque Q_c(t) the replay applies.
    reference : object
        The same motion as CasADi expressions (sim.casadi_backend.ReferenceModel), for the
        compiled closed loops.
    switch_times : tuple of tuple of float
        Per joint, the instants its torque switches between its limits (s); empty when the
        plan has no bang-bang structure (a given reference, a direct-grid solution).
    verdict : Verdict or None
        How far the plan is known to be optimal: ``verdict.kind`` for code, ``str(verdict)`` in
        words (e.g. 'bang-bang, maximum principle verified'; pipeline.sim.verdict.GIVEN_REFERENCE
        for a given reference); None for an intermediate plan (a candidate's open-loop check).
    method : str
        How it was computed.
    """

    trajectory: Trajectory
    schedule: Callable[..., np.ndarray] = field(repr=False)
    reference: Any = field(repr=False)
    switch_times: tuple[tuple[float, ...], ...] = ()
    verdict: Verdict | None = None
    method: str = ""
    loops: dict = field(default_factory=dict, repr=False, compare=False)  # compiled closed loops (sim.runs.compiled_loop)

    @property
    def T(self) -> float:
        """Duration (s)."""
        return float(self.trajectory.breaks[-1])

    @property
    def t(self) -> np.ndarray:
        return self.trajectory.t

    @property
    def q(self) -> np.ndarray:
        return self.trajectory.q

    @property
    def qd(self) -> np.ndarray:
        return self.trajectory.qd

    @property
    def qdd(self) -> np.ndarray:
        return self.trajectory.qdd

    @property
    def tau(self) -> np.ndarray:
        """Joint torques (forces for prismatic joints), shape (N, n)."""
        return self.trajectory.Q
