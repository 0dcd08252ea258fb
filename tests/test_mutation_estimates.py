"""Issue 14, class 3: intermediate estimates a later step repairs.

The direct (grid) solution's switch instants are shown in the report beside the refined ones
("direct estimate, N=24" column of the switching table, summary["direct"]["switch_times_estimate"]).
The refinement repairs them, so a bug in the estimate would go unseen in the answers; here each
estimate must lie within one grid interval T_direct / N of the exact switch time.

References for the exact switch times (no pipeline code): exercise 6 tests/reference/one_link.py
(energy integral); exercise 7 the hand phase-plane closed form t1 = acos(11/16) (tests/test_problems.py);
exercise 8 tests/reference/planar_2r.py; exercise 9 tests/reference/planar_pr.py (scipy shooting).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest
import yaml

from tests.conftest import PROBLEMS


@lru_cache(maxsize=None)
def _exact(name: str) -> list[list[float]]:
    from tests.reference import one_link, planar_2r, planar_pr

    if name == "exercise_06":
        return [one_link.time_optimal()["switch_times"]]
    if name == "exercise_07":
        return [[math.acos(11 / 16)]]  # phase plane: circles about +-fmax/k meet at cos(w t1) = 11/16
    r = (planar_2r if name == "exercise_08" else planar_pr).time_optimal()
    return [r["switch_times_q1"], r["switch_times_q2"]]


@lru_cache(maxsize=None)
def _optimal(name: str):
    from pipeline.loading import load_problem
    from pipeline.runner import run_problem

    d = yaml.safe_load((PROBLEMS / f"{name}.yaml").read_text())
    d.pop("chapter", None)
    d["stages"] = {"optimal": {"cubic": False}}
    return run_problem(load_problem(d)).stages["optimal"]


NAMES = ["exercise_06", "exercise_07", "exercise_08", "exercise_09"]


@pytest.mark.parametrize("name", NAMES)
def test_direct_switch_estimate_within_one_grid_interval(name):
    # reference: the exact switch times of the module docstring; tolerance one grid interval T/N
    st = _optimal(name)
    d = st.summary["direct"]
    h = d["T"] / d["grid"]
    est, exact = d["switch_times_estimate"], _exact(name)
    assert [len(e) for e in est] == [len(x) for x in exact], (est, exact)
    for e_j, x_j in zip(est, exact):
        np.testing.assert_allclose(e_j, x_j, rtol=0, atol=h)
    # the refined answers, for contrast, are exact to 1e-8 (tests/test_problems.py)
    for i, x_j in enumerate(exact):
        key = "switch_times" if len(exact) == 1 else f"switch_times_q{i + 1}"
        np.testing.assert_allclose(st.answers[key], x_j, rtol=1e-8, atol=0)


@pytest.mark.parametrize("name", NAMES)
def test_report_table_shows_the_direct_estimate(name):
    # reference: the same exact switch times; the table's third column is the direct estimate
    # (within T/N of them, printed with 6 decimals), the second the refined one (10 decimals)
    st = _optimal(name)
    head, rows = st.tables["switching"]
    assert head[2].startswith("direct estimate, N=24")
    d = st.summary["direct"]
    h = d["T"] / d["grid"]
    for row, x_j in zip(rows, _exact(name)):
        direct = [float(v) for v in row[2].split(", ")]
        refined = [float(v) for v in row[1].split(", ")]
        np.testing.assert_allclose(direct, x_j, rtol=0, atol=h + 5e-7)
        np.testing.assert_allclose(refined, x_j, rtol=0, atol=1e-9)


def test_the_estimates_are_the_direct_ones_not_the_refined():
    # reference: on exercises 7-9 the direct T over-estimates T* by O(T/N) (0.05..0.2 %, against the
    # exact T* of the references), so its switch instants cannot all coincide with the exact ones; a
    # column that copied the refined times would agree to 1e-8 everywhere. (Exercise 6's symmetric
    # optimum is met by the grid to ~1e-8 and is left out here.)
    gaps = [abs(e - x) for n in NAMES[1:] for e_j, x_j in zip(_optimal(n).summary["direct"]["switch_times_estimate"],
                                                              _exact(n)) for e, x in zip(e_j, x_j)]
    assert max(gaps) > 1e-5
    T_exact = {"exercise_07": math.acos(11 / 16) + math.acos(7 / 8)}
    for n in NAMES[1:]:
        from tests.reference import planar_2r, planar_pr

        T = T_exact.get(n) or (planar_2r if n == "exercise_08" else planar_pr).time_optimal()["T_star"]
        assert _optimal(n).summary["direct"]["T"] > T * (1 + 1e-4)   # the grid solution is slower
