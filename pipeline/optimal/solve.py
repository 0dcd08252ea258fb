"""Time-optimal, torque-limited rest-to-rest motion with exact switch times, as named steps.

1. ``multistart``: direct multiple shooting with free T on a coarse grid (optimal.direct) from
   every initial torque pattern (a coupled arm has several local optima), each solution's
   bang-bang structure detected (optimal.bangbang.detect), short pulses included;
2. ``refine_candidates``: multi-phase shooting on the phase durations per distinct structure
   whose direct T is near the best -> exact T and switches;
3. ``select``: the best refined optimum; a structure that is not bang-bang is never forced:
   the direct OCP is re-solved on a finer grid and reported as such; ``interior_step`` names its
   interior arcs (joint, interval) and, by a second solve with T fixed (optimal.secondary), picks
   one motion among those of the same T and tells slack arcs from singular ones;
4. ``plan_for``: the nominal model integrated under the torque schedule (CVODES by default,
   restarting at every switch) and its final state checked against the goal, independently
   of the Runge-Kutta schemes;
5. ``verify``: Pontryagin's necessary conditions (optimal.pmp); a pulse the switching functions
   ask for but the structure lacks is inserted and the refinement (and the plan) repeated.

The steps hand on frozen records (optimal.records): a ``StartRow`` per start (the refinement
step returns new rows, never changes them), a ``Certificate`` of the maximum principle's checks
(``certificate_of``), and a ``Verdict`` (``verdict``). Everything a step computes is memoised
per start index, so the parent's idle-time work while forked workers finish (``_idle``) is
reused, never repeated. Deterministic: a structure is always refined from the first start, in
guess order, that found it, whatever the worker count; and every step is bounded by iteration
counts (IPOPT's max_iter, SLSQP's caps, pulse rounds of at most PULSE_ITERATIONS x their
refinement's iterations), never by the clock: optimal.max_wall_time only stops a run that hangs,
with a failure that says so (util.wall).
"""

from __future__ import annotations

import importlib
import os
import threading
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from pipeline.optimal.bangbang import WARM_ITER, detect, refine
from pipeline.optimal.cubic import cubic_min_time
from pipeline.optimal.direct import (
    CollocationOCP,
    DirectOCP,
    DirectSolution,
    cubic_state_guess,
    direct_ocp,
    initial_guesses,
    pumping_guesses,
    resampled,
    time_estimate,
)
from pipeline.optimal.fold import fold_guess
from pipeline.optimal.mesh import MeshSettings, refine_mesh
from pipeline.optimal.phase_flow import flow_for
from pipeline.optimal.pmp import (
    COND_LIMIT,
    FINAL_STATE_TOL,
    HAMILTONIAN_TOL,
    SIGN_TOL,
    SWITCH_TOL,
    PMPCheck,
    verify_bang_bang,
)
from pipeline.optimal.records import (
    Certificate,
    Check,
    GapEstimate,
    OptimalFailed,
    OptimalTask,
    PlanCandidate,
    StartRow,
    no_convergence,
)
from pipeline.optimal.secondary import OBJECTIVE, SECONDARY_EPS, FixedTimeSettings, Secondary, hierarchical, named
from pipeline.optimal.solver_base import SolverBase
from pipeline.optimal.state_limited import collocation_plan
from pipeline.optimal.stationary import stationary
from pipeline.optimal.structure import InteriorArc, MotionTask, Refined, RefineSettings, Structure
from pipeline.sim.casadi_backend import reference_from_schedule
from pipeline.sim.plan import Plan
from pipeline.sim.runs import run_law
from pipeline.sim.trajectory import TorqueSchedule
from pipeline.sim.verdict import Verdict, VerdictKind
from pipeline.spec.faults import SolverError
from pipeline.util.parallel import Forked, available_workers, fork_map
from pipeline.util.wall import OutOfWallTime, out_of_time_message

__all__ = ["OptimalFailed", "OptimalSolution", "PlanCandidate", "TimeOptimal", "certificate_of", "gap_estimate",
           "chattering", "insert_pulses", "local_optima", "pattern", "plan_of", "verdict"]


@dataclass
class OptimalSolution:
    """What ``TimeOptimal.solve`` found (library-level; the stage turns it into a report).

    ``certificate`` is the maximum principle's check as a Certificate (``certificate_of``);
    ``starts`` the multi-start rows, refined ones with their refined T.
    """

    candidate: PlanCandidate
    direct: DirectSolution | None  # None for a continuation (``TimeOptimal.continued``)
    structure: Structure
    refined: Refined | None
    pmp: PMPCheck | None
    starts: list[StartRow]
    local_optima: list[tuple[str, float]]
    cubic_T: float | str | None
    notes: list[str] = field(default_factory=list)
    clock: dict[str, float] = field(default_factory=dict)
    certificate: Certificate | None = None
    interior_arcs: tuple[InteriorArc, ...] = ()  # of the plan's grid motion, when no structure refined
    secondary: Secondary | None = None  # the hierarchical second solve whose motion the plan follows
    gap: GapEstimate | None = None  # how far above the optimum an unverified T may be (gap_estimate)


def pattern(signs: np.ndarray) -> str:
    """'+-/+-+' : each joint's torque sign sequence."""
    out = []
    for i in range(signs.shape[1]):
        s = [signs[0, i]] + [b for a, b in zip(signs[:-1, i], signs[1:, i]) if b != a]
        out.append("".join("+" if v > 0 else "-" for v in s))
    return "/".join(out)


def insert_pulses(structure: Structure, missed, width: float = 0.0, narrow: float = 1.0) -> Structure:
    """The structure whose torques follow the switching functions: each missed (i, t) is a sign
    change of phi_i at t where joint i's torque keeps its sign, so joint i switches at its own
    switches (phi_i's zeros, by construction) and at each missed t.

    Which way round: the schedule's torque agrees with -sign(phi_i) on all but a short stretch
    (the check fails on < 1 % of the grid), so of the two sign sequences switching at these times
    the one that agrees with the current torque over the longer time is taken. An odd crossing in
    a joint's last arc is then one switch there and the torque flipped to T (measured on 2R and
    PR arms, rest to rest: a pulse centred there collapses and the round fails); a pair in one arc
    bounds a pulse; ``narrow`` < 1 shrinks such a pulse to that fraction of its width about its
    centre (a seed the refinement grows, :func:`_narrowed`). ``width`` > 0 instead adds a pulse of
    that width centred at each missed t (clipped to [0, T]), the torque elsewhere unchanged."""
    T = float(np.sum(structure.durations))
    own = structure.joint_switch_times()
    if narrow < 1.0 and width <= 0:
        missed = _narrowed(missed, own, narrow)
    first = structure.signs[0].copy()
    switches: list[list[float]] = [list(ts) for ts in own]
    for i, t in missed:
        i = int(i)
        switches[i] += [max(t - width / 2, 0.0), min(t + width / 2, T)] if width > 0 else [float(t)]
    for i in range(len(first)):
        switches[i].sort()
        if width <= 0 and _agreement(first[i], own[i], -first[i], switches[i], T) > 0:
            first[i] = -first[i]
    events = sorted((t, i) for i in range(len(first)) for t in switches[i])
    times = [0.0] + [e[0] for e in events] + [T]
    signs = [first]
    for _, i in events:
        s = signs[-1].copy()
        s[i] = -s[i]
        signs.append(s)
    return Structure(np.array(signs), np.maximum(np.diff(times), 0.0), True)


