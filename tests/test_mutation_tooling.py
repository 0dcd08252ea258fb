"""tools/mutation/report.py on a tiny fabricated mutmut result: counts, reasons and the score formula.

The expected numbers are counted by hand from the six fabricated mutants below.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("mutation_report", ROOT / "tools" / "mutation" / "report.py")
report = importlib.util.module_from_spec(_spec)
sys.modules["mutation_report"] = report  # dataclasses look their module up there
_spec.loader.exec_module(report)

SOURCE = """\
def clip(a, b):
    if a <= b:  # mutmut: equivalent(<= -> <): a == b returns b either way
        return b
    return a + 1e-9 * b
"""
# (exit code, span in SOURCE [line, col, end line, end col), replacement text)
MUTANTS = [
    (1, [4, 11, 4, 12], "-"),        # killed
    (36, [3, 15, 3, 16], "None"),    # timed out
    (0, [2, 7, 2, 13], "a < b"),     # survived, excused by the comment on line 2: equivalent
    (0, [4, 15, 4, 19], "1.000000001e-9"),  # survived, excused by reasons.toml: unobservable
    (33, [4, 13, 4, 14], "a - 1"),   # no tests: survived although reasons.toml has a reason
    (0, [2, 7, 2, 8], "None"),       # survived, no reason (the comment names another mutation)
]
REASONS = """\
[[mutant]]
module = "pipeline.toy"
function = "clip"
before = "1e-9"
after = "1.000000001e-9"
kind = "unobservable"
why = "a 1e-9 relative nudge of the bound"

[[mutant]]
module = "pipeline.toy"
function = "clip"
before = "a"
after = "a - 1"
kind = "equivalent"
why = "recorded, but the mutant had no test"

[[mutant]]
module = "pipeline.gone"
function = "f"
before = "1"
after = "2"
kind = "equivalent"
why = "a module no longer measured"
"""


def _mutate(lines: list[str], span: list[int], new: str) -> list[str]:
    l0, c0, _, c1 = span
    out = list(lines)
    out[l0 - 1] = out[l0 - 1][:c0] + new + out[l0 - 1][c1:]
    return out


def _fabricate(root: Path) -> None:
    """A project with pipeline/toy.py and mutmut's files for it, as mutmut 3 lays them out."""
    (root / "pipeline").mkdir()
    (root / "pipeline" / "toy.py").write_text(SOURCE)
    (root / "pyproject.toml").write_text('[tool.mutmut]\nonly_mutate = ["pipeline/toy.py"]\n')
    lines = SOURCE.splitlines()
    funcs, spans, meta = [], {}, {"exit_code_by_key": {}, "durations_by_key": {}, "source_span_by_key": {}}
    for i, (code, span, new) in enumerate([(None, None, None), *MUTANTS]):
        name = "x_clip__mutmut_orig" if i == 0 else f"x_clip__mutmut_{i}"
        body = lines if span is None else _mutate(lines, span, new)
        start = sum(len(f) for f in funcs) + 1
        funcs.append([body[0].replace("def clip", f"def {name}"), *body[1:]])
        spans[name] = [start, start + len(body) - 1]
        if i:
            key = f"pipeline.toy.{name}"
            meta["exit_code_by_key"][key] = code
            meta["durations_by_key"][key] = 0.5
            meta["source_span_by_key"][key] = span
    out = root / "mutants" / "pipeline"
    out.mkdir(parents=True)
    (out / "toy.py").write_text("\n".join(line for f in funcs for line in f) + "\n")
    (out / "toy.py.spans").write_text(json.dumps({"version": 1, "spans": spans}))
    (out / "toy.py.meta").write_text(json.dumps(meta))
    (root / "reasons.toml").write_text(REASONS)


def test_report_counts_reasons_and_score_by_hand(tmp_path):
    _fabricate(tmp_path)
    text, (t,) = report.build(tmp_path, tmp_path / "mutants", tmp_path / "reasons.toml", "test machine")
    # by hand: 6 mutants; killed #1, timed out #2; #3 equivalent (comment), #4 unobservable
    # (reasons.toml); #5 (no tests) and #6 (no reason) survived
    assert (t.mutants, t.killed, t.timed_out, t.survived, t.equivalent, t.unobservable) == (6, 1, 1, 2, 1, 1)
    # score = (killed + timed out) / (mutants - equivalent - unobservable) = 2 / 4
    assert t.score == pytest.approx(0.5, abs=1e-15)
    assert t.excused_share == pytest.approx(2 / 6, abs=1e-15)
    assert t.seconds == pytest.approx(3.0, abs=1e-12)  # 6 x 0.5 s
    assert "| pipeline/toy.py | 6 | 1 | 1 | 2 | 1 | 1 | 50.0 % |\n" in text  # no wall-time column
    assert "3 |" not in text  # the 3.0 s of test time stays out of the committed report
    assert "a 1e-9 relative nudge of the bound" in text and "a == b returns b either way" in text
    assert "(no tests)" in text
    assert "pipeline.gone" in text  # a reason matching no measured mutant is listed as stale


def test_report_recovers_the_mutation_text():
    # the replacement is read from the mutant's function, the original text from the source span
    assert report.replacement("a <= b", "a < b") == ("=", "")
    assert report.function_name("pipeline.m.x_clip__mutmut_3") == "clip"
    assert report.function_name("pipeline.m.xǁRobotǁdynamics__mutmut_12") == "Robot.dynamics"


def test_inline_reasons_alternatives_several_per_line_and_the_line_above():
    source = (
        "x = 1\n"
        "# mutmut: unobservable(1e-9 -> 2e-9): a tolerance\n"
        "y = a > 1e-9  # mutmut: equivalent(> -> >= | a -> None): tie; mutmut: equivalent: all else\n"
        "z = 2  # a plain comment\n"
    )
    found = report.inline_reasons(source)
    assert sorted(found) == [3]  # the comment-only line 2 applies to line 3
    assert found[3] == [("unobservable", "1e-9 -> 2e-9", "a tolerance"),
                        ("equivalent", "> -> >= | a -> None", "tie"), ("equivalent", None, "all else")]
    m = report.Mutant("k", "pipeline.toy", "f", 0, 3, "a > 1e-9", "a >= 1e-9")
    reasons, _ = report.find_reasons([m], source, [])
    assert reasons["k"].why == "tie"  # the first clause whose change matches
