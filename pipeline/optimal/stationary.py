"""Newton on the KKT conditions of a refined bang-bang structure: the optimality the refinement's
optimiser left approximate, made exact.

The refinement solves min sum(tau) s.t. g(tau) = (x_J(tau) - xf) / x_scale = 0 over the phase
durations tau (optimal.bangbang). With more phases than end conditions (a structure with
#switches + 1 > 2n) the durations are not fixed by g alone, and the optimiser (IPOPT with a
quasi-Newton Hessian, SLSQP on a chain) stops where its tolerance on the objective says: T is
quadratic in the distance to the optimum there, the optimality conditions only linear in it. The
maximum principle's conditions at the switches are those first-order conditions (phi_i(t_s) = 0 and
H(T) = 0 are the KKT stationarity 1 + A(tau)^T nu = 0, A = dg/dtau, in the costate's terms), so a
refinement stopped 1e-6 short of them fails the PMP check's 1e-6 although its T is within 1e-12 of
the optimum (seed-0 corpus planar_2r-032: phi(t_s) residual 1.9e-6, |H| 2.4e-6).

``stationary`` solves the square system

    g(tau) = 0,    1 + A(tau)^T nu = 0        (J + 2n equations in tau (J) and nu (2n))

by damped Newton from the refined durations and the least-squares nu, with A and the Hessian of
nu^T g exact (CasADi's AD through the RK6 phase maps of optimal.bangbang; central differences of
A were not accurate enough: the first phase of planar_2r-032 moves the scaled end state 300 times
more than the others, and the differenced Hessian's step raised the stationarity residual). Iterations are
counted, never timed; a step that leaves a duration non-positive or does not reduce the residual
ends it, and the structure is then left as the refinement gave it.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from pipeline.optimal.bangbang import phase_map
from pipeline.optimal.structure import MotionTask, Refined, RefineSettings, Structure, rk6_steps
from pipeline.util.wall import WallGuard

MAX_STEPS = 8          # Newton steps
END_TOL = 1e-10        # max |g| (the end conditions / state scale): the refinement's own success bound is 1e-8 and
# the plan's goal check follows; its 1e-13 sat at Newton's rounding floor (planar_2r-032 reached 2.8e-14 in one
# process and stopped above 1e-13 in a dask worker: the same code, other rounding)
STATIONARY_TOL = 1e-9   # max |1 + A^T nu| (dimensionless: d T / d tau_j = 1); Newton reached 1.2e-11 on
# planar_2r-032 from 6.5e-8, then rounding (condition number 1.5e7)


def _kkt_functions(robot, task: MotionTask, structure: Structure, steps: list[int]) -> tuple[ca.Function, ca.Function]:
    """(tau -> (g, A = dg/dtau), (tau, nu) -> (g, A, d(A^T nu)/dtau)) of the RK6 shooting map, exact (CasADi AD)."""
    J, m = len(structure.durations), len(task.x0)
    tau, nu = ca.MX.sym("tau", J), ca.MX.sym("nu", m)
    x: Any = ca.DM(task.x0)
    for j in range(J):
        x = phase_map(robot, steps[j])(x, ca.DM(structure.signs[j] * task.limits), tau[j])
    g = (x - ca.DM(task.xf)) / ca.DM(task.x_scale)
    A = ca.jacobian(g, tau)
    return ca.Function("ends", [tau], [g, A]), ca.Function("kkt", [tau, nu], [g, A, ca.jacobian(A.T @ nu, tau)])


def stationary(robot, task: MotionTask, refined: Refined, settings: RefineSettings) -> Refined | None:
    """``refined`` with durations that meet the KKT conditions to STATIONARY_TOL and the end
    conditions to max(``settings.tol``, END_TOL), or None if Newton does not get there (module docstring). Only
    for more phases than end conditions; a square structure is fixed by its end conditions.
    ``settings.max_wall_time`` only guards against a hang (util.wall: it raises)."""
    st = refined.structure
    J, m = len(st.durations), len(task.x0)
    if J <= m:
        return None
    guard = WallGuard(settings.max_wall_time, "Newton on the refinement's KKT conditions")
    ends, kkt = _kkt_functions(robot, task, st, rk6_steps(st.durations, settings.steps, settings.max_step))

    def at(tau, nu):
        guard.check()
        g, A, H = (np.array(v) for v in kkt(tau, nu))
        return g.reshape(-1), A, H

    end_tol = max(settings.tol, END_TOL)

    def merit(g, F) -> float:  # <= 1: both tolerances met
        return max(float(np.max(np.abs(g))) / end_tol, float(np.max(np.abs(F[m:]))) / STATIONARY_TOL)

    tau = np.asarray(st.durations, float).copy()
    try:
        nu = np.linalg.lstsq(np.array(ends(tau)[1]).T, -np.ones(J), rcond=None)[0]
        g, A, H = at(tau, nu)
        F = np.concatenate([g, 1.0 + A.T @ nu])
        for _ in range(MAX_STEPS):
            if merit(g, F) <= 1.0:
                break
            step = np.linalg.solve(np.block([[A, np.zeros((m, m))], [H, A.T]]), -F)
            alpha, accepted = 1.0, False
            while alpha >= 1.0 / 16:
                t_new, nu_new = tau + alpha * step[:J], nu + alpha * step[J:]
                if np.all(t_new > 0):
                    g_new, A_new, H_new = at(t_new, nu_new)
                    F_new = np.concatenate([g_new, 1.0 + A_new.T @ nu_new])
                    # descent in max |F| (Newton's own measure: a weighted one rejected good steps), or done
                    if np.all(np.isfinite(F_new)) and (np.max(np.abs(F_new)) < np.max(np.abs(F))
                                                       or merit(g_new, F_new) <= 1.0):
                        tau, nu, g, A, H, F, accepted = t_new, nu_new, g_new, A_new, H_new, F_new, True
                        break
                alpha /= 2
            if not accepted:  # rounding: the scaled KKT matrix's condition number times eps (~1e7 on a 2R arm)
                break
    except np.linalg.LinAlgError:  # a singular KKT matrix, or NaN from the map
        return None
    if merit(g, F) > 1.0:
        return None
    return replace(refined, structure=Structure(st.signs.copy(), tau, True), T=float(tau.sum()),
                   residual=float(np.max(np.abs(g))), status=f"{refined.status}; KKT conditions solved by Newton")
