"""The public Python API as the README shows it, and its typed results."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

import pipeline
from pipeline.sim.verdict import VerdictKind

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def test_readme_example_runs_as_written(tmp_path, monkeypatch, capsys):
    (code,) = re.findall(r"## From Python\n\n```python\n(.*?)```", README, re.S)
    monkeypatch.chdir(tmp_path)  # it writes results/ where it runs
    exec(compile(code, "README.md", "exec"), {})  # noqa: S102 - our own README, not a problem file
    out = capsys.readouterr().out.splitlines()
    from tests.reference import planar_2r

    # exercise 8's T* from the independent scipy shooting solution (tests/reference/planar_2r.py)
    assert float(out[0]) == pytest.approx(planar_2r.time_optimal()["T_star"], rel=1e-10, abs=0)
    assert (tmp_path / "results" / "exercise_08" / "summary.json").is_file()


def test_plan_is_typed_and_consistent():
    result = pipeline.run("exercise_06", stages=["optimal"])
    assert list(result.stages) == ["optimal"]
    plan = result.plan
    assert isinstance(plan, pipeline.Plan)
    n = len(plan.t)
    assert plan.q.shape == plan.qd.shape == plan.qdd.shape == plan.tau.shape == (n, 1)
    assert plan.T == pytest.approx(result.answers["T_star"], rel=0, abs=1e-15)
    assert plan.switch_times == (tuple(result.answers["switch_times"]),)
    assert plan.verdict.kind is VerdictKind.VERIFIED and str(plan.verdict) == "bang-bang, maximum principle verified"
    # bang-bang: the torque is on a limit everywhere (exercise 6: |Q| = 120 N m)
    np.testing.assert_allclose(np.abs(plan.tau), 120.0, rtol=1e-12)


def test_load_from_a_dict_and_unknown_names():
    import yaml

    from pipeline.spec.resources import shipped_problem

    doc = yaml.safe_load(shipped_problem("exercise_07").read_text())
    problem = pipeline.load(doc)
    assert problem.id == "problem" and problem.robot.nq == 1
    with pytest.raises(pipeline.InputError, match="did you mean 'exercise_07'"):
        pipeline.load("exercise_7")
    with pytest.raises(pipeline.InputError, match="unknown stage"):
        pipeline.run(problem, stages=["optimal", "replayy"])


def test_readme_speed_block_is_the_benchmarks_own():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import readme

    assert readme.block(README) == readme.headlines((ROOT / "results" / "benchmarks.md").read_text()), \
        "run `python benchmarks/readme.py`"


def test_readme_corpus_block_is_the_corpus_own():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import readme

    assert readme.block(README, readme.CORPUS) == readme.corpus_headlines((ROOT / "results" / "corpus.md").read_text()), \
        "run `python benchmarks/readme.py`"


def test_no_import_cycles_and_imports_run_downward():
    """Each layer imports only layers below it (README, Layout)."""
    import ast

    rank = {"spec": 0, "util": 0, "data": 0, "robots": 1, "control": 2, "sim": 2, "analysis": 2, "chapter": 2,
            "optimal": 3, "stages": 4, "loading": 4, "runner": 5, "report": 6, "sweep": 6, "cli": 7, "__init__": 8,
            "__main__": 8}
    bad = []
    for f in (ROOT / "pipeline").rglob("*.py"):
        rel = f.relative_to(ROOT / "pipeline").parts
        me = rel[0].removesuffix(".py")
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("pipeline."):
                other = node.module.split(".")[1]
                if other != me and rank[other] > rank[me] and not (me == "sim" and other == "control"):
                    bad.append(f"{'/'.join(rel)} imports {node.module}")
    assert bad == []


def test_no_stage_imports_another_stage():
    """Wiring lives in the runner only: a stage module may use the result and input types, nothing else of stages/."""
    import ast

    bad = []
    for f in (ROOT / "pipeline" / "stages").glob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("pipeline.stages.") \
                    and node.module not in ("pipeline.stages.result", "pipeline.stages.inputs"):
                bad.append(f"{f.name} imports {node.module}")
    assert bad == [] or bad == ["track.py imports pipeline.optimal.margins"], bad
