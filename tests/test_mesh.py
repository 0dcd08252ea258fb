"""Mesh refinement of a collocation solution (optimal.mesh) and the non-uniform collocation mesh it
needs (optimal.direct.CollocationOCP ``fractions``), against closed forms and values by hand."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.optimal.direct import CollocationOCP, CollocationOptions, mesh_fractions
from pipeline.optimal.mesh import (
    MeshSettings,
    interval_defects,
    junctions,
    refine_mesh,
    sampled,
    sampled_with_accelerations,
    split_counts,
    split_mesh,
)
from pipeline.optimal.structure import MotionTask
from pipeline.robots.registry import build_robot


def _mass(m=1.0):
    """A unit mass (mass-spring-damper without spring and damper): a double integrator m q'' = Q."""
    return build_robot("mass_spring_damper", {"m": m, "c": 0.0, "k": 0.0})


def _rest_to_rest(ocp, d=1.0, T0=2.5):
    x0, xf = np.array([0.0, 0.0]), np.array([d, 0.0])
    N = ocp.N
    s = np.linspace(0, 1, N + 1)
    X = np.column_stack([d * s, np.full(N + 1, d / T0)])
    return ocp.solve(x0, xf, T0, X, np.zeros((N, 1)))


def test_fractions_normalised_and_checked():
    np.testing.assert_allclose(mesh_fractions([1, 1, 2], 3), [0.25, 0.25, 0.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(mesh_fractions(None, 4), [0.25] * 4, rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="3 positive values"):
        mesh_fractions([1, 0, 1], 3)


def test_a_node_on_the_switch_gives_the_bang_bang_time_exactly():
    # double integrator, |Q| <= 1, m = 1, rest to rest over d = 1: T* = 2 sqrt(d m / Qmax) = 2, the
    # switch at T/2 (closed form). Collocation is exact for it on any interval with constant torque,
    # so a mesh with a node at T/2 gives T* to the solver's tolerance, and a uniform 5-interval mesh
    # (the switch inside interval 3, whose torque is then interior) a longer T
    robot = _mass()
    fr = [0.1, 0.15, 0.25, 0.3, 0.2]  # nodes at 0.1, 0.25, 0.5, 0.8 of T
    d = _rest_to_rest(CollocationOCP(robot, [1.0], N=5, tol=1e-10, max_iter=200, options=CollocationOptions(fr)))
    assert d.success
    np.testing.assert_allclose(d.T, 2.0, rtol=1e-7)
    np.testing.assert_allclose(d.t, 2.0 * np.concatenate([[0], np.cumsum(fr)]), rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(d.U[:, 0], [1, 1, 1, -1, -1], rtol=0, atol=1e-6)  # the switch on node 3
    uniform = _rest_to_rest(CollocationOCP(robot, [1.0], N=5, tol=1e-10, max_iter=200))
    assert uniform.success and uniform.T > 2.0 * (1 + 1e-3)


def test_defect_of_a_cubic_against_its_torque_by_hand():
    # q = t^3 on the nodes 0, 1, 3 of a mass m = 2: qdd = 6 t, so ID = 12 t; with the interval's
    # torque held at its left end's value 12 t_k, the defect at t_k + j h / 6 (j = 1..5) is
    # 12 (t - t_k) / Qmax, largest at j = 5: 12 * 5/6 h / Qmax = 10 h / Qmax (Qmax = 20: h / 2)
    robot = build_robot("mass_spring_damper", {"m": 2.0, "c": 0.0, "k": 0.0})
    t = np.array([0.0, 1.0, 3.0])
    d = SimpleNamespace(t=t, X=np.column_stack([t**3, 3 * t**2]), A=np.array([[[0.0], [6.0]], [[6.0], [18.0]]]),
                        U=np.array([[0.0], [12.0]]))
    np.testing.assert_allclose(interval_defects(robot, d, [20.0]), [0.5, 1.0], rtol=1e-12)
    # a velocity limit of 10: qd = 3 t^2 reaches 3 (1 + 5/6 * 2)^2 = 21.33 in interval 2, 2.08 - 1 = 1.133 over it
    v_ex = 3 * (1 + 5 / 6 * 2) ** 2 / 10 - 1
    np.testing.assert_allclose(interval_defects(robot, d, [20.0], vel=[10.0]), [0.5, max(1.0, v_ex)], rtol=1e-12)


def test_split_counts_and_mesh_by_hand():
    # defect / tol = 0.5, 4, 10, 100 -> 1 (within), ceil(2) = 2, ceil(3.16) = 4 -> capped at 3, capped at 3
    np.testing.assert_array_equal(split_counts(np.array([5e-4, 4e-3, 1e-2, 0.1]), 1e-3, 3), [1, 2, 3, 3])
    np.testing.assert_allclose(split_mesh(np.array([0.0, 1.0, 3.0]), np.array([1, 2])), [0, 1, 2, 3], atol=1e-15)


def test_junctions_flag_torque_jumps_and_velocity_entries():
    # torques 1, 0.99, 0.95, -1 (Qmax 1, sat_tol 0.02): classes +, +, interior, -: junctions between
    # intervals 2|3 and 3|4 flag 2, 3, 4 (0.99 is still a bang); interior chatter 0.5, -0.5, 0.5 is none.
    # node speeds 0, 1, 2, 2, 1 with limit 2: the bound becomes active at node 2 and is left at node 4
    d = SimpleNamespace(U=np.array([[1.0], [0.99], [0.95], [-1.0]]),
                        X=np.array([[0, 0.0], [0, 1.0], [0, 2.0], [0, 2.0], [0, 1.0]]))
    assert junctions(d, [1.0]).tolist() == [False, True, True, True]
    d2 = SimpleNamespace(U=np.array([[1.0], [1.0], [0.95], [0.95]]), X=d.X)
    assert junctions(d2, [1.0]).tolist() == [False, True, True, False]
    assert junctions(d2, [1.0], vel=[2.0]).tolist() == [False, True, True, True]
    chatter = SimpleNamespace(U=np.array([[0.5], [-0.5], [0.5], [-0.5]]), X=d.X)
    assert not junctions(chatter, [1.0]).any()


def test_warm_start_samples_the_old_motion_exactly():
    # a refinement of the mesh: the new nodes are points of the old cubic, torques those of the holder
    t = np.array([0.0, 1.0, 3.0])
    d = SimpleNamespace(t=t, X=np.column_stack([t**3, 3 * t**2]), A=np.array([[[0.0], [6.0]], [[6.0], [18.0]]]),
                        U=np.array([[0.0], [12.0]]))
    robot = _mass()
    tn = np.array([0.0, 0.5, 1.0, 2.0, 3.0])
    X, U = sampled(robot, d, tn)
    np.testing.assert_allclose(X, np.column_stack([tn**3, 3 * tn**2]), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(U[:, 0], [0, 0, 12, 12], atol=0)
    # qdd = 6 t at both ends of each new interval
    _, _, A = sampled_with_accelerations(robot, d, tn)
    np.testing.assert_allclose(A[:, :, 0], [[0, 3], [3, 6], [6, 12], [12, 18]], rtol=1e-13, atol=1e-13)


def test_refine_mesh_converges_on_the_bang_bang_time():
    # the uniform 5-interval mesh of the double integrator misses the switch; refinement halves the
    # intervals next to it until T changes by less than T_tol: the answer approaches T* = 2 (closed
    # form) from above, each mesh no longer than the one before (a refinement contains the coarser mesh's
    # motion), and the history records it
    robot = _mass()
    first = _rest_to_rest(CollocationOCP(robot, [1.0], N=5, tol=1e-10, max_iter=200))
    s = MeshSettings(T_tol=1e-6, max_meshes=12, tol=1e-10)
    d, h = refine_mesh(robot, MotionTask.of([0.0, 0.0], [1.0, 0.0], [1.0]), first, settings=s)
    Ts = [m.T for m in h.steps]
    assert h.converged and "|dT|" in h.reason
    assert all(b <= a * (1 + 1e-9) for a, b in zip(Ts, Ts[1:]))
    # below T* only by IPOPT's bound relaxation (torques up to 1e-8 beyond the limit)
    assert 2.0 * (1 - 1e-7) <= d.T <= 2.0 * (1 + 1e-5)
    assert h.steps[0].intervals == 5 and h.steps[-1].intervals == len(d.U) and len(h.wall_times) == len(h.steps) + 1
    assert h.polish is not None and h.polish.success  # the final mesh re-solved without the regularisation
    summ = h.to_summary()
    assert summ["converged"] and summ["gap"] == abs(h.steps[-1].change) <= 1e-6 * d.T
    assert "wall" not in str(summ)  # timing stays out of the answers


def test_refine_mesh_stops_at_its_caps_and_says_so():
    robot = _mass()
    first = _rest_to_rest(CollocationOCP(robot, [1.0], N=5, tol=1e-10, max_iter=200))
    x0, xf = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    _, h = refine_mesh(robot, MotionTask.of(x0, xf, [1.0]), first, settings=MeshSettings(T_tol=1e-12, max_meshes=2, tol=1e-10))
    assert not h.converged and h.reason.startswith("mesh cap: 2 meshes") and len(h.steps) == 2
    _, h = refine_mesh(robot, MotionTask.of(x0, xf, [1.0]), first, settings=MeshSettings(T_tol=1e-12, max_intervals=6, tol=1e-10))
    assert not h.converged and h.reason.startswith("interval cap") and len(h.steps) == 1


# A planar 2R arm turned by 7.39 rad at the shoulder (benchmarks/corpus.py seed 5, planar_2r-001;
# issue 30 item 3a): on a uniform grid the collocation path needs torques far beyond the limits
# between its nodes where the arm whips through its fastest phase, so any timing of that path
# within the limits is longer than the collocation T (there 7.5 % at N = 120).
ARM_2R = {"title": "2R full turn", "source": "benchmarks/corpus.py seed 5 planar_2r-001",
          "robot": {"model": "planar_2r", "params": {"m1": 1.4617, "m2": 1.974, "l1": 1.3317, "l2": 0.9506},
                    "torque_limits": [138.7711, 39.3835]},
          "task": {"start": {"q": [-0.953517, -0.31331], "qd": [0.0, 0.0]},
                   "goal": {"q": [6.435611, -0.319274], "qd": [0.0, 0.0]}},
          "stages": {"optimal": {}}}


def test_retimed_plan_of_a_refined_mesh_stays_near_the_collocation_time():
    # the cause, measured: TOPP-RA times the *path* optimally, so a re-timing far above the
    # collocation T on a uniform mesh is the path's own error between the nodes (the defect), not the
    # re-timing; on the refined mesh (defects <= 1e-2) the plan is within PLAN_DISTANCE of the
    # collocation T. Every limit is then checked at 4000 instants of the plan by the model's own
    # inverse dynamics, apart from the code's samples (time_scale, the TOPP-RA grid)
    import pipeline
    from pipeline.optimal.direct import initial_guesses
    from pipeline.optimal.state_limited import CollocationMotion, collocation_plan, retimed

    p = pipeline.load(ARM_2R)
    robot, lim = p.robot, np.asarray(p.limits, float)
    ocp = CollocationOCP(robot, lim, N=40, tol=1e-8, max_iter=3000)
    label, T0, X, U = [g for g in initial_guesses(robot, p.x0, p.xf, lim, 40, 2) if g[0] == "G/G"][0]
    first = ocp.solve(p.x0, p.xf, T0, X, U)
    assert first.success
    path_T = retimed(robot, CollocationMotion(robot, first), lim, None).T
    assert path_T > 1.05 * first.T  # the uniform path itself is slow within the limits
    d, h = refine_mesh(robot, MotionTask.of(p.x0, p.xf, lim), first)
    assert h.converged and d.T < first.T
    cand, rT, alpha, _ = collocation_plan(robot, d, MotionTask.of(p.x0, p.xf, lim), 2000, "test")
    PLAN_DISTANCE = 5e-3  # the stated distance of a re-timed plan on a converged mesh (measured 1.7e-3)
    assert d.T <= cand.T <= d.T * (1 + PLAN_DISTANCE)
    assert alpha <= 1 + 1e-3  # the bisected TOPP-RA grid leaves little to the uniform slow-down
    traj = cand.trajectory
    rng = np.random.default_rng(0)
    Q = np.array([robot.inverse_dynamics(*traj.at(t)) for t in rng.uniform(0, cand.T, 4000)])
    assert np.max(np.abs(Q) / lim) <= 1 + 1e-6  # the certificate's limit tolerance (LIMIT_TOL)
    np.testing.assert_allclose(np.concatenate(traj.final()), p.xf, rtol=0, atol=1e-9)


# ---- the certificate of a mesh-refined answer (optimal.state_limited.StateLimitedOptimal.mesh_certificate) ----

def _history(Ts, kkt=1e-10, converged=True, T_tol=1e-4, bias=1e-5):
    from pipeline.optimal.mesh import MeshHistory, MeshStep

    steps = tuple(MeshStep(24 * 2**k, T, T - Ts[k - 1] if k else float("nan"), 1e-3, 0, 10, kkt, bias)
                  for k, T in enumerate(Ts))
    return MeshHistory(steps, converged, "test", MeshSettings(T_tol=T_tol))


def _mesh_solver(history):
    import pipeline
    from pipeline.optimal.records import OptimalTask
    from pipeline.optimal.state_limited import StateLimitedOptimal

    p = pipeline.load("exercise_06")
    task = OptimalTask(p.robot, p.limits, p.x0, p.xf, [10.0], None)
    s = StateLimitedOptimal(task, p.config.optimal.model_copy(update={"goal_tol": 1e-6}), p.config.simulate)
    s.mesh = history
    return s


def test_mesh_certificate_checks_by_hand():
    from pipeline.optimal.state_limited import KKT_TOL, LIMIT_TOL, PLAN_DISTANCE

    # meshes T 1.0100, 1.0002, 1.00001: gap |1.00001 - 1.0002| = 1.9e-4 > 1e-4 x 1.00001 fails; a last
    # step of 5e-5 passes. The plan 1.003 is 3e-3 (relative) above the mesh T 1.0: within PLAN_DISTANCE 5e-3
    traj = SimpleNamespace(Q=np.array([[60.0]]), qd=np.array([[1.0]]), q=np.array([[0.0]]))
    cand = SimpleNamespace(trajectory=traj, miss=0.0, T=1.003)
    coarse, fine = SimpleNamespace(T=1.01, U=np.zeros((24, 1))), SimpleNamespace(T=1.0, U=np.zeros((96, 1)))
    s = _mesh_solver(_history([1.01, 1.00005, 1.0]))
    grids = s.direct_grids(cand, None, coarse, fine)
    assert grids.grid_error_estimate == pytest.approx(5e-5, rel=1e-9)  # the mesh gap, not the two-grid formula
    cert = s.certificate(cand, None, grids)
    assert [c.name for c in cert.checks] == ["limits", "goal", "kkt", "mesh_gap", "regularization", "retiming"]
    assert cert.verified and cert.failed() == []
    res = cert.residuals()
    assert res["mesh_gap"] == pytest.approx(5e-5, rel=1e-9) and res["mesh_gap_tol"] == pytest.approx(1e-4, rel=1e-12)
    assert res["plan_excess_over_mesh_T"] == pytest.approx(3e-3, rel=1e-9) and res["plan_excess_tol"] == PLAN_DISTANCE
    assert res["kkt_tol"] == KKT_TOL and res["limits_tol"] == LIMIT_TOL and res["goal_tol"] == 1e-6
    # the second solve's mesh needed its own minimum-time solve (secondary.resolved): its T 1.0002
    # (1.00008) is 2e-4 (8e-5) above the final mesh's 1.0, which the gap takes (tolerance 1e-4)
    for T2, ok in ((1.0002, False), (1.00008, True)):
        s = _mesh_solver(_history([1.01, 1.00005, 1.0]))
        s.secondary = SimpleNamespace(T_mesh_primary=T2)
        c = s.certificate(cand, None, s.direct_grids(cand, None, coarse, fine))
        assert c.failed() == ([] if ok else ["mesh_gap"]) and c.residuals()["mesh_gap"] == pytest.approx(T2 - 1.0)
    # each failure on its own: the gap, a loop that stopped at a cap, IPOPT's residual, the re-timing
    s = _mesh_solver(_history([1.01, 1.0002, 1.0]))
    assert s.certificate(cand, None, s.direct_grids(cand, None, coarse, fine)).failed() == ["mesh_gap"]
    s = _mesh_solver(_history([1.01, 1.00005, 1.0], converged=False))
    assert s.certificate(cand, None, s.direct_grids(cand, None, coarse, fine)).failed() == ["mesh_gap"]
    s = _mesh_solver(_history([1.01, 1.00005, 1.0], kkt=2e-6))
    assert s.certificate(cand, None, s.direct_grids(cand, None, coarse, fine)).failed() == ["kkt"]
    # not polished: the regularisation's bias bound on T (2e-4) beyond the gap tolerance 1e-4 T = 1e-4.
    # Polished: no bias left in T (the answer is the unregularised problem's, whatever T_regularised - T),
    # but the polished solution's largest defect must lie within the mesh's defect_tol (1e-2 by default)
    from dataclasses import replace

    from pipeline.optimal.mesh import Polish

    h = _history([1.01, 1.00005, 1.0], bias=2e-4)
    s = _mesh_solver(h)
    assert s.certificate(cand, None, s.direct_grids(cand, None, coarse, fine)).failed() == ["regularization"]
    # (the polished motion's own defect, 5e-2 here, is context: the plan follows the secondary motion)
    s = _mesh_solver(replace(h, polish=Polish(1.0, 1.0 - 2e-3, 20, 1e-9, True, 5e-2)))
    s.motion_defect = 5e-3
    c = s.certificate(cand, None, s.direct_grids(cand, None, coarse, fine))
    assert c.verified and c.residuals()["plan_motion_defect"] == 5e-3
    assert c.residuals()["plan_motion_defect_tol"] == MeshSettings().defect_tol
    ctx = dict(c.check("regularization").context)
    assert ctx["T_regularized_minus_T"] == pytest.approx(2e-3, rel=1e-9) and ctx["polished_defect"] == 5e-2
    s = _mesh_solver(replace(h, polish=Polish(1.0, 1.0 - 2e-3, 20, 1e-9, True, 5e-3)))
    s.motion_defect = 2e-2
    assert s.certificate(cand, None, s.direct_grids(cand, None, coarse, fine)).failed() == ["regularization"]
    s = _mesh_solver(replace(h, polish=Polish(1.0, float("nan"), 300, float("nan"), False)))
    assert s.certificate(cand, None, s.direct_grids(cand, None, coarse, fine)).failed() == ["regularization"]
    # not polished, continued: the least converged rung's bias bound (3e-5, 2e-4) against the tolerance
    # 1e-4, and the motion the plan follows resolved by the mesh (5e-3, 2e-2 against defect_tol 1e-2)
    cont = Polish(1.0, float("nan"), 300, 1e-9, False, float("nan"), (0.0, 1e-3, 1e-4, 0.0), 1e-4, 3e-5, 0.99997)
    for bias, defect, ok in ((3e-5, 5e-3, True), (2e-4, 5e-3, False), (3e-5, 2e-2, False)):
        s = _mesh_solver(replace(h, polish=replace(cont, continued_bias_bound=bias)))
        s.motion_defect = defect
        c = s.certificate(cand, None, s.direct_grids(cand, None, coarse, fine))
        assert c.failed() == ([] if ok else ["regularization"]) and c.residuals()["regularization_bias"] == bias
        assert dict(c.check("regularization").context)["continued_to"] == 1e-4
    # a plan from the feasible fallback follows another motion: no defect of it (nan) never passes
    s = _mesh_solver(replace(h, polish=Polish(1.0, 1.0 - 2e-3, 20, 1e-9, True, 5e-3)))
    assert s.certificate(cand, None, s.direct_grids(cand, None, coarse, fine)).failed() == ["regularization"]
    s = _mesh_solver(_history([1.01, 1.00005, 1.0]))
    slow = SimpleNamespace(trajectory=traj, miss=0.0, T=1.006)
    assert s.certificate(slow, None, s.direct_grids(slow, None, coarse, fine)).failed() == ["retiming"]
    # one mesh only (nothing split, not solved here): no gap and no KKT residual, so never verified
    s = _mesh_solver(_history([1.0], kkt=float("nan"), bias=0.0))
    assert s.certificate(cand, None, s.direct_grids(cand, None, coarse, fine)).failed() == ["kkt", "mesh_gap"]


def test_bias_bound_by_hand():
    from pipeline.optimal.mesh import bias_bound

    # two joints, limits 2 and 4; intervals 1/4 and 3/4 of T = 2 with torques (1, 2) and (2, 0):
    # E = 1/4 (0.25 + 0.25) + 3/4 (1 + 0) = 0.875; rho (n - E) T0 = 1e-3 x 1.125 x 0.5
    d = SimpleNamespace(t=np.array([0.0, 0.5, 2.0]), T=2.0, U=np.array([[1.0, 2.0], [2.0, 0.0]]))
    assert bias_bound(d, [2.0, 4.0], 1e-3, 0.5) == pytest.approx(1e-3 * 1.125 * 0.5, rel=1e-12)



def test_continuation_lowers_rho_where_the_unregularised_solve_fails(monkeypatch):
    # solve_on replaced by a recorder that fails without the regularisation and below rho = 1e-4
    # (the shipped UR5's final mesh: IPOPT crawls at rho = 0); each rung warm from the last. The
    # answer is the least rho that converged, its bias bound rho (n - E) T0 (test_bias_bound_by_hand's
    # formula): the one-joint torques 1 on a limit of 2, E = 1/4, (1 - 1/4) x 1e-4 x T0 = 1.5
    from pipeline.optimal import mesh as M

    calls = []

    def fake(robot, task, sb, guess, T0, fractions, s):
        calls.append((s.regularization, T0))
        if s.regularization < 1e-4:
            raise M.SolverError("IPOPT Maximum_Iterations_Exceeded")
        T = 2.0 + s.regularization  # T falls with rho
        return SimpleNamespace(t=np.array([0.0, T]), T=T, U=np.array([[1.0]]), X=None, A=None, iterations=7,
                               wall_time=0.0), 1e-9

    monkeypatch.setattr(M, "solve_on", fake)
    monkeypatch.setattr(M, "interval_defects", lambda *a, **k: np.zeros(1))
    d0 = SimpleNamespace(t=np.array([0.0, 2.01]), T=2.01, U=np.array([[1.0]]), X=None, A=None)
    task = MotionTask.of([0.0, 0.0], [1.0, 0.0], [2.0])
    d, p = M._polished(None, task, None, d0, MeshSettings(regularization=1e-2), [])
    # 0 failed, 1e-5 failed (the ladder stops), then 0 once more from the last converged rung
    assert [r for r, _ in calls] == pytest.approx([0.0, 1e-3, 1e-4, 1e-5, 0.0])
    assert [T0 for _, T0 in calls] == pytest.approx([2.01, 2.01, 2.001, 2.0001, 2.0001])  # each from the last rung
    assert not p.success and p.continued and p.rho == pytest.approx(1e-4) and d.T == pytest.approx(2.0001)
    assert p.continued_bias_bound == pytest.approx(1e-4 * 0.75 * 2.01, rel=1e-12)
    assert p.continuation == pytest.approx((0.0, 1e-3, 1e-4, 1e-5, 0.0))
    h = M.MeshHistory((M.MeshStep(1, 2.01, float("nan"), 0.0, 0, 1, 1e-9, 0.3),), True, "test",
                      MeshSettings(), (), p)
    assert h.bias_bound == p.continued_bias_bound and h.kkt == 1e-9
    # the first unregularised solve fails, every rung after it converges: the last one, rho = 0
    # from rho = 1e-5, is the answer (polished)
    calls.clear()

    def fake2(robot, task, sb, guess, T0, fractions, s):
        if not calls:  # the first solve, rho = 0
            calls.append((s.regularization, T0))
            raise M.SolverError("IPOPT Maximum_Iterations_Exceeded")
        calls.append((s.regularization, T0))
        T = 2.0 + s.regularization
        return SimpleNamespace(t=np.array([0.0, T]), T=T, U=np.array([[1.0]]), X=None, A=None, iterations=7,
                               wall_time=0.0), 1e-9

    monkeypatch.setattr(M, "solve_on", fake2)
    d, p = M._polished(None, task, None, d0, MeshSettings(regularization=1e-2), [])
    assert [r for r, _ in calls] == pytest.approx([0.0, 1e-3, 1e-4, 1e-5, 0.0])
    assert p.success and not p.continued and d.T == 2.0 and p.T == 2.0 and p.continuation[-1] == 0.0

def test_acceleration_secondary_of_a_mass_by_lagrange_multipliers():
    # a mass: collocation holds ID = m a = u at both ends, so the acceleration a_k is constant on each
    # interval (length h_k, midpoint m_k). Rest to rest over d in T: velocity sum h_k a_k = 0, position
    # q(T) = sum h_k a_k (T - m_k) = d; min sum h_k a_k^2 under them (Lagrange): a_k = alpha + beta m_k,
    # alpha and beta from the two constraints (by hand, a 2 x 2 system). On a non-uniform mesh
    from pipeline.optimal.direct import FixedTimeObjective

    robot, d, T = _mass(), 1.0, 2.0
    fr = np.array([0.1, 0.2, 0.3, 0.25, 0.15])
    h = T * fr
    t = T * np.concatenate([[0], np.cumsum(fr)])
    m = t[:-1] + h / 2
    M = np.array([[h.sum(), (h * m).sum()], [(h * (T - m)).sum(), (h * m * (T - m)).sum()]])
    alpha, beta = np.linalg.solve(M, [0.0, d])
    a_ref = alpha + beta * m
    ocp = CollocationOCP(robot, [10.0], N=5, tol=1e-12, max_iter=100,
                         options=CollocationOptions(fr, objective=FixedTimeObjective("acceleration_squared", (0,))))
    X = np.column_stack([d * t / T, np.full(6, d / T)])
    sol = ocp.solve(np.array([0.0, 0.0]), np.array([d, 0.0]), T, X, np.zeros((5, 1)), fixed_T=True)
    assert sol.success and sol.T == pytest.approx(T, rel=1e-14)
    np.testing.assert_allclose(sol.A[:, 0, 0], a_ref, rtol=0, atol=1e-7)
    np.testing.assert_allclose(sol.A[:, 1, 0], a_ref, rtol=0, atol=1e-7)


def test_secondary_objective_is_configurable_and_named():
    import copy

    import pipeline
    from tests.test_collocation_plan import ROTORS

    spec = copy.deepcopy(ROTORS)
    spec["robot"]["velocity_limits"] = [1.0, 100.0]
    spec["stages"]["optimal"]["secondary"] = "acceleration"
    opt = pipeline.run(pipeline.load(spec), stages=["optimal"]).stages["optimal"]
    assert opt.summary["secondary"]["objective"].startswith("integral of (qdd_i / a_i)^2")
    assert "(integral of (qdd_i / a_i)^2" in opt.message
    bad = copy.deepcopy(spec)
    bad["stages"]["optimal"]["secondary"] = "jerk"
    with pytest.raises(pipeline.InputError, match="secondary"):
        pipeline.load(bad)


def test_velocity_arc_figure_draws_each_joint_and_needs_a_plan():
    from pipeline.report.figures import velocity_arcs

    t = np.linspace(0, 1, 50)
    qd = np.column_stack([np.minimum(4 * t, 1.0), 0.5 * np.sin(np.pi * t)])  # joint 1 rides its limit 1 from t = 0.25
    traj = SimpleNamespace(t=t, qd=qd)
    robot = SimpleNamespace(nq=2, joint_names=["a", "b"])
    svg = velocity_arcs({"optimal": SimpleNamespace(ok=True, trajectories={"plan": traj})}, robot, np.array([1.0, 2.0]))
    assert svg is not None and svg.lstrip().startswith("<") and "svg" in svg[:400]
    assert velocity_arcs({"optimal": SimpleNamespace(ok=True, trajectories={})}, robot, np.array([1.0, 2.0])) is None
