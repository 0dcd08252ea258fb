"""The 3-D view in a real report.html (issue 32, item 2): a YAML chain run through pipeline.run and
pipeline.write, then the written report read back and opened in headless Chromium.

References: the chain is exercise 8's 2R (links of 1 m, tip 1 m past joint 2), so the plan's
tip starts at (2, 0) (q = (0, 0)) and ends at (0, 2) (q = (pi/2, 0)): the closed-form forward
kinematics x = cos q1 + cos(q1 + q2), y = sin q1 + sin(q1 + q2). The sentences for the runs that
get no view follow from the run by hand: a textbook model has no chain, a chain without a plan
stage has nothing to move. The Chromium helpers (flags, screenshot, console errors) are those of
tests/test_view3d.py.
"""

from __future__ import annotations

import base64
import re
from pathlib import Path

import numpy as np
import pytest

import pipeline
from pipeline.report.render import render_text
from pipeline.report.write import summary_dict
from pipeline.runner import Result
from pipeline.stages.result import StageResult
from tests.test_view3d import BACKGROUND, _chromium, _console_errors, _data_of, browser

EVIL = "</script><script>alert(1)</script> &amp; <b>x</b>"  # markup in the chain's name (a problem-file string)
CHAIN = f"""
title: "2R chain of exercise 8 for the 3-D view"
source: "tests/test_report_view3d.py"
robot:
  model: chain
  chain:
    links:
      - {{type: revolute, axis: z, origin: [0, 0, 0], mass: 1.0, com: [1, 0, 0], inertia: 0, name: theta1}}
      - {{type: revolute, axis: z, origin: [1, 0, 0], mass: 1.0, com: [1, 0, 0], inertia: 0, name: theta2}}
    gravity: [0, -9.81, 0]
    ee: [1, 0, 0]
    name: "{EVIL}"
  torque_limits: [100, 100]
task:
  start: {{q: [0, 0], qd: [0, 0]}}
  goal: {{q: ["90 deg", 0], qd: [0, 0]}}
perturbation:
  params: {{mass_scale: 1.1}}
  description: "masses +10 %"
stages:
  optimal: {{cubic: false, baselines: []}}
  replay: {{plant: perturbed}}
  track:
    controllers:
      - {{name: ctc, law: ctc, omega: 20, xi: 1}}
"""
WINDOW = (900, 2500)  # px: tall enough to hold the view without scrolling (see _shot)
HTML_CEILING = 1_500_000  # bytes: three.js (~0.7 MB) + the figures (~0.2 MB) + this view's data


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> tuple[Path, Result]:
    tmp = tmp_path_factory.mktemp("view3d_report")
    f = tmp / "chain_view.yaml"
    f.write_text(CHAIN)
    result = pipeline.run(f)
    assert result.ok, result.status
    return pipeline.write(result, tmp / "out"), result


