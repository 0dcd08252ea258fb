"""The torque-limited time-optimal solver (optimal.solve.TimeOptimal), its steps one by one, and
the records it hands on (optimal.records: the multi-start row, the certificate; the verdict).

Each step of ``TimeOptimal`` is exercised on hand-made rows (StartRow, what the multi-start
produces), with the numerical steps it calls replaced by recorders, so the expected outcome of
every branch (which structure is refined, from which start, which optimum is selected, when a
pulse is kept) follows by hand from the rows. The numerical steps themselves are tested against
closed forms elsewhere (test_mutation_bangbang, test_pmp, test_ocp).
"""

from __future__ import annotations

import dataclasses
import re
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

import pipeline
from pipeline.optimal import solve as solve_mod
from pipeline.optimal import solver_base
from pipeline.optimal.bangbang import WARM_ITER
from pipeline.optimal.cubic import cubic_min_time
from pipeline.optimal.direct import initial_guesses, pumping_guesses
from pipeline.optimal.pmp import COND_LIMIT, HAMILTONIAN_TOL, SIGN_TOL, SWITCH_TOL
from pipeline.optimal.records import Certificate, Check, OptimalTask, Reported, StartRow
from pipeline.optimal.solve import (
    PULSE_ITERATIONS_MIN,
    OptimalFailed,
    TimeOptimal,
    _narrowed,
    certificate_of,
    chattering,
    insert_pulses,
    pattern,
    plan_of,
    verdict,
)
from pipeline.optimal.structure import Structure
from pipeline.sim.verdict import VerdictKind
from pipeline.spec.faults import SolverError
from pipeline.util.wall import OutOfWallTime
from tests.conftest import PROBLEMS


def _problem(**params):
    doc = yaml.safe_load((PROBLEMS / "exercise_06.yaml").read_text())
    doc["robot"]["params"].update(params)
    return pipeline.load(doc)


@pytest.fixture(scope="module")
def ex06():
    return _problem()


def _solver(p, progress=None, cubic=True, **cfg):
    c = p.config.optimal.model_copy(update=cfg)
    return TimeOptimal(p.robot, p.limits, p.x0, p.xf, c, p.config.simulate, cubic=cubic, progress=progress)


def _ok(T):
    return SimpleNamespace(success=True, T=T, status="Solve_Succeeded")


def _row(T_direct, pat="+-", bb=True, direct_ok=True, refined=None, src=0):
    st = Structure(np.array([[1], [-1]]), np.array([T_direct / 2, T_direct / 2]), bb,
                   "" if bb else "interior arc")
    return StartRow(pat, "Solve_Succeeded", iterations=9, T_direct=T_direct, pattern=pat, bang_bang=bb, structure=st,
                    direct=SimpleNamespace(success=direct_ok, T=T_direct), refined=refined,
                    refined_from=None if refined is None else src)


# ---- pattern and insert_pulses ------------------------------------------------------------------------

def test_pattern_is_each_joints_sign_sequence():
    # joint 1: + - - +  -> "+-+" ; joint 2: - - + +  -> "-+" (the first row differs from the second in joint 1)
    signs = np.array([[1, -1], [-1, -1], [-1, 1], [1, 1]])
    assert pattern(signs) == "+-+/-+"
    assert pattern(np.array([[-1], [-1]])) == "-"


def test_insert_pulses_by_hand():
    # phases [+,+], [-,+], [-,-] of 1 s each: joint 1 switches at 1, joint 2 at 2. With a width, a
    # pulse of that width centred at the missed switch: joint 2 at 0.5 s, width 0.2 flips at 0.4 and back at 0.6
    st = Structure(np.array([[1, 1], [-1, 1], [-1, -1]]), np.array([1.0, 1.0, 1.0]), True)
    out = insert_pulses(st, [(1, 0.5)], 0.2)
    assert out.bang_bang is True
    assert out.signs.tolist() == [[1, 1], [1, -1], [1, 1], [-1, 1], [-1, -1]]
    np.testing.assert_allclose(out.durations, [0.4, 0.2, 0.4, 1.0, 1.0], rtol=0, atol=1e-15)
    # pulses at the ends are clipped to [0, T]: joint 1 at 0.05 (width 0.2 -> [0, 0.15]) and at 2.95
    # (-> [2.85, 3]); the phases of zero length they leave stay (durations >= 0)
    out = insert_pulses(st, [(0, 0.05), (0, 2.95)], 0.2)
    np.testing.assert_allclose(out.durations, [0.0, 0.15, 0.85, 1.0, 0.85, 0.15, 0.0], rtol=0, atol=1e-15)
    # events (time, joint), sorted: (0, 1) (0.15, 1) (1, 1) (2, 2) (2.85, 1) (3, 1), joint 1 flipping at each
    assert out.signs.tolist() == [[1, 1], [-1, 1], [1, 1], [-1, 1], [-1, -1], [1, -1], [-1, -1]]


