"""Stage ``analysis``: the chapter's linear and algebraic problems, item by item.

Each item of ``stages.analysis`` (schema in pipeline.spec.analysis_items) is computed by the pure
functions of pipeline.analysis and contributes answers, a table and, where a picture helps,
curves (plotted by the report, not here).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from pipeline import analysis as la
from pipeline.loading import LoadedProblem
from pipeline.spec.analysis_items import parse_items
from pipeline.spec.config import Config
from pipeline.spec.faults import PipelineError
from pipeline.stages.inputs import StageInputs
from pipeline.stages.result import AnalysisResult, StageResult, failed
from pipeline.util.jsonify import per_joint


def _sfx(label: str) -> str:
    return f"_{label}" if label else ""


def _roots(z) -> list:
    return [[float(np.real(r)), float(np.imag(r))] for r in z]


def _second_order(it, ctx):
    c, k = it.c + it.kD, it.k + it.kP
    d = la.damping(it.m, c, k)
    s = _sfx(it.label)
    x, _ = la.free_response(it.m, c, k, it.x0, it.v0, np.array([it.t_eval]))
    t = np.linspace(0, max(5.0, 2 * it.t_eval), 400)
    xc, _ = la.free_response(it.m, c, k, it.x0, it.v0, t)
    xn, _ = la.free_response_numeric(it.m, c, k, it.x0, it.v0, t)
    ans = {f"roots{s}": _roots(d.roots), f"x{it.t_eval:g}{s}": float(x[0]), f"xi{s}": d.xi,
           f"omega{s}": d.omega_n, f"class{s}": d.damping_class}
    ctx["rows"].append([f"second order {it.label}".strip(), f"{it.m:g} x'' + {c:g} x' + {k:g} x = 0",
                        "; ".join(f"{r.real:.6g}{r.imag:+.6g}i" for r in d.roots),
                        f"xi = {d.xi:.6g}, omega_n = {d.omega_n:.6g}, {d.damping_class}",
                        f"x({it.t_eval:g}) = {x[0]:.10g}"])
    ctx["curves"].append({"title": f"Free response {it.label}".strip(), "xlabel": "t [s]", "ylabel": "x",
                          "series": [("closed form", t, xc, "-"), ("DOP853", t, xn, "--")],
                          "mark": (it.t_eval, float(x[0]))})
    ctx["checks"].append(("closed form vs DOP853, max |dx|", float(np.max(np.abs(xc - xn)))))
    return ans


def _real_form(it, ctx):
    co = la.free_response_coefficients(it.m, it.c, it.k, it.x0, it.v0)
    if co.form != "complex":
        raise PipelineError(f"real_form needs complex roots; this system is {co.form}")
    l2, l1 = sorted(co.roots, key=lambda z: np.imag(z))  # l1 = a + bi (b > 0) pairs with C1 in (15.30)
    # C1, C2 of (15.30) from x(0) = x0, x'(0) = v0:  C1 + C2 = x0,  l1 C1 + l2 C2 = v0
    C1, C2 = np.linalg.solve(np.array([[1, 1], [l1, l2]], complex), np.array([it.x0, it.v0], complex))
    A, B = la.real_form_coefficients(C1, C2)
    t = np.linspace(0, it.t_end, 300)
    xc = np.real(C1 * np.exp(l1 * t) + C2 * np.exp(l2 * t))
    a, b = np.real(l1), np.imag(l1)
    xr = np.exp(a * t) * (np.real(A) * np.cos(b * t) + np.real(B) * np.sin(b * t))
    ctx["rows"].append(["real form (15.30)", f"roots {a:.6g} +/- {b:.6g}i", f"C1 = {C1:.6g}, C2 = {C2:.6g}",
                        f"A = {np.real(A):.6g}, B = {np.real(B):.6g}", f"max |complex - real form| = "
                                                                        f"{np.max(np.abs(xc - xr)):.2e}"])
    ctx["curves"].append({"title": "Complex form vs real form (15.30)", "xlabel": "t [s]", "ylabel": "x",
                          "series": [("C1 e^(l1 t) + C2 e^(l2 t)", t, xc, "-"),
                                     ("e^(at)(A cos bt + B sin bt)", t, xr, "--")]})
    return {"roots": _roots(co.roots), "C1": [C1.real, C1.imag], "C2": [C2.real, C2.imag], "A": float(np.real(A)),
            "B": float(np.real(B)), "A_imag": float(np.imag(A)), "B_imag": float(np.imag(B)),
            "real_form_max_deviation": float(np.max(np.abs(xc - xr)))}


def _steady_state(it, ctx):
    eq = la.error_equation(it.m, it.c, it.k, it.kP, it.kD, it.xd)
    e_ss = la.steady_state_error_pd(it.m, it.c, it.k, it.kP, it.kD, it.xd)
    e_sim = la.steady_state_error_simulated(it.m, it.c, it.k, it.kP, it.kD, t=it.t_sim, xd=it.xd)
    t = np.linspace(0, min(it.t_sim, 10.0), 400)
    e = la.simulate_step_error(it.m, it.c, it.k, it.kP, it.kD, t, xd=it.xd)
    ctx["rows"].append(["steady state", f"{eq.lhs[0]:g} e'' + {eq.lhs[1]:g} e' + {eq.lhs[2]:g} e = {eq.rhs:g}",
                        f"printed right-hand side: {eq.printed_rhs:g}", f"e_ss = {e_ss:.10g}",
                        f"e({it.t_sim:g} s) = {e_sim:.10g}"])
    ctx["curves"].append({"title": "Step response error e = x - xd", "xlabel": "t [s]", "ylabel": "e",
                          "series": [("simulated", t, e, "-"), ("closed-form e_ss", t, np.full_like(t, e_ss), ":")]})
    return {"e_ss": e_ss, "e_ss_simulated": e_sim, "error_equation_rhs": eq.rhs}


def _pid_poles(it, ctx):
    d = la.pid_from_xi_omega_beta(it.m, it.c, it.k, it.xi, it.omega, it.beta)
    ctx["rows"].append(["PID pole placement", f"char. poly {d.char_poly}", f"kP = {d.kP:.10g}, kD = {d.kD:.10g}, "
                        f"kI = {d.kI:.10g}", "poles " + "; ".join(f"{p.real:.6g}{p.imag:+.6g}i"
                                                                    for p in d.closed_loop_poles), ""])
    return {"kP": d.kP, "kD": d.kD, "kI": d.kI, "poles": _roots(d.closed_loop_poles)}


def _linearize(it, ctx):
    if it.system == "ode":
        from pipeline.spec.expressions import ode_function

        f = ode_function(it.ode.states, it.ode.inputs, it.ode.rhs)
        u0 = it.u0 if it.u0 is not None else ([0.0] * len(it.ode.inputs) or None)
    else:
        robot = ctx["problem"].robot
        if robot is None:
            raise PipelineError("linearize: system 'robot' needs a robot")
        f, u0 = robot.fn.ode, (it.u0 if it.u0 is not None else [0.0] * robot.nq)
    lin = la.linearize(f, np.asarray(it.x0, float), None if u0 is None else np.asarray(u0, float))
    A = np.where(np.abs(lin.A) < 1e-12, 0.0, lin.A)  # round-off such as cos(pi/2) ~ 6e-17
    st = la.eigen_stability(A)
    ctx["rows"].append(["linearisation (15.79)", f"at x0 = {list(np.round(it.x0, 12))}", f"A = {A.tolist()}",
                        "eigenvalues " + "; ".join(f"{z.real:.6g}{z.imag:+.6g}i" for z in st.eigenvalues),
                        "asymptotically stable" if st.stable else ("marginal" if st.marginal else "unstable")])
    out = {"jacobian": A.tolist(), "eigenvalues": _roots(st.eigenvalues), "stable": bool(st.stable)}
    if lin.B.size:
        out["input_matrix"] = np.where(np.abs(lin.B) < 1e-12, 0.0, lin.B).tolist()
        out["equilibrium_residual"] = float(np.max(np.abs(lin.f0)))
    return out


def _error_dynamics(it, ctx):
    eig = la.error_eigenvalues(np.asarray(it.kP, float), np.asarray(it.kD, float))
    s = _sfx(it.label)
    out = {f"error_eigenvalues{s}": _roots(eig)}
    row = ["error dynamics (15.36)", f"kP = {it.kP}, kD = {it.kD}",
           "eigenvalues " + "; ".join(f"{z.real:.6g}{z.imag:+.6g}i" for z in eig), "", ""]
    if len(it.kP) == 1:
        r = la.example392_roots(it.kP[0], it.kD[0])
        out[f"roots_correct{s}"] = _roots(r.correct)
        out[f"roots_printed_15_48{s}"] = _roots(r.printed_15_48)
        row[3] = "(15.46) roots " + "; ".join(f"{z.real:.6g}{z.imag:+.6g}i" for z in r.correct)
        row[4] = "(15.48) as printed " + "; ".join(f"{z.real:.6g}{z.imag:+.6g}i" for z in r.printed_15_48)
    ctx["rows"].append(row)
    return out


def _control_law(it, ctx):
    from pipeline.analysis.symbolic import expanded_control_law

    robot = ctx["problem"].robot
    q, qd, qdd_d, e, ed = (np.asarray(v, float) for v in (it.q, it.qd, it.qdd_d, it.e, it.ed))
    U = qdd_d - 2 * it.k * ed - it.k**2 * e                       # (15.68)
    Q = robot.D(q) @ U + robot.C(q, qd) @ qd + robot.G(q)         # (15.67)
    lines = expanded_control_law(robot)
    ctx["tables"]["expanded control equations (15.67)-(15.68)"] = (["joint", "Q_i ="], [[f"Q{i + 1}", ln]
                                                                    for i, ln in enumerate(lines)])
    ctx["rows"].append(["control law (15.67)-(15.68)", f"q = {it.q}, qd = {it.qd}", f"U = {U.tolist()}",
                        f"Q = {Q.tolist()}", f"k = {it.k:g}"])
    return {"Q_sample": [float(v) for v in Q], "U_sample": [float(v) for v in U]}


def _torque_question(it, ctx):
    rep = ctx["inputs"].earlier.get("replay")
    if rep is None or not rep.ok:
        raise PipelineError("torque_question needs a successful replay stage in the same problem")
    s = rep.summary
    torque_err = float(s["torque_tracking_error_max"])
    e_q = np.atleast_1d(s["final_error_q"]).astype(float)
    follows = bool(np.max(np.abs(e_q)) < it.tolerance)
    ctx["rows"].append(["exact torques, open loop", f"max |Q_applied - Q_c| = {torque_err:.3g}",
                        f"final position error {per_joint(e_q)}", f"follows the plan: {follows}", ""])
    return {"answer": "yes" if follows else "no", "open_loop_torque_tracking_error_q": per_joint(e_q),
            "applied_torque_error_max": torque_err}


def _survey(it, ctx):
    from pipeline.chapter.survey import METHODS

    ctx["tables"]["robot control methods (Example 391)"] = (["method", "idea", "model needed", "guarantees"],
                                                            [list(m) for m in METHODS])
    return {"methods": [m[0] for m in METHODS]}


HANDLERS = {"second_order": _second_order, "real_form": _real_form, "steady_state": _steady_state,
            "pid_pole_placement": _pid_poles, "linearize": _linearize, "error_dynamics": _error_dynamics,
            "control_law": _control_law, "torque_question": _torque_question, "method_survey": _survey}


def run(problem: LoadedProblem, inputs: StageInputs, config: Config) -> StageResult:
    tic = time.perf_counter()
    items = parse_items(problem.spec.stages.analysis or [])
    ctx: dict[str, Any] = {"problem": problem, "inputs": inputs, "rows": [], "curves": [], "checks": [], "tables": {}}
    answers = {}
    for i, it in enumerate(items):
        try:
            answers.update(HANDLERS[it.kind](it, ctx))
        except (PipelineError, ValueError, np.linalg.LinAlgError) as exc:
            return failed("analysis", f"stages.analysis[{i}] ({it.kind}): {exc}", time.perf_counter() - tic)
    tables = {"results": (["item", "system / point", "result", "details", "remark"], ctx["rows"]), **ctx["tables"]}
    summary = {"items": len(items), "checks": {k: v for k, v in ctx["checks"]}}
    return AnalysisResult("analysis", "ok", "", time.perf_counter() - tic, answers, summary, tables,
                          curves=tuple(ctx["curves"]))
