"""The report's sentences (templates/report.*.j2, pipeline.report.wording) come from the run's own
settings and results: each branch rendered on fabricated StageResults of a real loaded problem,
or on cheap real runs (exercise 6 and the velocity-limited 2R, optimal stage only), checking
which sentences appear and which do not.

References: the problem files (which limits a robot has, which baselines and margins a problem
asks for) and hand arithmetic (exercise 6 plans at (1 - 0.1) x 120 N m = 108 N m).
"""

from __future__ import annotations

import pytest
import yaml

import pipeline
from pipeline.report.render import render_text
from pipeline.report.wording import certificate_line, figure_caption, state_limits_in_the_optimum, verdict_kind
from pipeline.report.write import summary_dict
from pipeline.runner import Result
from pipeline.sim.verdict import VerdictKind
from pipeline.spec.resources import shipped_problem
from pipeline.stages.result import BaselinesResult, OptimalResult, PlanResult, SimulationResult, StageResult

PMP_TEXT = "Pontryagin's minimum principle (fabricated method text)"


def _doc(name: str) -> dict:
    return yaml.safe_load(shipped_problem(name).read_text())


def _problem(name: str, **optimal):
    doc = _doc(name)
    doc["stages"]["optimal"] = {**doc["stages"]["optimal"], **optimal}
    return pipeline.load(doc)


def _optimal_summary(kind: str, **extra) -> dict:
    """A summary of the optimal stage with the fields the report reads, for verdict ``kind``."""
    refined = None if kind == "direct" else {"T": 1.0, "T_direct_minus_refined": 1e-3, "iterations": 3}
    method = {"verified": PMP_TEXT, "not_verified": PMP_TEXT,
              "not_checked": "not checked (config optimal.pmp_check is false)",
              "direct": "none: a direct-grid solution has no switching structure to check"}[kind]
    return {"method": "fabricated method", "T_star": 1.0, "bang_bang": refined is not None,
            "verdict": f"fabricated verdict ({kind})", "refined": refined,
            "pmp": {"ok": kind == "verified", "message": "fabricated pmp message"} if kind in ("verified", "not_verified")
            else None,
            "certificate": {"verified": kind == "verified", "method": method},
            "direct": {"T": 1.001, "grid": 40, "iterations": 17}, "local_optima": [],
            "verification": {"method": "scipy integration", "final_state_residual_inf": 1e-12}, **extra}


def _ok(stage: str, cls=StageResult, **kw) -> StageResult:
    return cls(stage, "ok", **kw)


def _texts(result) -> tuple[str, str, dict]:
    summary = summary_dict(result)
    md, html = render_text(result, summary)
    return md, html, summary


# ---- the state limits -----------------------------------------------------------------------
def test_a_run_planned_within_the_velocity_limits_says_so():
    result = pipeline.run("planar_2r_velocity_limits", stages=["optimal"])
    assert result.stages["optimal"].summary["state_limits"] is True
    md, html, summary = _texts(result)
    sentence = "enforced: the optimal stage plans within the torque and velocity limits"  # no position limits
    assert summary["robot_info"]["state_limits_in_the_optimum"] == sentence
    assert f"Velocity limits: {sentence}." in md and f"<p>Velocity limits: {sentence}.</p>" in html
    for text in (md, html):
        assert "not enforced" not in text and "position limits:" not in text.lower()
        assert "replay" not in text and "track report" not in text  # neither stage ran


@pytest.mark.parametrize("case, expected", [
    ("state limits, replay and track", "enforced: the optimal stage plans within the torque, velocity and position "
                                       "limits; replay and track report the time each run spends beyond them"),
    ("torque only, replay", "not enforced: the optimal stage plans within the torque limits only; replay reports the "
                            "time the open loop spends beyond them"),
    ("torque only, track", "not enforced: the optimal stage plans within the torque limits only; track reports the "
                           "time each run spends beyond them"),
    ("optimal failed", "not planned: the optimal stage failed"),
])
def test_the_state_limits_sentence_follows_the_run(case, expected):
    problem = pipeline.load(_doc("ur5_pick_place"))  # URDF velocity and position limits, state_limits: false
    opt = (OptimalResult("optimal", "failed", "fabricated failure") if case == "optimal failed" else
           _ok("optimal", OptimalResult, summary=_optimal_summary("direct", state_limits=True)
               if case.startswith("state limits") else _optimal_summary("direct")))
    stages = {"optimal": opt}
    if "replay" in case:
        stages["replay"] = _ok("replay", SimulationResult)
    if "track" in case:
        stages["track"] = _ok("track", SimulationResult)
    md, html, summary = _texts(Result(problem, stages=stages))
    assert summary["robot_info"]["state_limits_in_the_optimum"] == expected
    assert f"\nVelocity and position limits: {expected}.\n" in md
    assert f"<p>Velocity and position limits: {expected}.</p>" in html