def test_insert_pulses_follows_the_switching_functions():
    # the same schedule; without a width each missed crossing is one switch, and of the two sign
    # sequences switching there the one agreeing longer with the schedule is kept. By hand:
    st = Structure(np.array([[1, 1], [-1, 1], [-1, -1]]), np.array([1.0, 1.0, 1.0]), True)
    # joint 2 crossing at 0.5 s, in its first arc: switches at 0.5 and 2. Starting +: + - + agrees on
    # [0, 0.5) only (0.5 s of 3); starting -: - + - agrees on 2.5 s -> joint 2 flipped on [0, 0.5)
    out = insert_pulses(st, [(1, 0.5)])
    assert out.signs.tolist() == [[1, -1], [1, 1], [-1, 1], [-1, -1]]
    np.testing.assert_allclose(out.durations, [0.5, 0.5, 1.0, 1.0], rtol=0, atol=1e-15)
    # joint 1 crossing at 2.9 s, in its last arc: one switch, the torque flipped from 2.9 s to T (an end pulse)
    out = insert_pulses(st, [(0, 2.9)])
    assert out.signs.tolist() == [[1, 1], [-1, 1], [-1, -1], [1, -1]]
    np.testing.assert_allclose(out.durations, [1.0, 1.0, 0.9, 0.1], rtol=0, atol=1e-15)
    # two crossings of joint 1 in one arc bound a pulse [1.4, 1.6]
    out = insert_pulses(st, [(0, 1.6), (0, 1.4)])
    assert out.signs.tolist() == [[1, 1], [-1, 1], [1, 1], [-1, 1], [-1, -1]]
    np.testing.assert_allclose(out.durations, [1.0, 0.4, 0.2, 0.4, 1.0], rtol=0, atol=1e-15)
    # a joint that never switches: the shorter side of its crossing is the one flipped
    one = Structure(np.array([[1], [1]]), np.array([1.0, 2.0]), True)
    assert insert_pulses(one, [(0, 2.5)]).signs.tolist() == [[1], [-1]]
    assert insert_pulses(one, [(0, 0.5)]).signs.tolist() == [[-1], [1]]


def test_a_pulse_is_seeded_narrow_about_its_centre():
    # the schedule above: joint 1 switches at 1 s only, joint 2 at 2 s only
    st = Structure(np.array([[1, 1], [-1, 1], [-1, -1]]), np.array([1.0, 1.0, 1.0]), True)
    # joint 1 crossing at 1.4 and 1.6 s (none of its switches between): by hand, centre 1.5 s, width
    # 0.2 s x 0.01 = 2 ms -> switches at 1.499 and 1.501 s, the signs as for the full pulse
    out = insert_pulses(st, [(0, 1.6), (0, 1.4)], narrow=0.01)
    assert out.signs.tolist() == [[1, 1], [-1, 1], [1, 1], [-1, 1], [-1, -1]]
    np.testing.assert_allclose(out.durations, [1.0, 0.499, 0.002, 0.499, 1.0], rtol=0, atol=1e-12)
    # a pair with a switch of the joint between them (joint 2 at 2 s) is not a pulse: left as it is,
    # and a lone crossing (an end pulse) too
    assert _narrowed([(1, 1.5), (1, 2.5)], st.joint_switch_times(), 0.01) == [(1, 1.5), (1, 2.5)]
    assert _narrowed([(0, 2.9)], st.joint_switch_times(), 0.01) == [(0, 2.9)]
    # narrow = 1: the pulse the switching function asks for, unchanged (the default)
    full = insert_pulses(st, [(0, 1.6), (0, 1.4)])
    np.testing.assert_allclose(full.durations, [1.0, 0.4, 0.2, 0.4, 1.0], rtol=0, atol=1e-15)


def test_chattering_pulse_rounds_name_a_likely_singular_arc():
    # T after each round 1.0, 0.9, 0.85, 0.825 (steps -0.1, -0.05, -0.025, each half the last); joint 2
    # asked for pulses on [0.40, 0.60], [0.42, 0.58], [0.45, 0.55], [0.46, 0.54]: common part [0.46, 0.54].
    # Aitken by hand on the last three: 0.825 - 0.025^2 / (-0.025 + 0.05) = 0.825 - 0.025 = 0.8
    rounds = [(1.0, [(1, 0.40), (1, 0.60)]), (0.9, [(1, 0.42), (1, 0.58)]), (0.85, [(1, 0.45), (1, 0.55)]),
              (0.825, [(1, 0.46), (1, 0.54)])]
    got = chattering(rounds, ["a", "b"])
    assert got is not None and "joint b:" in got and "[0.46, 0.54]" in got
    limit = float(re.search(r"extrapolation ~([0-9.eE+-]+) s", got).group(1))
    assert limit == pytest.approx(0.8, rel=1e-9)  # printed to 10 significant digits
    assert chattering(rounds[:2], ["a", "b"]) is None  # one round: no trend
    growing = [(1.0, rounds[0][1]), (0.9, rounds[1][1]), (0.7, rounds[2][1])]  # the second step is larger
    assert chattering(growing, ["a", "b"]) is None
    apart = [(1.0, [(1, 0.1), (1, 0.2)]), (0.9, [(1, 0.5), (1, 0.6)]), (0.85, [(1, 0.8), (1, 0.9)])]
    assert chattering(apart, ["a", "b"]) is None  # pulses asked for in other places each round


def test_optimal_failed_keeps_the_rows():
    assert OptimalFailed("x").starts == []
    rows = [StartRow("a", "error: x")]
    assert OptimalFailed("x", rows).starts == rows and OptimalFailed("x", rows).starts is not rows


# ---- the records: the multi-start row, the certificate ---------------------------------------------------

