"""report.md and a self-contained report.html (figures inlined as SVG) from a Run and its summary."""

from __future__ import annotations

import json
import os
import re
import tempfile
from pathlib import Path

import numpy as np
from jinja2 import Environment, PackageLoader, StrictUndefined

from pipeline.report.figures import all_figures
from pipeline.report.view3d import RunView, run_view
from pipeline.report.wording import certificate_line, figure_caption, limit_kinds, verdict_kind


def _autoescape(name: str | None) -> bool:
    """HTML templates (``*.html.j2``) escape every value; Markdown ones do not (their table cells
    go through the ``md`` filter). ``select_autoescape(["html"])`` would miss the ``.j2`` suffix."""
    return name is not None and name.endswith((".html.j2", ".html", ".htm"))


_ENV = Environment(loader=PackageLoader("pipeline.report", "templates"), undefined=StrictUndefined,
                   autoescape=_autoescape, trim_blocks=True, lstrip_blocks=True,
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
# a cell of a Markdown table (or a heading / list item): no raw pipes, newlines or control characters
_MD_BREAK = re.compile(r"[\x00-\x1f\x7f\u2028\u2029]")
_ENV.filters["mdline"] = lambda v: _MD_BREAK.sub(" ", fmt(v))
_ENV.filters["md"] = lambda v: _MD_BREAK.sub(" ", fmt(v)).replace("|", "\\|")
_ENV.filters["tojson_pretty"] = lambda v: json.dumps(v, indent=2)
_ENV.globals.update(limit_kinds=limit_kinds, certificate_line=certificate_line, verdict_kind=verdict_kind)


def _context(run, summary: dict, figures: dict, view: RunView | None) -> dict:
    stages = []
    for name, r in run.done.items():
        stages.append({"name": name, "status": r.status, "message": r.message,
                       "tables": r.tables, "summary": summary["stages"][name]})
    return {"s": summary, "stages": stages, "figures": figures, "answers": summary["answers"],
            "misprints": summary["misprints"], "ok": run.ok,
            "view3d": view, "html_written": bool(run.problem.config.report.html)}


def report_figures(run, ready_only: bool = False, done: dict | None = None) -> dict[str, tuple[str, str]]:
    """name -> (caption, svg) of the report's figures (pipeline.report.figures.all_figures), each
    caption worded from the stages that ran (pipeline.report.wording.figure_caption)."""
    figures = all_figures(run, ready_only=ready_only, done=done)
    return {name: (figure_caption(name, run, caption), svg) for name, (caption, svg) in figures.items()}


_UNSET = RunView(None, "")


def render_text(run, summary: dict, figures: dict | None = None,
                view: RunView | None = _UNSET) -> tuple[str, str]:
    """(report.md, report.html) of ``run`` and its ``summary`` (report.write.summary_dict), with
    ``figures`` (name -> (caption, svg)) inlined in the HTML and linked from the Markdown, and the
    3-D view of the motion (pipeline.report.view3d.run_view; computed here unless given, None:
    no section) in the HTML, mentioned in the Markdown."""
    ctx = _context(run, summary, figures or {}, run_view(run) if view is _UNSET else view)
    return _ENV.get_template("report.md.j2").render(**ctx), _ENV.get_template("report.html.j2").render(**ctx)


def render_template(name: str, **context) -> str:
    """Any template of pipeline/report/templates (``*.html.j2`` autoescaped) with ``context``."""
    return _ENV.get_template(name).render(**context)


def render_report(run, summary: dict, folder: Path, figures: dict | None = None) -> None:
    """Write report.md, report.html and one SVG per figure into ``folder``; ``figures`` are the
    ones already rendered (while background stages ran), the rest are rendered here."""
    cfg = run.problem.config.report
    figures = report_figures(run, done=figures) if cfg.figures else {}
    for name, (_, svg) in figures.items():
        (folder / f"{name}.svg").write_text(svg)
    md, html = render_text(run, summary, figures, run_view(run) if cfg.html else None)
    write_atomic(folder / "report.md", md)
    if cfg.html:
        write_atomic(folder / "report.html", html)


def render_index(rows: list[dict], folder: Path, extra: dict | None = None) -> None:
    """results/index.md and index.html: every problem, its status, key answers, link."""
    ctx = {"rows": rows, **(extra or {})}
    md = _ENV.get_template("index.md.j2").render(**ctx)
    html = _ENV.get_template("index.html.j2").render(**ctx)
    write_atomic(folder / "index.md", md)
    write_atomic(folder / "index.html", html)


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path``, then ``os.replace`` it into place: a
    reader (or an interrupted run) sees the old file or the new one, never half of one."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
