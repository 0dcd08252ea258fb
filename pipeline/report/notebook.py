"""A Result in a Jupyter notebook: its HTML (``Result._repr_html_``) and its figures as matplotlib
Figures (``pipeline.figures``).

The HTML shows the problem's title, status, each stage's status and message, the answers and the
key figures inline as SVG (the rest of the report's figures folded below them); every value that
comes from the problem file or a stage goes through Jinja2's HTML autoescape
(templates/notebook.html.j2), so a title such as ``<script>`` is shown, never run. Nothing is
written: ``pipeline.write(result)`` writes the full report.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any, Iterator

from matplotlib import rc_context
from matplotlib.figure import Figure

from pipeline.report.render import fmt, render_template, report_figures

KEY_FIGURES = ("paths", "torques", "errors")  # shown open; the others (and analysis curves) below
HOOK = "pipeline.report.notebook:collect"     # rcParams['figure.hooks'] entry (pyplot.figure calls it)
_made: list[list[Figure]] = []                # figures created inside each active `_collecting`


def collect(fig: Figure) -> None:
    """``figure.hooks`` callback: remember a figure pyplot just created (inside ``_collecting``)."""
    if _made:
        _made[-1].append(fig)


@contextmanager
def _collecting() -> Iterator[list[Figure]]:
    """The figures pyplot creates within the block, in order (pipeline.report.figures closes each
    one after saving its SVG: the Figure objects stay usable, e.g. for ``fig.savefig``)."""
    _made.append([])
    try:
        with rc_context({"figure.hooks": [HOOK]}):
            yield _made[-1]
    finally:
        _made.pop()


def figures(result: Any) -> list[Figure]:
    """The report's figures of ``result`` (pipeline.runner.Result), as matplotlib Figures.

    Returns
    -------
    list of matplotlib.figure.Figure, in report order, each labelled with its report name
    (``fig.get_label()``: 'paths', 'torques', 'errors', 'cartesian', 'baselines',
    'margin_tradeoff', 'analysis_1' ...). They are not registered with pyplot (closed there);
    show one in a notebook by evaluating it, save it with ``fig.savefig``.
    """
    with _collecting() as made:
        shown = report_figures(result, ready_only=True)
    if len(made) == len(shown):  # one figure per rendered report figure
        for fig, name in zip(made, shown):
            fig.set_label(name)
    return list(made)


def result_html(result: Any) -> str:
    """HTML of ``result`` for a notebook cell: title, status, stages, answers, figures (SVG)."""
    p = result.problem
    shown = report_figures(result, ready_only=True) if p.config.report.figures else {}
    stages = [{"name": name, "status": "running" if r is None else r.status, "message": "" if r is None else r.message}
              for name, r in result.stages.items()]
    answers = [(k, fmt(v)) for k, v in result.answers.items()]
    key = {k: v for k, v in shown.items() if k in KEY_FIGURES or (k.startswith("analysis_") and
                                                                  not any(n in shown for n in KEY_FIGURES))}
    more = {k: v for k, v in shown.items() if k not in key}
    return render_template("notebook.html.j2", problem=p.id, title=p.spec.title, source=p.spec.source,
                           status=result.status, stages=stages, answers=answers, key=key, more=more)