def test_a_start_row_is_frozen_and_refining_makes_a_new_one():
    row = _row(2.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        row.note = "changed"  # type: ignore[misc]
    later = dataclasses.replace(row, T_refined=1.9, refined_from=0)
    assert row.T_refined is None and row.refined_from is None and later.T_refined == 1.9


def test_start_row_summary_keys_by_what_the_row_holds():
    # summary.json's "multistart" rows, by hand: an error has its label and status only; a solve adds
    # its iterations and direct T; a structure its pattern; the refinement step T_refined with the
    # start it refined from, or with the note why not. Solver objects and wall times never appear.
    assert StartRow("a", "error: boom").to_summary() == {"guess": "a", "status": "error: boom"}
    failed = StartRow("b", "Infeasible", iterations=3, T_direct=1.5, wall_time_s=0.2,
                      direct=SimpleNamespace(success=False))
    assert failed.to_summary() == {"guess": "b", "status": "Infeasible", "iterations": 3, "T_direct": 1.5}
    row = _row(2.0)
    assert list(row.to_summary()) == ["guess", "status", "iterations", "T_direct", "pattern", "bang_bang"]
    refined = dataclasses.replace(row, T_refined=None, refined=SimpleNamespace(success=False), refined_from=0)
    assert list(refined.to_summary())[-2:] == ["T_refined", "refined_from"]
    assert refined.to_summary()["T_refined"] is None
    far = dataclasses.replace(row, note="not refined")
    assert far.to_summary() == {**row.to_summary(), "T_refined": None, "note": "not refined"}


def test_certificate_summary_in_item_order_with_tolerances_and_context():
    # a check writes its residual, its tolerance (when it has a key), its context, then passed
    cert = Certificate(False, "m", (
        Check("limits", {"torque": -0.1}, 1e-6, True, key="limits_excess", passed_key="limits_ok"),
        Reported("direct", {"T_fine": 1.0}),
        Check("kkt", 1e-3, 1e-6, False, key="kkt_residual", passed_key="kkt_ok", context=(("kkt_square", True),)),
        Check("gap", 0.5, 0.25, False, key="direct_gap", tolerance_key="direct_gap_bound", passed_key="direct_gap_ok"),
    ))
    assert cert.to_summary() == {"verified": False, "method": "m", "residuals": {
        "limits_excess": {"torque": -0.1}, "limits_ok": True, "direct": {"T_fine": 1.0}, "kkt_residual": 1e-3,
        "kkt_square": True, "kkt_ok": False, "direct_gap": 0.5, "direct_gap_bound": 0.25, "direct_gap_ok": False}}
    assert list(cert.residuals()) == ["limits_excess", "limits_ok", "direct", "kkt_residual", "kkt_square", "kkt_ok",
                                      "direct_gap", "direct_gap_bound", "direct_gap_ok"]
    assert cert.failed() == ["kkt", "gap"] and cert.check("gap").tolerance == 0.25
    with pytest.raises(KeyError):
        cert.check("hamiltonian")


def _pmp(**kw):
    base = dict(ok=True, residual_switch=1e-9, hamiltonian_max_dev=2e-9, sign_agreement=1.0, missed_switches=[],
                extra_switches=[], condition_number=40.0, integrator="CVODES")
    return SimpleNamespace(**{**base, **kw})


def test_certificate_of_a_checked_bang_bang_solution():
    # every threshold is optimal.pmp's; the goal is the plan's miss against goal_tol. verified is the
    # principle's own conclusion (pmp.ok), whatever the listed checks say
    cand = SimpleNamespace(miss=3e-7)
    cert = certificate_of(cand, object(), _pmp(), 1e-6)
    assert cert.verified is True and cert.failed() == []
    assert cert.method.startswith("Pontryagin's minimum principle") and "(CVODES)" in cert.method
    assert [(c.name, c.tolerance) for c in cert.checks] == [
        ("switching_function", SWITCH_TOL), ("hamiltonian", HAMILTONIAN_TOL), ("sign_agreement", SIGN_TOL),
        ("missed_switches", 0), ("extra_switches", 0), ("goal", 1e-6), ("conditioning", COND_LIMIT)]
    assert cert.residuals() == {"switching_function_at_switches": 1e-9, "hamiltonian_max_abs": 2e-9,
                                "sign_agreement": 1.0, "missed_switches": 0, "extra_switches": 0,
                                "final_state_scaled": 3e-7, "condition_number": 40.0}
    # a missed pulse: the count fails its check and the principle says NOT verified
    bad = certificate_of(cand, object(), _pmp(ok=False, missed_switches=[(0, 0.5)], integrator="RK6"), 1e-6)
    assert bad.verified is False and bad.failed() == ["missed_switches"] and "(RK6)" in bad.method
    # on the threshold: a switching residual of exactly SWITCH_TOL passes, sign agreement below 1 fails
    edge = certificate_of(cand, object(), _pmp(residual_switch=SWITCH_TOL, sign_agreement=0.99), 1e-6)
    assert edge.failed() == ["sign_agreement"]


def test_certificate_of_an_unrefined_or_unchecked_solution_has_the_goal_only():
    cand = SimpleNamespace(miss=2e-6)
    for refined, pmp, method in [(None, None, "none: a direct-grid"), (object(), None, "not checked")]:
        cert = certificate_of(cand, refined, pmp, 1e-6)
        assert cert.verified is False and cert.method.startswith(method)
        assert cert.to_summary()["residuals"] == {"final_state_scaled": 2e-6}
        assert cert.failed() == ["goal"]  # 2e-6 > 1e-6


# ---- verdict ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("refined, pmp, kind, words", [
    (None, None, VerdictKind.DIRECT, "direct grid solution: not bang-bang, switch times not defined"),
    (object(), None, VerdictKind.NOT_CHECKED, "bang-bang, maximum principle not checked"),
    (object(), SimpleNamespace(ok=True), VerdictKind.VERIFIED, "bang-bang, maximum principle verified"),
    (object(), SimpleNamespace(ok=False), VerdictKind.NOT_VERIFIED, "bang-bang, maximum principle NOT verified"),
])
def test_verdict_kind_and_words(refined, pmp, kind, words):
    v = verdict(SimpleNamespace(refined=refined, pmp=pmp, local_optima=[("+-", 1.0)]))
    assert v.kind is kind and str(v) == words and v.verified == (kind is VerdictKind.VERIFIED)


