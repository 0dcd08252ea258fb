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

from typing import Any, Callable

from pipeline.control.settings import Law
from pipeline.sim.tracking import Tracking, initial_state, run_stacked, stackable, track_stacked
from pipeline.spec.faults import SolverError
from pipeline.sweep.metrics import put_controller, put_final_errors
from pipeline.sweep.sampling import with_gains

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


def evaluate_chunk(problem, plan_result, samples: list[dict[str, float]], points: list[dict[str, dict[str, float]]],
                   plant_of: Callable[[Any, dict[str, float]], tuple[Any, str]]) -> list[list[tuple[str, str, Row]]] | None:
    """(status, reason, metrics) per sample and grid point, as execute.evaluate_lean gives them,
    or None when this chunk must take the per-sample path (then nothing of it is kept).
    ``plant_of(problem, values)``: (the sample's plant, "") or (None, why it has none)."""
    for point in points:
        tr = with_gains(problem.spec, point).stages.track
        if tr is not None and (tr.plant != "perturbed" or not all(stackable(c) for c in tr.controllers)):
            return None
    out: list[list[tuple[str, str, Row]]] = [[] for _ in samples]
    plants: list[Any] = []
    where: list[tuple[int, int]] = []
    keys: dict[tuple, int] = {}
    for j, vals in enumerate(samples):
        key = tuple(sorted(vals.items()))
        if key not in keys:
            plant, why = plant_of(problem, vals)
            if plant is None:
                out[j] = [("failed", why, {})] * len(points)
                continue
            keys[key] = len(plants)
            plants.append(plant)
        where.append((j, keys[key]))
    if not plants:
        return out
    try:
        base = _replay_rows(problem, plan_result.plan, plants)
        per_point = [_point_rows(problem, plan_result.plan, plants, point, base) for point in points]
    except SolverError:
        return None
    for j, u in where:
        out[j] = [("ok", "", per_point[g][u]) for g in range(len(points))]
    return out


def _replay_rows(problem, pl, plants: list) -> list[Row]:
    """The replay's metrics of every plant (empty rows without a replay stage); they do not
    depend on the gains, so one run serves every grid point."""
    st, robot = problem.spec.stages, problem.robot
    rows: list[Row] = [{} for _ in plants]
    if st.replay is None:
        return rows
    desired = pl.trajectory.final()
    perturbed = st.replay.plant == "perturbed"
    rp = plants if perturbed else [robot.with_params()]  # the nominal plant: one run
    rep = run_stacked(rp, robot, pl, Law(), problem.x0, problem.config.simulate, stack_size(problem), peaks=False)
    for u, r in enumerate(rows):
        v = u if perturbed else 0
        put_final_errors(r, "open_loop", rep.q_final[v], rep.qd_final[v], *desired)
    return rows


def _point_rows(problem, pl, plants: list, point: dict[str, dict[str, float]], base: list[Row]) -> list[Row]:
    """The metrics of every plant at one grid point: the replay's (``base``), then each controller's."""
    rows = [dict(b) for b in base]
    if problem.spec.stages.track is not None:
        spec = with_gains(problem.spec, point).stages.track
        x0 = initial_state(problem.x0, spec)
        setup = Tracking(problem.config.simulate, problem.limits, problem.velocity_limits, ee=False)
        desired = pl.trajectory.final()
        for c in spec.controllers:
            for r, run in zip(rows, track_stacked(plants, problem.robot, pl, c, x0, setup, stack_size(problem))):
                put_controller(r, run, desired, problem.limits)
    return rows