def _narrowed(missed, own: list[list[float]], factor: float) -> list[tuple[int, float]]:
    """The missed crossings with each pair of one joint that has none of its own switches between
    them (a pulse) moved to ``factor`` times their distance about their centre.

    Why a seed and not the whole pulse: the refinement starts by projecting its guess onto the end
    conditions (``bangbang.feasible_start``), and on an arm that is unstable under bang-bang torques
    a pulse of its full width moves the end state too far for that projection. Measured on the seed-0
    corpus task planar_2r-029 (a pulse of 22.7 ms asked for in a 1.236 s schedule): projected from
    a pulse of the full width, 5 % or 10 % of it, the end residual stayed at 0.5-3 of the state scale
    and IPOPT ran off (T 2-14 s, with the quasi-Newton or the exact Hessian); from 0.1 % (23 us) the
    projection reached 4e-13 with T lower by 1.2e-6 s (the pulse pays), and the refinement grew it
    to 4.8 ms: T 1.2361062 -> 1.2358764 s, the maximum-principle check passed."""
    out: list[tuple[int, float]] = []
    for i in sorted({int(j) for j, _ in missed}):
        ts = sorted(float(t) for j, t in missed if int(j) == i)
        k = 0
        while k < len(ts):
            a = ts[k]
            b = ts[k + 1] if k + 1 < len(ts) else None
            if b is not None and not any(a < s < b for s in own[i]):
                c, half = 0.5 * (a + b), 0.5 * factor * (b - a)
                out += [(i, c - half), (i, c + half)]
                k += 2
            else:
                out.append((i, a))
                k += 1
    return out


def chattering(rounds: list[tuple[float, list]], names) -> str | None:
    """A sentence naming a likely singular arc where pulse rounds chatter towards one, else None.

    ``rounds``: (T, missed switches of the check at that T) before and after each pulse round that
    was kept. A joint whose check asked for pulses again and again on overlapping intervals, each
    round lowering T by less, is approximating an interior torque by ever more switches (a chattering
    or singular arc; seed-0 corpus task planar_2r-012: joint 1 on ~[0.459, 0.501] s, T lower by 8.4e-6,
    1.6e-6, 5.6e-7 s, the switching function there 2.3e-3, 6.6e-4, 3.1e-4 of its scale). The limit of
    T is estimated by Aitken's extrapolation of the last three (an estimate, not a bound)."""
    if len(rounds) < 3:
        return None
    Ts = [T for T, _ in rounds]
    steps = np.diff(Ts)
    if not (np.all(steps < 0) and np.all(np.abs(steps[1:]) < np.abs(steps[:-1]))):
        return None
    for i in sorted({int(j) for _, missed in rounds for j, _ in missed}):
        spans = [[t for j, t in missed if int(j) == i] for _, missed in rounds]
        if any(len(ts) < 2 for ts in spans):
            continue
        a, b = max(min(ts) for ts in spans), min(max(ts) for ts in spans)
        if a >= b:  # not one interval asked for in every round
            continue
        d1, d2 = steps[-2], steps[-1]
        limit = Ts[-1] - d2 * d2 / (d2 - d1) if d2 != d1 else Ts[-1]
        return (f"joint {names[i]}: {len(rounds) - 1} pulse rounds asked for pulses on ~[{a:.4g}, {b:.4g}] s again, "
                f"each lowering T by less ({', '.join(f'{-d:.2g}' for d in steps)} s): a singular (chattering) arc "
                f"there, likely, not refined; T's limit by Aitken's extrapolation ~{limit:.10g} s (an estimate)")
    return None


def _agreement(s_old: float, old: list[float], s_new: float, new: list[float], T: float) -> float:
    """(time where the sign sequences agree) - (time where they differ): two signals on [0, T],
    starting with s_old / s_new and flipping at ``old`` / ``new``; > 0 if the flipped start
    sequence agrees longer than the unflipped one would (their sum is 0 at equal lengths)."""
    edges = sorted({0.0, T, *old, *new})
    total = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        m = 0.5 * (a + b)
        u_old = s_old * (-1) ** int(np.searchsorted(old, m))
        u_new = s_new * (-1) ** int(np.searchsorted(new, m))
        total += (b - a) * (1.0 if u_old == u_new else -1.0)
    return total


WANDER = 0.05  # a refined T this far above its direct T is not the structure's optimum (TimeOptimal.trusted): a
# coarse grid can under-estimate too (1.8 % on a PR arm with a singular arc, seed-5 corpus task planar_pr-000)
LINE = "line, 0 (exact Hessian)"  # the labels of TimeOptimal.line_start's guesses
LINE_FINE = "line, 0 (exact Hessian, finer grid)"
PLAN_LOSS = 5e-3  # a re-timed collocation plan this much longer than its solution is meshed (TimeOptimal.meshed_plan):
# issue 30's 0.5 % for an uncertified T
TURNS = 1.0  # a move of more than this many turns: the line start on the finer grid (TimeOptimal.line_start)
PULSE_SEED = 1e-3  # a pulse is inserted at this fraction of the width its switching function asks for (_narrowed)
PULSE_ITERATIONS = 5        # a pulse round's iterations: at most this many times its refinement's ...
PULSE_ITERATIONS_MIN = WARM_ITER + 100  # ... but at least this many (an iteration count: the same on any
# machine): the refinement's warm attempt may take WARM_ITER of them, and its default-push attempt then
# needs its own ~30-100 (measured on PR arms, seed-0 corpus: at 100 in all the second attempt had 20
# and stopped 3e-8 s short; with 100 of its own it converged in 27-32)


