"""Running the sweep's samples: in process, on a local dask cluster, or on an existing one.

What travels to a worker is plain data: the problem as a JSON text, the parameter names, the
sample rows (a numpy array) and their indices. Each worker process re-loads the problem with
:func:`pipeline.load` and computes its plan once (cached per process, keyed by the text's hash):
the plan stage is deterministic, so every process holds the same plan, and the samples were
drawn in the parent beforehand. The answers never depend on the number of workers.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import shutil
import sys
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

import numpy as np

from pipeline.control.settings import Law
from pipeline.sim.runs import simulate_law
from pipeline.sim.tracking import ControllerFailure, ControllerRun, Tracking, track_all
from pipeline.spec.faults import ModelError, SolverError
from pipeline.sweep.metrics import put_controller, put_final_errors
from pipeline.sweep.sampling import with_gains
from pipeline.util.wall import OutOfWallTime

Row = dict[str, Any]
_CACHE: dict[str, tuple[Any, Any]] = {}   # per process: hash of the problem text -> (LoadedProblem, plan result)


def worker_document(problem) -> dict:
    """The problem as a plain dict for the workers: what the sampled runs need and nothing more.

    The chapter's misprint checks, the baselines and the torque-margin trade-off are dropped
    (they are studies of the plan, not of a sampled plant: none feeds a sample's metrics, and the
    trade-off would re-plan for every sample) and the plan's multi-start runs serially (no
    forking inside a worker; the answer does not depend on it).
    """
    from pipeline.spec.config import deep_merge

    doc = copy.deepcopy(problem.resolved["problem"])
    doc["chapter"] = {"misprints": []}
    if doc["stages"].get("optimal") is not None:
        doc["stages"]["optimal"]["baselines"] = []
        doc["stages"]["optimal"]["margin_tradeoff"] = None
    doc["config"] = deep_merge(doc.get("config") or {}, {"optimal": {"workers": 1}})
    return doc


def plan_stage(problem) -> str:
    return "optimal" if problem.spec.stages.optimal is not None else "reference"


def prepared(text: str, problem_id: str) -> tuple[Any, Any]:
    """(LoadedProblem, plan result) of a worker document, built once per process."""
    key = hashlib.sha256(text.encode()).hexdigest()
    if key not in _CACHE:
        from pipeline.loading import load_problem
        from pipeline.runner import run_problem
        from pipeline.spec.faults import PipelineError

        problem = load_problem(json.loads(text), id=problem_id)
        stage = plan_stage(problem)
        res = run_problem(problem, stages=[stage]).stages[stage]
        if res is None or not res.ok:
            raise PipelineError(f"the plan stage {stage} failed: {getattr(res, 'message', '')}")
        _CACHE[key] = (problem, res)
    return _CACHE[key]


def sampled_plant(problem, values: dict[str, float]) -> tuple[Any, str]:
    """(the plant of a sample, "") or (None, why it has none: an unphysical value, a model error)."""
    from pipeline.loading import physical_faults

    bad = physical_faults(values, "params")
    if bad:
        return None, "; ".join(f"{k}: {m}" for k, m in bad)
    try:
        return problem.robot.with_params(**values), ""
    except ModelError as exc:
        return None, f"plant: {exc}"


def evaluate(problem, plan_result, values: dict[str, float], point: dict[str, dict[str, float]]) -> tuple[str, str, Row]:
    """Replay and track of one sampled plant by the stages themselves: (status 'ok' | 'failed',
    reason, metrics), the metrics of :mod:`pipeline.sweep.metrics` read from the stages' typed
    results (the replay's trajectory, the track stage's ControllerRun records)."""
    from pipeline.stages import replay, track
    from pipeline.stages.inputs import StageInputs

    plant, why = sampled_plant(problem, values)
    if plant is None:
        return "failed", why, {}
    light = copy.copy(problem)
    light.plant, light.spec = plant, with_gains(problem.spec, point)
    inputs = StageInputs(plan=plan_result)
    metrics: Row = {}
    st = light.spec.stages
    desired = plan_result.plan.trajectory.final()
    if st.replay is not None:
        res = replay.run(light, inputs, light.config)
        if res.status == "failed":
            return "failed", f"replay: {res.message}", metrics
        put_final_errors(metrics, "open_loop", *res.trajectories["open_loop"].final(), *desired)
    if st.track is not None:
        res = track.run(light, inputs, light.config)
        if res.status == "failed" or res.message:
            return "failed", f"track: {res.message}", metrics
        assert isinstance(res, track.TrackResult)
        for c in st.track.controllers:
            put_controller(metrics, res.controllers[c.name], desired, problem.limits)
    return "ok", "", metrics


def evaluate_lean(problem, plan_result, values: dict[str, float], point: dict[str, dict[str, float]],
                  replay_cache: dict | None = None) -> tuple[str, str, Row]:
    """:func:`evaluate` computing only the sweep's metrics: the same kernel as the replay and
    track stages (sim.runs.run_law, sim.tracking.track_all), so the metrics are equal to the
    bit, without what the sweep discards (copies of the problem, summaries, tables, error
    curves, eigenvalues, end-effector paths). A problem with a torque margin trade-off takes
    :func:`evaluate`. ``replay_cache``: the open-loop final state of this sample, shared by its
    grid points (the replay does not depend on the gains).
    """
    st = problem.spec.stages
    if st.optimal is not None and st.optimal.margin_tradeoff is not None:
        return evaluate(problem, plan_result, values, point)
    plant, why = sampled_plant(problem, values)
    if plant is None:
        return "failed", why, {}
    pl = plan_result.plan
    desired = pl.trajectory.final()
    metrics: Row = {}
    if st.replay is not None:
        out = _replay_final(problem, pl, plant, replay_cache)
        if out[0] == "failed":
            return "failed", f"replay: {out[1]}", metrics
        put_final_errors(metrics, "open_loop", *out[1], *desired)
    if st.track is None:
        return "ok", "", metrics
    spec = with_gains(problem.spec, point).stages.track
    tp = plant if spec.plant == "perturbed" else problem.robot.with_params()
    setup = Tracking(problem.config.simulate, problem.limits, problem.velocity_limits, ee=False)
    runs = track_all(tp, problem.robot, pl, spec, problem.x0, setup)
    failures = [f"{r.name}: {r.message}" for r in runs if isinstance(r, ControllerFailure)]
    for r in runs:
        if isinstance(r, ControllerRun):
            put_controller(metrics, r, desired, problem.limits)
    if failures:
        msg = "; ".join(failures) if len(failures) == len(spec.controllers) else \
            "; ".join(f"failed: {f}" for f in failures)
        return "failed", f"track: {msg}", metrics
    return "ok", "", metrics


def _replay_final(problem, pl, plant, cache: dict | None) -> tuple:
    """("ok", (q(T), qd(T))) of the sample's open-loop replay, or ("failed", why); kept in ``cache``."""
    if cache is not None and "replay" in cache:
        return cache["replay"]
    spec, robot = problem.spec.stages.replay, problem.robot
    rp = plant if spec.plant == "perturbed" else robot.with_params()
    try:
        out: tuple = ("ok", simulate_law(rp, robot, pl, Law(), problem.x0, problem.config.simulate,
                                         label=f"open loop on the {spec.plant} plant", ee=False).trajectory.final())
    except SolverError as exc:
        out = ("failed", str(exc))
    if cache is not None:
        cache["replay"] = out
    return out


