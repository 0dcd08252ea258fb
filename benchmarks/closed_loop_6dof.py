"""Time a 1 s closed loop of a 6-joint arm (UR5, Pinocchio URDF model) under ``law: qp`` at 1 kHz.

The plan is a rest-to-rest cubic between two poses over 1 s (feedforward by inverse dynamics of
the nominal model); the plant carries a 2 kg payload. The controller is the QP law (computed
torque, omega = 20, xi = 1, projected on the URDF torque box by OSQP) sampled at 1 kHz with a
zero-order hold (pipeline.sim.digital). Timed: the closed loop itself (pipeline.sim.runs.simulate_law,
integration of the 1000 sample intervals and the output samples), median over repeats, on the
fast path (``simulate.sampled: fixed``) and the reference path (``adaptive``), with the breakdown

    controller  the law at the 1000 sample instants: CasADi data (Q_ctc, D) + TorqueQP.solve
    QP          TorqueQP.solve alone (OSQP calls and their polish; interior calls are a box test)
    dynamics    every evaluation of the plant's forward dynamics fd(q, qd, Q) (CasADi/Pinocchio)
    integration the rest of the loop: the integrator's own work (scipy solve_ivp / the fast
                path's step calls), restarts, output sampling

against the issue's target of 1 s for the 1 s loop.

    python benchmarks/closed_loop_6dof.py [--repeats 3] [--rate 1000] [--duration 1.0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import pipeline
from pipeline.control import qp as qpmod
from pipeline.control.laws import gains_for
from pipeline.control.settings import Gains, Law, Sampling
from pipeline.sim import runs

TARGET_S = 1.0
URDF = "example-robot-data:ur_description/urdf/ur5_robot.urdf"


def problem(rate: float = 1000.0, duration: float = 1.0) -> dict:
    return {"title": "UR5, cubic reference, qp law at 1 kHz", "source": "benchmark",
            "robot": {"model": "urdf", "urdf": URDF, "params": {"ee_frame": "tool0"}},
            "task": {"start": {"q": [0, -1.57, 0, -1.57, 0, 0]}, "goal": {"q": [1.2, -1.0, 1.0, -1.2, 1.0, 0.8]}},
            "perturbation": {"params": {"payload": 2.0}},
            "stages": {"reference": {"kind": "cubic", "duration": duration},
                       "track": {"controllers": [{"name": "qp", "law": "qp", "omega": 20, "xi": 1, "rate": rate}]}}}


class _Timed:
    """A callable wrapper accumulating wall time and calls."""

    def __init__(self, f):
        self.f, self.t, self.calls = f, 0.0, 0

    def __call__(self, *a):
        tic = time.perf_counter()
        try:
            return self.f(*a)
        finally:
            self.t += time.perf_counter() - tic
            self.calls += 1

    def __getattr__(self, name):  # .map etc. of the wrapped CasADi function (untimed)
        return getattr(self.f, name)


class _FnProxy:
    """The plant's function table with fd timed."""

    def __init__(self, fn, fd):
        self._fn, self.fd = fn, fd

    def __getattr__(self, name):
        return getattr(self._fn, name)


def closed_loop(p, plan, rate: float, sampled: str) -> dict:
    """One timed closed loop with its breakdown (s); ``sampled``: 'fixed' (fast path) or 'adaptive'."""
    from pipeline.sim.digital import dop853_step

    c = p.spec.stages.track.controllers[0]
    gains = gains_for(c, p.robot.nq)
    plant = p.plant
    fd = _Timed(plant.fn.fd)
    fn0 = plant.fn
    step0 = dop853_step(plant)
    tstep = _Timed(step0)
    solve0, call0 = qpmod.TorqueQP.solve, qpmod.QPController.__call__
    tq, tc = _Timed(solve0), _Timed(call0)
    qpmod.TorqueQP.solve = lambda self, M, r: tq(self, M, r)
    qpmod.QPController.__call__ = lambda self, *a: tc(self, *a)
    plant.fn = _FnProxy(fn0, fd)
    plant._maps[("dop853_step", 1)] = tstep
    sim = p.config.simulate.model_copy(update={"sampled": sampled})
    law = Law("qp", Gains(*gains), np.asarray(p.limits, float), sampling=Sampling(rate))
    try:
        tic = time.perf_counter()
        run = runs.simulate_law(plant, p.robot, plan, law, p.x0, sim, label="qp")  # LawRun: trajectory + OSQP stats
        total = time.perf_counter() - tic
    finally:
        plant.fn = fn0
        plant._maps[("dop853_step", 1)] = step0
        qpmod.TorqueQP.solve, qpmod.QPController.__call__ = solve0, call0
    traj = run.trajectory
    return {"T": plan.T, "total": total, "controller": tc.t, "controller_calls": tc.calls, "qp": tq.t, "dynamics": fd.t,
            "fd_calls": fd.calls, "steps": tstep.t, "step_calls": tstep.calls,
            "rest": total - tc.t - fd.t - tstep.t, "osqp": run.qp_stats or {}, "x_T": np.r_[traj.q[-1], traj.qd[-1]]}