class TimeOptimal(SolverBase):
    """One time-optimal problem: robot, torque limits, boundary states and numerical settings.

    Parameters
    ----------
    robot : Robot          the nominal model
    limits : (n,) array    torque limits |Q_i| <= limits_i
    x0, xf : (2n,) arrays  start and goal states [q; qd]
    cfg                    spec.config.OptimalConfig
    sim                    spec.config.SimulateConfig (the plan's integration backend)
    cubic : bool           also find the shortest admissible cubic (in a worker's idle time)
    progress : callable    hears one line per step (the CLI prints them), or None
    """

    SAYS_STARTS = True

    def __init__(self, robot, limits, x0, xf, cfg, sim, cubic: bool = True,
                 progress: Callable[[str], None] | None = None):
        super().__init__(OptimalTask(robot, limits, x0, xf), cfg, sim, progress)
        self.cubic = cubic
        self.xs = DirectOCP.state_scale(x0, xf, max(time_estimate(robot, x0, xf, self.limits), 1e-300))
        self.starts: dict[int, StartRow] = {}
        self._refined: dict[Any, Refined] = {}  # by start index, or "finer" (select)
        self._checks: dict[Any, Any] = {}
        self._plans: dict[Any, PlanCandidate] = {}
        self._prefetch: list[threading.Thread] = []
        self.plan_notes: list[str] = []  # what planning a collocation solution found (plan_for)
        self.secondary: Secondary | None = None  # set by interior_step
        self.finer_T: float | None = None  # the finer grid's direct T, once solved (finer_direct)

    # ---- memoised steps -----------------------------------------------------------------------
    def _refine(self, structure: Structure, max_iter: int | None = None) -> Refined:
        """The refinement of ``structure``, at most ``max_iter`` optimiser iterations (None: the
        method's own cap); optimal.max_wall_time only guards against a hang (util.wall)."""
        c = self.cfg
        return refine(self.robot, self.x0, self.xf, self.limits, structure, steps=c.refine_steps, tol=c.refine_tol,
                      max_step=c.refine_max_step, x_scale=self.xs, max_wall_time=c.max_wall_time, max_iter=max_iter)

    def refined_from(self, i: int) -> Refined:
        """The refinement of start i's structure (a pure function of the start), computed once."""
        if i not in self._refined:
            self._refined[i] = self.trusted(self._refine(self.starts[i].structure), self.starts[i].T_direct)
        return self._refined[i]

    def trusted(self, rf: Refined, T_direct: float | None) -> Refined:
        """``rf``, marked failed if its T is more than WANDER above the direct T it started from:
        the direct grid over-estimates a structure's optimum (by ~0.2 % on 24 intervals), so such a
        T is another solution of the shooting map, not this structure's optimum (measured on a 2R arm,
        seed-0 corpus task planar_2r-002: a refinement 'converged' to T 10 % above its direct T)."""
        if rf.success and T_direct is not None and rf.T > T_direct * (1 + WANDER):
            return replace(rf, success=False, status=f"{rf.status}, but T {rf.T:.6g} s is "
                           f"{100 * (rf.T / T_direct - 1):.1f} % above the direct {T_direct:.6g} s")
        return rf

    def _check(self, refined: Refined) -> PMPCheck:
        return verify_bang_bang(self.robot, self.x0, refined.structure, self.limits, xf=self.xf,
                                rtol=self.cfg.verify_rtol, grid=self.cfg.pmp_grid)

    def checked(self, i):
        """Pontryagin's check of ``refined_from(i)``, computed once."""
        if i not in self._checks:
            self._checks[i] = self._check(self._refined[i])
        return self._checks[i]

    # ---- step 1: multi-start -----------------------------------------------------------------
    def _start(self, guess, ocp: "DirectOCP | CollocationOCP", q0, qf, hint_U):
        """One multi-start solve and its structure (a StartRow), or for the item "cubic" the
        shortest admissible cubic's T (or why not); runs in a forked worker."""
        if guess == "cubic":  # the cubic needs nothing else: it fills a worker's idle time
            try:
                return cubic_min_time(self.robot, q0, qf, self.limits, hint_U)
            except SolverError as exc:
                return str(exc)
        row = self.start_row(guess, ocp)
        if row.converged:
            st = detect(row.direct, self.limits, sat_tol=self.cfg.saturation_tol, max_transition=self.cfg.max_transition)
            row = replace(row, structure=st, pattern=pattern(st.signs), bang_bang=st.bang_bang)
        return row

    def _idle(self, done: dict, n_items: int) -> None:
        """The parent's wait for the other workers: refine, check and integrate its own best
        start ahead of time (usually the structure that wins; if not, only idle time was spent)."""
        # item k of the pool is start k, or k - 1 behind the cubic at item 1
        mine = {k - (self.cubic and k > 1): r for k, r in done.items()
                if isinstance(r, StartRow) and r.bang_bang and self.cfg.refine}
        if not mine or len(done) == n_items:  # serial: nothing to overlap
            return
        i = min(mine, key=lambda k: (mine[k].T_direct, k))
        self.starts[i] = mine[i]
        if self.refined_from(i).success:
            self.check_and_plan(i)

    def worker_out_of_time(self) -> OutOfWallTime:
        """The failure of a forked worker that outlived every solve's guard (fork_map's timeout)."""
        return OutOfWallTime(out_of_time_message("a multi-start worker", self.cfg.max_wall_time))

    def check_and_plan(self, i) -> None:
        """Pontryagin's check and the plan of start i's refinement, memoised; from 4 joints on the
        check runs in a forked child beside the plan's integration (each takes ~0.5-1 s on a UR5;
        on smaller arms a fork costs more than it saves)."""
        if not self.cfg.pmp_check or i in self._checks:
            self.plan_for(self._refined[i], key=i)
            return
        for th in self._prefetch:  # no fork while an import thread runs
            th.join()
        child = Forked(lambda: self._check(self._refined[i]), enabled=self.n >= 4)
        self.plan_for(self._refined[i], key=i)
        self._checks[i] = child.result()

    def multistart(self, q0, qf) -> tuple[list[StartRow], float | str | None]:
        """Every initial guess solved on the coarse grid: (rows in guess order, cubic T or why not)."""
        c = self.cfg
        try:
            ocp = self.ocp(c.grid, c.ipopt_tol)
        except (RuntimeError, SolverError) as exc:
            raise OptimalFailed(f"could not build the direct OCP: {exc}") from None
        self.lap("build_direct_nlp")
        guesses = initial_guesses(self.robot, self.x0, self.xf, self.limits, c.grid, c.multistart)
        guesses += pumping_guesses(self.robot, self.x0, self.xf, self.limits, c.grid, guesses[0])
        line_ocps = self.line_start(guesses, c.grid)
        self.say(f"{len(guesses)} starts on a {c.grid}-interval grid")
        workers = available_workers(c.workers)
        if self.n == 1:  # a fork costs ~10 ms (copy-on-write faults), more than the few-ms solves of one joint
            workers = 1
        # the cubic second: a worker that is not the parent usually takes it, and the parent, which
        # does the speculative work above at the end, carries the longest chain
        items = guesses[:1] + (["cubic"] if self.cubic else []) + guesses[1:]
        parent, prefetch = os.getpid(), self._prefetch

        def start(g):
            # a chain's refinement calls scipy's SLSQP, whose import takes ~1 s: import it in a thread
            # of the parent (only after fork_map has forked its children, and joined before any
            # later fork) while IPOPT, which releases the GIL, solves the first start
            if not prefetch and os.getpid() == parent and flow_for(self.robot) is not None:
                prefetch.append(threading.Thread(target=importlib.import_module, args=("scipy.optimize",), daemon=True))
                prefetch[0].start()
            return self._start(g, line_ocps.get(g[0], ocp), q0, qf, guesses[0][1])

        try:
            done = fork_map(start, items, workers, timeout=c.max_wall_time * len(guesses) + 30.0,
                            idle=lambda d: self._idle(d, len(items)), on_timeout=self.worker_out_of_time)
        finally:
            for th in prefetch:
                th.join()
        cubic_T = done[1] if self.cubic else None
        starts = [r for k, r in enumerate(done) if not (self.cubic and k == 1)]
        if not any(r.converged for r in starts):
            starts += self.last_resort(q0, qf, guesses[0][1])
        self.starts.update(enumerate(starts))
        # with workers, this includes the parent's refinement, PMP check and plan of its own best
        # start, done while the other workers finish (the later laps then find them computed)
        self.lap("multistart_direct")
        return starts, cubic_T

    def line_start(self, guesses: list, N: int) -> dict[str, Any]:
        """Up to 3 joints with the shooting transcription: one more start, appended to ``guesses``,
        from straight-line states and zero torque with IPOPT's exact Hessian (rockit's default
        guess and Hessian), and the OCPs by label (none: empty). The sign-pattern starts and the
        quasi-Newton Hessian can all land in one basin: on a 2R arm (seed-0 corpus task
        planar_2r-002) they found T 0.24 % above rockit's, this start the lower one. A move of more
        than TURNS turns gets this start on the finer grid too: 24 intervals over two turns carry an error
        of ~15 % in T (a 2R shoulder turned twice, seed-0 corpus task planar_2r-015: G/G 2.18 s on 24
        intervals, 2.57 s on 120; the line start on 120 found 2.51 s, rockit N = 100 2.51 s, where the
        24-interval line start had stopped in a basin 42 % above). A joint turned by more than half a
        turn gets the folding start of optimal.fold on both grids."""
        c = self.cfg
        if self.n > 3 or c.transcription == "collocation":
            return {}
        grids = {LINE: N}
        if float(np.max(np.abs(self.xf[:self.n] - self.x0[:self.n]))) > TURNS * 2 * np.pi:
            # both grids: either can hold the lower basin (planar_2r-002 of the seed-0 corpus, 1.1 turns:
            # the 24-interval start found rockit's T, the 120-interval one a basin 0.2 % above)
            grids[LINE_FINE] = self.finer_grid
        out: dict[str, Any] = {}
        ocps: dict[int, Any] = {}  # one exact-Hessian OCP per grid, shared by its starts

        def add(label: str, M: int, T0: float, X: np.ndarray, U: np.ndarray) -> None:
            if M not in ocps:
                ocps[M] = direct_ocp(self.robot, self.limits, transcription="shooting", N=M, M=c.rk_steps,
                                     tol=c.ipopt_tol, max_iter=c.max_iter, hessian="exact",
                                     max_wall_time=c.max_wall_time)
            guesses.append((label, T0, X, U))
            out[label] = ocps[M]

        for label, M in grids.items():
            s = np.linspace(0.0, 1.0, M + 1)[:, None]
            add(label, M, guesses[0][1], self.x0[None, :] * (1 - s) + self.xf[None, :] * s, np.zeros((M, self.n)))
        # a joint turned far: the others fold the arm meanwhile (optimal.fold), on both grids (on
        # seed-0 corpus 2R tasks turned 1.2-2.2 times each grid found rockit's basin where the other did not)
        for M, tail in ((N, ""), (self.finer_grid, ", finer grid")):
            found = fold_guess(self.robot, self.x0, self.xf, self.limits, M)
            if found is not None:
                add(found[0].removesuffix(")") + tail + ")", M, *found[1:])
        return out

    def last_resort(self, q0, qf, T0: float) -> list[StartRow]:
        """Starts tried only when no multi-start guess converged: the collocation transcription
        (exact Hessian, no forward dynamics to integrate across the grid) from the cubic's states
        with the holding torques and from straight-line states with zero torque, the guess rockit
        uses (measured on a 2R arm turned twice, seed-0 corpus task planar_2r-006: every shooting
        start hit 300 iterations, collocation converged in 56-82). Serial: one to a few solves."""
        c, n, N = self.cfg, self.n, self.cfg.grid
        s = np.linspace(0.0, 1.0, N + 1)[:, None]
        X_cubic = cubic_state_guess(self.x0, self.xf, N, T0)
        G = np.clip(np.array([self.robot.G(X_cubic[k, :n]) for k in range(N)]), -self.limits, self.limits)
        X_line = self.x0[None, :] * (1 - s) + self.xf[None, :] * s
        ocp = direct_ocp(self.robot, self.limits, transcription="collocation", N=N, M=c.rk_steps, tol=c.ipopt_tol,
                         max_iter=c.max_iter, hessian="exact", max_wall_time=c.max_wall_time)
        self.say(f"no start converged: collocation from scratch on {N} intervals")
        zero = np.zeros((N, n))
        rows = [self._start((label, T0, X, U), ocp, q0, qf, None)
                for label, X, U in (("collocation: cubic, G", X_cubic, G), ("collocation: cubic, 0", X_cubic, zero),
                                    ("collocation: line, 0", X_line, zero))]
        self.lap("last_resort")
        return rows

    # ---- step 2: refinement ------------------------------------------------------------------
    def refine_candidates(self, starts: list[StartRow]) -> list[StartRow]:
        """Refine each distinct structure whose direct T is within refine_margin of the best (the
        direct T over-estimates every structure's optimum by about the same O(T/N) amount), from
        the first start (in guess order) that found it. Returns the rows, those considered with
        T_refined and refined_from (or a note why not)."""
        c = self.cfg
        # a row with a structure converged: its direct T and pattern are set
        solved = {i: (r.T_direct, r.pattern) for i, r in enumerate(starts)
                  if r.structure is not None and r.T_direct is not None and r.pattern is not None}
        best_direct = min((T for T, _ in solved.values()), default=np.inf)
        source: dict[str, int] = {}  # pattern -> index of the start it is refined from
        out = list(starts)
        for i, (T, pat) in solved.items():
            r = starts[i]
            if not (r.bang_bang and c.refine):
                continue
            if T > best_direct * (1 + c.refine_margin):
                out[i] = replace(r, T_refined=None,
                                 note=f"not refined: direct T {100 * (T / best_direct - 1):.2f} % above the best")
                continue
            src = source.setdefault(pat, i)
            if src not in self._refined:
                self.say(f"refinement of start {src + 1} (structure {pat})")
            rf = self.refined_from(src)
            out[i] = replace(r, T_refined=rf.T if rf.success else None, refined=rf, refined_from=src)
        self.lap("refine")
        return out

    # ---- step 3: selection -------------------------------------------------------------------
    def select(self, starts: list[StartRow], notes: list[str]):
        """(refined or None, direct solution, structure, index of the refined start or None)."""
        good = [r for r in starts if r.converged]
        if not good:
            raise OptimalFailed(f"direct OCP did not converge from any of {len(starts)} guesses "
                                f"({no_convergence(starts)})", starts)
        with_ref = [r for r in good if r.refined is not None and r.refined.success]
        best_direct = min(good, key=lambda r: r.direct.T)
        best_ref = min(with_ref, key=lambda r: r.refined.T) if with_ref else None
        # a non-bang-bang direct solution wins only if it is clearly faster: its T carries the grid's
        # error and IPOPT's constraint tolerance summed over the gaps (on a fine grid it can dip below
        # the exact bang-bang optimum by 1e-5 relative, as N = 800 on exercise 8 does)
        if best_ref is not None and (best_direct.bang_bang or
                                     best_ref.refined.T <= best_direct.direct.T * (1 + self.cfg.refine_margin)):
            bd = best_direct.refined
            if bd is not None and not bd.success:
                notes.append(f"the refinement of the best direct structure {best_direct.pattern} failed "
                             f"(IPOPT {bd.status}); reported the best structure that refined, {best_ref.pattern}")
            return best_ref.refined, best_ref.direct, best_ref.structure, best_ref.refined_from
        # no (better) bang-bang structure: never force one; re-solve the direct OCP on a finer grid
        structure, coarse = best_direct.structure, best_direct.direct
        N = self.finer_grid
        try:
            direct = self.finer_direct(coarse)
            structure, coarse, direct = self.runner_up_finer(good, best_direct, direct, notes)
            fine = self.refine_finer(direct, structure, notes)
            if fine is not None:
                return fine, direct, fine.structure, "finer"
            notes.append((f"not bang-bang: {structure.message}" if not structure.bang_bang else
                          "the bang-bang refinement failed") +
                         f"; reported the direct solution re-solved on a {N}-interval grid "
                         f"(T {coarse.T:.10g} -> {direct.T:.10g} s), switch times not defined")
        except SolverError as exc:
            direct = coarse
            notes.append(f"not bang-bang and the finer direct solve failed ({exc}); kept the coarse grid solution")
        return None, direct, structure, None

    def runner_up_finer(self, good: list[StartRow], best: StartRow, direct: DirectSolution, notes: list[str]):
        """(structure, coarse solution, finer solution): up to 3 joints, the finer grid solved from
        the best converged start of another pattern too, and the shorter finer solution kept. The
        coarse grid's ranking need not hold on the finer one: a 2R arm pumping through two
        turns (seed-11 corpus task planar_2r-003) had the best 24-interval T 1.738 s from one start,
        whose 120-interval solve rose to 1.883 s, while another start's 1.880 s fell to 1.769 s."""
        others = [r for r in good if r is not best and r.pattern != best.pattern]
        if self.n > 3 or not others:
            return best.structure, best.direct, direct
        second = min(others, key=lambda r: r.direct.T)
        try:
            other = self.finer_direct(second.direct)
        except SolverError:
            other = None
        self.finer_T = direct.T if other is None else min(direct.T, other.T)
        if other is None or other.T >= direct.T:
            return best.structure, best.direct, direct
        notes.append(f"the {len(other.U)}-interval grid from the start {second.guess} (coarse T {second.direct.T:.10g} s) "
                     f"is shorter than from the best coarse start {best.guess}: T {other.T:.10g} s, not {direct.T:.10g} s")
        return second.structure, second.direct, other

    def refine_finer(self, direct: DirectSolution, coarse_structure: Structure, notes: list[str]) -> Refined | None:
        """The finer grid's structure, refined, when it is bang-bang where the coarse grid's was
        not (short pulses a coarse grid smears into interior values, e.g. a wrist near the end of
        the motion); None otherwise. Memoised under the key 'finer' for the check and the plan."""
        c = self.cfg
        st = detect(direct, self.limits, sat_tol=c.saturation_tol, max_transition=c.max_transition)
        # reached when the coarse structure is not bang-bang, or is but did not refine (its grid may
        # have smeared or invented a short phase)
        if not (c.refine and st.bang_bang):
            return None
        self.say(f"refinement of the {len(direct.U)}-interval structure {pattern(st.signs)}")
        rf = self.trusted(self._refine(st), direct.T)
        if not rf.success:
            return None
        self._refined["finer"] = rf
        why = coarse_structure.message if not coarse_structure.bang_bang else "its structure did not refine"
        notes.append(f"the {c.grid}-interval grid did not resolve the structure ({why}); "
                     f"the {len(direct.U)}-interval grid does ({pattern(st.signs)}): refined T {rf.T:.12g} s "
                     f"(direct {direct.T:.10g} s)")
        return rf

    def interior_arcs(self, direct: DirectSolution) -> tuple[InteriorArc, ...]:
        """The interior arcs of a reported direct solution, by the rule that found it not bang-bang
        (optimal.bangbang.detect: saturation_tol, max_transition)."""
        c = self.cfg
        return detect(direct, self.limits, sat_tol=c.saturation_tol, max_transition=c.max_transition,
                      names=self.robot.joint_names).arcs

    def interior_step(self, direct: DirectSolution, notes: list[str]) -> tuple[DirectSolution, tuple[InteriorArc, ...]]:
        """(the grid motion the plan follows, its interior arcs, each named in ``notes``). With arcs,
        the hierarchical second solve (optimal.secondary) picks one motion among those of the
        same T and names each arc slack or singular; the plan then follows its motion (the direct
        one, with a note, if it does not converge)."""
        arcs = self.interior_arcs(direct)
        if not arcs:
            return direct, arcs
        c, N = self.cfg, len(direct.U)
        self.lap("finer_direct")
        try:
            primary = direct if direct.A is not None else self.collocation_primary(direct)
            self.say(f"secondary solve over the arc joints, T fixed at {primary.T:.10g} s (1 + {SECONDARY_EPS:g})")
            sec = hierarchical(self.robot, MotionTask.of(self.x0, self.xf, self.limits), primary, arcs,
                               FixedTimeSettings(min(c.ipopt_tol, 1e-8), c.max_iter, c.max_wall_time),
                               names=self.robot.joint_names)
        except SolverError as exc:
            notes.append(f"interior arcs on the {N}-interval grid: " + "; ".join(a.sentence() for a in arcs) +
                         f"; the secondary solve failed ({exc}): the direct motion kept, not unique where an arc "
                         "is slack")
            return direct, arcs
        self.secondary = sec
        self.lap("secondary")
        chosen = f"the motion of least {OBJECTIVE} among those of duration {sec.T_primary:.10g} (1 + {sec.eps:g}) s"
        final = named(self.interior_arcs(sec.direct), sec)  # the arcs of the motion reported
        if final:
            notes.append(f"interior arcs on the {N}-interval grid: " + "; ".join(a.sentence() for a in final) +
                         f"; the plan is {chosen}")
        else:  # the direct solution's arcs were its own (e.g. an unconverged coarse grid): none is left
            notes.append(f"the {N}-interval direct solution's interior arcs (" + "; ".join(a.sentence() for a in arcs)
                         + f") are gone from {chosen}, the plan: no interior arc left")
        return sec.direct, final

    def finer_direct(self, coarse: DirectSolution) -> DirectSolution:
        """The direct OCP on ``fallback_grid`` intervals (at least the multi-start grid),
        warm-started from a coarse solution; raises SolverError unless IPOPT converges. A
        collocation solution (a last-resort start) is re-solved by collocation: the shooting
        transcription did not converge from any start, so it is not asked again."""
        c = self.cfg
        if coarse.A is not None and self.n < 4 and c.transcription != "collocation":
            d = self.collocation_primary(coarse, self.finer_grid)
        else:
            try:
                d = self.solve_finer(coarse)
            except SolverError:
                if self.n > 3 or c.hessian == "exact" or c.transcription == "collocation":
                    raise
                # the quasi-Newton Hessian can stall where the coarse grid's structure is far from the finer
                # optimum's (a 2R arm, seed-0 corpus task planar_2r-007: the 24-interval T 8 % above rockit's,
                # 300 iterations on 120 intervals); IPOPT's exact Hessian converges there (182 iterations)
                self.say(f"the {self.finer_grid}-interval solve did not converge: again with the exact Hessian")
                X, U = resampled(coarse, self.finer_grid)
                d = direct_ocp(self.robot, self.limits, transcription="shooting", N=self.finer_grid, M=c.rk_steps,
                               tol=min(c.ipopt_tol, 1e-8), max_iter=c.max_iter, hessian="exact",
                               max_wall_time=c.max_wall_time).solve(self.x0, self.xf, coarse.T, X, U)
                if not d.success:
                    raise SolverError(f"IPOPT {d.status} (quasi-Newton and exact Hessian)") from None
        self.finer_T = d.T
        return d

    # ---- step 4: the plan --------------------------------------------------------------------
    def plan_for(self, refined: Refined | None, direct: DirectSolution | None = None, key: Any = None) -> PlanCandidate:
        """The plan of the refined schedule (or of the direct solution): CVODES, restarted at
        every switch, and its miss of the goal relative to the state scale; memoised by ``key``."""
        if key is not None and key in self._plans:
            return self._plans[key]
        if refined is not None:
            final = refined.structure
            breaks = np.concatenate([[0.0], np.cumsum(final.durations)])
            schedule = TorqueSchedule(breaks, final.signs * self.limits[None, :])
            T, switches, method = refined.T, final.joint_switch_times(), "multi-phase shooting (RK6)"
        elif direct is not None and direct.A is not None:  # a collocation solution: its own motion
            task = MotionTask.of(self.x0, self.xf, self.limits)
            out, _, _, said = collocation_plan(self.robot, direct, task, self.sim.samples,
                                               "no bang-bang structure refined")
            if out.T > direct.T * (1 + PLAN_LOSS):
                out, said = self.meshed_plan(direct, task, out, said)
            self.plan_notes += said
            if key is not None:
                self._plans[key] = out
            return out
        elif direct is not None:
            schedule = TorqueSchedule(direct.t, direct.U)
            T, method = direct.T, f"direct, N={len(direct.U)} (no bang-bang structure refined)"
            switches = [[] for _ in range(self.n)]
        else:
            raise ValueError("plan_for needs a refined schedule or a direct solution")
        reference = reference_from_schedule(self.robot, schedule, self.x0)
        plan_in = Plan(None, schedule, reference)  # type: ignore[arg-type]  # open loop: the schedule is all it needs
        traj = run_law(self.robot, self.robot, plan_in, law="open_loop", x0=self.x0, sim=self.sim,
                       label="plan (time-optimal)", rtol=self.cfg.verify_rtol)
        residual = np.concatenate(traj.final()) - self.xf
        out = PlanCandidate(schedule, T, switches, method, reference, traj, residual,
                            float(np.max(np.abs(residual) / self.xs)))
        if key is not None:
            self._plans[key] = out
        return out

    def plan_notes_list(self) -> list[str]:
        return self.plan_notes

    def meshed_plan(self, direct: DirectSolution, task: MotionTask, first: PlanCandidate,
                    said: list[str]) -> tuple[PlanCandidate, list[str]]:
        """(plan, notes): where the re-timed collocation plan ``first`` is more than PLAN_LOSS longer
        than its collocation solution, that solution refined on its own mesh (optimal.mesh, as the
        state-limited stage does; the minimum-time objective, so a secondary motion's choice is not
        kept) and its plan taken if it is shorter and misses the goal by no more. The loss is the
        path's error where an interval holds a torque switch: the cubic through the nodes needs
        more torque there than the limit, so TOPP-RA slows it; it halves with the interval (seed-0
        corpus planar_2r-015, two turns: 12 % at 120 uniform intervals, 6.3 % at 240)."""
        c = self.cfg
        self.say(f"the re-timed plan is {first.T / direct.T - 1:.1%} longer than its collocation solution: mesh refinement")
        settings = MeshSettings(sat_tol=c.saturation_tol, tol=min(c.ipopt_tol, 1e-8), max_iter=c.max_iter,
                                max_wall_time=c.max_wall_time)
        try:
            fine, history = refine_mesh(self.robot, task, direct, settings=settings)
            cand, _, _, more = collocation_plan(self.robot, fine, task, self.sim.samples,
                                                f"mesh-refined ({len(fine.U)} intervals), no bang-bang structure refined")
        except (SolverError, OptimalFailed) as exc:
            return first, said + [f"the re-timed collocation plan is {first.T / direct.T - 1:.2%} longer than its "
                                  f"solution; the mesh refinement did not help ({exc})"]
        if cand.T < first.T and cand.miss <= max(first.miss, self.cfg.goal_tol):
            self.finer_T = fine.T if self.finer_T is None else min(self.finer_T, fine.T)
            return cand, more + [f"the {len(direct.U)}-interval collocation plan, re-timed, was {first.T / direct.T - 1:.2%} "
                                 f"longer than its solution (T {first.T:.10g} s); the plan is that solution refined on "
                                 f"its own mesh ({len(history.steps)} meshes, {len(fine.U)} intervals, "
                                 f"{'converged' if history.converged else 'not converged: ' + history.reason}; "
                                 f"T {fine.T:.10g} s), re-timed: T {cand.T:.10g} s"]
        why = ("was no shorter" if cand.T >= first.T else
               f"misses the goal or leaves the start by {cand.miss:.2e} of the state scale")
        return first, said + [f"the re-timed collocation plan is {first.T / direct.T - 1:.2%} longer than its solution; "
                              f"the mesh-refined one ({len(fine.U)} intervals, T {cand.T:.10g} s) {why}"]

    def plan_or_fallback(self, refined: Refined | None, motion: DirectSolution, source: Any,
                         notes: list[str]) -> PlanCandidate:
        """``plan_for``; for an unrefined collocation motion that no slow-down times within the
        limits (OptimalFailed: gravity beyond a limit where the re-timing passes at speed), the
        fallback's tightened collocation rounds (SolverBase.feasible_collocation) at once."""
        try:
            return self.plan_for(refined, motion, key=source)
        except OptimalFailed:
            if refined is not None or motion.A is None:
                raise
            N = self.finer_grid
            found = self.feasible_collocation(motion, N, first=1 if len(motion.U) == N else 0)
            if found is None:
                raise
            notes.append(f"the collocation motion cannot be timed within the torque limits; the plan is the {N}-interval "
                         f"collocation solution (T {found.direct.T:.10g} s, torque limits tightened by {found.margin:g}) "
                         f"re-timed within them: T {found.cand.T:.10g} s")
            return found.cand

    def retimed_fallback(self, direct: DirectSolution, missed: PlanCandidate, notes: list[str]) -> PlanCandidate:
        """A feasible plan when no structure refined and the direct torques, integrated open loop,
        miss the goal (an open-loop unstable arm amplifies the grid's error: 2.8e-4 of the state
        scale on a full turn of a 2R arm at N = 120): the direct OCP re-solved by collocation on
        the finer grid, warm-started from ``direct``, its torque limits tightened round by round
        until its own motion, re-timed by TOPP-RA within the true limits, reaches the goal
        (optimal.solver_base.SolverBase.feasible_collocation: a moving goal cannot be slowed
        uniformly). No optimality condition is checked (status warning). ``missed`` is returned
        unchanged (and fails the goal check) if no collocation solve converges."""
        N = self.finer_grid
        self.say(f"the direct torques miss the goal ({missed.miss:.2e}); collocation on {N} intervals, re-timed")
        notes += self.plan_notes  # what ``missed``'s plan said comes before the fallback's note
        self.plan_notes.clear()
        done = direct.A is not None and len(direct.U) == N  # a collocation plan on N intervals: its round is done
        found = self.feasible_collocation(direct, N, first=1 if done else 0)
        if found is None:
            return missed
        if found.T_untightened is not None:
            self.finer_T = found.T_untightened if self.finer_T is None else min(self.finer_T, found.T_untightened)
        tight = f", torque limits tightened by {found.margin:g}" if found.margin else ""
        what = ("the collocation motion, re-timed, misses" if direct.A is not None
                else f"the direct torques (N = {len(direct.U)}), integrated open loop, miss")
        notes.append(f"{what} the goal by {missed.miss:.2e} of the state scale; the plan is the {N}-interval collocation solution "
                     f"(T {found.direct.T:.10g} s{tight}) re-timed within the torque limits: T {found.cand.T:.10g} s")
        return found.cand

    def _accept(self, cand: PlanCandidate, starts: list[StartRow]) -> PlanCandidate:
        if cand.miss > self.cfg.goal_tol:
            raise OptimalFailed(f"the plan misses the goal: |x(T) - xf| / scale = {cand.miss:.2e} > "
                                f"{self.cfg.goal_tol:g} (T = {cand.T:.6g} s, method {cand.method}); the integration "
                                "of the schedule on the nominal model does not reach the state the shooting "
                                "reached, so the plan cannot be trusted", starts)
        return cand

    # ---- step 5: maximum principle -----------------------------------------------------------
    def verify(self, refined: Refined, source: Any, starts: list[StartRow], notes: list[str]):
        """(refined, PMP check, plan candidate or None): Pontryagin's check of the selected
        optimum, and up to ``pulse_rounds`` rounds of pulse insertion where the switching
        functions ask for it (each kept only if it lowers T)."""
        pmp, cand = self.checked(source), None
        rounds: list[tuple[float, list]] = [(refined.T, list(pmp.missed_switches))]  # (T, what the check asked for)
        for _ in range(self.cfg.pulse_rounds):
            if not pmp.missed_switches:
                break
            # a round may not take many more iterations than the refinement it starts from: pulses that
            # do not pay can keep SLSQP busy to its iteration limit (measured on a UR5 task: 1000
            # iterations, 60 s, for T lower by 1e-7 relative, the check still failing); a count, not
            # a time, so that the answer is the same on any machine
            budget = max(PULSE_ITERATIONS * max(refined.iterations, 0), PULSE_ITERATIONS_MIN)
            trial = self._refine(insert_pulses(refined.structure, pmp.missed_switches, narrow=PULSE_SEED),
                                 max_iter=budget)
            # cut by its budget (shared by the refinement's attempts): not a converged optimum
            capped = trial.iterations >= budget or "Maximum_Iterations" in str(getattr(trial, "status", ""))
            if capped or not (trial.success and trial.T < refined.T - 1e-12):
                why = (f"stopped at its budget of {budget} iterations, {PULSE_ITERATIONS} x the refinement's"
                       if capped else trial.status)
                notes.append(f"inserting {len(pmp.missed_switches)} pulse(s) asked for by the switching functions "
                             f"did not converge to a shorter schedule ({why}); kept T {refined.T:.12g} s")
                break
            notes.append(f"inserted {len(pmp.missed_switches)} pulse(s) asked for by the switching "
                         f"functions: T {refined.T:.12g} -> {trial.T:.12g} s")
            plan = self.plan_for(trial)
            if plan.miss > self.cfg.goal_tol:  # the shorter schedule's plan misses the goal: keep the last one
                notes.append(f"inserted {len(pmp.missed_switches)} pulse(s): T {refined.T:.12g} -> {trial.T:.12g} s, "
                             f"but its plan misses the goal by {plan.miss:.2e}; kept T {refined.T:.12g} s")
                break
            refined, pmp, cand = trial, self._check(trial), plan
            rounds.append((refined.T, list(pmp.missed_switches)))
        if pmp.missed_switches and (arc := chattering(rounds, self.robot.joint_names)):
            notes.append(arc)
        if not pmp.ok and self.n <= 3 and _tolerances_only(pmp) and len(refined.structure.durations) > 2 * self.n:
            refined, pmp, cand = self.stationary_step(refined, pmp, cand, notes)  # (more phases: free durations)
        return refined, pmp, cand

    def stationary_step(self, refined: Refined, pmp: PMPCheck, cand: PlanCandidate | None, notes: list[str]):
        """(refined, check, plan or None): where the check fails on its tolerances alone (the signs
        agree, no switch missed or extra), the refinement's KKT conditions solved by Newton
        (optimal.stationary: its optimiser stops short of them by ~1e-6 where the structure has
        free durations) and the result kept if the check then passes and its plan reaches the goal.
        Up to 3 joints: the exact Hessian through the RK6 maps takes ~3 s to build on a 2R arm."""
        c = self.cfg
        settings = RefineSettings(steps=c.refine_steps, tol=c.refine_tol, max_step=c.refine_max_step, x_scale=self.xs,
                                  max_wall_time=c.max_wall_time)
        self.say("maximum-principle check short of its tolerances: Newton on the refinement's KKT conditions")
        polished = stationary(self.robot, MotionTask.of(self.x0, self.xf, self.limits, self.xs), refined, settings)
        if polished is None:
            notes.append("Newton on the refinement's KKT conditions did not converge; the check's result stands")
            return refined, pmp, cand
        check = self._check(polished)
        plan = self.plan_for(polished)
        if not check.ok or plan.miss > c.goal_tol or polished.T > refined.T * (1 + 1e-10):  # (another stationary point)
            notes.append(f"Newton on the refinement's KKT conditions converged (T {polished.T:.12g} s), but the "
                         f"maximum-principle check still fails, its plan misses the goal or its T is longer; the first "
                         "result stands")
            return refined, pmp, cand
        notes.append(f"the refinement stopped short of its optimality conditions (switching function "
                     f"{pmp.residual_switch:.2e}, max |H| {pmp.hamiltonian_max_dev:.2e}); Newton on its KKT conditions: "
                     f"T {refined.T:.12g} -> {polished.T:.12g} s, switching function {check.residual_switch:.2e}, "
                     f"max |H| {check.hamiltonian_max_dev:.2e}")
        return polished, check, plan

    # ---- continuation -----------------------------------------------------------------------
    def continued(self, guess: Structure) -> OptimalSolution | None:
        """The optimum of these limits by continuation from a known optimum of nearby limits:
        its switching structure ``guess`` (durations rescaled by the caller) refined, checked
        and planned, without a multi-start. None unless the refinement converges, Pontryagin's
        check verifies it (no missed or extra switch: the structure has not changed) and the
        plan reaches the goal; the caller then solves in full."""
        if not (self.cfg.refine and self.cfg.pmp_check):
            return None
        rf = self._refine(guess)
        if not rf.success:
            return None
        pmp = self._check(rf)
        if not pmp.ok:
            return None
        cand = self.plan_for(rf)
        if cand.miss > self.cfg.goal_tol:
            return None
        label = pattern(rf.structure.signs)
        return OptimalSolution(cand, None, rf.structure, rf, pmp, [], [(label, rf.T)], None,
                               [f"continued from the structure {label} of nearby limits"], self.clock,
                               certificate_of(cand, rf, pmp, self.cfg.goal_tol))

    # ---- the whole solve ---------------------------------------------------------------------
    def solve(self, q0, qf) -> OptimalSolution:
        """Steps 1-5; raises OptimalFailed (with the multi-start rows) when no plan can be trusted."""
        notes: list[str] = []
        starts, cubic_T = self.multistart(q0, qf)
        starts = self.refine_candidates(starts)
        refined, direct, structure, source = self.select(starts, notes)
        arcs: tuple[InteriorArc, ...] = ()
        motion = direct  # the grid solution the plan follows: the second solve's where there are arcs
        if refined is None:
            motion, arcs = self.interior_step(direct, notes)
        # (measured: Pontryagin's check in a forked process beside the plan and the cubic is slower
        # than in line, ~30 instead of ~20 ms, from copy-on-write faults; so it runs here)
        if refined is not None and source is not None:
            self.check_and_plan(source)  # both memoised: computed here unless the idle time did it
        cand = self.plan_or_fallback(refined, motion, source, notes)
        if refined is not None and cand.miss > self.cfg.goal_tol:  # the refined schedule cannot be trusted
            notes.append(f"the refined schedule (T {refined.T:.10g} s), integrated, misses the goal by {cand.miss:.2e} "
                         f"of the state scale; the plan is the direct solution's")
            refined, source = None, None
            try:
                motion = self.finer_direct(direct) if len(direct.U) < self.finer_grid else direct
            except SolverError:
                motion = direct
            direct = motion
            cand = self.plan_for(None, motion)
        if refined is None and cand.miss > self.cfg.goal_tol:  # shooting torques, or a collocation plan slowed
            cand = self.retimed_fallback(motion, cand, notes)
        cand = self._accept(cand, starts)
        notes += self.plan_notes
        self.lap("plan_integration")
        pmp = None
        if refined is not None and self.cfg.pmp_check:
            self.say("maximum-principle check")
            refined, pmp, newer = self.verify(refined, source, starts, notes)
            cand = newer or cand
            self.lap("pmp_check")
        cert = certificate_of(cand, refined, pmp, self.cfg.goal_tol)
        gap = None if cert.verified else gap_estimate(cand.T, starts, refined, self.finer_T)
        return OptimalSolution(cand, direct, structure, refined, pmp, starts, local_optima(starts), cubic_T, notes,
                               self.clock, cert, arcs, self.secondary, gap)


