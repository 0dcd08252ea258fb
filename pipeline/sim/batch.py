"""Many plants of one class under one compiled loop, integrated together: K copies of the
closed-loop ODE stacked into one CVODES problem (the sweep's fast path).

CVODES costs ~5 us per step whatever the system's size, several times the cost of a small arm's
right-hand side; stacking K samples pays that once per step for all of them (the right-hand
side is the loop's own, compiled once and mapped over the K columns). The pieces of the plan are
shared, so every sample restarts at the same breaks, as in :func:`casadi_backend.integrate`.

Error control. CVODES tests the weighted RMS norm of the local error over all K samples; with
the tolerances divided by sqrt(K), each sample's share of that test is bounded exactly as in a
run of its own, so batching never loosens a sample's error control. A sample's values still
depend on its companions (the step sequence is shared) at the level of the integration error:
they equal a single run to within the tolerances, not to the bit. K = 1 is the single run's own
integrator, so a batch of one is equal to ``run_law`` to the bit.

The peak torque is refined exactly as :func:`pipeline.sim.trajectory.peak_abs_torque` does (the
same instants, the same zooms), every sample of the batch in lockstep.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from pipeline.sim import casadi_backend as cb
from pipeline.sim.settings import Integration
from pipeline.sim.trajectory import sample_times
from pipeline.spec.faults import SolverError
from pipeline.util import interrupt
from pipeline.util.quiet import integrator_options
from pipeline.util.wall import WallGuard


@lru_cache(maxsize=64)
def _batch_integrator(rhs: ca.Function, K: int, m: int, rtol: float, atol: float, jit: bool) -> ca.Function:
    """CVODES on K stacked copies of ``rhs`` in normalised time, each with its own [a, h, p]."""
    if K == 1:
        return cb._integrator_of(rhs, m, rtol, atol, jit)
    ny, npar = rhs.size1_in(1), rhs.size1_in(2)
    one = None
    if jit:
        try:
            one = cb._jitted_ode(rhs)
        except RuntimeError:  # no working C compiler: the interpreted loop (the same numbers)
            one = None
    if one is None:
        tau_s, y_s, p_s = ca.SX.sym("tau"), ca.SX.sym("y", ny), ca.SX.sym("p", npar + 2)
        one = ca.Function("ode", [tau_s, y_s, p_s], [p_s[1] * rhs(p_s[0] + p_s[1] * tau_s, y_s, p_s[2:])])
    tau, Y, P = ca.MX.sym("tau"), ca.MX.sym("Y", ny * K), ca.MX.sym("P", (npar + 2) * K)
    out = one.map(K)(tau, ca.reshape(Y, ny, K), ca.reshape(P, npar + 2, K))
    dae: dict[str, Any] = {"x": Y, "p": P, "t": tau, "ode": ca.reshape(out, ny * K, 1)}
    grid = np.linspace(0.0, 1.0, m)
    s = float(np.sqrt(K))  # each sample's share of the WRMS test as in a run of its own
    opts: dict[str, Any] = {"abstol": atol / s, "reltol": rtol / s, "linear_multistep_method": "adams",
            "nonlinear_solver_iteration": "functional", "max_num_steps": 200000,
            **integrator_options()}
    integ = ca.integrator("IB", "cvodes", dae, 0.0, grid[1:] if m > 1 else [1.0], opts)
    cb._clear_jit_dir()
    return integ


@lru_cache(maxsize=128)
def _piece_fn(rhs: ca.Function, outputs: ca.Function, K: int, m: int, rtol: float, atol: float, jit: bool,
              torques: bool) -> ca.Function:
    """(x0 [ny K], p [(np+2) K], t [1, K m]) -> (states at tau = 1/(m-1) ... 1 (m > 1; else at
    tau = 1), [ny K, max(m-1, 1)]; and with ``torques`` the applied torque at the m instants t of
    each sample, start included, [n, K m]), one CasADi call: the states reach the torque map
    without a round trip through numpy (whose conversion would cost more than the map)."""
    integ = _batch_integrator(rhs, K, m, rtol, atol, jit)
    ny, npar = rhs.size1_in(1), rhs.size1_in(2)
    x0, p, t = ca.MX.sym("x0", ny * K), ca.MX.sym("p", (npar + 2) * K), ca.MX.sym("t", 1, K * m)
    xf = integ(x0=x0, p=p)["xf"]
    outs = [xf]
    if torques and m > 1:
        X0, Pm = ca.reshape(x0, ny, K), ca.reshape(p, npar + 2, K)
        Ys = ca.horzcat(*[ca.horzcat(X0[:, k], xf[k * ny:(k + 1) * ny, :]) for k in range(K)])
        Ps = ca.horzcat(*[ca.repmat(Pm[2:, k], 1, m) for k in range(K)])
        outs.append(cb._mapped(_torque_fn(outputs, jit), K * m)(t, Ys, Ps))
    return ca.Function("piece", [x0, p, t], outs)


def _step(cl, Y0: np.ndarray, span: tuple[np.ndarray, np.ndarray], P: np.ndarray, m: int, tol: Integration, *,
          t: np.ndarray | None = None, pad_to: int = 1) -> tuple[np.ndarray, np.ndarray | None]:
    """K samples from Y0 (K, ny), each on [a_k, a_k + h_k] (``span = (a, h)``, each (K,)) with
    parameters P (K, np): their states at the m instants of tau in [0, 1] (start included; shape
    (K, ny, m)), or at tau = 1 alone for m = 1 (shape (K, ny, 1)); with ``t`` (K, m), the
    instants' times, also the torques there (K, n, m). ``tol``: its rtol and atol. Fewer than
    ``pad_to`` samples are padded with resting copies (h = 0: no error, no steps), so that one
    integrator per stack size serves every subset; a single sample never is (it runs on the
    single run's own integrator)."""
    a, h = span
    K, ny = Y0.shape
    k = K if K == 1 else max(K, pad_to)
    if k > K:
        Y0, P = np.vstack([Y0, np.repeat(Y0[:1], k - K, 0)]), np.vstack([P, np.repeat(P[:1], k - K, 0)])
        a, h = np.concatenate([a, np.repeat(a[:1], k - K)]), np.concatenate([h, np.zeros(k - K)])
        if t is not None:
            t = np.vstack([t, np.repeat(t[:1], k - K, 0)])
    fn = _piece_fn(cl.rhs, cl.outputs, k, m, tol.rtol, tol.atol, cb._JIT["on"], t is not None)
    p = np.hstack([a[:, None], h[:, None], P])
    tt = np.zeros((1, k * m)) if t is None else t.reshape(1, -1)
    try:
        res = fn(Y0.ravel(), p.ravel(), tt)
    except RuntimeError as exc:
        interrupt.check()  # a Ctrl-C CasADi caught in the right-hand side is no solver failure
        raise SolverError(f"CVODES failed on a batch of {K}: {exc}") from None
    xf, Q = (res[0], res[1]) if t is not None and m > 1 else (res if isinstance(res, ca.DM) else res[0], None)
    Y = np.array(xf).reshape(k, ny, -1)[:K]
    if m > 1:
        Y = np.concatenate([Y0[:K, :, None], Y], axis=2)
    if Q is not None:
        Q = np.array(Q).reshape(cl.n, k, m).transpose(1, 0, 2)[:K]
    return Y, Q


@dataclass
class BatchRun:
    """K runs of one loop sampled on the plan's pieces (the instants of ``integrate``)."""

    t: np.ndarray            # (N,)
    Y: np.ndarray            # (K, ny, N) full states (plant, reference, integrators)
    Q: np.ndarray            # (K, n, N) applied torques
    P: np.ndarray            # (K, N, np) each sample's parameters at each instant
    pieces: list             # per piece (k, lo index, hi index): its columns in t
    n: int

    def final(self) -> tuple[np.ndarray, np.ndarray]:
        """(q(T), qd(T)) per sample, each (K, n)."""
        return self.Y[:, :self.n, -1], self.Y[:, self.n:2 * self.n, -1]


def integrate_batch(cl, y0: np.ndarray, breaks, params, thetas: np.ndarray, steps: Integration, *,
                    torques: bool = True, pad_to: int = 1) -> BatchRun:
    """Every sample (a row of ``thetas``, the plant vectors of a parametric loop) from ``y0``,
    piece by piece as :func:`casadi_backend.integrate` does; the same output instants
    (``steps``: tolerances, samples, wall-time bound). ``torques=False`` leaves ``Q`` empty (a run
    whose final state alone is wanted). ``pad_to``: see ``_step``."""
    K = len(thetas)
    breaks = np.asarray(breaks, float)
    guard = WallGuard(steps.max_wall_time, f"batch of {K}", "simulate.max_wall_time")  # a hang guard only
    Y = np.tile(np.asarray(y0, float), (K, 1))
    T_, Y_, Q_, P_, pieces, col = [], [], [], [], [], 0
    for k, tt in enumerate(sample_times(breaks, steps.samples)):
        a, b = float(breaks[k]), float(breaks[k + 1])
        if b <= a:
            continue
        guard.check()
        pk = np.asarray(params[k if len(params) > 1 else 0], float)
        Pk = np.hstack([np.tile(pk, (K, 1)), thetas])
        Yk, Qk = _step(cl, Y, (np.full(K, a), np.full(K, b - a)), Pk, len(tt), steps,
                       t=np.tile(tt, (K, 1)) if torques else None, pad_to=pad_to)
        T_.append(tt)
        Y_.append(Yk)
        if Qk is not None:
            Q_.append(Qk)
        P_.append(np.repeat(Pk[:, None, :], len(tt), axis=1))
        pieces.append((k, col, col + len(tt)))
        col += len(tt)
        Y = Yk[:, :, -1]
    if not np.all(np.isfinite(Y)):
        raise SolverError(f"batch of {K}: a state is not finite")
    t = np.concatenate(T_)
    Ys, Ps = np.concatenate(Y_, axis=2), np.concatenate(P_, axis=1)
    Q = np.concatenate(Q_, axis=2) if torques else np.empty((K, cl.n, 0))
    return BatchRun(t, Ys, Q, Ps, pieces, cl.n)


@lru_cache(maxsize=64)
def _torque_fn(outputs: ca.Function, jit: bool) -> ca.Function:
    """The loop's applied torque alone, (t, y, p) -> Q, compiled to C when ``jit`` (the same
    IEEE operations as the interpreted ``outputs``, see casadi_backend.set_jit)."""
    t, y, p = (ca.SX.sym(s, outputs.size1_in(i)) for i, s in enumerate(("t", "y", "p")))
    if jit:
        try:
            return cb._compiled("torque_jit", [t, y, p], [outputs(t, y, p)[0]])
        except RuntimeError:
            pass
    return ca.Function("torque", [t, y, p], [outputs(t, y, p)[0]])


ZOOM_SAMPLES, ZOOMS = 21, 3  # as peak_abs_torque: 21 instants per zoom, 3 zooms after the first look


def peaks_batch(cl, run: BatchRun, breaks, bound, tol: Integration, *, pad_to: int = 1) -> np.ndarray:
    """max_t |Q_i(t)| per sample and joint, (K, n): :func:`peak_abs_torque` on every sample, the
    zooms of all samples that need one integrated together (padded to ``pad_to``); ``bound``
    (n,) or None as there; ``tol``: the tolerances of the zooms' integrations."""
    breaks = np.asarray(breaks, float)
    K, n = run.Q.shape[0], run.n
    peaks = np.max(np.abs(run.Q), axis=2)
    t, N = run.t, len(run.t)
    piece_of = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, len(breaks) - 2)
    lock = _Lockstep(cl, run, {k: (lo, hi) for k, lo, hi in run.pieces}, tol, pad_to)
    for i in range(n):
        todo, lo, hi, pc = [], [], [], []
        for s in range(K):
            if bound is not None and peaks[s, i] >= bound[i]:
                continue
            j = int(np.argmax(np.abs(run.Q[s, i])))
            piece = int(piece_of[j])
            l_, h_ = max(t[max(j - 1, 0)], breaks[piece]), min(t[min(j + 1, N - 1)], breaks[piece + 1])
            if h_ - l_ <= 0:
                continue
            todo.append(s)
            lo.append(l_)
            hi.append(h_)
            pc.append(piece)
        if todo:
            best = lock.zoom(np.array(todo), (np.array(lo), np.array(hi)), np.array(pc), i)
            peaks[todo, i] = np.maximum(peaks[todo, i], best)
    return peaks


