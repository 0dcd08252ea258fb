"""Samples/s of ``pipeline sweep`` on exercise 8 (replay + ctc + ctc_saturated per sample), for
1 worker (in process) and 2 workers (a dask LocalCluster, its start-up excluded: the cluster's
first tasks, which also compute the plan and compile the loops, warm it up), the total time of
the sweep against the 60 s target of issue 13 (10^4 samples on 2 cores), and the overhead per
sample against the bare closed-loop simulations: stacked as the sweep integrates them
(pipeline.sim.batch), and one by one as `pipeline run` does (simulate_law, 3 runs).

    python benchmarks/sweep.py [--samples N] [--no-jit]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
TARGET_S = 60.0  # issue 13, item 5: 10^4 samples in at most 60 s on 2 cores


def doc(samples: int) -> dict:
    from pipeline.spec.yaml_io import read_yaml

    d, _ = read_yaml(ROOT / "problems" / "exercise_08.yaml")
    # issue 13 item 5: replay, computed torque, saturated computed torque (the OSQP law, which
    # runs from Python on the scipy path, is not part of this benchmark)
    tr = d["stages"]["track"]
    tr["controllers"] = [c for c in tr["controllers"] if c["law"] != "qp"]
    d["sweep"] = {"samples": samples, "seed": 1,
                  "params": {"m1": {"uniform": [0.9, 1.1]}, "m2": {"normal": [1.0, 0.05]}},
                  "success": {"final_error_q": 0.05, "peak_torque_ratio": 1.0}}
    return d


def stacked(problem, values, names, samples: int) -> float:
    """s per sample of the stacked closed-loop simulations alone (pipeline.sim.tracking.run_stacked:
    the replay's and both controllers' stacked integrations, peaks included) on the first
    ``samples`` samples, in the sweep's stacks, without the sweep's bookkeeping."""
    from pipeline.control.laws import law_of
    from pipeline.control.settings import Law
    from pipeline.sim.casadi_backend import set_jit
    from pipeline.sim.tracking import run_stacked
    from pipeline.sweep.batched import stack_size
    from pipeline.sweep.execute import prepared, worker_document

    wp, plan = prepared(json.dumps(worker_document(problem), sort_keys=True), problem.id)
    ctrls, n, k = wp.spec.stages.track.controllers, wp.robot.nq, stack_size(wp)
    pl, sim = plan.plan, wp.config.simulate
    laws = [law_of(c, n, wp.limits, wp.velocity_limits) for c in ctrls]
    plants = [wp.robot.with_params(**dict(zip(names, map(float, v)))) for v in values[:samples]]
    old = set_jit(os.environ.get("PIPELINE_SWEEP_JIT", "1") != "0")
    try:
        def once(ps):
            run_stacked(ps, wp.robot, pl, Law(), wp.x0, sim, k, peaks=False)
            for law in laws:
                run_stacked(ps, wp.robot, pl, law, wp.x0, sim, k)

        once(plants[:k])  # warm: the stacks' integrators
        t0 = time.perf_counter()
        for s in range(0, len(plants), k):
            once(plants[s:s + k])
        return (time.perf_counter() - t0) / len(plants)
    finally:
        set_jit(old)


def bare(problem, values, names, reps: int) -> tuple[float, float]:
    """(s per sample of the 3 simulate_law calls alone, s per sample of the 2 peak refinements),
    with the sweep's compiled loops (JIT as in the workers)."""
    from pipeline.control.laws import law_of
    from pipeline.control.settings import Law
    from pipeline.sim.casadi_backend import set_jit
    from pipeline.sim.runs import simulate_law
    from pipeline.sim.tracking import clip_bound
    from pipeline.sim.trajectory import peak_abs_torque
    from pipeline.sweep.execute import prepared, worker_document

    wp, plan = prepared(json.dumps(worker_document(problem), sort_keys=True), problem.id)
    pl, sim, n = plan.plan, wp.config.simulate, wp.robot.nq
    laws = [law_of(c, n, wp.limits, wp.velocity_limits) for c in wp.spec.stages.track.controllers]
    old = set_jit(os.environ.get("PIPELINE_SWEEP_JIT", "1") != "0")
    try:
        sims, peaks = [], []
        for vals in values[:reps]:
            plant = wp.robot.with_params(**dict(zip(names, map(float, vals))))
            t0 = time.perf_counter()
            simulate_law(plant, wp.robot, pl, Law(), wp.x0, sim, label="", ee=False)
            trajs = [simulate_law(plant, wp.robot, pl, law, wp.x0, sim, label="", ee=False).trajectory
                     for law in laws]
            t1 = time.perf_counter()
            for law, tr in zip(laws, trajs):
                peak_abs_torque(tr, clip_bound(law))
            sims.append(t1 - t0)
            peaks.append(time.perf_counter() - t1)
    finally:
        set_jit(old)
    return float(np.median(sims[1:])), float(np.median(peaks[1:]))