def _tolerances_only(pmp: PMPCheck) -> bool:
    """Did the check fail on its tolerances alone: every sign agrees, no switch missed or extra, a
    well-conditioned normal multiplier, the goal reached (what Newton on the KKT conditions can mend)?"""
    return (not (pmp.missed_switches or pmp.extra_switches) and pmp.sign_agreement >= SIGN_TOL
            and pmp.condition_number <= COND_LIMIT and (pmp.final_state_error or 0.0) <= FINAL_STATE_TOL)


GAP_METHOD = ("T minus the least T of any solution found (the starts' direct grids, the refined optima, the "
              "finer grid), plus the spread of the direct T over its grids ({grids})")


def gap_estimate(T: float, starts: list[StartRow], refined: Refined | None, finer_T: float | None) -> GapEstimate:
    """How far above the optimum an unverified T may be: what a shorter solution found elsewhere
    shows (T - the least T found, >= 0), plus the discretisation's share: the spread of the best
    coarse direct T against the finer grid's T (or the refined T, when no finer grid was solved),
    the size of the error any grid T carries. An estimate, not a bound (another basin may hold a
    shorter optimum no start reached)."""
    coarse = [r.direct.T for r in starts if r.converged]
    found = coarse + [r.refined.T for r in starts if r.refined is not None and r.refined.success]
    found += [v for v in (finer_T, None if refined is None else refined.T) if v is not None]
    T_coarse = min(coarse, default=T)
    other, grids = ((finer_T, "coarse vs finer grid") if finer_T is not None else
                    (refined.T, "coarse grid vs refined") if refined is not None else (T, "coarse grid vs the plan"))
    return GapEstimate(max(T - min(found, default=T), 0.0) + abs(T_coarse - other), GAP_METHOD.format(grids=grids))