def test_a_given_reference_is_not_said_to_be_planned():
    doc = {"title": "UR5 cubic", "source": "test",
           "robot": {"model": "urdf", "urdf": "example-robot-data:ur_description/urdf/ur5_robot.urdf",
                     "params": {"ee_frame": "tool0"}},
           "task": {"start": {"q": [0, -1.57, 0, -1.57, 0, 0]}, "goal": {"q": [1.2, -1.0, 1.0, -1.2, 1.0, 0.8]}},
           "stages": {"reference": {"kind": "cubic", "duration": 0.5}, "replay": {"plant": "nominal"}}}
    result = Result(pipeline.load(doc), stages={"reference": _ok("reference", PlanResult),
                                                "replay": _ok("replay", SimulationResult)})
    md, html, _ = _texts(result)
    expected = ("not planned: the reference motion is given (stages.reference); replay reports the time the "
                "open loop spends beyond them")
    assert state_limits_in_the_optimum(result) == expected and expected in md
    assert "certificate of optimality" not in md and "certificate of optimality" not in html


def test_a_robot_without_state_limits_has_no_state_limits_sentence():
    result = Result(pipeline.load("exercise_06"), stages={"optimal": _ok("optimal", OptimalResult,
                                                                         summary=_optimal_summary("verified"))})
    md, html, summary = _texts(result)
    assert "state_limits_in_the_optimum" not in summary["robot_info"]
    assert state_limits_in_the_optimum(result) is None
    assert "limits: " not in md.split("## Answers")[0] and "enforced" not in html


# ---- the verdict ----------------------------------------------------------------------------
@pytest.mark.parametrize("kind, cell", [
    ("verified", f"verified: {PMP_TEXT}"),
    ("not_verified", f"NOT verified: {PMP_TEXT}"),
    ("not_checked", "not checked (config optimal.pmp_check is false)"),
    ("direct", "none: a direct-grid solution has no switching structure to check"),
])
def test_the_certificate_cell_says_what_was_checked(kind, cell):
    summary = _optimal_summary(kind)
    assert verdict_kind(summary) is VerdictKind(kind)
    assert certificate_line(summary) == cell
    result = Result(pipeline.load("exercise_06"), stages={"optimal": _ok("optimal", OptimalResult, summary=summary)})
    md, html, _ = _texts(result)
    assert f"| certificate of optimality | {cell} |" in md
    assert f"<tr><td>certificate of optimality</td><td>{cell.replace(chr(39), '&#39;')}</td></tr>" in html
    assert f"| verdict | fabricated verdict ({kind}) |" in md
    if kind in ("not_checked", "direct"):  # a check that did not run is never reported as failed
        assert "NOT verified" not in md
    assert ("| T refined |" in md) is (kind != "direct")
    assert ("| maximum principle |" in md) is (kind in ("verified", "not_verified"))


def test_a_state_limited_refined_answer_that_fails_its_certificate_is_not_verified():
    summary = _optimal_summary("not_checked", state_limits=True)  # refined, no PMP: KKT certificate failed
    summary["certificate"]["method"] = "KKT conditions (fabricated)"
    assert verdict_kind(summary) is VerdictKind.NOT_VERIFIED
    assert certificate_line(summary) == "NOT verified: KKT conditions (fabricated)"


def test_the_real_exercise_6_verdict_and_an_empty_local_optima_row():
    result = pipeline.run("exercise_06", stages=["optimal"])
    md, _, _ = _texts(result)
    assert "| verdict | bang-bang, maximum principle verified |" in md
    assert "| certificate of optimality | verified: Pontryagin's minimum principle" in md
    assert "| local optima found (structure: T) | " in md  # the multi-start found at least one
    bare = Result(result.problem, stages={"optimal": _ok("optimal", OptimalResult, summary=_optimal_summary("direct"))})
    assert "local optima found" not in _texts(bare)[0]  # none listed: no empty row


# ---- baselines, margins ---------------------------------------------------------------------
def test_baselines_appear_only_when_the_run_has_them():
    problem = pipeline.load("exercise_06")
    opt = _ok("optimal", OptimalResult, summary=_optimal_summary("verified"))
    table = (["method", "T [s]"], [["toppra_straight", 1.2]])
    with_bl = Result(problem, stages={"optimal": opt, "baselines": _ok("baselines", BaselinesResult,
                                                                       tables={"baselines": table})})
    md, html, _ = _texts(with_bl)
    assert "### baselines: ok" in md and "| toppra_straight | 1.2 |" in md and "<h3>baselines:" in html
    md, html, _ = _texts(Result(problem, stages={"optimal": opt}))
    assert "baselines" not in md and "baselines" not in html


@pytest.mark.parametrize("chosen, caption", [
    (["toppra", "ruckig"], "Free-path optimum against the path-constrained (TOPP-RA) and kinematic (ruckig) baselines"),
    (["toppra"], "Free-path optimum against the path-constrained (TOPP-RA) baseline:"),
    (["ruckig"], "Free-path optimum against the kinematic (ruckig) baseline:"),
])
def test_the_baselines_caption_names_the_baselines_the_problem_asked_for(chosen, caption):
    result = Result(_problem("exercise_06", baselines=chosen), stages={})
    text = figure_caption("baselines", result, "figure module's caption")
    assert text.startswith(caption)
    md, _ = render_text(result, summary_dict(result), {"baselines": (text, "<svg></svg>")})
    assert f"![{text}](baselines.svg)" in md


