"""``pipeline sweep``: Monte-Carlo robustness of a plan over the plant's parameters.

The plan (optimal or reference stage) is computed once; every sample of the problem's
``sweep:`` section builds the plant with ``robot.with_params(**sample)`` and runs the replay and
track stages on it (the same code as ``pipeline run``, so a degenerate distribution reproduces
the single run's answers exactly). Samples are drawn in the parent before dispatch
(:mod:`pipeline.sweep.sampling`), run in process or on dask (:mod:`pipeline.sweep.execute`),
judged and summarised (:mod:`pipeline.sweep.aggregate`) and written (:mod:`pipeline.sweep.report`).

>>> from pipeline.sweep import sweep, write_sweep        # doctest: +SKIP
>>> res = sweep("exercise_08", samples=16, workers=1)    # doctest: +SKIP
>>> res.summary["success_rate"], write_sweep(res, "results")   # doctest: +SKIP
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

__all__ = ["sweep", "write_sweep", "SweepResult"]


@dataclass
class SweepResult:
    """A finished sweep.

    Attributes
    ----------
    problem : LoadedProblem
    names : list of str          the sampled parameters
    values : ndarray (samples, len(names))
    points : list of dict        the gain grid, ``{controller: {setting: value}}`` per point
    rows : list of dict          one flat row per (sample, grid point): the columns of samples.csv
    summary : dict               summary.json (no wall times)
    timing : dict                timing.json (wall times, workers, samples/s)
    """

    problem: Any
    names: list[str]
    values: np.ndarray
    points: list[dict]
    rows: list[dict]
    summary: dict
    timing: dict = field(default_factory=dict)


def sweep(problem: "Any | str | Path | Mapping[str, Any]", *, samples: int | None = None, seed: int | None = None,
          workers: int | None = None, scheduler: str | None = None, batch: int | None = None, quiet: bool = True,
          on_cluster: Callable[[Any], None] | None = None) -> SweepResult:
    """Run the problem's sweep.

    Parameters
    ----------
    problem : LoadedProblem, name, path or mapping
        Must have a ``sweep:`` section.
    samples, seed : int, optional
        Override the section's values.
    workers : int, optional
        1: in this process, without dask; k > 1: a dask LocalCluster of k processes on
        127.0.0.1; default: one per usable core.
    scheduler : str, optional
        Address (``tcp://host:port``) or scheduler file of an existing dask cluster.
    batch : int, optional
        Samples per task (default ~4 tasks per worker, at most 200 samples each).
    quiet : bool
        No progress bar on stderr.
    on_cluster : callable, optional
        Called with the dask Client before the tasks are submitted.

    Raises
    ------
    pipeline.InputError
        The problem has no sweep section (or does not load).
    pipeline.PipelineError
        The plan stage failed.
    """
    from pipeline.loading import LoadedProblem, load_problem
    from pipeline.spec.faults import InputError
    from pipeline.sweep.aggregate import judge, success_runs, summarize
    from pipeline.sweep.execute import Dispatch, execute, flatten, plan_stage, prepared, worker_document
    from pipeline.sweep.sampling import draw_samples, gain_label, gain_points

    if not isinstance(problem, LoadedProblem):
        problem = load_problem(problem)
    spec = problem.spec.sweep
    if spec is None:
        raise InputError(str(problem.path), [("sweep", "the problem has no sweep section (see README: pipeline sweep)")])
    t0 = time.perf_counter()
    text = json.dumps(worker_document(problem), sort_keys=True)
    _, plan_result = prepared(text, problem.id)  # once here: fails early, and serves --workers 1
    t_plan = time.perf_counter() - t0
    names, values = draw_samples(spec, samples, seed)
    points = gain_points(spec)
    t1 = time.perf_counter()
    exe = execute(problem, names, values, points, Dispatch(workers, scheduler, batch), quiet=quiet,
                  on_cluster=on_cluster)
    t_run = time.perf_counter() - t1
    runs = success_runs(problem.spec, spec.success)
    rows = []
    for r in flatten(exe.rows):
        point = points[r["gain_point"]]
        ok, miss = judge(r, runs, spec.success)
        gains = {f"{c}.{g}": v for c, gs in point.items() for g, v in gs.items()}
        head = {k: r.pop(k) for k in ["sample", "gain_point", *names]}
        rows.append({**head, "gains": gain_label(point), **gains, "status": r.pop("status"), "reason": r.pop("reason"),
                     "success": ok, "miss": miss, **r})
    plan = plan_result.plan
    meta = {"problem": problem.id, "input_hash": problem.input_hash, "samples": len(values),
            "seed": spec.seed if seed is None else int(seed),
            "params": {k: v.model_dump(exclude_none=True) for k, v in spec.params.items()},
            "gains": spec.gains, "success": spec.success.model_dump(exclude_none=True),
            "plan": {"stage": plan_stage(problem), "T": plan.T, "verdict": str(plan.verdict),
                     "switch_times": [list(s) for s in plan.switch_times]}}
    summary = summarize(rows, points, runs, meta)
    timing = {"plan_s": t_plan, "samples_s": t_run, "rows": len(rows),
              "samples_per_s": len(values) / t_run if t_run > 0 else None, "workers": exe.workers,
              "batches": exe.batches, "where": exe.where}
    return SweepResult(problem, names, values, points, rows, summary, timing)


def write_sweep(result: SweepResult, out_dir: "str | Path" = "results") -> Path:
    """Write ``out_dir/<problem>/sweep/`` atomically (see :mod:`pipeline.sweep.report`)."""
    from pipeline.sweep.report import write_sweep as _write

    return _write(result, out_dir)