def local_optima(starts: list[StartRow]) -> list[tuple[str, float]]:
    """(pattern, refined T) of every structure that refined, shortest first."""
    with_ref = [r for r in starts if r.refined is not None and r.refined.success and r.converged]
    return sorted({str(r.pattern): float(r.refined.T) for r in with_ref}.items(), key=lambda kv: kv[1])


PMP_METHOD = ("Pontryagin's minimum principle for min T s.t. |Q_i| <= Qmax_i: the costate lambda(t) = "
              "Phi(t, T)^T mu integrated backwards (CVODES) along the refined schedule, mu from the switch "
              "and H(T) = 0 conditions; checked: phi_i = B_i^T lambda vanishes at every switch of joint i, "
              "Q_i = -Qmax_i sign(phi_i) on the test grid, H = 0 along the motion, no sign change of phi_i "
              "without a switch (missed pulse) and none of a switch without one, goal reached")
UNREFINED = "none: a direct-grid solution has no switching structure to check"
UNCHECKED = "not checked (config optimal.pmp_check is false)"


def certificate_of(cand: PlanCandidate, refined: Refined | None, pmp: PMPCheck | None, goal_tol: float) -> Certificate:
    """The certificate of a torque-limited solution: the plan's goal, and when a structure was
    refined and checked, the maximum principle's conditions (optimal.pmp's thresholds).
    ``verified`` is the principle's own conclusion (``pmp.ok``: also a unique normal multiplier
    and no singular arc); False when nothing was checked."""
    goal = Check("goal", cand.miss, goal_tol, cand.miss <= goal_tol, key="final_state_scaled")
    if refined is None or pmp is None:
        return Certificate(False, UNREFINED if refined is None else UNCHECKED, (goal,))
    n_missed, n_extra = len(pmp.missed_switches), len(pmp.extra_switches)
    checks = (
        Check("switching_function", pmp.residual_switch, SWITCH_TOL, pmp.residual_switch <= SWITCH_TOL,
              key="switching_function_at_switches"),
        Check("hamiltonian", pmp.hamiltonian_max_dev, HAMILTONIAN_TOL, pmp.hamiltonian_max_dev <= HAMILTONIAN_TOL,
              key="hamiltonian_max_abs"),
        Check("sign_agreement", pmp.sign_agreement, SIGN_TOL, pmp.sign_agreement >= SIGN_TOL, key="sign_agreement"),
        Check("missed_switches", n_missed, 0, n_missed == 0, key="missed_switches"),
        Check("extra_switches", n_extra, 0, n_extra == 0, key="extra_switches"),
        goal,
        Check("conditioning", pmp.condition_number, COND_LIMIT, bool(pmp.condition_number <= COND_LIMIT),
              key="condition_number"),
    )
    return Certificate(bool(pmp.ok), PMP_METHOD.replace("(CVODES)", f"({pmp.integrator})"), checks)


