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


def velocity_rows(spec, velocity_limits) -> dict:
    """run_law's keyword arguments for law qp's velocity rows: the robot's velocity limits when
    the controller keeps them (``velocity_limits: true``, the default), and its horizon."""
    keep = spec.law == "qp" and spec.velocity_limits and velocity_limits is not None
    return {"velocity_limits": velocity_limits if keep else None, "velocity_horizon": spec.velocity_horizon}


def gains_for(spec, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """kP, kD, kI vectors (n,): from omega, xi by (15.40)-(15.41), or given directly."""
    vec = lambda v: np.full(n, float(v)) if np.isscalar(v) else np.asarray(v, float)  # noqa: E731
    if spec.omega is not None:
        w, z = vec(spec.omega), vec(spec.xi)
        kP, kD = w**2, 2 * z * w
    else:
        kP, kD = vec(spec.kP), vec(spec.kD if spec.kD is not None else 0.0)
    kI = vec(spec.kI) if spec.kI is not None else np.zeros(n)
    return kP, kD, kI


def law_sx(law: str, model, q, qd, qdes, qddes, qdddes, kP, kD):
    """The feedback part of a law as a CasADi expression (feedforward Q_c and the integral term
    of 'pid' / 'ff_pd' are added by the caller, who knows the plan)."""
    e, ed = q - qdes, qd - qddes
    kP_, kD_ = ca.DM(np.asarray(kP, float)), ca.DM(np.asarray(kD, float))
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
    law : str               one of the laws in the module docstring
    model : Robot           the nominal model the controller uses
    reference : Trajectory  the plan (dense), giving q_d, qd_d, qdd_d
    schedule : TorqueSchedule or None   the plan's torques Q_c (feedforward of 'pid')
    kP, kD, kI : (n,) gains
    limits : (n,) or None   clip when saturate
    """

    def __init__(self, law, model, reference, schedule, kP, kD, kI, limits=None, saturate=False):
        self.law, self.reference, self.schedule = law, reference, schedule
        self.kP, self.kD, self.kI = (np.asarray(k, float) for k in (kP, kD, kI))
        self.limits = None if limits is None else np.asarray(limits, float)
        self.saturate = bool(saturate)
        self.n_aux = model.nq if law == "pid" else 0
        n = model.nq
        q, qd, qdes, qddes, qdddes = (ca.SX.sym(s, n) for s in ("q", "qd", "q_d", "qd_d", "qdd_d"))
        Q = law_sx(law, model, q, qd, qdes, qddes, qdddes, self.kP, self.kD)
        self._Q = ca.Function(law, [q, qd, qdes, qddes, qdddes], [Q])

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
