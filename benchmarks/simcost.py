"""Cost of one closed-loop simulation, three ways, at the same tolerance.

Case: exercise 8 (2R), computed torque (15.34) with omega = 20 rad/s, xi = 1 (nominal model in
the controller), tracking the time-optimal plan on the perturbed plant (masses +10 %), from the
plan's start state, restarting at every switch instant. rtol = 1e-10, atol = 1e-12 everywhere.

1. ``scipy + Python RHS``: ``scipy.integrate.solve_ivp`` (DOP853) whose right-hand side is Python:
   the controller callback (``pipeline.control.laws.TrackingController``, reading the plan's
   dense DOP853 output at every call) plus the plant's forward dynamics ``fd`` as a CasADi call.
   Timed twice: the bare integration (same RHS as ``pipeline.sim.scipy_backend``), and
   ``pipeline.sim.scipy_backend.simulate`` itself (integration + 400 output samples).
2. ``scipy + compiled CasADi RHS``: the same solve_ivp, but the RHS is one CasADi Function of
   plant + plan + law (``pipeline.sim.casadi_backend.closed_loop``: the plan is carried in the state as the
   nominal model driven by the schedule); one Function call per evaluation. Also with the same
   Function JIT-compiled to C (gcc, -O2; compile time shown separately).
3. ``CasADi integrator``: CVODES (Adams, functional iteration) on that Function, piece by piece:
   the bare integrator (one output per piece), and ``pipeline.sim.casadi_backend.integrate`` (400 output
   samples, integrator objects cached across calls; first call = build + run).

All final tracking errors e(T), ed(T) are compared with the independent scipy reference
``tests/reference/planar_2r.ctc_final_errors`` (its own model, its own DOP853 run).
"""

from __future__ import annotations

import time

import numpy as np

RTOL, ATOL = 1e-10, 1e-12
OMEGA, XI = 20.0, 1.0


def _row(name, wall, nfev, e, ref, note=""):
    dev = float(np.max(np.abs(np.asarray(e) - ref))) if e is not None else float("nan")
    return {"method": name, "wall_s": wall, "nfev": nfev, "e_T": e, "dev_vs_reference": dev, "note": note}


