"""sim.runs on a mass: which integration path a law takes (compiled, scipy, sampled), what its
settings' defaults mean, what the run hands back (end-effector path, OSQP statistics) and that a
parametric plant's loop is compiled once per plan.

The plan is the model m = 2 under a two-piece force; every expected value is either the closed
form of that motion (open loop on the nominal plant) or the same run with the default spelled out.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.control.settings import Gains, Law, Sampling
from pipeline.robots import build_robot
from pipeline.sim import casadi_backend as cb
from pipeline.sim.plan import Plan
from pipeline.sim.runs import run_law, simulate_law
from pipeline.sim.settings import Integration
from pipeline.sim.trajectory import TorqueSchedule
from pipeline.spec.config import SimulateConfig

PD = Gains([50.0], [5.0])

BREAKS, P, X0 = np.array([0.0, 0.4, 1.0]), [1.0, -3.0], [0.1, -0.3]


def _sim(backend="casadi", sampled="fixed"):
    return SimulateConfig(backend=backend, method="DOP853", rtol=1e-11, atol=1e-11, samples=40,
                          max_wall_time=60.0, sampled=sampled)


@pytest.fixture()
def setup():
    model = build_robot("mass_spring_damper", {"m": 2.0})
    schedule = TorqueSchedule(BREAKS, np.array([[p] for p in P]))
    ref = cb.reference_from_schedule(model, schedule, X0)
    cl = cb.closed_loop(model, model, ref, "open_loop")
    traj, _ = cb.integrate(cl, X0 * 2, BREAKS, ref.params, Integration(1e-12, 1e-12, 40), theta=model.theta())
    return model, Plan(traj, schedule, ref)


def _final_exact(m):
    x, v = X0
    for k, (a, b) in enumerate(zip(BREAKS[:-1], BREAKS[1:])):
        h = b - a
        x, v = x + v * h + P[k] * h * h / (2 * m), v + P[k] * h / m
    return x, v


@pytest.mark.parametrize("backend", ["casadi", "scipy"])
def test_open_loop_replay_on_a_heavier_plant_is_the_closed_form(setup, backend):
    model, plan = setup
    run = run_law(model.with_params(m=3.0), model, plan, law="open_loop", x0=X0, sim=_sim(backend), label="replay")
    np.testing.assert_allclose([run.q[-1, 0], run.qd[-1, 0]], _final_exact(3.0), rtol=1e-9, atol=1e-10)
    # the compiled path (casadi, not law qp, not digital) hands on its batched evaluator
    assert (run.span is not None) is (backend == "casadi")
    assert run.ee is not None   # end-effector path by default


def test_lean_run_has_no_end_effector_path(setup):
    model, plan = setup
    run = simulate_law(model, model, plan, Law("pd", PD), X0, _sim(), label="lean", ee=False)
    assert run.trajectory.ee is None and run.qp_stats is None


def test_limits_clip_only_when_saturate_is_asked(setup):
    model, plan = setup
    kw = dict(x0=[0.6, 0.0], sim=_sim(), label="pd")
    free = run_law(model, model, plan, Law("pd", Gains([400.0], [5.0]), np.array([1.0])), **kw)
    clipped = run_law(model, model, plan, Law("pd", Gains([400.0], [5.0]), np.array([1.0]), saturate=True), **kw)
    assert np.max(np.abs(free.Q)) > 100.0                   # 400 * 0.5 at the start
    assert np.max(np.abs(clipped.Q)) <= 1.0


def test_pid_without_an_integral_gain_is_pd_plus_feedforward(setup):
    model, plan = setup
    kw = dict(x0=[0.3, 0.0], sim=_sim("scipy"), label="pid")
    pid = run_law(model.with_params(m=2.5), model, plan, Law("pid", PD), **kw)
    zero = run_law(model.with_params(m=2.5), model, plan, Law("pid", Gains([50.0], [5.0], [0.0])), **kw)
    ff_pd = run_law(model.with_params(m=2.5), model, plan, Law("ff_pd", PD), **kw)
    np.testing.assert_array_equal(pid.q, zero.q)
    np.testing.assert_allclose(pid.q, ff_pd.q, rtol=0, atol=1e-9)


def test_digital_defaults_are_no_noise_seed_0_and_no_delay(setup):
    model, plan = setup
    kw = dict(x0=[0.3, 0.0], sim=_sim(), label="digital")
    bare = run_law(model, model, plan, Law("pd", PD, sampling=Sampling(50.0)), **kw)
    spelled = run_law(model, model, plan, Law("pd", PD, sampling=Sampling(50.0, delay=0, noise_std=0.0, seed=0)), **kw)
    np.testing.assert_array_equal(bare.q, spelled.q)
    noisy = run_law(model, model, plan, Law("pd", PD, sampling=Sampling(50.0, noise_std=1e-3)), **kw)
    seeded = run_law(model, model, plan, Law("pd", PD, sampling=Sampling(50.0, noise_std=1e-3, seed=0)), **kw)
    np.testing.assert_array_equal(noisy.q, seeded.q)
    assert not np.array_equal(noisy.q, bare.q)


def test_a_parametric_plant_class_shares_one_compiled_loop_per_plan(setup):
    model, plan = setup
    kw = dict(x0=X0, sim=_sim(), label="pd")
    run_law(model.with_params(m=2.5), model, plan, Law("pd", PD), **kw)
    assert len(plan.loops) == 1
    loop = next(iter(plan.loops.values()))
    run_law(model.with_params(m=3.5), model, plan, Law("pd", PD), **kw)
    assert len(plan.loops) == 1 and next(iter(plan.loops.values())) is loop
    run_law(model, model, plan, Law("pd", Gains([60.0], [5.0])), **kw)
    assert len(plan.loops) == 2


def test_a_chain_plant_compiles_its_own_loop(setup):
    # a Pinocchio chain has no parametric dynamics: nothing is cached on the plan
    from pipeline.robots.chain import ChainRobot

    model, plan = setup
    chain = ChainRobot.from_spec({"links": [{"type": "prismatic", "axis": "x", "mass": 2.0}], "gravity": [0, -9.81, 0]})
    run = run_law(chain, model, plan, law="open_loop", x0=X0, sim=_sim(), label="chain")
    assert plan.loops == {}
    np.testing.assert_allclose([run.q[-1, 0], run.qd[-1, 0]], _final_exact(2.0), rtol=1e-9, atol=1e-10)


def test_plan_is_immutable(setup):
    import dataclasses

    _, plan = setup
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.verdict = "changed"  # type: ignore[misc]


@pytest.mark.parametrize("sampled, path", [("fixed", "simulate_sampled"), ("adaptive", "simulate")])
def test_digital_runs_take_the_path_the_setting_names(setup, monkeypatch, sampled, path):
    import pipeline.sim.runs as runs

    model, plan = setup
    called = []
    for name in ("simulate_sampled", "simulate"):
        real = getattr(runs, name)
        monkeypatch.setattr(runs, name, lambda *a, _real=real, _name=name, **k: called.append(_name) or _real(*a, **k))
    run_law(model, model, plan, Law("pd", PD, sampling=Sampling(20.0)), x0=X0, sim=_sim(sampled=sampled), label="d")
    assert called == [path]


@pytest.mark.parametrize("sampling, horizon", [(None, 0.005), (Sampling(50.0), 0.02)])
def test_qp_velocity_horizon_defaults_to_the_sample_period_or_5_ms(setup, sampling, horizon):
    model, plan = setup
    law = Law("qp", PD, np.array([10.0]), sampling=sampling, velocity_limits=np.array([5.0]))
    run = simulate_law(model, model, plan, law, X0, _sim(), label="qp")
    # the OSQP statistics come back with the run (law qp only)
    assert run.qp_stats is not None
    assert run.qp_stats["velocity_horizon_s"] == pytest.approx(horizon, rel=1e-15)


def test_a_zero_length_piece_is_skipped_by_every_integrator(setup):
    # two switches at one instant leave a piece of length 0: it adds no samples and changes nothing
    from pipeline.sim import batch
    from pipeline.sim.scipy_backend import OpenLoop, simulate

    model, _ = setup
    dup, plain = np.array([0.0, 0.4, 0.4, 1.0]), np.array([0.0, 0.4, 1.0])
    vals_dup, vals = np.array([[1.0], [7.0], [-3.0]]), np.array([[1.0], [-3.0]])
    out = {}
    for key, br, vals_ in (("dup", dup, vals_dup), ("plain", plain, vals)):
        sched = TorqueSchedule(br, vals_)
        ref = cb.reference_from_schedule(model, sched, X0)
        cl = cb.closed_loop(model, model, ref, "open_loop")
        tr, _ = cb.integrate(cl, X0 * 2, br, ref.params, Integration(1e-12, 1e-12, 40), theta=model.theta())
        sp = simulate(model, X0, br, OpenLoop(sched), Integration(1e-12, 1e-12, 40))
        bt = batch.integrate_batch(cl, X0 * 2, br, ref.params, np.array([model.theta()] * 2),
                                   Integration(1e-12, 1e-12, 40))
        out[key] = (tr, sp, bt)
    for a, b in zip(out["dup"], out["plain"]):
        np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_allclose(out["dup"][0].q[-1], _final_exact(2.0)[:1], rtol=1e-10)
    np.testing.assert_allclose(out["dup"][1].q[-1], _final_exact(2.0)[:1], rtol=1e-10)
    np.testing.assert_allclose(out["dup"][2].Y[0, 0, -1], _final_exact(2.0)[0], rtol=1e-10)


def test_scipy_dense_output_is_the_sampled_motion_with_an_integral_state(setup):
    # PID carries an integral state after [q, qd]: the dense evaluator must split the state as the
    # samples do (q, qd, then the controller's own states) and give the same motion at the sample times
    model, plan = setup
    run = run_law(model.with_params(m=2.5), model, plan, Law("pid", Gains([50.0], [5.0], [20.0])), x0=[0.3, 0.0],
                  sim=_sim("scipy"), label="pid")
    for row in (3, 17, 35):
        piece = run.piece(run.t[row])
        q, qd, qdd = run.dense(run.t[row], piece)
        np.testing.assert_allclose(np.r_[q, qd, qdd], np.r_[run.q[row], run.qd[row], run.qdd[row]], rtol=1e-12,
                                   atol=1e-12)
