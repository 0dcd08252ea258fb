"""Wires the stages of one problem: the only place that knows which stage feeds which.

``replay`` and ``track`` consume the plan (``optimal`` or ``reference``); ``baselines`` consumes
``optimal`` and runs in a forked process meanwhile; ``analysis`` stands alone (its items may quote
earlier stages' evidence). A stage whose input failed is reported as failed without running.
The misprint checks the problem declares ride along in a forked process.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field
from functools import partial
from importlib import import_module
from typing import Callable, Iterable

from pipeline.loading import LoadedProblem
from pipeline.sim.plan import Plan
from pipeline.spec.config import Config
from pipeline.spec.faults import InputError, PipelineError
from pipeline.stages.inputs import StageInputs
from pipeline.stages.result import OptimalResult, PlanResult, StageResult, failed
from pipeline.util import interrupt
from pipeline.util.parallel import Forked, available_workers

STAGE_ORDER = ("optimal", "baselines", "reference", "replay", "track", "analysis")
# "plan" is whichever of optimal / reference the problem has (the schema allows exactly one)
DEPENDS: dict[str, tuple[str, ...]] = {"optimal": (), "baselines": ("optimal",), "reference": (),
                                       "replay": ("plan",), "track": ("plan",), "analysis": ()}
PLAN_PROVIDERS = ("optimal", "reference")
# stages nothing else consumes: computed in a forked process while the next stages run
BACKGROUND = ("baselines",)

Progress = Callable[[str, str], None]
StageFunction = Callable[[LoadedProblem, StageInputs, Config], StageResult]


def enabled(problem: LoadedProblem, name: str) -> bool:
    st = problem.spec.stages
    if name == "baselines":  # an option of the optimal stage, run as a stage of its own
        return st.optimal is not None and bool(st.optimal.baselines)
    return getattr(st, name) is not None


def _stage_function(name: str) -> StageFunction:
    """The ``run`` of stage module ``pipeline.stages.<name>`` (imported on first use: the
    analysis-only problems never load CasADi's solvers)."""
    run: StageFunction = import_module(f"pipeline.stages.{name}").run
    return run


def _run_stage(name: str, problem: LoadedProblem, inputs: StageInputs) -> StageResult:
    """One stage; any exception becomes a failed result (the batch and the report go on)."""
    t0 = time.perf_counter()
    try:
        return _stage_function(name)(problem, inputs, problem.config)
    except PipelineError as exc:
        return failed(name, str(exc), time.perf_counter() - t0)
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as exc:  # a bug or an unforeseen solver error
        return failed(name, f"internal error: {type(exc).__name__}: {exc}", time.perf_counter() - t0,
                      traceback=traceback.format_exc())


@dataclass
class Result:
    """Everything one problem produced.

    Attributes
    ----------
    problem : LoadedProblem
    stages : dict             stage name -> StageResult (typed: PlanResult, SimulationResult ...), in run order
    misprints : list          the chapter's misprints the problem declares, each checked numerically
    wall_time : float         s (timing.json only)
    """

    problem: LoadedProblem
    stages: dict[str, StageResult | None] = field(default_factory=dict)
    wall_time: float = 0.0
    misprints: list = field(default_factory=list)
    pending: dict = field(default_factory=dict, repr=False)  # background name -> (Forked, start time)
    started: float = 0.0
    progress: Progress | None = field(default=None, repr=False)

    def ready(self, name: str) -> bool:
        """Has stage ``name`` a result yet (run, and not still computing in the background)?"""
        return self.stages.get(name) is not None

    def cancel(self) -> None:
        """Stop the background stages without collecting them (on interrupt): no child is left running."""
        for name, (job, _) in list(self.pending.items()):
            job.cancel()
            del self.pending[name]

    def finish(self) -> "Result":
        """Collect the background stages and the misprint checks; idempotent."""
        for name, (job, t0) in list(self.pending.items()):
            try:
                res = job.result()
            except BaseException:  # interrupted while waiting: stop the others too
                self.cancel()
                raise
            del self.pending[name]
            if name == "misprints":
                self.misprints = res
                continue
            res, self.misprints = res  # a background stage brings the misprint checks along
            self.stages[name] = res
            _tell(self.progress, name, res, t0)
        self.wall_time = time.perf_counter() - self.started
        return self

    @property
    def done(self) -> dict[str, StageResult]:
        """The stages that have a result (all of them once ``finish`` ran), in run order."""
        return {k: r for k, r in self.stages.items() if r is not None}

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.done.values())

    @property
    def status(self) -> str:
        st = [r.status for r in self.stages.values() if r is not None]
        return "failed" if "failed" in st else "warning" if "warning" in st else "ok"

    @property
    def answers(self) -> dict:
        """Every stage's answers, merged (keys listed in problems/README.md)."""
        out: dict = {}
        for r in self.stages.values():
            if r is not None:
                out.update(r.answers)
        return out

    @property
    def plan(self) -> Plan | None:
        """The plan replay and track consumed (optimal or reference), or None."""
        for name in PLAN_PROVIDERS:
            r = self.stages.get(name)
            if isinstance(r, PlanResult) and r.plan is not None:
                return r.plan
        return None

    def _repr_html_(self) -> str:
        """Jupyter's rich display: status, answers and the key figures (pipeline.report.notebook).
        Looked up by name at display time, as the stage modules are: the report layer sits above
        the runner, which never imports it (a plain import would run upward)."""
        html: str = import_module("pipeline.report.notebook").result_html(self)
        return html


