"""Shared fixtures: problems run once per session, in process, never writing into the tree."""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"
sys.path.insert(0, str(ROOT))  # makes tests.reference importable without installing it


@lru_cache(maxsize=None)
def run_cached(problem_id: str):
    """Load and run a shipped problem once (results are immutable StageResults)."""
    from pipeline.loading import load_problem
    from pipeline.runner import run_problem

    return run_problem(load_problem(PROBLEMS / f"{problem_id}.yaml"))


@pytest.fixture(scope="session")
def ex06():
    return run_cached("exercise_06")


# ---- running on several workers (pytest-xdist, `-n auto --dist loadgroup`, as .ci/run does) -------
#: files whose tests run whole shipped problems through ``run_cached``: a problem's tests share
#: one worker (``xdist_group``), so its run, cached per process, is done once; and they go first,
#: so the longest runs (the velocity-limited arms take minutes) do not start last and hold up the end
END_TO_END = ("test_problems.py", "test_results_fresh.py", "test_corpus_slice.py")


def pytest_collection_modifyitems(config, items):
    def rank(item) -> int:
        name = item.path.name
        return END_TO_END.index(name) if name in END_TO_END else len(END_TO_END)

    for item in items:
        pid = getattr(getattr(item, "callspec", None), "params", {}).get("problem_id")
        if pid is not None and item.path.name in END_TO_END:
            item.add_marker(pytest.mark.xdist_group(f"problem:{pid}"))
    items.sort(key=rank)  # stable: the order within a file is kept
