"""The sweep's samples integrated together: a chunk of plants of one parametric class runs each
loop (replay, every continuous compiled controller) as one stacked CVODES problem
(:mod:`pipeline.sim.batch`), instead of one CVODES problem per sample.

Chunks are fixed by the samples' global indices (``sweep.stack`` consecutive samples), never by
the dask tasks (which hold whole chunks), so a sample's companions, and with them its values, are the same whatever the number
of workers or the scheduler. Identical samples in a chunk are integrated once (a degenerate
distribution is a batch of one: the single run's own integrator, equal to ``pipeline run`` to
the bit). Everything the stacked path cannot run (a plant without a parametric model, law qp,
digital control, the scipy backend) or a chunk whose stacked integration fails takes
:func:`execute.evaluate_lean`, sample by sample, so one bad sample never fails its companions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

SATURATED_STACK = 4    # a saturated loop's kinks shorten the shared steps: fewer per stack

Row = dict[str, Any]


def stack_size(problem) -> int:
    sw = problem.spec.sweep
    return 1 if sw is None else int(sw.stack)


def batchable(problem) -> bool:
    """Whether the stacked path applies to any run of this problem."""
    sim = problem.config.simulate
    if stack_size(problem) == 1:
        return False
    # (the workers' document has no torque-margin trade-off: execute.worker_document)
    return sim.backend == "casadi" and problem.robot.parametric_fd() is not None


def _stacked(c) -> bool:
    return c.law != "qp" and c.rate is None


def _loop_runs(problem, plan_result, law: str, plants: list, x0, *, gains=(None, None, None), saturate=False,
               bound=None, peaks: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(q(T), qd(T), peak |Q|) of every plant (rows) under one compiled loop, in stacks."""
    from pipeline.sim.batch import integrate_batch, peaks_batch
    from pipeline.sim.runs import _closed_loop

    pl, sim, robot = plan_result.plan, problem.config.simulate, problem.robot
    ref = pl.reference
    cl = _closed_loop(pl, plants[0], robot, law, gains[0], gains[1], gains[2], problem.limits, saturate)
    y0 = np.concatenate([np.asarray(x0, float), ref.z0, np.zeros(cl.n_int)])
    size = min(SATURATED_STACK, stack_size(problem)) if saturate else stack_size(problem)
    qs, qds, pks = [], [], []
    for s in range(0, len(plants), size):
        th = np.array([p.theta() for p in plants[s:s + size]])
        run = integrate_batch(cl, y0, ref.breaks, ref.params, th, rtol=sim.rtol, atol=sim.atol, samples=sim.samples,
                              max_wall_time=sim.max_wall_time, torques=peaks, pad_to=size)
        q, qd = run.final()
        qs.append(q)
        qds.append(qd)
        if peaks:
            pks.append(peaks_batch(cl, run, ref.breaks, bound, rtol=sim.rtol, atol=sim.atol, pad_to=size))
    return np.vstack(qs), np.vstack(qds), (np.vstack(pks) if peaks else None)


def evaluate_chunk(problem, plan_result, samples: list[dict[str, float]],
                   points: list[dict[str, dict[str, float]]]) -> list[list[tuple[str, str, Row]]] | None:
    """(status, reason, metrics) per sample and grid point, as evaluate_lean gives them, or None
    when this chunk must take the per-sample path (then nothing of it is kept)."""
    from pipeline.control.laws import gains_for
    from pipeline.spec.faults import SolverError
    from pipeline.stages.track import clip_bound
    from pipeline.sweep.execute import _with_gains, put_final_errors, sampled_plant

    st, pl = problem.spec.stages, plan_result.plan
    for point in points:
        tr = _with_gains(problem.spec, point).stages.track
        if tr is not None and (tr.plant != "perturbed" or not all(_stacked(c) for c in tr.controllers)):
            return None
    out: list[list[tuple[str, str, Row]]] = [[] for _ in samples]
    plants: list[Any] = []
    where: list[tuple[int, int]] = []
    keys: dict[tuple, int] = {}
    for j, vals in enumerate(samples):
        key = tuple(sorted(vals.items()))
        if key not in keys:
            plant, why = sampled_plant(problem, vals)
            if plant is None:
                out[j] = [("failed", why, {})] * len(points)
                continue
            keys[key] = len(plants)
            plants.append(plant)
        where.append((j, keys[key]))
    if not plants:
        return out
    qdes, qddes = pl.trajectory.final()
    n = problem.robot.nq
    try:
        base: list[Row] = [{} for _ in plants]
        if st.replay is not None:
            perturbed = st.replay.plant == "perturbed"
            rp = plants if perturbed else [problem.robot.with_params()]  # the nominal plant: one run
            q, qd, _ = _loop_runs(problem, plan_result, "open_loop", rp, problem.x0, peaks=False)
            for u in range(len(plants)):
                v = u if perturbed else 0
                put_final_errors(base[u], "open_loop", q[v], qd[v], qdes, qddes)
        per_point: list[list[Row]] = []
        for point in points:
            rows = [dict(b) for b in base]
            if st.track is not None:
                spec = _with_gains(problem.spec, point).stages.track
                x0 = problem.x0.copy()
                if spec.initial_error is not None:
                    x0[:n] += np.asarray(spec.initial_error, float)
                if spec.initial_error_qd is not None:
                    x0[n:] += np.asarray(spec.initial_error_qd, float)
                for c in spec.controllers:
                    bound = clip_bound(c, problem.limits)
                    q, qd, pk = _loop_runs(problem, plan_result, c.law, plants, x0, gains=gains_for(c, n),
                                           saturate=c.saturate, bound=bound)
                    assert pk is not None
                    for u, r in enumerate(rows):
                        put_final_errors(r, c.name, q[u], qd[u], qdes, qddes)
                        for i, x in enumerate(pk[u], 1):
                            r[f"{c.name}_peak_torque_{i}"] = float(x)
                        if problem.limits is not None:
                            r[f"{c.name}_peak_torque_ratio"] = float(np.max(pk[u] / problem.limits))
            per_point.append(rows)
    except SolverError:
        return None
    for j, u in where:
        out[j] = [("ok", "", per_point[g][u]) for g in range(len(points))]
    return out