def run_batch(text: str, problem_id: str, names: list[str], values: np.ndarray, indices: np.ndarray,
              points: list[dict[str, dict[str, float]]]) -> list[Row]:
    """Every (sample, grid point) of one batch; a sample that fails is recorded with its reason."""
    from pipeline.sim.casadi_backend import set_jit

    problem, plan_result = prepared(text, problem_id)
    # the sampled runs integrate the same loops thousands of times: their right-hand sides are
    # compiled to C once per process (bit-identical, casadi_backend.set_jit); PIPELINE_SWEEP_JIT=0
    # disables it. Only a parametric plant shares one loop among its samples: any other (a
    # Pinocchio chain, a URDF) builds a loop per sample, whose compilation would cost far more
    # than the one run it serves (minutes for a 6-joint arm)
    jit = (os.environ.get("PIPELINE_SWEEP_JIT", "1") != "0" and shutil.which("gcc") is not None
           and problem.robot.parametric_fd() is not None)
    old = set_jit(jit)
    try:
        return _run_batch(problem, plan_result, names, values, indices, points)
    finally:
        set_jit(old)


def _run_batch(problem, plan_result, names, values, indices, points) -> list[Row]:
    from pipeline.sweep import batched

    samples = [{k: float(v) for k, v in zip(names, vals)} for vals in values]
    results: list[list[tuple[str, str, Row]] | None] = [None] * len(samples)
    if batched.batchable(problem):
        chunk = np.asarray(indices) // batched.stack_size(problem)  # by the global index, never the task
        for c in np.unique(chunk):
            at = np.flatnonzero(chunk == c)
            got = _guarded(lambda: batched.evaluate_chunk(problem, plan_result, [samples[j] for j in at], points,
                                                          sampled_plant))
            if isinstance(got, list):
                for at_j, res in zip(at, got):
                    results[at_j] = res
    rows = []
    for j, (idx, sample) in enumerate(zip(indices, samples)):
        per = results[j]
        if per is None:  # the per-sample path
            shared: dict = {}  # the replay of this sample, the same for every grid point
            per = [_guarded(lambda: evaluate_lean(problem, plan_result, sample, point, shared), failed=True)
                   for point in points]
        for g, (status, reason, metrics) in enumerate(per):
            rows.append({"sample": int(idx), "gain_point": g, "params": sample, "status": status,
                         "reason": reason, "metrics": metrics})
    return rows