def verdict(sol: OptimalSolution) -> Verdict:
    """How far the solution is known to be optimal: a kind, and the sentence for the report."""
    if sol.refined is None:
        return Verdict(VerdictKind.DIRECT, "direct grid solution: not bang-bang, switch times not defined")
    if sol.pmp is None:
        return Verdict(VerdictKind.NOT_CHECKED, "bang-bang, maximum principle not checked")
    if sol.pmp.ok and len(sol.local_optima) > 1:  # the conditions are necessary: each local optimum meets them
        return Verdict(VerdictKind.VERIFIED, f"bang-bang, maximum principle verified for the shortest of "
                       f"{len(sol.local_optima)} local optima found (necessary conditions: a shorter one may exist)")
    if sol.pmp.ok:
        return Verdict(VerdictKind.VERIFIED, "bang-bang, maximum principle verified")
    return Verdict(VerdictKind.NOT_VERIFIED, "bang-bang, maximum principle NOT verified")


def plan_of(sol: OptimalSolution) -> Plan:
    """The Plan handed to the later stages from a TimeOptimal solution."""
    c = sol.candidate
    return Plan(c.trajectory, c.schedule, c.reference, tuple(tuple(s) for s in c.switches),
                verdict(sol), c.method)  # type: ignore[arg-type]  # Plan.verdict becomes a Verdict (sim.plan)
