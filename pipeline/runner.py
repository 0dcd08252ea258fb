"""Wires the stages of one problem and writes its results atomically.

The wiring lives here only: ``replay`` and ``track`` consume the plan (``optimal`` or
``reference``), ``baselines`` consumes ``optimal`` and runs in a forked process meanwhile;
``analysis`` stands alone. A stage whose input failed is reported as failed without running.
Results go to a temporary folder beside the target, renamed into place when complete, so a
failed or interrupted run never leaves a half-written report.
"""

from __future__ import annotations

import importlib
import json
import platform
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from importlib import metadata
from functools import partial
from pathlib import Path
from typing import Callable

from pipeline.errors import PipelineError
from pipeline.parallel import Forked, available_workers
from pipeline.problem import LoadedProblem
from pipeline.results import StageResult, failed, to_json

STAGE_ORDER = ("optimal", "baselines", "reference", "replay", "track", "analysis")
# "plan" is whichever of optimal / reference the problem has (the schema allows exactly one)
DEPENDS = {"optimal": (), "baselines": ("optimal",), "reference": (), "replay": ("plan",), "track": ("plan",),
           "analysis": ()}
PLAN_PROVIDERS = ("optimal", "reference")
# stages nothing else consumes: computed in a forked process while the next stages run
BACKGROUND = ("baselines",)
PACKAGES = ("casadi", "pin", "toppra", "ruckig", "osqp", "numpy", "scipy", "pydantic", "PyYAML", "Jinja2",
            "matplotlib")


def _enabled(problem: LoadedProblem, name: str) -> bool:
    st = problem.spec.stages
    if name == "baselines":  # an option of the optimal stage, run as a stage of its own
        return st.optimal is not None and bool(st.optimal.baselines)
    return getattr(st, name) is not None


def _run_stage(name: str, problem: LoadedProblem, inputs: dict) -> StageResult:
    """One stage; any exception becomes a failed result (the batch and the report go on)."""
    mod = importlib.import_module(f"pipeline.stages.{name}")
    t0 = time.perf_counter()
    try:
        return mod.run(problem, inputs, problem.config)
    except PipelineError as exc:
        return failed(name, str(exc), time.perf_counter() - t0)
    except Exception as exc:  # a bug or an unforeseen solver error
        import traceback

        res = failed(name, f"internal error: {type(exc).__name__}: {exc}", time.perf_counter() - t0)
        res.extras["traceback"] = traceback.format_exc()
        return res


@dataclass
class Run:
    """Everything one problem produced: stage results in run order, merged answers, timing."""

    problem: LoadedProblem
    results: dict[str, StageResult] = field(default_factory=dict)
    wall_time: float = 0.0
    misprints: list = field(default_factory=list)
    pending: dict = field(default_factory=dict)  # background name -> (Forked, start time), until finish()
    started: float = 0.0
    progress: Callable[[str, str], None] | None = field(default=None, repr=False)

    def ready(self, name: str) -> bool:
        """Has stage ``name`` a result yet (run, and not still computing in the background)?"""
        return self.results.get(name) is not None

    def finish(self) -> "Run":
        """Collect the background stages and the misprint checks; idempotent."""
        for name, (job, t0) in list(self.pending.items()):
            res = job.result()
            del self.pending[name]
            if name == "misprints":
                self.misprints = res
                continue
            res, self.misprints = res  # a background stage brings the misprint checks along
            self.results[name] = res
            if self.progress:
                self.progress(name, f"{res.status} in {time.perf_counter() - t0:.2f} s"
                              + (f": {res.message}" if res.message else ""))
        self.wall_time = time.perf_counter() - self.started
        return self

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.results.values())

    @property
    def status(self) -> str:
        st = [r.status for r in self.results.values()]
        return "failed" if "failed" in st else "warning" if "warning" in st else "ok"

    @property
    def answers(self) -> dict:
        out = {}
        for r in self.results.values():
            out.update(r.answers)
        return out


