"""Time one warm-started QP step of ``law: qp`` (pipeline.control.qp.TorqueQP) for 7 joints.

A random SPD metric M (n x n) is perturbed slightly from step to step (as D^-1 changes along a
trajectory) and the target Q_ref lies outside the torque box, so every step calls OSQP
(update P and q, warm start, solve, polish the active set). Reports microseconds per step.

    python benchmarks/qp_step.py [--joints 7] [--steps 2000] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pipeline.control.qp import TorqueQP


def bench(n: int = 7, steps: int = 2000, seed: int = 0) -> dict:
    """Median / mean / p95 wall time (us) of one warm QP step, and mean OSQP iterations."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    M0 = A @ A.T + n * np.eye(n)
    lim = np.full(n, 50.0)
    qp = TorqueQP(lim)
    r0 = rng.uniform(-2, 2, n) * lim
    qp.solve(M0, r0 * 1.5 + 100)  # setup (not timed below)
    times = []
    for k in range(steps):
        E = 1e-3 * rng.normal(size=(n, n))
        M = M0 + E @ E.T
        r = r0 + 2.0 * np.sin(1e-2 * k + np.arange(n))
        tic = time.perf_counter()
        qp.solve(M, r)
        times.append(time.perf_counter() - tic)
    us = np.array(times) * 1e6
    it = np.asarray(qp.iterations[1:], float)
    return {"joints": n, "steps": steps, "median_us": float(np.median(us)), "mean_us": float(us.mean()),
            "p95_us": float(np.percentile(us, 95)), "osqp_solve_mean_us": float(np.mean(qp.solve_times[1:]) * 1e6),
            "iterations_mean": float(it.mean()), "polished_fraction": qp.polished / max(len(qp.iterations), 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--joints", type=int, default=7)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    r = bench(a.joints, a.steps, a.seed)
    print(f"warm QP step, {r['joints']} joints, {r['steps']} steps: median {r['median_us']:.1f} us, "
          f"mean {r['mean_us']:.1f} us, p95 {r['p95_us']:.1f} us (OSQP update+solve {r['osqp_solve_mean_us']:.1f} us); "
          f"mean {r['iterations_mean']:.1f} iterations, {100 * r['polished_fraction']:.0f} % polished")


if __name__ == "__main__":
    main()
