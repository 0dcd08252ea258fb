"""Time one warm-started QP step of ``law: qp`` (pipeline.control.qp.TorqueQP) for 7 joints.

A random SPD metric M (n x n) is perturbed slightly from step to step (as D^-1 changes along a
trajectory) and the target Q_ref lies outside the torque box, so every step calls OSQP
(update P and q, warm start, solve, polish the active set). Reports microseconds per step:
median and p90 of the whole ``solve`` call, split into the OSQP part (update + warm start +
solve, timed inside ``solve``) and our Python around it (the rest: gathering Px and q, the
polish), against the issue's target of 50 us per step.

    python benchmarks/qp_step.py [--joints 7] [--steps 2000] [--seed 0] [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from pipeline.control.qp import TorqueQP

TARGET_US = 50.0


def bench(n: int = 7, steps: int = 2000, seed: int = 0, force_osqp: bool = False) -> dict:
    """Median / p90 wall time (us) of one warm QP step, its OSQP and Python parts, mean iterations.

    ``force_osqp`` forgets the previous active set before every step, so each step goes through
    OSQP (the cost of a step on which the binding bounds change)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    M0 = A @ A.T + n * np.eye(n)
    lim = np.full(n, 50.0)
    qp = TorqueQP(lim)
    r0 = rng.uniform(-2, 2, n) * lim
    qp.solve(M0, r0 * 1.5 + 100)  # setup (not timed below)
    Ms = [M0 + E @ E.T for E in 1e-3 * rng.normal(size=(steps, n, n))]
    rs = [r0 + 2.0 * np.sin(1e-2 * k + np.arange(n)) for k in range(steps)]
    times = np.empty(steps)
    osqp_us = np.zeros(steps)
    for k in range(steps):
        if force_osqp:
            qp._side = None
        calls = len(qp.solve_times)
        tic = time.perf_counter()
        qp.solve(Ms[k], rs[k])
        times[k] = time.perf_counter() - tic
        if len(qp.solve_times) > calls:
            osqp_us[k] = qp.solve_times[-1] * 1e6
    us = times * 1e6
    called = osqp_us > 0
    py_us = us - osqp_us
    it = np.asarray(qp.iterations[1:], float)
    o = osqp_us[called] if called.any() else np.zeros(1)
    return {"joints": n, "steps": steps, "median_us": float(np.median(us)), "p90_us": float(np.percentile(us, 90)),
            "osqp_median_us": float(np.median(o)), "osqp_p90_us": float(np.percentile(o, 90)),
            "python_median_us": float(np.median(py_us)), "python_p90_us": float(np.percentile(py_us, 90)),
            "iterations_mean": float(it.mean()) if len(it) else 0.0, "osqp_fraction": float(called.mean()),
            "reused_fraction": qp.reused / steps}


def machine() -> str:
    cpu = "?"
    try:
        cpu = next(ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    load = os.getloadavg()
    return (f"machine: {os.cpu_count()} cores, {cpu}, Python {platform.python_version()}; "
            f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (above {os.cpu_count()}: shared, times inflated)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--joints", type=int, default=7)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=5, help="independent runs; the median of their medians is reported")
    a = ap.parse_args()
    print(machine())
    for force, title in ((False, "warm QP step (active set of the previous step tried first, OSQP when it changes)"),
                         (True, "every step through OSQP (the previous active set forgotten before each step)")):
        runs = [bench(a.joints, a.steps, a.seed, force) for _ in range(a.repeats)]
        med = {k: float(np.median([r[k] for r in runs])) for k in runs[0] if k.endswith("_us")}
        r = runs[0]
        print(f"{title}, {r['joints']} joints, {r['steps']} steps x {a.repeats} runs (median over runs):")
        print(f"  whole step   median {med['median_us']:6.1f} us   p90 {med['p90_us']:6.1f} us   "
              f"target {TARGET_US:.0f} us: median / target = {med['median_us'] / TARGET_US:.2f}")
        print(f"  OSQP         median {med['osqp_median_us']:6.1f} us   p90 {med['osqp_p90_us']:6.1f} us   "
              f"(update P, q + warm start + solve, on the {100 * r['osqp_fraction']:.1f} % of steps that call it; "
              f"{r['iterations_mean']:.1f} iterations mean)")
        print(f"  our Python   median {med['python_median_us']:6.1f} us   p90 {med['python_p90_us']:6.1f} us   "
              f"(gather Px, q; exact KKT solve on the active set; answered on the previous active set: "
              f"{100 * r['reused_fraction']:.1f} % of steps)")
        print("  per-run medians of the whole step (us): " + ", ".join(f"{x['median_us']:.1f}" for x in runs))

if __name__ == "__main__":
    main()
