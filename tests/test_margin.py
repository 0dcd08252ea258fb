"""Planning with a torque margin (stages.optimal.torque_margin, margin_tradeoff).

References: the closed form of the rest-to-rest time-optimal double integrator, T = 2 sqrt(d / u)
(accelerate at +u for T/2, brake at -u: d = u (T/2)^2), so with the limit (1 - m) u the time is
T(m) = 2 sqrt(d / ((1 - m) u)) = T(0) / sqrt(1 - m); and the committed answers of exercise 8
(checked against tests/reference in test_problems.py) for margin 0. Which solver re-plans a
margin (state-limited or torque-limited) is checked with recording stand-ins for both.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

import pipeline
from pipeline.optimal import margins
from pipeline.sim.verdict import Verdict, VerdictKind
from tests.conftest import PROBLEMS, run_cached

D, U = 0.5, 2.0  # distance (m) and force limit (N) of the double integrator


def _double_integrator(optimal: dict) -> dict:
    return {"title": "double integrator, time optimal", "source": "test",
            "robot": {"model": "mass_spring_damper", "params": {"m": 1, "c": 0, "k": 0}, "torque_limits": [U]},
            "task": {"start": {"q": [0.0], "qd": [0.0]}, "goal": {"q": [D], "qd": [0.0]}},
            "stages": {"optimal": {"cubic": False, **optimal},
                       "track": {"plant": "nominal", "controllers": [{"name": "ctc", "law": "ctc", "omega": 20,
                                                                      "xi": 1, "saturate": True}]}}}


def test_margin_zero_reproduces_the_answers():
    d = yaml.safe_load((PROBLEMS / "exercise_08.yaml").read_text())
    d["stages"]["optimal"]["torque_margin"] = 0.0
    d["stages"]["optimal"]["baselines"] = []
    got = pipeline.run(pipeline.load(d), stages=["optimal", "replay", "track"]).answers
    ref = run_cached("exercise_08").answers
    for k in ("T_star", "switch_times_q1", "switch_times_q2", "ctc_final_error_q", "qp_final_error_q"):
        # the same computation with limits * 1 skipped: identical to the last bit
        np.testing.assert_array_equal(np.asarray(got[k]), np.asarray(ref[k]), err_msg=k)


def test_time_scales_like_one_over_sqrt_of_one_minus_margin():
    m = 0.19
    r = pipeline.run(pipeline.load(_double_integrator({"torque_margin": m})), stages=["optimal"])
    # closed form T = 2 sqrt(d / ((1 - m) u)); the refined bang-bang solve is exact to ~1e-10
    np.testing.assert_allclose(r.answers["T_star"], 2 * math.sqrt(D / ((1 - m) * U)), rtol=1e-8, atol=0)
    np.testing.assert_allclose(r.answers["switch_times"], [math.sqrt(D / ((1 - m) * U))], rtol=1e-8, atol=0)


def test_tradeoff_table_per_margin():
    margins = [0.0, 0.1, 0.3]
    r = pipeline.run(pipeline.load(_double_integrator({"margin_tradeoff": {"margins": margins, "controller": "ctc"}})))
    rows = r.stages["track"].summary["margin_tradeoff"]["rows"]
    assert [row["margin"] for row in rows] == margins
    for row, m in zip(rows, margins):
        # closed form T(m) = 2 sqrt(d / ((1 - m) u))
        np.testing.assert_allclose(row["T"], 2 * math.sqrt(D / ((1 - m) * U)), rtol=1e-8, atol=0)
        # CTC with the exact model on the nominal plant tracks exactly (e = 0, hand: (15.36) from e(0) = 0),
        # so it applies the plan's bang-bang force (1 - m) u: errors ~ integrator tolerance
        np.testing.assert_allclose(row["final_error_q"], 0.0, rtol=0, atol=1e-8)
        np.testing.assert_allclose(row["peak_torque"], (1 - m) * U, rtol=1e-7, atol=0)


def test_shipped_tradeoff_margin_zero_row_is_the_main_run():
    # exercise 6 ships margin_tradeoff (controller ctc_saturated): its margin-0 row is the stage's
    # plan (full limits) tracked with the same law, so it must reproduce the answers
    # T_star and ctc_saturated_final_error_q (checked against the closed form in test_problems.py);
    # the same computation path: 1e-12
    r = run_cached("exercise_06")
    tr = r.stages["track"].summary["margin_tradeoff"]
    assert tr["controller"] == "ctc_saturated" and [row["margin"] for row in tr["rows"]] == [0, 0.02, 0.05, 0.1, 0.2]
    row0 = tr["rows"][0]
    np.testing.assert_allclose(row0["T"], r.answers["T_star"], rtol=1e-12, atol=0)
    np.testing.assert_allclose(row0["final_error_q"], r.answers["ctc_saturated_final_error_q"], rtol=1e-9, atol=1e-12)
    Ts = [row["T"] for row in tr["rows"]]
    assert all(a < b for a, b in zip(Ts, Ts[1:]))  # less torque, longer plan


def test_tradeoff_margin_zero_is_re_solved_when_the_stage_plans_with_a_margin():
    # the stage plans with (1 - 0.19) u; the trade-off's margin-0 row must still be the full-limit
    # optimum (closed form T = 2 sqrt(d / u)), not the stage's plan, and its 0.1 row T(0.1)
    r = pipeline.run(pipeline.load(_double_integrator(
        {"torque_margin": 0.19, "margin_tradeoff": {"margins": [0.0, 0.1], "controller": "ctc"}})))
    rows = r.stages["track"].summary["margin_tradeoff"]["rows"]
    np.testing.assert_allclose(r.answers["T_star"], 2 * math.sqrt(D / (0.81 * U)), rtol=1e-8, atol=0)
    np.testing.assert_allclose([row["T"] for row in rows], [2 * math.sqrt(D / U), 2 * math.sqrt(D / (0.9 * U))],
                               rtol=1e-8, atol=0)


def test_tradeoff_continuation_matches_the_full_multi_start():
    # second method: each margin's plan re-solved from scratch by the optimal stage's multi-start
    # (margins._plan); the continuation must land on the same optimum (both refine the same
    # switching structure to ~1e-13, so T agrees to rounding) and say how it was solved
    from pipeline.optimal import margins

    r = run_cached("exercise_08")
    p = pipeline.load("exercise_08")
    rows = r.stages["track"].summary["margin_tradeoff"]["rows"]
    assert [row["solved_by"] for row in rows] == ["the optimal stage's plan"] + ["continuation"] * 4
    for row in rows[1:]:
        full = margins._plan(p, p.config, p.limits * (1 - row["margin"]))
        np.testing.assert_allclose(row["T"], full.T, rtol=1e-12, atol=0, err_msg=f"margin {row['margin']}")


def test_continuation_declines_what_it_cannot_verify():
    # a wrong structure (one sign for the whole motion: it cannot reach the goal at rest) is
    # refused, so the caller solves in full; a plan without switches is not continued at all
    from pipeline.optimal import margins
    from pipeline.optimal.solve import TimeOptimal
    from pipeline.optimal.structure import Structure

    p = pipeline.load(_double_integrator({}))
    to = TimeOptimal(p.robot, p.limits, p.x0, p.xf, p.config.optimal, p.config.simulate, cubic=False)
    assert to.continued(Structure(np.array([[1.0]]), np.array([1.0]), True)) is None
    good = to.continued(Structure(np.array([[1.0], [-1.0]]), np.array([0.4, 0.4]), True))
    # closed form T = 2 sqrt(d / u), switch at T / 2
    np.testing.assert_allclose(good.candidate.T, 2 * math.sqrt(D / U), rtol=1e-10, atol=0)
    np.testing.assert_allclose(good.candidate.switches, [[math.sqrt(D / U)]], rtol=1e-10, atol=0)
    plan = pipeline.run(p, stages=["optimal"]).plan
    given = dataclasses.replace(plan, switch_times=((),))
    assert margins._continued(p, p.config, p.limits * 0.9, given, 1.0, 0.9) is None
    unverified = dataclasses.replace(plan, verdict=Verdict(VerdictKind.NOT_VERIFIED, "bang-bang, maximum principle NOT verified"))
    assert margins._continued(p, p.config, p.limits * 0.9, unverified, 1.0, 0.9) is None
    other = dataclasses.replace(plan, schedule=lambda t, piece=None: np.array([U]))  # not a torque sign schedule
    assert margins._continued(p, p.config, p.limits * 0.9, other, 1.0, 0.9) is None
    cont = margins._continued(p, p.config, p.limits * 0.9, plan, 1.0, 0.9)
    np.testing.assert_allclose(cont.T, 2 * math.sqrt(D / (0.9 * U)), rtol=1e-10, atol=0)


def test_continuation_needs_refinement_a_verified_check_and_the_goal(monkeypatch):
    # TimeOptimal.continued by hand on the double integrator: off when refinement or Pontryagin's
    # check is switched off; None when the check fails or the plan misses the goal; else the
    # solution of the refined structure (closed form T = 2 sqrt(d / u)) with its pattern as the
    # only local optimum
    from types import SimpleNamespace

    from pipeline.optimal.solve import TimeOptimal
    from pipeline.optimal.structure import Structure

    p = pipeline.load(_double_integrator({}))
    guess = Structure(np.array([[1.0], [-1.0]]), np.array([0.4, 0.4]), True)

    def solver(**cfg):
        return TimeOptimal(p.robot, p.limits, p.x0, p.xf, p.config.optimal.model_copy(update=cfg),
                           p.config.simulate, cubic=False)

    assert solver(refine=False).continued(guess) is None
    assert solver(pmp_check=False).continued(guess) is None
    sol = solver().continued(guess)
    T = 2 * math.sqrt(D / U)
    assert sol.local_optima == [("+-", pytest.approx(T, rel=1e-10))] and sol.starts == [] and sol.direct is None
    assert sol.cubic_T is None and sol.pmp.ok and sol.notes == ["continued from the structure +- of nearby limits"]
    to = solver()
    monkeypatch.setattr(to, "_check", lambda rf: SimpleNamespace(ok=False))
    assert to.continued(guess) is None
    to = solver()
    real = to.plan_for
    monkeypatch.setattr(to, "plan_for", lambda rf: dataclasses.replace(real(rf), miss=2 * to.cfg.goal_tol))
    assert to.continued(guess) is None
    monkeypatch.setattr(to, "plan_for", lambda rf: dataclasses.replace(real(rf), miss=to.cfg.goal_tol))
    assert to.continued(guess) is not None  # at the tolerance itself: accepted


def test_tradeoff_falls_back_to_the_multi_start(monkeypatch):
    # a continuation that declines: every re-plan is the multi-start's, with the closed-form T(m)
    from pipeline.optimal import margins

    monkeypatch.setattr(margins, "_continued", lambda *a: None)
    margins_ = [0.0, 0.1]
    r = pipeline.run(pipeline.load(_double_integrator({"margin_tradeoff": {"margins": margins_, "controller": "ctc"}})))
    rows = r.stages["track"].summary["margin_tradeoff"]["rows"]
    assert [row["solved_by"] for row in rows] == ["the optimal stage's plan", "multi-start"]
    np.testing.assert_allclose(rows[1]["T"], 2 * math.sqrt(D / (0.9 * U)), rtol=1e-8, atol=0)


def test_continuation_guess_is_the_previous_plan_stretched_by_sqrt_of_the_limit_ratio(monkeypatch):
    # each margin's guess is the previous margin's durations x sqrt((1 - m_prev) / (1 - m)): for a
    # free mass the durations are sqrt(d / ((1 - m) u)) each (closed form), so the guess for m =
    # 0.1 is sqrt(d / u) sqrt(1 / 0.9) and for m = 0.2 sqrt(d / (0.9 u)) sqrt(0.9 / 0.8): both
    # exact; every re-plan is a TimeOptimal without the cubic
    from pipeline.optimal import margins
    from pipeline.optimal.solve import TimeOptimal

    seen: dict = {"kwargs": [], "guesses": []}

    class _Recorder(TimeOptimal):
        def __init__(self, *args, **kwargs):
            seen["kwargs"].append(kwargs)
            super().__init__(*args, **kwargs)

        def continued(self, guess):
            seen["guesses"].append(guess)
            return super().continued(guess)

    monkeypatch.setattr(margins, "TimeOptimal", _Recorder)
    ms = [0.0, 0.1, 0.2]
    r = pipeline.run(pipeline.load(_double_integrator({"margin_tradeoff": {"margins": ms, "controller": "ctc"}})))
    rows = r.stages["track"].summary["margin_tradeoff"]["rows"]
    assert [row["solved_by"] for row in rows] == ["the optimal stage's plan", "continuation", "continuation"]
    assert seen["kwargs"] == [{"cubic": False}, {"cubic": False}]
    for guess, m in zip(seen["guesses"], ms[1:]):
        assert guess.bang_bang and guess.signs.tolist() == [[1.0], [-1.0]]
        np.testing.assert_allclose(guess.durations, [math.sqrt(D / ((1 - m) * U))] * 2, rtol=1e-9, atol=0)
    # without a margin-0 row the first guess comes from the stage's own plan (full limits)
    seen["guesses"].clear()
    pipeline.run(pipeline.load(_double_integrator({"margin_tradeoff": {"margins": [0.1], "controller": "ctc"}})))
    np.testing.assert_allclose(seen["guesses"][0].durations, [math.sqrt(D / (0.9 * U))] * 2, rtol=1e-9, atol=0)


def test_continuation_never_applies_to_a_state_limited_problem():
    # even from a verified bang-bang plan: a problem planned within velocity (or position) limits
    # has arcs on them, which a torque-sign continuation would ignore
    from pipeline.optimal import margins

    plan = pipeline.run(pipeline.load(_double_integrator({})), stages=["optimal"]).plan
    for limits in ({"velocity_limits": [10.0]}, {"position_limits": [[-10.0, 10.0]]}):
        d = _double_integrator({"state_limits": True})
        d["robot"].update(limits)
        p = pipeline.load(d)
        assert margins._continued(p, p.config, p.limits * 0.9, plan, 1.0, 0.9) is None, limits
        d["stages"]["optimal"]["state_limits"] = False  # planned within the torque limits only: continued
        p = pipeline.load(d)
        np.testing.assert_allclose(margins._continued(p, p.config, p.limits * 0.9, plan, 1.0, 0.9).T,
                                   2 * math.sqrt(D / (0.9 * U)), rtol=1e-10, atol=0)


# ---- which solver re-plans a margin ------------------------------------------------------------------


class _Recorder:
    calls: list = []

    def __init__(self, *args, **kwargs):
        _Recorder.calls.append((type(self).__name__, args, kwargs))

    def solve(self, *args):
        return self

    def plan(self):
        return "state-limited plan"


class _SL(_Recorder):
    pass


class _TO(_Recorder):
    pass


@pytest.mark.parametrize("state_limits, vel, pos, solver", [
    (True, [1.0], None, "_SL"),
    (True, None, [[-1.0, 1.0]], "_SL"),
    (True, [1.0], [[-1.0, 1.0]], "_SL"),
    (True, None, None, "_TO"),       # no state limits to respect
    (False, [1.0], [[-1.0, 1.0]], "_TO"),  # the stage plans within torque limits only
])
def test_plan_uses_the_state_limited_solver_only_with_state_limits(monkeypatch, state_limits, vel, pos, solver):
    real = {"_SL": margins.StateLimitedOptimal, "_TO": margins.TimeOptimal}
    monkeypatch.setattr(margins, "StateLimitedOptimal", _SL)
    monkeypatch.setattr(margins, "TimeOptimal", _TO)
    monkeypatch.setattr(margins, "plan_of", lambda sol: "torque-limited plan")
    _Recorder.calls = []
    problem = SimpleNamespace(spec=SimpleNamespace(stages=SimpleNamespace(optimal=SimpleNamespace(
        state_limits=state_limits))), velocity_limits=vel, position_limits=pos, robot="robot",
        x0=np.zeros(2), xf=np.ones(2), q0=np.zeros(1), qf=np.ones(1))
    config = SimpleNamespace(optimal="optimal config", simulate="simulate config")
    plan = margins._plan(problem, config, np.array([5.0]))
    (name, args, kwargs), = _Recorder.calls
    assert name == solver
    # the recorded call must fit the real solver's signature (a stand-in alone hid a stale call once)
    inspect.signature(real[solver]).bind(*args, **kwargs)
    if solver == "_SL":
        task = args[0]
        assert plan == "state-limited plan"
        assert (task.vel is None) == (vel is None) and (task.pos is None) == (pos is None)
        assert vel is None or task.vel.tolist() == vel
        assert pos is None or task.pos.tolist() == pos
        assert task.limits.tolist() == [5.0]
    else:
        assert plan == "torque-limited plan" and kwargs == {"cubic": False}  # no cubic for a margin's re-plan
        assert args[1].tolist() == [5.0]
