"""Pontryagin's necessary conditions for a bang-bang time-optimal solution.

Problem (free final time, autonomous)::

    min T   s.t.  x' = f(x, u),  |u_i| <= umax_i,  x(0) = x0,  x(T) = xf

with x = [q; qd], u = Q and f the robot model (15.33) in state form (``robot.fn.ode``).
Normal case (lambda0 = 1)::

    H(x, u, lambda) = 1 + lambda^T f(x, u)                         (Hamiltonian)
    lambda'         = -(df/dx)^T lambda                             (costate)
    phi_i(t)        = dH/du_i = lambda^T df/du_i                    (switching function)
    u_i             = -umax_i sign(phi_i)                           (minimum of H; f affine in u)
    H(t)            = 0 on [0, T]                                   (free T, autonomous)

The final costate mu = lambda(T) is unknown (xf is fixed, so there is no transversality condition
on lambda(T)). Along the given state the costate equation is linear, so

    lambda(t) = Phi(t, T) mu,   dPhi/dt(t, T) = -(df/dx)^T(x(t), u(t)) Phi(t, T),  Phi(T, T) = I,

with Phi integrated once, backwards, phase by phase. The conditions

    phi_i(t_s) = (df/du_i)^T(x(t_s)) Phi(t_s, T) mu = 0      for every switch t_s of joint i,
    H(T)       = 1 + f(x(T), u(T-))^T mu = 0

are linear in mu and are solved by least squares (rows scaled to unit length, columns
equilibrated). Within a phase u is constant, so H is constant along the costate flow; at a switch
of joint i it jumps by phi_i(t_s) du_i. For the usual structures (#switches + 1 = 2n) the system
is square: phi_i(t_s) = 0 and H(T) = 0 are then imposed, and H = 0 on the whole interval follows
(its grid check only guards the integration). The discriminating tests are then:
u_i = -umax_i sign(phi_i) everywhere (no missed pulse, no superfluous switch), the system is
well-conditioned (a normal extremal), and, when ``xf`` is given, the schedule reaches the goal
(any bang-bang schedule is an extremal for *some* endpoint; the endpoint is what singles out
this problem). With more switches than 2n - 1 the switch and H conditions are tested too.

If the least-squares matrix is (nearly) singular, there is a nonzero mu with phi_i(t_s) = 0 and
mu^T f(x(T)) = 0: an abnormal multiplier (lambda0 = 0). The check then reports the conditioning,
tests the signs with that multiplier, and says so in the message instead of failing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from pipeline.optimal.compiled import compiled
from pipeline.util.quiet import integrator_options

# ---- thresholds of PMPCheck.ok (documented in verify_bang_bang) ----------------------------------
SWITCH_TOL = 1e-6        # max |phi_i(t_s)| / max_t |phi_i(t)|
HAMILTONIAN_TOL = 1e-6   # max_t |H(t)|  (H is dimensionless: 1 + lambda^T f)
SIGN_TOL = 1.0           # sign_agreement must be >= this (every grid point outside the windows)
FINAL_STATE_TOL = 1e-6   # max |x(T) - xf| (SI units of the state), only when xf is given
COND_LIMIT = 1e10        # condition number of the scaled least-squares matrix


@dataclass(frozen=True)
class PMPCheck:
    """Result of :func:`verify_bang_bang`.

    Attributes
    ----------
    costate_final : (2n,) mu = lambda(T) of the normal multiplier (lambda0 = 1); for a degenerate
        (ill-conditioned) system, the unit-norm abnormal multiplier (lambda0 = 0) instead.
    residual_switch : max over switches of |phi_i(t_s)| / max_t |phi_i(t)| (0 if no switches).
    hamiltonian_max_dev : max over the time grid of |H(t)|; normal case H = 1 + lambda^T f, abnormal
        case lambda^T f / max_t |lambda| |f|. Should be ~integrator tolerance.
    sign_agreement : fraction of (grid time, joint) pairs, outside a window of +-``window`` s around
        that joint's switches, where u_i == -umax_i sign(phi_i). 1.0 for an extremal.
    missed_switches : (joint, t) with 0-based joint index: phi_i changes sign at ~t but the torque
        of joint i does not switch there (a missed short pulse).
    extra_switches : (joint, t): the torque of joint i switches at t but phi_i keeps its sign.
    ok : all of: well-conditioned (normal extremal, unique mu), residual_switch <= SWITCH_TOL,
        hamiltonian_max_dev <= HAMILTONIAN_TOL, sign_agreement >= SIGN_TOL, no missed or extra
        switches, and final_state_error <= FINAL_STATE_TOL when xf was given.
    message : one-line summary.
    condition_number : of the row/column-scaled least-squares matrix (inf if underdetermined).
    final_state_error : max |x(T) - xf| of the replay, or None if xf was not given.
    integrator : CVODES (closed-form models) or RK6 hops (Pinocchio chains).
    window : half-width (s) of the neighbourhoods around switches excluded from the sign test.
    T : final time (s).
    """

    costate_final: np.ndarray
    residual_switch: float
    hamiltonian_max_dev: float
    sign_agreement: float
    missed_switches: list = field(default_factory=list)
    extra_switches: list = field(default_factory=list)
    ok: bool = False
    message: str = ""
    condition_number: float = float("nan")
    final_state_error: float | None = None
    window: float = 0.0
    T: float = 0.0
    integrator: str = "CVODES"  # how the state and the transition matrix were integrated


class _Functions:
    """f, df/dx, df/du of ``robot.fn.ode`` as CasADi Functions (x (2n,), u (n,))."""

    def __init__(self, robot):
        n = robot.nq
        try:
            x, u = ca.SX.sym("x", 2 * n), ca.SX.sym("u", n)
            f = robot.fn.ode(x, u)
        except (RuntimeError, NotImplementedError, TypeError):  # an MX-only model
            x, u = ca.MX.sym("x", 2 * n), ca.MX.sym("u", n)
            f = robot.fn.ode(x, u)
        self.nx, self.nu = 2 * n, n
        self.f = ca.Function("f", [x, u], [f])
        self.A = ca.Function("A", [x, u], [ca.jacobian(f, x)])  # (2n, 2n)
        self.B = ca.Function("B", [x, u], [ca.jacobian(f, u)])  # (2n, n)
        self.cache: dict[tuple, ca.Function] = {}  # the CVODES integrators, by direction, tolerances, outputs


def _functions(robot) -> _Functions:
    """The model's f, A, B and its fixed-grid integrators, built once per model (kept on the
    robot: optimal.compiled)."""
    cache = compiled(robot)
    if not isinstance(cache.pmp, _Functions):
        cache.pmp = _Functions(robot)
    return cache.pmp


def _clean_phases(signs, durations):
    """Drop zero-length phases and merge equal neighbours: (signs (J, n), durations (J,))."""
    signs = np.atleast_2d(np.asarray(signs, float))
    durations = np.asarray(durations, float).ravel()
    if signs.shape[0] != durations.shape[0]:
        raise ValueError(f"structure: {signs.shape[0]} sign rows but {durations.shape[0]} durations")
    if np.any(durations < 0):
        raise ValueError(f"structure: negative phase duration {durations.min():.3g} s")
    keep = durations > 0
    if not np.any(keep):
        raise ValueError("structure: total duration is zero")
    ms, md = [signs[keep][0]], [durations[keep][0]]
    for s, d in zip(signs[keep][1:], durations[keep][1:]):
        if np.array_equal(s, ms[-1]):
            md[-1] += d
        else:
            ms.append(s)
            md.append(d)
    return np.array(ms), np.array(md)


def verify_bang_bang(robot, x0, structure, limits, *, xf=None, rtol: float = 1e-12,
                     grid: int = 2000) -> PMPCheck:
    """Check Pontryagin's necessary conditions for a bang-bang time-optimal schedule.

    Parameters
    ----------
    robot : Robot
        The model; ``robot.fn.ode(x, u)`` gives xdot for x = [q; qd] (2n,), u = Q (n,).
    x0 : (2n,) initial state [q0; qd0] (rad, rad/s or m, m/s).
    structure : pipeline.optimal.bangbang.Structure
        ``signs`` (J, n) torque sign per phase (+-1), ``durations`` (J,) phase lengths (s); the
        switch times should be exact (``bangbang.refine``), not grid estimates.
    limits : (n,) torque limits umax_i > 0 (N m or N).
    xf : (2n,) goal state, optional. If given, the replay (CVODES) must end there
        (``final_state_error``); without it only the extremal conditions are checked, and a
        schedule whose switches are wrong for *this* goal may still pass (it is an extremal for
        the endpoint it reaches).
    rtol : relative tolerance of CVODES for the state and the transition matrix (atol = rtol/10).
    grid : number of uniformly spaced instants on [0, T] for the H, sign and zero-crossing tests.

    Returns
    -------
    PMPCheck
        ``ok`` is True iff: condition number <= COND_LIMIT (1e10) with at least 2n conditions
        (unique normal multiplier), residual_switch <= SWITCH_TOL (1e-6), hamiltonian_max_dev
        <= HAMILTONIAN_TOL (1e-6), sign_agreement >= SIGN_TOL (1.0), no missed or extra
        switches, and final_state_error <= FINAL_STATE_TOL (1e-6) when xf is given.

    Notes
    -----
    The sign test excludes +-window around each switch of the joint concerned, window =
    max(2 T / (grid - 1), 1e-6 T), where a grid point may sit on the wrong side of an exact zero.
    Short pulses between two grid points (a double zero of phi_i) are not resolved.
    """
    from pipeline.optimal.phase_flow import flow_for

    n = robot.nq
    x0, limits = _validated(x0, limits, grid, n)
    sc = _schedule(structure, limits, grid, n)
    fns = _functions(robot)
    atol = rtol * 1e-1
    flow = flow_for(robot)
    if flow is not None:
        xb, Pb, samples = _state_and_transition_flow(flow, sc, x0)
    else:
        xb, Pb, samples = _state_and_transition(fns, sc, x0, rtol, atol)
    final_err = None if xf is None else float(np.max(np.abs(xb[-1] - np.asarray(xf, float).ravel())))
    mu, lam0, cond, normal, m_rows = _multiplier(fns, sc, xb, Pb)
    vals, phi, Hg, Hs = _switching_functions(fns, sc, samples, mu, lam0)
    mu, phi, sign_agreement = _orient(sc, phi, mu, lam0)

    def phi_at(t, j):
        """phi at t on phase j (t one of that phase's sample times, or its end: left limit); its
        uses (|phi| at a switch, the sign change across one) do not depend on mu's orientation."""
        if t == sc.breaks[j + 1]:
            return np.array(fns.B(xb[j + 1], sc.U[j])).T @ (Pb[j + 1] @ mu)
        ts_, ph_ = vals[j][0], vals[j][1]
        return ph_[min(np.searchsorted(ts_, t), len(ts_) - 1)]

    scale = np.max(np.abs(phi), axis=0)
    singular = [i for i in range(n) if scale[i] <= 1e-14 * max(np.max(scale), 1e-300)]
    scale = np.where(scale > 0, scale, 1.0)
    res_sw = max([abs(phi_at(ts, j)[i]) / scale[i] for i, ts, j in sc.switches], default=0.0)
    H_dev = float(np.max(np.abs(Hg))) if lam0 == 1.0 else float(np.max(np.abs(Hg)) / max(np.max(Hs), 1e-300))
    missed, extra = _crossings(sc, phi, phi_at, n)
    found = _Findings(m_rows, normal, cond, singular, float(res_sw), H_dev, sign_agreement, missed, extra, final_err)
    faults = _faults(sc, found)
    message = ("PMP verified: " if not faults else "PMP check FAILED (" + "; ".join(faults) + "): ") + \
        _summary(sc, found, lam0, grid)
    return PMPCheck(costate_final=np.array(mu), residual_switch=float(res_sw), hamiltonian_max_dev=H_dev,
                    sign_agreement=sign_agreement, missed_switches=missed, extra_switches=extra, ok=not faults,
                    message=message, condition_number=cond, final_state_error=final_err, window=sc.window, T=sc.T,
                    integrator="CVODES" if flow is None else "RK6 on Pinocchio's ABA derivatives, one step per test-grid hop")


def _validated(x0, limits, grid: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(x0 (2n,), limits (n,)) as float vectors; ValueError naming the argument if one is malformed."""
    x0 = np.asarray(x0, float).ravel()
    limits = np.asarray(limits, float).ravel()
    if x0.shape != (2 * n,):
        raise ValueError(f"x0: expected shape ({2 * n},), got {x0.shape}")
    if limits.shape != (n,) or np.any(limits <= 0):
        raise ValueError(f"limits: expected {n} positive values, got {limits.tolist()}")
    if grid < 10:
        raise ValueError(f"grid: must be >= 10, got {grid}")
    return x0, limits


@dataclass(frozen=True)
class _Findings:
    """What the check measured, before the thresholds judge it (:func:`_faults`)."""

    m_rows: int                # number of linear conditions on mu
    normal: bool               # well-conditioned: a unique normal multiplier
    cond: float                # condition number of the scaled least-squares matrix
    singular: list             # joints whose phi vanishes identically (0-based)
    res_sw: float              # max |phi_i(t_s)| / max_t |phi_i(t)|
    H_dev: float               # max |H| on the grid
    sign_agreement: float      # share of the grid where u = -umax sign(phi)
    missed: list               # (joint, t): sign changes of phi_i without a switch
    extra: list                # (joint, t): switches without a sign change of phi_i
    final_err: float | None    # max |x(T) - xf|, None if xf was not given


def _summary(sc: "_Schedule", found: _Findings, lam0: float, grid: int) -> str:
    """The measured figures in one line (the message after the verdict)."""
    kind = "normal" if lam0 == 1.0 else "abnormal"
    ends = "goal not checked" if found.final_err is None else f"|x(T)-xf| {found.final_err:.1e}"
    nx = 2 * len(sc.sw_of)
    square = len(sc.switches) + 1 == nx
    return (f"{len(sc.switches)} switch conditions + H(T)=0 for {nx} unknowns (cond {found.cond:.3g}"
            + ("; square: these hold by construction, the sign and goal tests discriminate" if square else "")
            + f"), {kind} "
            f"multiplier; max|phi(t_s)|/scale {found.res_sw:.1e}, max|H| {found.H_dev:.1e} on {grid} points, "
            f"signs agree {100 * found.sign_agreement:.2f}% outside +-{sc.window:.2g} s of switches, "
            f"{len(found.missed)} missed / {len(found.extra)} extra switches, {ends}")


@dataclass(frozen=True)
class _Schedule:
    """The bang-bang schedule on its test grid: phases, switches and probe instants."""

    signs: np.ndarray        # (J, n)
    durations: np.ndarray    # (J,)
    breaks: np.ndarray       # (J + 1,)
    U: np.ndarray            # (J, n) torque on each phase
    T: float
    window: float            # half-width excluded around each switch in the sign test
    tg: np.ndarray           # (grid,) test instants
    phase_g: np.ndarray      # (grid,) phase of each test instant
    switches: list           # (joint, t, phase ending at t)
    sw_of: list              # per joint, its switch times
    probes: list             # (t, phase): both sides of every switch, for the extra-switch test

    @property
    def J(self) -> int:
        return len(self.durations)


def _schedule(structure, limits, grid: int, n: int) -> _Schedule:
    signs, durations = _clean_phases(structure.signs, structure.durations)
    if signs.shape[1] != n:
        raise ValueError(f"structure.signs: expected {n} columns, got {signs.shape[1]}")
    breaks = np.concatenate([[0.0], np.cumsum(durations)])
    T, J = float(breaks[-1]), len(durations)
    window = max(2.0 * T / (grid - 1), 1e-6 * T)
    tg = np.linspace(0.0, T, grid)
    phase_g = np.minimum(np.maximum(np.searchsorted(breaks, tg, side="right") - 1, 0), J - 1)
    switches = [(int(i), float(breaks[j + 1]), j) for j in range(J - 1) for i in np.nonzero(signs[j + 1] != signs[j])[0]]
    sw_of = [[ts for ii, ts, _ in switches if ii == i] for i in range(n)]
    probes = []
    for i, ts, j in switches:
        d = _probe_offset(ts, sw_of[i], T, window)
        probes += [(ts - d, j), (ts + d, j + 1)]
    return _Schedule(signs, durations, breaks, signs * limits[None, :], T, window, tg, phase_g, switches, sw_of, probes)


def _probe_offset(ts: float, others: list, T: float, window: float) -> float:
    near = [abs(ts - o) for o in others if o != ts] + [ts, T - ts]
    return min(window, 0.25 * min(near))


def _state_and_transition(fns, sc: _Schedule, x0, rtol, atol):
    """State forward, restarting at each switch (x' = f(x, u_j) on [t_j, t_{j+1}]), then the state
    and the transition matrix together BACKWARDS from each phase end (x' = f, Phi' = -A^T Phi,
    Phi(T, T) = I; Phi is continuous at the switches, as lambda is), sampled on the test grid.
    CVODES in normalised time, one CasADi integrator per phase."""
    xb = [x0.copy()]
    for j in range(sc.J):
        xb.append(_phase_end(fns, xb[-1], sc.U[j], sc.durations[j], rtol, atol))
    P = np.eye(2 * fns.nu)
    Pb: list[np.ndarray] = [P] * (sc.J + 1)  # Phi(t_j, T) at every phase start; each set below
    samples = {}  # phase -> (times, X (nx, m), Phi (m, nx, nx))
    for j in reversed(range(sc.J)):
        tj = np.array(sorted(list(sc.tg[sc.phase_g == j]) + [t for t, jj in sc.probes if jj == j], reverse=True))
        Xj, Phij, P = _phase_backward(fns, sc, j, xb[j + 1], P, tj, rtol, atol)
        Pb[j] = P
        samples[j] = (tj, Xj, Phij)
    return xb, Pb, samples


def _state_and_transition_flow(flow, sc: _Schedule, x0):
    """The same (xb, Pb, samples) as :func:`_state_and_transition` for a Pinocchio chain, from
    one RK6 step (Pinocchio's analytical ABA derivatives, optimal.phase_flow) per hop between
    consecutive test instants: a hop is at most T / (grid - 1) long, so a step's error is
    ~(hop / time scale)^7, 1e-14 for a UR5 at 1000 instants. Forward transition matrices
    F_k = dx(t_k)/dx(t_j) are chained along each phase; then, backwards over the phases,
    Phi(t_j, T) = F_end^T Phi(t_{j+1}, T) and Phi(t_k, T) = F_k^-T Phi(t_j, T)
    (lambda(t) = Phi(t, T) mu). No CVODES integrator is built (for 6 joints, each cost ~0.4 s)."""
    nx = 2 * flow.n
    xb = [np.asarray(x0, float).copy()]
    fwd = []  # per phase: (times ascending, X (m, nx), F (m, nx, nx), F_end)
    for j in range(sc.J):
        a, b = float(sc.breaks[j]), float(sc.breaks[j + 1])
        tj = [min(max(t, a), b) for t in sorted([float(t) for t in sc.tg[sc.phase_g == j]]
                                                + [t for t, jj in sc.probes if jj == j])]
        x, F, t = xb[-1], np.eye(nx), a
        Xs, Fs = [], []
        for tk in tj + [b]:
            if tk > t:
                x, P, _ = flow.phase_sensitivity(x, sc.U[j], tk - t, 1)
                F, t = P @ F, tk
            Xs.append(x)
            Fs.append(F)
        xb.append(x)
        fwd.append((np.array(tj), np.array(Xs[:-1]), np.array(Fs[:-1]), Fs[-1]))
    Pb: list[np.ndarray] = [np.eye(nx)] * (sc.J + 1)  # Phi(t_j, T) at every phase start; each set below
    samples = {}
    for j in reversed(range(sc.J)):
        ts, Xj, Fj, Fend = fwd[j]
        Pb[j] = Fend.T @ Pb[j + 1]
        order = np.argsort(-ts, kind="stable")  # descending, as the CVODES path returns them
        Phij = np.array([np.linalg.solve(Fj[k].T, Pb[j]) for k in order]) if len(ts) else np.zeros((0, nx, nx))
        samples[j] = (ts[order], Xj[order].T if len(ts) else np.zeros((nx, 0)), Phij)
    return xb, Pb, samples


def _multiplier(fns, sc: _Schedule, xb, Pb):
    """mu = lambda(T) from the linear conditions phi_i(t_s) = 0 and H(T) = 0 (least squares,
    equilibrated); an abnormal candidate (lambda0 = 0) when they are ill-conditioned.
    Returns (mu, lambda0, condition number, normal?, number of conditions)."""
    nx = 2 * fns.nu
    rows, rhs_ = [], []
    for i, ts, j in sc.switches:
        B = np.array(fns.B(xb[j + 1], sc.U[j]))        # left limit; df/du depends on x only
        rows.append(B[:, i] @ Pb[j + 1])               # phi_i(t_s) = B_i^T Phi(t_s, T) mu = 0
        rhs_.append(0.0)
    rows.append(np.array(fns.f(xb[-1], sc.U[-1])).ravel())   # H(T) = 1 + f(x(T), u(T-))^T mu = 0
    rhs_.append(-1.0)
    A, b = np.array(rows), np.array(rhs_)
    rn = np.linalg.norm(A, axis=1)
    rn[rn == 0] = 1.0
    A, b = A / rn[:, None], b / rn
    cn = np.linalg.norm(A, axis=0)
    cn[cn == 0] = 1.0
    As = A / cn[None, :]
    sv = np.linalg.svd(As, compute_uv=False)
    m_rows = As.shape[0]
    cond = float(sv[0] / sv[-1]) if (m_rows >= nx and sv[-1] > 0) else float("inf")
    y, *_ = np.linalg.lstsq(As, b, rcond=None)
    mu = y / cn
    normal = bool(np.isfinite(cond) and cond <= COND_LIMIT)
    lam0 = 1.0
    if not normal and m_rows >= nx:
        # abnormal candidate: As v ~ 0  ->  phi_i(t_s) = 0 and mu^T f(x(T)) = 0 with lambda0 = 0
        v = np.linalg.svd(As)[2][-1] / cn
        mu, lam0 = v / np.linalg.norm(v), 0.0
    return mu, lam0, cond, normal, m_rows


def _switching_functions(fns, sc: _Schedule, samples, mu, lam0):
    """phi and H on the grid (and at the probes), vectorised over each phase's samples:
    (per phase (times, phi, H, |lam||f|), phi (grid, n), H (grid,), |lam||f| (grid,))."""
    nx, n, grid = 2 * fns.nu, fns.nu, len(sc.tg)
    vals = {}
    phi, Hg, Hs = np.zeros((grid, n)), np.zeros(grid), np.zeros(grid)
    for j, (tj, Xj, Phij) in samples.items():
        if len(tj) == 0:
            continue
        lam = Phij @ mu                                            # (m, nx)
        Uj = np.repeat(sc.U[j][:, None], len(tj), axis=1)
        Fm = np.array(fns.f.map(len(tj))(Xj, Uj)).T                # (m, nx)
        Bm = np.array(fns.B.map(len(tj))(Xj, Uj))
        Bm = Bm.reshape(nx, n, len(tj), order="F").transpose(2, 0, 1)   # blocks [B_0 | B_1 ...] -> (m, nx, n)
        ph = np.einsum("mxn,mx->mn", Bm, lam)
        H = lam0 + np.einsum("mx,mx->m", lam, Fm)
        Hn = np.linalg.norm(lam, axis=1) * np.linalg.norm(Fm, axis=1)
        order = np.argsort(tj, kind="stable")
        vals[j] = (tj[order], ph[order], H[order], Hn[order])
        on = np.nonzero(sc.phase_g == j)[0]
        k = np.searchsorted(vals[j][0], sc.tg[on])                 # grid points are among tj
        phi[on], Hg[on], Hs[on] = vals[j][1][k], vals[j][2][k], vals[j][3][k]
    return vals, phi, Hg, Hs


def _orient(sc: _Schedule, phi, mu, lam0):
    """(mu, phi, share of the grid where u = -umax sign(phi)) outside the switch windows; the
    abnormal multiplier may flip sign: the orientation the signs prefer is taken."""
    mask = np.ones(phi.shape, bool)
    for i, ts, _ in sc.switches:
        mask[np.abs(sc.tg - ts) <= sc.window, i] = False
    ug = sc.U[sc.phase_g]
    agree = (np.sign(ug) == -np.sign(phi)) & mask
    share = float(agree.sum() / max(mask.sum(), 1))
    if lam0 == 0.0:
        flipped = (np.sign(ug) == np.sign(phi)) & mask
        if flipped.sum() > agree.sum():
            return -mu, -phi, float(flipped.sum() / max(mask.sum(), 1))
    return mu, phi, share


def _crossings(sc: _Schedule, phi, phi_at, n: int):
    """Zero crossings of phi_i without a torque switch of joint i (missed), and switches of
    joint i without a sign change of phi_i (extra)."""
    missed = []
    for i in range(n):
        s = np.sign(phi[:, i])
        for k in np.nonzero(s[:-1] * s[1:] < 0)[0]:
            tc = sc.tg[k] + (sc.tg[k + 1] - sc.tg[k]) * phi[k, i] / (phi[k, i] - phi[k + 1, i])
            if not any(abs(tc - ts) <= sc.window for ts in sc.sw_of[i]):
                missed.append((i, float(tc)))
    extra = []
    for i, ts, j in sc.switches:
        d = _probe_offset(ts, sc.sw_of[i], sc.T, sc.window)
        if np.sign(phi_at(ts - d, j)[i]) * np.sign(phi_at(ts + d, j + 1)[i]) >= 0:
            extra.append((i, ts))
    return missed, extra


def _faults(sc: _Schedule, found: _Findings) -> list[str]:
    """Every necessary condition that does not hold, in words (empty: verified)."""
    nx = 2 * len(sc.sw_of)
    m_rows, normal, cond, singular = found.m_rows, found.normal, found.cond, found.singular
    res_sw, H_dev, sign_agreement = found.res_sw, found.H_dev, found.sign_agreement
    missed, extra, final_err = found.missed, found.extra, found.final_err
    faults = []
    if m_rows < nx:
        faults.append(f"only {m_rows} conditions for {nx} costate unknowns: mu not unique, "
                      "checked the minimum-norm member only (inconclusive)")
    elif not normal:
        faults.append(f"least squares ill-conditioned (cond {cond:.2e}): a nonzero abnormal multiplier "
                      "(lambda0 = 0) fits the switch and H(T) conditions; signs checked with it")
    if singular:
        faults.append("phi vanishes identically for joint(s) " + ", ".join(str(i + 1) for i in singular)
                      + " (singular arc?)")
    if res_sw > SWITCH_TOL:
        faults.append(f"phi(t_s) residual {res_sw:.2e} > {SWITCH_TOL:g}")
    if H_dev > HAMILTONIAN_TOL:
        faults.append(f"max |H| {H_dev:.2e} > {HAMILTONIAN_TOL:g}")
    if sign_agreement < SIGN_TOL:
        faults.append(f"u = -umax sign(phi) on only {100 * sign_agreement:.2f}% of the grid")
    if missed:
        faults.append("missed switches " + ", ".join(f"joint {i + 1} at ~{t:.6g} s" for i, t in missed))
    if extra:
        faults.append("switches without a sign change of phi " +
                      ", ".join(f"joint {i + 1} at {t:.6g} s" for i, t in extra))
    if final_err is not None and final_err > FINAL_STATE_TOL:
        faults.append(f"final state misses the goal by {final_err:.2e} > {FINAL_STATE_TOL:g}")
    return faults


def _integrator(fns, backward: bool, m_grid, rtol, atol, with_phi: bool):
    """CVODES on tau in [0, 1]: t = t_a + s h tau (s = -1 backwards); p = [h, u]."""
    nx, nu = fns.nx, fns.nu
    x = ca.SX.sym("x", nx)
    Phi = ca.SX.sym("Phi", nx, nx)  # a symbol of the integrated state only when with_phi
    p = ca.SX.sym("p", 1 + nu)
    h, u = p[0], p[1:]
    sgn = -1.0 if backward else 1.0
    dx = sgn * h * fns.f(x, u)
    y, dy = x, dx
    if with_phi:
        dPhi = sgn * h * (-ca.mtimes(fns.A(x, u).T, Phi))
        y, dy = ca.vertcat(x, ca.vec(Phi)), ca.vertcat(dx, ca.vec(dPhi))
    opts = integrator_options(abstol=atol, reltol=rtol, linear_multistep_method="adams",
                              nonlinear_solver_iteration="functional", max_num_steps=100000)
    return ca.integrator("pmp", "cvodes", {"x": y, "p": p, "ode": dy}, 0.0, list(m_grid), opts)


def _forward(fns, rtol, atol):
    key = ("forward", rtol, atol)
    if key not in fns.cache:  # one fixed-grid integrator serves every phase (h, u are parameters)
        fns.cache[key] = _integrator(fns, False, [1.0], rtol, atol, False)
    return fns.cache[key]


def _phase_end(fns, x, u, h, rtol, atol):
    I = _forward(fns, rtol, atol)
    return np.array(I(x0=x, p=np.concatenate([[h], u]))["xf"]).ravel()


CHUNK = 20  # grid instants per call of the chunk integrator


def _backward(fns, rtol, atol, m: int = 1):
    """Backward x + Phi integrator over tau in [0, 1] with m equally spaced outputs (h, u are
    parameters), built once per model and m (~0.4 s for 6 joints)."""
    key = ("backward", rtol, atol, m)
    if key not in fns.cache:
        fns.cache[key] = _integrator(fns, True, list(np.arange(1, m + 1) / m), rtol, atol, True)
    return fns.cache[key]


def _phase_backward(fns, sc: _Schedule, j: int, x_end, P_end, times_desc, rtol, atol):
    """x and Phi at ``times_desc`` (descending, inside phase j) and Phi at the phase start, from
    the state ``x_end`` and transition matrix ``P_end`` at the phase end.

    Two cached integrators serve every phase (one CVODES integrator per phase with its own output
    grid cost ~0.4 s to build for 6 joints, and a restart per instant ~6 ms): runs of CHUNK
    instants spaced by the test grid's ``dt`` take one call of the chunk integrator, any other
    instant (a probe, the first grid point, the phase start) one call of the single-output one."""
    nx = fns.nx
    u, t_end, h = sc.U[j], sc.breaks[j + 1], sc.durations[j]
    dt = float(sc.tg[1] - sc.tg[0]) if len(sc.tg) > 1 else 0.0
    one, chunk = _backward(fns, rtol, atol), _backward(fns, rtol, atol, CHUNK)
    y, t = np.concatenate([x_end, P_end.ravel(order="F")]), float(t_end)
    t_start = t_end - h
    times = [min(max(float(tq), t_start), t) for tq in times_desc]
    out: list[np.ndarray] = []
    i = 0
    while i < len(times):
        tq = times[i]
        if t - tq > 0.0:
            y = np.array(one(x0=y, p=np.concatenate([[t - tq], u]))["xf"]).ravel()
            t = tq
        out.append(y)
        i += 1
        nxt = times[i:i + CHUNK]
        if dt > 0 and len(nxt) == CHUNK and all(abs((t - v) - (k + 1) * dt) <= 1e-9 * dt for k, v in enumerate(nxt)):
            Y = np.array(chunk(x0=y, p=np.concatenate([[CHUNK * dt], u]))["xf"])
            out += [Y[:, k] for k in range(CHUNK)]
            y, t = Y[:, -1], nxt[-1]
            i += CHUNK
    if t - t_start > 0.0:
        y = np.array(one(x0=y, p=np.concatenate([[t - t_start], u]))["xf"]).ravel()
    Y = np.array(out).T if out else np.zeros((nx + nx * nx, 0))
    Xs = Y[:nx]
    Phis = Y[nx:].T.reshape(len(times_desc), nx, nx).transpose(0, 2, 1)   # column-major blocks
    P_start = y[nx:].reshape(nx, nx, order="F")
    return Xs, Phis, P_start
