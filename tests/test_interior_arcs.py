"""Interior (singular or slack) arcs, detected and named (issue 30 item 4): the records of
optimal.bangbang.detect on hand-written torque sequences, the optimal stage on two decoupled
rotors (tests/test_collocation_plan.py ROTORS: the yaw joint decides T, the roll joint is free the
whole time) and on exercise 8, whose optimum is bang-bang (no arc)."""

from __future__ import annotations

from dataclasses import replace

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


def _solution(spec):
    """TimeOptimal.solve of a problem (the library's record: the second solve's motion too)."""
    from pipeline.optimal.solve import TimeOptimal

    p = pipeline.load(spec)
    s = TimeOptimal(p.robot, p.limits, p.x0, p.xf, p.config.optimal, p.config.simulate, cubic=False)
    return s.solve(p.q0, p.qf)


@pytest.fixture(scope="module")
def rotors_solution():
    return _solution(ROTORS)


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
    header, rows = rotors.tables["interior arcs"]
    assert header[0] == "joint" and [r[0] for r in rows] == ["q2"] and rows[0][3] == "100 %"


def test_bang_bang_optimum_has_no_interior_arc():
    # exercise 8's optimum is bang-bang (refined and certified by the maximum principle: test_solve)
    opt = pipeline.run(pipeline.load(PROBLEMS / "exercise_08.yaml"), stages=["optimal"]).stages["optimal"]
    assert opt.summary["bang_bang"] and opt.summary["interior_arcs"] == []
    assert "interior on" not in opt.message and "interior arcs" not in opt.tables


# ---- step 2: the hierarchical second solve (optimal.secondary) ---------------------------------
I_ROLL, D_ROLL = 0.01, 0.1  # ROTORS' roll joint: inertia about its axis (kg m^2) and its move (rad)


def test_rotors_the_roll_joint_is_slack_and_its_motion_the_minimum_energy_one(rotors, rotors_solution):
    # the second solve holds T at the primary's (1 + eps) and minimises the roll joint's squared
    # torque: a free rotor moving d in T from rest to rest. Closed form (calculus of variations):
    # u(t) = I 12 d / T^3 (T/2 - t), no gravity or coupling torque on this joint
    sec = rotors.summary["secondary"]
    assert sec["joints"] == ["q2"] and sec["eps"] == 1e-6 and sec["status"] == "Solve_Succeeded"
    assert sec["T"] == pytest.approx(sec["T_primary"] * (1 + 1e-6), rel=1e-12)
    # the probe moved the roll joint's position integral by far more than SLACK_TOL: not unique
    assert sec["probes"][0]["kind"] == "slack" and sec["probes"][0]["spread"] > 1.0
    # ... and as much with 1/100 of the room in T (the probe's optimum is continuous in T, which
    # changes by 1e-6 relative): a freedom that does not shrink with the room is slack
    assert sec["probes"][0]["spread_narrow"] == pytest.approx(sec["probes"][0]["spread"], rel=1e-3)
    assert [a["kind"] for a in rotors.summary["interior_arcs"]] == ["slack"]
    assert "slack arc" in rotors.message
    d = rotors_solution.secondary.direct  # the grid motion the plan follows
    assert rotors.direct.T == pytest.approx(sec["T_primary"], rel=1e-12)  # the stage's direct: the minimum-T one
    T, N = d.T, len(d.U)
    assert T == pytest.approx(sec["T"], rel=1e-12)
    tm = (np.arange(N) + 0.5) * T / N  # interval midpoints
    u_ref = I_ROLL * 12 * D_ROLL / T**3 * (T / 2 - tm)
    peak = float(np.max(np.abs(u_ref)))
    np.testing.assert_allclose(d.U[:, 1], u_ref, rtol=0, atol=1e-4 * peak)
    # the grid's own optimum, by hand: piecewise-constant u_k = c (T/2 - t_k) with the midpoint
    # rule's sum of h (T/2 - t_k)^2 = T^3/12 (1 - 1/N^2), so c is 1/(1 - 1/N^2) x the continuous slope
    np.testing.assert_allclose(d.U[:, 1], u_ref / (1 - 1 / N**2), rtol=0, atol=1e-6 * peak)
    # its integral of (u / Qmax)^2 dt: closed form 12 I^2 d^2 / (T^3 Qmax^2), the grid's x 1/(1 - 1/N^2)
    assert sec["value"] == pytest.approx(12 * (I_ROLL * D_ROLL) ** 2 / (T**3 * 100) / (1 - 1 / N**2), rel=1e-6)


