"""One entry point for every simulated run of the stages (plan, open-loop replay, tracking),
dispatching to the compiled CasADi/CVODES path or the scipy DOP853 path (``simulate.backend``).

The two backends share no integration code: the scipy path calls the controller from Python
(pipeline.sim.scipy_backend, pipeline.control.laws.TrackingController), the compiled path builds one
CasADi ODE of plant + plan + law (pipeline.sim.casadi_backend). Tests run both and compare.
"""

from __future__ import annotations

import numpy as np

from pipeline.control.laws import TrackingController
from pipeline.control.qp import QPController
from pipeline.sim.casadi_backend import closed_loop, integrate
from pipeline.sim.digital import SampledController, sample_breaks, simulate_sampled
from pipeline.sim.plan import Plan
from pipeline.sim.scipy_backend import Controller, OpenLoop, simulate
from pipeline.util.jsonify import per_joint


def run_law(plant, model, plan: Plan, *, law: str, x0, sim, label: str, gains=(None, None, None), limits=None,
            saturate: bool = False, rtol: float | None = None, info: dict | None = None,
            digital: dict | None = None, ee: bool = True, velocity_limits=None, velocity_horizon: float | None = None):
    """Simulate ``plant`` from ``x0`` under ``law`` tracking ``plan`` (its ReferenceModel for the
    compiled backend; its schedule Q_c and dense trajectory for the scipy backend).

    ``law == 'qp'`` (OSQP called from Python, pipeline.control.qp) always runs on the scipy path,
    whatever ``sim.backend``; its OSQP figures go to ``info['qp']`` when ``info`` is given.
    ``digital = {rate, noise_std, seed, delay}`` (rate in Hz) samples the law with a zero-order
    hold (pipeline.sim.digital), on its fixed-step path (``sim.sampled == 'fixed'``: each held-torque
    interval by DOP853 steps <= 1 ms, pipeline.sim.digital.simulate_sampled) or on the scipy path.

    Returns a Trajectory sampled on the plan's pieces. ``ee=False`` skips the end-effector path
    on the compiled path (the sweep's lean runs; the joint-space answers do not change).
    ``velocity_limits`` (law qp only) adds the QP's velocity rows with horizon ``velocity_horizon``
    (s; default the sample period when digital, else 5 ms).
    """
    rtol = sim.rtol if rtol is None else rtol
    ref = plan.reference
    kP, kD, kI = gains
    if sim.backend == "casadi" and law != "qp" and digital is None:
        cl = _closed_loop(plan, plant, model, law, kP, kD, kI, limits, saturate)
        y0 = np.concatenate([np.asarray(x0, float), ref.z0, np.zeros(cl.n_int)])
        traj, _ = integrate(cl, y0, ref.breaks, ref.params, rtol=rtol, atol=sim.atol, samples=sim.samples,
                            label=label, robot_for_ee=plant if ee else None, theta=plant.theta() if cl.n_theta else None,
                            max_wall_time=sim.max_wall_time)
        return traj
    ctrl: Controller
    if law == "open_loop":
        ctrl = OpenLoop(plan.schedule)
    elif law == "qp":  # sampled: the plan is read at the samples; continuous: integrated beside the plant
        horizon = velocity_horizon or (1.0 / digital["rate"] if digital else 0.005)
        ctrl = QPController(model, plan.trajectory, kP, kD, limits, reference_model=None if digital else ref,
                            velocity_limits=velocity_limits, velocity_horizon=horizon)
    else:
        n = model.nq
        ctrl = TrackingController(law, model, plan.trajectory, plan.schedule, kP, kD,
                                  kI if kI is not None else np.zeros(n), limits, saturate)
    breaks = ref.breaks
    if digital is not None:
        breaks, is_sample = sample_breaks(ref.breaks, digital["rate"])
        ctrl = SampledController(ctrl, ref.breaks, breaks, is_sample, digital["rate"], digital.get("noise_std", 0.0),
                                 digital.get("seed", 0), digital.get("delay", 0))
    if digital is not None and sim.sampled == "fixed":
        traj = simulate_sampled(plant, x0, breaks, ctrl, samples=sim.samples, label=label)
    else:
        traj = simulate(plant, x0, breaks, ctrl, rtol=rtol, atol=sim.atol, method=sim.method,
                        samples=sim.samples, label=label, max_wall_time=sim.max_wall_time)
    inner = ctrl.inner if isinstance(ctrl, SampledController) else ctrl
    if info is not None and isinstance(inner, QPController):
        info["qp"] = inner.stats()
    return traj


def _closed_loop(plan: Plan, plant, model, law, kP, kD, kI, limits, saturate):
    """The compiled loop of ``law`` around ``plan``; a parametric plant's loop is built once per
    plan and reused for every plant of its class (its integrators too), as a sweep needs."""
    if plant.parametric_fd() is None:
        return closed_loop(plant, model, plan.reference, law, kP, kD, kI, limits, saturate)

    def key(v):
        return None if v is None else tuple(np.atleast_1d(np.asarray(v, float)).tolist())

    k = (type(plant), law, key(kP), key(kD), key(kI), key(limits), bool(saturate))
    if k not in plan.loops:
        plan.loops[k] = closed_loop(plant, model, plan.reference, law, kP, kD, kI, limits, saturate)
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


