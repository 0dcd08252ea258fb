"""Interior (singular or slack) arcs, detected and named (issue 30 item 4): the records of
optimal.bangbang.detect on hand-written torque sequences, the optimal stage on two decoupled
rotors (tests/test_collocation_plan.py ROTORS: the yaw joint decides T, the roll joint is free the
whole time) and on exercise 8, whose optimum is bang-bang (no arc)."""

from __future__ import annotations

import numpy as np
import pytest

import pipeline
from pipeline.optimal.bangbang import detect
from pipeline.optimal.direct import DirectSolution
from pipeline.optimal.structure import InteriorArc
from tests.conftest import PROBLEMS
from tests.test_collocation_plan import ROTORS


def _direct(u, T: float = 1.0) -> DirectSolution:
    u = np.asarray(u, float).reshape(len(u), -1)
    N = len(u)
    return DirectSolution(T, np.linspace(0, T, N + 1), np.zeros((N + 1, 2 * u.shape[1])), u, 10, "ok", 0.0, True)


def test_detect_names_each_interior_arc_with_its_interval():
    # joint 1 (by hand, N = 10, T = 2, h = 0.2): bang on intervals 0-1, interior on 2-5 (4 intervals,
    # > max_transition = 2, and not monotone into the opposite bang), bang after: the arc [0.4, 1.2] s.
    # joint 2 never reaches its limit (|u| = 0.5): one arc over the whole motion [0, 2] s
    u1 = [1, 1, 0.3, 0.2, 0.3, 0.0, -1, -1, -1, -1]
    u2 = [0.5] * 10
    st = detect(_direct(np.c_[u1, u2], T=2.0), [1.0, 1.0], sat_tol=1e-3, max_transition=2, names=["sh", "el"])
    assert not st.bang_bang
    assert [(a.index, a.joint) for a in st.arcs] == [(1, "el"), (0, "sh")]  # in time order
    el, sh = st.arcs
    assert (sh.t0, sh.t1, sh.T) == pytest.approx((0.4, 1.2, 2.0), rel=0, abs=1e-12)
    assert (el.t0, el.t1) == pytest.approx((0.0, 2.0), rel=0, abs=1e-12)
    assert sh.fraction == pytest.approx(0.4, rel=0, abs=1e-12) and el.fraction == pytest.approx(1.0, rel=0, abs=1e-12)
    assert sh.sentence() == "joint sh interior on [0.4, 1.2] s (40 % of T): singular or slack arc"


def test_detect_a_switch_or_a_pulse_is_no_arc():
    # a short interior run between opposite bangs is a switch, one inside a bang a pulse (hand):
    # bang-bang, no arc; default names q1, q2, ...
    st = detect(_direct([1, 1, 0.6, 1, 1, 0.0, -1, -1, -1, -1]), [1.0], sat_tol=1e-3, max_transition=2)
    assert st.bang_bang and st.arcs == ()
    st = detect(_direct([0.5] * 4), [1.0], sat_tol=1e-3, max_transition=2)
    assert st.arcs == (InteriorArc(0, "q1", 0.0, 1.0, 1.0),)


@pytest.fixture(scope="module")
def rotors():
    return pipeline.run(pipeline.load(ROTORS), stages=["optimal"]).stages["optimal"]


def test_rotors_the_free_roll_joint_is_one_arc_over_the_whole_motion(rotors):
    # closed form (ROTORS' comment): the yaw joint's bang-bang decides T* = 2 sqrt(d I / Qmax); the
    # roll joint needs at most 12 I d / T^2 = 0.0013 N m of its 10 N m, so it is never at its limit:
    # one arc over essentially the whole motion, and the yaw joint none
    T_star = 2 * np.sqrt(1.0 * 2.36 / 10)
    arcs = rotors.summary["interior_arcs"]
    assert [a["joint"] for a in arcs] == ["q2"] and arcs[0]["index"] == 1
    assert arcs[0]["t_start"] == pytest.approx(0.0, abs=1e-12)
    assert arcs[0]["t_end"] == pytest.approx(T_star, rel=1e-4)
    assert arcs[0]["fraction_of_T"] >= 0.95
    assert "joint q2 interior on [0, 0.9716] s (100 % of T)" in rotors.message


def test_bang_bang_optimum_has_no_interior_arc():
    # exercise 8's optimum is bang-bang (refined and certified by the maximum principle: test_solve)
    opt = pipeline.run(pipeline.load(PROBLEMS / "exercise_08.yaml"), stages=["optimal"]).stages["optimal"]
    assert opt.summary["bang_bang"] and opt.summary["interior_arcs"] == []
    assert "interior on" not in opt.message