def test_verdict_with_several_local_optima_claims_only_the_necessary_conditions():
    # two distinct refined optima both meet Pontryagin's (necessary) conditions: the words say which was kept
    v = verdict(SimpleNamespace(refined=object(), pmp=SimpleNamespace(ok=True), local_optima=[("+-+", 2.6), ("-+", 2.8)]))
    assert v.kind is VerdictKind.VERIFIED
    assert str(v) == ("bang-bang, maximum principle verified for the shortest of 2 local optima found "
                      "(necessary conditions: a shorter one may exist)")


def test_plan_of_carries_switches_verdict_and_method():
    cand = SimpleNamespace(trajectory="traj", schedule="sched", reference="ref", switches=[[0.5], []],
                           method="multi-phase shooting (RK6)")
    plan = plan_of(SimpleNamespace(candidate=cand, refined=None, pmp=None))
    assert plan.switch_times == ((0.5,), ())
    assert plan.verdict.kind is VerdictKind.DIRECT
    assert str(plan.verdict) == "direct grid solution: not bang-bang, switch times not defined"
    assert plan.method == "multi-phase shooting (RK6)"


# ---- bookkeeping ------------------------------------------------------------------------------------

@pytest.mark.parametrize("state_limited", [False, True])
def test_lap_adds_the_time_since_the_last_lap(ex06, monkeypatch, state_limited):
    # both solvers keep the same stopwatch (optimal.solver_base.SolverBase.lap)
    from pipeline.optimal import state_limited as sl

    if state_limited:
        c = ex06.config
        s = sl.StateLimitedOptimal(OptimalTask(ex06.robot, ex06.limits, ex06.x0, ex06.xf, [10.0]), c.optimal,
                                   c.simulate)
    else:
        s = _solver(ex06)
    ticks = iter([10.0, 10.5, 12.0])
    s._mark = 9.0
    monkeypatch.setattr(solver_base.time, "perf_counter", lambda: next(ticks))
    s.lap("a")   # 10 - 9
    s.lap("b")   # 10.5 - 10
    s.lap("a")   # 12 - 10.5, added to a
    assert s.clock == {"a": 2.5, "b": 0.5}


def test_both_solvers_build_their_ocp_and_rows_in_the_shared_base(ex06, monkeypatch):
    # SolverBase.ocp: the torque-limited search takes the configured Hessian and no state bounds,
    # the state-limited one the exact Hessian and the bounds of its limits (|qd| <= 10 here)
    from pipeline.optimal.state_limited import StateLimitedOptimal

    seen = []
    monkeypatch.setattr(solver_base, "direct_ocp", lambda robot, limits, **kw: seen.append(kw) or "ocp")
    c = ex06.config
    _solver(ex06, hessian="limited-memory").ocp(24, 1e-9)
    StateLimitedOptimal(OptimalTask(ex06.robot, ex06.limits, ex06.x0, ex06.xf, [10.0]), c.optimal, c.simulate).ocp(
        30, 1e-7)
    assert (seen[0]["N"], seen[0]["tol"], seen[0]["hessian"], seen[0]["state_bounds"]) == (
        24, 1e-9, "limited-memory", None)
    lo, hi = seen[1]["state_bounds"]
    assert (seen[1]["N"], seen[1]["hessian"]) == (30, "exact")
    assert lo.tolist() == [-np.inf, -10.0] and hi.tolist() == [np.inf, 10.0]
    # SolverBase.start_row: a raised solve is an error row; a solve is a row with its numbers
    lines = []
    s = _solver(ex06, progress=lines.append)
    d = SimpleNamespace(status="Solve_Succeeded", T=1.25, iterations=7, wall_time=0.5, success=True)
    boom = SimpleNamespace(solve=lambda *a: (_ for _ in ()).throw(SolverError("boom")))
    assert s.start_row(("a", 1.0, None, None), boom) == StartRow("a", "error: boom")
    row = s.start_row(("b", 1.0, None, None), SimpleNamespace(solve=lambda *a: d))
    assert row == StartRow("b", "Solve_Succeeded", iterations=7, T_direct=1.25, wall_time_s=0.5, direct=d)
    assert row.converged and lines == ["start a: boom", "start b: Solve_Succeeded, T = 1.25 s, 7 iterations"]


def test_checked_and_refined_from_compute_once(ex06):
    s = _solver(ex06)
    calls = []
    s._refine = lambda st: calls.append(("refine", st)) or _ok(1.0)
    s._check = lambda rf: calls.append(("check", rf)) or "pmp"
    s.starts = {0: StartRow("g", "Solve_Succeeded", structure="S0")}
    rf = s.refined_from(0)
    assert s.refined_from(0) is rf
    assert s.checked(0) == "pmp" and s.checked(0) == "pmp"
    assert calls == [("refine", "S0"), ("check", rf)]


def test_check_and_plan_memoises_and_respects_pmp_check(ex06):
    for pmp_check, prechecked, expect_check in [(True, False, True), (True, True, False), (False, False, False)]:
        s = _solver(ex06, pmp_check=pmp_check)
        log = []
        s._refined[2] = "R2"
        if prechecked:
            s._checks[2] = "old"
        s._check = lambda rf, log=log: log.append(("check", rf)) or "new"
        s.plan_for = lambda rf, key=None, log=log: log.append(("plan", rf, key))
        s.check_and_plan(2)
        assert ("check", "R2") in log if expect_check else ("check", "R2") not in log
        assert ("plan", "R2", 2) in log
        assert s._checks.get(2) == ("new" if expect_check else "old" if prechecked else None)