@dataclass(frozen=True, eq=False)
class _Lockstep:
    """Samples of one BatchRun integrated together from its stored samples (``cols``: per piece
    its columns in ``run.t``), as ``integrate``'s dense evaluators do for a single run."""

    cl: Any
    run: BatchRun
    cols: dict
    tol: Integration
    pad_to: int

    def zoom(self, S, window: tuple[np.ndarray, np.ndarray], pc, i) -> np.ndarray:
        """:func:`pipeline.util.numerics.zoom_argmax` of |Q_i| for the samples S on their windows
        ``(lo, hi)`` of pieces ``pc``, in lockstep."""
        lo, hi = window
        best = np.full(len(S), -np.inf)
        for _ in range(ZOOMS + 1):
            x = np.linspace(lo, hi, ZOOM_SAMPLES, axis=1)                      # (k, m)
            y_lo, P = self.state_at(S, lo, pc)
            _, Qm = _step(self.cl, y_lo, (lo, hi - lo), P, ZOOM_SAMPLES, self.tol, t=x, pad_to=self.pad_to)
            assert Qm is not None  # asked for with t
            y = np.abs(Qm[:, i, :])
            k_ = len(y)
            j = np.argmax(y, axis=1)
            r = np.arange(k_)
            best = np.maximum(best, y[r, j])
            h = x[:, 1] - x[:, 0]
            lo, hi = np.maximum(x[r, j] - h, lo), np.minimum(x[r, j] + h, hi)
        return best

    def state_at(self, S, tq, pc) -> tuple[np.ndarray, np.ndarray]:
        """(y(tq), p) of samples S, each integrated from its last stored sample at or before tq on
        its piece (as ``integrate``'s state_at does); samples already at a stored instant are not
        integrated."""
        run = self.run
        ys, Ps, need = [], [], []
        t0s = np.empty(len(S))
        for r, (s, tq_, k) in enumerate(zip(S, tq, pc)):
            c0, c1 = self.cols[int(k)]
            tt = run.t[c0:c1]
            j = max(int(np.searchsorted(tt, tq_, side="right")) - 1, 0)
            t0s[r] = tt[j]
            ys.append(run.Y[s, :, c0 + j])
            Ps.append(run.P[s, c0 + j])
            if tq_ > tt[j]:
                need.append(r)
        Y0, P = np.array(ys), np.array(Ps)
        if need:
            nd = np.array(need)
            Y0[nd] = _step(self.cl, Y0[nd], (t0s[nd], tq[nd] - t0s[nd]), P[nd], 1, self.tol,
                           pad_to=self.pad_to)[0][:, :, -1]
        return Y0, P
