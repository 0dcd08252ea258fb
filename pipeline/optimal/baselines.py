"""Baselines beside the free-path time optimum: path-constrained (TOPP-RA) and kinematic (ruckig).

Three ways to move rest to rest from q0 to qf under |Q_i| <= Qmax_i, slowest last in theory:

* the free-path optimum T* (stage ``optimal``): path and timing both free, bang-bang torques;
* ``toppra_straight``: the straight joint-space line q(s) = q0 + s (qf - q0), s in [0, 1], timed
  optimally by TOPP-RA under the true torque limits (toppra ``JointTorqueConstraint``);
* ``toppra_along``: the geometric path of the optimum itself, parameterised by the plan's time,
  re-timed by TOPP-RA. The plan's own timing (s = t) is admissible, so TOPP-RA must return
  T ~= T* -- the sanity check that the two solvers agree;
* ``ruckig_kinematic``: the synchronized jerk-limited time-optimal motion under per-joint
  velocity/acceleration/jerk limits derived from the torque limits (rule in
  :func:`kinematic_limits`). Those limits ignore coupling and velocity terms, so the result may
  violate the torque limits; it is checked, never assumed.

Every baseline is returned as a :class:`Baseline` whose ``traj`` carries the torques of the TRUE
inverse dynamics, Q = D(q) qdd + H(q, qd) + G(q) (15.33), on a dense sampling, and whose
``feasible`` / ``peak_ratio`` come from those torques. Failure is data: a solver that fails gives
``status='failed'`` with a message, never None and never an exception (bad arguments, such as an
unknown baseline name, still raise ValueError).

TOPP-RA along a path p(s): with x = sd^2 and u = sdd, the torque is affine in (u, x),

    Q(s) = D p' u + (D p'' + p'^T C p') x + G = a(s) u + b(s) x + c(s)

and TOPP-RA maximises x stage by stage over a grid s_0 < ... < s_N under controllability.
We use the *interpolation* discretisation (the constraint holds at both ends of every interval
with the interval's constant u), so the re-timed motion -- constant sdd on each interval, which
is exactly what toppra's grid solution means -- meets the limits at every grid point from both
sides; only the interior of an interval can exceed them, by O(ds^2).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Literal, Sequence

import numpy as np

from pipeline.sim.trajectory import Trajectory

FEAS_TOL = 1e-6  # feasible  <=>  max_i,t |Q_i| / Qmax_i <= 1 + FEAS_TOL
BASELINE_NAMES = ("toppra", "ruckig")


@dataclass(frozen=True)
class Baseline:
    """One baseline motion and its torque check on the true dynamics.

    Attributes
    ----------
    name : str                 'toppra_straight', 'toppra_along_optimum', 'ruckig_kinematic'
    T : float                  s, duration (nan if failed)
    status : 'ok' | 'failed'
    message : str              why it failed, or a short verdict
    wall_time : float          s, computing the timing law (path set-up + solver), without the
                               dense torque check
    traj : Trajectory | None   samples (N,) / (N, n) with Q from robot.inverse_dynamics; None if failed
    feasible : bool            peak_ratio <= 1 + FEAS_TOL
    peak_ratio : float         max over joints and samples of |Q_i| / Qmax_i (nan if failed)
    notes : dict               JSON-able method details (grid, derived limits, ...)
    """

    name: str
    T: float
    status: Literal["ok", "failed"]
    message: str = ""
    wall_time: float = 0.0
    traj: Trajectory | None = field(default=None, repr=False)
    feasible: bool = False
    peak_ratio: float = float("nan")
    notes: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def summary(self, T_star: float | None = None) -> dict:
        """JSON-able figures for summary.json."""
        out = {"status": self.status, "T": self.T,
               "feasible": self.feasible, "peak_ratio": self.peak_ratio, "message": self.message,
               **self.notes}
        if T_star:
            out["ratio_to_T_star"] = self.T / T_star
        return out


def _failed(name, message, tic, notes=None) -> Baseline:
    return Baseline(name, float("nan"), "failed", message, time.perf_counter() - tic, None, False,
                    float("nan"), dict(notes or {}))


def _true_torques(robot, q, qd, qdd) -> np.ndarray:
    """Q = D(q) qdd + H(q, qd) + G(q)  (15.33) at every sample, shape (N, n)."""
    N = len(q)
    return np.array(robot.mapped("id", N)(q.T, qd.T, qdd.T)).T.reshape(N, robot.nq)


@dataclass(frozen=True)
class Motion:
    """A baseline's motion before its torque check: duration ``T`` (s), samples at ``t`` (N,)
    of ``q``, ``qd``, ``qdd`` (N, n), the instants ``breaks`` where qdd may jump, ``dense(t,
    piece) -> (q, qd, qdd)`` the exact motion between samples (or None), and its ``label``."""

    T: float
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    breaks: np.ndarray
    dense: Callable | None
    label: str


def _finish(robot, name: str, limits, motion: Motion, wall: float, notes: dict) -> Baseline:
    """Attach the true-dynamics torques, the end-effector path and the feasibility verdict."""
    limits = np.asarray(limits, float)
    q = motion.q
    Q = _true_torques(robot, q, motion.qd, motion.qdd)
    ee = np.array(robot.mapped("ee", len(q))(q.T)).T if robot.has_ee else None
    traj = Trajectory(motion.t, q, motion.qd, motion.qdd, Q, np.asarray(motion.breaks, float), motion.dense,
                      motion.label, ee)
    per_joint = np.max(np.abs(Q) / limits[None, :], axis=0)
    ratio, i = float(np.max(per_joint)), int(np.argmax(per_joint))
    feasible = bool(ratio <= 1 + FEAS_TOL)
    msg = (f"within the torque limits (peak {ratio:.6f} Qmax)" if feasible else
           f"exceeds the torque limit of joint {i + 1} ({robot.joint_names[i]}): "
           f"peak |Q|/Qmax = {ratio:.6f}")
    return Baseline(name, float(motion.T), "ok", msg, wall, traj, feasible, ratio, notes)


# ---- geometric paths for toppra (the AbstractGeometricPath interface: __call__(s, order)) -------
class GeometricPath:
    """Duck-typed toppra geometric path (toppra.interpolator.AbstractGeometricPath's interface),
    so that importing this module does not import toppra (which imports matplotlib.pyplot)."""

    def position(self, s):
        return self(s, 0)

    eval = position  # noqa: A003 - the name toppra's JointTorqueConstraint calls (path.eval)

    def evald(self, s):
        return self(s, 1)

    def evaldd(self, s):
        return self(s, 2)


class _StraightPath(GeometricPath):
    """q(s) = q0 + s (qf - q0), s in [0, 1]: q' = qf - q0, q'' = 0 (exact, no spline)."""

    def __init__(self, q0, qf):
        self.q0, self.dq = np.asarray(q0, float), np.asarray(qf, float) - np.asarray(q0, float)

    @property
    def dof(self) -> int:
        return self.q0.size

    @property
    def path_interval(self):
        return np.array([0.0, 1.0])

    def __call__(self, s, order=0):
        s = np.asarray(s, float)
        one = np.ones_like(s)[..., None]
        if order == 0:
            return self.q0 + s[..., None] * self.dq
        if order == 1:
            return one * self.dq
        if order in (2, 3):
            return one * 0 * self.dq
        raise ValueError(f"order {order} not supported")


class _PiecewiseHermitePath(GeometricPath):
    """The path of a sampled Trajectory with its time as path parameter s = t.

    On every smooth piece (between two breaks) a quintic Hermite interpolant matches the samples'
    q, qd and qdd (scipy BPoly.from_derivatives), so p' = qd and p'' = qdd at the samples, and
    the jump of qdd at a switch instant is kept instead of smeared. At a break the piece to the
    right is used. The speed |p'| vanishes at the ends (rest to rest) and wherever the motion
    stops, which is harmless: s = t keeps the parameterisation regular.
    """

    def __init__(self, traj: Trajectory):
        from scipy.interpolate import BPoly

        t = np.asarray(traj.t, float)
        cut = np.flatnonzero(np.diff(t) <= 0) + 1  # duplicated instants start a new piece
        self.pieces: list = []
        starts = []
        for idx in np.split(np.arange(len(t)), cut):
            if len(idx) < 2:
                continue
            yi = np.stack([traj.q[idx], traj.qd[idx], traj.qdd[idx]], axis=1)  # (m, 3, n)
            self.pieces.append([BPoly.from_derivatives(t[idx], yi[:, :, j]) for j in range(traj.n)])
            starts.append(t[idx[0]])
        self.starts = np.array(starts)
        self._interval = np.array([t[0], t[-1]])
        self._n = traj.n

    @property
    def dof(self) -> int:
        return self._n

    @property
    def path_interval(self):
        return self._interval

    def __call__(self, s, order=0):
        s = np.asarray(s, float)
        flat = np.clip(np.atleast_1d(s).ravel(), *self._interval)
        k = np.clip(np.searchsorted(self.starts, flat, side="right") - 1, 0, len(self.pieces) - 1)
        out = np.empty((flat.size, self._n))
        for p in np.unique(k):
            m = k == p
            for j, bp in enumerate(self.pieces[p]):
                out[m, j] = bp(flat[m], nu=order)
        return out[0] if s.ndim == 0 else out.reshape(s.shape + (self._n,))


# ---- TOPP-RA ---------------------------------------------------------------------------------------
def _import_toppra():
    """toppra imports matplotlib.pyplot at import time: do it before any clock starts."""
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    return algo, constraint


def toppra_parametrize(robot, path, limits, grid, velocity_limits=None, sd_ends: tuple[float, float] = (0.0, 0.0)):
    """TOPP-RA (seidel, interpolation discretisation) of ``path`` on ``grid`` within the torque
    limits and, if given, |qd_i| <= velocity_limits_i: (sd, u, tk) with sd the path velocity at
    the grid points, u the constant sdd on each interval and tk the instants of the grid points;
    or a string saying why not. ``sd_ends``: the path velocity at its two ends (0: at rest; a
    path parametrised by a motion's own time starts and ends at its velocities with sd = 1)."""
    algo, constraint = _import_toppra()

    limits = np.asarray(limits, float)
    n = robot.nq

    # JointTorqueConstraint calls inv_dyn(q, qd, qdd) -> (n,); tau_lim is (n, 2) = [lower, upper]
    def inv_dyn(q, qd, qdd):
        return robot.inverse_dynamics(q, qd, qdd)

    cons = constraint.JointTorqueConstraint(
        inv_dyn, np.column_stack([-limits, limits]), np.zeros(n),
        discretization_scheme=constraint.DiscretizationType.Interpolation)
    constraints = [cons]
    if velocity_limits is not None:  # |qd_i| <= v_i: toppra's own joint-velocity constraint
        v = np.asarray(velocity_limits, float)
        constraints.append(constraint.JointVelocityConstraint(np.column_stack([-v, v])))
    try:
        instance = algo.TOPPRA(constraints, path, gridpoints=grid, solver_wrapper="seidel")
        _, sd, _ = instance.compute_parameterization(float(sd_ends[0]), float(sd_ends[1]))
    except Exception as exc:  # toppra raises assorted errors on bad/uncontrollable instances
        return f"toppra raised {type(exc).__name__}: {exc}"
    code = instance.problem_data.return_code
    if sd is None or code != algo.ParameterizationReturnCode.Ok or not np.all(np.isfinite(sd)):
        return f"toppra: {code.value} (torque limits {limits.tolist()})"
    # The grid solution means: x = sd^2 linear in s on each interval, i.e. constant
    # sdd u_i = (x_{i+1} - x_i) / (2 ds_i), and dt_i = 2 ds_i / (sd_i + sd_{i+1}) exactly.
    s = np.asarray(grid, float)
    x = np.maximum(sd, 0.0) ** 2
    ds = np.diff(s)
    u = (x[1:] - x[:-1]) / (2 * ds)
    vsum = sd[:-1] + sd[1:]
    if np.any(vsum <= 0):
        k = int(np.flatnonzero(vsum <= 0)[0])
        return f"toppra: path velocity zero on the whole interval {k} (the motion stalls)"
    return np.maximum(sd, 0.0), u, np.concatenate([[0.0], np.cumsum(2 * ds / vsum)])


@dataclass(frozen=True)
class _Run:
    """Who a TOPP-RA baseline is: its ``name``, the trajectory ``label``, the method ``notes``, and
    ``tic`` (time.perf_counter) when its set-up started."""

    name: str
    label: str
    notes: dict
    tic: float


def _toppra(robot, path, limits, grid, run: _Run, velocity_limits=None, samples_per_interval: int = 4) -> Baseline:
    """TOPP-RA of ``path`` on ``grid`` (toppra_parametrize), its motion sampled at
    ``samples_per_interval`` points of every interval, both ends included, then checked (_finish)."""
    name, label, notes, tic = run.name, run.label, run.notes, run.tic
    limits = np.asarray(limits, float)
    if velocity_limits is not None:
        notes = {**notes, "velocity_limits": np.asarray(velocity_limits, float).tolist()}
    out = toppra_parametrize(robot, path, limits, grid, velocity_limits)
    if isinstance(out, str):
        return _failed(name, out, tic, notes)
    sd, u, tk = out
    s = np.asarray(grid, float)
    dt = np.diff(tk)
    wall = time.perf_counter() - tic

    def state(k, tau):
        tau = np.atleast_1d(tau)
        sdot = sd[k] + u[k] * tau
        sk = np.clip(s[k] + sd[k] * tau + 0.5 * u[k] * tau**2, s[k], s[k + 1])
        p0, p1, p2 = path(sk, 0), path(sk, 1), path(sk, 2)
        return p0, p1 * sdot[:, None], p2 * sdot[:, None] ** 2 + p1 * u[k]

    def dense(t, piece):
        q, qd, qdd = state(piece, t - tk[piece])
        return q[0], qd[0], qdd[0]

    # both ends of every interval: at a grid instant qdd jumps with u, so it appears twice
    m = max(3, int(samples_per_interval))
    frac = np.linspace(0.0, 1.0, m)
    ks = np.repeat(np.arange(len(dt)), m)
    taus = np.tile(frac, len(dt)) * dt[ks]
    sdot = sd[ks] + u[ks] * taus
    ss = np.clip(s[ks] + sd[ks] * taus + 0.5 * u[ks] * taus**2, s[ks], s[ks + 1])
    p1 = path(ss, 1)
    q, qd, qdd = path(ss, 0), p1 * sdot[:, None], path(ss, 2) * sdot[:, None] ** 2 + p1 * u[ks][:, None]
    notes = {**notes, "gridpoints": int(len(s)), "discretization": "interpolation",
             "solver_wrapper": "seidel", "samples_per_interval": m}
    return _finish(robot, name, limits, Motion(tk[-1], tk[ks] + taus, q, qd, qdd, tk, dense, label), wall, notes)


def toppra_straight(robot, q0, qf, limits, gridpoints: int = 200, velocity_limits=None) -> Baseline:
    """TOPP-RA along the straight joint-space line q0 -> qf, rest to rest.

    Parameters
    ----------
    robot : Robot
    q0, qf : (n,) start and goal positions (rad / m)
    limits : (n,) torque limits Qmax (N m / N), |Q_i| <= Qmax_i
    gridpoints : number of TOPP-RA grid points, uniform in s in [0, 1]

    Returns
    -------
    Baseline named 'toppra_straight'. For a 1-DOF robot the straight path is the only path, so
    T equals the free-path optimum T* up to the grid discretisation.
    """
    _import_toppra()
    tic = time.perf_counter()
    name = "toppra_straight"
    q0, qf = np.asarray(q0, float), np.asarray(qf, float)
    if np.allclose(q0, qf):
        return _failed(name, "start and goal coincide: the straight path has zero length", tic)
    grid = np.linspace(0.0, 1.0, int(gridpoints))
    run = _Run(name, "TOPP-RA, straight joint path", {"path": "straight joint-space line, s in [0, 1]"}, tic)
    return _toppra(robot, _StraightPath(q0, qf), limits, grid, run, velocity_limits=velocity_limits)


def toppra_along(robot, plan: Trajectory, limits, gridpoints: int = 200, velocity_limits=None) -> Baseline:
    """TOPP-RA along the geometric path of the free-path optimum ``plan``.

    The path is the plan's q(t) with the plan's time as path parameter (quintic Hermite on each
    smooth piece, see :class:`_PiecewiseHermitePath`). The grid is clustered towards both ends,
    s_k = T (1 - cos(pi k / N)) / 2: there p'(s) -> 0 and the path velocity jumps from sd = 0 to
    sd ~= 1 within the first interval, which on a uniform grid would cost about one interval at
    each end (2 T / N in all). Interior grid points carry no error of their kind: sd = 1 meets
    the (saturated) limits exactly there.

    Returns
    -------
    Baseline named 'toppra_along_optimum'; T should come out within ~1e-3 of plan.T.
    """
    _import_toppra()
    tic = time.perf_counter()
    name = "toppra_along_optimum"
    if plan is None or len(plan.t) < 2:
        return _failed(name, "no plan to follow (the optimal stage gave no trajectory)", tic)
    try:
        path = _PiecewiseHermitePath(plan)
    except Exception as exc:
        return _failed(name, f"could not build the path of the plan: {type(exc).__name__}: {exc}", tic)
    a, b = path.path_interval
    N = int(gridpoints) - 1
    grid = a + (b - a) * 0.5 * (1 - np.cos(np.pi * np.arange(N + 1) / N))
    grid[0], grid[-1] = a, b
    run = _Run(name, "TOPP-RA, along the optimum's path",
               {"path": "geometric path of the free-path optimum, s = plan time",
                "grid": "cosine-clustered at both ends", "plan_T": float(plan.T)}, tic)
    return _toppra(robot, path, limits, grid, run, velocity_limits=velocity_limits)


# ---- ruckig -----------------------------------------------------------------------------------------
def kinematic_limits(robot, q0, qf, limits, jerk_fraction: float = 0.1, samples: int = 201) -> dict:
    """Per-joint velocity, acceleration and jerk limits derived from the torque limits.

    Along the straight path q(s) = q0 + s (qf - q0), s in [0, 1] (``samples`` points):

    * a_max_i = (Qmax_i - max_s |G_i(q)|) / max_s D_ii(q): the acceleration joint i can always
      produce alone, at rest, against the worst gravity load on the path (Q_i = D_ii qdd_i + G_i
      with the other joints still and no velocity terms). Coupling D_ij qdd_j and H(q, qd) are
      ignored -- that is what makes it a *kinematic* baseline, and why its torques are checked.
    * v_max_i = sqrt(a_max_i |qf_i - q0_i|): the peak speed of the rest-to-rest bang-bang of the
      double integrator qdd_i = +-a_max_i over the joint's distance (its energy bound: half the
      distance accelerating at a_max_i). A joint that does not move gets the largest of the other
      joints' values (any positive number would do; it stays put).
    * j_max_i = a_max_i / (jerk_fraction T_bb), T_bb = max_i 2 sqrt(|qf_i - q0_i| / a_max_i) the
      double-integrator bang-bang time: the acceleration ramps take ``jerk_fraction`` of it.

    Returns
    -------
    dict with (n,) arrays 'v_max', 'a_max', 'j_max' and the inputs of the rule
    ('G_max', 'D_max', 'T_bb', 'jerk_fraction'). Raises ValueError if gravity alone exceeds a
    torque limit somewhere on the path (a_max_i <= 0).
    """
    q0, qf, limits = (np.asarray(v, float) for v in (q0, qf, limits))
    s = np.linspace(0.0, 1.0, samples)
    q = q0[None, :] + s[:, None] * (qf - q0)[None, :]
    G = np.array(robot.mapped("G", samples)(q.T)).T.reshape(samples, robot.nq)
    Dd = np.array([np.diag(robot.D(qk)) for qk in q])
    G_max, D_max = np.max(np.abs(G), axis=0), np.max(Dd, axis=0)
    a_max = (limits - G_max) / D_max
    if np.any(a_max <= 0):
        i = int(np.flatnonzero(a_max <= 0)[0])
        raise ValueError(f"joint {i + 1}: gravity load {G_max[i]:.6g} reaches the torque limit "
                         f"{limits[i]:.6g} on the straight path; no acceleration is left")
    dist = np.abs(qf - q0)
    if not np.any(dist > 0):
        raise ValueError("start and goal coincide")
    v_max = np.sqrt(a_max * dist)
    v_max[dist == 0] = np.max(v_max)
    T_bb = float(np.max(2 * np.sqrt(dist / a_max)))
    j_max = a_max / (jerk_fraction * T_bb)
    return {"v_max": v_max, "a_max": a_max, "j_max": j_max, "G_max": G_max, "D_max": D_max,
            "T_bb": T_bb, "jerk_fraction": float(jerk_fraction)}


def ruckig_kinematic(robot, q0, qf, limits, jerk_fraction: float = 0.1, samples: int = 2001,
                     velocity_limits=None) -> Baseline:
    """Synchronized time-optimal jerk-limited rest-to-rest motion (ruckig, offline).

    Limits from :func:`kinematic_limits`; all joints arrive together (time synchronization).
    The torques of the result are evaluated on the true dynamics at ``samples`` uniform instants
    plus every phase boundary of every joint's profile (acceleration is piecewise linear, so the
    torque is continuous and its peak is resolved by the dense sampling).

    Returns
    -------
    Baseline named 'ruckig_kinematic'; ``feasible`` may well be False (the limits ignore coupling
    and velocity terms), and ``notes`` holds the limits used and the ruckig input as code.
    """
    from ruckig import InputParameter, Result, Ruckig
    from ruckig import Trajectory as RTrajectory

    tic = time.perf_counter()
    name = "ruckig_kinematic"
    q0, qf, limits = (np.asarray(v, float) for v in (q0, qf, limits))
    n = robot.nq
    try:
        lim = kinematic_limits(robot, q0, qf, limits, jerk_fraction)
    except ValueError as exc:
        return _failed(name, f"no kinematic limits: {exc}", tic)
    if velocity_limits is not None:  # the robot's own velocity limits cap the derived ones
        lim["v_max"] = np.minimum(lim["v_max"], np.asarray(velocity_limits, float))
    notes = {"rule": "a_max=(Qmax-max|G|)/max D_ii, v_max=sqrt(a_max*|dq|), "
                     "j_max=a_max/(jerk_fraction*T_bb) on the straight path",
             **{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in lim.items()}}
    try:
        inp = InputParameter(n)
        inp.current_position, inp.target_position = q0.tolist(), qf.tolist()
        inp.current_velocity = inp.current_acceleration = [0.0] * n
        inp.target_velocity = inp.target_acceleration = [0.0] * n
        inp.max_velocity, inp.max_acceleration = lim["v_max"].tolist(), lim["a_max"].tolist()
        inp.max_jerk = lim["j_max"].tolist()
        notes["ruckig_input"] = str(inp).strip()
        rt = RTrajectory(n)
        res = Ruckig(n).calculate(inp, rt)
    except Exception as exc:
        return _failed(name, f"ruckig raised {type(exc).__name__}: {exc}", tic, notes)
    if res not in (Result.Working, Result.Finished):
        return _failed(name, f"ruckig: {res}", tic, notes)
    T = float(rt.duration)
    wall = time.perf_counter() - tic

    instants = [np.linspace(0.0, T, samples)]
    for prof in rt.profiles[0]:
        t0 = float(getattr(prof.brake, "duration", 0.0) or 0.0)
        instants.append(np.clip(t0 + np.cumsum(prof.t), 0.0, T))
    t = np.unique(np.concatenate(instants))
    q, qd, qdd = (np.array(v) for v in zip(*(rt.at_time(float(tk))[:3] for tk in t)))

    def dense(tk, piece=0):
        p, v, a = rt.at_time(float(tk))[:3]
        return np.array(p), np.array(v), np.array(a)

    motion = Motion(T, t, q.reshape(-1, n), qd.reshape(-1, n), qdd.reshape(-1, n), np.array([0.0, T]), dense,
                    "ruckig, kinematic limits")
    return _finish(robot, name, limits, motion, wall, notes)


# ---- all together --------------------------------------------------------------------------------
def run_baselines(robot, q0, qf, limits, plan: Trajectory | None,
                  names: Sequence[str] = BASELINE_NAMES, gridpoints: int = 200, velocity_limits=None) -> list[Baseline]:
    """The requested baselines, in order: 'toppra' gives toppra_straight then toppra_along
    (failed if ``plan`` is None), 'ruckig' gives ruckig_kinematic. Unknown names raise ValueError.
    ``velocity_limits`` (n,) bound |qd_i| in each (toppra's JointVelocityConstraint; ruckig's max_velocity)."""
    unknown = [nm for nm in names if nm not in BASELINE_NAMES]
    if unknown:
        raise ValueError(f"unknown baseline(s) {unknown}; known: {list(BASELINE_NAMES)}")
    out: list[Baseline] = []
    for nm in dict.fromkeys(names):
        if nm == "toppra":
            out.append(_guard("toppra_straight", toppra_straight, robot, q0, qf, limits, gridpoints, velocity_limits))
            out.append(_guard("toppra_along_optimum", toppra_along, robot, plan, limits, gridpoints, velocity_limits))
        elif nm == "ruckig":
            out.append(_guard("ruckig_kinematic", ruckig_kinematic, robot, q0, qf, limits, 0.1, 2001,
                              velocity_limits))
    return out


def _guard(name, fn, *args) -> Baseline:
    """Failure is data: anything a baseline did not anticipate becomes a failed Baseline."""
    tic = time.perf_counter()
    try:
        return fn(*args)
    except Exception as exc:  # noqa: BLE001 - reported, not swallowed
        return _failed(name, f"{type(exc).__name__}: {exc}", tic)


def table(baselines: Sequence[Baseline], T_star: float | None = None, optimum_peak: float | None = None,
          optimum_note: str = "") -> tuple[list[str], list[list]]:
    """Report table: free-path optimum (if T_star given) and each baseline.

    Columns: method, status, T [s], T / T*, peak |Q|/Qmax, feasible, message (wall times go to
    timing.json, not into the report: committed reports change only when the answers do).
    """
    head = ["method", "status", "T [s]", "T / T*", "peak |Q|/Qmax", "feasible", "note"]
    rows = []
    if T_star is not None:
        rows.append(["free-path optimum", "ok", f"{T_star:.10f}", "1",
                     "" if optimum_peak is None else f"{optimum_peak:.6f}",
                     "" if optimum_peak is None else ("yes" if optimum_peak <= 1 + FEAS_TOL else "no"),
                     optimum_note])
    for b in baselines:
        ok = b.status == "ok"
        rows.append([b.name, b.status, f"{b.T:.10f}" if ok else "-",
                     f"{b.T / T_star:.6f}" if ok and T_star else "-",
                     f"{b.peak_ratio:.6f}" if ok else "-", ("yes" if b.feasible else "no") if ok else "-",
                     b.message])
    return head, rows