def test_rotors_plan_follows_the_second_solve_and_keeps_T(rotors):
    # the plan is the second solve's path re-timed: the minimum-energy rest-to-rest motion of the
    # roll joint is the cubic q(t) = d (3 s^2 - 2 s^3), s = t / T (the integral of the linear torque
    # above); T still within 1e-4 above T* = 2 sqrt(d I / Qmax) of the yaw joint (closed form) and
    # the goal reached
    T_star = 2 * np.sqrt(1.0 * 2.36 / 10)
    T = rotors.summary["T_star"]
    assert T_star * (1 - 1e-9) <= T <= T_star * (1 + 1e-4)
    plan = rotors.plan.trajectory
    s = plan.t / T
    np.testing.assert_allclose(plan.q[:, 1], D_ROLL * (3 * s**2 - 2 * s**3), rtol=0, atol=1e-4 * D_ROLL)
    np.testing.assert_allclose(rotors.plan.q[-1], [1.0, 0.1], rtol=0, atol=1e-9)


def test_shooting_transcription_gets_the_same_second_solve():
    # ROTORS on the shooting transcription: the second solve needs the minimum T of its own
    # (collocation) transcription first; the same minimum-energy roll motion as on collocation (the
    # closed form above, to the grid's 1 / N^2)
    import copy

    spec = copy.deepcopy(ROTORS)
    spec["config"]["optimal"]["transcription"] = "shooting"
    sol = _solution(spec)
    assert sol.direct.A is None  # the direct solution is a shooting one ...
    d = sol.secondary.direct     # ... the second solve's a collocation one, with its own minimum T
    T, N = d.T, len(d.U)
    assert d.A is not None and sol.secondary.probes[0].kind == "slack"
    tm = (np.arange(N) + 0.5) * T / N
    u_ref = I_ROLL * 12 * D_ROLL / T**3 * (T / 2 - tm)
    np.testing.assert_allclose(d.U[:, 1], u_ref / (1 - 1 / N**2), rtol=0, atol=1e-6 * float(np.max(np.abs(u_ref))))


def test_arc_kind_rule_by_hand():
    from pipeline.optimal.secondary import SLACK_TOL, _kind

    assert _kind(30.0, 29.9) == "slack"                    # large, and does not shrink with the room
    assert _kind(9e-4, 2e-8) == "singular"                 # shrinks (a UR5 task's shoulder, measured)
    assert _kind(0.5, 0.2) == "singular"                   # more than halved: unique in the limit
    assert _kind(SLACK_TOL / 2, SLACK_TOL / 2) == "singular or slack"  # small and not shrinking: undecided
    assert _kind(float("nan"), 1.0) == "singular or slack"  # a probe failed


def test_position_integral_objectives_and_state_bounds_by_hand():
    from pipeline.optimal.direct import FixedTimeObjective
    from pipeline.optimal.secondary import position_integral, state_bounds
    from pipeline.optimal.structure import MotionTask

    inf = np.inf
    assert state_bounds(MotionTask.of([0, 0, 0, 0], [1, 1, 0, 0], [1, 1])) is None
    lo, hi = state_bounds(MotionTask.of([0, 0, 0, 0], [1, 1, 0, 0], [1, 1], vel=[2, 3], pos=[[-1, 4], [-inf, inf]]))
    np.testing.assert_array_equal(lo, [-1, -inf, -2, -3])
    np.testing.assert_array_equal(hi, [4, inf, 2, 3])

    # q = t on [0, 2] with N = 4: trapezoidal integral exact for a line, 2 (hand)
    t = np.linspace(0, 2, 5)
    d = DirectSolution(2.0, t, np.c_[t, np.ones(5)], np.zeros((4, 1)), 1, "ok", 0.0, True)
    assert position_integral(d, 0) == pytest.approx(2.0, rel=1e-15)
    with pytest.raises(ValueError, match="unknown objective 'jerk'"):
        FixedTimeObjective("jerk", (0,)).expression(None, None, 4)


