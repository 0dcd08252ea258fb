"""Compiled simulation: plan, plant and controller as one CasADi ODE, integrated by CVODES.

The reference is carried as part of the state where it is itself an ODE solution (the plan of a
torque schedule is the nominal model driven by it), or as an expression of time (cubic, set
points); a piece k of the motion has its own parameter vector p_k (the schedule's torque, a set
point). Each piece is integrated on its own (the integrator restarts at every break, so torque
jumps are never smeared) in normalised time tau in [0, 1], t = a + h tau, so one integrator
object serves every piece of the same sample count.

This is the fast path of the stages; ``pipeline.sim.scipy_backend`` (scipy DOP853 with Python callbacks)
is the general path and the independent cross-check used in tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from pipeline.control.laws import law_sx
from pipeline.control.settings import Law
from pipeline.sim.settings import Integration
from pipeline.sim.trajectory import Trajectory, sample_times
from pipeline.spec.faults import SolverError
from pipeline.util import interrupt
from pipeline.util.quiet import integrator_options
from pipeline.util.wall import WallGuard


@dataclass(frozen=True)
class ReferenceModel:
    """Desired motion as CasADi expressions.

    ``nz`` reference states with initial value ``z0`` and ``zdot = ode(t, z, p)``;
    ``desired(t, z, p) -> (q_d, qd_d, qdd_d)``; ``feedforward(t, z, p) -> Q_c`` (15.37);
    ``params`` (K, np): p of each piece; ``breaks`` (K+1,).
    """

    nz: int
    z0: np.ndarray
    ode: ca.Function
    desired: ca.Function
    feedforward: ca.Function
    params: np.ndarray
    breaks: np.ndarray


def _funcs(n, nz, npar, build):
    t, z, p = ca.SX.sym("t"), ca.SX.sym("z", nz), ca.SX.sym("p", npar)
    zdot, qd_, qdd_, qddd_, ff = build(t, z, p)
    return (ca.Function("ref_ode", [t, z, p], [zdot]),
            ca.Function("desired", [t, z, p], [qd_, qdd_, qddd_]),
            ca.Function("feedforward", [t, z, p], [ff]))


def reference_from_schedule(model, schedule, x0) -> ReferenceModel:
    """Plan of a piecewise-constant torque schedule: the nominal model driven by it."""
    n = model.nq

    def build(t, z, p):
        acc = model.fn.fd(z[:n], z[n:], p)
        return ca.vertcat(z[n:], acc), z[:n], z[n:], acc, p

    ode, des, ff = _funcs(n, 2 * n, n, build)
    return ReferenceModel(2 * n, np.asarray(x0, float), ode, des, ff, np.asarray(schedule.values, float),
                          np.asarray(schedule.breaks, float))


def reference_from_modes(model, breaks, params, x0, mixed) -> ReferenceModel:
    """Plan of a schedule with state arcs (optimal.arcs): piece k holds p_k = [Q_given; s], the
    joints with s_i = 1 at the given torque, the others at qdd_i = 0; ``mixed(x, p) -> [xdot; Q]``."""
    n = model.nq

    def build(t, z, p):
        out = mixed(z, p)
        return out[:2 * n], z[:n], z[n:], out[n:2 * n], out[2 * n:]

    ode, des, ff = _funcs(n, 2 * n, 2 * n, build)
    return ReferenceModel(2 * n, np.asarray(x0, float), ode, des, ff, np.asarray(params, float),
                          np.asarray(breaks, float))


def reference_from_retimed(model, breaks, params) -> ReferenceModel:
    """A piecewise-cubic path q(s) followed with a TOPP-RA timing (optimal.state_limited.RetimedMotion):
    piece i holds p_i = [q_k; v_k; aL_k; aR_k; t_k; h_k; s_i; sd_i; u_i; t_i] (4n + 6): the path
    piece (acceleration in s linear from aL_k to aR_k over [t_k, t_k + h_k]) and the timing
    s = s_i + sd_i tau + u_i tau^2/2, tau = t - t_i; the feedforward is the inverse dynamics (15.33)."""
    n = model.nq

    def build(t, z, p):
        q0, v0, aL, aR = p[:n], p[n:2 * n], p[2 * n:3 * n], p[3 * n:4 * n]
        tk, h, s0, sd0, u, ti = (p[4 * n + j] for j in range(6))
        tau = t - ti
        sdot = sd0 + u * tau
        sig = s0 + sd0 * tau + u * tau**2 / 2 - tk
        jerk = (aR - aL) / h
        q = q0 + v0 * sig + aL * sig**2 / 2 + jerk * sig**3 / 6
        q1 = v0 + aL * sig + jerk * sig**2 / 2
        q2 = aL + jerk * sig
        qd, qdd = q1 * sdot, q2 * sdot**2 + q1 * u
        return ca.SX(0, 1), q, qd, qdd, model.fn.id(q, qd, qdd)

    ode, des, ff = _funcs(n, 0, 4 * n + 6, build)
    return ReferenceModel(0, np.zeros(0), ode, des, ff, np.asarray(params, float), np.asarray(breaks, float))


def reference_from_cubic(model, q0, qf, T) -> ReferenceModel:
    """q0 + (qf - q0)(3 s^2 - 2 s^3), s = t/T, with its inverse-dynamics feedforward."""
    n = model.nq
    q0, dq = ca.DM(np.asarray(q0, float)), ca.DM(np.asarray(qf, float) - np.asarray(q0, float))

    def build(t, z, p):
        s = t / T
        q = q0 + dq * (3 * s**2 - 2 * s**3)
        qd = dq * (6 * s - 6 * s**2) / T
        qdd = dq * (6 - 12 * s) / T**2
        return ca.SX(0, 1), q, qd, qdd, model.fn.id(q, qd, qdd)

    ode, des, ff = _funcs(n, 0, 0, build)
    return ReferenceModel(0, np.zeros(0), ode, des, ff, np.zeros((1, 0)), np.array([0.0, float(T)]))


def reference_from_setpoints(model, breaks, qs) -> ReferenceModel:
    """Constant set points q_k on [breaks[k], breaks[k+1]); feedforward G(q_k)."""
    n = model.nq

    def build(t, z, p):
        zero = ca.SX.zeros(n)
        return ca.SX(0, 1), p, zero, zero, model.fn.G(p)

    ode, des, ff = _funcs(n, 0, n, build)
    return ReferenceModel(0, np.zeros(0), ode, des, ff, np.asarray(qs, float), np.asarray(breaks, float))


def reference_hold(model, breaks, q, Q) -> ReferenceModel:
    """Rest at ``q`` (n,) on [breaks[0], breaks[-1]] with the constant feedforward ``Q`` (n,):
    the settle window after a plan (the open-loop replay holds the plan's final torque there,
    the controllers' hold has Q = G(q) of the nominal model)."""
    n = model.nq

    def build(t, z, p):
        zero = ca.SX.zeros(n)
        return ca.SX(0, 1), p[:n], zero, zero, p[n:]

    ode, des, ff = _funcs(n, 0, 2 * n, build)
    params = np.concatenate([np.asarray(q, float), np.asarray(Q, float)])[None, :]
    return ReferenceModel(0, np.zeros(0), ode, des, ff, params, np.asarray(breaks, float))


@dataclass(frozen=True)
class ClosedLoop:
    """State y = [q; qd (plant); z (reference); xi (integral of e, 'pid' only)];
    ``rhs(t, y, p)`` and ``outputs(t, y, p) -> (Q, qdd, q_d, qd_d)``. ``p`` is the piece's
    reference parameters followed, for a parametric plant, by the plant's ``theta`` (n_theta)."""

    n: int
    nz: int
    n_int: int
    rhs: ca.Function
    outputs: ca.Function
    n_theta: int = 0


def closed_loop(plant, model, ref: ReferenceModel, law: Law | str = "open_loop") -> ClosedLoop:
    """Plant under ``law`` ('open_loop' replays the feedforward, (15.37); others as in
    pipeline.control.laws, clipped to ``law.limits`` when ``law.saturate``), the controller using ``model``."""
    law = Law(law) if isinstance(law, str) else law
    n = plant.nq
    n_int = n if law.kind == "pid" else 0
    fd_theta = plant.parametric_fd()
    n_theta = 0 if fd_theta is None else fd_theta.size1_in(3)
    t = ca.SX.sym("t")
    y = ca.SX.sym("y", 2 * n + ref.nz + n_int)
    p_all = ca.SX.sym("p", ref.params.shape[1] + n_theta)
    p, theta = p_all[:ref.params.shape[1]], p_all[ref.params.shape[1]:]
    q, qd, z, xi = y[:n], y[n:2 * n], y[2 * n:2 * n + ref.nz], y[2 * n + ref.nz:]
    qdes, qddes, qdddes = ref.desired(t, z, p)
    ff = ref.feedforward(t, z, p)
    if law.kind == "open_loop":
        Q = ff
    else:
        Q = law_sx(law.kind, model, q, qd, (qdes, qddes, qdddes), law.gains)
        if law.kind in ("pid", "ff_pd"):
            Q = Q + ff
        if law.kind == "pid":
            Q = Q - ca.DM(np.asarray(law.gains.kI, float)) * xi
    if law.saturate and law.limits is not None:
        lim = ca.DM(np.asarray(law.limits, float))
        Q = ca.fmin(ca.fmax(Q, -lim), lim)
    # a parametric plant enters through theta, so every plant of its class shares this loop
    acc = plant.fn.fd(q, qd, Q) if fd_theta is None else fd_theta(q, qd, Q, theta)
    parts = [qd, acc, ref.ode(t, z, p)] + ([q - qdes] if n_int else [])
    rhs = ca.Function("rhs", [t, y, p_all], [ca.vertcat(*parts)])
    out = ca.Function("out", [t, y, p_all], [Q, acc, qdes, qddes])
    return ClosedLoop(n, ref.nz, n_int, rhs, out, n_theta)


@lru_cache(maxsize=512)
def _mapped(f: ca.Function, m: int) -> ca.Function:
    """``f.map(m)``, built once per function and width (a map costs ~0.1 ms to build)."""
    return f.map(m)


_JIT = {"on": False}  # sweeps switch it on in their worker processes (pipeline.sweep.execute)
_JIT_DIR: list[str] = []  # this process's folder for CasADi's generated C and shared objects


def _jit_dir() -> str:
    if not _JIT_DIR:
        import atexit
        import shutil
        import tempfile

        _JIT_DIR.append(tempfile.mkdtemp(prefix="pipeline-jit-"))
        atexit.register(shutil.rmtree, _JIT_DIR[0], True)
    return _JIT_DIR[0]


def _clear_jit_dir() -> None:
    """Delete the compiled files once loaded (the loaded code stays mapped), so that none
    outlives its compilation, even in a worker process that is killed."""
    import os

    for d in _JIT_DIR:
        for f in os.listdir(d):
            try:
                os.remove(os.path.join(d, f))
            except OSError:
                pass


def _compiled(name: str, ins: list, outs: list) -> ca.Function:
    """``ca.Function(name, ins, outs)`` compiled by CasADi's 'shell' JIT (gcc -O2), its files in
    this process's temporary folder (the functions derived from it, its Jacobian, too)."""
    return ca.Function(name, ins, outs, {
        "jit": True, "compiler": "shell", "jit_cleanup": False,
        "jit_options": {"flags": ["-O2"], "verbose": False, "directory": _jit_dir(), "cleanup": False}})


def set_jit(on: bool) -> bool:
    """Compile the closed loops' ODE right-hand sides to C (gcc -O2, CasADi's 'shell' JIT) from
    now on in this process; returns the previous setting. The compiled code performs the same
    IEEE operations in the same order as CasADi's SX virtual machine (no -ffast-math, no FMA on
    the default x86-64 target), so the runs are equal to the bit (tests/test_sweep.py); it pays
    off when one loop is integrated many times (a sweep: ~0.5 s of compilation per loop and
    process, then ~25 % less time per run)."""
    old, _JIT["on"] = _JIT["on"], bool(on)
    return old


def _integrator(rhs: ca.Function, m: int, rtol: float, atol: float) -> ca.Function:
    """CVODES (Adams, for these non-stiff arms) on tau in [0, 1] with m output instants."""
    return _integrator_of(rhs, m, rtol, atol, _JIT["on"])


@lru_cache(maxsize=64)
def _jitted_ode(rhs: ca.Function) -> ca.Function:
    """(tau, y, [a, h, p]) -> h rhs(a + h tau, y, p), compiled to C once per loop."""
    ny, npar = rhs.size1_in(1), rhs.size1_in(2)
    tau, y, p = ca.SX.sym("tau"), ca.SX.sym("y", ny), ca.SX.sym("p", npar + 2)
    return _compiled("ode_jit", [tau, y, p], [p[1] * rhs(p[0] + p[1] * tau, y, p[2:])])


@lru_cache(maxsize=256)
def _integrator_of(rhs: ca.Function, m: int, rtol: float, atol: float, jit: bool) -> ca.Function:
    ny, npar = rhs.size1_in(1), rhs.size1_in(2)
    f = None
    if jit:
        try:
            f = _jitted_ode(rhs)
        except RuntimeError:  # no working C compiler: the interpreted path (the same numbers)
            f = None
    dae: dict[str, Any]
    if f is not None:
        taum, ym, pm = ca.MX.sym("tau"), ca.MX.sym("y", ny), ca.MX.sym("p", npar + 2)
        dae = {"x": ym, "p": pm, "t": taum, "ode": f(taum, ym, pm)}
    else:
        tau, y, p = ca.SX.sym("tau"), ca.SX.sym("y", ny), ca.SX.sym("p", npar + 2)
        a, h = p[0], p[1]
        dae = {"x": y, "p": p, "t": tau, "ode": h * rhs(a + h * tau, y, p[2:])}
    grid = np.linspace(0.0, 1.0, m)
    opts: dict[str, Any] = {"abstol": atol, "reltol": rtol, "linear_multistep_method": "adams",
            "nonlinear_solver_iteration": "functional", "max_num_steps": 200000,
            **integrator_options()}
    integ = ca.integrator("I", "cvodes", dae, 0.0, grid[1:] if m > 1 else [1.0], opts)
    if f is not None:
        _clear_jit_dir()
    return integ


def integrate(cl: ClosedLoop, y0, breaks, params, steps: Integration, *, label: str = "", robot_for_ee=None,
              theta=None) -> tuple[Trajectory, np.ndarray]:
    """Integrate piece by piece; returns the sampled Trajectory (dense: integrate from the
    piece's start) and the final full state y(T).

    Parameters
    ----------
    cl : ClosedLoop
    y0 : (ny,) the loop's initial state [q; qd; z; xi]
    breaks : (K+1,) s, params : (K, np) or (1, np) the pieces and their reference parameters
    steps : Integration (rtol, atol, samples, max_wall_time)
    robot_for_ee : Robot or None, the plant whose end-effector path is sampled
    theta : (n_theta,) the plant's parameters, for a loop built on a parametric plant (ClosedLoop.n_theta > 0)
    """
    if cl.n_theta:
        theta = np.asarray(theta, float).reshape(cl.n_theta)
        params = [np.concatenate([np.asarray(pk, float), theta]) for pk in params]
    n = cl.n
    starts, y = _pieces(cl, np.asarray(y0, float), np.asarray(breaks, float), params, steps, label)
    t = np.concatenate([tt for _, _, _, _, tt, _ in starts])
    Y = np.hstack([Yk for *_, Yk in starts])
    Pm = np.hstack([np.repeat(pk[:, None], len(tt), axis=1) for _, _, _, pk, tt, _ in starts])
    N = len(t)
    Q, acc, _, _ = (np.array(v) for v in _mapped(cl.outputs, N)(t[None, :], Y, Pm))
    q, qd = Y[:n].T, Y[n:2 * n].T
    ee = None
    if robot_for_ee is not None and robot_for_ee.has_ee:
        ee = np.array(robot_for_ee.mapped("ee", N)(q.T)).T
    dense = _Dense(cl, starts, steps.rtol, steps.atol)
    return Trajectory(t, q, qd, acc.T, Q.T, np.asarray(breaks, float), dense.qqdqdd, label, ee, dense.torque_at,
                      dense.torque_span, dense.span), y


def _pieces(cl: ClosedLoop, y: np.ndarray, breaks: np.ndarray, params, steps: Integration, label: str):
    """Every non-empty piece integrated through its sample instants: ([(k, a, y_a, p_k, t (m,),
    Y (ny, m))], y(T)), each piece starting where the previous one ended."""
    guard = WallGuard(steps.max_wall_time, label or "simulation", "simulate.max_wall_time")  # a hang guard only
    starts = []
    for k, tt in enumerate(sample_times(breaks, steps.samples)):
        a, b = float(breaks[k]), float(breaks[k + 1])
        if b <= a:
            continue
        pk = np.asarray(params[k if len(params) > 1 else 0], float)
        guard.check()  # within a piece CVODES is bounded by its step count
        I = _integrator(cl.rhs, len(tt), steps.rtol, steps.atol)
        try:
            Yk = np.array(I(x0=y, p=np.concatenate([[a, b - a], pk]))["xf"])
        except RuntimeError as exc:
            interrupt.check()  # a Ctrl-C CasADi caught in the right-hand side is no solver failure
            raise SolverError(f"CVODES failed on [{a:.6g}, {b:.6g}] s: {exc}") from None
        Yk = np.hstack([y[:, None], Yk])
        starts.append((k, a, y.copy(), pk, tt, Yk))
        y = Yk[:, -1]
    return starts, y


@dataclass(frozen=True, eq=False)
class _Dense:
    """The exact evaluators of an integrated loop, from its stored samples (``_pieces``)."""

    cl: ClosedLoop
    starts: list
    rtol: float
    atol: float

    def state_at(self, tq, piece):
        """(y(tq), pk) on ``piece``: integrated from the last stored sample at or before tq (a
        pure function of tq: the samples are fixed), not from the piece's start, so that a
        controller querying the plan at every right-hand side call pays a short integration."""
        for k, a, ys, pk, tt, Yk in self.starts:
            if k == piece:
                j = int(np.searchsorted(tt, tq, side="right")) - 1
                if j < 0:
                    return ys, pk
                t0, y0 = float(tt[j]), Yk[:, j]
                if tq <= t0:
                    return y0, pk
                integ = _integrator(self.cl.rhs, 1, self.rtol, self.atol)
                return np.array(integ(x0=y0, p=np.concatenate([[t0, tq - t0], pk]))["xf"]).ravel(), pk
        raise ValueError(f"no piece {piece}")

    def qqdqdd(self, tq, piece):
        n = self.cl.n
        yq, pk = self.state_at(tq, piece)
        _, accq, _, _ = self.cl.outputs(tq, yq, pk)
        return yq[:n], yq[n:2 * n], np.array(accq).ravel()

    def torque_at(self, tq, piece):
        yq, pk = self.state_at(tq, piece)
        return np.array(self.cl.outputs(tq, yq, pk)[0]).ravel()

    def span(self, lo, hi, m, piece):
        """(q, qd, qdd, Q) at m equally spaced instants of [lo, hi] inside ``piece``, each (m, n):
        two integrations (to lo, then through the m instants) instead of one per instant."""
        n = self.cl.n
        y_lo, pk = self.state_at(lo, piece)
        if m == 1:
            Ym = y_lo[:, None]
        else:
            integ = _integrator(self.cl.rhs, m, self.rtol, self.atol)
            Ym = np.array(integ(x0=y_lo, p=np.concatenate([[lo, hi - lo], pk]))["xf"])
            Ym = np.hstack([y_lo[:, None], Ym])[:, :m]
        tm = np.linspace(lo, hi, m)
        Qm, accm, _, _ = _mapped(self.cl.outputs, m)(tm[None, :], Ym, np.repeat(pk[:, None], m, axis=1))
        return Ym[:n].T, Ym[n:2 * n].T, np.array(accm).T, np.array(Qm).T

    def torque_span(self, lo, hi, m, piece):
        return self.span(lo, hi, m, piece)[3]