def test_accept_at_the_goal_tolerance(ex06):
    s = _solver(ex06, goal_tol=1e-6)
    cand = SimpleNamespace(miss=1e-6, T=1.0, method="m")
    assert s._accept(cand, []) is cand  # on the tolerance: accepted
    with pytest.raises(OptimalFailed, match="misses the goal"):
        s._accept(SimpleNamespace(miss=1.0000001e-6, T=1.0, method="m"), [StartRow("a", "error: x")])


def test_plan_for_memoised_by_key_only(ex06):
    s = _solver(ex06)
    T = 0.3
    rf = SimpleNamespace(structure=Structure(np.array([[-1], [1]]), np.array([T / 2, T / 2]), True), T=T)
    a = s.plan_for(rf, key=3)
    assert s.plan_for(rf, key=3) is a and list(s._plans) == [3]
    b = s.plan_for(rf)
    assert b is not a and list(s._plans) == [3]
    # the plan is the schedule itself: -120 then +120 N m, switch at T/2, integrated to T
    assert a.T == T and a.switches == [[T / 2]] and a.method == "multi-phase shooting (RK6)"
    np.testing.assert_allclose(a.schedule.values[:, 0], [-120.0, 120.0], rtol=0, atol=0)
    assert a.miss == pytest.approx(float(np.max(np.abs(a.residual) / s.xs)), rel=1e-15)


# ---- step 1: multi-start -----------------------------------------------------------------------------

def test_multistart_rows_in_guess_order_and_the_cubic_beside_them(ex06):
    # damped (c = 0.5): the cubic's bisection starts at the hint (the guesses' T0)
    p = _problem(c=0.5)
    for workers in (1, 2):
        s = _solver(p, workers=workers, multistart=3)
        starts, cubic_T = s.multistart(p.q0, p.qf)
        guesses = initial_guesses(p.robot, p.x0, p.xf, p.limits, s.cfg.grid, 3)
        guesses += pumping_guesses(p.robot, p.x0, p.xf, p.limits, s.cfg.grid, guesses[0])
        # the sign-pattern guesses, the pumping ones, then the straight-line start (up to 3 joints)
        assert [r.guess for r in starts] == [g[0] for g in guesses] + [solve_mod.LINE]
        assert cubic_T == pytest.approx(cubic_min_time(p.robot, p.q0, p.qf, p.limits, guesses[0][1]), rel=1e-12)
        assert sorted(s.starts) == list(range(len(starts)))
        assert all(s.starts[i] is starts[i] for i in range(len(starts)))
    s = _solver(p, cubic=False, multistart=2)
    starts, cubic_T = s.multistart(p.q0, p.qf)
    assert cubic_T is None and len(starts) == 3 and all(isinstance(r, StartRow) for r in starts)


def test_multistart_puts_the_cubic_second_and_hints_it_with_the_first_guess(ex06, monkeypatch):
    # serial pool and recorded starts: the order of the items and the rows, without solving anything
    monkeypatch.setattr(solver_base, "direct_ocp", lambda *a, **k: "ocp")
    monkeypatch.setattr(solve_mod, "direct_ocp", lambda *a, **k: "ocp")
    monkeypatch.setattr(solve_mod, "fork_map", lambda fn, items, workers, timeout, idle, on_timeout: [fn(g) for g in items])
    s = _solver(ex06, multistart=2)
    items = []
    s._start = lambda g, ocp, q0, qf, hint: items.append(g) or (("cubic", hint) if g == "cubic" else
                                                                 StartRow(g[0], "ok"))
    starts, cubic_T = s.multistart(ex06.q0, ex06.qf)
    guesses = initial_guesses(ex06.robot, ex06.x0, ex06.xf, ex06.limits, s.cfg.grid, 2)
    # no start converged (the recorded rows have no solution): the last-resort collocation starts follow
    rescue = ["collocation: cubic, G", "collocation: cubic, 0", "collocation: line, 0"]
    assert len(guesses) == 2 and [g if g == "cubic" else g[0] for g in items] == [guesses[0][0], "cubic", guesses[1][0],
                                                                                  solve_mod.LINE, *rescue]
    assert starts == [StartRow(g, "ok") for g in (guesses[0][0], guesses[1][0], solve_mod.LINE, *rescue)]
    assert cubic_T[0] == "cubic" and cubic_T[1] == guesses[0][1]  # the hint: the first guess's T0


def test_multistart_gives_the_pool_at_least_every_solves_wall_time(ex06, monkeypatch):
    seen = {}

    def fake_map(fn, items, workers, timeout, idle, on_timeout):
        seen["timeout"], seen["on_timeout"] = timeout, on_timeout
        return [fn(items[0])] + ["cubic"] + [fn(g) for g in items[2:]]

    monkeypatch.setattr(solve_mod, "fork_map", fake_map)
    s = _solver(ex06, multistart=2, max_wall_time=100.0)
    s.multistart(ex06.q0, ex06.qf)
    # a pool that cut the starts before IPOPT's own limit on each of them would lose solves
    assert seen["timeout"] >= 100.0 * 2
    # and a worker that outlives it stops the run (util.wall), its items never recomputed
    exc = seen["on_timeout"]()
    assert isinstance(exc, OutOfWallTime) and "out of wall time (optimal.max_wall_time = 100 s)" in str(exc)


# ---- the parent's idle time ------------------------------------------------------------------------------