# ---- within velocity limits (optimal.arcs.detect_arcs) -----------------------------------------
def test_detect_arcs_a_cruise_is_no_interior_arc_but_a_free_end_is():
    # by hand, N = 11, h = 0.1: intervals 2-5 have both nodes on the velocity limit 1 (a cruise,
    # torque interior but on a state arc: no interior arc); intervals 8-10 are interior for 3 > 2
    # intervals after a bang: the arc [0.8, 1.1] s
    from pipeline.optimal.arcs import detect_arcs

    qd = np.array([0, 0.5, 1, 1, 1, 1, 1, 0.5, 0, 0, 0, 0], float)
    U = np.array([1, 1, 0, 0, 0, 0, -1, -1, 0.3, 0.3, 0.3], float)[:, None]
    d = DirectSolution(1.1, np.linspace(0, 1.1, 12), np.c_[np.zeros(12), qd], U, 1, "ok", 0.0, True)
    st = detect_arcs(d, [1.0], [1.0], None, sat_tol=1e-3, max_transition=2, names=["j"])
    assert [(a.joint, a.index) for a in st.interior] == [("j", 0)]
    assert (st.interior[0].t0, st.interior[0].t1) == pytest.approx((0.8, 1.1), rel=0, abs=1e-12)


def test_velocity_limited_rotors_name_the_free_roll_joint():
    # ROTORS with the yaw joint within 1 rad/s (accelerate, cruise on the limit, brake: a state arc,
    # no interior arc) and the roll joint free (never at a limit: one arc over the whole motion)
    import copy

    spec = copy.deepcopy(ROTORS)
    spec["robot"]["velocity_limits"] = [1.0, 100.0]
    opt = pipeline.run(pipeline.load(spec), stages=["optimal"]).stages["optimal"]
    arcs = opt.summary["interior_arcs"]
    assert [a["joint"] for a in arcs] == ["q2"] and arcs[0]["fraction_of_T"] == pytest.approx(1.0, abs=1e-12)
    assert "joint q2 interior on [0, " in opt.message and [r[0] for r in opt.tables["interior arcs"][1]] == ["q2"]


# ---- TimeOptimal.interior_step's branches, with the solves replaced -----------------------------
def _step(monkeypatch, before, after, fail=False):
    import pipeline.optimal.solve as solve_mod
    from pipeline.optimal.secondary import Probe, Secondary
    from pipeline.spec.faults import SolverError

    p = pipeline.load(ROTORS)
    s = solve_mod.TimeOptimal(p.robot, p.limits, p.x0, p.xf, p.config.optimal, p.config.simulate, cubic=False)
    primary = _direct(np.ones((4, 2)))
    primary = DirectSolution(1.0, primary.t, primary.X, primary.U, 1, "ok", 0.0, True, np.zeros((4, 2, 2)))
    second = DirectSolution(1.000001, primary.t, primary.X, primary.U, 1, "ok", 0.0, True, np.zeros((4, 2, 2)))
    found = iter([before, after])
    monkeypatch.setattr(s, "interior_arcs", lambda d: next(found))

    def hierarchical(*a, **k):
        if fail:
            raise SolverError("IPOPT Infeasible_Problem_Detected")
        return Secondary(second, 1.0, 1e-6, (1,), 0.5, (Probe(1, "q2", 2.0, 2.0, "slack"),))

    monkeypatch.setattr(solve_mod, "hierarchical", hierarchical)
    notes: list[str] = []
    return (*s.interior_step(primary, notes), notes, primary, second)


