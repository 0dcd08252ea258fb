"""summary.json, report.md, report.html, figures, timing.json, plan.csv and joint_trajectory.json of one
problem, written atomically.

Results go to a temporary folder beside the target, renamed into place when complete, so a
failed or interrupted run never leaves a half-written report. summary.json and report.md carry
answers and provenance only; wall times go to timing.json (not committed), so regenerating
results/ changes the committed files only when an answer changes.
"""

from __future__ import annotations

import json
import platform
import shutil
import tempfile
from importlib import metadata
from pathlib import Path

from pipeline.report.wording import state_limits_in_the_optimum
from pipeline.runner import Result
from pipeline.util import interrupt
from pipeline.util.jsonify import to_json

PACKAGES = ("casadi", "pin", "toppra", "ruckig", "osqp", "numpy", "scipy", "pydantic", "PyYAML", "Jinja2",
            "matplotlib")


def versions() -> dict:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    try:
        out["pipeline"] = metadata.version("robot-control-pipeline")
    except metadata.PackageNotFoundError:
        from pipeline.util.version import __version__

        out["pipeline"] = __version__
    return out


def summary_dict(result: Result) -> dict:
    """The summary.json contract (problems/README.md) plus provenance; no wall times."""
    p = result.problem
    stages = {}
    for name, r in result.done.items():
        stages[name] = {"status": r.status, "message": r.message,
                        **{k: v for k, v in r.summary.items() if k != "timing"}}
    return to_json({
        "problem": p.id, "title": p.spec.title, "source": p.spec.source,
        "assumptions": list(p.spec.assumptions), "notes": list(p.spec.notes),
        "status": result.status,
        "stages": stages, "answers": result.answers,
        "misprints": [m.to_dict() for m in result.misprints],
        "resolved": p.resolved, "versions": versions(), "input_hash": p.input_hash,
        "robot": None if p.robot is None else p.robot.describe(),
        "robot_info": None if p.robot is None else {
            **p.robot.info(), "torque_limits": None if p.limits is None else list(p.limits),
            "torque_limit_sources": p.limit_sources,
            "velocity_limits": None if p.velocity_limits is None else list(p.velocity_limits),
            "velocity_limit_sources": p.velocity_limit_sources,
            "position_limits": None if p.position_limits is None else p.position_limits.tolist(),
            "position_limit_sources": p.position_limit_sources,
            **({"state_limits_in_the_optimum": state_limits}
               if (state_limits := state_limits_in_the_optimum(result)) is not None else {})},
        "plant": None if p.plant is None else p.plant.describe(),
    })


def timing_dict(result: Result) -> dict:
    """Run details that change from run to run: wall times per stage and step, machine."""
    return to_json({"problem": result.problem.id, "wall_time_s": result.wall_time, "machine": platform.machine(),
                    "python": platform.python_version(),
                    "stages": {n: {"wall_time_s": r.wall_time, **r.summary.get("timing", {})}
                               for n, r in result.stages.items() if r is not None}})


def write_results(result: Result, out_dir: str | Path) -> Path:
    """Write summary.json, report.md, report.html, figures and timing.json into ``out_dir/<id>/``."""
    from pipeline.report.render import render_report

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    final = out_dir / result.problem.id
    tmp = Path(tempfile.mkdtemp(prefix=f".{result.problem.id}.", dir=out_dir))
    tmp.chmod(0o755)
    try:
        figures = None
        try:
            if result.pending:  # render what is ready while the background stages finish
                from pipeline.report.figures import all_figures

                figures = all_figures(result, ready_only=True)
        except BaseException:  # a figure failed or the run was interrupted: stop the children, no child
            result.cancel()    # is left running and none is waited for (nothing is written either way)
            raise
        result.finish()
        summary = summary_dict(result)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=True) + "\n")
        (tmp / "timing.json").write_text(json.dumps(timing_dict(result), indent=2) + "\n")
        render_report(result, summary, tmp, figures)
        if result.plan is not None and result.problem.robot is not None:
            from pipeline.report.plan_table import write_plan_files

            write_plan_files(result.plan, result.problem.robot.joint_names, result.problem.config.report.plan_rate,
                             tmp)
        interrupt.check()  # never rename a run a signal cut short into place
        _replace(tmp, final, out_dir, result.problem.id)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def _replace(tmp: Path, final: Path, out_dir: Path, name: str) -> None:
    """Move the finished folder into place; the old one is removed only after the rename. The
    old folder's ``sweep/`` (written by ``pipeline sweep``, not by this run) moves into the new one."""
    if final.exists():
        if (final / "sweep").is_dir() and not (tmp / "sweep").exists():
            (final / "sweep").rename(tmp / "sweep")
        old = Path(tempfile.mkdtemp(prefix=f".{name}.old.", dir=out_dir))
        final.rename(old / "x")
        tmp.rename(final)
        shutil.rmtree(old, ignore_errors=True)
    else:
        tmp.rename(final)
