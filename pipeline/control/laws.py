"""Tracking laws, each using the NOMINAL model (the controller's belief), never the plant's:

    ctc          Q = D(q) (qdd_d - kD ed - kP e) + H(q, qd) + G(q)                  (15.34)
    pd           Q = -kD ed - kP e                                                   (15.93), (15.9)
    ff_pd        Q = Q_c(t) - kD ed - kP e                                (15.4), (15.8) sign-corrected
    modified_pd  Q = D(q) qdd_d + C(q, qd) qd_d + G(q) - kD ed - kP e               (15.97)
    pid          Q = Q_c(t) - kD ed - kP e - kI int(e) dt                            (15.91)

with e = q - q_d (15.35). The chapter prints (15.91) with ``+ kI int(e)``; for e = q - q_d an
integral term must enter with the sign of the proportional one to act against the error, so the
law here uses ``- kI``. Likewise (15.4)/(15.8) print ``+ kD ed + kP e``, which with e = q - q_d
is positive feedback (it pushes further when the arm lags); ``ff_pd`` uses the stabilising sign.
``saturate`` clips Q to the torque limits (actuator saturation).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from pipeline.control.settings import Gains, Law, Sampling
from pipeline.spec.faults import SolverError


def gains_for(spec, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """kP, kD, kI vectors (n,): from omega, xi by (15.40)-(15.41), or given directly."""
    vec = lambda v: np.full(n, float(v)) if np.isscalar(v) else np.asarray(v, float)  # type: ignore[arg-type]  # noqa: E731
    if spec.omega is not None:
        w, z = vec(spec.omega), vec(spec.xi)
        kP, kD = w**2, 2 * z * w
    else:
        kP, kD = vec(spec.kP), vec(spec.kD if spec.kD is not None else 0.0)
    kI = vec(spec.kI) if spec.kI is not None else np.zeros(n)
    return kP, kD, kI


def law_of(spec, n: int, limits=None, velocity_limits=None) -> Law:
    """The Law of a controller spec (pipeline.spec.schema.ControllerSpec) on an n-joint arm with
    these torque limits (n,) and velocity limits (n,) (either None when the robot has none).

    Law qp keeps the robot's velocity limits as rows when the spec asks for them
    (``velocity_limits: true``, the default). Raises SolverError for law qp without torque limits
    (it has no box to solve in)."""
    if spec.law == "qp" and limits is None:
        raise SolverError("law 'qp' needs robot.torque_limits")
    keep = spec.law == "qp" and spec.velocity_limits and velocity_limits is not None
    return Law(spec.law, Gains(*gains_for(spec, n)), None if limits is None else np.asarray(limits, float),
               bool(spec.saturate), Sampling.of(spec), np.asarray(velocity_limits, float) if keep else None,
               spec.velocity_horizon)


def law_sx(law: str, model, q, qd, desired, gains: Gains):
    """The feedback part of a law as a CasADi expression (feedforward Q_c and the integral term
    of 'pid' / 'ff_pd' are added by the caller, who knows the plan).

    ``q, qd`` (n,) the measured state, ``desired = (q_d, qd_d, qdd_d)`` the plan's, all SX or MX;
    ``gains.kP``, ``gains.kD`` (n,)."""
    qdes, qddes, qdddes = desired
    e, ed = q - qdes, qd - qddes
    kP_, kD_ = ca.DM(np.asarray(gains.kP, float)), ca.DM(np.asarray(gains.kD, float))
    f = model.fn
    if law == "ctc":                                                                   # (15.34)
        return ca.mtimes(f.D(q), qdddes - kD_ * ed - kP_ * e) + f.H(q, qd) + f.G(q)
    if law == "modified_pd":                                                           # (15.97)
        return ca.mtimes(f.D(q), qdddes) + ca.mtimes(f.C(q, qd), qddes) + f.G(q) - kD_ * ed - kP_ * e
    if law in ("pd", "pid", "ff_pd"):                                                  # (15.93), (15.91)
        return -kD_ * ed - kP_ * e
    raise ValueError(f"unknown law {law!r}")


class TrackingController:
    """Callback ``(t, q, qd, z, piece) -> (Q, zdot)`` for pipeline.sim.scipy_backend.

    Parameters
    ----------
    law : Law               its kind (one of the laws in the module docstring), gains (kI: zeros
                            when None), the limits to clip to when ``saturate``
    model : Robot           the nominal model the controller uses
    reference : Trajectory  the plan (dense), giving q_d, qd_d, qdd_d
    schedule : TorqueSchedule or None   the plan's torques Q_c (feedforward of 'pid', 'ff_pd')
    """

    def __init__(self, law: Law, model, reference, schedule):
        n = model.nq
        self.law, self.reference, self.schedule = law.kind, reference, schedule
        g = law.gains
        self.kP, self.kD = np.asarray(g.kP, float), np.asarray(g.kD, float)
        self.kI = np.zeros(n) if g.kI is None else np.asarray(g.kI, float)
        self.limits = None if law.limits is None else np.asarray(law.limits, float)
        self.saturate = bool(law.saturate)
        self.n_aux = n if law.kind == "pid" else 0
        q, qd, qdes, qddes, qdddes = (ca.SX.sym(s, n) for s in ("q", "qd", "q_d", "qd_d", "qdd_d"))
        Q = law_sx(law.kind, model, q, qd, (qdes, qddes, qdddes), Gains(self.kP, self.kD))
        self._Q = ca.Function(law.kind, [q, qd, qdes, qddes, qdddes], [Q])

    def __call__(self, t, q, qd, z, piece):
        qdes, qddes, qdddes = self.reference.at(t, piece)
        Q = np.array(self._Q(q, qd, qdes, qddes, qdddes)).ravel()
        zdot = None
        if self.law in ("pid", "ff_pd"):
            Q = Q + self.schedule(t, piece)
        if self.law == "pid":
            Q = Q - self.kI * z
            zdot = q - qdes
        if self.saturate and self.limits is not None:
            Q = np.clip(Q, -self.limits, self.limits)
        return Q, zdot
