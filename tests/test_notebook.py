"""A Result in a notebook (pipeline.report.notebook): ``Result._repr_html_`` shows the status, the
answers and the key figures inline as SVG, with every problem-file text escaped; ``figures``
returns the report's figures as matplotlib Figures.

References: the HTML is parsed back with html.parser (the escaping is checked on the parse,
not on the template's source); the figure names are the report's (pipeline.report.figures).
"""

from __future__ import annotations

from html.parser import HTMLParser

import matplotlib.pyplot as plt
import pytest
import yaml
from matplotlib.figure import Figure

import pipeline
from pipeline.report.notebook import figures
from pipeline.report.render import fmt
from pipeline.spec.resources import shipped_problem

TITLE = "Exercise 6 <script>alert('x')</script> & <b>co</b>"


class _Parse(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)

    def handle_data(self, data):
        self.text.append(data)


@pytest.fixture(scope="module")
def result():
    doc = yaml.safe_load(shipped_problem("exercise_06").read_text())
    doc["title"] = TITLE
    return pipeline.run(doc, stages=["optimal"])


def test_repr_html_shows_status_answers_and_svg_figures_with_titles_escaped(result):
    html = result._repr_html_()
    parsed = _Parse()
    parsed.feed(html)
    text = "".join(parsed.text)
    assert TITLE in text  # shown as text ...
    assert "script" not in parsed.tags and "b" not in parsed.tags  # ... never as markup
    assert result.status == "ok" and ">ok</strong>" in html
    assert fmt(result.answers["T_star"]) in text and "T_star" in text
    assert parsed.tags.count("svg") >= 2  # paths and torques of the plan, inline
    assert "optimal" in text


def test_figures_are_matplotlib_figures_named_as_in_the_report(result):
    figs = figures(result)
    try:
        assert figs and all(isinstance(f, Figure) for f in figs)
        assert [f.get_label() for f in figs][:2] == ["paths", "torques"]
        assert all(f.axes for f in figs)  # drawn, not empty
    finally:
        for f in figs:
            plt.close(f)


def test_the_package_exports_figures(result):
    # pipeline.figures is the notebook helper itself (issue 32 item 5 names it at the top level)
    figs = pipeline.figures(result)
    try:
        assert [f.get_label() for f in figs][:2] == ["paths", "torques"]
    finally:
        for f in figs:
            plt.close(f)
