"""Issue 30, item 7: a fast slice of the task corpus in the test suite, with the issue's targets.

The slice (``corpus.slice_tasks``): about 30 tasks drawn by a seeded rule from the seed-0 corpus
(mostly closed-form classes, a few torque-only 3R chains), among the tasks whose independent rockit
reference is stored in benchmarks/corpus_references_seed0.json (computed by
``benchmarks/corpus.py references``, N = 100 and 200; T_ref = T_200, T_ref_error = |T_100 - T_200|).
The targets (issue 30, item 3, on this slice):
  (a) every task gets a feasible plan: within its limits on the plan's samples and at the goal;
  (b) a certified T is at most T_ref + T_ref_error (+ 1e-9 s for rounding);
  (c) an uncertified T is at most 1.005 T_ref.
The tasks run in-process, one test per task: 30 tasks, 87 s on the shared 2-core machine
(x86_64, load ~5; the slowest planar_2r-012, 23 s). A task that fails here is information for the
method, not a reason to change the slice or the targets.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import corpus  # noqa: E402

REFS = corpus.load_refs(corpus.refs_path(0))
TASKS = corpus.slice_tasks(corpus.corpus(seed=0, per_class=40, arm_tasks=25), REFS)
ATOL_T = 1e-9  # s: rounding only; the reference's own error is T_ref_error


def test_the_slice_is_the_seeded_rule_s_and_every_task_has_a_reference():
    assert 25 <= len(TASKS) <= sum(corpus.SLICE_QUOTA.values())
    assert len({t["id"] for t in TASKS}) == len(TASKS)
    for t in TASKS:
        ref = REFS[t["id"]]
        assert ref["T_ref"] > 0 and ref["T_ref_error"] >= 0 and "rockit" in ref["method"]
    closed = sum(t["class"] not in corpus.ARMS for t in TASKS)
    assert closed >= 0.8 * len(TASKS)  # mostly closed-form


@pytest.mark.parametrize("task", TASKS, ids=[t["id"] for t in TASKS])
def test_the_issue_s_targets_on_the_slice(task):
    ref = REFS[task["id"]]
    row = corpus.measure(task)
    assert row["feasible_plan"], f"(a) no feasible plan: status {row['status']}: {row['message'][:200]} " \
                                 f"(within limits {row.get('within_limits')}, goal miss {row.get('goal_miss')})"
    if row["certified"]:
        assert row["T"] <= ref["T_ref"] + ref["T_ref_error"] + ATOL_T, \
            f"(b) certified T {row['T']:.9f} > T_ref {ref['T_ref']:.9f} + {ref['T_ref_error']:.1e}"
    else:
        assert row["T"] <= 1.005 * ref["T_ref"], \
            f"(c) uncertified T {row['T']:.9f} > 1.005 T_ref = {1.005 * ref['T_ref']:.9f}: {row['message'][:200]}"
