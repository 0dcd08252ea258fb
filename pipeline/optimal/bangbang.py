"""Bang-bang structure: detection on the direct solution, and exact switch times by multi-phase
shooting with the phase durations as the unknowns.

Detection classifies each interval of each joint as +1 / -1 (torque at its limit) or interior.
A short interior run between two bangs is a switch inside that run; its instant is placed where
the run's torque integral is matched by a pure bang-bang (the direct method averages a switch
over its interval). So is a longer run that goes monotonically from one bang to the opposite
one (a switch smeared by the interior point on a fine grid, up to a quarter of the horizon).
Any other long interior run is not a switch but a singular or constraint-free arc: the structure
is then reported as not bang-bang and no refinement is forced on it.

Refinement: phases are the intervals between consecutive switch instants (of any joint); phase j
holds the constant torque sigma_j * Qmax. Unknowns tau_j >= 0; solve
    min sum(tau)  s.t.  Phi_J(...Phi_1(x0; tau_1)...; tau_J) = xf
with each phase integrated by RK6 over a fixed number of steps scaled by tau_j, so the result
is exact to integrator tolerance, not to the grid. For a Pinocchio chain the SLSQP iterations take
each joint's switch instants as the unknowns instead (optimal.switch_times), so that switches of
different joints may change their order; the final Gauss-Newton polish is on the durations.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any, Sequence

import casadi as ca
import numpy as np

from pipeline.optimal.compiled import compiled
from pipeline.optimal.direct import DirectSolution, rk_step
from pipeline.optimal.structure import InteriorArc, MotionTask, Refined, RefineSettings, Structure, merge_phases, rk6_steps
from pipeline.optimal.switch_times import SwitchTimes
from pipeline.util.quiet import nlpsol_options
from pipeline.util.wall import WallGuard, ipopt_status_checked


def detect(direct: DirectSolution, limits, *, sat_tol: float, max_transition: int,
           names: Sequence[str] | None = None) -> Structure:
    """Read the switching structure off a direct solution (see module docstring); its interior
    arcs (a joint never at its limit: one arc over [0, T]) as ``arcs``, joints named by ``names``
    (default q1, q2, ...)."""
    U = direct.U / np.asarray(limits)[None, :]
    N, n = U.shape
    h = direct.T / N
    names = [f"q{i + 1}" for i in range(n)] if names is None else list(names)
    events: list[tuple[float, int]] = []  # (time, joint)
    first = np.zeros(n)
    problems = []
    arcs: list[InteriorArc] = []
    for i in range(n):
        s = U[:, i]
        cls = np.where(s > 1 - sat_tol, 1, np.where(s < -1 + sat_tol, -1, 0))
        k = 0
        runs = []
        while k < N:
            j = k
            while j < N and cls[j] == cls[k]:
                j += 1
            runs.append((int(cls[k]), k, j))
            k = j
        bangs = [r for r in runs if r[0] != 0]
        if not bangs:
            problems.append(f"joint {i + 1}: never at its limit")
            arcs.append(InteriorArc(i, names[i], 0.0, float(direct.T), float(direct.T)))
            first[i] = 1.0
            continue
        first[i] = bangs[0][0]
        for r, (c, a, b) in enumerate(runs):
            if c != 0:
                if r > 0 and runs[r - 1][0] == -c:  # a switch exactly on a grid point
                    events.append((a * h, i))
                continue
            L = b - a
            before = runs[r - 1][0] if r > 0 else None
            after = runs[r + 1][0] if r + 1 < len(runs) else None
            # on a fine grid IPOPT's barrier smears a switch over many intervals (|phi| is small
            # near it): a monotone run from one bang to the opposite one is still one switch,
            # up to a quarter of the horizon
            smeared = (before is not None and after is not None and before != after and L <= N // 4
                       and bool(np.all(np.diff(np.r_[before, s[a:b], after]) * (after - before) >= -sat_tol)))
            if L > max_transition and not smeared:
                problems.append(f"joint {i + 1}: interior arc over {L} intervals "
                                f"(t = {a * h:.4g} ... {b * h:.4g} s)")
                arcs.append(InteriorArc(i, names[i], a * h, b * h, float(direct.T)))
                continue
            mean = float(np.mean(s[a:b]))
            t0, span = a * h, L * h
            if before is not None and after is not None and before != after:
                # one switch: before on [t0, ts], after on [ts, t0+span]
                alpha = (mean - after) / (before - after)
                events.append((t0 + alpha * span, i))
            else:
                # a short pulse of the opposite sign inside (or at the end of) the run
                b0 = before if before is not None else after
                assert b0 is not None  # a joint with a bang has one next to each of its interior runs
                w = span * (b0 - mean) / (2 * b0)
                if w <= 1e-12 * direct.T:
                    continue
                if before is None:        # at the start: pulse on [0, w]
                    first[i] = -b0
                    events.append((t0 + w, i))
                elif after is None:       # at the end: pulse on [T-w, T]
                    events.append((t0 + span - w, i))
                else:                     # centred where the deficit is
                    c = t0 + span / 2
                    events += [(c - w / 2, i), (c + w / 2, i)]
    events.sort()
    times = [0.0] + [e[0] for e in events] + [direct.T]
    signs = [first.copy()]
    for _, i in events:
        nxt = signs[-1].copy()
        nxt[i] = -nxt[i]
        signs.append(nxt)
    durations = np.maximum(np.diff(times), 0.0)
    arcs.sort(key=lambda a: (a.t0, a.index))
    return Structure(np.array(signs), durations, not problems, "; ".join(problems), tuple(arcs))


def phase_map(robot, steps: int) -> ca.Function:
    """``Phi(x, u, tau)``: the state after tau seconds of constant torque u (RK6, ``steps``);
    built once per model and step count (kept on the robot: optimal.compiled)."""
    cache = compiled(robot).phase_maps
    if steps not in cache:
        n = robot.nq
        step = rk_step(robot.fn.ode, 2 * n, n, 1, "rk6")
        x, u, tau = ca.MX.sym("x", 2 * n), ca.MX.sym("u", n), ca.MX.sym("tau")
        xf = step.fold(steps)(x, ca.repmat(u, 1, steps), ca.repmat(tau / steps, 1, steps))
        cache[steps] = ca.Function("phase", [x, u, tau], [xf])
    return cache[steps]


def _phase_sensitivity(robot, steps: int) -> ca.Function:
    """``S(x, u, tau) -> (x(tau), dx(tau)/dx, dx(tau)/dtau)`` of the same RK6 phase map as
    :func:`phase_map`, differentiated step by step (the exact derivative of the discrete map):
    the augmented state [x, Phi, s] is folded over the steps, Phi <- A Phi, s <- A s + b / steps
    with A = d step / dx and b = d step / dh of one SX step. Cached per model and step count."""
    cache = compiled(robot).phase_sensitivities
    if steps not in cache:
        n = robot.nq
        nx = 2 * n
        step = rk_step(robot.fn.ode, nx, n, 1, "rk6")
        x, P, s = ca.SX.sym("x", nx), ca.SX.sym("P", nx, nx), ca.SX.sym("s", nx)
        u, h = ca.SX.sym("u", n), ca.SX.sym("h")
        xn = step(x, u, h)
        A, b = ca.jacobian(xn, x), ca.jacobian(xn, h)
        z = ca.vertcat(x, ca.vec(P), s)
        aug = ca.Function("aug", [z, u, h], [ca.vertcat(xn, ca.vec(A @ P), A @ s + b / steps)])
        zm, um, tm = ca.MX.sym("z", z.numel()), ca.MX.sym("u", n), ca.MX.sym("tau")
        zf = aug.fold(steps)(zm, ca.repmat(um, 1, steps), ca.repmat(tm / steps, 1, steps))
        x0 = ca.MX.sym("x0", nx)
        z0 = ca.vertcat(x0, ca.vec(ca.DM.eye(nx)), ca.DM.zeros(nx))
        zf0 = ca.Function("f", [zm, um, tm], [zf])(z0, um, tm)
        cache[steps] = ca.Function("phase_sens", [x0, um, tm],
                                   [zf0[:nx], ca.reshape(zf0[nx:nx + nx * nx], nx, nx), zf0[nx + nx * nx:]])
    return cache[steps]


def _phase_fns(robot, phase_steps):
    """(phase(j, x, u, tau) -> x_end, sens(j, x, u, tau) -> (x_end, Phi, s), flow or None) of the RK6 phase maps:
    Pinocchio's analytical ABA derivatives for a chain (optimal.phase_flow), CasADi's SX
    functions for a closed-form model; the same discrete map either way."""
    from pipeline.optimal.phase_flow import flow_for

    flow = flow_for(robot)
    if flow is not None:
        return (lambda j, x, u, tau: flow.phase(x, u, tau, phase_steps[j]),
                lambda j, x, u, tau: flow.phase_sensitivity(x, u, tau, phase_steps[j]), flow)
    maps = [phase_map(robot, m) for m in phase_steps]
    sens = [_phase_sensitivity(robot, m) for m in phase_steps]

    def sens_j(j, x, u, tau):
        xo, P, s_ = sens[j](x, u, tau)
        return np.array(xo).ravel(), np.array(P), np.array(s_).ravel()

    return (lambda j, x, u, tau: np.array(maps[j](x, u, tau)).ravel()), sens_j, None


def _shooting(robot, task: MotionTask, U, phase_steps):
    """(residual(tau), jacobian(tau) -> (residual, d residual / d tau)) of the multi-phase
    shooting map x_J(tau) - xf from x0 under the torques ``U`` (J, n), divided by the state scale."""
    phase, sens, flow = _phase_fns(robot, phase_steps)
    x0, xf, xs = task.x0, task.xf, task.x_scale

    last: dict = {}  # the phase start states of the latest forward pass, which a Jacobian at the same tau reuses

    def residual(tau):
        x, starts = np.asarray(x0, float), []
        for j in range(len(tau)):
            starts.append(x)
            x = phase(j, x, U[j], tau[j])
        last.clear()
        last[np.asarray(tau, float).tobytes()] = (starts, x)
        return (x - xf) / xs

    def jacobian(tau):
        x = np.asarray(x0, float)
        Ps, ss = [], []
        if flow is not None:  # a chain: phase start states by a forward pass, then every phase at once
            key = np.asarray(tau, float).tobytes()
            if key not in last:
                residual(tau)
            starts, x = last[key]
            Ps, ss = [None] * len(tau), [None] * len(tau)
            for m in sorted(set(phase_steps)):
                idx = [j for j in range(len(tau)) if phase_steps[j] == m]
                _, Pm, sm = flow.phases_sensitivity(np.array([starts[j] for j in idx]), U[idx], np.asarray(tau)[idx], m)
                for k, j in enumerate(idx):
                    Ps[j], ss[j] = Pm[k], sm[k]
        for j in range(len(tau) if flow is None else 0):
            x, P, s_ = sens(j, x, U[j], tau[j])
            Ps.append(P)
            ss.append(s_)
        Jm = np.empty((len(x), len(tau)))
        M = np.eye(len(x))
        for j in reversed(range(len(tau))):  # d x_J / d tau_j = Phi_J ... Phi_{j+1} s_j
            Jm[:, j] = M @ ss[j]
            M = M @ Ps[j]
        return (x - xf) / xs, Jm / xs[:, None]

    return residual, jacobian


def _newton_square(robot, task: MotionTask, guess: Structure, phase_steps, tol: float, max_iter: int = 40):
    """Damped Newton (chord steps while they contract) on the square system x_J(tau) = xf.

    With as many phases as states the durations are (locally) determined by the end conditions
    alone, so the minimum-time NLP reduces to root finding; its optimality is what the PMP check
    verifies. The Jacobian (exact sensitivities of the RK6 map) is refreshed only when a step
    contracts the residual by less than 4x; the other steps cost one RK6 pass. Returns
    (durations, scaled residual, linear solves) or None if the iteration does not converge with
    positive durations (the caller then solves the NLP)."""
    U = guess.signs * task.limits[None, :]
    residual, jac_pair = _shooting(robot, task, U, phase_steps)

    def jacobian(tau):
        return jac_pair(tau)[1]

    tau = np.asarray(guess.durations, float).copy()
    g, Jm = residual(tau), jacobian(tau)
    err = float(np.max(np.abs(g)))
    if err <= tol:
        return tau, err, 0
    fresh = True  # Jm was computed at the current tau
    for it in range(1, max_iter + 1):
        try:
            d = np.linalg.solve(Jm, -g)
        except np.linalg.LinAlgError:
            return None
        alpha = 1.0
        while alpha > 1e-4:
            trial = tau + alpha * d
            if np.all(trial > 0):
                gt = residual(trial)
                et = float(np.max(np.abs(gt)))
                if et < err or et <= tol:
                    break
            alpha /= 2
        else:
            if fresh:
                return None
            Jm, fresh = jacobian(tau), True  # a stale chord failed: retry with the exact Jacobian
            continue
        stalled = et >= 0.5 * err and float(np.max(np.abs(alpha * d))) <= 1e-15 * trial.sum()
        slow = et > 0.25 * err or alpha < 1.0
        tau, g, err = trial, gt, et
        if et <= tol or stalled:
            return tau, err, it
        if slow:
            Jm, fresh = jacobian(tau), True
        else:
            fresh = False
    return None


def refine(robot, x0, xf, limits, guess: Structure, **settings: Any) -> Refined:
    """Multi-phase shooting on the phase durations (module docstring).

    Parameters
    ----------
    robot : Robot
    x0, xf : (2n,) start and goal states [q; qd]
    limits : (n,) torque limits Qmax (N m or N)
    guess : the structure to refine (signs and guessed durations)
    **settings : the fields of :class:`~pipeline.optimal.structure.RefineSettings` (``steps`` and
        ``tol`` required; ``max_step`` s, ``x_scale`` (2n,), ``max_wall_time`` s); an unknown
        name raises TypeError.

    Phase j is integrated by RK6 with ``steps`` steps, doubled until the step tau_j/steps is
    below ``max_step`` (s) for the guessed duration: single shooting through a long phase of
    an unstable plant amplifies the local error, so long phases get proportionally more steps.
    Unknowns are the durations over their guessed total, and the final-state conditions are
    divided by ``x_scale`` (the typical size of each state), so tolerances are relative.
    As many phases as states: damped Newton on the end conditions (square, so the durations are
    fixed by them); more phases: the minimum-time NLP by IPOPT (SLSQP on the switch instants for
    a Pinocchio chain). Newton that fails hands over to them.
    """
    cfg = RefineSettings(**settings)
    return refine_task(robot, MotionTask.of(x0, xf, limits, cfg.x_scale), guess, cfg)


def refine_task(robot, task: MotionTask, guess: Structure, settings: RefineSettings) -> Refined:
    """:func:`refine` of a task and settings given as records."""
    from pipeline.optimal.phase_flow import flow_for

    counts = rk6_steps(guess.durations, settings.steps, settings.max_step)
    if len(guess.durations) == len(task.x0):
        tic = time.perf_counter()
        out = _newton_square(robot, task, guess, counts, max(settings.tol, 1e-14))
        if out is not None:
            d, res, it = out
            return Refined(Structure(guess.signs.copy(), d, True), float(d.sum()), res, it,
                           "Newton (square: phases = states)", time.perf_counter() - tic, res < 1e-8)
    if flow_for(robot) is not None:
        return _refine_sqp(robot, task, guess, settings)
    nlp = _refine_nlp(robot, task, guess, counts, settings)
    if nlp.success:
        return nlp
    # IPOPT on the durations can run off through the single-shooting map (T 5-13x too long on 2R
    # arms of the seed-0 corpus) or stall where two joints' switches should pass each other; SLSQP on
    # the switch instants (as for a chain) lets them pass, with its own iteration budget
    cap = min(settings.max_iter or SQP_ITER, SQP_ITER)
    sqp = _refine_sqp(robot, task, guess, replace(settings, max_iter=cap))
    # only a converged SLSQP stands in: one cut by its budget ends feasible but short of an optimum
    # (seed-0 corpus task planar_2r-002: 300 iterations, T 0.22 % above rockit's, where the finer grid's
    # structure refines to rockit's T)
    if not sqp.success or sqp.iterations >= cap:
        return nlp
    return replace(sqp, status=f"{sqp.status}, where IPOPT on the durations had failed")


def _merge(signs: np.ndarray, durations: np.ndarray, rel: float) -> tuple[Structure, list[int]]:
    """Phases shorter than ``rel`` x the total removed, equal neighbours merged."""
    ms, md, dropped = merge_phases(signs, durations, rel)
    return Structure(ms, md, True), dropped


# SLSQP restarts after its iteration limit: a restart resets the quasi-Newton Hessian, which on many
# phases (a Panda with inserted pulses, 39 phases) could stall short of the optimum (measured with
# durations as the unknowns: stuck at T + 3e-5 s after 1000 iterations without restarts, converged
# in 221 with one)
RESTARTS = 4


SQP_ITER = 300  # the cap of SLSQP where it stands in for a failed IPOPT refinement (refine_task)
SLSQP_MAXITER = 200  # iterations per SLSQP run (then a restart, up to RESTARTS)


def _slsqp(robot, task: MotionTask, guess: Structure, phase_steps, tol: float, guard: WallGuard | None = None,
           budget: int | None = None):
    """One SLSQP solve of min T over each joint's switch instants (optimal.switch_times) s.t.
    x(T) = xf: (structure of the result, iterations, message). At most ``budget`` iterations over
    all restarts (None: RESTARTS + 1 runs of SLSQP_MAXITER); ``guard`` (util.wall) only raises.
    Phase p of the sorted layout is integrated with ``phase_steps[p]`` RK6 steps (a phase of zero
    length, where two instants cross, is the identity)."""
    from scipy.optimize import minimize

    par, z0 = SwitchTimes.of(guess)
    E, limits = par.E, task.limits
    maps: dict = {}  # the shooting functions of each order of the switches met
    memo: dict = {}  # a line-search trial needs the end state only; the Jacobian only at accepted points

    def at(z):
        if guard is not None:
            guard.check()
        key = z.tobytes()
        if key not in memo:
            memo.clear()
            order, d, signs = par.layout(z)
            okey = order.tobytes()
            if okey not in maps:
                maps[okey] = _shooting(robot, task, signs * limits[None, :], phase_steps)
            memo[key] = {"order": order, "d": d, "fns": maps[okey]}
        return memo[key]

    def g(z):
        m = at(z)
        if "r" not in m:
            m["r"] = m["fns"][0](m["d"])
        return m["r"]

    def jac(z):
        m = at(z)
        if "J" not in m:
            m["r"], J_tau = m["fns"][1](m["d"])
            m["J"] = par.chain(m["order"], J_tau)
        return m["J"]

    A = par.ordering()
    unit_T = np.eye(E + 1)[E]
    z, iters, message = z0, 0, "no iteration left in its budget"
    for _ in range(RESTARTS + 1):
        left = SLSQP_MAXITER if budget is None else min(SLSQP_MAXITER, budget - iters)
        if left <= 0:
            break
        res = minimize(lambda z: float(z[E]), z, jac=lambda z: unit_T, method="SLSQP",
                       bounds=[(0.0, None)] * (E + 1),
                       constraints=[{"type": "eq", "fun": g, "jac": jac},
                                    {"type": "ineq", "fun": lambda z: A @ z, "jac": lambda z: A}],
                       options={"ftol": max(tol, 1e-15), "maxiter": left})
        z, iters, message = np.maximum(res.x, 0.0), iters + int(res.nit), str(res.message)
        if res.status != 9:  # 9: iteration limit
            break
    return par.structure(z), iters, message


def _refine_sqp(robot, task: MotionTask, guess: Structure, settings: RefineSettings, coarse: int = 4,
                presolve: int = 4) -> Refined:
    """min T s.t. x(T) = xf over each joint's switch instants by SLSQP (scipy), with the exact
    shooting Jacobian of a Pinocchio chain (optimal.phase_flow), for a chain's many phases.

    The switch instants, not the phase durations, are the unknowns, so that the switches of
    different joints may pass each other (optimal.switch_times: with durations a phase between two
    joints' switches that should swap collapses, and the solver stops short of the optimum).
    A first solve runs on 1/(``coarse`` x ``presolve``) of the RK6 steps per phase (at least 2), to
    start the next one near its optimum. The iterations then run on 1/``coarse`` of the RK6 steps per phase (~8e-10 state error on a UR5 at
    16 steps; the switching conditions of the result then hold to ~1e-9, first order in that error:
    at 8 steps a 3R arm's reached 1.1e-6, above the maximum-principle check's 1e-6). Phases that
    collapse (< 1e-9 T: a pulse whose two switches met, or a switch at 0 or T; a solver leaves them
    at ~1e-12, which the maximum-principle check would read as a switch) are removed. Then
    minimum-norm Gauss-Newton steps on the full step counts make the end conditions hold to
    rounding: they move tau by delta = O(coarse error) across the feasible set, and T is
    stationary there, so T changes by O(delta^2) ~ 1e-15 from the optimum of the fine map
    (measured on the UR5: 1e-15 from IPOPT's fine-map optimum). At most ``settings.max_iter``
    SLSQP iterations in all; past ``max_wall_time`` it raises OutOfWallTime (util.wall)."""
    tic = time.perf_counter()
    guard = WallGuard(settings.max_wall_time, "the refinement (SLSQP on the switch instants)")
    layout, iters, status = _presolved(robot, task, guess, settings, (coarse * presolve, coarse), guard)
    if not np.all(np.isfinite(layout.durations)):  # SLSQP diverged (seed-0 corpus planar_2r-021, in a dask worker)
        return Refined(guess, float(np.sum(guess.durations)), float("inf"), iters, f"SLSQP diverged: switch instants not finite ({status})",
                       time.perf_counter() - tic, False)
    # a collapsed phase has length 0 (an active-set solver puts it there exactly or at ~1e-12):
    # removing it leaves the other phases' optimality conditions as they are
    structure, dropped = _merge(layout.signs, layout.durations, 1e-9)
    T_sqp = float(layout.durations.sum())
    if len(structure.durations) < len(task.x0):  # fewer phases than end conditions: this structure cannot fit
        return Refined(structure, T_sqp, float("inf"), iters,
                       f"SLSQP: {len(dropped)} phases collapsed, {len(structure.durations)} left for {len(task.x0)} "
                       "end conditions", time.perf_counter() - tic, False, dropped=dropped)
    d, res_ = _polish(robot, task, structure, settings, coarse)
    return Refined(Structure(structure.signs.copy(), d, True), float(d.sum()), res_, iters, f"SLSQP ({status})",
                   time.perf_counter() - tic, res_ < 1e-8, dropped=dropped)


def _presolved(robot, task: MotionTask, guess: Structure, settings: RefineSettings, divisors: tuple[int, int],
               guard: WallGuard) -> tuple[Structure, int, str]:
    """(layout, SLSQP iterations, SLSQP's message) of the solves on 1/divisor of the RK6 steps per
    phase (at least 2), each started from the last, sharing ``settings.max_iter`` iterations."""
    steps, max_step = settings.steps, settings.max_step
    coarse = divisors[-1]
    start, iters, layout, status = guess, 0, guess, ""
    for div in divisors:
        # most iterations run on a map with 1/presolve of the steps, whose optimum is within its
        # error of the coarse one: the coarse solve from there then needs few (Panda: 55 + 2
        # iterations in 0.6 s instead of 57 in 2.0 s, the same T to 1e-15)
        by_phase = [max(2, m // div) for m in rk6_steps(start.durations, steps, max_step)]
        if div != coarse and by_phase == [max(2, m // coarse) for m in rk6_steps(start.durations, steps, max_step)]:
            continue  # no fewer steps to presolve on
        budget = None if settings.max_iter is None else settings.max_iter - iters
        layout, its, status = _slsqp(robot, task, start, _steps_by_position(start, by_phase), settings.tol,
                                     guard=guard, budget=budget)
        start, iters = layout, iters + its
    return layout, iters, status


def _polish(robot, task: MotionTask, structure: Structure, settings: RefineSettings, coarse: int
            ) -> tuple[np.ndarray, float]:
    """(durations, scaled residual): minimum-norm Gauss-Newton steps on the end conditions with
    the full RK6 step counts, from the structure's durations (at most 6, each accepted only if it
    reduces the residual and keeps every duration positive)."""
    d = structure.durations.copy()
    fine = rk6_steps(d, settings.steps, settings.max_step)
    U = structure.signs * task.limits[None, :]
    residual = _shooting(robot, task, U, fine)[0]
    # chord steps: the coarse map's Jacobian differs from the fine one's by ~ its error, so each
    # step contracts the residual by about that factor and one fine RK6 pass per step suffices
    Jm = _shooting(robot, task, U, [max(2, m // coarse) for m in fine])[1](d)[1]
    g = residual(d)
    for _ in range(6):  # minimum-norm Gauss-Newton on the end conditions
        if float(np.max(np.abs(g))) <= settings.tol:
            break
        trial = d - np.linalg.lstsq(Jm, g, rcond=None)[0]
        if np.any(trial <= 0):
            break
        gt = residual(trial)
        if float(np.max(np.abs(gt))) >= float(np.max(np.abs(g))):
            break
        d, g = trial, gt
    return d, float(np.max(np.abs(g)))


def _steps_by_position(guess: Structure, phase_steps: list[int]) -> list[int]:
    """RK6 steps for each phase of the switch-instant layout (optimal.switch_times), which has one
    phase per switch of any joint plus one: the guess's count of the phase each layout phase
    starts in (a boundary where k joints switch at once opens k - 1 phases of zero length)."""
    out = [phase_steps[0]]
    for j in range(1, len(guess.durations)):
        out += [phase_steps[j]] * int(np.count_nonzero(guess.signs[j] != guess.signs[j - 1]))
    return out


IPOPT_MAXITER = 300  # the refinement NLP's iteration cap unless its settings give one
WARM_ITER = 80  # of it, the cap of the first (warm-start) attempt


def feasible_start(robot, task: MotionTask, guess: Structure, phase_steps, tol: float = 1e-10,
                   max_iter: int = 30) -> np.ndarray:
    """The guessed durations moved onto the end conditions x_J(tau) = xf by damped minimum-norm
    Gauss-Newton steps (tau >= 0; exact RK6 sensitivities), or the guess if that does not lower
    the residual. The minimum-time NLP then starts feasible: from a direct grid's durations
    (residual ~1e-2 of the state scale) IPOPT's first steps through the single-shooting map of
    an unstable arm ran off to T 7x too long (seed-0 corpus task planar_2r-002, N = 120: restoration
    failed); from this start it converges in 40 iterations to T within rockit's error."""
    U = guess.signs * task.limits[None, :]
    residual, jac_pair = _shooting(robot, task, U, phase_steps)
    tau = np.asarray(guess.durations, float).copy()
    g = residual(tau)
    err = float(np.max(np.abs(g)))
    for _ in range(max_iter):
        if err <= tol:
            break
        d = -np.linalg.lstsq(jac_pair(tau)[1], g, rcond=None)[0]
        alpha = 1.0
        while alpha > 1e-4:
            trial = np.maximum(tau + alpha * d, 0.0)
            gt = residual(trial)
            et = float(np.max(np.abs(gt)))
            if np.isfinite(et) and et < err:
                break
            alpha /= 2
        else:
            break
        tau, g, err = trial, gt, et
    return tau


def _refine_nlp(robot, task: MotionTask, guess: Structure, phase_steps, settings: RefineSettings) -> Refined:
    """min sum(tau) s.t. x_J(tau) = xf, tau >= 0 by IPOPT (any number of phases), from the
    guess made feasible (:func:`feasible_start`)."""
    J = len(guess.durations)
    guess = Structure(guess.signs, feasible_start(robot, task, guess, phase_steps), guess.bang_bang)
    T0 = max(float(np.sum(guess.durations)), 1e-300)
    sigma = ca.MX.sym("sigma", J)
    x: Any = ca.DM(task.x0)
    for j in range(J):
        x = phase_map(robot, phase_steps[j])(x, ca.DM(guess.signs[j] * task.limits), T0 * sigma[j])
    g = (x - ca.DM(task.xf)) / ca.DM(task.x_scale)
    tol = settings.tol
    nlp: dict[str, Any] = {"x": sigma, "f": ca.sum1(sigma), "g": g}
    # quasi-Newton Hessian: exact second derivatives through the folded RK6 cost more than they
    # save on a problem with a handful of unknowns; convergence to tol is still reached.
    max_iter = IPOPT_MAXITER if settings.max_iter is None else max(int(settings.max_iter), 0)
    # first a warm start: IPOPT's default bound push (1e-2) moves a short phase (sigma ~ 5e-3) off the
    # feasible start, and from there the quasi-Newton steps ran off to T 15x too long (seed-0 corpus task
    # planar_2r-007: 300 iterations, 40 s; pushed by 1e-9: 26 iterations); then, if that fails, the
    # default push (planar_2r-002's 120-interval structure converges only so)
    # One iteration budget for both attempts: the warm one gets at most WARM_ITER of it (where it
    # converges it took 20-40 iterations; where it fails it ran to its cap, 300 iterations of ~30 ms
    # on a 10-phase 2R structure), the default push the rest, so a refinement never costs more
    # iterations than max_iter.
    tic = time.perf_counter()
    left = max_iter
    for push in (1e-9, 1e-2):
        cap = min(left, WARM_ITER) if push < 1e-3 else left
        opts = nlpsol_options({"tol": tol, "max_iter": cap, "constr_viol_tol": tol, "acceptable_tol": 1e-10,
                               "hessian_approximation": "limited-memory", "max_wall_time": settings.max_wall_time,
                               "bound_push": push, "bound_frac": push})
        solver = ca.nlpsol("refine", "ipopt", nlp, opts)
        sol = solver(x0=guess.durations / T0, lbx=0, ubx=np.inf, lbg=0, ubg=0)
        st = solver.stats()
        its = int(st.get("iter_count", -1))  # the attempt that counts (pulse rounds scale their budget by it)
        if bool(st.get("success")) and float(np.max(np.abs(np.array(sol["g"])))) < 1e-8:
            break
        left -= max(its, 0)
        if left <= 0:
            break
    wall = time.perf_counter() - tic
    d = np.array(sol["x"]).ravel() * T0
    res = float(np.max(np.abs(np.array(sol["g"]))))  # relative to the state scale
    structure, dropped = _merge(guess.signs, d, 1e-12)  # collapsed phases removed, equal neighbours merged
    status = ipopt_status_checked(str(st.get("return_status")), "the refinement (IPOPT on the phase durations)",
                                  settings.max_wall_time)
    return Refined(structure, float(d.sum()), res, its, status, wall, bool(st.get("success")) and res < 1e-8,
                   dropped=dropped)
