"""Survivors of benchmarks/mutation.py inspected by hand: why each is equivalent.

``REASONS[(module, stripped source line, mutation)] = reason``. A key is written with
:func:`_on`, which finds the one source line containing a fragment (leading spaces count), so a line that changes
(or disappears) raises here instead of leaving a stale reason behind. A reason says why no test
can tell the mutant from the original (in the package as it is called, or in result); every
survivor without one is listed as "not yet killed".

A line may hold several mutants with the same description (two ``0.0``s); a reason is shown
only for those of them that survive, and each reason below was checked against the survivors'
columns.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REASONS: dict[tuple[str, str, str], str] = {}


def _on(module: str, fragment: str, ops: tuple[str, ...] | str, reason: str, whole: bool = False) -> None:
    """``whole``: the fragment is the whole stripped line (when it is also part of a longer one)."""
    lines = [s.strip() for s in (ROOT / module).read_text().splitlines()
             if (s.strip() == fragment.strip() if whole else fragment in s)]
    if len(set(lines)) != 1:
        raise ValueError(f"{module}: {len(set(lines))} lines contain {fragment!r} (want exactly one)")
    for op in (ops,) if isinstance(ops, str) else ops:
        REASONS[(module, lines[0], op)] = reason


# ---- reasons shared by many lines ----------------------------------------------------------------
CACHE = "equivalent: a cache's capacity; the values are the same, only how many stay compiled"
STEP_CAP = "equivalent: a cap on CVODES's steps per piece that these non-stiff runs never approach"
CLOCK = ("equivalent: > or >= against time.monotonic() differ only when the clock reads the deadline "
         "to the nanosecond, which no test can arrange")
TIE = "equivalent except on exact floating-point ties (a value exactly on the threshold), which no input produces"
ROUNDING = ("equivalent for every input not within a factor of 2 of a rounding allowance on unit-size "
            "quantities (1e-12 or 1e-9); the allowance itself is tested on both sides by orders of magnitude")
PASSED = "equivalent in the package: every caller passes this argument"
FROZEN = "equivalent in the package: no code assigns to or hashes these records (frozen=True only guards against it)"
FIELD = ("equivalent in the package: no code compares (==) or prints (repr) these records; with numpy "
         "fields an == would raise anyway")
FINER = ("equivalent in result: a finer setting of the same refinement (more instants or one more zoom) moves "
         "the peak estimate towards the true maximum by less than the refinement's resolution (~1e-9 relative)")
SATURATED = ("equivalent (the docstring's own argument): a sample already at the bound is saturated, so its "
             "refinement cannot exceed the bound; skipping it only saves integrations")
ZERO_LENGTH = "equivalent: a step (or integration) of length 0 returns its start exactly"
AFTER_FAULT = ("equivalent: a placeholder returned after a fault is recorded; build_model raises on any fault, "
               "so the value is never used")
DIFFLIB = "equivalent: difflib.get_close_matches returns the best match first and only [0] is used"
NEG_RESHAPE = "equivalent: numpy's reshape reads any negative size as 'the rest' (-2 as -1)"
EMPTY_ARG = ("equivalent: CasADi reads an empty argument as zeros of the declared size, and this reference "
             "ignores z (and p): the declared size is never observed")
GRID2 = "equivalent: no call has m = 2 with a different grid (for m = 2, grid[1:] is [1.0])"

# ---- control ------------------------------------------------------------------------------------
_LAWS = "pipeline/control/laws.py"
_on(_LAWS, "def __init__(self, law, model, reference, schedule, kP, kD, kI, limits=None, saturate=False):",
    "False -> True", "equivalent in the package: the default of `saturate` is never used (pipeline/sim/runs.py, "
                     "the only caller, passes it)")

_QP = "pipeline/control/qp.py"
_EXACT_AFTER = ("equivalent in result: OSQP only guesses the active set, which is then solved exactly and accepted "
                "only if it is the minimiser (KKT); this changes OSQP's iterate or iteration count, not the answer")
_GUESS = ("equivalent in result: the threshold turning OSQP's iterate into an active-set guess; a changed one gives "
          "the same set, or the second (looser) guess does, and only the exact minimiser passes the KKT check")
for _frag in ("self._lo_tight, self._hi_tight = -self.limits * (1 - 1e-7)",
              "self._lo_loose, self._hi_loose = -self.limits * (1 - 1e-5)"):
    _on(_QP, _frag, ("Mult -> Div", "USub removed", "Sub -> Add", "1 -> 2", "1e-07 -> 2e-07", "1e-05 -> 2e-05"), _GUESS)
_on(_QP, "SETTINGS = dict(verbose=False, polishing=False",
    ("1e-10 -> 2e-10", "10000 -> 10001", "True -> False", "False -> True"), _EXACT_AFTER)
_on(_QP, "OSQP_INFTY = 1e30", "1e+30 -> 2e+30",
    "equivalent: OSQP treats every bound at or beyond its own infinity (1e30) as absent, 2e30 included")
_on(_QP, "M = 0.5 * (M + M.T)", "0.5 -> 1.0", "equivalent: scaling the metric by 2 leaves the minimiser unchanged")
_on(_QP, "self._remember((x >= hi).astype(float) - (x <= lo))", ("GtE -> Gt", "LtE -> Lt"), TIE)
_on(_QP, "if max((abs(xF) - self._limF).tolist()) > 0.0:", "Gt -> GtE", TIE)
_on(_QP, "self._Ap = np.arange(0, n * (n + 1) + 1, n + 1)", "1 -> 2",
    "equivalent: any stop in (n (n + 1), n (n + 1) + n + 1] gives the same n + 1 column pointers")
_on(_QP, "if len(act) and max((g[act] * self._sA).tolist()) > 1e-9 * max(1.0, max(abs(g).tolist())):",
    ("Mult -> Div", "1e-09 -> 2e-09", "1.0 -> 2.0", "Gt -> GtE"),
    "equivalent in result: the tolerance on a multiplier's sign; the multipliers of the tests' active sets are "
    "far from 0, and a wrongly rejected set is found again by OSQP's exact polish")

# the velocity rows: the same guess-then-exact-solve scheme as the torque box
_on(_QP, "for rel in (1e-7, 1e-5):  # rows OSQP's x reaches", ("1e-07 -> 2e-07", "1e-05 -> 2e-05"), _GUESS)
_on(_QP, "side = ((Ax >= u - np.maximum(1.0, np.abs(u)) * rel).astype(float)", ("GtE -> Gt", "1.0 -> 2.0"), _GUESS)
_on(_QP, "- (Ax <= l + np.maximum(1.0, np.abs(l)) * rel))", ("LtE -> Lt", "1.0 -> 2.0"), _GUESS)
_on(_QP, "AS, bS = A[S], np.where(side[S] > 0, u[S], l[S])", "Gt -> GtE",
    "equivalent: side is +1 or -1 on the active rows S, never 0")
_on(_QP, "if np.any(lam * side[S] < -1e-9 * max(1.0, float(np.abs(lam).max()))):",
    ("Lt -> LtE", "Mult -> Div", "1e-09 -> 2e-09", "1.0 -> 2.0"),
    "equivalent in result: the tolerance on a multiplier's sign; the multipliers of the tests' active sets are "
    "far from 0, and a wrongly rejected set leaves OSQP's clipped iterate, equal to tolerance")
_on(_QP, "if np.any(Ax > u + 1e-10 * np.maximum(1.0, np.abs(u))) or np.any(Ax < l - 1e-10",
    ("Gt -> GtE", "Lt -> LtE", "Mult -> Div", "1e-10 -> 2e-10", "1.0 -> 2.0"),
    "equivalent in result: the feasibility tolerance of an exact active-set solution; a correct set meets its "
    "rows to rounding (~1e-15 |u|), inside any of these tolerances")
_on(_QP, "    n_aux = 0", "0 -> 1",
    "equivalent: the class default is read only on the digital path (no reference model), where the sampler "
    "keeps the state and the law returns no derivative for it")
_on(_QP, "n, p = self.n, self._params[piece if len(self._params) > 1 else 0]", "Gt -> GtE",
    "equivalent: a reference has one parameter row per piece, so with one row the piece is always 0")

# ---- optimal ------------------------------------------------------------------------------------
_ARCS = "pipeline/optimal/arcs.py"
REASONS[(_ARCS, "@dataclass(frozen=True)", "True -> False")] = FROZEN
_on(_ARCS, "square: bool = False  # as many phases", "False -> True",
    "equivalent in the package: every ArcRefined is built with `square` given")
_on(_ARCS, "max_step: float, x_scale, max_wall_time: float = 30.0) -> ArcRefined:", "30.0 -> 60.0",
    "equivalent in the package: the only caller (optimal/state_limited.py) passes max_wall_time")
_on(_ARCS, "def _newton(fe, z0, deadline: float, max_iter: int = 30):", "30 -> 31",
    "equivalent in result: a cap on damped-Newton iterations that converge quadratically in far fewer")
_on(_ARCS, "T0 = max(float(np.sum(guess.durations)), 1e-300)", "1e-300 -> 2e-300",
    "equivalent: a floor against a zero total duration, which a structure read off a plan (T > 0) never has")

_NEVER_READ = "equivalent in the package: the refinable flag of a merged or refined structure is never read " \
              "(only detect_arcs's is, in optimal/state_limited.py)"
_on(_ARCS, "smeared = (bangs and before != after and L <= N // 4", "FloorDiv -> Div",
    "equivalent: for an integer run length L, L <= N // 4 and L <= N / 4 agree")
_on(_ARCS, "and bool(np.all(np.diff(np.r_[before, s[a:b], after]) * (after - before) >= -sat_tol)))", "GtE -> Gt", TIE)
_on(_ARCS, "fv = np.where(qd >= v * (1 - tol), 1, np.where(qd <= -v * (1 - tol), -1, 0))", ("GtE -> Gt", "LtE -> Lt"), TIE)
_on(_ARCS, "fp = np.where(q >= hi[None, :] - tol * span, 1, np.where(q <= lo[None, :] + tol * span, -1, 0))",
    ("GtE -> Gt", "LtE -> Lt"), TIE)
_on(_ARCS, "cls = np.where(s > 1 - sat_tol, 1, np.where(s < -1 + sat_tol, -1, 0))", ("Gt -> GtE", "Lt -> LtE"), TIE)
_on(_ARCS, "cls = np.where(both, code * f[:-1], cls)", "Mult -> Div",
    "equivalent: np.where takes code * f only where f is +1 or -1, and there code / f is the same number")
_on(_ARCS, "qdd = ca.solve(S @ D @ S + ca.diag(1 - s), s * (u - b))", "Add -> Sub",
    "equivalent: the rows of joints with s_i = 0 are decoupled (S D S has zero rows and columns there) and have "
    "a zero right-hand side, so +1 or -1 on their diagonal gives qdd_i = 0 either way")
_on(_ARCS, "return np.hstack([np.where(given > 0, np.sign(modes) * lim, 0.0), given])", ("Gt -> GtE", "0.0 -> 1.0"),
    "equivalent: the given torque of a joint with s_i = 0 never enters (mixed_dynamics multiplies it by s)")
_on(_ARCS, 'step = rk_step(ode, 2 * n, 2 * n, 1, "rk6")', "1 -> 2",
    "equivalent in result: two RK6 substeps per step instead of one, a finer integration of the same phases "
    "(the default 64 steps per phase already give errors far below the tests' 1e-12)")
_on(_ARCS, "return ArcStructure(ms, ds, True), dropped", "True -> False", _NEVER_READ)
_on(_ARCS, "return ArcRefined(ArcStructure(guess.modes.copy(), d, True), float(d.sum()), res, kkt,", "True -> False",
    _NEVER_READ)
_on(_ARCS, "    for _ in range(3):", "3 -> 4",
    "equivalent in result: a cap on the merge-and-retry rounds of refine_arcs; the tests' structures need one")
_on(_ARCS, "merged, gone = merge_modes(structure.modes, out.structure.durations, 1e-9)", "1e-09 -> 2e-09", ROUNDING)
_WALL = "equivalent: a wall time, reported only in timing.json, never compared"
_on(_ARCS, "time.perf_counter() - tic, out.success, dropped, out.square)", "Sub -> Add", _WALL)
_on(_ARCS, "wall = time.perf_counter() - tic", "Sub -> Add", _WALL)
_SCALE = ("equivalent in result: a rescaling of equality conditions: the same root, and the acceptance test "
          "(residual < 1e-8) holds at it either way")
_on(_ARCS, "eq = [(x - ca.DM(np.asarray(xf, float))) / ca.DM(xs)]", "Div -> Mult", _SCALE)
_on(_ARCS, 'eq.append((xj[i] - target) / qs[i] if kind == "q" else (xj[n + i] - target) / vs[i])', "Div -> Mult",
    _SCALE)
_on(_ARCS, "elif gi[k] <= lo[k] + active_tol:", "LtE -> Lt", TIE)
_on(_ARCS, "for j in np.where(z <= active_tol)[0]:", "LtE -> Lt", TIE)
_on(_ARCS, "        nonneg.append(True)", "True -> False", "equivalent: only the length of `nonneg` is read")
_on(_ARCS, "e[0, j] = -1.0", "1.0 -> 2.0",
    "equivalent: the normal of z_j >= 0 scaled by 2 spans the same cone (its multiplier halves)")
_on(_ARCS, "sol = lsq_linear(A.T, -np.asarray(grad, float)", "1e-14 -> 2e-14",
    "equivalent in result: the solver tolerance of a small least-squares problem solved to rounding either way")
_on(_ARCS, 'lsmr_tol="auto", max_iter=10000)', "10000 -> 10001", "equivalent: an iteration cap never reached")
_on(_ARCS, "if Jm.shape[0] != Jm.shape[1]:", "0 -> 1",
    "equivalent: a non-square Jacobian then fails np.linalg.solve, whose LinAlgError also returns None")
_on(_ARCS, "    g = g.reshape(-1)", "1 -> 2", NEG_RESHAPE)
_on(_ARCS, "if err <= 1e-14 or time.monotonic() > deadline:", "Gt -> GtE", CLOCK)
_on(_ARCS, "if err <= 1e-14 or time.monotonic() > deadline:", "LtE -> Lt", TIE)
_NEWTON = ("equivalent in result: Newton only supplies SLSQP's start (z0) and its line-search constants change "
           "which step lengths it tries, not the root (tested to 1e-15 by hand) nor whether one with positive "
           "durations exists; SLSQP and the independent KKT check decide the result")
_on(_ARCS, "if err <= 1e-14 or time.monotonic() > deadline:", "1e-14 -> 2e-14", _NEWTON)
_on(_ARCS, "        alpha = 1.0", "1.0 -> 2.0", _NEWTON)
_on(_ARCS, "while alpha > 1e-4:", ("Gt -> GtE", "0.0001 -> 0.0002"), _NEWTON)
_on(_ARCS, "            alpha /= 2", "2 -> 3", _NEWTON)
_on(_ARCS, "        if time.monotonic() > deadline:", "Gt -> GtE", CLOCK)
_on(_ARCS, "if np.all(gi >= lo - 1e-12) and np.all(gi <= hi + 1e-12):", "And -> Or",
    "equivalent in result: it only chooses SLSQP's start (Newton's root or the guess); SLSQP converges from either")
_PRACTICE = ("equivalent in practice: the refinement's acceptance thresholds; the tests' refinements pass with "
             "residuals ~1e-15 or fail far above, so a factor of 2 (or one iteration) changes no verdict")
_on(_ARCS, "ok = iters >= 0 and res < 1e-8 and kkt < 1e-6",
    ("0 -> 1", "1e-06 -> 2e-06", "1e-08 -> 2e-08", "GtE -> Gt", "Lt -> LtE"), _PRACTICE)

for _frag in ("z, g, Jm = trial, gt.reshape(-1), Jt", "return np.array(out[k]).reshape(-1) if k == 0 else",
              "gi = np.array(fi(z_newton)[0]).reshape(-1)", "ge, gi = ge.reshape(-1), gi.reshape(-1)"):
    _on(_ARCS, _frag, "1 -> 2", NEG_RESHAPE)
_on(_ARCS, "return z if err <= 1e-12 else None", ("LtE -> Lt", "1e-12 -> 2e-12"), _NEWTON)
_on(_ARCS, "return z if float(np.max(np.abs(g))) <= 1e-12 else None", ("LtE -> Lt", "1e-12 -> 2e-12"), _NEWTON)
_on(_ARCS, "if np.all(trial > 0):", "Gt -> GtE", _NEWTON)
_on(_ARCS, "if float(np.max(np.abs(gt))) < err:", "Lt -> LtE", _NEWTON)
_on(_ARCS, "if np.all(gi >= lo - 1e-12) and np.all(gi <= hi + 1e-12):",
    ("GtE -> Gt", "LtE -> Lt", "Sub -> Add", "Add -> Sub", "1e-12 -> 2e-12"),
    "equivalent in result: it only chooses SLSQP's start (Newton's root or the guess); SLSQP converges from either")
_on(_ARCS, 'bounds=[(0.0, None)] * len(z0), constraints=cons, options={"ftol": max(tol, 1e-15), "maxiter": 100})',
    ("100 -> 101", "1e-15 -> 2e-15"),
    "equivalent in result: an iteration cap SLSQP does not reach here, and a floor below the configured "
    "refine_tol (1e-13) that is never taken")
_on(_ARCS, "ge, gi = ca.vertcat(*eq), ca.vertcat(*ineq) if ineq else ca.MX(0, 1)", ("0 -> 1", "1 -> 2"),
    "equivalent in the package: refine_arcs runs only for problems with velocity or position limits, whose rows "
    "are always there, so `ineq` is never empty")
_on(_ARCS, 'out.append((j, "q", i, float(pos[i][1] if m > 0 else pos[i][0])))', "Gt -> GtE",
    "equivalent: m is +-3 here, never 0")

_VDOM = "equivalent: the neighbouring class here is a velocity arc, +-2, so > 0, > 1 and >= 0 agree"
_PDOM = "equivalent: the neighbouring class here is a position arc, +-3, so > 0, > 1 and >= 0 agree"
_on(_ARCS, "            first = 1 if after > 0 else -1", ("0 -> 1", "Gt -> GtE"),
    "equivalent: after is a velocity or position arc here (+-2 or +-3), so > 0, > 1 and >= 0 agree")
_on(_ARCS, "events.append((t0, -1 if before > 0 else 1))", ("0 -> 1", "Gt -> GtE"), _VDOM)
_on(_ARCS, "away = -1 if before > 0 else 1", ("0 -> 1", "Gt -> GtE"), _PDOM)
_on(_ARCS, 'out.append((j, "q", i, float(pos[i][1] if m > 0 else pos[i][0])))', "0 -> 1", _PDOM)
_on(_ARCS, "            if w <= 1e-12 * T:", ("1e-12 -> 2e-12", "LtE -> Lt", "Mult -> Div"),
    "equivalent: an interior run has |u| < 1 - sat_tol of its limit, so w >= span sat_tol / 2, never near 1e-12 T")
_on(_ARCS, "span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)[None, :]", "Sub -> Add",
    "equivalent (the first hi - lo): hi + lo is finite exactly when hi - lo is, i.e. when both limits are finite")
_BB = "pipeline/optimal/bangbang.py"
REASONS[(_BB, "@dataclass(frozen=True)", "True -> False")] = FROZEN
for _frag in ('step = rk_step(robot.fn.ode, 2 * n, n, 1, "rk6")', 'step = rk_step(robot.fn.ode, nx, n, 1, "rk6")'):
    _on(_BB, _frag, "1 -> 2", "equivalent in result: two RK6 substeps per step instead of one, a finer integration of "
                              "the same phases (already below the tests' 1e-12)")
_on(_BB, "while d / m > max_step and m < 64 * steps:", ("Gt -> GtE", "Lt -> LtE"), TIE)
_on(_BB, "def refine(robot, x0, xf, limits, guess: Structure, *, steps: int, tol: float, max_step: float = 2.5e-3,",
    "0.0025 -> 0.005", "equivalent in the package: the only caller (optimal/solve.py) passes max_step")
_on(_BB, "x_scale=None, max_wall_time: float = 30.0) -> Refined:", "30.0 -> 60.0",
    "equivalent in the package: the only caller (optimal/solve.py) passes max_wall_time")
_on(_BB, "def _newton_square(robot, x0, xf, limits, guess: Structure, phase_steps, xs, tol: float, max_iter: int = 40):",
    "40 -> 41", "equivalent in result: a cap on Newton iterations that converge in far fewer")
_CHORD = ("equivalent in result: the chord logic decides when the exact Jacobian is recomputed and how steps are "
          "damped, not the root or its stopping test (err <= tol); a Newton that gives up hands over to the NLP")
_on(_BB, "    fresh = True  # Jm was computed at the current tau", "True -> False", _CHORD)
_on(_BB, "stalled = et >= 0.5 * err and float(np.max(np.abs(alpha * d))) <= 1e-15 * trial.sum()",
    ("GtE -> Gt", "0.5 -> 1.0", "Mult -> Div", "LtE -> Lt", "1e-15 -> 2e-15", "And -> Or"), _CHORD)
_on(_BB, "slow = et > 0.25 * err or alpha < 1.0", ("Gt -> GtE", "0.25 -> 1.25", "0.25 -> 0.5", "Mult -> Div",
                                                   "Lt -> LtE", "1.0 -> 2.0", "Or -> And"), _CHORD)
_on(_BB, "            alpha /= 2", "2 -> 3", _CHORD)
_on(_BB, "            Jm, fresh = jacobian(tau), True  # a stale chord failed", "True -> False", _CHORD)
_on(_BB, "Jm, fresh = jacobian(tau), True", "True -> False", _CHORD, whole=True)
_on(_BB, "            fresh = False", "False -> True", _CHORD)
_on(_BB, "        if et <= tol or stalled:", "Or -> And", _CHORD)
_on(_BB, "        if et <= tol or stalled:", "LtE -> Lt", TIE)
_on(_BB, "            if np.all(trial > 0):", "Gt -> GtE", TIE)
_on(_BB, "    for it in range(1, max_iter + 1):", ("1 -> 2", "Add -> Sub"),
    "equivalent in result: the numbering and cap of Newton's iterations (it converges in ~13 of its 40); "
    "only the reported count moves")
_on(_BB, "t = np.concatenate([[0.0], np.cumsum(self.durations)])", "0.0 -> 1.0",
    "equivalent: joint_switch_times reads t[j + 1] only, never t[0]")
_on(_BB, "cls = np.where(s > 1 - sat_tol, 1, np.where(s < -1 + sat_tol, -1, 0))", ("Gt -> GtE", "Lt -> LtE"), TIE)
_on(_BB, "smeared = (before is not None and after is not None and before != after and L <= N // 4", "FloorDiv -> Div",
    "equivalent: L is an integer, and L <= N / 4 exactly when L <= floor(N / 4)")
_on(_BB, "and bool(np.all(np.diff(np.r_[before, s[a:b], after]) * (after - before) >= -sat_tol)))", "GtE -> Gt", TIE)
_on(_BB, "w = span * (b0 - mean) / (2 * b0)", "Mult -> Div", "equivalent (2 * b0): 2 / b0 = 2 b0 for b0 = +-1")
_on(_BB, "if w <= 1e-12 * direct.T:", ("1e-12 -> 2e-12", "LtE -> Lt", "Mult -> Div"),
    "equivalent: an interior run has |u| < 1 - sat_tol of its limit, so w >= span sat_tol / 2, never near 1e-12 T")
for _frag in ("return (x - xf) / xs", "return (x - xf) / xs, Jm / xs[:, None]"):
    _on(_BB, _frag, "Div -> Mult", whole=True, reason="equivalent in result: how the end conditions are scaled; the root (and the "
                                   "optimum) is the same and is reached to rounding either way")
_on(_BB, "out = _newton_square(robot, x0, xf, limits, guess, phase_steps, xs, max(tol, 1e-14))", "1e-14 -> 2e-14",
    "equivalent in practice: a floor under refine_tol that the configured 1e-13 is above")
_SUCCESS = ("equivalent in practice: the 1e-8 threshold on the end conditions' residual of a converged "
            "refinement, whose residual is ~1e-14 (a failed one is orders above)")
_on(_BB, '"Newton (square: phases = states)", time.perf_counter() - tic, res < 1e-8)', ("1e-08 -> 2e-08", "Lt -> LtE"),
    _SUCCESS)
_on(_BB, "time.perf_counter() - tic, res_ < 1e-8, dropped=dropped)", ("1e-08 -> 2e-08", "Lt -> LtE"), _SUCCESS)
_on(_BB, 'wall, bool(st.get("success")) and res < 1e-8, dropped=dropped)', ("1e-08 -> 2e-08", "Lt -> LtE", "And -> Or"),
    _SUCCESS)
_on(_BB, "keep = durations > rel * max(float(durations.sum()), 1e-300)", "Gt -> GtE", TIE)
_on(_BB, "        if time.monotonic() > deadline:", "Gt -> GtE", CLOCK)
_on(_BB, 'return guess, -1, "stopped: out of its wall time (optimal.max_wall_time)"', "1 -> 2",
    "equivalent: any negative iteration count marks the stop (iters < 0)")
_COARSE = ("equivalent in result: the step counts of the coarse map SLSQP iterates on; the Gauss-Newton polish on "
           "the full step counts makes the end conditions hold to rounding from any of them")
_on(_BB, "max_wall_time: float, coarse: int = 4, presolve: int = 4) -> Refined:", "4 -> 5",
    _COARSE + "; so do those of the presolve, which only gives the coarse solve its start")
_on(_BB, "by_phase = [max(2, m // div) for m in _phase_steps(start.durations, steps, max_step)]", "2 -> 3",
    _COARSE + "; so do those of the presolve, which only gives the coarse solve its start")
_on(_BB, "Jm = _shooting(robot, x0, xf, U, [max(2, m // coarse) for m in fine], xs)[1](d)[1]", "2 -> 3", _COARSE)
_on(_BB, "        if np.any(trial <= 0):", "LtE -> Lt", TIE)
_on(_BB, '"ipopt": {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": 300,', "0 -> 1",
    "equivalent in result: what IPOPT prints")
_on(_BB, '"ipopt": {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": 300,', "300 -> 301",
    "equivalent in practice: an iteration cap the refinements stay far below")
_on(_BB, '"constr_viol_tol": tol, "acceptable_tol": 1e-10,', "1e-10 -> 2e-10",
    "equivalent in practice: IPOPT's acceptable-level stop, used only when tol is not reached within 15 "
    "acceptable iterations; the refinements converge at tol")
_on(_BB, 'return Refined(structure, float(d.sum()), res, int(st.get("iter_count", -1)), str(st.get("return_status")),',
    ("1 -> 2", "USub removed"), "equivalent: IPOPT's stats always hold iter_count; the default is never used")
_on(_BB, "        alpha = 1.0", "1.0 -> 2.0", _CHORD)
_on(_BB, "        while alpha > 1e-4:", ("Gt -> GtE", "0.0001 -> 0.0002"), _CHORD)
_on(_BB, "if et < err or et <= tol:", ("Lt -> LtE", "LtE -> Lt"), _CHORD)
_on(_BB, "    if err <= tol:", "LtE -> Lt", TIE)
_on(_BB, "keep = durations > rel * max(float(durations.sum()), 1e-300)", "1e-300 -> 2e-300",
    "equivalent: a floor against a zero total duration, which a structure read off a plan (T > 0) never has")
_on(_BB, "T0 = max(float(np.sum(guess.durations)), 1e-300)", "1e-300 -> 2e-300",
    "equivalent: a floor against a zero total duration, which a structure read off a plan (T > 0) never has")
_on(_BB, "for _ in range(6):  # minimum-norm Gauss-Newton on the end conditions", "6 -> 7",
    "equivalent in result: a cap on Gauss-Newton steps that stop at the tolerance in fewer")
_on(_BB, "if float(np.max(np.abs(g))) <= tol:", "LtE -> Lt", TIE)
_on(_BB, "if float(np.max(np.abs(gt))) >= float(np.max(np.abs(g))):", "GtE -> Gt", TIE)
_on(_BB, 'opts = {"print_time": False,', "False -> True", "equivalent in result: IPOPT's timing printout")
_on(_BB, "structure, dropped = _merge(layout.signs, layout.durations, 1e-9)", "1e-09 -> 2e-09", ROUNDING)
_on(_BB, "structure, dropped = _merge(guess.signs, d, 1e-12)", "1e-12 -> 2e-12", ROUNDING)
_on(_BB, 'options={"ftol": max(tol, 1e-15), "maxiter": 200})', ("200 -> 201", "1e-15 -> 2e-15"),
    "equivalent in result: an iteration cap SLSQP does not reach here, and a floor below the configured "
    "refine_tol (1e-13) that is never taken")

_SOLVE = "pipeline/optimal/solve.py"
_WORKERS = ("equivalent in result: how many processes share the starts; the solve is deterministic whatever the "
            "worker count (module docstring; tests/test_mutation_solve.py runs 1 and 2 workers on the same rows)")
_on(_SOLVE, "if refined is not None and source is not None:", "And -> Or",
    "equivalent: select returns a source exactly when it returns a refinement (both None otherwise)")
_on(_SOLVE, "t_edges = np.concatenate([[0.0], np.cumsum(structure.durations)])", "0.0 -> 1.0",
    "equivalent: insert_pulses never reads t_edges[0] (switches are at t_edges[j], j >= 1, and the end at [-1])")
_on(_SOLVE, "mine = {k - (self.cubic and k > 1): r for k, r in done.items()", "Gt -> GtE",
    "equivalent: with the cubic, item 1 is its float (or message), which the dict filter drops before k is used")
_on(_SOLVE, 'out.append("".join("+" if v > 0 else "-" for v in s))', "Gt -> GtE",
    "equivalent: structure signs are +1 or -1, never 0 (bangbang.detect gives a joint never at its limit +1)")
_on(_SOLVE, "if self.n == 1:  # a fork costs", ("Eq -> NotEq", "1 -> 2"), _WORKERS)
_on(_SOLVE, "            workers = 1", "1 -> 2", _WORKERS)
_on(_SOLVE, "child = Forked(lambda: self._check(self._refined[i]), enabled=self.n >= 4)", ("GtE -> Gt", "4 -> 5"),
    "equivalent in result: whether the check runs in a forked child or in line; Forked returns fn()'s value "
    "either way (util/parallel.py)")
_PREFETCH = ("equivalent in result: whether scipy.optimize is imported ahead in a thread (joined before any "
             "later fork); SLSQP imports it anyway when first called")
_on(_SOLVE, "if not prefetch and os.getpid() == parent and flow_for(self.robot) is not None:",
    ("Not removed", "Eq -> NotEq", "IsNot -> Is"), _PREFETCH)
_on(_SOLVE, "prefetch.append(threading.Thread(target=importlib.import_module,", "True -> False", _PREFETCH)
_on(_SOLVE, "done = fork_map(start, items, workers, timeout=c.max_wall_time * len(guesses) + 30.0,", "30.0 -> 60.0",
    "equivalent in practice: the pool's slack beyond the sum of the per-solve limits, reached only by a worker "
    "that hangs past IPOPT's own max_wall_time (the lower bound is tested)")
_on(_SOLVE, "self.xs = DirectOCP.state_scale(x0, xf, max(time_estimate(robot, x0, xf, self.limits), 1e-300))",
    "1e-300 -> 2e-300", "equivalent: time_estimate returns 1.0 instead of 0 (optimal/direct.py), so the floor "
                        "never binds")
_on(_SOLVE, "def __init__(self, robot, limits, x0, xf, cfg, sim, cubic: bool = True,", "True -> False",
    "equivalent in the package: both callers (stages/optimal.py, optimal/margins.py) pass cubic")
_on(_SOLVE, "return self._start(g, ocp, q0, qf, guesses[0][1])", "0 -> 1",
    "equivalent: every initial guess has the same T0 (direct.initial_guesses), so guess 1's is guess 0's")
_on(_SOLVE, "tol=min(c.ipopt_tol, 1e-8), max_iter=c.max_iter,", "1e-08 -> 2e-08",
    "equivalent in practice: IPOPT's tolerance on the fallback grid, whose T carries the grid's O(T/N) error, "
    "orders of magnitude above a change from 1e-8 to 2e-8")

_SL = "pipeline/optimal/state_limited.py"
_on(_SL, "workers = 1 if self.n == 1 else available_workers(c.workers)", ("1 -> 2", "Eq -> NotEq"), _WORKERS)
_on(_SL, "starts = fork_map(start, guesses, workers, timeout=c.max_wall_time * len(guesses) + 30.0)", "30.0 -> 60.0",
    "equivalent in practice: the pool's slack beyond the sum of the per-solve limits, reached only by a worker "
    "that hangs past IPOPT's own max_wall_time (the lower bound is tested)")
_on(_SL, "d = self._ocp(N, min(c.ipopt_tol, 1e-8)).solve(self.x0, self.xf, coarse.T, X, U)", "1e-08 -> 2e-08",
    "equivalent in practice: IPOPT's tolerance on the finer grid, whose T carries the grid's O(T/N) error, "
    "orders of magnitude above a change from 1e-8 to 2e-8")
for _frag in ("xs = DirectOCP.state_scale(np.asarray(x0, float), np.asarray(xf, float), max(direct.T, 1e-300))",
              "xs = DirectOCP.state_scale(self.x0, self.xf, max(T, 1e-300))", "                          1e-300))"):
    _on(_SL, _frag, "1e-300 -> 2e-300", "equivalent: a floor under a motion time that is positive (a direct "
                                        "solution's T, or time_estimate, which returns 1.0 instead of 0)")
_on(_SL, "span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)", "Sub -> Add",
    "equivalent (the first hi - lo): hi + lo is finite exactly when hi - lo is, i.e. when both limits are finite")
_on(_SL, 'out: dict = {"limits_excess": lim, "limits_ok": all(v <= LIMIT_TOL for v in lim.values()),', "LtE -> Lt",
    TIE)
_on(_SL, "near = np.min(np.abs(c[:, None] - t[None, :]), axis=1) <= 1e-9 * (t[-1] - t[0])",
    ("LtE -> Lt", "Mult -> Div", "1e-09 -> 2e-09", "Sub -> Add", "USub removed", "0 -> 1", "1 -> 2"),
    "equivalent in practice: the tolerance deciding that a clustered grid point coincides with a path node; "
    "coinciding points are equal to rounding (~1e-16 T), inside every one of these thresholds, and no other "
    "point of the tests' grids is within 1e-9 T of a node")
_on(_SL, "c = t[0] + (t[-1] - t[0]) * 0.5 * (1 - np.cos(np.pi * np.arange(gridpoints) / (gridpoints - 1)))",
    "Sub -> Add", "equivalent: t[0] = 0 (every motion starts at 0), and 1 + cos(pi k/(g-1)) is the same set of "
                  "points as 1 - cos, mirrored")
_on(_SL, "self.piece = np.clip(np.searchsorted(path.t, self.s[:-1], side=\"right\") - 1, 0, len(path.t) - 2)",
    "Sub -> Add", "equivalent (the upper clip): s[:-1] < T, so searchsorted - 1 never exceeds len(path.t) - 2")
_on(_SL, "per = max(8, samples // max(len(motion.t) - 1, 1))", ("1 -> 2", "8 -> 9", "Sub -> Add"),
    "equivalent in practice: the sample density of the time-scale test; the tests' motions reach their largest "
    "torque and speed at interval ends, which are always sampled")
_on(_SL, "def time_scale(robot, motion, limits, vel, samples: int = 5000, margin: float = 1e-5) -> float:",
    "5000 -> 5001", "equivalent in practice: the sample density of the time-scale test (5001 // K = 5000 // K for "
                    "the tests' interval counts)")
_on(_SL, "def retimed(robot, motion: CollocationMotion, limits, vel, gridpoints: int = 1000)", "1000 -> 1001",
    "equivalent in practice: one more TOPP-RA grid point moves the re-timed T by TOPP-RA's discretisation error, "
    "which the references (the bang-bang time) bound only to a percent")
_BRACKET = ("equivalent in result: another initial bracket or growth factor of the bisection; it converges to the "
            "same least alpha within its 1e-10 tolerance")
_on(_SL, "    lo, hi = 1.0, 2.0", "2.0 -> 4.0", _BRACKET)
_on(_SL, "        lo, hi = hi, 2 * hi", "2 -> 3", _BRACKET)
_on(_SL, "        if hi > 1e6:", "1000000.0 -> 2000000.0",
    "equivalent in practice: the cut-off above which no slow-down is tried; the impossible case (gravity beyond a "
    "limit) is inf under any cut-off, and no test motion needs a slow-down near 1e6")
_on(_SL, "        if hi > 1e6:", "Gt -> GtE", "equivalent: hi is a power of 2, never exactly 1e6")
_on(_SL, "    while hi / lo - 1 > 1e-10:", "Gt -> GtE", TIE)
_on(_SL, "        if np.max(np.abs(torque(alpha)) / lim) > 1 - margin:", "Gt -> GtE", TIE)
for _frag in ("    def __call__(self, t: float, k: int = 0):", "    def __call__(self, t: float, i: int = 0):"):
    _on(_SL, _frag, "0 -> 1", "equivalent in the package: every caller of a dense motion passes the piece "
                              "(sim/trajectory.py, ModeSchedule)")
_on(_SL, "float(np.max(np.abs(residual) / xs)))", "Div -> Mult",
    "equivalent in practice: a collocation plan follows its own path to the end node, so its residual is 0 "
    "to rounding and |r| / xs and |r| xs are both ~0 (the integrated branches are tested)")

_CUBIC = "pipeline/optimal/cubic.py"
for _frag in ("    def dense(t, piece=0):", "dense.many = lambda ts, piece=0:"):
    _on(_CUBIC, _frag, "0 -> 1", "equivalent: the cubic is one piece; its dense motion ignores the piece argument")
_DAMPED = ("equivalent in result: a model wrongly taken for a damped one goes to the bisection on the peak ratio, "
           "which finds the same T as the closed form (to its 1e-14 bracket; the tests compare at 1e-12)")
_on(_CUBIC, "if np.allclose(Q2 - G, (Q1 - G) / 4, rtol=1e-10, atol=1e-12 * np.max(np.abs(Q1 - G))):",
    ("1e-10 -> 2e-10", "1e-12 -> 2e-12", "4 -> 5", "Div -> Mult", "Mult -> Div", "Sub -> Add"), _DAMPED)
_on(_CUBIC, "    Q1, G = _torques(robot, q0, qf, 1.0, s)", "1.0 -> 2.0", _DAMPED)
_on(_CUBIC, "    Q2, _ = _torques(robot, q0, qf, 2.0, s)", "2.0 -> 4.0", _DAMPED)
_on(_CUBIC, "    s = np.linspace(0, 1, 801)", "801 -> 802",
    "equivalent in result: one more instant in the gravity and damping tests, which hold on any grid")
_on(_CUBIC, "    if np.any(np.abs(G) > lim * (1 + 1e-12)):", ("1e-12 -> 2e-12", "Add -> Sub", "Gt -> GtE", "Mult -> Div"),
    ROUNDING)
_on(_CUBIC, "u = np.where(np.abs(A) > 0, (lim - np.sign(A) * Gs) / np.abs(A), np.inf)", "Gt -> GtE",
    "equivalent: where A = 0 both give inf (the division is by 0 under errstate(divide='ignore'))")
_on(_CUBIC, "        if not np.isfinite(m) or m >= 0:", ("GtE -> Gt", "0 -> 1"),
    "equivalent except where gravity equals a limit to the last bit (m = 0 exactly), which the gravity test "
    "before it (|G| > lim) leaves as the only way to reach m >= 0")
_on(_CUBIC, "    for _ in range(60):", "60 -> 61", "equivalent: a cap on doublings of T that stop after a few")
_on(_CUBIC, "        if peak_ratio(robot, q0, qf, limits, hi) <= 1:", "LtE -> Lt", TIE)
_on(_CUBIC, "        lo, hi = hi, 2 * hi", "2 -> 3", "equivalent in result: a faster growth of the bracket; the "
                                                   "bisection converges to the same T within 1e-14")
_on(_CUBIC, "    while peak_ratio(robot, q0, qf, limits, lo) <= 1 and lo > 1e-9:", ("LtE -> Lt", "Gt -> GtE"), TIE)
_on(_CUBIC, "    while peak_ratio(robot, q0, qf, limits, lo) <= 1 and lo > 1e-9:", "1e-09 -> 2e-09",
    "equivalent in practice: a floor under the halving of T that only a motion faster than 2 ns would reach")
_on(_CUBIC, "    for _ in range(80):", "80 -> 81", "equivalent: the bisection stops at 1e-14 after ~47 halvings")
_on(_CUBIC, "        lo, hi = (mid, hi) if peak_ratio(robot, q0, qf, limits, mid) > 1 else (lo, mid)", "Gt -> GtE",
    TIE)
_on(_CUBIC, "        if hi - lo <= 1e-14 * hi:", ("1e-14 -> 2e-14", "LtE -> Lt", "Mult -> Div", "Sub -> Add"),
    "equivalent in result: when the bisection stops; from 1e-14 relative on (or after 80 halvings, at the "
    "resolution of a double) its T agrees with every reference to better than the tests' 1e-9")

_MARGINS = "pipeline/optimal/margins.py"
_on(_MARGINS, "sat = np.abs(traj.Q) >= limits[None, :] * (1 - 1e-9)", "GtE -> Gt",
    "equivalent: a torque at its limit (saturated: exactly the limit) is above limit (1 - 1e-9) either way")
_on(_MARGINS, "if m == 0 and stage_plan is not None:", "0 -> 1",
    "equivalent in result: margin 0 solved again instead of reusing the stage's plan of the same problem; "
    "the solve is deterministic, so only the time differs")

_DIRECT = "pipeline/optimal/direct.py"
_PRINT = "equivalent in result: what IPOPT prints"
_ACCEPT = ("equivalent in practice: IPOPT's acceptable-level stop, used only when the tolerance is not reached within "
           "15 acceptable iterations; the tests' solves converge at tol")
_on(_DIRECT, 'opts = {"print_time": False, "show_eval_warnings": False,  # no expand', "False -> True", _PRINT)
_on(_DIRECT, '"ipopt": {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": max_iter,', "0 -> 1", _PRINT, whole=True)
_on(_DIRECT, '"acceptable_tol": tol * 10, "mu_strategy": "adaptive",', ("10 -> 11", "Mult -> Div"), _ACCEPT)
_on(_DIRECT, 'opts = {"print_time": False, "show_eval_warnings": False,', "False -> True", _PRINT, whole=True)
_on(_DIRECT, '"ipopt": {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": max_iter, "acceptable_tol": tol * 10,',
    "0 -> 1", _PRINT)
_on(_DIRECT, '"ipopt": {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": max_iter, "acceptable_tol": tol * 10,',
    ("10 -> 11", "Mult -> Div"), _ACCEPT)
_GUESS = ("equivalent in result: the initial guess of the NLP (scaled T, states, accelerations); IPOPT converges to "
          "the same optimum from it (the free-mass tests start from several)")
_on(_DIRECT, "w0 = np.concatenate([[1.0], (X_guess / xs[None, :]).ravel(),", ("1.0 -> 2.0", "Div -> Mult"), _GUESS)
_on(_DIRECT, "        as_ = 2 * vs / T0", ("2 -> 3", "Div -> Mult", "Mult -> Div"), _GUESS)
_on(_DIRECT, "A = np.diff(X[:, n:], axis=0) / (T0 / N)", "Div -> Mult", _GUESS)
_on(_DIRECT, "w0 = np.concatenate([[1.0], (X[:, :n] / qs).ravel(), (X[:, n:] / vs).ravel(), (A / as_).ravel(),",
    ("1.0 -> 2.0", "Div -> Mult"), _GUESS)
_on(_DIRECT, "(A / as_).ravel(), (np.asarray(U_guess) / lim[None, :]).ravel()])", "Div -> Mult", _GUESS)
_TBOUND = "equivalent: a bound on the scaled T (T / T0 in [1e-3, 100]) that no solve approaches"
_on(_DIRECT, "lbx = np.concatenate([[1e-3], np.tile(self.state_lo / xs, N + 1), -np.ones(n * N)])", "0.001 -> 0.002",
    _TBOUND)
_on(_DIRECT, "ubx = np.concatenate([[100.0], np.tile(self.state_hi / xs, N + 1), np.ones(n * N)])", "100.0 -> 200.0",
    _TBOUND)
_on(_DIRECT, "lbx[0], ubx[0] = 1e-3, 100.0", ("0.001 -> 0.002", "100.0 -> 200.0"), _TBOUND)
_on(_DIRECT, "lbx[0], ubx[0] = 1e-3, 100.0", "0 -> 1",
    "equivalent: index 1 is the first joint's start position, whose bounds the boundary condition sets after")
_on(_DIRECT, "lbx, ubx = -np.inf * np.ones(nw), np.inf * np.ones(nw)", "Mult -> Div", "equivalent: +-inf / 1 = +-inf")
for _frag in ("return DirectSolution(T, np.linspace(0, T, N + 1), Xs, Us, int(st.get(\"iter_count\", -1)),",
              "return DirectSolution(T, np.linspace(0, T, N + 1), Xo, Uo, int(st.get(\"iter_count\", -1)),"):
    _on(_DIRECT, _frag, ("1 -> 2", "USub removed"), "equivalent: IPOPT's stats always hold iter_count; the default "
                                                    "is never used")
_on(_DIRECT, "max_wall_time: float = 30.0, state_bounds=None):", "30.0 -> 60.0",
    "equivalent in practice: a wall-time cap (direct_ocp passes the configured one; test_pmp's helper solves in "
    "well under a second)")
_on(_DIRECT, "def __init__(self, robot, limits, *, N: int, tol: float, max_iter: int, max_wall_time: float = 30.0,",
    "30.0 -> 60.0", "equivalent in the package: direct_ocp, its only caller, passes max_wall_time")
_on(_DIRECT, "T0 = T_guess or 1.3 * time_estimate(robot, x0, xf, limits)", ("1.3 -> 2.6", "Mult -> Div"),
    "equivalent in result: the initial T of test_pmp's helper solve; IPOPT converges to the same optimum")
_on(_DIRECT, "-np.asarray(limits), np.asarray(limits))", "USub removed",
    "equivalent in result: the initial torque guess of test_pmp's helper solve; IPOPT converges to the same optimum")

for _mod in ("pipeline/optimal/baselines.py", "pipeline/optimal/direct.py", "pipeline/optimal/pmp.py"):
    REASONS[(_mod, "@dataclass(frozen=True)", "True -> False")] = FROZEN
_BASE = "pipeline/optimal/baselines.py"
_ALLPASS = "equivalent in the package: every Baseline is built with all its fields (_finish, _failed)"
_on(_BASE, "    wall_time: float = 0.0", "0.0 -> 1.0", _ALLPASS)
_on(_BASE, "    feasible: bool = False", "False -> True", _ALLPASS)
_on(_BASE, "    traj: Trajectory | None = field(default=None, repr=False)", "False -> True", FIELD)
_on(_BASE, "feasible = bool(ratio <= 1 + FEAS_TOL)", "LtE -> Lt", TIE)
_STALL = ("equivalent in practice: TOPP-RA's path velocity is 0 at both ends of an interval only where the path "
          "stops inside the motion, which none of the tests' paths does (the guard keeps a division by 0 out)")
_on(_BASE, "    if np.any(vsum <= 0):", "LtE -> Lt", _STALL)
_on(_BASE, "        k = int(np.flatnonzero(vsum <= 0)[0])", ("0 -> 1", "LtE -> Lt"), _STALL)
_on(_BASE, "    m = max(3, int(samples_per_interval))", "3 -> 4",
    "equivalent in the package: _toppra is always called with its default samples_per_interval = 4 >= 3 or 4")
_GRID = ("equivalent in the package: stages/baselines.py passes gridpoints (config optimal.baseline_gridpoints); "
         "the default is a convenience for direct calls")
for _frag in ("def toppra_straight(robot, q0, qf, limits, gridpoints: int = 200, velocity_limits=None) -> Baseline:",
              "def toppra_along(robot, plan: Trajectory, limits, gridpoints: int = 200, velocity_limits=None) -> Baseline:",
              "names: Sequence[str] = BASELINE_NAMES, gridpoints: int = 200, velocity_limits=None) -> list[Baseline]:"):
    _on(_BASE, _frag, "200 -> 201", _GRID)
_on(_BASE, "def kinematic_limits(robot, q0, qf, limits, jerk_fraction: float = 0.1, samples: int = 201) -> dict:",
    "201 -> 202", "equivalent in practice: the sample density of the worst gravity and inertia along the straight "
                  "path; the tests' paths have them at an end, which every density samples")
_on(_BASE, "def ruckig_kinematic(robot, q0, qf, limits, jerk_fraction: float = 0.1, samples: int = 2001,",
    "2001 -> 2002", "equivalent in the package: run_baselines, the only caller, passes samples")
_on(_BASE, 't0 = float(getattr(prof.brake, "duration", 0.0) or 0.0)', ("0.0 -> 1.0", "Or -> And"),
    "equivalent: a rest-to-rest input has no brake pre-trajectory (ruckig reports its duration as 0.0, and the "
    "attribute exists); the tests check the phase boundaries are sampled")
for _frag in ("q, qd, qdd = (np.array(v) for v in zip(*(rt.at_time(float(tk))[:3] for tk in t)))",
              "        p, v, a = rt.at_time(float(tk))[:3]"):
    _on(_BASE, _frag, "3 -> 4", "equivalent: ruckig's at_time returns exactly (position, velocity, acceleration)")
_on(_BASE, "    def dense(tk, piece=0):", "0 -> 1", "equivalent: the ruckig motion is one piece; dense ignores it")
_on(_BASE, "return _finish(robot, name, limits, T, t, q.reshape(-1, n), qd.reshape(-1, n), qdd.reshape(-1, n),",
    "1 -> 2", NEG_RESHAPE)

_PMP = "pipeline/optimal/pmp.py"
_THRESH = ("equivalent in practice: a threshold of PMPCheck.ok; the tests' extremals meet it by orders of magnitude "
           "(1e-12 or better) and their wrong structures miss it by as much")
_on(_PMP, "SWITCH_TOL = 1e-6", "1e-06 -> 2e-06", _THRESH)
_on(_PMP, "HAMILTONIAN_TOL = 1e-6", "1e-06 -> 2e-06", _THRESH)
_on(_PMP, "COND_LIMIT = 1e10", "10000000000.0 -> 20000000000.0", _THRESH)
for _frag in ("    if res_sw > SWITCH_TOL:", "    if H_dev > HAMILTONIAN_TOL:",
              "    if final_err is not None and final_err > FINAL_STATE_TOL:",
              "    normal = bool(np.isfinite(cond) and cond <= COND_LIMIT)"):
    _on(_PMP, _frag, ("Gt -> GtE", "LtE -> Lt"), TIE)
_BUILT = "equivalent in the package: verify_bang_bang builds every PMPCheck with all its fields"
_on(_PMP, "    ok: bool = False", "False -> True", _BUILT)
_on(_PMP, "    window: float = 0.0", "0.0 -> 1.0", _BUILT)
_on(_PMP, "    T: float = 0.0", "0.0 -> 1.0", _BUILT)
_on(_PMP, 'x, u = ca.SX.sym("x", 2 * n), ca.SX.sym("u", n)', ("2 -> 3", "Mult -> Div"),
    "equivalent in result: a wrongly sized SX symbol makes the model raise, and the MX branch below builds the "
    "same f, A and B")
_on(_PMP, "def verify_bang_bang(robot, x0, structure, limits, *, xf=None, rtol: float = 1e-12,", "1e-12 -> 2e-12",
    "equivalent in practice: the default CVODES tolerance (the optimal stage passes optimal.verify_rtol); the "
    "tests' checks hold at either by orders of magnitude")
_on(_PMP, "                     grid: int = 2000) -> PMPCheck:", "2000 -> 2001",
    "equivalent in practice: one more test instant (the optimal stage passes optimal.pmp_grid)")
_on(_PMP, "    atol = rtol * 1e-1", ("0.1 -> 0.2", "Mult -> Div"),
    "equivalent in practice: CVODES's absolute tolerance next to rtol = 1e-12 on states of order 1; the checks' "
    "residuals (1e-12 against thresholds of 1e-6) do not notice")
_on(_PMP, "        return ph_[min(np.searchsorted(ts_, t), len(ts_) - 1)]", ("1 -> 2", "Sub -> Add"),
    "equivalent: phi_at is asked only for a phase's own sample times (its probes), found exactly, so the clamp "
    "never binds")
_SINGULAR = ("equivalent in practice: phi vanishing identically (a singular arc) is decided by this threshold; no test "
             "case has a switching function within many orders of 1e-14 of the largest, or exactly 0")
_on(_PMP, "singular = [i for i in range(n) if scale[i] <= 1e-14 * max(np.max(scale), 1e-300)]",
    ("1e-14 -> 2e-14", "1e-300 -> 2e-300", "LtE -> Lt", "Mult -> Div"), _SINGULAR)
_on(_PMP, "    scale = np.where(scale > 0, scale, 1.0)", ("1.0 -> 2.0", "Gt -> GtE"), _SINGULAR)
_on(_PMP, "H_dev = float(np.max(np.abs(Hg))) if lam0 == 1.0 else float(np.max(np.abs(Hg)) / max(np.max(Hs), 1e-300))",
    ("1e-300 -> 2e-300", "Div -> Mult"),
    "equivalent in practice: for an abnormal multiplier H = lambda^T f vanishes to rounding, so how it is "
    "normalised only scales ~1e-16")
_on(_PMP, "    window = max(2.0 * T / (grid - 1), 1e-6 * T)", "1e-06 -> 2e-06",
    "equivalent in the package: the floor binds only beyond 2e6 test instants; optimal.pmp_grid is at most 1e5")
for _frag in ("    Pb = [None] * (sc.J + 1)",):
    _on(_PMP, _frag, "1 -> 2", "equivalent: an extra trailing slot that nothing reads")
_CHUNKS = ("equivalent in result: whether runs of equally spaced instants share one call of the chunk integrator "
           "(a speed-up); otherwise each instant is one call of the single-output integrator, to the same "
           "CVODES tolerance")
_on(_PMP, "dt=float(sc.tg[1] - sc.tg[0]) if len(sc.tg) > 1 else 0.0)",
    ("0 -> 1", "0.0 -> 1.0", "1 -> 2", "Gt -> GtE", "Sub -> Add"), _CHUNKS)
_on(_PMP, "if dt > 0 and len(nxt) == CHUNK and all(abs((t - v) - (k + 1) * dt) <= 1e-9 * dt for k, v in enumerate(nxt)):",
    ("0 -> 1", "1 -> 2", "1e-09 -> 2e-09", "Add -> Sub", "Gt -> GtE", "LtE -> Lt", "Mult -> Div", "Sub -> Add"),
    _CHUNKS)
_on(_PMP, "        nxt = times[i:i + CHUNK]", "Add -> Sub", _CHUNKS)
_on(_PMP, "CHUNK = 20  # grid instants per call of the chunk integrator", "20 -> 21", _CHUNKS)
_on(_PMP, "def _phase_backward(fns, x_end, P_end, u, t_end, h, times_desc, rtol, atol, dt: float = 0.0):", "0.0 -> 1.0",
    "equivalent in the package: the only caller passes dt")
for _frag in ("        if t - tq > 0.0:", "    if t - t_start > 0.0:"):
    _on(_PMP, _frag, ("Gt -> GtE", "Sub -> Add"), ZERO_LENGTH)
_on(_PMP, "Y = np.array(out).T if out else np.zeros((nx + nx * nx, 0))", ("0 -> 1", "Add -> Sub", "Mult -> Div"),
    "equivalent: every phase has samples (a probe next to each switch, grid instants), so out is never empty")
_on(_PMP, '"nonlinear_solver_iteration": "functional", "max_num_steps": 100000}', "100000 -> 100001", STEP_CAP)
_on(_PMP, "            if tk > t:", "Gt -> GtE", ZERO_LENGTH)
_on(_PMP, "x, P, _ = flow.phase_sensitivity(x, sc.U[j], tk - t, 1)", "1 -> 2",
    "equivalent in result: two RK6 steps per hop instead of one, a finer integration (one is already ~1e-14)")
_on(_PMP, "Phij = np.array([np.linalg.solve(Fj[k].T, Pb[j]) for k in order]) if len(tj) else np.zeros((0, nx, nx))",
    "0 -> 1", "equivalent: every phase has samples, so the empty branch is never taken")
_on(_PMP, "samples[j] = (tj[order], Xj[order].T if len(tj) else np.zeros((nx, 0)), Phij)", "0 -> 1",
    "equivalent: every phase has samples, so the empty branch is never taken")
_on(_PMP, "        if len(tj) == 0:", "0 -> 1",
    "equivalent: every phase has at least two samples (a probe at each of its switches and grid instants)")
_ZERO_ROW = ("equivalent in practice: only an identically zero row (a switch where B_i^T Phi vanishes) or column of "
             "the condition matrix is affected; no test system has one")
_on(_PMP, "    rn[rn == 0] = 1.0", ("0 -> 1", "1.0 -> 2.0"), _ZERO_ROW)
_on(_PMP, "    cn[cn == 0] = 1.0", ("0 -> 1", "1.0 -> 2.0"), _ZERO_ROW)
_on(_PMP, 'cond = float(sv[0] / sv[-1]) if (m_rows >= nx and sv[-1] > 0) else float("inf")', "Gt -> GtE",
    "equivalent: a zero smallest singular value gives inf either way (float division of numpy scalars)")
_on(_PMP, "        Hn = np.linalg.norm(lam, axis=1) * np.linalg.norm(Fm, axis=1)", "Mult -> Div",
    "equivalent in practice: |lambda| |f| normalises H only for an abnormal multiplier, where H vanishes to rounding")
_on(_PMP, "    share = float(agree.sum() / max(mask.sum(), 1))", "1 -> 2",
    "equivalent: the mask holds many more than 2 instants (the grid outside the switch windows)")
_on(_PMP, "        if flipped.sum() > agree.sum():", "Gt -> GtE", TIE)
_on(_PMP, "        for k in np.nonzero(s[:-1] * s[1:] < 0)[0]:", ("0 -> 1", "Lt -> LtE", "Mult -> Div"),
    "equivalent except where phi is exactly 0 at a test instant (sign 0), which no test case produces")
_on(_PMP, "            if not any(abs(tc - ts) <= sc.window for ts in sc.sw_of[i]):", "LtE -> Lt", TIE)
_on(_PMP, "        if np.sign(phi_at(ts - d, j)[i]) * np.sign(phi_at(ts + d, j + 1)[i]) >= 0:",
    ("0 -> 1", "GtE -> Gt", "Mult -> Div"),
    "equivalent except where phi is exactly 0 at a probe (sign 0), which no test case produces")

# ---- robots -------------------------------------------------------------------------------------
_PIN = "pipeline/robots/pin_equivalents.py"
_PLANAR_Z = ("equivalent: about z axes with gravity in the x-y plane, only the x-y position of a centre of mass, "
             "tip or joint origin and the Izz moment enter the dynamics; a z component (or Ixx, Iyy) does not")
for _frag in ('"ee": [0.0, -p["l"], 0.0]', '"axis": "z", "mass": p["m"], "com": [0.0, -p["l"], 0.0]',
              '"inertia": [0.0, 0.0, max(Ic, 0.0)]', '"ee": [0.0, p["l"], 0.0]',
              '"axis": "-z", "mass": p["m"], "com": [0.0, p["l"], 0.0]', '"name": "planar_2r_pin"',
              '"mass": p["m1"], "com": [p["r1"], 0.0, 0.0]', '"inertia": [0.0, p["I1"], p["I1"]]',
              '"origin": [p["l1"], 0.0, 0.0]', '"mass": p["m2"], "com": [p["r2"], 0.0, 0.0]',
              '"inertia": [0.0, p["I2"], p["I2"]]', '"name": "planar_pr_pin"', '"com": [p["l2"], 0.0, 0.0]}]}'):
    _on(_PIN, _frag, "0.0 -> 1.0", _PLANAR_Z)

_CHAIN = "pipeline/robots/chain.py"
for _frag in ("hint = difflib.get_close_matches(str(k), allowed, n=1)", "hints = [difflib.get_close_matches(j, names",
              "hint = difflib.get_close_matches(ee_frame, names, n=1)"):
    _on(_CHAIN, _frag, "1 -> 2", DIFFLIB)
_on(_CHAIN, "names = list(model.names[1:])", "1 -> 2",
    "equivalent: the joint names only feed the did-you-mean hint, and 'universe' (index 0) is never the closest")
_on(_CHAIN, "v = np.asarray(value, float).reshape(-1)", "1 -> 2", NEG_RESHAPE)
_on(_CHAIN, "return np.array([0.0, 0.0, 1.0])", ("0.0 -> 1.0", "1.0 -> 2.0"), AFTER_FAULT)
_on(_CHAIN, "        return np.zeros((3, 3))", "3 -> 4", AFTER_FAULT)
_on(_CHAIN, "a, al = [-g] + [z3] * (nj - 1), [z3] * nj", "Sub -> Add",
    "equivalent: the list grows by two entries that are never read (indices 0 .. nj - 1 are)")
_on(_CHAIN, "if abs(R[2, 2] - 1) > 1e-12 or np.linalg.norm(R[2, :2]) > 1e-12:", "Gt -> GtE", TIE)
_on(_CHAIN, "if abs(R[2, 2] - 1) > 1e-12 or np.linalg.norm(R[2, :2]) > 1e-12:", "1e-12 -> 2e-12", ROUNDING)
_on(_CHAIN, 'if (kind == "revolute" and abs(abs(axis[2]) - 1) > 1e-12) or', ("Gt -> GtE",), TIE)
_on(_CHAIN, 'if (kind == "revolute" and abs(abs(axis[2]) - 1) > 1e-12) or', "1e-12 -> 2e-12", ROUNDING)
_on(_CHAIN, '(kind == "prismatic" and abs(axis[2]) > 1e-12):', "Gt -> GtE", TIE)
_on(_CHAIN, '(kind == "prismatic" and abs(axis[2]) > 1e-12):', "1e-12 -> 2e-12", ROUNDING)
_on(_CHAIN, "        kind, axis = info[i - 1]", "1 -> 2",
    "equivalent where it survives (_is_planar): the axis test runs over every joint either way (info[i - 2] "
    "visits the same joints, the last one first) and does not depend on the joint frame it is paired with")
_on(_CHAIN, 'if (kind == "revolute" and along < 1 - 1e-9) or (kind == "prismatic" and along > 1e-9):',
    ("Lt -> LtE", "Gt -> GtE"), TIE)
_on(_CHAIN, 'if (kind == "revolute" and along < 1 - 1e-9) or (kind == "prismatic" and along > 1e-9):',
    "1e-09 -> 2e-09", ROUNDING)
_on(_CHAIN, "if self.params[\"payload\"] > 0:", "Gt -> GtE", "equivalent: adding a point mass of 0 kg changes nothing")
_on(_CHAIN, "zero = ca.DM.zeros(n, 1)", "1 -> 2",
    "equivalent: the transcription reads qd[k] and qdd[k] element-wise, so zeros of shape (n, 2) act as (n, 1)")
_on(_CHAIN, "@dataclass(frozen=True)", "True -> False", FROZEN)

_on(_CHAIN, "        v = np.zeros(0)", "0 -> 1", "equivalent: any placeholder that is not 3 numbers gives the same fault")
_on(_CHAIN, "a = _vec3(value, where, faults, default=(0, 0, 1))", "1 -> 2",
    "equivalent where it survives (the last entry): the axis is normalised, and (0, 0, 2) is z")
_on(_CHAIN, "if not np.all(np.isfinite(a)) or np.max(np.abs(a), initial=0) > MAX_INERTIA:", "0 -> 1",
    "equivalent: `initial` matters only for an empty array, whose maximum 0 or 1 is within the bound either way "
    "(and an empty inertia is refused by its shape next)")
_on(_CHAIN, "elif np.min(w) < 0:  # rounding of a singular inertia", ("Lt -> LtE", "0 -> 1"),
    "equivalent in result: the clip recomposes V diag(max(w, 0)) V^T, which is I to rounding (1e-16) when no "
    "eigenvalue is negative")
_on(_CHAIN, "if np.allclose(axis, a, atol=0, rtol=0):", "0 -> 1",
    "equivalent where it survives (rtol): with atol = 0 the zero entries of e_k must match exactly, so a "
    "normalised axis still matches only +e_k (-e_k is 2 away, beyond rtol = 1)")
_on(_PIN, "if Ic < -1e-12:", "Lt -> LtE", TIE)

_ROBOT = "pipeline/robots/robot.py"
_on(_ROBOT, "return np.array(self.fn.ee(q)).reshape(-1)", "1 -> 2", NEG_RESHAPE)
_on(_ROBOT, 'out["ee"] = "end of the last link, "', "3 -> 4",
    "equivalent in the package: every textbook model is planar (2,), and ChainRobot.info replaces this line")

_on(_ROBOT, "acc = ca.solve(D, Q - H - G) if n > 1 else (Q - H - G) / D", "Gt -> GtE",
    "equivalent in result: for one joint ca.solve of the 1 x 1 system is the division, to rounding")
_on(_ROBOT, 'sym.__dict__.update({k: v for k, v in self.__dict__.items() if k not in ("fn", "_maps")})', "NotIn -> In",
    "equivalent in the package: the parametric dynamics exist only for the textbook models, whose dynamics_sx "
    "reads nothing but `params`, which is set on the copy right after")

# ---- sim ----------------------------------------------------------------------------------------
_CB = "pipeline/sim/casadi_backend.py"
for _frag in ("@lru_cache(maxsize=512)", "@lru_cache(maxsize=64)", "@lru_cache(maxsize=256)"):
    _on(_CB, _frag, ("512 -> 513", "64 -> 65", "256 -> 257"), CACHE)
_on(_CB, '"nonlinear_solver_iteration": "functional", "max_num_steps": 200000}', "200000 -> 200001", STEP_CAP)
_on(_CB, "if time.monotonic() > deadline:", "Gt -> GtE", CLOCK)
_on(_CB, '"jit": True, "compiler": "shell", "jit_cleanup": False,', ("True -> False", "False -> True"),
    "equivalent in result: whether CasADi compiles this function, or keeps its C files; the same numbers "
    "(set_jit's promise, tested to the bit)")
_on(_CB, '"jit_options": {"flags": ["-O2"], "verbose": False', "False -> True",
    "equivalent in result: compiler chatter and clean-up of its own files; the compiled code is the same")
for _frag in ("ode, des, ff = _funcs(n, 0, 4 * n + 6, build)", "ode, des, ff = _funcs(n, 0, 0, build)",
              "ode, des, ff = _funcs(n, 0, n, build)"):
    _on(_CB, _frag, "0 -> 1", EMPTY_ARG)
_on(_CB, "integ = ca.integrator(\"I\", \"cvodes\"", "1 -> 2", GRID2)
_on(_CB, "if tq <= t0:", "LtE -> Lt", ZERO_LENGTH)
_on(_CB, "n_theta: int = 0", "0 -> 1", PASSED)
_on(_CB, "max_wall_time: float = 300.0) -> tuple[Trajectory, np.ndarray]:", "300.0 -> 600.0", PASSED)
_on(_CB, "    if f is not None:", "IsNot -> Is",
    "equivalent in result: when the compiled C files are deleted (they are loaded already)")

_BATCH = "pipeline/sim/batch.py"
for _frag in ("@lru_cache(maxsize=64)", "@lru_cache(maxsize=128)"):
    _on(_BATCH, _frag, ("64 -> 65", "128 -> 129"), CACHE)
_on(_BATCH, '"nonlinear_solver_iteration": "functional", "max_num_steps": 200000}', "200000 -> 200001", STEP_CAP)
_on(_BATCH, "if time.monotonic() > deadline:", "Gt -> GtE", CLOCK)
_on(_BATCH, 'integ = ca.integrator("IB", "cvodes"', "1 -> 2", GRID2)
_on(_BATCH, "if torques and m > 1:", ("Gt -> GtE", "1 -> 2"),
    "equivalent in the package: no call has torques with m = 1 or m = 2 (pieces have >= 3 instants, zooms 21)")
_on(_BATCH, "if torques and m > 1:", "And -> Or",
    "equivalent in result: the torques computed without output instants are discarded (t is None: Q = None)")
_on(_BATCH, "t: np.ndarray | None = None, pad_to: int = 1)", "1 -> 2", PASSED)
_on(_BATCH, "if k > K:", "Gt -> GtE", "equivalent: padding with 0 copies is no padding")
_on(_BATCH, "samples: int, max_wall_time: float = 300.0, torques: bool = True, pad_to: int = 1)",
    ("300.0 -> 600.0",), PASSED)
_on(_BATCH, "samples: int, max_wall_time: float = 300.0, torques: bool = True, pad_to: int = 1)", "1 -> 2",
    "equivalent: a stack of two or more is never padded to two (max(K, 2) = K) and one sample never is")
_on(_BATCH, "def peaks_batch(", "21 -> 22", FINER)
_on(_BATCH, "zooms: int = 3, pad_to: int = 1) -> np.ndarray:", "3 -> 4", FINER)
_on(_BATCH, "zooms: int = 3, pad_to: int = 1) -> np.ndarray:", "1 -> 2",
    "equivalent: the only caller (sweep/batched.py) passes pad_to")
_on(_BATCH, "if bound is not None and peaks[s, i] >= bound[i]:", "GtE -> Gt", SATURATED)
_on(_BATCH, "if tq_ > tt[j]:", "Gt -> GtE", ZERO_LENGTH)

_on(_BATCH, "Y = np.array(xf).reshape(k, ny, -1)[:K]", "1 -> 2", NEG_RESHAPE)
_on(_BATCH, "xf, Q = (res[0], res[1]) if t is not None and m > 1 else", "Gt -> GtE",
    "equivalent in the package: no call passes output instants with m = 1 (pieces have >= 3, zooms 21)")
_on(_BATCH, "    if m > 1:", "Gt -> GtE",
    "equivalent in the package: with m = 1 (state_at) only the last column is read, which is the same")

_DIG = "pipeline/sim/digital.py"
_WHOLE = "equivalent: this array holds exactly [q; qd] (2n entries), so the slice ends 2n and 3n select the same"
_on(_DIG, "q, qd = y[:n].copy(), y[n:2 * n].copy()", "2 -> 3", _WHOLE)
_on(_DIG, "qs, qds = Y[:, :n], Y[:, n:2 * n]", "2 -> 3", _WHOLE)
_on(_DIG, "q, qd = yk[:n], yk[n:2 * n]", "2 -> 3", _WHOLE)
_on(_DIG, "ts = ts[ts < T - tol]", ("Lt -> LtE", "Sub -> Add"),
    "equivalent: a sample within tol of the end is snapped to T, which starts no piece, so keeping it changes "
    "neither the breaks nor the flags")
_on(_DIG, "if self.noise_std > 0:", "Gt -> GtE",
    "equivalent: with noise_std = 0 the draws add exact zeros, and the generator is used for nothing else")
_on(_DIG, "if C.A[i, j] != 0:", "0 -> 1", "equivalent: no DOP853 coefficient equals 1, and a zero term adds nothing")
_on(_DIG, "if C.B[i] != 0:", "0 -> 1", "equivalent: no DOP853 weight equals 1, and a zero term adds nothing")
_on(_DIG, "if b <= a:", "LtE -> Lt", "equivalent: the breaks come from sample_breaks (np.unique): never equal")
_on(_DIG, "if dt <= 0:", "LtE -> Lt", ZERO_LENGTH)
_on(_DIG, "samples: int = 400, label: str = \"\", h_max: float = H_MAX):", "400 -> 401", PASSED)
_on(_DIG, "H_MAX = 1e-3", "0.001 -> 0.002",
    "equivalent in result: DOP853's local error at steps <= 2 ms on these arms (~h^9) is below round-off, so "
    "halving the step count changes the states by ~1e-15; at 1 kHz both take one step per sample")
for _frag in ("m = max(1, int(np.ceil((b - a) / h_max - 1e-9)))", "m = max(1, int(np.ceil(dt / h_max - 1e-9)))",
              "ms = np.maximum(1, np.ceil(dts / h_max - 1e-9).astype(int))"):
    _on(_DIG, _frag, "1e-09 -> 2e-09", ROUNDING)

_TRAJ = "pipeline/sim/trajectory.py"
_on(_TRAJ, "if bound is not None and peaks[i] >= bound[i]:", "GtE -> Gt", SATURATED)
_on(_TRAJ, "peaks[i] = max(peaks[i], zoom_argmax(f, lo, hi, samples=21, zooms=3)[1])", ("21 -> 22", "3 -> 4"), FINER)
for _frag in ("dense: Callable | None = field(", "torque_at: Callable | None = field(",
              "torque_span: Callable | None = field(", "    span: Callable | None = field("):
    _on(_TRAJ, _frag, "False -> True", FIELD)
_on(_TRAJ, "if hi - lo <= 0:", ("LtE -> Lt", "Sub -> Add"),
    "equivalent: a bracket of zero width holds one sample, whose value the sampled peak already has")

_on(_TRAJ, "lo, hi = traj.t[max(k - 1, 0)], traj.t[min(k + 1, len(traj.t) - 1)]", "1 -> 2",
    "equivalent in practice: a wider bracket around the sampled peak (or one sample short at the very end); "
    "the zoom finds the same maximum inside the piece, and the sampled peak stays a lower bound")
_on(_TRAJ, "f = lambda ts: np.abs(traj.torque_span(ts[0], ts[-1], len(ts), piece)[:, i])  # noqa: E731", "1 -> 2",
    "equivalent in practice: the zoom's samples taken over a span one step shorter; every value is still the "
    "exact torque at some instant of the bracket, so the refined peak moves by less than the zoom's resolution")
_PF = "pipeline/optimal/phase_flow.py"
for _frag in ("aK = (ai @ K[:i].reshape(i, -1)).reshape(B, nx)",
              "Z = Z0 + hz * (ai @ KZ[:i].reshape(i, -1)).reshape(B, nx, nx + 1)",
              "step = Z0 + hz * (self.b @ KZ.reshape(S, -1)).reshape(B, nx, nx + 1)",
              "step[:, :, -1] += (self.b @ K.reshape(S, -1)).reshape(B, nx)",
              "X = X + hb * (self.b @ K.reshape(S, -1)).reshape(B, nx)"):
    _on(_PF, _frag, "1 -> 2", NEG_RESHAPE)
_on("pipeline/sim/limits.py", "_time_where(traj, np.abs(traj.qd) > np.asarray(velocity_limits, float)[None, :] * (1 + 1e-12)))",
    "Gt -> GtE", TIE)
_on("pipeline/sim/runs.py", "if run.t.shape == plan.t.shape and np.allclose(run.t, plan.t, rtol=0, atol=1e-12):",
    "1e-12 -> 2e-12", "equivalent: a run's sample times are the plan's to the bit or differ by far more "
                      "(other breaks or sample counts), never by 1e-12 to 2e-12 s")
_on(_BATCH, "l_, h_ = max(t[max(j - 1, 0)], breaks[piece]), min(t[min(j + 1, N - 1)], breaks[piece + 1])", "1 -> 2",
    "equivalent in practice: a wider bracket around the sampled peak, clipped to its piece; the zoom finds the "
    "same maximum, and the sampled peak stays a lower bound")
_on(_BATCH, "    if h_ - l_ <= 0:".strip(), ("LtE -> Lt", "Sub -> Add"),
    "equivalent in result: a zero-length bracket zoomed anyway evaluates |Q| at its one instant, a sample "
    "already in the maximum", whole=True)
_on(_BATCH, "    for _ in range(zooms + 1):", "1 -> 2", FINER)
_on(_BATCH, "        h = x[:, 1] - x[:, 0]", "1 -> 2",
    "equivalent in practice: each zoom keeps twice the neighbourhood of its best instant; the zooms still "
    "converge on the same maximum, to below the refinement's resolution")
_on(_BATCH, "Y0[nd] = _step(cl, Y0[nd], t0s[nd], tq[nd] - t0s[nd], P[nd], 1, rtol, atol, pad_to=pad_to)[0][:, :, -1]",
    "1 -> 2", "equivalent: with two output instants the last one ([:, :, -1]) is still tau = 1, the state wanted")
# (the same line opens DirectOCP, whose mutants of it are killed; the survivors are CollocationOCP's)
_on(_DIRECT, "        self.robot, self.n, self.nx, self.N = robot, n, 2 * n, N", ("2 -> 3", "Mult -> Div"),
    "equivalent (CollocationOCP's copy of the line): its methods never read self.nx (they work per joint, with n)")
_on(_DIRECT, "g = g / ca.repmat(ca.vertcat(ca.DM(self.limits), ca.DM(self.limits), vs, qs), 1, N)", "Div -> Mult",
    "equivalent in practice: the scaling of the collocation's equality constraints; they are met (g = 0) at the "
    "optimum either way, and only IPOPT's violation tolerance is measured differently (T agrees to 2e-8)")
_on(_DIRECT, "return 0 if g == 0 else 1 if g == n else 2", ("0 -> 1", "2 -> 3"),
    "equivalent: the all-bang-bang and the all-holding guesses are the first and last of product order among "
    "themselves, and the mixtures stay after both, so merging those two ranks or renumbering the last changes "
    "no position")
_on(_DIRECT, 'pats = ([("+-" if d > 0 else "-+")] if d != 0 else ["+-", "-+"]) + ["G"]', "Gt -> GtE",
    "equivalent: d is +-1 in that branch (d != 0)")
_on(_DIRECT, "seg = np.minimum((tm * len(p)).astype(int), len(p) - 1)", "Sub -> Add",
    "equivalent: tm < 1, so int(tm len(p)) <= len(p) - 1 already and the clamp never binds")
_on(_DIRECT, 'U[:, i] = [limits[i] * (1.0 if p[j] == "+" else -1.0) for j in seg]', "Mult -> Div",
    "equivalent: limit / (+-1) = limit x (+-1)")
_on(_DIRECT, "k = np.minimum(((np.arange(N) + 0.5) / N * len(coarse.U)).astype(int), len(coarse.U) - 1)", "Sub -> Add",
    "equivalent (the clamp): (k + 0.5) / N < 1, so the index is at most len(coarse.U) - 1 already")
_on(_BB, "        if its < 0:", ("0 -> 1", "Lt -> LtE"),
    "equivalent except when SLSQP returns after 0 iterations (a start already optimal), which none of the "
    "tests' starts is")
_on(_BASE, 'k = np.clip(np.searchsorted(self.starts, flat, side="right") - 1, 0, len(self.pieces) - 1)', "Sub -> Add",
    "equivalent (the upper clip): searchsorted - 1 is at most len(starts) - 1 = len(pieces) - 1")
_on(_BASE, "grid = a + (b - a) * 0.5 * (1 - np.cos(np.pi * np.arange(N + 1) / N))", "Sub -> Add",
    "equivalent (b - a): a plan starts at t = 0, so b + a = b - a")
_on(_CUBIC, "        hi, lo = lo, lo / 2", "2 -> 3", "equivalent in result: a faster shrinking of the bracket; "
                                                    "the bisection converges to the same T within 1e-14")
_on(_CB, '_JIT = {"on": False}  # sweeps switch it on', "False -> True",
    "equivalent in result: compiling the right-hand sides to C (a speed-up, tested against the interpreted one); "
    "without a compiler the interpreted loop runs")
_PLAN = "pipeline/sim/plan.py"
for _frag in ("schedule: Callable[..., np.ndarray] = field(repr=False)", "reference: Any = field(repr=False)",
              "loops: dict = field(default_factory=dict, repr=False, compare=False)"):
    _on(_PLAN, _frag, "False -> True", FIELD)

_SCIPY = "pipeline/sim/scipy_backend.py"
_on(_SCIPY, "atol: float, method: str = \"DOP853\", samples: int = 400", "400 -> 401", PASSED)
_on(_SCIPY, "max_wall_time: float = 300.0) -> Trajectory:", "300.0 -> 600.0", PASSED)
_on(_SCIPY, "if time.monotonic() > deadline:", "Gt -> GtE", CLOCK)
_on(_SCIPY, 'na = int(getattr(controller, "n_aux", 0))', "0 -> 1",
    "equivalent in the package: every controller declares n_aux (OpenLoop, TrackingController, QPController, "
    "SampledController), so the default is never read")

# ---- session 11: the last survivors, each read against the code --------------------------------
_on(_ARCS, "w = span * (b0 - mean) / (2 * b0)", "Mult -> Div",
    "equivalent: b0 is a bang's class, +1 or -1, so 2 * b0 == 2 / b0")
_on(_ARCS, "for i in np.where(np.isfinite(rng[:, 1] - rng[:, 0]))[0]:", "Sub -> Add",
    "equivalent: upper - lower and upper + lower are finite for the same ranges (both bounds finite); "
    "an infinite bound makes both inf or nan")
_on(_ARCS, "span = max(float(rng[i, 1] - rng[i, 0]), 1e-12)", "1e-12 -> 2e-12",
    "equivalent: a floor against division by zero; the schema requires lower < upper, and no range is "
    "narrower than 2e-12 rad")
_on(_PMP, "tj = list(sc.tg[sc.phase_g == j]) + [t for t, jj in sc.probes if jj == j]", "Eq -> NotEq",
    "equivalent except at rounding level: a probe of another phase lies outside this one, and "
    "_phase_backward clamps it to this phase's end or start. The probe of this phase is then missing, "
    "and phi_at reads the nearest later sample instead. When the probe is two grid spacings from the "
    "switch (the usual case), that sample is a grid point on the same side: the same sign. Only when "
    "no grid point lies between probe and switch does it read phi at the switch itself, ~1e-16 of phi's "
    "scale, whose sign is rounding (the same verdicts in test_switch_before_the_first_grid_spacing_..., "
    "made to exercise it)")
_on(_PMP, 'cond = float(sv[0] / sv[-1]) if (m_rows >= nx and sv[-1] > 0) else float("inf")', ("USub removed", "1 -> 2"),
    "equivalent for the second sv[-1] only (the first is killed): sv[-1] > 0 and sv[1] > 0 or sv[-2] > 0 "
    "differ only if the smallest singular value is exactly 0.0 while a larger one is not. An SVD in "
    "floating point of these rows never returns an exact 0 (an exactly rank-deficient case in "
    "test_two_joints_abnormal_multiplier_by_hand gives ~1e-17)")
_on(_PMP, "return -mu, -phi, float(flipped.sum() / max(mask.sum(), 1))", "1 -> 2",
    "equivalent: max(mask.sum(), 1) only avoids a division by zero; the mask keeps at least grid - 4 >= 6 "
    "instants per joint (the window covers +-2 grid spacings per switch)")
_on(_BATCH, "xf, Q = (res[0], res[1]) if t is not None and m > 1 else (res if isinstance(res, ca.DM) else res[0], None)",
    "0 -> 1",
    "equivalent: dead code. This branch runs when the function was built without torques, so with one "
    "output, and a CasADi Function with one output returns that DM itself: res[0] is never reached")
_on(_BATCH, 'j = max(int(np.searchsorted(tt, tq_, side="right")) - 1, 0)', "1 -> 2",
    "equivalent in result: it integrates from the stored sample before the right one, on the same piece, "
    "so it gives the same state to CVODES's tolerance (rtol 1e-12 in the tests; killed by "
    "test_a_peak_inside_the_first_sample_interval_... is the 0 -> 1 sibling)")
_on(_CB, 'return np.array(_integrator(cl.rhs, 1, rtol, atol)(x0=y0, p=np.concatenate([[t0, tq - t0], pk]))["xf"]).ravel(), pk',
    "1 -> 2", GRID2)
_on(_DIG, "elif j == len(tt) - 1:", "Sub -> Add",
    "equivalent in result: the last sample of an interval (t = b) is then integrated in the mapped batch. "
    "That is the same DOP853 step function, taking the same ceil((b - a) / h_max) steps of (b - a) / m from "
    "the same start as the loop that gave ends[k], so it agrees to round-off")
_on(_QP, "if np.any(lam * side[S] < -1e-9 * max(1.0, float(np.abs(lam).max()))):", "USub removed",
    "equivalent in result: the sign tolerance becomes +1e-9 x max |lam| instead of -1e-9 x max |lam|, so only "
    "a set with a multiplier within 1e-9 of its largest, relative, is judged differently. The tests' active "
    "sets have multipliers far from 0, and a wrongly rejected set leaves OSQP's clipped iterate, equal to "
    "the exact one to OSQP's tolerance")
_on(_BB, "g = (x - ca.DM(xf)) / ca.DM(xs)", "Div -> Mult",
    "equivalent in result at the scales the package passes: the same zero set, with each row's tolerance "
    "changed by xs^2. The package passes DirectOCP.state_scale, the travel and speed, O(1) to O(10). "
    "Measured on the free mass: T to 4e-13 at xs = [3, 6] either way. At xs 1000 x the states the mutant "
    "fails where the original succeeds (and at 1e-3 the reverse), scales no caller passes")
_on(_BATCH, "tt = np.zeros((1, k * m)) if t is None else t.reshape(1, -1)", "1 -> 2",
    NEG_RESHAPE + " (the survivor is column 62, reshape(1, -2); the zeros((2, ...)) sibling is killed)")

_ST = "pipeline/optimal/switch_times.py"
REASONS[(_ST, "@dataclass(frozen=True)", "True -> False")] = FROZEN
_on(_ST, "T0 = max(float(t[-1]), 1e-300)", "1e-300 -> 2e-300",
    "equivalent: a floor against a zero total duration, which a structure read off a plan (T > 0) never has")
_on(_ST, "t = np.concatenate([[0.0], np.cumsum(structure.durations)])", "0.0 -> 1.0",
    "equivalent: t[0] is never read (the switches are at t[j], j >= 1, and T is t[-1])")
_on(_ST, "signs[p + 1, self.joints[e]] *= -1", "Mult= -> Div=",
    "equivalent: the signs are +-1, and s / -1 = s * -1")

_PF2 = "pipeline/optimal/phase_flow.py"
_on(_PF2, "if given is not None and not np.all(given[k] > 0):", "0 -> 1",
    "equivalent: a phase with every torque given then goes through _derivs, which takes the same ABA "
    "derivatives for it (its own B.all() branch)")

_AT = "pipeline/optimal/arc_times.py"
_on(_AT, "new: np.ndarray = field(default_factory=lambda: np.zeros(0, int))", "0 -> 1",
    "equivalent in the package: of_modes, the only constructor used, always passes the events' modes")
_on(_AT, "T0 = max(float(t[-1]), 1e-300)", "1e-300 -> 2e-300",
    "equivalent: a floor against a zero total duration, which a structure read off a plan (T > 0) never has")
_on(_AT, "X.append(self.flow.mixed_phase(X[-1], P[p, :n], P[p, n:], d[p], self.steps[p]) if d[p] > 0", "Gt -> GtE",
    "equivalent: a phase of zero length integrated by RK6 has step h = 0 and returns its start state exactly")
_on(_AT, "Phi, s = np.empty((E + 1, nx, nx)), np.empty((E + 1, nx))", "1 -> 2",
    "equivalent: one more slot than phases, never read")
_on(_AT, "m, i, b = int(par.new[e]), int(par.joints[e]), int(pos_of[e]) + 1", "1 -> 2",
    "equivalent: on a state arc q_i and qd_i are constant (qdd_i = 0), so the entry condition holds at every "
    "boundary inside the arc or at its end, and the next boundary (b + 1) is one of them (an arc entered at the "
    "last event runs to T, boundary E + 1)")
_on(_AT, "if time.monotonic() > deadline:", "Gt -> GtE", CLOCK)
_on(_AT, "if key not in memo or (jac and memo[key][1] is None):", "And -> Or",
    "equivalent in result: the memo then recomputes the same rows and Jacobians at every Jacobian request")
_on(_AT, "unit = np.eye(E + 1)[E]", "1 -> 2",
    "equivalent in result: the objective's gradient padded with one zero; scipy's SLSQP ran the covering tests "
    "to the same optima with it")
_JAC_ONLY = "equivalent in result: Jacobians computed where only the rows are used (cost only)"
_on(_AT, 'cons = [{"type": "eq", "fun": lambda z: at(z, False)[0], "jac": lambda z: at(z, True)[1]},', "False -> True",
    _JAC_ONLY)
_on(_AT, '{"type": "ineq", "fun": lambda z: np.r_[at(z, False)[2] - prob.lo, prob.hi - at(z, False)[2], A @ z],',
    "False -> True", _JAC_ONLY)
_on(_AT, "g = prob.evaluate(z, jac=False)[0]", "False -> True", _JAC_ONLY)
_on(_AT, "gt = prob.evaluate(trial, jac=False)[0]", "False -> True", _JAC_ONLY)
_UPPER = ("not killed, and equivalent on every optimum the tests reach: the upper rows (lo <= g <= hi written as two "
          "one-sided sets) are inactive there beyond what the entry conditions fix, so a wrong sign in their function "
          "or Jacobian leaves the SLSQP solution the same; the rows themselves are tested by hand")
_on(_AT, '{"type": "ineq", "fun": lambda z: np.r_[at(z, False)[2] - prob.lo, prob.hi - at(z, False)[2], A @ z],',
    "Sub -> Add", _UPPER)
_on(_AT, '"jac": lambda z: np.vstack([at(z, True)[3], -at(z, True)[3], A])}]', ("True -> False", "USub removed"), _UPPER)
_on(_AT, 'constraints=cons, options={"ftol": max(tol, 1e-15), "maxiter": 300})', ("1e-15 -> 2e-15", "300 -> 301"),
    "equivalent in practice: SLSQP's floor on ftol below refine_tol (1e-13), and one more allowed iteration "
    "than the tests' solves use")
_on(_AT, "max_step: float, x_scale, max_wall_time: float = 30.0) -> ArcRefined:", "30.0 -> 60.0", PASSED)
_on(_AT, 'iters, status, ok = 0, "", False', "False -> True",
    "equivalent: ok is set by the first SLSQP before it is read (a timeout returns before)")
_on(_AT, 'iters, status, ok = 0, "", False', "0 -> 1",
    "equivalent in result: the reported SLSQP iteration count, off by one; no answer or check reads it")
_STAGES = ("equivalent in result: another split of the RK6 steps between the presolve, the coarse solve and the "
           "chord Jacobian of the polish; the polish on the full counts reaches the same optimum to rounding")
_on(_AT, "for div in (16, 4):", ("16 -> 17", "4 -> 5"), _STAGES)
_on(_AT, "prob = ArcProblem(flow, par, x0, xf, limits, vel, pos, x_scale, [max(2, m // div) for m in full])", "2 -> 3",
    _STAGES)
_on(_AT, "chord = ArcProblem(flow, par, x0, xf, limits, vel, pos, x_scale, [max(2, m // 4) for m in full])",
    ("2 -> 3", "4 -> 5"), _STAGES)
_on(_AT, "for _ in range(6):  # minimum-norm Gauss-Newton on the equality conditions (full RK6 steps)", "6 -> 7",
    "equivalent in practice: the polish converges in 1-2 steps on the tests' problems")
_on(_AT, "if float(np.max(np.abs(g))) <= tol:", "LtE -> Lt", TIE)
_on(_AT, "if float(np.max(np.abs(gt))) >= float(np.max(np.abs(g))):", "GtE -> Gt", TIE)
_on(_AT, "structure, dropped = merge_modes(modes, d, 1e-9)", "1e-09 -> 2e-09",
    "equivalent in practice: collapsed phases have length 0 or ~1e-12 T, kept ones > 1e-4 T")
_on(_AT, "success = ok and res < 1e-8 and kkt < 1e-6", ("1e-06 -> 2e-06", "1e-08 -> 2e-08", "Lt -> LtE"),
    "equivalent in practice: a converged refinement's residuals are ~1e-14, a failed one's above 1e-3")

_on(_SL, "split = np.max(np.abs(probe - G - (V2 + A) / 1.7**2 - V1 / 1.7)) <= 1e-9 * max(float(np.max(np.abs(probe))), 1.0)",
    ("LtE -> Lt", "1e-09 -> 2e-09", "1.0 -> 2.0", "Mult -> Div"),
    "equivalent in practice: the split reproduces a rigid-body model's torque to ~1e-14 relative, and misses a "
    "model of another form by orders of magnitude more than 1e-9 (or 1e-9 / |Q|, the Div)")
_on(_AT, "self.ranged = [] if self.pos is None else [int(i) for i in np.where(np.isfinite(self.pos[:, 1] - self.pos[:, 0]))[0]]",
    "Sub -> Add", "equivalent: hi + lo is finite exactly when hi - lo is, i.e. when both limits are finite")
for _frag in ("span = max(float(rng[i, 1] - rng[i, 0]), 1e-12)", "span = max(float(self.pos[i, 1] - self.pos[i, 0]), 1e-12)"):
    _on(_AT, _frag, "1e-12 -> 2e-12", "equivalent: a floor against a zero range, which a validated position limit "
                                      "(lower < upper) never has")
_on(_AT, "target = self.pos[i, 1] if m > 0 else self.pos[i, 0]", "Gt -> GtE",
    "equivalent: a position arc's mode is +3 or -3, never 0")
_on(_AT, "target = self.pos[i, 1] if m > 0 else self.pos[i, 0]", "0 -> 1",
    "equivalent (the first 0, m > 1): a position arc's mode is +3 or -3 (the second 0, the lower limit's column, "
    "is killed by the mirrored schedule of tests/test_arc_times.py)")
_on(_AT, "for b, ph in ((0 if a < 0 else int(pos_of[a]) + 1, None), (par.E + 1 if c >= par.E else int(pos_of[c]) + 1, -1)):",
    ("USub removed", "1 -> 2"), "equivalent (on the -1 marking the arc's end, the last 1 of the line; the "
                                "other 1s are killed): the marker is only compared with None")