def run_problem(problem: LoadedProblem, progress: Callable[[str, str], None] | None = None,
                defer: bool = False) -> Run:
    """Run the problem's stages in order; ``progress(stage, status_line)`` is told of each.

    Background stages (and the misprint checks) run in forked processes meanwhile; with
    ``defer`` they are still pending when this returns (``write_results`` renders what it can
    first, then calls ``Run.finish``), otherwise they are collected here."""
    run = Run(problem, started=time.perf_counter(), progress=progress)
    background = run.pending
    parallel = available_workers(problem.config.optimal.workers) > 1
    for name in STAGE_ORDER:
        if not _enabled(problem, name):
            continue
        inputs = {}
        for d in DEPENDS[name]:
            src = next((p for p in PLAN_PROVIDERS if p in run.results), None) if d == "plan" else d
            if src is not None and run.results[src].ok:
                inputs[d] = run.results[src]
        missing = [d for d in DEPENDS[name] if d not in inputs]
        if missing:
            run.results[name] = failed(name, f"not run: needs stage(s) {', '.join(missing)}")
            continue
        if name == "analysis":  # analysis items may quote the evidence of earlier stages
            inputs.update({k: v for k, v in run.results.items() if v is not None})
        if name in BACKGROUND:
            if progress:
                progress(name, "running in the background" if parallel else "running")
            # the misprint checks ride along: they share scipy's imports with toppra, and the
            # child then needs about as long as the parent's plant stages and figures
            background[name] = (Forked(partial(_stage_and_misprints, name, problem, inputs), enabled=parallel),
                                time.perf_counter())
            run.results[name] = None  # keeps the stage order of the report
            continue
        if progress:
            progress(name, "running")
        t0 = time.perf_counter()
        res = _run_stage(name, problem, inputs)
        run.results[name] = res
        if progress:
            progress(name, f"{res.status} in {time.perf_counter() - t0:.2f} s" + (f": {res.message}" if res.message else ""))
        if name == "optimal" and not any(_enabled(problem, b) for b in BACKGROUND):
            # the misprint checks need nothing from the stages: from here on they share a core
            background["misprints"] = (Forked(partial(_misprints, problem), enabled=parallel), time.perf_counter())
    if not any(k == "misprints" or k in BACKGROUND for k in background):
        background["misprints"] = (Forked(partial(_misprints, problem), enabled=parallel), time.perf_counter())
    return run if defer else run.finish()


def _stage_and_misprints(name: str, problem: LoadedProblem, inputs: dict):
    return _run_stage(name, problem, inputs), _misprints(problem)


def _misprints(problem) -> list:
    try:
        from pipeline.misprints import misprints_for
    except ImportError:
        return []
    return list(misprints_for(problem.id))


def versions() -> dict:
    out = {"python": platform.python_version()}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    try:
        out["pipeline"] = metadata.version("robot-control-pipeline")
    except metadata.PackageNotFoundError:
        from pipeline import __version__

        out["pipeline"] = __version__
    return out


def summary_dict(run: Run) -> dict:
    """The summary.json contract of exercises.md plus provenance."""
    p = run.problem
    stages = {}
    for name, r in run.results.items():
        stages[name] = {"status": r.status, "message": r.message, "wall_time_s": r.wall_time, **r.summary}
    return to_json({
        "problem": p.id, "title": p.spec.title, "source": p.spec.source,
        "assumptions": list(p.spec.assumptions), "notes": list(p.spec.notes),
        "status": run.status,
        "stages": stages, "answers": run.answers,
        "misprints": [m.to_dict() for m in run.misprints],
        "wall_time_s": run.wall_time,
        "resolved": p.resolved, "versions": versions(), "input_hash": p.input_hash,
        "robot": None if p.robot is None else p.robot.describe(),
        "plant": None if p.plant is None else p.plant.describe(),
    })


def write_results(run: Run, out_dir: str | Path) -> Path:
    """Write summary.json, report.md, report.html and figures into ``out_dir/<problem id>/``."""
    from pipeline.report.render import render_report

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    final = out_dir / run.problem.id
    tmp = Path(tempfile.mkdtemp(prefix=f".{run.problem.id}.", dir=out_dir))
    tmp.chmod(0o755)
    try:
        figures = None
        try:
            if run.pending:  # render what is ready while the background stages finish
                from pipeline.report.figures import all_figures

                figures = all_figures(run, ready_only=True)
        finally:  # collected even if a figure fails: no child is left running
            run.finish()
        summary = summary_dict(run)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=True) + "\n")
        render_report(run, summary, tmp, figures)
        if final.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{run.problem.id}.old.", dir=out_dir))
            final.rename(old / "x")
            tmp.rename(final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final
