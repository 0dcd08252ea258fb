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

from pipeline.control.settings import Sampling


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
    sampling : Sampling   rate (Hz), delay (whole samples >= 0), noise std (rad, and rad/s for qd), seed
    """

    n_aux = 0

    def __init__(self, inner, plan_breaks, breaks, is_sample, sampling: Sampling):
        self.inner, self.rate, self.delay = inner, float(sampling.rate), int(sampling.delay)
        self.plan_breaks, self.breaks, self.is_sample = np.asarray(plan_breaks), np.asarray(breaks), is_sample
        self.noise_std, self.rng = float(sampling.noise_std), np.random.default_rng(sampling.seed)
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


# ---- the fast path: the held torque is constant on every sample interval ------------------------

H_MAX = 1e-3  # s: the longest fixed DOP853 step of the fast path (intervals are split into equal steps)


def dop853_step(plant):
    """CasADi ``step(x, Q, h) -> x(t + h)``: one explicit DOP853 step (the 12-stage, 8th-order
    Dormand-Prince pair's propagating weights, scipy's coefficients) of ``qdd = fd(q, qd, Q)`` with Q
    held constant; built once per plant model (cached on the robot)."""
    import casadi as ca
    from scipy.integrate._ivp import dop853_coefficients as C

    cache = plant.__dict__.setdefault("_maps", {})
    if ("dop853_step", 1) in cache:
        return cache[("dop853_step", 1)]
    n, fd = plant.nq, plant.fn.fd
    x, u, h = ca.MX.sym("x", 2 * n), ca.MX.sym("Q", n), ca.MX.sym("h")

    def f(y):
        return ca.vertcat(y[n:], fd(y[:n], y[n:], u))

    K: list = []
    for i in range(C.N_STAGES):
        yi = x
        for j in range(i):
            if C.A[i, j] != 0:
                yi = yi + (h * float(C.A[i, j])) * K[j]
        K.append(f(yi))
    xn = x
    for i in range(C.N_STAGES):
        if C.B[i] != 0:
            xn = xn + (h * float(C.B[i])) * K[i]
    step = ca.Function("dop853_step", [x, u, h], [xn])
    cache[("dop853_step", 1)] = step
    return step


def simulate_sampled(plant, x0: np.ndarray, breaks: np.ndarray, controller: SampledController, *,
                     samples: int = 400, label: str = "", h_max: float = H_MAX):
    """The sampled closed loop with fixed steps: on each interval of ``breaks`` the held torque is
    constant, so the plant is advanced by ceil(length / h_max) equal DOP853 steps (one compiled
    CasADi call each) instead of solve_ivp with Python callbacks. The output samples, the dense
    evaluator and the torque evaluator follow pipeline.sim.scipy_backend.simulate (same instants).

    Accuracy: at 1 kHz (h = 1 ms) scipy's adaptive DOP853 at rtol 1e-12 takes this very step on
    every interval (one accepted step each), so both paths agree to round-off there; for longer
    intervals the split into steps <= h_max keeps the local error ~ h^9 (tests/test_digital.py
    checks the agreement with the adaptive path).
    """
    from pipeline.sim.trajectory import Trajectory

    n = plant.nq
    run = _HeldRun(dop853_step(plant), controller, h_max)
    run.advance(np.asarray(x0, float).copy(), breaks)
    ts, Y = run.samples(samples)
    Qa = np.array([controller.held[k] for k in run.piece_of_sample], float)
    qs, qds = Y[:, :n], Y[:, n:2 * n]
    qdds = np.array(plant.mapped("fd", len(ts))(qs.T, qds.T, Qa.T)).T
    ee = np.array(plant.mapped("ee", len(ts))(qs.T)).T if plant.has_ee else None

    def dense(t, piece):
        if piece not in run.starts:
            raise ValueError(f"no piece {piece}")
        yk = run.state(t, piece)
        q, qd = yk[:n], yk[n:2 * n]
        return q, qd, np.array(plant.fn.fd(q, qd, controller.held[piece])).reshape(n)

    def torque_at(t, piece):
        if piece not in run.starts:
            raise ValueError(f"no piece {piece}")
        return np.asarray(controller.held[piece], float)

    return Trajectory(ts, qs, qds, qdds, Qa, np.asarray(breaks, float), dense, label, ee, torque_at)


class _HeldRun:
    """The plant under a held torque, advanced by fixed DOP853 steps of at most ``h_max``."""

    def __init__(self, step, controller: SampledController, h_max: float):
        self.step, self.controller, self.h_max = step, controller, h_max
        self.starts: dict[int, tuple[float, np.ndarray]] = {}   # piece -> (start time, state there)
        self.ends: dict[int, np.ndarray] = {}                    # piece -> state at its end
        self.kept: list[tuple[int, float, float]] = []           # (k, a, b) of the non-empty pieces
        self.piece_of_sample: list[int] = []

    def _steps(self, dt: float) -> int:
        return max(1, int(np.ceil(dt / self.h_max - 1e-9)))

    def advance(self, y: np.ndarray, breaks: np.ndarray) -> None:
        """Every interval of ``breaks``: sample the law at its start, then hold its torque."""
        for k, (a, b) in enumerate(zip(breaks[:-1], breaks[1:])):
            if b <= a:
                continue
            self.controller.sample(k, a, y)
            Q = self.controller.held[k]
            self.starts[k] = (a, y)
            m = self._steps(b - a)
            for _ in range(m):
                y = np.array(self.step(y, Q, (b - a) / m)).ravel()
            self.kept.append((k, a, b))
        # the state at the end of each interval: the next interval's start, or the final y
        for (k, a, b), nxt in zip(self.kept, self.kept[1:] + [None]):
            self.ends[k] = self.starts[nxt[0]][1] if nxt is not None else y

    def state(self, t: float, k: int) -> np.ndarray:
        a, ya = self.starts[k]
        dt = t - a
        if dt <= 0:
            return ya
        m = self._steps(dt)
        yk = ya
        for _ in range(m):
            yk = np.array(self.step(yk, self.controller.held[k], dt / m)).ravel()
        return yk

    def samples(self, samples: int) -> tuple[np.ndarray, np.ndarray]:
        """(t (N,), y (N, 2n)) at the instants of sample_times per interval; the interior ones
        by one mapped batch of steps."""
        from pipeline.sim.trajectory import sample_times

        kept, held = self.kept, self.controller.held
        tts = sample_times(np.array([a for _, a, _ in kept] + [kept[-1][2]]), samples)
        ts: list[float] = []
        Y: list[np.ndarray | None] = []
        todo: list[tuple[int, int, float]] = []  # (row, k, t) of the interior samples
        for (k, a, b), tt in zip(kept, tts):
            for j, t in enumerate(tt):
                ts.append(t)
                self.piece_of_sample.append(k)
                if j == 0:
                    Y.append(self.starts[k][1])
                elif j == len(tt) - 1:
                    Y.append(self.ends[k])
                else:
                    Y.append(None)
                    todo.append((len(Y) - 1, k, t))
        if todo:
            Ya = np.array([self.starts[k][1] for _, k, _ in todo]).T
            U = np.array([held[k] for _, k, _ in todo]).T
            dts = np.array([t - self.starts[k][0] for _, k, t in todo])
            ms = np.maximum(1, np.ceil(dts / self.h_max - 1e-9).astype(int))
            smap = self.step.map(len(todo))
            for j in range(int(ms.max())):
                Ya = np.array(smap(Ya, U, np.where(j < ms, dts / ms, 0.0)))
            for (row, _, _), col in zip(todo, Ya.T):
                Y[row] = col
        return np.array(ts), np.array(Y, dtype=float)
