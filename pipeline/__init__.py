"""Optimal-trajectory and tracking-control pipeline for robot manipulators.

The executable companion of a robot-control chapter (equations cited as (15.N)): a problem (a
YAML file, the name of a shipped problem, or a dict) goes through the stages ``optimal`` (or
``reference``) -> ``replay`` -> ``track`` (and ``analysis``) into typed results and a report.

>>> import pipeline
>>> problem = pipeline.load("exercise_06")        # doctest: +SKIP
>>> result = pipeline.run(problem)                # doctest: +SKIP
>>> result.answers["T_star"], result.plan.switch_times   # doctest: +SKIP

Heavy dependencies (CasADi, Pinocchio, matplotlib) are imported on first use, not here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Iterable, Mapping

from pipeline.util.version import __version__

__all__ = ["load", "run", "write", "figures", "Plan", "Result", "StageResult", "PipelineError", "InputError",
           "__version__"]

if TYPE_CHECKING:
    from pathlib import Path

    from pipeline.loading import LoadedProblem
    from pipeline.runner import Result
    from pipeline.sim.plan import Plan
    from pipeline.spec.faults import InputError, PipelineError
    from pipeline.stages.result import StageResult


def load(source: "str | Path | Mapping[str, Any]", config: "str | Path | None" = None) -> "LoadedProblem":
    """A validated problem from a shipped problem's name (``'exercise_08'``), a file path or a dict.

    Raises :class:`pipeline.InputError` (a ValueError) listing every fault of the input.
    """
    from pipeline.loading import load_problem

    return load_problem(source, config)


def run(problem: "LoadedProblem | str | Path | Mapping[str, Any]", stages: Iterable[str] | None = None) -> "Result":
    """Run a problem's stages (all of them, or only ``stages``) and return the typed Result.

    ``result.answers`` holds the answer keys, ``result.plan`` the Plan (t, q, qd, qdd, tau, T,
    switch times, verdict), ``result.stages[name]`` each stage's StageResult. Nothing is written;
    :func:`write` writes the report.
    """
    from pipeline.loading import LoadedProblem
    from pipeline.runner import run_problem

    if not isinstance(problem, LoadedProblem):
        problem = load(problem)
    return run_problem(problem, stages=stages)


def write(result: "Result", out_dir: "str | Path" = "results") -> "Path":
    """Write ``result``'s summary.json, report.md, report.html and figures into ``out_dir/<id>/``."""
    from pipeline.report.write import write_results

    return write_results(result, out_dir)


def figures(result: "Result") -> list:
    """The report's figures of ``result`` as matplotlib Figures (for a notebook or a script)."""
    from pipeline.report.notebook import figures as report_figures

    return report_figures(result)


_LAZY = {"Plan": ("pipeline.sim.plan", "Plan"), "Result": ("pipeline.runner", "Result"),
         "StageResult": ("pipeline.stages.result", "StageResult"),
         "PipelineError": ("pipeline.spec.faults", "PipelineError"), "InputError": ("pipeline.spec.faults", "InputError")}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        mod, attr = _LAZY[name]
        return getattr(importlib.import_module(mod), attr)
    raise AttributeError(f"module 'pipeline' has no attribute {name!r}")