def test_idle_refines_the_parents_best_start_with_the_cubic_at_item_1(ex06):
    s = _solver(ex06)
    log = []
    s._refine = lambda st: log.append(("refine", st)) or _ok(1.0)
    s.check_and_plan = lambda i: log.append(("plan", i))
    r0, r1, r2 = _row(2.0), _row(1.0), _row(1.0)
    # items: 0 = start 0, 1 = the cubic (a float), 2 = start 1, 3 = start 2; item 4 not done yet
    s._idle({0: r0, 1: 1.7, 2: r1, 3: r2}, 5)
    assert s.starts == {1: r1}  # T 1.0, the tie with start 2 goes to the lower index
    assert log == [("refine", r1.structure), ("plan", 1)]
    s = _solver(ex06)
    s._refine = lambda st: _ok(1.0)
    s.check_and_plan = lambda i: None
    s._idle({0: r1, 1: 1.7, 2: r0}, 5)  # start 0 (item 0) is the best: index 0, not shifted by the cubic
    assert s.starts == {0: r1}


def test_idle_without_the_cubic_and_its_no_op_cases(ex06):
    s = _solver(ex06, cubic=False)
    log = []
    s._refine = lambda st: log.append("refine") or _ok(1.0)
    s.check_and_plan = lambda i: log.append(("plan", i))
    r0, r1 = _row(2.0), _row(1.5)
    s._idle({0: r0, 1: r1}, 3)
    assert s.starts == {1: r1} and log == ["refine", ("plan", 1)]
    for done, n_items, cfg in [({0: r0, 1: r1}, 2, {}),                  # all done: serial, nothing to overlap
                               ({0: _row(1.0, bb=False)}, 3, {}),        # nothing bang-bang
                               ({0: r0}, 3, {"refine": False}),          # refinement off
                               ({}, 3, {})]:
        s = _solver(ex06, cubic=False, **cfg)
        s._refine = lambda st: log.append("refine") or _ok(1.0)
        log.clear()
        s._idle(done, n_items)
        assert s.starts == {} and log == []
    s = _solver(ex06, cubic=False)
    s._refine = lambda st: SimpleNamespace(success=False, T=None)
    s.check_and_plan = lambda i: log.append(("plan", i))
    log.clear()
    s._idle({0: r0}, 3)
    assert s.starts == {0: r0} and log == []  # a failed refinement is neither checked nor planned


# ---- step 2: refinement ------------------------------------------------------------------------------

def test_refine_candidates_once_per_structure_within_the_margin(ex06):
    lines = []
    s = _solver(ex06, progress=lines.append, refine_margin=0.5)
    refined = []
    s._refine = lambda st: refined.append(st) or _ok(0.9 * st.durations.sum())
    given = [_row(2.0, "+-"), _row(2.0, "-+", bb=False), _row(3.0, "+-"), _row(3.0, "-+"), _row(3.5, "-+"),
             StartRow("x", "error: failed")]
    s.starts = dict(enumerate(given))
    starts = s.refine_candidates(given)
    # best direct T 2.0, margin 0.5 -> 3.0 is still refined (on the bound), 3.5 is not
    assert [st.durations.sum() for st in refined] == [2.0, 3.0]
    assert starts[0].refined_from == 0 and starts[2].refined_from == 0
    assert starts[3].refined_from == 3
    assert starts[0].T_refined == pytest.approx(1.8) and starts[3].T_refined == pytest.approx(2.7)
    assert starts[1] is given[1] and starts[5] is given[5]  # not bang-bang, not solved: never refined
    assert starts[4].T_refined is None and starts[4].note == "not refined: direct T 75.00 % above the best"
    assert lines == ["refinement of start 1 (structure +-)", "refinement of start 4 (structure -+)"]
    # the given rows are not changed: the refined ones are new rows
    assert all(r.refined is None and not r.considered for r in given)
    s = _solver(ex06, refine=False)
    rows = [_row(2.0)]
    out = s.refine_candidates(rows)
    assert out == rows and out[0].refined is None and not out[0].considered


def test_refine_candidates_failed_refinement_has_no_T(ex06):
    s = _solver(ex06)
    s._refine = lambda st: SimpleNamespace(success=False, T=1.0)
    rows = [_row(2.0)]
    s.starts = {0: rows[0]}
    out = s.refine_candidates(rows)
    assert out[0].T_refined is None and out[0].refined_from == 0 and out[0].considered


# ---- step 3: selection -------------------------------------------------------------------------------

def test_select_the_best_refined_optimum(ex06):
    s = _solver(ex06)
    a, b = _row(2.0, "+-", refined=_ok(1.9), src=0), _row(2.1, "-+", refined=_ok(1.8), src=1)
    notes = []
    out = s.select([a, b], notes)
    assert out == (b.refined, b.direct, b.structure, 1) and notes == []


def test_select_notes_a_failed_refinement_of_the_best_direct_structure(ex06):
    s = _solver(ex06)
    bad = SimpleNamespace(success=False, T=None, status="Restoration_Failed")
    a, b = _row(2.0, "+-", refined=bad), _row(2.1, "-+", refined=_ok(1.8), src=1)
    notes = []
    assert s.select([a, b], notes)[3] == 1
    assert notes == ["the refinement of the best direct structure +- failed (IPOPT Restoration_Failed); "
                     "reported the best structure that refined, -+"]