def test_interior_step_reports_the_arcs_of_the_motion_it_reports(monkeypatch):
    arc = InteriorArc(1, "q2", 0.0, 1.0, 1.0)
    d, arcs, notes, primary, second = _step(monkeypatch, (arc,), (arc,))
    assert d is second and arcs == (InteriorArc(1, "q2", 0.0, 1.0, 1.0, "slack"),)
    assert notes[0].startswith("interior arcs on the 4-interval grid: joint q2 interior on [0, 1] s (100 % of T): "
                               "slack arc; the plan is the motion of least")
    # the second solve's motion has no arc left: none is reported, the direct one's are named as gone
    d, arcs, notes, primary, second = _step(monkeypatch, (arc,), ())
    assert d is second and arcs == () and "are gone from the motion of least" in notes[0]
    # the second solve fails: the direct motion and its arcs are kept, and the note says so
    d, arcs, notes, primary, second = _step(monkeypatch, (arc,), (), fail=True)
    assert d is primary and arcs == (arc,) and "the secondary solve failed (IPOPT Infeasible" in notes[0]


def test_second_solve_within_velocity_limits_for_the_state_limited_stage_to_reuse():
    # issue 31 asks the same question within velocity limits: hierarchical() with state bounds on
    # the state-limited stage's own grid solution (ROTORS, yaw within 1 rad/s: T* = d / v + v / a,
    # a = Qmax / I, closed form). The roll joint's speed (peak 1.5 d / T = 0.12 rad/s) is far below
    # its 100 rad/s, so its minimum-energy motion is the free rotor's, as without the limits
    import copy

    from pipeline.optimal.secondary import FixedTimeSettings, hierarchical
    from pipeline.optimal.structure import MotionTask

    spec = copy.deepcopy(ROTORS)
    spec["robot"]["velocity_limits"] = [1.0, 100.0]
    p = pipeline.load(spec)
    primary = pipeline.run(p, stages=["optimal"]).stages["optimal"].direct
    assert primary.T == pytest.approx(1.0 / 1.0 + 1.0 / (10 / 2.36), rel=1e-3)
    task = MotionTask.of(p.x0, p.xf, p.limits, vel=[1.0, 100.0])
    sec = hierarchical(p.robot, task, primary, [InteriorArc(1, "q2", 0.0, primary.T, primary.T)],
                       FixedTimeSettings(1e-8, 3000))
    d = sec.direct
    assert np.max(np.abs(d.X[:, 2])) <= 1.0 + 1e-8 and sec.probes[0].kind == "slack"
    # the stage's solution is on its refined mesh (optimal.mesh), not uniform: the closed form at each
    # interval's midpoint, within the grid error the uniform case shows (u_ref / (1 - 1/N^2): 1/N^2
    # relative) taken at the mesh's longest interval, h_max / T in place of 1 / N, doubled
    T, h = d.T, np.diff(d.t)
    tm = d.t[:-1] + h / 2
    u_ref = I_ROLL * 12 * D_ROLL / T**3 * (T / 2 - tm)
    peak = float(np.max(np.abs(u_ref)))
    np.testing.assert_allclose(d.U[:, 1], u_ref, rtol=0, atol=2 * (h.max() / T) ** 2 * peak)


def test_second_solve_resolved_on_a_mesh_split_where_its_motion_needs_it():
    # optimal.secondary.resolved, its mechanism: a second solve on a coarse uniform grid (exercise
    # 8's 2R arm, 12 intervals: the switches fall inside intervals, defects far above 1e-2; ROTORS
    # would not do, its constant inertia makes the collocation exact) is split where its own motion's
    # defect exceeds defect_tol and solved again at the same fixed T. Each mesh is recorded with its
    # largest defect (recomputed here by interval_defects), the defect falls, T is unchanged, the
    # limits hold at every node and the motion still starts and ends where the task says
    from pipeline.optimal.direct import CollocationOCP
    from pipeline.optimal.mesh import interval_defects
    from pipeline.optimal.secondary import FixedTimeSettings, hierarchical, resolved
    from pipeline.optimal.structure import MotionTask

    p = pipeline.load(PROBLEMS / "exercise_08.yaml")
    task = MotionTask.of(p.x0, p.xf, p.limits)
    ocp = CollocationOCP(p.robot, p.limits, N=12, tol=1e-10, max_iter=500)
    s = np.linspace(0, 1, 13)[:, None]
    X0 = np.hstack([p.x0[:2] + s * (p.xf[:2] - p.x0[:2]), np.zeros((13, 2))])
    primary = ocp.solve(p.x0, p.xf, 0.5, X0, np.zeros((12, 2)))
    assert primary.success
    settings = FixedTimeSettings(1e-8, 3000, probe=False)
    sec = hierarchical(p.robot, task, primary, [InteriorArc(1, "q2", 0.0, primary.T, primary.T)], settings)
    first = float(np.max(interval_defects(p.robot, sec.direct, p.limits)))
    assert first > 1e-2
    out = resolved(p.robot, task, sec, settings, 1e-2)
    d = out.direct
    assert out.meshes[0] == (12, pytest.approx(first, rel=1e-12)) and len(out.meshes) >= 2
    assert out.meshes[-1][0] == len(d.U) > 12 and out.meshes[-1][1] < first
    assert out.meshes[-1][1] == pytest.approx(float(np.max(interval_defects(p.robot, d, p.limits))), rel=1e-12)
    assert d.T == sec.direct.T and np.all(np.abs(d.U) <= np.asarray(p.limits) * (1 + 1e-7))
    np.testing.assert_allclose(d.X[0], p.x0, atol=1e-9)
    np.testing.assert_allclose(d.X[-1], p.xf, atol=1e-9)