def _tell(progress: Progress | None, name: str, res: StageResult, t0: float) -> None:
    if progress:
        progress(name, f"{res.status} in {time.perf_counter() - t0:.2f} s" + (f": {res.message}" if res.message else ""))


def _inputs(result: Result, name: str, progress: Progress | None) -> StageInputs | None:
    """The stage results ``name`` consumes, or None (recorded as failed) when one is missing."""
    found: dict[str, StageResult] = {}
    for d in DEPENDS[name]:
        src = next((p for p in PLAN_PROVIDERS if p in result.stages), None) if d == "plan" else d
        r = result.stages.get(src) if src is not None else None
        if r is not None and r.ok:
            found[d] = r
    missing = [d for d in DEPENDS[name] if d not in found]
    if missing:
        result.stages[name] = failed(name, f"not run: needs stage(s) {', '.join(missing)}")
        return None
    plan, optimal = found.get("plan"), found.get("optimal")
    return StageInputs(
        plan=plan if isinstance(plan, PlanResult) else None,
        optimal=optimal if isinstance(optimal, OptimalResult) else None,
        # analysis items may quote the evidence of earlier stages
        earlier={k: v for k, v in result.stages.items() if v is not None} if name == "analysis" else {},
        **({"progress": lambda line: progress(name, line)} if progress is not None else {}))


def run_problem(problem: LoadedProblem, progress: Progress | None = None, defer: bool = False,
                stages: Iterable[str] | None = None, preload: Iterable[str] = ()) -> Result:
    """Run the problem's stages in order; ``progress(stage, status_line)`` is told of each.

    ``stages`` limits the run to these stage names (and whatever they need is still required
    to be among them). Background stages (and the misprint checks) run in forked processes
    meanwhile; with ``defer`` they are still pending when this returns (the writer renders what
    it can first, then calls ``Result.finish``), otherwise they are collected here. ``preload``:
    modules the caller will import anyway (the report's figures), imported before the first
    fork so that a child that needs them too (toppra imports matplotlib.pyplot) inherits them."""
    chosen = None if stages is None else set(stages)
    if chosen is not None:
        unknown = sorted(chosen - set(STAGE_ORDER))
        if unknown:
            raise InputError(str(problem.path), [("stages", f"unknown stage(s) {', '.join(unknown)} "
                                                            f"(known: {', '.join(STAGE_ORDER)})")])
    result = Result(problem, started=time.perf_counter(), progress=progress)
    try:
        _run_stages(result, problem, chosen, progress, tuple(preload))
    except BaseException:  # interrupted: the background children are stopped, not orphaned
        result.cancel()
        raise
    return result if defer else result.finish()


def _run_stages(result: Result, problem: LoadedProblem, chosen: set | None, progress, preload: tuple = ()) -> None:
    parallel = available_workers(problem.config.optimal.workers) > 1
    for name in STAGE_ORDER:
        if not enabled(problem, name) or (chosen is not None and name not in chosen):
            continue
        inputs = _inputs(result, name, progress if name not in BACKGROUND else None)
        if inputs is None:
            continue
        if name in BACKGROUND:
            if progress:
                progress(name, "running in the background" if parallel else "running")
            # the misprint checks ride along: they share scipy's imports with toppra, and the
            # child then needs about as long as the parent's plant stages and figures
            for module in preload if parallel else ():
                import_module(module)
            job = Forked(partial(_stage_and_misprints, name, problem, inputs), enabled=parallel)
            result.pending[name] = (job, time.perf_counter())
            result.stages[name] = None  # keeps the stage order of the report
            continue
        if progress:
            progress(name, "running")
        t0 = time.perf_counter()
        res = _run_stage(name, problem, inputs)
        interrupt.check()  # a signal a solver swallowed: the stage's result is not an answer
        result.stages[name] = res
        _tell(progress, name, res, t0)
        if name == "optimal" and not any(enabled(problem, b) for b in BACKGROUND):
            _start_misprints(result, parallel)  # they need nothing from the stages: share a core from here
    if not any(k == "misprints" or k in BACKGROUND for k in result.pending):
        _start_misprints(result, parallel)


def _start_misprints(result: Result, parallel: bool) -> None:
    result.pending["misprints"] = (Forked(partial(_misprints, result.problem), enabled=parallel), time.perf_counter())


def _stage_and_misprints(name: str, problem: LoadedProblem, inputs: StageInputs):
    return _run_stage(name, problem, inputs), _misprints(problem)


def _misprints(problem: LoadedProblem) -> list:
    if not problem.spec.chapter.misprints:
        return []
    from pipeline.chapter.registry import misprints_for

    return list(misprints_for(problem))