def test_select_a_bang_bang_optimum_against_a_faster_interior_direct_solution(ex06, monkeypatch):
    # the best direct solution (T 2.0) is not bang-bang; margin 0.5: a refined T up to 3.0 still wins
    def pick(T_ref):
        s = _solver(ex06, refine_margin=0.5)
        s.finer_direct = lambda coarse: (_ for _ in ()).throw(SolverError("IPOPT Infeasible"))
        rows = [_row(2.0, "+-", bb=False), _row(4.0, "-+", refined=_ok(T_ref), src=1)]
        notes = []
        return s.select(rows, notes), notes

    (rf, direct, st, src), _ = pick(3.0)
    assert src == 1 and rf.T == 3.0
    (rf, direct, st, src), notes = pick(3.5)
    assert rf is None and src is None and direct.T == 2.0
    assert notes == ["not bang-bang and the finer direct solve failed (IPOPT Infeasible); kept the coarse grid solution"]


def test_select_falls_back_to_the_finer_grid(ex06):
    s = _solver(ex06, fallback_grid=60, grid=24)
    coarse = _row(2.0, "+-", bb=False)
    fine_direct = SimpleNamespace(success=True, T=1.95)
    s.finer_direct = lambda c: fine_direct
    s.refine_finer = lambda d, st, notes: None
    notes = []
    assert s.select([coarse], notes) == (None, fine_direct, coarse.structure, None)
    assert notes == ["not bang-bang: interior arc; reported the direct solution re-solved on a 60-interval grid "
                     "(T 2 -> 1.95 s), switch times not defined"]
    fine = SimpleNamespace(structure="fine structure", T=1.9)
    s.refine_finer = lambda d, st, notes: fine
    assert s.select([coarse], []) == (fine, fine_direct, "fine structure", "finer")
    # a bang-bang best whose refinement failed, and nothing else: the same fallback, worded so
    s.refine_finer = lambda d, st, notes: None
    notes = []
    s.select([_row(2.0, refined=SimpleNamespace(success=False, T=None, status="x"))], notes)
    assert notes[0].startswith("the bang-bang refinement failed; reported the direct solution re-solved on a "
                               "60-interval grid")


def test_select_without_a_converged_start(ex06):
    s = _solver(ex06)
    rows = [StartRow("+-", "error: boom"), dataclasses.replace(_row(2.0, direct_ok=False), status="Infeasible")]
    with pytest.raises(OptimalFailed, match=r"did not converge from any of 2 guesses \(\+-: error: boom; "
                                            r"\+-: Infeasible\)") as info:
        s.select(rows, [])
    assert info.value.starts == rows


def test_refine_finer_only_when_the_finer_grid_reveals_a_bang_bang_structure(ex06, monkeypatch):
    bb = Structure(np.array([[1], [-1]]), np.array([1.0, 1.0]), True)
    smeared = Structure(np.array([[1], [-1]]), np.array([1.0, 1.0]), False, "interior arc at 1.0 s")
    direct = SimpleNamespace(U=np.zeros((60, 1)), T=2.0)
    cases = [  # (finer structure, coarse structure, refine on, refinement succeeds) -> refined?
        # a bang-bang coarse structure reaches refine_finer only when it did not refine: the finer one is tried
        (bb, smeared, True, True, True), (bb, bb, True, True, True), (smeared, smeared, True, True, False),
        (bb, smeared, False, True, False), (bb, smeared, True, False, False)]
    for fine, coarse, refine_on, ok, expect in cases:
        monkeypatch.setattr(solve_mod, "detect", lambda d, lim, sat_tol, max_transition, fine=fine: fine)
        s = _solver(ex06, refine=refine_on)
        s._refine = lambda st, ok=ok: SimpleNamespace(success=ok, T=1.99, structure=st)
        notes = []
        rf = s.refine_finer(direct, coarse, notes)
        assert (rf is not None) == expect
        assert ("finer" in s._refined) == expect and bool(notes) == expect
        if expect:
            assert s._refined["finer"] is rf
            why = "interior arc at 1.0 s" if not coarse.bang_bang else "its structure did not refine"
            assert notes == [f"the 24-interval grid did not resolve the structure ({why}); the "
                             "60-interval grid does (+-): refined T 1.99 s (direct 2 s)"]


# ---- step 5: pulses --------------------------------------------------------------------------------------

def _verify(ex06, trials, missed=((0, 0.5),), rounds=3, iterations=40, budgets=None):
    s = _solver(ex06, pulse_rounds=rounds)
    refined = SimpleNamespace(structure=Structure(np.array([[1], [-1]]), np.array([1.0, 1.0]), True), T=2.0,
                              iterations=iterations, wall_time=1.0)
    seen = []
    queue = list(trials)

    def fake_refine(st, max_iter=None):
        seen.append(st)
        if budgets is not None:
            budgets.append(max_iter)
        return queue.pop(0)

    s.checked = lambda src: SimpleNamespace(missed_switches=list(missed), ok=not missed)
    s._refine = fake_refine
    s._check = lambda rf: SimpleNamespace(missed_switches=list(missed) if queue else [], ok=not (missed and queue))
    s.plan_for = lambda rf, *a, **k: SimpleNamespace(miss=0.0, T=rf.T, method="m", rf=rf)
    notes = []
    return s.verify(refined, 0, [], notes), refined, seen, notes


