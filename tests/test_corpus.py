"""The seeded task corpus (benchmarks/corpus.py): the same tasks from the same seed, every task a
valid problem, and the kinds of task issue 30 names are drawn (checked on the drawn numbers)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import pipeline

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import corpus  # noqa: E402

G = 9.81


@pytest.fixture(scope="module")
def tasks():
    return corpus.corpus(seed=0, per_class=12)


def test_the_seed_fixes_the_tasks_and_a_class_does_not_move_the_others(tasks):
    assert corpus.corpus(seed=0, per_class=12) == tasks
    assert corpus.corpus(seed=1, per_class=12) != tasks
    # one generator per class: more arm tasks leave the closed-form classes' tasks as they were
    with_arms = [t for t in corpus.corpus(seed=0, per_class=12, arm_tasks=1) if t["class"] not in corpus.ARMS]
    assert with_arms == tasks


def test_every_task_loads(tasks):
    for t in tasks:
        pipeline.load(t["doc"])  # raises InputError naming the key otherwise


def test_the_corpus_draws_small_moves_turns_tight_limits_and_moving_starts(tasks):
    moves, margins, moving = [], [], 0
    for t in tasks:
        task, robot = t["doc"]["task"], t["doc"]["robot"]
        moving += any(v != 0 for v in task["start"]["qd"])
        if t["class"] in ("pendulum", "inverted_pendulum"):
            m, l_ = robot["params"]["m"], robot["params"]["l"]
            moves.append(abs(np.degrees(task["goal"]["q"][0] - task["start"]["q"][0])))
            margins.append(robot["torque_limits"][0] / (m * G * l_))  # the largest holding torque m g l
    moves = np.array(moves)
    assert np.any((moves >= 0.5) & (moves <= 5.0))      # a few degrees
    assert np.any((moves > 360) & (moves < 720))        # beyond one full turn
    assert np.any(moves > 720)                          # beyond two
    assert np.any((np.array(margins) > 1.0) & (np.array(margins) <= 1.05))  # 0.2-5 % above holding
    assert moving > 0
