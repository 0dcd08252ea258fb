"""A fine-grid reference for a problem planned within velocity limits (issue 10): how far the
optimal stage's answer is from what finer grids of the same direct method reach.

    python benchmarks/fine_grid.py problems/ur5_pick_place_velocity_limits.yaml [--grids 96,192] [--timeout S]

Where the optimum has interior arcs (joints with slack while another rides its velocity limit),
no structure is refined and the optimal stage answers with the plan of its 48-interval direct
solution. This script solves the stage's own direct OCP (its transcription: collocation for an
arm of 4 or more joints, whose path it can re-time; its bounds), up to 3000 IPOPT iterations,
warm-started from the previous grid: 24 -> 48 -> each of ``--grids``, and re-times each
collocation grid's path within every limit as the stage does (optimal.state_limited.collocation_plan: TOPP-RA,
then the least slow-down that holds every limit on dense samples). Each re-timed plan is feasible,
so the smallest plan T is an upper bound on T*; the direct T_N are not bounds (the grid enforces
the limits at its nodes only). One JSON line per grid; nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problem")
    ap.add_argument("--grids", default="96,192")
    ap.add_argument("--timeout", type=float, default=600.0, help="IPOPT wall time per grid (s)")
    a = ap.parse_args(argv)
    from pipeline.loading import load_problem
    from pipeline.optimal.direct import resampled
    from pipeline.optimal.records import OptimalTask
    from pipeline.optimal.state_limited import StateLimitedOptimal, collocation_plan
    from pipeline.optimal.structure import MotionTask

    p = load_problem(a.problem)
    lim, vel = np.asarray(p.limits, float), np.asarray(p.velocity_limits, float)
    c = p.config.optimal
    # the stage's own OCP (transcription, bounds), with room for the fine grids to converge
    so = StateLimitedOptimal(OptimalTask(p.robot, lim, p.x0, p.xf, vel, p.position_limits),
                             c.model_copy(update={"max_iter": 3000, "max_wall_time": a.timeout}), p.config.simulate)
    tic = time.perf_counter()
    _, coarse = so.multistart()
    grids = [(coarse, time.perf_counter() - tic)]
    tic = time.perf_counter()
    grids.append((so.finer(coarse), time.perf_counter() - tic))
    for N in (int(g) for g in a.grids.split(",")):
        prev = grids[-1][0]
        X, U = resampled(prev, N)
        tic = time.perf_counter()
        d = so.ocp(N, min(c.ipopt_tol, 1e-8)).solve(p.x0, p.xf, prev.T, X, U)
        grids.append((d, time.perf_counter() - tic))
    for d, wall in grids:
        row = {"N": len(d.U), "T_direct": d.T, "status": d.status, "iterations": d.iterations, "solve_wall_s": wall}
        if d.A is not None:  # a collocation solution has a path to re-time (the stage's shooting ones do not)
            cand, _, alpha, _ = collocation_plan(p.robot, d, MotionTask.of(p.x0, p.xf, lim, vel=vel), p.config.simulate.samples, "within")
            row.update(T_plan=cand.T, time_scale=alpha, limits_excess=so.limits_check(cand.trajectory),
                       goal_residual_scaled=cand.miss)
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