def test_report_html_carries_the_view_of_plan_replay_and_track(written):
    folder, result = written
    page = (folder / "report.html").read_text(encoding="utf-8")
    assert page.count('<h2 id="view3d">3-D view of the motion</h2>') == 1
    assert page.count('<div class="view3d" id="view3d-motion"') == 1
    data = _data_of(page)
    assert [m["label"] for m in data["motions"]] == [
        "plan", "open-loop replay on the perturbed plant", "run tracked by ctc on the perturbed plant"]
    assert [m["opacity"] for m in data["motions"]] == [1.0, 0.3, 0.3]
    F = data["frames"]
    ee = np.frombuffer(base64.b64decode(data["motions"][0]["ee"]), "<f4").reshape(F, 3)
    # the plan's tip: (2, 0) at rest at the start, (0, 2) at the goal (closed form, module docstring);
    # the frame grid ends at the latest motion's end, where the plan holds its goal
    np.testing.assert_allclose(ee[0], [2.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(ee[-1], [0.0, 2.0, 0.0], atol=1e-6)
    assert data["t0"] == 0.0 and data["t0"] + (F - 1) * data["dt"] >= result.answers["T_star"] - 1e-12
    # the generated sentence names what is shown
    assert ("<p>The arm &#39;" in page and "(simple link shapes) moving along the time-optimal plan, with the "
            "open-loop replay on the perturbed plant and the run tracked by ctc on the perturbed plant as "
            "translucent ghosts.") in page
    assert len(page.encode()) < HTML_CEILING, len(page.encode())


def test_report_html_stays_offline_and_escapes_the_problem_strings(written):
    folder, _ = written
    page = (folder / "report.html").read_text(encoding="utf-8")
    # every src/href is a relative file or an in-page anchor; no script loads anything
    for url in re.findall(r"""\b(?:src|href)\s*=\s*["']([^"']*)""", page, re.I):
        assert not re.match(r"[a-z][a-z0-9+.-]*:|//", url, re.I), url
    assert not re.search(r"<script\b[^>]*\bsrc\s*=", page, re.I)
    # the chain's name is markup: it appears escaped in text and \u-escaped in the JSON, never raw
    assert "<script>alert(1)" not in page and "<b>x</b>" not in page
    assert _data_of(page)["robot"] == EVIL
    assert page.count("<script") == page.count("</script>") == 3  # the view's own three


def test_report_md_mentions_and_links_the_view(written):
    folder, _ = written
    md = (folder / "report.md").read_text(encoding="utf-8")
    section = md[md.index("## 3-D view of the motion"):]
    section = section[:section.index("\n## ")]
    assert "moving along the time-optimal plan" in section
    assert "[report.html](report.html#view3d)" in section


def _sentences(result: Result) -> tuple[str, str]:
    md, html = render_text(result, summary_dict(result))
    return md, html


def test_no_view_for_a_textbook_model_and_the_report_says_why():
    result = Result(pipeline.load("exercise_08"))  # planar_2r: closed-form dynamics, no chain
    md, html = _sentences(result)
    why = ("No 3-D view of the motion: the robot is the closed-form model 'planar_2r', which has no kinematic "
           "chain to draw (a robot given as 'model: chain' or 'model: urdf' is shown moving).")
    assert f"{why}\n" in md and f"<p>{why.replace(chr(39), '&#39;')}</p>" in html
    assert 'class="view3d"' not in html and "report.html#view3d" not in md


def test_no_view_for_a_chain_without_a_plan_and_the_report_says_why(tmp_path):
    f = tmp_path / "chain.yaml"
    f.write_text(CHAIN)
    problem = pipeline.load(f)
    md, html = _sentences(Result(problem))
    assert "No 3-D view of the motion: there is no plan to show (no plan stage ran)." in md
    failed = Result(problem, stages={"optimal": StageResult("optimal", "failed", message="fabricated failure")})
    md, html = _sentences(failed)
    assert "No 3-D view of the motion: there is no plan to show (the optimal stage failed).</p>" in html
    assert 'class="view3d"' not in html


def test_no_section_without_a_robot():
    result = Result(pipeline.load("example_389"))
    assert result.problem.robot is None
    md, html = _sentences(result)
    assert "3-D view" not in md and "3-D view" not in html


@pytest.mark.browser
@browser
def test_the_view_in_report_html_renders_and_moves_in_chromium(written, tmp_path):
    folder, result = written
    page = folder / "report.html"
    data = _data_of(page.read_text(encoding="utf-8"))
    t_a, t_b = 0.0, 0.6 * result.answers["T_star"]
    dom = _chromium(tmp_path, "--virtual-time-budget=5000", "--dump-dom", f"{page.as_uri()}#t={t_b:.6g}")
    root = re.search(r'<div class="view3d" id="view3d-motion"([^>]*)>', dom.stdout)
    assert root, dom.stdout[:500]
    attrs = dict(re.findall(r'data-([a-z]+)="([^"]*)"', root.group(1)))
    assert attrs.get("state") == "ready", dom.stderr[-2000:]
    assert int(attrs["frame"]) == round((t_b - data["t0"]) / data["dt"])  # the hash selects this frame
    assert not _console_errors(dom.stderr), "\n".join(_console_errors(dom.stderr))
    shots = [_shot(tmp_path, page, t) for t in (t_a, t_b)]
    # the canvas: the bounding box of the pixels of the view's background colour (the report uses
    # it nowhere else); the same box in both screenshots, inset by 10 px (its border, the grid)
    rows, cols = np.nonzero(np.all(shots[0] == BACKGROUND, axis=2))
    assert rows.size > 0.2 * 480 * (WINDOW[0] - 60), "no canvas of the view's background in the screenshot"
    box = (slice(rows.min() + 10, rows.max() - 10), slice(cols.min() + 10, cols.max() - 10))
    assert 400 < rows.max() - rows.min() <= 480 and cols.max() - cols.min() > WINDOW[0] - 120  # the 480 px high box
    for img in shots:
        lum = img[box] @ np.array([0.299, 0.587, 0.114])
        # the arm: shaded surfaces darker than the background (247) and the grid lines (>= 190)
        assert np.count_nonzero(lum < 170) > 0.005 * lum.size, "the canvas shows no arm"
    moved = np.count_nonzero(np.abs(shots[0][box] - shots[1][box]).max(axis=2) > 16)
    assert moved > 0.002 * shots[0][box][..., 0].size, f"t={t_a} and t={t_b} look the same ({moved} pixels)"


def _shot(tmp: Path, page: Path, t: float) -> np.ndarray:
    """A screenshot of the report's top WINDOW[1] px, which hold the view, at time t of the view
    (not scrolled to it: headless Chromium's screenshot of a scrolled page is blank)."""
    from PIL import Image

    png = tmp / f"report-{t:.3f}.png"
    res = _chromium(tmp, f"--screenshot={png}", f"--window-size={WINDOW[0]},{WINDOW[1]}", f"{page.as_uri()}#t={t:.6g}")
    assert not _console_errors(res.stderr), "\n".join(_console_errors(res.stderr))
    with Image.open(png) as im:
        return np.asarray(im.convert("RGB"), dtype=int)
