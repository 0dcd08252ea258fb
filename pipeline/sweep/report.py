"""Writing a sweep: samples.csv, summary.json, timing.json, report.md, report.html, the figures
and worst_<k>.yaml, all into a temporary folder renamed to ``DIR/<problem>/sweep`` at the end
(an interrupted sweep leaves the previous complete folder, or none, never a partial table)."""

from __future__ import annotations

import copy
import csv
import io
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.sweep.aggregate import worst_score


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)  # round-trips exactly
    return str(v)


def columns(rows: list[dict]) -> list[str]:
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    return cols


def csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    cols = columns(rows)
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in cols])
    return buf.getvalue()


def stack_note(problem) -> str:
    """How the samples were integrated, and so how exactly `pipeline run` reproduces them."""
    from pipeline.sweep.batched import batchable, stack_size

    if not batchable(problem):
        return "every sample on its own, as `pipeline run` integrates it (its values reproduce to the bit)"
    return (f"stacks of {stack_size(problem)} samples as one CVODES problem (sweep.stack), each sample's error "
            "control that of a run of its own: `pipeline run` reproduces its values to the integration "
            "tolerances; sweep.stack: 1 makes them equal to the bit")


def worst_rows(result, k: int) -> list[dict]:
    """The ``k`` worst rows: failed first, then by the judged runs' largest final error."""
    runs = result.summary["judged_runs"]
    order = sorted(range(len(result.rows)), key=lambda i: (-worst_score(result.rows[i], runs), i))
    return [result.rows[i] for i in order[:k]]


def reproducer(result, row: dict) -> dict:
    """A plain problem document that ``pipeline run`` turns into this row: the problem with
    perturbation.params set to the sample's values, the grid point's gains, no sweep section."""
    doc = copy.deepcopy(result.problem.resolved["problem"])
    doc.pop("sweep", None)
    doc["perturbation"] = {"params": {k: row[k] for k in result.names},
                           "description": f"sweep sample {row['sample']} (seed {result.summary['seed']})"}
    point = result.points[row["gain_point"]]
    if point and doc["stages"].get("track"):
        for c in doc["stages"]["track"]["controllers"]:
            c.update(point.get(c["name"], {}))
    return _drop_none(doc)


def _drop_none(v):
    if isinstance(v, dict):
        return {k: _drop_none(x) for k, x in v.items() if x is not None}
    if isinstance(v, list):
        return [_drop_none(x) for x in v]
    return v


def _svg(fig) -> str:
    import matplotlib.pyplot as plt

    buf = io.StringIO()
    fig.savefig(buf, format="svg", bbox_inches="tight")
    plt.close(fig)
    text = buf.getvalue()
    return text[text.index("<svg"):]


def figures(result) -> dict[str, str]:
    """name -> SVG text: CDF of the final errors, first parameter vs error, success over the grid."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    ok = [r for r in result.rows if r["status"] == "ok"]
    runs = result.summary["judged_runs"]
    out: dict[str, str] = {}
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for r in ["open_loop", *[x for x in runs if x != "open_loop"]]:
        v = np.sort([row[f"{r}_final_error_q"] for row in ok if row.get(f"{r}_final_error_q") is not None])
        if v.size:
            ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=r)
    lim = result.problem.spec.sweep.success.final_error_q
    if lim is not None:
        ax.axvline(lim, color="k", ls="--", lw=0.8, label="success limit")
    if any(row.get("open_loop_final_error_q", 0) > 0 for row in ok):
        ax.set_xscale("log")
    ax.set(xlabel="max_i |e_i(T)| [rad or m]", ylabel="fraction of samples", title="CDF of the final error")
    ax.legend(fontsize=7)
    out["final_error_cdf"] = _svg(fig)
    if result.names and ok:
        p = result.names[0]
        fig, ax = plt.subplots(figsize=(6, 3.6))
        for r in runs:
            x = [row[p] for row in ok if row.get(f"{r}_final_error_q") is not None]
            y = [row[f"{r}_final_error_q"] for row in ok if row.get(f"{r}_final_error_q") is not None]
            ax.scatter(x, y, s=8, label=r)
        if any(row.get(f"{r}_final_error_q", 0) > 0 for r in runs for row in ok):
            ax.set_yscale("log")
        ax.set(xlabel=p, ylabel="max_i |e_i(T)|", title=f"{p} vs final error")
        ax.legend(fontsize=7)
        out["param_vs_error"] = _svg(fig)
    per = result.summary["success_by_gain_point"]
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.bar(range(len(per)), [g["success_rate"] or 0.0 for g in per])
    ax.set_xticks(range(len(per)), [g["label"] for g in per], rotation=30, ha="right", fontsize=7)
    ax.set(ylim=(0, 1.05), ylabel="success rate", title="success rate over the gain grid")
    out["success_by_gains"] = _svg(fig)
    return out


def write_sweep(result, out_dir: str | Path) -> Path:
    """Write the sweep into ``out_dir/<problem>/sweep/`` atomically; returns that folder."""
    import yaml
    from jinja2 import Environment, select_autoescape
    from markupsafe import Markup

    from pipeline.sweep.templates import HTML, MD

    base = Path(out_dir) / result.problem.id
    base.mkdir(parents=True, exist_ok=True)
    final = base / "sweep"
    tmp = base / f".sweep.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        (tmp / "samples.csv").write_text(csv_text(result.rows))
        (tmp / "summary.json").write_text(json.dumps(result.summary, indent=2, allow_nan=False) + "\n")
        (tmp / "timing.json").write_text(json.dumps(result.timing, indent=2) + "\n")
        worst = worst_rows(result, result.problem.spec.sweep.worst)
        for k, row in enumerate(worst):
            (tmp / f"worst_{k}.yaml").write_text(
                f"# reproduces sweep sample {row['sample']} (grid point {row['gain_point']}): pipeline run worst_{k}.yaml\n"
                f"# ({stack_note(result.problem)})\n"
                + yaml.safe_dump(reproducer(result, row), sort_keys=False, allow_unicode=True))
        figs = figures(result)
        for name, svg in figs.items():
            (tmp / f"{name}.svg").write_text(svg)
        metric_cols = [c for c in result.summary["judged_runs"]]
        ctx = {"r": result, "s": result.summary, "worst": worst, "names": result.names, "runs": metric_cols,
               "stack_note": stack_note(result.problem),
               "figs": list(figs), "problem_yaml": yaml.safe_dump(result.problem.resolved["problem"], sort_keys=False)}
        md = Environment(autoescape=False, keep_trailing_newline=True).from_string(MD)
        (tmp / "report.md").write_text(md.render(**ctx))
        html = Environment(autoescape=select_autoescape(default_for_string=True, default=True)).from_string(HTML)
        # the SVGs are our own matplotlib output (its text escaped by matplotlib); everything else is escaped
        (tmp / "report.html").write_text(html.render(**ctx, svgs={k: Markup(v) for k, v in figs.items()}))
        old = base / f".sweep.old-{os.getpid()}"
        if final.exists():
            os.replace(final, old)
        os.replace(tmp, final)
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final