def test_verify_keeps_a_pulse_that_lowers_T(ex06):
    trial = SimpleNamespace(success=True, T=1.5, structure="S", iterations=30, wall_time=0.1)
    budgets: list = []
    (rf, pmp, cand), refined, seen, notes = _verify(ex06, [trial], budgets=budgets)
    assert rf is trial and cand.rf is trial and pmp.missed_switches == []
    assert budgets == [200]  # PULSE_ITERATIONS = 5 x the 40 iterations of the refinement it starts from
    # the crossing at 0.5 s in joint 1's first arc (+ to 1, - to 2): one switch there, the torque flipped
    # on [0, 0.5] (- + - agrees with + - on 1.5 s of 2, + - + on 0.5 s)
    assert seen[0].signs.tolist() == [[-1], [1], [-1]]
    np.testing.assert_allclose(seen[0].durations, [0.5, 0.5, 1.0], rtol=0, atol=1e-15)
    assert notes == ["inserted 1 pulse(s) asked for by the switching functions: T 2 -> 1.5 s"]


@pytest.mark.parametrize("T_trial, success, kept", [
    (2.0 - 1e-12, True, False),      # exactly 1e-12 below: not kept (the gain must exceed it)
    (2.0 - 1.5e-12, True, True),     # more than 1e-12 below: kept
    (2.0 + 0.5e-12, True, False),    # above: never
    (1.0, False, False),             # a failed refinement: never, however short
])
def test_verify_keeps_only_a_shorter_successful_trial(ex06, T_trial, success, kept):
    trial = SimpleNamespace(success=success, T=T_trial, structure="S", iterations=7, status="SLSQP (why)", wall_time=1.0)
    (rf, pmp, cand), refined, seen, notes = _verify(ex06, [trial])
    assert (rf is trial) == kept and (cand is not None) == kept and len(notes) == 1
    if not kept:
        assert rf is refined and pmp.missed_switches == [(0, 0.5)]
        assert notes == ["inserting 1 pulse(s) asked for by the switching functions did not converge to a shorter "
                         "schedule (SLSQP (why)); kept T 2 s"]


def test_a_pulse_round_has_a_budget_of_five_refinements_iterations_and_at_least_180(ex06):
    # the floor: the refinement's warm attempt may take WARM_ITER = 80, its default-push attempt then gets 100
    assert WARM_ITER == 80 and PULSE_ITERATIONS_MIN == 180
    # the refinement it starts from took 6 iterations (a Newton solve): 5 x 6 = 30 is below the floor
    # of 180; a trial that used its whole budget is not a converged optimum, even if shorter and "ok"
    capped = SimpleNamespace(success=True, T=1.5, structure="S", iterations=180, status="SLSQP (Iteration limit)")
    budgets: list = []
    (rf, pmp, cand), refined, seen, notes = _verify(ex06, [capped], iterations=6, budgets=budgets)
    assert budgets == [180] and rf is refined and cand is None
    assert notes == ["inserting 1 pulse(s) asked for by the switching functions did not converge to a shorter "
                     "schedule (stopped at its budget of 180 iterations, 5 x the refinement's); kept T 2 s"]
    # one iteration fewer than the budget (5 x 40 = 200): a converged trial, kept
    inside = SimpleNamespace(**{**vars(capped), "iterations": 199})
    (rf, pmp, cand), refined, seen, notes = _verify(ex06, [inside], iterations=40, budgets=budgets)
    assert budgets[-1] == 200 and rf is inside and notes == [
        "inserted 1 pulse(s) asked for by the switching functions: T 2 -> 1.5 s"]


def test_verify_without_missed_switches_or_rounds(ex06):
    (rf, pmp, cand), refined, seen, notes = _verify(ex06, [], missed=())
    assert rf is refined and cand is None and seen == []
    (rf, pmp, cand), refined, seen, notes = _verify(ex06, [SimpleNamespace(success=True, T=1.0)], rounds=0)
    assert rf is refined and seen == []


# ---- the whole solve ----------------------------------------------------------------------------------

def _solve_with(ex06, selected, rows):
    s = _solver(ex06, pmp_check=False)
    log = []
    s.multistart = lambda q0, qf: (rows, 1.25)
    s.refine_candidates = lambda starts: starts
    s.select = lambda starts, notes: selected
    s.check_and_plan = lambda i: log.append(("check_and_plan", i))
    s.plan_for = lambda rf, d=None, key=None: SimpleNamespace(miss=0.0, T=1.0, method="m", key=key)
    s.interior_step = lambda direct, notes: (direct, ())  # the fake direct solutions have no torques
    return s.solve(ex06.q0, ex06.qf), log


def test_solve_checks_and_plans_the_selected_refinement_and_lists_local_optima(ex06):
    rows = [_row(2.0, "+-", refined=_ok(1.9)), _row(2.1, "-+", refined=_ok(1.8), src=1),
            _row(2.2, "++", refined=SimpleNamespace(success=False, T=1.0)), _row(2.3, "--")]
    sol, log = _solve_with(ex06, (rows[1].refined, rows[1].direct, rows[1].structure, 1), rows)
    assert log == [("check_and_plan", 1)] and sol.candidate.key == 1
    assert sol.local_optima == [("-+", 1.8), ("+-", 1.9)] and sol.cubic_T == 1.25 and sol.pmp is None
    sol, log = _solve_with(ex06, (None, rows[0].direct, rows[0].structure, None), rows)
    assert log == [] and sol.candidate.key is None and sol.refined is None


def test_refine_is_given_an_iteration_budget_and_max_wall_time_only_as_its_guard(ex06, monkeypatch):
    import pipeline.optimal.solve as solve_mod

    got = []
    monkeypatch.setattr(solve_mod, "refine", lambda *a, **k: got.append((k["max_iter"], k["max_wall_time"])))
    s = _solver(ex06, max_wall_time=7.0)
    st = Structure(np.array([[1], [-1]]), np.array([1.0, 1.0]), True)
    s._refine(st)
    s._refine(st, max_iter=30)
    assert got == [(None, 7.0), (30, 7.0)]