def run(problem, opt_result, reference_errors: np.ndarray | None, repeat: int = 3) -> list[dict]:
    """Rows: method, wall_s (median of ``repeat``), nfev, e_T = [e(T), ed(T)] (2n,), deviation from
    the reference. ``opt_result`` is the optimal StageResult of exercise 8."""
    import casadi as ca
    from scipy.integrate import solve_ivp

    from pipeline.control.laws import TrackingController
    from pipeline.control.settings import Gains, Law
    from pipeline.sim.scipy_backend import OpenLoop, simulate
    from pipeline.sim.settings import Integration

    robot, plant, x0 = problem.robot, problem.plant, problem.x0
    n = robot.nq
    schedule = opt_result.plan.schedule
    breaks = np.asarray(schedule.breaks, float)
    kP, kD = np.full(n, OMEGA**2), np.full(n, 2 * XI * OMEGA)
    ref = reference_errors
    rows = []

    def med(fn):
        ts, out = [], None
        for _ in range(repeat):
            t0 = time.perf_counter()
            out = fn()
            ts.append(time.perf_counter() - t0)
        return out, float(np.median(ts))

    # plan for the scipy path: DOP853 dense output of the nominal model under the schedule
    plan = simulate(robot, x0, breaks, OpenLoop(schedule), Integration(1e-12, 1e-14, samples=400, method="DOP853"),
                    label="plan")
    xT_plan = np.concatenate(plan.final())

    # 1a. bare solve_ivp, Python RHS (the right-hand side of pipeline.sim.scipy_backend)
    law = Law("ctc", Gains(kP, kD, np.zeros(n)))
    ctrl = TrackingController(law, robot, plan, schedule)
    fd = plant.fn.fd

    def py_bare():
        y, nfev = np.asarray(x0, float), 0
        for k, (a, b) in enumerate(zip(breaks[:-1], breaks[1:])):
            def rhs(t, yy):
                Q, _ = ctrl(t, yy[:n], yy[n:], None, k)
                return np.concatenate([yy[n:], np.array(fd(yy[:n], yy[n:], Q)).reshape(n)])
            s = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=RTOL, atol=ATOL)
            y, nfev = s.y[:, -1], nfev + s.nfev
        return y, nfev

    try:
        (y, nfev), w = med(py_bare)
        rows.append(_row("scipy DOP853 + Python RHS (bare integration)", w, nfev, y - xT_plan, ref))
    except Exception as exc:  # noqa: BLE001 - a benchmark row, not a test
        rows.append(_row("scipy DOP853 + Python RHS (bare integration)", float("nan"), None, None, ref, f"failed: {exc}"))

    try:
        tr, w = med(lambda: simulate(plant, x0, breaks, ctrl, Integration(RTOL, ATOL, samples=400, method="DOP853")))
        e = np.concatenate(tr.final()) - xT_plan
        rows.append(_row("pipeline.sim.scipy_backend (scipy DOP853 + Python RHS, + 400 samples)", w, None, e, ref))
    except Exception as exc:  # noqa: BLE001
        rows.append(_row("pipeline.sim.scipy_backend (scipy, Python RHS)", float("nan"), None, None, ref, f"failed: {exc}"))

    # 2. one compiled CasADi function of plant + plan + law
    try:
        from pipeline.sim.casadi_backend import closed_loop, integrate, reference_from_schedule

        refm = opt_result.plan.reference or reference_from_schedule(robot, schedule, x0)
        cl = closed_loop(plant, robot, refm, Law("ctc", Gains(kP, kD)))
        y0 = np.concatenate([np.asarray(x0, float), refm.z0])
        params = np.asarray(refm.params, float)
        if cl.n_theta:  # a parametric plant: its parameters follow the reference's in p
            params = np.hstack([params, np.repeat(plant.theta()[None, :], len(params), axis=0)])
    except Exception as exc:  # noqa: BLE001
        rows.append(_row("compiled CasADi closed loop", float("nan"), None, None, ref,
                         f"pipeline.sim.casadi_backend not usable: {type(exc).__name__}: {exc}"))
        return rows

    def err_of(yT):
        return np.concatenate([yT[:n] - yT[2 * n:3 * n], yT[n:2 * n] - yT[3 * n:4 * n]])

    def scipy_casadi(f):
        def go():
            y, nfev = y0.copy(), 0
            for k, (a, b) in enumerate(zip(breaks[:-1], breaks[1:])):
                pk = params[k]
                s = solve_ivp(lambda t, yy: np.asarray(f(t, yy, pk)).ravel(), (a, b), y, method="DOP853",
                              rtol=RTOL, atol=ATOL)
                y, nfev = s.y[:, -1], nfev + s.nfev
            return y, nfev
        return go

    (y, nfev), w = med(scipy_casadi(cl.rhs))
    rows.append(_row("scipy DOP853 + compiled CasADi RHS (SX virtual machine)", w, nfev, err_of(y), ref))

    try:
        t_, y_, p_ = ca.SX.sym("t"), ca.SX.sym("y", len(y0)), ca.SX.sym("p", params.shape[1])
        t0 = time.perf_counter()
        fj = ca.Function("rhs_jit", [t_, y_, p_], [cl.rhs(t_, y_, p_)],
                         {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"], "verbose": False}})
        fj(0.0, y0, params[0])
        t_jit = time.perf_counter() - t0
        (y, nfev), w = med(scipy_casadi(fj))
        rows.append(_row("scipy DOP853 + compiled CasADi RHS (JIT C, -O2)", w, nfev, err_of(y), ref,
                         f"+ {t_jit:.2f} s one-off compilation"))
    except Exception as exc:  # noqa: BLE001 - no compiler, say so
        rows.append(_row("scipy DOP853 + compiled CasADi RHS (JIT C)", float("nan"), None, None, ref,
                         f"skipped: {type(exc).__name__}: {str(exc)[:80]}"))

    # 3. CasADi CVODES
    def cvodes_bare():
        tau, y_, p_ = ca.SX.sym("tau"), ca.SX.sym("y", len(y0)), ca.SX.sym("p", params.shape[1] + 2)
        dae = {"x": y_, "p": p_, "t": tau, "ode": p_[1] * cl.rhs(p_[0] + p_[1] * tau, y_, p_[2:])}
        I = ca.integrator("I", "cvodes", dae, 0.0, 1.0,
                          {"abstol": ATOL, "reltol": RTOL, "linear_multistep_method": "adams",
                           "nonlinear_solver_iteration": "functional", "max_num_steps": 200000})
        y, nfev = y0.copy(), 0
        for k, (a, b) in enumerate(zip(breaks[:-1], breaks[1:])):
            y = np.array(I(x0=y, p=np.concatenate([[a, b - a], params[k]]))["xf"]).ravel()
            nfev += int(I.stats().get("nfevals", 0) or 0)
        return y, nfev

    try:
        (y, nfev), w = med(cvodes_bare)
        rows.append(_row("CasADi CVODES integrator (Adams), bare, incl. building it", w, nfev or None, err_of(y), ref))
    except Exception as exc:  # noqa: BLE001
        rows.append(_row("CasADi CVODES integrator", float("nan"), None, None, ref, f"failed: {exc}"))

    try:
        t0 = time.perf_counter()
        tr, yT = integrate(cl, y0, breaks, refm.params, Integration(RTOL, ATOL, samples=400),
                           theta=plant.theta() if cl.n_theta else None)
        first = time.perf_counter() - t0
        (tr, yT), w = med(lambda: integrate(cl, y0, breaks, refm.params, Integration(RTOL, ATOL, samples=400),
                                            theta=plant.theta() if cl.n_theta else None))
        rows.append(_row("pipeline.sim.casadi_backend.integrate (CVODES, + 400 samples)", w, None, err_of(np.asarray(yT)), ref,
                         f"first call (builds the integrators) {first:.3f} s"))
    except Exception as exc:  # noqa: BLE001
        rows.append(_row("pipeline.sim.casadi_backend.integrate", float("nan"), None, None, ref, f"failed: {exc}"))
    return rows
