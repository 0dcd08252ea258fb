"""Digital control: a continuous law sampled at ``rate`` Hz with a zero-order hold.

The law is evaluated only at t_k = k / rate (k = 0, 1, ...), from a measurement of (q, qd) that
may carry seeded Gaussian noise, and its output is applied ``delay`` whole samples later and held
until the next sample. Until the first delayed output exists (k < delay) the output computed at
t_0 is applied. An integral state (law 'pid') becomes a discrete (forward Euler) sum
z_{k+1} = z_k + e_k / rate. The plant integration restarts at every sample instant and at every
break of the plan (pipeline.sim.scipy_backend.simulate calls ``sample`` before each piece).
"""

from __future__ import annotations

import numpy as np


def sample_breaks(plan_breaks: np.ndarray, rate: float, tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """Restart instants (M+1,) = plan breaks and sample instants merged, and a flag (M,) per piece:
    does the piece start at a sample instant. A sample within ``tol`` s of a plan break is snapped to it."""
    plan_breaks = np.asarray(plan_breaks, float)
    T = plan_breaks[-1]
    ts = np.arange(int(np.ceil(T * rate - 1e-9))) / rate
    ts = ts[ts < T - tol]
    near = np.abs(ts[:, None] - plan_breaks[None, :]).min(axis=1) <= tol
    merged = np.unique(np.concatenate([plan_breaks, ts[~near]]))
    snapped = np.concatenate([ts[~near], [plan_breaks[np.argmin(np.abs(plan_breaks - s))] for s in ts[near]]])
    starts = merged[:-1]
    is_sample = np.zeros(len(starts), bool)
    if len(snapped):
        is_sample = np.abs(starts[:, None] - snapped[None, :]).min(axis=1) <= tol
    return merged, is_sample


class SampledController:
    """Zero-order-hold wrapper ``(t, q, qd, z, piece) -> (Q_held, None)`` around a continuous
    Controller, for pipeline.sim.scipy_backend.simulate on the breaks of ``sample_breaks``.

    Parameters
    ----------
    inner : Controller        the continuous law (called with the plan's piece index)
    plan_breaks : (K+1,) s    the plan's breaks (for the piece index of ``inner``)
    breaks : (M+1,) s, is_sample : (M,) bool   from ``sample_breaks``
    rate : Hz; noise_std : rad (and rad/s for qd); seed : int; delay : whole samples >= 0
    """

    n_aux = 0

    def __init__(self, inner, plan_breaks, breaks, is_sample, rate: float, noise_std: float = 0.0,
                 seed: int = 0, delay: int = 0):
        self.inner, self.rate, self.delay = inner, float(rate), int(delay)
        self.plan_breaks, self.breaks, self.is_sample = np.asarray(plan_breaks), np.asarray(breaks), is_sample
        self.noise_std, self.rng = float(noise_std), np.random.default_rng(seed)
        self.z = np.zeros(int(getattr(inner, "n_aux", 0)))
        self.outputs: list[np.ndarray] = []
        self.held: dict[int, np.ndarray] = {}

    def _plan_piece(self, t: float) -> int:
        k = int(np.searchsorted(self.plan_breaks, t, side="right") - 1)
        return min(max(k, 0), len(self.plan_breaks) - 2)

    def sample(self, k: int, t: float, y: np.ndarray) -> None:
        """Called at the start of piece k (time t, plant state y = [q; qd]): sample if t is a sample instant."""
        if self.is_sample[k]:
            n = len(y) // 2
            q, qd = y[:n].copy(), y[n:2 * n].copy()
            if self.noise_std > 0:
                q += self.rng.normal(0.0, self.noise_std, n)
                qd += self.rng.normal(0.0, self.noise_std, n)
            Q, zdot = self.inner(t, q, qd, self.z, self._plan_piece(t))
            if zdot is not None:
                self.z = self.z + np.asarray(zdot, float) / self.rate
            self.outputs.append(np.asarray(Q, float))
            j = len(self.outputs) - 1 - self.delay
            self.current = self.outputs[max(j, 0)]
        self.held[k] = self.current

    def __call__(self, t, q, qd, z, piece):
        return self.held[piece], None
