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