def test_resolved_solves_the_minimum_time_problem_where_the_fixed_T_is_infeasible(monkeypatch):
    # secondary.resolved's other branch, with the solves replaced by recorders: on the split mesh the
    # fixed T is infeasible (the shipped Panda: IPOPT Infeasible_Problem_Detected on 112 intervals),
    # so the minimum-time problem is solved there (unregularised) and the second solve held at its
    # T (1 + eps); T_mesh_primary records it, and the certificate's mesh gap takes |T_mesh_primary - T|
    from pipeline.optimal import mesh as M
    from pipeline.optimal import secondary as S
    from pipeline.spec.faults import SolverError

    calls = []
    first = DirectSolution(1.0, np.linspace(0, 1.0, 3), np.zeros((3, 2)), np.zeros((2, 1)), 5, "ok", 0.0, True,
                           np.zeros((2, 2, 1)))

    def fixed(robot, task, guess, T, objective, settings):
        calls.append(("fixed", len(guess.U), T))
        if len(calls) == 1:
            raise SolverError("IPOPT Infeasible_Problem_Detected")
        return replace(guess, T=T, t=guess.t / guess.T * T)

    def primary(robot, task, sb, guess, T0, fractions, s):
        calls.append(("primary", len(fractions), s.regularization))
        X, U, A = guess
        return DirectSolution(1.002, np.concatenate([[0.0], np.cumsum(fractions)]) * 1.002, X, U, 9, "ok", 0.0,
                              True, A), 1e-9

    defects = iter([np.array([0.05, 0.0]), np.array([0.0, 0.0, 0.0])])
    monkeypatch.setattr(S, "fixed_time_solve", fixed)
    monkeypatch.setattr(M, "solve_on", primary)
    monkeypatch.setattr(M, "interval_defects", lambda *a, **k: next(defects))
    monkeypatch.setattr(M, "sampled_with_accelerations",
                        lambda robot, d, t: (np.zeros((len(t), 2)), np.zeros((len(t) - 1, 1)), np.zeros((len(t) - 1, 2, 1))))
    sec = S.Secondary(first, 1.0, 1e-6, (0,), 0.0, ())
    task = S.MotionTask.of([0.0, 0.0], [1.0, 0.0], [2.0])
    out = S.resolved(None, task, sec, S.FixedTimeSettings(1e-8, 3000), 1e-2)
    # the defect 0.05 splits interval 0 in ceil(sqrt(5)) = 3: a 4-interval mesh
    assert calls == [("fixed", 4, 1.0), ("primary", 4, 0.0), ("fixed", 4, pytest.approx(1.002 * (1 + 1e-6)))]
    assert out.T_mesh_primary == 1.002 and out.direct.T == pytest.approx(1.002 * (1 + 1e-6))
    assert out.meshes == ((2, 0.05), (4, 0.0))
    assert out.to_summary(["q1"])["T_mesh_primary"] == 1.002
