"""report.md and a self-contained report.html (figures inlined as SVG) from a Run and its summary."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from jinja2 import Environment, PackageLoader, StrictUndefined, select_autoescape

from pipeline.report.figures import all_figures

_ENV = Environment(loader=PackageLoader("pipeline.report", "templates"), undefined=StrictUndefined,
                   autoescape=select_autoescape(["html"]), trim_blocks=True, lstrip_blocks=True,
                   keep_trailing_newline=True)


def fmt(v, digits: int = 10) -> str:
    """Compact, exact-enough text for an answer value."""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if v == 0:
            return "0"
        return f"{v:.{digits}g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(fmt(x, digits) for x in v) + "]"
    if v is None:
        return "-"
    return str(v)


_ENV.filters["fmt"] = fmt
# a cell of a Markdown table: no raw pipes or newlines
_ENV.filters["md"] = lambda v: fmt(v).replace("|", "\\|").replace("\n", " ")
_ENV.filters["tojson_pretty"] = lambda v: json.dumps(v, indent=2)


def _context(run, summary: dict, figures: dict) -> dict:
    stages = []
    for name, r in run.done.items():
        stages.append({"name": name, "status": r.status, "message": r.message,
                       "tables": r.tables, "summary": summary["stages"][name]})
    return {"s": summary, "stages": stages, "figures": figures, "answers": summary["answers"],
            "misprints": summary["misprints"], "ok": run.ok}


def render_report(run, summary: dict, folder: Path, figures: dict | None = None) -> None:
    """Write report.md, report.html and one SVG per figure into ``folder``; ``figures`` are the
    ones already rendered (while background stages ran), the rest are rendered here."""
    cfg = run.problem.config.report
    figures = all_figures(run, done=figures) if cfg.figures else {}
    for name, (_, svg) in figures.items():
        (folder / f"{name}.svg").write_text(svg)
    ctx = _context(run, summary, figures)
    (folder / "report.md").write_text(_ENV.get_template("report.md.j2").render(**ctx))
    if cfg.html:
        (folder / "report.html").write_text(_ENV.get_template("report.html.j2").render(**ctx))


def render_index(rows: list[dict], folder: Path, extra: dict | None = None) -> None:
    """results/index.md and index.html: every problem, its status, key answers, link."""
    ctx = {"rows": rows, **(extra or {})}
    (folder / "index.md").write_text(_ENV.get_template("index.md.j2").render(**ctx))
    (folder / "index.html").write_text(_ENV.get_template("index.html.j2").render(**ctx))
