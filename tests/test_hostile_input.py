"""Hostile problem files: markup in text fields, non-finite or huge numbers, units of the wrong
kind, duplicate names, signals, fuzzed documents, determinism (issue 11)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import yaml

from pipeline.cli import main

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"


def _run(tmp_path, text: str, capsys, name: str = "p") -> tuple[int, str, Path, Path]:
    f = tmp_path / f"{name}.yaml"
    f.write_text(text)
    out = tmp_path / "out"
    code = main(["run", str(f), "--out", str(out)])
    return code, capsys.readouterr().err, f, out


# ---- 1. markup from every text field is escaped in report.html and index.html -----------------------
MARKUP = {
    "title": "<script>alert('title')</script>",
    "source": "<img src=x onerror=alert('source')>",
    "notes": "<script>alert('notes')</script>",
    "assumptions": "<b onmouseover=alert('assumptions')>x</b>",
    "chain_name": "<svg onload=alert('chain')>",
    "joint_name": "<iframe src=javascript:alert('joint')>",
    "description": "<script>alert('perturbation')</script>",
}
HOSTILE = f"""
title: {json.dumps(MARKUP['title'] + ' | pipe')}
source: {json.dumps(MARKUP['source'])}
notes: [{json.dumps(MARKUP['notes'] + chr(10) + '# not a heading')}]
assumptions: [{json.dumps(MARKUP['assumptions'])}]
robot:
  model: chain
  chain:
    name: {json.dumps(MARKUP['chain_name'])}
    links:
      - {{type: revolute, axis: z, mass: 1.0, com: [1, 0, 0], inertia: 0, name: {json.dumps(MARKUP['joint_name'])}}}
perturbation:
  params: {{mass_scale: 1.1}}
  description: {json.dumps(MARKUP['description'])}
stages:
  analysis:
    - {{kind: linearize, system: robot, x0: [0, 0], u0: [0]}}
"""


def test_markup_in_every_text_field_is_escaped_in_html(tmp_path, capsys):
    code, err, f, out = _run(tmp_path, HOSTILE, capsys, "hostile")
    assert code == 0, err
    html = {"report.html": (out / "hostile" / "report.html").read_text(),
            "index.html": (out / "index.html").read_text()}
    for page, text in html.items():
        for field, raw in MARKUP.items():
            assert raw not in text, f"{field} appears unescaped in {page}"
        assert not re.search(r"<(script|img|iframe|svg onload|b onmouseover)", text), page
    rep = html["report.html"]
    for field in ("title", "source", "notes", "assumptions", "chain_name"):
        esc = MARKUP[field].replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
        assert esc.replace("'", "&#39;") in rep, f"{field} not shown escaped in report.html"
    assert "&lt;script&gt;alert(&#39;title&#39;)&lt;/script&gt;" in html["index.html"]
    # the Markdown keeps the text but no line break escapes its list item or table cell
    md = (out / "hostile" / "report.md").read_text()
    assert "\n# not a heading" not in md
    index_md = (out / "index.md").read_text()
    row = next(ln for ln in index_md.splitlines() if "hostile" in ln)
    assert "\\| pipe" in row and row.count(" | ") == 5


def test_templates_mark_no_problem_text_safe():
    for t in (ROOT / "pipeline" / "report" / "templates").glob("*.html.j2"):
        uses = re.findall(r"\{\{([^}]*)\|\s*safe", t.read_text())
        assert all(u.strip() == "svg" for u in uses), (t.name, uses)  # only the SVG figures we drew
