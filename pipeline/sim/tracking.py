"""The controller kernel: one controller of the track stage on one plant (or on a stack of
plants of one class), the same code for ``pipeline run`` and for both paths of ``pipeline sweep``.

:func:`track_controller` turns a controller spec into a Law (its gains, limits, sampling, law qp's
velocity rows), simulates it from the track stage's initial state and returns a ControllerRun:
the final state, the peak torque and, for law qp, the OSQP statistics. :func:`track_all` runs
every controller of a track spec, a failed one recorded as a ControllerFailure (the others still
run). :func:`track_stacked` is the sweep's stacked form of :func:`track_controller` for the
compiled continuous laws (pipeline.sim.batch).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.control.laws import law_of
from pipeline.control.settings import Law
from pipeline.sim.batch import integrate_batch, peaks_batch
from pipeline.sim.plan import Plan
from pipeline.sim.runs import compiled_loop, simulate_law
from pipeline.sim.settings import Integration
from pipeline.sim.trajectory import Trajectory, peak_abs_torque
from pipeline.spec.faults import SolverError

SATURATED_STACK = 4    # a saturated loop's kinks shorten the shared steps: fewer plants per stack


@dataclass(frozen=True, eq=False)
class Tracking:
    """What every controller of a problem shares besides the plan and the plant.

    Attributes
    ----------
    sim : SimulateConfig       config.simulate (backend, tolerances, samples, sampled path)
    limits : (n,) or None      the robot's torque limits (N m, N)
    velocity_limits : (n,) or None   the robot's velocity limits, for law qp's rows
    ee : bool                  sample the end-effector path (False: the sweep's lean runs)
    """

    sim: object
    limits: np.ndarray | None = None
    velocity_limits: np.ndarray | None = None
    ee: bool = True


@dataclass(frozen=True, eq=False)
class ControllerRun:
    """One controller on one plant.

    Attributes
    ----------
    name : str                  the controller's name in the problem
    law : Law                   what ran (kind, gains, limits, sampling)
    label, description : str    the run's label (plots, messages) and its law in words (report)
    q_final, qd_final : (n,)    the plant's state at T (rad, rad/s; m, m/s)
    peak_torque : (n,)          max_t |Q_i(t)| (N m, N), refined between samples (peak_abs_torque)
    trajectory : Trajectory or None   the run sampled on its pieces (None on the stacked path)
    qp_stats : dict or None     law qp: OSQP calls, iterations, solve times (QPController.stats)
    """

    name: str
    law: Law
    label: str
    description: str
    q_final: np.ndarray
    qd_final: np.ndarray
    peak_torque: np.ndarray
    trajectory: Trajectory | None = None
    qp_stats: dict | None = None


@dataclass(frozen=True)
class ControllerFailure:
    """A controller whose run failed (SolverError): its name, law in words and the reason."""

    name: str
    description: str
    message: str


def describe(c) -> tuple[str, str]:
    """(description, run label) of controller spec ``c``."""
    desc = c.law + (", saturated" if c.saturate else "") + (" (OSQP, |Q| <= limits)" if c.law == "qp" else "")
    if c.rate is not None:
        desc += f", {c.rate:g} Hz ZOH" + (f", delay {c.delay}" if c.delay else "") + (
            f", noise {c.noise.std:g}" if c.noise else "")
    label = c.name if c.name == c.law else f"{c.name} ({desc})"
    if c.name == c.law and c.saturate:
        label = f"{c.name} (saturated)"
    return desc, label


def clip_bound(law: Law) -> np.ndarray | None:
    """The limits a run of ``law`` meets exactly (its torque clipped to them), or None: for
    peak_abs_torque, which needs not refine a peak already at the limit."""
    return np.asarray(law.limits, float) if law.saturate and law.kind != "qp" and law.limits is not None else None


def initial_state(x0: np.ndarray, spec) -> np.ndarray:
    """The track stage's initial state (2n,): the task's ``x0`` plus the track spec's
    ``initial_error`` (on q) and ``initial_error_qd`` (on qd), when given."""
    n = len(x0) // 2
    x = np.asarray(x0, float).copy()
    if spec.initial_error is not None:
        x[:n] += np.asarray(spec.initial_error, float)
    if spec.initial_error_qd is not None:
        x[n:] += np.asarray(spec.initial_error_qd, float)
    return x


def track_controller(plant, model, plan: Plan, c, x0: np.ndarray, setup: Tracking, *,
                     label: str | None = None) -> ControllerRun:
    """Controller spec ``c`` (pipeline.spec.schema.ControllerSpec) tracking ``plan`` on ``plant``
    from ``x0`` (2n,), the law using the nominal ``model``. ``label`` overrides the run's label.

    Raises SolverError when the run fails (law qp without torque limits included)."""
    desc, own = describe(c)
    label = own if label is None else label
    law = law_of(c, model.nq, setup.limits, setup.velocity_limits)
    run = simulate_law(plant, model, plan, law, x0, setup.sim, label=label, ee=setup.ee)
    traj = run.trajectory
    q, qd = traj.final()
    return ControllerRun(c.name, law, label, desc, q, qd, np.asarray(peak_abs_torque(traj, clip_bound(law)), float),
                         traj, run.qp_stats)


def track_all(plant, model, plan: Plan, spec, x0: np.ndarray,
              setup: Tracking) -> list[ControllerRun | ControllerFailure]:
    """Every controller of track spec ``spec`` from the track stage's initial state
    (:func:`initial_state` of ``x0``), in the spec's order; a controller that fails is recorded
    as a ControllerFailure and the others still run."""
    x = initial_state(x0, spec)
    out: list[ControllerRun | ControllerFailure] = []
    for c in spec.controllers:
        try:
            out.append(track_controller(plant, model, plan, c, x, setup))
        except SolverError as exc:
            out.append(ControllerFailure(c.name, describe(c)[0], str(exc)))
    return out


@dataclass(frozen=True, eq=False)
class StackedRuns:
    """K plants under one compiled loop: q(T), qd(T) (K, n) and the peak torques (K, n) or None."""

    q_final: np.ndarray
    qd_final: np.ndarray
    peak_torque: np.ndarray | None


def stackable(c) -> bool:
    """Whether controller spec ``c`` runs on the stacked path (a continuous compiled law)."""
    return c.law != "qp" and c.rate is None


def run_stacked(plants: list, model, plan: Plan, law: Law, x0: np.ndarray, sim, stack: int, *,
                peaks: bool = True) -> StackedRuns:
    """Every plant of ``plants`` (one parametric class) under the compiled loop of ``law``, ``stack``
    plants per CVODES problem (at most SATURATED_STACK when saturated); ``peaks=False`` skips the
    torques (a replay, whose final state alone is wanted)."""
    ref = plan.reference
    cl = compiled_loop(plan, plants[0], model, law)
    y0 = np.concatenate([np.asarray(x0, float), ref.z0, np.zeros(cl.n_int)])
    size = min(SATURATED_STACK, stack) if law.saturate else stack
    steps = Integration.of(sim)
    qs, qds, pks = [], [], []
    for s in range(0, len(plants), size):
        th = np.array([p.theta() for p in plants[s:s + size]])
        run = integrate_batch(cl, y0, ref.breaks, ref.params, th, steps, torques=peaks, pad_to=size)
        q, qd = run.final()
        qs.append(q)
        qds.append(qd)
        if peaks:
            pks.append(peaks_batch(cl, run, ref.breaks, clip_bound(law), steps, pad_to=size))
    return StackedRuns(np.vstack(qs), np.vstack(qds), np.vstack(pks) if peaks else None)


def track_stacked(plants: list, model, plan: Plan, c, x0: np.ndarray, setup: Tracking,
                  stack: int) -> list[ControllerRun]:
    """:func:`track_controller` of a stackable controller spec ``c`` on every plant of ``plants``
    (one parametric class), ``stack`` plants per CVODES problem (pipeline.sim.batch): the values
    equal single runs to within the tolerances (a stack of one: to the bit). No trajectories."""
    desc, label = describe(c)
    law = law_of(c, model.nq, setup.limits, setup.velocity_limits)
    runs = run_stacked(plants, model, plan, law, x0, setup.sim, stack)
    assert runs.peak_torque is not None
    return [ControllerRun(c.name, law, label, desc, runs.q_final[u], runs.qd_final[u], runs.peak_torque[u])
            for u in range(len(plants))]
