"""Plant integration with controller callbacks, restarting at every break.

Integration is adaptive (scipy solve_ivp, DOP853 by default) and restarts at each break of the
reference so that a jump of the torque is never smeared across a step.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from pipeline.sim.settings import Integration
from pipeline.sim.trajectory import Trajectory, sample_times
from pipeline.spec.faults import SolverError
from pipeline.util.wall import WallGuard


class Controller(Protocol):
    """``Q, zdot = controller(t, q, qd, z, piece)``; ``n_aux`` internal states z (e.g. an integral),
    starting from zero or from the controller's ``z0`` when it has one."""

    n_aux: int

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray, z: np.ndarray, piece: int): ...


def simulate(plant, x0: np.ndarray, breaks: np.ndarray, controller: Controller, steps: Integration, *,
             label: str = "") -> Trajectory:
    """Integrate ``D(q) qdd + H + G = Q`` of ``plant`` from state ``x0 = [q0; qd0]``.

    Parameters
    ----------
    plant : Robot
    x0 : (2n,) initial state
    breaks : (K+1,) restart instants 0 = t0 < ... < tK = T
    controller : Controller
    steps : Integration
        rtol, atol, solve_ivp's method, output samples, and max_wall_time (s; a simulation
        still running then stops with SolverError, never hangs)

    Returns
    -------
    Trajectory with samples and an exact dense evaluator.
    """
    from scipy.integrate import solve_ivp  # the general path only; the stages default to CVODES

    n = plant.nq
    na = int(getattr(controller, "n_aux", 0))
    fd = plant.fn.fd

    rtol, atol, method, samples, max_wall_time = steps.rtol, steps.atol, steps.method, steps.samples, steps.max_wall_time
    guard = WallGuard(max_wall_time, label or "simulation", "simulate.max_wall_time")  # a hang guard only

    def rhs(t, y, piece):
        guard.check()
        q, qd, z = y[:n], y[n:2 * n], y[2 * n:]
        Q, zdot = controller(t, q, qd, z, piece)
        qdd = np.array(fd(q, qd, Q)).reshape(n)
        return np.concatenate([qd, qdd, zdot]) if na else np.concatenate([qd, qdd])

    y = np.concatenate([np.asarray(x0, float), np.asarray(getattr(controller, "z0", np.zeros(na)), float)])
    sols = []
    for k, (a, b) in enumerate(zip(breaks[:-1], breaks[1:])):
        if b <= a:
            continue
        if hasattr(controller, "sample"):  # a sampled (digital) controller takes its measurement here
            controller.sample(k, a, y)
        sol = solve_ivp(rhs, (a, b), y, method=method, rtol=rtol, atol=atol, dense_output=True, args=(k,))
        if sol.status != 0:
            raise SolverError(f"integration failed on [{a:.6g}, {b:.6g}] s: {sol.message}")
        sols.append((k, a, b, sol.sol))
        y = sol.y[:, -1]

    def dense(t, piece):
        for k, a, b, s in sols:
            if k == piece:
                yk = s(t)
                q, qd = yk[:n], yk[n:2 * n]
                Q, _ = controller(t, q, qd, yk[2 * n:], k)
                return q, qd, np.array(fd(q, qd, Q)).reshape(n)
        raise ValueError(f"no piece {piece}")

    ts, qs, qds, qdds, Qs = [], [], [], [], []
    for (k, a, b, s), tt in zip(sols, sample_times(np.array([a for _, a, _, _ in sols] + [sols[-1][2]]), samples)):
        Y = s(tt)
        for j, t in enumerate(tt):
            q, qd = Y[:n, j], Y[n:2 * n, j]
            Q, _ = controller(t, q, qd, Y[2 * n:, j], k)
            ts.append(t); qs.append(q); qds.append(qd); Qs.append(np.asarray(Q, float))
            qdds.append(np.array(fd(q, qd, Q)).reshape(n))
    ee = None
    if plant.has_ee:
        ee = np.array(plant.mapped("ee", len(ts))(np.array(qs).T)).T
    def torque_at(t, piece):
        for k, a, b, s in sols:
            if k == piece:
                yk = s(t)
                return np.asarray(controller(t, yk[:n], yk[n:2 * n], yk[2 * n:], k)[0], float)
        raise ValueError(f"no piece {piece}")

    return Trajectory(np.array(ts), np.array(qs), np.array(qds), np.array(qdds), np.array(Qs),
                      np.asarray(breaks, float), dense, label, ee, torque_at)


class OpenLoop:
    """Replays a TorqueSchedule unchanged (the open-loop command Q_c of (15.37))."""

    n_aux = 0

    def __init__(self, schedule):
        self.schedule = schedule

    def __call__(self, t, q, qd, z, piece):
        return self.schedule(t, piece), None
