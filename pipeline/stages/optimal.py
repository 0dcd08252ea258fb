"""Stage ``optimal``: time-optimal, torque-limited rest-to-rest motion with exact switch times.

1. multi-start direct multiple shooting with free T on a coarse grid (pipeline.ocp): a coupled
   arm has several local optima, so every initial torque pattern is solved;
2. the bang-bang structure of each solution (pipeline.bangbang.detect), short pulses included;
3. multi-phase shooting on the phase durations (bangbang.refine) per distinct structure -> exact
   T and switches; the best verified one is kept. A structure that is not bang-bang (an interior
   arc) is never forced: the direct solution is kept and the report says so;
4. the plan: the nominal model integrated under the torque schedule (CVODES by default, restarting
   at every switch), its final state checked against the goal, independently of the Runge-Kutta
   schemes; a plan that misses the goal fails the stage;
5. Pontryagin's necessary conditions checked on the result (pipeline.pmp); a pulse the
   switching functions ask for but the structure lacks is inserted and the refinement (and the
   plan) repeated;
6. the shortest admissible cubic (TOPP-RA / ruckig baselines are the next stage, stages/baselines.py).
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.bangbang import Structure, detect, refine
from pipeline.cubic import cubic_dense, cubic_min_time
from pipeline.errors import SolverError
from pipeline.ocp import DirectOCP, initial_guesses, time_estimate
from pipeline.parallel import available_workers, fork_map
from pipeline.results import StageResult, failed, per_joint
from pipeline.compiled import reference_from_schedule
from pipeline.runs import run_law
from pipeline.trajectory import TorqueSchedule, from_dense


def _switch_answers(n, per_joint_times) -> dict:
    if n == 1:
        return {"switch_times": per_joint_times[0]}
    return {f"switch_times_q{i + 1}": ts for i, ts in enumerate(per_joint_times)}


def _pattern(signs: np.ndarray) -> str:
    """'+-/+-+' : each joint's torque sign sequence."""
    out = []
    for i in range(signs.shape[1]):
        s = [signs[0, i]] + [b for a, b in zip(signs[:-1, i], signs[1:, i]) if b != a]
        out.append("".join("+" if v > 0 else "-" for v in s))
    return "/".join(out)


def _insert_pulses(structure: Structure, missed, width: float) -> Structure:
    """Add a short opposite-sign pulse of joint i centred at t for each missed (i, t)."""
    t_edges = np.concatenate([[0.0], np.cumsum(structure.durations)])
    events = []  # (time, joint) of every switch, old and new
    for j in range(1, len(structure.durations)):
        for i in np.where(structure.signs[j] != structure.signs[j - 1])[0]:
            events.append((t_edges[j], int(i)))
    for i, t in missed:
        events += [(max(t - width / 2, 0.0), int(i)), (min(t + width / 2, t_edges[-1]), int(i))]
    events.sort()
    times = [0.0] + [e[0] for e in events] + [t_edges[-1]]
    signs = [structure.signs[0].copy()]
    for _, i in events:
        s = signs[-1].copy()
        s[i] = -s[i]
        signs.append(s)
    return Structure(np.array(signs), np.maximum(np.diff(times), 0.0), True)


