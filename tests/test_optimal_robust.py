"""Any feasible task gets a trustworthy plan (issue 30, targets 3a-3c): the last-resort collocation
start, pumping sign patterns near the holding torque, the refinement's feasible warm start, the
trust test of a refined T, and the distance estimate of an unverified T.

References are closed forms or the stored rockit solves of benchmarks/corpus_references_seed0.json
(rockit MultipleShooting RK4 M=2, IPOPT, N = 100 and N = 200, written apart from the pipeline);
each task's problem document is the seed-0 corpus draw (benchmarks/corpus.py), copied here.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import pipeline
from pipeline.optimal.bangbang import feasible_start
from pipeline.optimal.direct import PUMP_MARGIN, near_holding
from pipeline.optimal.records import StartRow
from pipeline.optimal.solve import LINE, LINE_FINE, WANDER, TimeOptimal, gap_estimate
from pipeline.optimal.structure import MotionTask, Refined, Structure, rk6_steps

G0 = 9.81


def _doc(model, params, limits, q0, qf):
    n = len(q0)
    return {"title": "robust", "source": "tests/test_optimal_robust.py", "robot": {"model": model, "params": params, "torque_limits": limits},
            "task": {"start": {"q": q0, "qd": [0.0] * n}, "goal": {"q": qf, "qd": [0.0] * n}},
            "stages": {"optimal": {}}}


def _optimal(doc):
    p = pipeline.load(doc)
    return p, pipeline.run(p, stages=["optimal"]).stages["optimal"]


def _feasible(p, st):
    """The plan ends at the goal and holds every torque limit (its own samples)."""
    traj = st.plan.trajectory
    q, qd = traj.final()
    assert np.max(np.abs(np.concatenate([q, qd]) - p.xf)) < 1e-6
    assert np.all(np.max(np.abs(traj.Q), axis=0) <= p.limits * (1 + 1e-6))


# ---- 3b: pumping near the holding torque ------------------------------------------------------------

def test_near_holding_by_the_largest_holding_torque_on_the_cubic():
    # inverted pendulum 0 -> pi/2: |G| = m g l sin(q) peaks at m g l on the way (closed form)
    m, l_ = 1.0, 0.5
    hold = m * G0 * l_
    for lim, expect in ((0.99 * PUMP_MARGIN * hold, [0]), (1.01 * PUMP_MARGIN * hold, [])):
        p = pipeline.load(_doc("inverted_pendulum", {"m": m, "l": l_}, [lim], [0.0], [np.pi / 2]))
        assert near_holding(p.robot, p.x0, p.xf, p.limits, 24) == expect


def test_pumping_start_finds_the_three_switch_optimum():
    # seed-0 corpus task pendulum-005: limit 1.03 x m g l, a turn of 368 degrees. rockit N = 200:
    # T = 2.6038566606 (three switches); rockit N = 100 stopped in the one-switch basin, 2.8487815,
    # the optimum the multi-start certified before it tried pumping patterns (2.8486760)
    p, st = _optimal(_doc("pendulum", {"m": 1.5159, "l": 1.2556}, [19.3117], [-0.846212], [-7.271952]))
    assert st.status == "ok" and st.plan.verdict.verified
    assert st.summary["pattern"] in ("+-+", "-+-")
    # RK4 on 200 intervals: its T carries a grid error of ~1e-5 relative
    assert st.answers["T_star"] == pytest.approx(2.6038566605890923, rel=1e-4)
    assert st.answers["T_star"] < 2.84878150307866 * (1 - 0.05)


# ---- 3a: no start converges -> collocation from scratch -----------------------------------------------

def test_last_resort_collocation_gives_a_feasible_plan_for_two_turns():
    # seed-0 corpus task planar_2r-006: shoulder turned twice, every shooting start hit 300 iterations
    # (the stage failed). rockit: N = 100 -> 3.9731 s, N = 200 -> 2.0477 s (distinct local optima)
    p, st = _optimal(_doc("planar_2r", {"m1": 0.5273, "m2": 1.4689, "l1": 1.3278, "l2": 0.5115}, [34.975, 22.1677],
                          [-0.155014, 1.050649], [-13.340373, -5.623485]))
    assert st.status == "warning"
    _feasible(p, st)
    rows = st.summary["multistart"]
    # a start converged: the collocation of the last resort, or the straight-line start, which a move
    # beyond one turn solves on the finer grid (TimeOptimal.line_start) and which converges here
    assert any((r["guess"].startswith("collocation") or r["guess"] in (LINE, LINE_FINE)) and r["status"] == "Solve_Succeeded"
               for r in rows)
    # the finer grid's direct T lies within the band of rockit's two local optima
    assert 2.047713705260988 - 1.9253575422449454 <= st.summary["direct"]["T"] <= 3.9730712475059335
    # an unverified T carries its distance estimate, which covers the distance to rockit's N = 200 T
    assert st.summary["T_gap_estimate"] >= st.answers["T_star"] - 2.047713705260988
    assert "T minus the least T" in st.summary["T_gap_estimate_method"]


# ---- 3c: the refinement's start and trust --------------------------------------------------------------

def test_feasible_start_lands_on_the_closed_form_durations():
    # double integrator (m = 1, no spring, no damper), 0 -> 1 at rest, |u| <= 1: +1 then -1 for
    # sqrt(d / u) = 1 s each (closed form), the only feasible durations of the two-phase structure
    p = pipeline.load(_doc("mass_spring_damper", {"m": 1.0, "c": 0.0, "k": 0.0}, [1.0], [0.0], [1.0]))
    task = MotionTask.of(p.x0, p.xf, p.limits, np.ones(2))
    guess = Structure(np.array([[1], [-1]]), np.array([1.3, 0.8]), True)
    tau = feasible_start(p.robot, task, guess, rk6_steps(guess.durations, 64, 2.5e-3))
    np.testing.assert_allclose(tau, [1.0, 1.0], rtol=0, atol=1e-9)
    # three phases (+ - +): under-determined, any answer must meet the end conditions; by hand, constant
    # accelerations a_j over tau_j give v = sum a_j tau_j, q = sum (v_j tau_j + a_j tau_j^2 / 2)
    guess3 = Structure(np.array([[1], [-1], [1]]), np.array([1.2, 0.9, 0.1]), True)
    tau3 = feasible_start(p.robot, task, guess3, rk6_steps(guess3.durations, 64, 2.5e-3))
    q = v = 0.0
    for a, t in zip((1.0, -1.0, 1.0), tau3):
        q, v = q + v * t + a * t * t / 2, v + a * t
    assert np.all(tau3 >= 0) and abs(q - 1.0) < 1e-9 and abs(v) < 1e-9


def _refined(T):
    return Refined(Structure(np.array([[1], [-1]]), np.array([T / 2, T / 2]), True), T, 1e-14, 9, "Solve_Succeeded",
                   0.0, True)


def test_a_refined_T_far_above_its_direct_T_is_not_trusted():
    # the direct grid over-estimates a structure's optimum: a refined T WANDER above it is another solution
    s = object.__new__(TimeOptimal)
    far = s.trusted(_refined(1.0 * (1 + 2 * WANDER)), 1.0)
    assert not far.success and "above the direct" in far.status
    near = _refined(1.0 * (1 + WANDER / 2))
    assert s.trusted(near, 1.0) is near


def test_planar_2r_refined_from_the_finer_grid_within_rockits_error():
    # seed-0 corpus task planar_2r-007: the 24-interval T was 8 % above rockit's and the 120-interval
    # quasi-Newton solve stopped at 300 iterations (a warning, T 8.4 % above); rockit N = 200:
    # T = 0.84879917, |T_100 - T_200| = 4.5e-4
    p, st = _optimal(_doc("planar_2r", {"m1": 1.0943, "m2": 1.272, "l1": 0.7271, "l2": 1.6986}, [131.9799, 38.4713],
                          [-0.431472, 1.504952], [-2.303216, 4.66931]))
    _feasible(p, st)
    assert abs(st.answers["T_star"] - 0.8487991705141955) <= 0.0004505430143817435


def test_uncertified_plan_within_half_a_percent_and_covered_by_its_estimate():
    # seed-0 corpus task planar_2r-002: the sign-pattern starts found a basin 0.24 % above rockit's;
    # rockit N = 200: T = 1.0668588306, |T_100 - T_200| = 4.3e-5
    p, st = _optimal(_doc("planar_2r", {"m1": 1.3701, "m2": 1.3697, "l1": 1.8104, "l2": 1.7298}, [153.3486, 108.7923],
                          [-2.40044, -0.483043], [4.629821, 0.389815]))
    _feasible(p, st)
    T, T_ref, err = st.answers["T_star"], 1.0668588305996094, 4.300225285636117e-05
    assert T <= T_ref * 1.005
    if not st.plan.verdict.verified:
        assert st.summary["T_gap_estimate"] + err >= T - T_ref


# ---- the distance estimate, by hand -------------------------------------------------------------------

def _start(T_direct, T_ref=None):
    rf = None if T_ref is None else SimpleNamespace(T=T_ref, success=True)
    return StartRow("g", "Solve_Succeeded", T_direct=T_direct, direct=SimpleNamespace(success=True, T=T_direct),
                    refined=rf)


def test_gap_estimate_by_hand():
    starts = [_start(1.00, 0.99), _start(1.02), StartRow("x", "Maximum_Iterations_Exceeded")]
    # refined plan T 0.99, nothing shorter found; grids: best coarse 1.00 vs finer 0.995 -> 0.005
    g = gap_estimate(0.99, starts, _refined(0.99), 0.995)
    assert g.value == pytest.approx(0.005, abs=1e-15) and "coarse vs finer grid" in g.method
    # a re-timed plan of T 1.2 with a finer-grid solution at 0.98: 1.2 - 0.98 + |1.00 - 0.98| = 0.24
    assert gap_estimate(1.2, starts, None, 0.98).value == pytest.approx(0.24, abs=1e-15)
    # no finer grid: the coarse grid against the refined T, 1.00 - 0.99
    g = gap_estimate(0.99, starts, _refined(0.99), None)
    assert g.value == pytest.approx(0.01, abs=1e-15) and "coarse grid vs refined" in g.method


def test_runner_up_finer_keeps_the_shorter_finer_solution():
    # the finer grid solved from the best start and from the best start of another pattern: by hand,
    # coarse 1.74 -> finer 1.88 and coarse 1.88 -> finer 1.77; the second is kept, and the gap estimate's
    # finer T is the least of the two
    s = object.__new__(TimeOptimal)
    s.n = 2
    rows = [SimpleNamespace(pattern=p, guess=g, structure=g, direct=SimpleNamespace(T=T))
            for p, g, T in (("+-+/+-", "pump", 1.74), ("+-/+-", "G/G", 1.88), ("+-+/+-", "same", 1.80))]
    finer = {1.74: 1.88, 1.88: 1.77}
    s.finer_direct = lambda coarse: SimpleNamespace(T=finer[coarse.T], U=np.zeros((120, 2)))
    notes: list[str] = []
    structure, coarse, direct = s.runner_up_finer(rows, rows[0], s.finer_direct(rows[0].direct), notes)
    assert structure == "G/G" and coarse.T == 1.88 and direct.T == 1.77 and s.finer_T == 1.77
    assert notes and "from the start G/G" in notes[0]
    # the other way round the best start's finer solution stays
    finer[1.88] = 1.90
    notes = []
    structure, coarse, direct = s.runner_up_finer(rows, rows[0], s.finer_direct(rows[0].direct), notes)
    assert structure == "pump" and direct.T == 1.88 and s.finer_T == 1.88 and not notes
