"""One entry point for every simulated run of the stages (plan, open-loop replay, tracking),
dispatching to the compiled CasADi/CVODES path or the scipy DOP853 path (``simulate.backend``):
:func:`simulate_law` runs a Law (pipeline.control.settings) and returns a LawRun (the trajectory
and, for law qp, the OSQP statistics); :func:`run_law` is its trajectory alone.

The two backends share no integration code: the scipy path calls the controller from Python
(pipeline.sim.scipy_backend, pipeline.control.laws.TrackingController), the compiled path builds one
CasADi ODE of plant + plan + law (pipeline.sim.casadi_backend). Tests run both and compare.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.control.laws import TrackingController
from pipeline.control.qp import QPController
from pipeline.control.settings import Law
from pipeline.sim.casadi_backend import ClosedLoop, closed_loop, integrate
from pipeline.sim.digital import SampledController, sample_breaks, simulate_sampled
from pipeline.sim.plan import Plan
from pipeline.sim.scipy_backend import Controller, OpenLoop, simulate
from pipeline.sim.settings import Integration, OnMujoco
from pipeline.sim.trajectory import Trajectory
from pipeline.util.jsonify import per_joint


@dataclass(frozen=True)
class LawRun:
    """One simulated run: its Trajectory (sampled on the plan's pieces) and, for law qp, the
    OSQP statistics of its controller (pipeline.control.qp.QPController.stats), else None."""

    trajectory: Trajectory
    qp_stats: dict | None = None


def simulate_law(plant, model, plan: Plan, law: Law, x0, sim, *, label: str = "", ee: bool = True) -> LawRun:
    """Simulate ``plant`` from ``x0`` (2n,) under ``law`` tracking ``plan`` (its ReferenceModel for
    the compiled backend; its schedule Q_c and dense trajectory for the scipy backend), the
    controller using the nominal ``model``; ``sim`` is config.simulate.

    Law qp (OSQP called from Python, pipeline.control.qp) always runs on the scipy path, whatever
    ``sim.backend``. A sampled law (``law.sampling``) is held between samples (pipeline.sim.digital),
    on its fixed-step path (``sim.sampled == 'fixed'``: each held-torque interval by DOP853 steps
    <= 1 ms) or on the scipy path. ``ee=False`` skips the end-effector path on the compiled path
    (the sweep's lean runs; the joint-space answers do not change).

    A ``plant`` wrapped in OnMujoco (pipeline.sim.settings) runs on MuJoCo's model of its robot
    (pipeline.sim.mujoco_plant.simulate_mujoco: fixed steps landing on every break), under the
    scipy path's controller (the same callbacks, sampled laws included) on the same output samples.
    """
    ref = plan.reference
    steps = Integration.of(sim)
    mujoco = isinstance(plant, OnMujoco)
    if not mujoco and sim.backend == "casadi" and law.kind != "qp" and law.sampling is None:
        cl = compiled_loop(plan, plant, model, law)
        y0 = np.concatenate([np.asarray(x0, float), ref.z0, np.zeros(cl.n_int)])
        traj, _ = integrate(cl, y0, ref.breaks, ref.params, steps, label=label, robot_for_ee=plant if ee else None,
                            theta=plant.theta() if cl.n_theta else None)
        return LawRun(traj)
    ctrl = _controller(model, plan, law)
    breaks = ref.breaks
    if law.sampling is not None:
        breaks, is_sample = sample_breaks(ref.breaks, law.sampling.rate)
        ctrl = SampledController(ctrl, ref.breaks, breaks, is_sample, law.sampling)
    if mujoco:
        from pipeline.sim.mujoco_plant import simulate_mujoco  # imports mujoco: only when asked for

        traj = simulate_mujoco(plant.robot, x0, breaks, ctrl, plant.settings, samples=sim.samples, label=label)
    elif isinstance(ctrl, SampledController) and sim.sampled == "fixed":
        traj = simulate_sampled(plant, x0, breaks, ctrl, samples=sim.samples, label=label)
    else:
        traj = simulate(plant, x0, breaks, ctrl, steps, label=label)
    inner = ctrl.inner if isinstance(ctrl, SampledController) else ctrl
    return LawRun(traj, inner.stats() if isinstance(inner, QPController) else None)


def run_law(plant, model, plan: Plan, law: Law | str = "open_loop", *, x0, sim, label: str = "",
            rtol: float | None = None) -> Trajectory:
    """The Trajectory of :func:`simulate_law` (``law`` a Law, or a kind without settings such as
    'open_loop'); ``rtol`` overrides ``sim.rtol`` (the plan's own verification runs tighter)."""
    if rtol is not None:
        sim = sim.model_copy(update={"rtol": rtol})
    return simulate_law(plant, model, plan, Law(law) if isinstance(law, str) else law, x0, sim, label=label).trajectory


def _controller(model, plan: Plan, law: Law) -> Controller:
    """The scipy path's continuous controller of ``law``."""
    if law.kind == "open_loop":
        return OpenLoop(plan.schedule)
    if law.kind == "qp":  # sampled: the plan is read at the samples; continuous: integrated beside the plant
        return QPController(model, plan.trajectory, law, reference_model=None if law.sampling else plan.reference)
    return TrackingController(law, model, plan.trajectory, plan.schedule)


def compiled_loop(plan: Plan, plant, model, law: Law) -> ClosedLoop:
    """The compiled loop of ``law`` around ``plan``; a parametric plant's loop is built once per
    plan and reused for every plant of its class (its integrators too), as a sweep needs."""
    if plant.parametric_fd() is None:
        return closed_loop(plant, model, plan.reference, law)

    def key(v):
        return None if v is None else tuple(np.atleast_1d(np.asarray(v, float)).tolist())

    g = law.gains
    k = (type(plant), law.kind, key(g.kP), key(g.kD), key(g.kI), key(law.limits), bool(law.saturate))
    if k not in plan.loops:
        plan.loops[k] = closed_loop(plant, model, plan.reference, law)
    return plan.loops[k]


def final_errors(run, plan, plant, model) -> dict:
    """Errors at T of ``run`` against ``plan`` (actual - desired; both Trajectory on the same breaks)."""
    q, qd = run.final()
    qdes, qddes = plan.final()
    out = {"final_error_q": per_joint(q - qdes), "final_error_qd": per_joint(qd - qddes)}
    if plant.has_ee and plant.nq > 1:
        e = [float(v) for v in plant.ee(q) - model.ee(qdes)]
        # planar arms answer in the x-y plane; spatial ones with the end-effector frame's origin (3,)
        out["final_error_xy" if len(e) == 2 else "final_error_ee"] = e
    return out


def error_curves(run, plan) -> np.ndarray:
    """e(t) = q - q_d at the run's samples, shape (N, n)."""
    if run.t.shape == plan.t.shape and np.allclose(run.t, plan.t, rtol=0, atol=1e-12):
        return run.q - plan.q
    return run.q - np.array([plan.at(t)[0] for t in run.t])