def run(problem, inputs: dict, config) -> StageResult:
    tic = time.perf_counter()
    spec, cfg, sim = problem.spec.stages.optimal, config.optimal, config.simulate
    robot, limits, x0, xf, n = problem.robot, problem.limits, problem.x0, problem.xf, problem.robot.nq
    clock = {}
    mark = [time.perf_counter()]

    def lap(name):  # wall time of each step, for the report and the benchmarks
        now = time.perf_counter()
        clock[name] = clock.get(name, 0.0) + now - mark[0]
        mark[0] = now

    try:
        ocp = DirectOCP(robot, limits, N=cfg.grid, M=cfg.rk_steps, tol=cfg.ipopt_tol, max_iter=cfg.max_iter,
                        hessian=cfg.hessian, max_wall_time=cfg.max_wall_time)
    except (RuntimeError, SolverError) as exc:
        return failed("optimal", f"could not build the direct OCP: {exc}", time.perf_counter() - tic)
    lap("build_direct_nlp")
    notes = []
    guesses = initial_guesses(robot, x0, xf, limits, cfg.grid, cfg.multistart)

    def start(guess):  # one multi-start solve and its structure; runs in a forked worker
        if guess == "cubic":  # the cubic needs nothing else: it fills a worker's idle time
            try:
                return cubic_min_time(robot, problem.q0, problem.qf, limits, guesses[0][1])
            except SolverError as exc:
                return str(exc)
        label, T0, X, U = guess
        try:
            d = ocp.solve(x0, xf, T0, X, U)
        except SolverError as exc:
            return {"guess": label, "status": f"error: {exc}"}
        row = {"guess": label, "status": d.status, "iterations": d.iterations, "T_direct": d.T,
               "wall_time_s": d.wall_time, "direct": d}
        if d.success:
            st = detect(d, limits, sat_tol=cfg.saturation_tol, max_transition=cfg.max_transition)
            row.update(structure=st, pattern=_pattern(st.signs), bang_bang=st.bang_bang)
        return row

    workers = available_workers(cfg.workers)
    if n == 1:  # a fork costs ~10 ms (copy-on-write faults), more than the few-ms solves of one joint
        workers = 1
    xs = DirectOCP.state_scale(x0, xf, max(time_estimate(robot, x0, xf, limits), 1e-300))
    refinements, checks = {}, {}  # start index -> Refined / PMPCheck, computed at most once

    def refined_from(i):  # the refinement of start i's structure (a pure function of the start)
        if i not in refinements:
            refinements[i] = refine(robot, x0, xf, limits, starts_[i]["structure"], steps=cfg.refine_steps,
                                    tol=cfg.refine_tol, max_step=cfg.refine_max_step, x_scale=xs,
                                    max_wall_time=cfg.max_wall_time)
        return refinements[i]

    def checked(i):  # Pontryagin's check of refined_from(i)
        if i not in checks:
            from pipeline.pmp import verify_bang_bang

            checks[i] = verify_bang_bang(robot, x0, refinements[i].structure, limits, xf=xf, rtol=cfg.verify_rtol,
                                         grid=cfg.pmp_grid)
        return checks[i]

    plans = {}  # id(Refined) -> plan_for's result

    def plan_for(refined):
        """The plan of the refined schedule (or of the direct solution): CVODES, restarted at
        every switch, and its miss of the goal relative to the state scale."""
        if refined is not None and id(refined) in plans:
            return plans[id(refined)]
        if refined is not None:
            final = refined.structure
            breaks = np.concatenate([[0.0], np.cumsum(final.durations)])
            schedule = TorqueSchedule(breaks, final.signs * limits[None, :])
            T_star, switches, method = refined.T, final.joint_switch_times(), "multi-phase shooting (RK6)"
        else:
            schedule = TorqueSchedule(direct.t, direct.U)
            T_star, method = direct.T, f"direct, N={len(direct.U)} (no bang-bang structure refined)"
            switches = [[] for _ in range(n)]
        reference = reference_from_schedule(robot, schedule, x0)
        plan_in = {"reference": reference, "schedule": schedule, "trajectory": None}
        plan = run_law(robot, robot, plan_in, law="open_loop", x0=x0, sim=sim, label="plan (time-optimal)",
                       rtol=cfg.verify_rtol)
        residual = np.concatenate(plan.final()) - xf
        out = schedule, T_star, switches, method, reference, plan, residual, float(np.max(np.abs(residual) / xs))
        if refined is not None:
            plans[id(refined)] = out
        return out

    def idle(done):
        """The parent's wait for the other workers: refine, check and integrate its own best
        start ahead of time (usually the structure that wins; if not, only idle time was spent)."""
        # item k of the pool is start k, or k - 1 behind the cubic at item 1
        mine = {k - (spec.cubic and k > 1): r for k, r in done.items()
                if isinstance(r, dict) and r.get("bang_bang") and cfg.refine}
        if not mine or len(done) == len(items):  # serial: nothing to overlap
            return
        i = min(mine, key=lambda k: (mine[k]["T_direct"], k))
        starts_[i] = mine[i]
        if refined_from(i).success:
            if cfg.pmp_check:
                checked(i)
            plan_for(refinements[i])

    # the cubic second: a worker that is not the parent usually takes it, and the parent, which
    # does the speculative work above at the end, carries the longest chain
    items = guesses[:1] + (["cubic"] if spec.cubic else []) + guesses[1:]
    starts_ = {}
    done = fork_map(start, items, workers, timeout=cfg.max_wall_time * len(guesses) + 30.0, idle=idle)
    cubic_T = done[1] if spec.cubic else None  # seconds, or why there is no admissible cubic
    starts = [r for k, r in enumerate(done) if not (spec.cubic and k == 1)]
    starts_.update(enumerate(starts))
    # with workers, this includes the parent's refinement, PMP check and plan of its own best
    # start, done while the other workers finish (the later laps then find them computed)
    lap("multistart_direct")
    # refine each distinct structure whose direct T is within refine_margin of the best one (the
    # direct T over-estimates every structure's optimum by about the same O(T/N) amount), from the
    # first start (in guess order) that found it
    solved = [i for i, r in enumerate(starts) if r.get("structure") is not None]
    best_direct = min((starts[i]["T_direct"] for i in solved), default=np.inf)
    source = {}  # pattern -> index of the start it is refined from
    for i in solved:
        r = starts[i]
        if not (r["bang_bang"] and cfg.refine):
            continue
        if r["T_direct"] > best_direct * (1 + cfg.refine_margin):
            r["T_refined"] = None
            r["note"] = f"not refined: direct T {100 * (r['T_direct'] / best_direct - 1):.2f} % above the best"
            continue
        source.setdefault(r["pattern"], i)
        rf = refined_from(source[r["pattern"]])
        r.update(T_refined=rf.T if rf.success else None, refined=rf, refined_from=source[r["pattern"]])
    lap("refine")
    good = [r for r in starts if r.get("direct") is not None and r["direct"].success]
    if not good:
        msgs = "; ".join(f"{r['guess']}: {r['status']}" for r in starts)
        return failed("optimal", f"direct OCP did not converge from any of {len(starts)} guesses ({msgs})",
                      time.perf_counter() - tic)
    with_ref = [r for r in good if r.get("refined") is not None and r["refined"].success]
    best_direct = min(good, key=lambda r: r["direct"].T)
    best_ref = min(with_ref, key=lambda r: r["refined"].T) if with_ref else None
    # a non-bang-bang direct solution wins only if it is clearly faster: its T carries the grid's
    # error and IPOPT's constraint tolerance summed over the gaps (on a fine grid it can dip below
    # the exact bang-bang optimum by 1e-5 relative, as N = 800 on exercise 8 does)
    if best_ref is not None and (best_direct["bang_bang"] or
                                 best_ref["refined"].T <= best_direct["direct"].T * (1 + cfg.refine_margin)):
        refined, direct, structure = best_ref["refined"], best_ref["direct"], best_ref["structure"]
        bd = best_direct.get("refined")
        if bd is not None and not bd.success:
            notes.append(f"the refinement of the best direct structure {best_direct['pattern']} failed "
                         f"(IPOPT {bd.status}); reported the best structure that refined, {best_ref['pattern']}")
    else:
        # no (better) bang-bang structure: never force one; refine the direct solution instead
        structure = best_direct["structure"]
        coarse = best_direct["direct"]
        refined = None
        try:
            direct = _finer_direct(robot, coarse, x0, xf, limits, cfg)
            notes.append((f"not bang-bang: {structure.message}" if not structure.bang_bang else
                          "the bang-bang refinement failed") +
                         f"; reported the direct solution re-solved on a {max(cfg.fallback_grid, cfg.grid)}-interval grid "
                         f"(T {coarse.T:.10g} -> {direct.T:.10g} s), switch times not defined")
        except SolverError as exc:
            direct = coarse
            notes.append(f"not bang-bang and the finer direct solve failed ({exc}); kept the coarse grid solution")

    def goal_missed(miss, T_star, method):
        return failed("optimal", f"the plan misses the goal: |x(T) - xf| / scale = {miss:.2e} > {cfg.goal_tol:g} "
                                 f"(T = {T_star:.6g} s, method {method}); an open-loop unstable "
                                 "plant over a long horizon amplifies integration errors, so neither the plan nor "
                                 "its verification can be trusted",
                      time.perf_counter() - tic)

    # (measured: Pontryagin's check in a forked process beside the plan and the cubic is slower
    # than in line, ~30 instead of ~20 ms, from copy-on-write faults; so it runs here)
    pmp = None
    schedule, T_star, switches, method, reference, plan, residual, miss = plan_for(refined)
    lap("plan_integration")
    if miss > cfg.goal_tol:
        return goal_missed(miss, T_star, method)
    cubic = None
    if isinstance(cubic_T, float):
        cubic = (cubic_T, from_dense(robot, [0.0, cubic_T], cubic_dense(problem.q0, problem.qf, cubic_T),
                                     sim.samples, "cubic (shortest within limits)"))
        lap("cubic")
    elif cubic_T is not None:
        notes.append(f"cubic: {cubic_T}")
    if refined is not None and cfg.pmp_check:
        from pipeline.pmp import verify_bang_bang

        pmp = checked(best_ref["refined_from"])
        if pmp.missed_switches:
            trial = refine(robot, x0, xf, limits, _insert_pulses(refined.structure, pmp.missed_switches,
                                                                 1e-3 * refined.T),
                           steps=cfg.refine_steps, tol=cfg.refine_tol, max_step=cfg.refine_max_step, x_scale=xs,
                           max_wall_time=cfg.max_wall_time)
            if trial.success and trial.T < refined.T - 1e-12:
                notes.append(f"inserted {len(pmp.missed_switches)} pulse(s) asked for by the switching "
                             f"functions: T {refined.T:.12g} -> {trial.T:.12g} s")
                refined = trial
                pmp = verify_bang_bang(robot, x0, refined.structure, limits, xf=xf, rtol=cfg.verify_rtol,
                                       grid=cfg.pmp_grid)
                schedule, T_star, switches, method, reference, plan, residual, miss = plan_for(refined)
                if miss > cfg.goal_tol:
                    return goal_missed(miss, T_star, method)
        lap("pmp_check")
    answers = {"T_star": T_star, **_switch_answers(n, switches)}
    optima = sorted({r["pattern"]: r["refined"].T for r in with_ref}.items(), key=lambda kv: kv[1])
    summary = {
        "method": method, "T_star": T_star, "bang_bang": refined is not None,
        "switch_times_defined": refined is not None,
        "structure_message": structure.message,
        "pattern": _pattern(refined.structure.signs) if refined is not None else None,
        "direct": {"T": direct.T, "grid": cfg.grid, "rk4_substeps": cfg.rk_steps, "iterations": direct.iterations,
                   "status": direct.status, "wall_time_s": direct.wall_time,
                   "switch_times_estimate": structure.joint_switch_times()},
        "multistart": [{k: v for k, v in r.items() if k not in ("direct", "structure", "refined")} for r in starts],
        "local_optima": [{"pattern": p, "T": t} for p, t in optima],
        "phases": None if refined is None else {"signs": refined.structure.signs.tolist(),
                                                "durations": refined.structure.durations.tolist()},
        "refined": None if refined is None else {
            "T": refined.T, "iterations": refined.iterations, "status": refined.status,
            "wall_time_s": refined.wall_time, "rk6_steps": cfg.refine_steps, "shooting_residual": refined.residual,
            "T_direct_minus_refined": direct.T - refined.T},
        "verification": {"method": f"{sim.backend} integration rtol={cfg.verify_rtol:g}, restarted at each switch",
                         "final_state_residual_inf": float(np.max(np.abs(residual))),
                         "final_state_residual_scaled": miss},
        "pmp": None if pmp is None else {
            "ok": pmp.ok, "message": pmp.message, "residual_switch": pmp.residual_switch,
            "hamiltonian_max_dev": pmp.hamiltonian_max_dev, "sign_agreement": pmp.sign_agreement,
            "missed_switches": pmp.missed_switches, "extra_switches": pmp.extra_switches,
            "costate_final": pmp.costate_final, "condition_number": pmp.condition_number},
        "plan_peak_torque": per_joint(np.max(np.abs(plan.Q), axis=0)),
    }
    status = "ok"
    if pmp is not None and not pmp.ok:
        notes.append(f"maximum-principle check not passed: {pmp.message}")
        status = "warning"
    if refined is None:
        status = "warning"  # a grid solution: no exact switch times
    trajectories = {"plan": plan}
    extras = {"schedule": schedule, "reference": reference, "direct": direct, "structure": structure, "refined": refined, "pmp": pmp}
    if cubic is not None:
        Tc, trajectories["cubic"] = cubic
        answers["cubic_min_time"] = Tc
        summary["cubic"] = {"T": Tc, "ratio_to_T_star": Tc / T_star}
    rows = [[robot.joint_names[i], ", ".join(f"{t:.10f}" for t in switches[i]) or "none",
             ", ".join(f"{t:.6f}" for t in structure.joint_switch_times()[i]) or "none"] for i in range(n)]
    tables = {"switching": (["joint", "switch times (refined) [s]", f"direct estimate, N={cfg.grid} [s]"], rows)}
    tables["multi-start"] = (["initial guess", "IPOPT status", "iterations", "T direct [s]", "structure",
                              "T refined [s]", "note"],
                             [[r["guess"], r["status"], r.get("iterations", "-"), r.get("T_direct"),
                               r.get("pattern", "-"), r.get("T_refined") or "-", r.get("note", "")] for r in starts])
    summary["wall_times_s"] = clock
    return StageResult("optimal", status, "; ".join(notes), time.perf_counter() - tic, answers, summary,
                       tables, trajectories, extras)


def _finer_direct(robot, coarse, x0, xf, limits, cfg):
    """The direct OCP on ``cfg.fallback_grid`` intervals (at least the multi-start grid),
    warm-started from a coarse solution."""
    N = max(cfg.fallback_grid, cfg.grid)
    ocp = DirectOCP(robot, limits, N=N, M=cfg.rk_steps, tol=min(cfg.ipopt_tol, 1e-8), max_iter=cfg.max_iter,
                    hessian=cfg.hessian, max_wall_time=cfg.max_wall_time)
    s_c, s_f = np.linspace(0, 1, len(coarse.X)), np.linspace(0, 1, N + 1)
    X = np.column_stack([np.interp(s_f, s_c, coarse.X[:, j]) for j in range(coarse.X.shape[1])])
    mid = (np.arange(N) + 0.5) / N
    k = np.minimum((mid * len(coarse.U)).astype(int), len(coarse.U) - 1)
    d = ocp.solve(x0, xf, coarse.T, X, coarse.U[k])
    if not d.success:
        raise SolverError(f"IPOPT {d.status}")
    return d