def _warm(text: str, problem_id: str, names, values) -> None:
    from pipeline.sweep.execute import run_batch

    run_batch(text, problem_id, names, values, np.arange(len(values)), [{}])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=10000)
    ap.add_argument("--no-jit", action="store_true", help="interpreted right-hand sides (PIPELINE_SWEEP_JIT=0)")
    args = ap.parse_args()
    if args.no_jit:
        os.environ["PIPELINE_SWEEP_JIT"] = "0"
    import pipeline
    from pipeline.sweep.execute import Dispatch, execute, worker_document
    from pipeline.sweep.sampling import draw_samples

    N = args.samples
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}, "
          f"{os.cpu_count()} cpus, {N} samples, JIT {'off' if args.no_jit else 'on'}")
    problem = pipeline.load(doc(N))
    names, values = draw_samples(problem.spec.sweep)
    execute(problem, names, values[:2], [{}], Dispatch(workers=1), quiet=True)  # warm: plan and compiled functions
    sim_s, peak_s = bare(problem, values, names, 41)
    stack_s = stacked(problem, values, names, 640)
    t = time.perf_counter()
    execute(problem, names, values, [{}], Dispatch(workers=1), quiet=True)
    t1 = time.perf_counter() - t
    per = t1 / N
    print(f"1 worker (in process): {N / t1:.1f} samples/s, {t1:.1f} s ({per * 1e3:.2f} ms/sample)")
    print(f"  bare closed-loop simulations, stacked as the sweep runs them (sweep.stack "
          f"{problem.spec.sweep.stack}, peaks included): {stack_s * 1e3:.2f} ms/sample; sweep overhead beyond them: "
          f"{(per - stack_s) * 1e3:.2f} ms/sample")
    print(f"  one by one (3 x simulate_law, as `pipeline run`): {sim_s * 1e3:.2f} ms/sample + peak-torque refinement "
          f"(2 x peak_abs_torque) {peak_s * 1e3:.2f} ms: stacking is {(sim_s + peak_s) / stack_s:.1f}x faster")

    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      host="127.0.0.1", env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                                             "MKL_NUM_THREADS": "1"}) as cluster, Client(cluster) as client:
        addr = cluster.scheduler_address
        # warm every worker (plan, compiled loops, the stacks' integrators) outside the clock
        client.run(_warm, json.dumps(worker_document(problem), sort_keys=True), problem.id, names, values[:64])
        execute(problem, names, values[:4], [{}], Dispatch(scheduler=addr, batch=1), quiet=True)
        t = time.perf_counter()
        rows = execute(problem, names, values, [{}], Dispatch(scheduler=addr), quiet=True).rows
        t2 = time.perf_counter() - t
    assert len(rows) == N and np.all([r["status"] == "ok" for r in rows])
    print(f"2 workers (dask LocalCluster, warm): {N / t2:.1f} samples/s, {t2:.1f} s ({t1 / t2:.2f}x)")
    print(f"10^4 samples: {1e4 / (N / t2):.1f} s on 2 workers against the {TARGET_S:.0f} s target "
          f"({'met' if 1e4 / (N / t2) <= TARGET_S else 'not met'}; 1 worker {1e4 * per:.1f} s)")


if __name__ == "__main__":
    main()