def report(name: str, rs: list[dict]) -> dict:
    r = min(rs, key=lambda x: abs(x["total"] - np.median([y["total"] for y in rs])))  # the median run
    tot = r["total"]
    print(f"{name}: closed loop of {rs[0]['T']:g} s: median {tot:.3f} s over {len(rs)} runs "
          f"({', '.join('%.3f' % x['total'] for x in rs)}); target {TARGET_S * r['T']:.2f} s "
          f"(1 s per s of motion): ratio {tot / (TARGET_S * r['T']):.2f}")
    print(f"  controller   {r['controller']:.3f} s ({100 * r['controller'] / tot:4.1f} %), "
          f"{r['controller_calls']} calls (CasADi law data + QP); of which QP (TorqueQP.solve) {r['qp']:.3f} s")
    if r["fd_calls"]:
        print(f"  dynamics     {r['dynamics']:.3f} s ({100 * r['dynamics'] / tot:4.1f} %), {r['fd_calls']} fd "
              f"evaluations from Python ({1e6 * r['dynamics'] / max(r['fd_calls'], 1):.0f} us each)")
    if r["step_calls"]:
        print(f"  dynamics + integration (fixed DOP853 steps, 12 fd evaluations each inside CasADi) "
              f"{r['steps']:.3f} s ({100 * r['steps'] / tot:4.1f} %), {r['step_calls']} step calls "
              f"({1e6 * r['steps'] / r['step_calls']:.0f} us each)")
    print(f"  integration / rest {r['rest']:.3f} s ({100 * r['rest'] / tot:4.1f} %) "
          "(integrator's Python, restarts, output samples: mapped fd / ee, sampling wrapper)")
    print(f"  OSQP: {r['osqp']}")
    return r


def main() -> None:
    from qp_step import machine  # benchmarks/ is on sys.path when this runs as a script

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--duration", type=float, default=1.0,
                    help="plan duration (s); ~0.4 s makes the wrist torques reach their limits (OSQP called)")
    a = ap.parse_args()
    print(machine())
    p = pipeline.load(problem(a.rate, a.duration))
    plan = pipeline.run(p, stages=["reference"]).plan
    print(f"UR5 (6 joints), plan T = {plan.T:g} s, qp law at {a.rate:g} Hz ZOH, torque limits "
          f"{np.round(p.limits, 1).tolist()}, integrator {p.config.simulate.method} rtol {p.config.simulate.rtol:g}")
    for sampled in ("fixed", "adaptive"):
        closed_loop(p, plan, a.rate, sampled)  # warm-up (CasADi functions, OSQP import)
    fixed = report("fast path (sampled: fixed)", [closed_loop(p, plan, a.rate, "fixed") for _ in range(a.repeats)])
    ada = report("reference path (sampled: adaptive, solve_ivp)",
                 [closed_loop(p, plan, a.rate, "adaptive") for _ in range(max(1, a.repeats // 2))])
    d = np.abs(fixed["x_T"] - ada["x_T"]).max()
    print(f"fast / reference: {fixed['total'] / ada['total']:.3f}; max |x(T) fast - x(T) reference| = {d:.2e}")

if __name__ == "__main__":
    main()