def test_the_torque_margin_row_follows_the_setting():
    result = pipeline.run(_problem("exercise_06", torque_margin=0.1, baselines=[], margin_tradeoff=None),
                          stages=["optimal"])
    md, html, _ = _texts(result)
    # hand arithmetic: (1 - 0.1) x 120 N m = 108 N m (one joint: a number, not a list)
    assert "| torque margin | 0.1: planned within (1 - 0.1) x the torque limits = 108; the controllers keep the " \
           "full limits |" in md
    assert "planned within (1 - 0.1) &times; the torque limits = 108;" in html
    plain = Result(result.problem, stages={"optimal": _ok("optimal", OptimalResult, summary=_optimal_summary("verified"))})
    md, html, _ = _texts(plain)
    assert "torque margin" not in md and "torque margin" not in html


def test_the_margin_trade_off_appears_only_when_the_track_stage_made_it():
    problem = pipeline.load("exercise_06")
    opt = _ok("optimal", OptimalResult, summary=_optimal_summary("verified"))
    name = "torque margin trade-off (plan re-solved per margin)"
    track = _ok("track", SimulationResult, tables={name: (["margin", "T [s]"], [[0.1, 1.1]])})
    md, html, _ = _texts(Result(problem, stages={"optimal": opt, "track": track}))
    assert f"*{name}*" in md and "| 0.1 | 1.1 |" in md and name in html
    md, html, _ = _texts(Result(problem, stages={"optimal": opt, "track": _ok("track", SimulationResult)}))
    assert "trade-off" not in md and "trade-off" not in html


# ---- figure captions, empty sections ----------------------------------------------------------
@pytest.mark.parametrize("ran, paths, torques, errors", [
    ((), "the time-optimal plan", "Joint torques of the plan, with the torque limits", None),
    (("replay",), "the time-optimal plan against the open-loop replay", "Joint torques of the plan, with the torque "
     "limits", "(open loop)"),
    (("replay", "track"), "the time-optimal plan against the open-loop replay and every controller on the plant",
     "Joint torques of the plan and of every controller, with the torque limits", "(open loop against closed loop)"),
    (("track",), "the time-optimal plan against every controller on the plant",
     "Joint torques of the plan and of every controller, with the torque limits", "(closed loop)"),
])
def test_captions_name_only_the_runs_that_were_made(ran, paths, torques, errors):
    stages = {"optimal": _ok("optimal", OptimalResult), **{s: _ok(s, SimulationResult) for s in ran}}
    result = Result(pipeline.load("exercise_06"), stages=stages)
    assert figure_caption("paths", result, "") == f"Joint positions (top) and velocities (bottom): {paths}"
    assert figure_caption("torques", result, "") == torques
    if errors:
        assert figure_caption("errors", result, "").endswith(errors)
    assert figure_caption("cartesian", result, "kept as given") == "kept as given"


def test_no_figures_and_no_assumptions_leave_no_empty_sections():
    doc = _doc("exercise_06")
    doc["assumptions"], doc["notes"] = [], []
    result = Result(pipeline.load(doc), stages={"optimal": _ok("optimal", OptimalResult,
                                                               summary=_optimal_summary("verified"))})
    md, html, _ = _texts(result)
    assert "## Figures" not in md and "<h2>Figures</h2>" not in html
    assert "## Assumptions" not in md and "<h2>Assumptions</h2>" not in html
    md, html, _ = _texts(Result(pipeline.load("exercise_06"), stages=result.stages))
    assert "## Assumptions" in md and "- Rest-to-rest: zero joint velocity at the start and at the goal." in md


# ---- the index of a results folder ----------------------------------------------------------
def test_the_index_describes_the_folder_it_lists(tmp_path):
    from pipeline.chapter.survey import METHODS
    from pipeline.report.render import render_index

    row = {"id": "my_arm", "title": "my arm", "status": "ok", "key_answers": ["T_star = 1"], "source": "",
           "group": "Exercises", "misprints": 0}
    render_index([row], tmp_path, {"methods": METHODS})
    md, html = (tmp_path / "index.md").read_text(), (tmp_path / "index.html").read_text()
    assert "1 problem, each run by `pipeline run` into this folder" in md
    for text in (md, html):
        assert "Examples" not in text and "Exercises" in text  # no empty group
        assert "every example and exercise" not in text and "problems/*.yaml" not in text
        assert "Example 391" not in text  # its survey table only beside example_391 itself
    render_index([row, {**row, "id": "example_391", "group": "Examples"}], tmp_path, {"methods": METHODS})
    md = (tmp_path / "index.md").read_text()
    assert "2 problems" in md and "## Examples" in md and "Robot control methods at a glance (Example 391)" in md