def _guarded(fn: Callable[[], Any], failed: bool = False) -> Any:
    """``fn()``; an exception (never an interrupt) becomes a failed sample (``failed``) or None.
    A signal that CasADi turned into a solver error (it catches the KeyboardInterrupt raised in
    its callbacks) is raised again here, so Ctrl-C never becomes a failed sample."""
    from pipeline.util import interrupt

    try:
        return fn()
    except (KeyboardInterrupt, SystemExit, OutOfWallTime):  # a hang guard stops the sweep: a slow
        raise                                                # machine must not turn samples into failures
    except Exception as exc:  # one sample's failure never ends the sweep
        interrupt.check()
        if os.environ.get("PIPELINE_SWEEP_DEBUG"):
            traceback.print_exc()
        return ("failed", f"internal error: {type(exc).__name__}: {exc}", {}) if failed else None


def batch_size(samples: int, workers: int, requested: int | None = None) -> int:
    """Samples per task: ~4 tasks per worker, 1 ... 200 each (small enough to balance, big enough
    that dask's per-task overhead stays small)."""
    if requested is not None:
        return max(int(requested), 1)
    return int(min(200, max(1, math.ceil(samples / (4 * max(workers, 1))))))


def task_size(problem, samples: int, workers: int, requested: int | None = None) -> int:
    """:func:`batch_size` rounded up to whole stacks (sweep.stack), so that a sample's companions in
    its stacked integration never depend on how the samples were split into tasks."""
    from pipeline.sweep.batched import batchable, stack_size

    k = stack_size(problem) if batchable(problem) else 1  # per-sample problems keep --batch as given
    return k * math.ceil(batch_size(samples, workers, requested) / k)


def usable_cores() -> int:
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:
        return max(os.cpu_count() or 1, 1)


@dataclass
class Execution:
    """Rows (one per sample and grid point, sorted) and how they were computed."""

    rows: list[Row]
    workers: int
    batches: int
    where: str
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Dispatch:
    """Where the samples run: ``workers`` processes (1: in this process, without dask; k > 1: a
    dask LocalCluster of k; None: one per usable core), or the dask cluster at ``scheduler`` (an
    address like ``tcp://127.0.0.1:8786``, or a scheduler file's path); ``batch`` samples per
    task (None: :func:`task_size`)."""

    workers: int | None = None
    scheduler: str | None = None
    batch: int | None = None


def execute(problem, names: list[str], values: np.ndarray, points: list[dict[str, dict[str, float]]],
            dispatch: Dispatch = Dispatch(), *, quiet: bool = False,
            on_cluster: Callable[[Any], None] | None = None) -> Execution:
    """Run every sample (rows of ``values``, columns ``names``) at every grid point, as ``dispatch``
    says (single-threaded dask workers on 127.0.0.1 for a LocalCluster).

    ``on_cluster(client)`` is called once the client is up (tests use it to kill a worker).
    """
    workers, scheduler, batch = dispatch.workers, dispatch.scheduler, dispatch.batch
    from tqdm import tqdm

    text = json.dumps(worker_document(problem), sort_keys=True)
    n = len(values)
    idx = np.arange(n)
    if scheduler is None and workers == 1:
        bs = task_size(problem, n, 1, batch)
        rows: list[Row] = []
        with tqdm(total=n, desc=f"sweep {problem.id}", unit="sample", file=sys.stderr, disable=quiet) as bar:
            for s in range(0, n, bs):
                rows += run_batch(text, problem.id, names, values[s:s + bs], idx[s:s + bs], points)
                bar.update(min(bs, n - s))
        return Execution(rows, 1, math.ceil(n / bs) if n else 0, "in process")

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        k = workers or usable_cores()
        cluster = LocalCluster(n_workers=k, threads_per_worker=1, processes=True, dashboard_address=None,
                               host="127.0.0.1")
        client = Client(cluster)
        where = f"dask LocalCluster, {k} worker process(es) on 127.0.0.1"
    else:
        client = Client(scheduler_file=scheduler) if os.path.isfile(scheduler) else Client(scheduler)
        where = f"dask cluster at {client.scheduler.address}"
    try:
        nw = max(len(client.scheduler_info().get("workers", {})), 1)
        if on_cluster is not None:
            on_cluster(client)
        bs = task_size(problem, n, nw, batch)
        futures = {client.submit(run_batch, text, problem.id, names, values[s:s + bs], idx[s:s + bs], points,
                                 pure=False): min(bs, n - s) for s in range(0, n, bs)}
        rows = []
        with tqdm(total=n, desc=f"sweep {problem.id}", unit="sample", file=sys.stderr, disable=quiet) as bar:
            for fut in as_completed(list(futures)):
                rows += fut.result()
                bar.update(futures[fut])
        return Execution(sorted(rows, key=lambda r: (r["sample"], r["gain_point"])), nw, len(futures), where)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def flatten(rows: Iterable[Row]) -> list[Row]:
    """Rows as flat dicts (the columns of samples.csv)."""
    return [{"sample": r["sample"], "gain_point": r["gain_point"], **r["params"], "status": r["status"],
             "reason": r["reason"], **r["metrics"]} for r in rows]
