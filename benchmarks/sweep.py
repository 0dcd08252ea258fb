"""Samples/s of ``pipeline sweep`` on exercise 8 (replay + ctc + ctc_saturated per sample), for
1 worker (in process) and 2 workers (a dask LocalCluster, its start-up excluded: the cluster's
first tasks, which also compute the plan, warm it up).

    python benchmarks/sweep.py [--samples N]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=100)
    args = ap.parse_args()
    import pipeline
    from pipeline.sweep.execute import execute
    from pipeline.sweep.sampling import draw_samples

    problem = pipeline.load(doc(args.samples))
    names, values = draw_samples(problem.spec.sweep)
    execute(problem, names, values[:2], [{}], workers=1, quiet=True)  # warm: plan and compiled functions
    t = time.perf_counter()
    execute(problem, names, values, [{}], workers=1, quiet=True)
    one = args.samples / (time.perf_counter() - t)
    print(f"1 worker (in process): {one:.1f} samples/s")

    from distributed import Client, LocalCluster

    import pipeline.sweep.execute as ex

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      host="127.0.0.1") as cluster, Client(cluster) as client:
        addr = cluster.scheduler_address
        client.run(lambda: None)
        ex.execute(problem, names, values[:4], [{}], scheduler=addr, batch=1, quiet=True)  # warm both workers
        t = time.perf_counter()
        rows = ex.execute(problem, names, values, [{}], scheduler=addr, quiet=True).rows
        two = args.samples / (time.perf_counter() - t)
    assert len(rows) == args.samples and np.all([r["status"] == "ok" for r in rows])
    print(f"2 workers (dask LocalCluster, warm): {two:.1f} samples/s ({two / one:.2f}x)")


if __name__ == "__main__":
    main()
