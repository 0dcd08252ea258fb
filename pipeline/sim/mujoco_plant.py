"""MuJoCo as a second, independent plant: an MjModel written from a robot's pinocchio.Model, and
a fixed-step simulator whose steps land on every break of the plan.

Why from the pinocchio.Model and not from the URDF
--------------------------------------------------
The MJCF is written from the plant's own ``pinocchio.Model`` (joint placements, axes, inertias,
damping, armature, gravity), so one path covers a URDF robot, a reduced model (a Panda's locked
fingers, merged into the hand by pin.buildReducedModel) and a YAML chain, which has no URDF at
all; and the perturbation (payload, mass scale, link masses, gravity) is in the model by
construction: :meth:`ChainRobot.with_params` has already applied it. MuJoCo's URDF importer would
need the meshes (or a stripped copy), would not know the locked joints, and would need the
perturbation re-applied by hand. What is independent is what we want to check: MuJoCo's dynamics
(composite rigid body + LDL factorisation, RNE bias forces) and its integrator, against
Pinocchio's ABA and our CVODES/DOP853 paths. tests/test_mujoco.py also compiles the UR5 URDF with
MuJoCo's own importer and checks the parameters agree.

Inertias are compiled with a floor (MuJoCo refuses a moving body with zero mass or a zero
principal moment, e.g. a point-mass link) and then overwritten with the exact values (mass, centre
of mass, principal moments and axes), after which ``mj_setConst`` recomputes the derived constants.
Visual and collision geometry is dropped; contacts are disabled; no joint has a range, so MuJoCo
adds no constraint force: the model is ``D(q) qdd + H(q, qd) + G(q) = Q`` (15.33) and nothing else.

Stepping (:func:`simulate_mujoco`)
----------------------------------
Every piece [b_k, b_k+1] of ``breaks`` is cut into the output sample intervals of
:func:`pipeline.sim.trajectory.sample_times`, and each of those into ``ceil(length / max_step)``
equal steps, so steps land exactly on every break (a torque jump inside a step would be a local
error of order one) and on every output sample. The torque is held over each step (MuJoCo's
RK4 keeps ``qfrc_applied`` fixed through its four stages). ``hold = "midpoint"`` (the default)
evaluates the controller at the step's midpoint state, predicted by half an Euler step from the
start: the held torque is the law's at the midpoint to O(h^2), so a continuous feedback law is
integrated with a global error O(h^2) (midpoint rule); ``hold = "start"`` (a zero-order hold at
the step start, a digital controller at 1 / h Hz) gives O(h). A torque constant on the pieces
(the open-loop replay of a bang-bang plan, a digital controller whose samples are breaks) is held
exactly either way, and the global error is the integrator's, O(h^4) for RK4. A controller with
a ``sample`` method (pipeline.sim.digital.SampledController) is sampled at the start of each
piece, as pipeline.sim.scipy_backend.simulate does. Internal controller states z (an integral)
advance by z += h zdot with the held rate, the same order as the hold.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Any, Callable

import mujoco
import numpy as np
import pinocchio as pin

from pipeline.robots.chain import ChainRobot
from pipeline.sim.trajectory import Trajectory, sample_times
from pipeline.spec.faults import ModelError, SolverError
from pipeline.util.wall import WallGuard

INTEGRATORS = {"RK4": mujoco.mjtIntegrator.mjINT_RK4, "Euler": mujoco.mjtIntegrator.mjINT_EULER,
               "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}
COMPILE_FLOOR = 1e-10  # kg, kg m^2: what the compiler sees for a zero mass or moment (overwritten)
_BAD = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)


@dataclass(frozen=True)
class MujocoSettings:
    """How MuJoCo integrates.

    Attributes
    ----------
    max_step : s, the longest step; each interval between breaks and output samples is split
        into equal steps no longer than this.
    integrator : one of :data:`INTEGRATORS` ("RK4": MuJoCo's mjINT_RK4, the classical 4th-order
        Runge-Kutta, the default; "Euler" is MuJoCo's semi-implicit Euler, first order).
    hold : where the controller is evaluated for the torque held over a step: "midpoint" (at
        the state half an Euler step ahead: global error O(h^2) for a feedback law, the default)
        or "start" (O(h)); a torque constant on the pieces (open loop, a digital controller) is
        held exactly either way.
    max_wall_time : s of computing after which a run stops with OutOfWallTime (never hangs).
    """

    max_step: float = 1e-4
    integrator: str = "RK4"
    hold: str = "midpoint"
    max_wall_time: float = 300.0

    def __post_init__(self):
        if not (math.isfinite(self.max_step) and self.max_step > 0):
            raise ValueError(f"MujocoSettings.max_step: must be a finite number > 0 (got {self.max_step!r})")
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"MujocoSettings.integrator: must be one of {', '.join(INTEGRATORS)} "
                             f"(got {self.integrator!r})")
        if self.hold not in ("midpoint", "start"):
            raise ValueError(f"MujocoSettings.hold: must be 'midpoint' or 'start' (got {self.hold!r})")

    def describe(self) -> str:
        return (f"MuJoCo {mujoco.__version__} {self.integrator}, steps <= {self.max_step:g} s landing on every break "
                f"and output sample, controller held from the step {self.hold}")


def refusal(robot) -> str | None:
    """Why ``robot`` cannot run on MuJoCo (a closed-form textbook model has no pinocchio.Model to
    write an MJCF from), or None when it can. For the loader, which reports it as a fault of
    ``stages.<stage>.engine``."""
    if isinstance(robot, ChainRobot):
        return None
    name = getattr(robot, "name", type(robot).__name__)
    return (f"engine mujoco needs a URDF or chain robot; {name!r} is a closed-form textbook model "
            "(use the default engine)")


# ---- the MJCF ------------------------------------------------------------------------------------
def _fmt(values) -> str:
    """Floats as repr (shortest round-trip text: the compiled double is the model's)."""
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def _quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (3, 3)."""
    out = np.zeros(4)
    mujoco.mju_mat2Quat(out, np.ascontiguousarray(R, float).reshape(9))
    return out


def principal_inertia(Y: pin.Inertia) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments (3,) >= 0 [kg m^2] and the quaternion (4,) of the principal axes in the
    joint frame, of the rotational inertia about the centre of mass of ``Y``."""
    I = np.asarray(Y.inertia, float)
    w, V = np.linalg.eigh(0.5 * (I + I.T))
    if np.linalg.det(V) < 0:  # a proper rotation
        V[:, 2] = -V[:, 2]
    return np.maximum(w, 0.0), _quat(V)


def _joint_kind_axis(model: pin.Model, data: pin.Data, i: int) -> tuple[str, np.ndarray]:
    """('hinge' | 'slide', axis (3,) in the joint frame) from the constant motion subspace S = [lin; ang]."""
    if model.joints[i].nq != 1 or model.joints[i].nv != 1:
        raise ModelError(f"{model.name}: joint {model.names[i]!r} ({model.joints[i].shortname()}) has "
                         f"{model.joints[i].nq} coordinates; MuJoCo plant: 1-DOF revolute/prismatic joints only")
    S = np.asarray(data.joints[i].S).reshape(6)
    return ("hinge", S[3:]) if np.linalg.norm(S[3:]) > 0 else ("slide", S[:3])


def _body(parent: ET.Element, model: pin.Model, data: pin.Data, i: int, damping: np.ndarray) -> ET.Element:
    """The <body> of joint i: its placement in the parent joint frame, its joint, its inertial."""
    M = model.jointPlacements[i]
    body = ET.SubElement(parent, "body", name=f"{model.names[i]}_body", pos=_fmt(M.translation),
                         quat=_fmt(_quat(M.rotation)))
    kind, axis = _joint_kind_axis(model, data, i)
    k = model.idx_vs[i]
    ET.SubElement(body, "joint", name=model.names[i], type=kind, axis=_fmt(axis),
                  damping=repr(float(damping[k])), armature=repr(float(model.armature[k])))
    Y = model.inertias[i]
    moments, quat = principal_inertia(Y)
    ET.SubElement(body, "inertial", pos=_fmt(Y.lever), quat=_fmt(quat), mass=repr(max(float(Y.mass), COMPILE_FLOOR)),
                  diaginertia=_fmt(np.maximum(moments, COMPILE_FLOOR)))
    return body


def mjcf_from_pinocchio(model: pin.Model, damping: np.ndarray | None = None) -> str:
    """MJCF text of ``model``: one body per joint, nested as ``model.parents``, the joint at the
    body origin; gravity from ``model.gravity``; contacts off; no geometry.

    ``damping`` (nv,) viscous joint damping [N m s] (MuJoCo's passive -c qd), default zeros.
    Zero masses / moments appear as :data:`COMPILE_FLOOR` (see :func:`build_mujoco_plant`).
    """
    damping = np.zeros(model.nv) if damping is None else np.asarray(damping, float)
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    root = ET.Element("mujoco", model=str(model.name or "robot"))
    ET.SubElement(root, "compiler", angle="radian", balanceinertia="true", autolimits="false")
    option = ET.SubElement(root, "option", gravity=_fmt(model.gravity.linear))
    ET.SubElement(option, "flag", contact="disable")
    bodies = {0: ET.SubElement(root, "worldbody")}
    for i in range(1, model.njoints):  # parents[i] < i: a parent's body exists before its children
        bodies[i] = _body(bodies[model.parents[i]], model, data, i, damping)
    return ET.tostring(root, encoding="unicode")


# ---- the compiled plant -------------------------------------------------------------------------
@dataclass(frozen=True)
class MujocoPlant:
    """An MjModel of a robot, with the robot's joint order.

    Attributes
    ----------
    model : mujoco.MjModel (owned: the simulator sets ``opt.timestep`` on it)
    qpos : (n,) int, MuJoCo qpos address of each of the robot's coordinates, in the robot's q order
    dof : (n,) int, MuJoCo dof address of each (qvel, qacc, qfrc_applied)
    mjcf : str, the MJCF the model was compiled from (before the exact inertias were written)
    name : str, the robot's ``describe()``
    """

    model: Any = field(repr=False)
    qpos: np.ndarray
    dof: np.ndarray
    mjcf: str = field(repr=False)
    name: str = ""

    @property
    def nq(self) -> int:
        return len(self.qpos)

    def set_state(self, data, q, qd, Q=None) -> None:
        """Write q, qd (n,) and the applied joint torques Q (n,) into MjData ``data``."""
        data.qpos[self.qpos] = np.asarray(q, float).reshape(self.nq)
        data.qvel[self.dof] = np.asarray(qd, float).reshape(self.nq)
        if Q is not None:
            data.qfrc_applied[self.dof] = np.asarray(Q, float).reshape(self.nq)

    def forward_dynamics(self, q, qd, Q) -> np.ndarray:
        """qdd (n,) from mujoco.mj_forward with the joint torques Q (n,) applied (qfrc_applied)."""
        data = mujoco.MjData(self.model)
        self.set_state(data, q, qd, Q)
        mujoco.mj_forward(self.model, data)
        return np.array(data.qacc[self.dof])


def _write_inertias(m, model: pin.Model, body_of: dict[int, int]) -> None:
    """Overwrite the compiled inertial parameters with the exact ones of ``model``."""
    for i, b in body_of.items():
        Y = model.inertias[i]
        moments, quat = principal_inertia(Y)
        m.body_mass[b] = float(Y.mass)
        m.body_ipos[b] = np.asarray(Y.lever, float)
        m.body_iquat[b] = quat
        m.body_inertia[b] = moments


def build_mujoco_plant(robot, settings: MujocoSettings | None = None) -> MujocoPlant:
    """Compile ``robot`` (a ChainRobot: URDF or YAML chain, perturbed or not) into MuJoCo.

    Raises ModelError with :func:`refusal`'s message for a closed-form textbook model, or when
    MuJoCo cannot compile the model.
    """
    why = refusal(robot)
    if why is not None:
        raise ModelError(why)
    settings = settings or MujocoSettings()
    model = robot.model
    text = mjcf_from_pinocchio(model, getattr(robot, "damping", None))
    try:
        m = mujoco.MjModel.from_xml_string(text)
    except ValueError as exc:
        raise ModelError(f"{robot.name}: MuJoCo cannot compile the model: {exc}") from exc
    body_of = {i: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{model.names[i]}_body") for i in range(1, model.njoints)}
    _write_inertias(m, model, body_of)
    m.opt.timestep = settings.max_step
    m.opt.integrator = INTEGRATORS[settings.integrator]
    mujoco.mj_setConst(m, mujoco.MjData(m))
    qpos, dof = np.zeros(model.nq, int), np.zeros(model.nv, int)
    for i in range(1, model.njoints):
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, model.names[i])
        qpos[model.idx_qs[i]], dof[model.idx_vs[i]] = m.jnt_qposadr[j], m.jnt_dofadr[j]
    return MujocoPlant(m, qpos, dof, text, robot.describe())


def forward_dynamics_agreement(robot, states: int = 50, seed: int = 0) -> float:
    """Largest relative disagreement of MuJoCo's forward dynamics with ``robot.forward_dynamics``
    (pin.aba) over ``states`` random (q, qd, Q): max_k ||qdd_mj - qdd_pin||_inf / ||qdd_pin||_inf.

    q uniform in [-pi, pi] (revolute) or [-0.1, 0.1] m (prismatic), qd ~ N(0, 1), Q uniform
    within the robot's torque limits (its URDF's ``<limit effort>``; +-50 where it has none).
    """
    plant = build_mujoco_plant(robot)
    rng = np.random.default_rng(seed)
    n = robot.nq
    span = np.where(np.array(robot.JOINTS) == "prismatic", 0.1, np.pi)
    effort = np.asarray(robot.urdf_limits["torque"], float)
    effort = np.where((effort > 0) & (effort < 1e6), effort, 50.0)
    worst = 0.0
    for _ in range(states):
        q, qd, Q = rng.uniform(-span, span), rng.normal(0.0, 1.0, n), rng.uniform(-effort, effort)
        ref = np.asarray(robot.forward_dynamics(q, qd, Q), float)
        err = np.max(np.abs(plant.forward_dynamics(q, qd, Q) - ref)) / max(np.max(np.abs(ref)), 1e-300)
        worst = max(worst, float(err))
    return worst


# ---- the simulator ------------------------------------------------------------------------------
@dataclass
class _Run:
    """The state of one run: MjData, the controller's internal state, the clock."""

    plant: MujocoPlant
    data: Any
    controller: Any
    z: np.ndarray
    guard: WallGuard  # a hang guard only: it raises OutOfWallTime, never cuts a run short silently
    label: str
    hold: str = "midpoint"

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.data.qpos[self.plant.qpos]), np.array(self.data.qvel[self.plant.dof])

    def command(self, t: float, piece: int) -> tuple[np.ndarray, np.ndarray | None]:
        q, qd = self.state()
        Q, zdot = self.controller(t, q, qd, self.z, piece)
        return np.asarray(Q, float).reshape(self.plant.nq), zdot

    def held(self, t: float, h: float, piece: int) -> tuple[np.ndarray, np.ndarray | None]:
        """The torque held over the step [t, t + h] and the controller-state rate for it: the
        controller at the step start (hold 'start'), or at the midpoint state predicted by a
        half Euler step from the start (hold 'midpoint')."""
        Q, zdot = self.command(t, piece)
        if self.hold == "start":
            return Q, zdot
        q, qd = self.state()
        qdd = self.acceleration(Q)
        zm = self.z + 0.5 * h * np.asarray(zdot, float) if zdot is not None and len(self.z) else self.z
        Qm, zdot_m = self.controller(t + 0.5 * h, q + 0.5 * h * qd, qd + 0.5 * h * qdd, zm, piece)
        return np.asarray(Qm, float).reshape(self.plant.nq), zdot_m

    def advance(self, t0: float, h: float, steps: int, piece: int) -> None:
        """``steps`` steps of length h from t0, the torque of :meth:`held` held over each step."""
        m, d = self.plant.model, self.data
        m.opt.timestep = h
        for j in range(steps):
            Q, zdot = self.held(t0 + j * h, h, piece)
            d.qfrc_applied[self.plant.dof] = Q
            mujoco.mj_step(m, d)
            if zdot is not None and len(self.z):
                self.z = self.z + h * np.asarray(zdot, float)
        self.check(t0 + steps * h)

    def check(self, t: float) -> None:
        bad = [w for w in _BAD if self.data.warning[w].number > 0]
        if bad:  # MuJoCo resets a diverged MjData and goes on: stop instead
            raise SolverError(f"{self.label or 'mujoco simulation'}: MuJoCo reports {bad[0].name} by t = {t:.6g} s "
                              "(the state diverged; a smaller max_step or another integrator may help)")
        self.guard.check()

    def acceleration(self, Q: np.ndarray) -> np.ndarray:
        """qdd (n,) at the current state under Q, without stepping."""
        self.data.qfrc_applied[self.plant.dof] = Q
        mujoco.mj_forward(self.plant.model, self.data)
        return np.array(self.data.qacc[self.plant.dof])


def steps_per_interval(length: float, max_step: float) -> int:
    """Equal steps no longer than ``max_step`` that cover ``length`` (s) exactly: ceil(length / max_step)."""
    return max(1, int(math.ceil(length / max_step - 1e-9)))


@dataclass
class _Samples:
    t: list = field(default_factory=list)
    q: list = field(default_factory=list)
    qd: list = field(default_factory=list)
    qdd: list = field(default_factory=list)
    Q: list = field(default_factory=list)
    # per piece: (sample times, MuJoCo (qpos, qvel) at them, z at them) for the dense evaluator
    anchors: dict = field(default_factory=dict)

    def record(self, run: _Run, t: float, piece: int) -> None:
        q, qd = run.state()
        Q, _ = run.command(t, piece)
        self.anchors.setdefault(piece, ([], [], []))
        state = (run.data.qpos.copy(), run.data.qvel.copy())
        for store, v in zip(self.anchors[piece], (t, state, run.z.copy())):
            store.append(v)
        self.t.append(t); self.q.append(q); self.qd.append(qd); self.Q.append(Q)
        self.qdd.append(run.acceleration(Q))


def simulate_mujoco(robot, x0: np.ndarray, breaks: np.ndarray, controller, settings: MujocoSettings | None = None,
                    samples: int = 400, label: str = "") -> Trajectory:
    """Integrate ``D(q) qdd + H + G = Q`` of ``robot`` on MuJoCo from ``x0 = [q0; qd0]``.

    Parameters
    ----------
    robot : ChainRobot, the plant (perturbed or not); textbook models are refused (ModelError)
    x0 : (2n,) initial state [rad, rad/s | m, m/s]
    breaks : (K+1,) s, instants where the torque may jump (0 = t0 < ... < tK = T); steps land on them
    controller : pipeline.sim.scipy_backend.Controller, ``Q, zdot = controller(t, q, qd, z, piece)``
        (OpenLoop, TrackingController, QPController, SampledController ...)
    settings : MujocoSettings (max step, integrator), default RK4 with steps <= 1e-4 s
    samples : output samples over [0, T], as pipeline.sim.trajectory.sample_times places them

    Returns
    -------
    Trajectory sampled at ``sample_times(breaks, samples)`` (each break twice: the values just
    before and just after), with a dense evaluator that steps from the last sample before t.
    """
    settings = settings or MujocoSettings()
    plant = build_mujoco_plant(robot, settings)
    breaks = np.asarray(breaks, float)
    n = plant.nq
    guard = WallGuard(settings.max_wall_time, label or "mujoco simulation", "the MuJoCo run's max_wall_time")
    run = _Run(plant, mujoco.MjData(plant.model), controller, np.asarray(getattr(controller, "z0", np.zeros(
        int(getattr(controller, "n_aux", 0)))), float), guard, label, settings.hold)
    x0 = np.asarray(x0, float)
    plant.set_state(run.data, x0[:n], x0[n:2 * n])
    out = _Samples()
    kept = [k for k, (a, b) in enumerate(zip(breaks[:-1], breaks[1:])) if b > a]
    if not kept:
        raise ValueError(f"simulate_mujoco: breaks must span a positive duration (got {breaks})")
    grids = sample_times(np.array([breaks[k] for k in kept] + [breaks[kept[-1] + 1]]), samples)
    for k, tt in zip(kept, grids):
        if hasattr(controller, "sample"):  # a sampled (digital) controller takes its measurement here
            q, qd = run.state()
            controller.sample(k, float(tt[0]), np.concatenate([q, qd, run.z]))
        for a, b in zip(tt[:-1], tt[1:]):
            out.record(run, float(a), k)
            m = steps_per_interval(b - a, settings.max_step)
            run.advance(float(a), (b - a) / m, m, k)
        out.record(run, float(tt[-1]), k)
    dense, torque_at = _dense(plant, controller, out.anchors, settings)
    qs = np.array(out.q)
    ee = np.array(robot.mapped("ee", len(out.t))(qs.T)).T if robot.has_ee else None
    return Trajectory(np.array(out.t), qs, np.array(out.qd), np.array(out.qdd), np.array(out.Q), breaks,
                      dense, label, ee, torque_at)


def _dense(plant: MujocoPlant, controller, anchors: dict, settings: MujocoSettings) -> tuple[Callable, Callable]:
    """``dense(t, piece) -> (q, qd, qdd)`` and ``torque_at(t, piece) -> Q (n,)``: equal steps
    (<= settings.max_step) from the last stored sample of the piece at or before t, the
    controller held as in the run; Q and qdd are the law's at t."""

    def run_to(t: float, piece: int) -> _Run:
        if piece not in anchors:
            raise ValueError(f"no piece {piece}")
        times, states, zs = anchors[piece]
        i = max(0, int(np.searchsorted(times, t, side="right")) - 1)
        d = mujoco.MjData(plant.model)
        d.qpos[:], d.qvel[:] = states[i]
        run = _Run(plant, d, controller, zs[i].copy(), WallGuard(math.inf, "dense output"), "dense output", settings.hold)
        if t > times[i]:
            m = steps_per_interval(t - times[i], settings.max_step)
            run.advance(times[i], (t - times[i]) / m, m, piece)
        return run

    def dense(t, piece):
        run = run_to(t, piece)
        q, qd = run.state()
        return q, qd, run.acceleration(run.command(t, piece)[0])

    def torque_at(t, piece):
        return run_to(t, piece).command(t, piece)[0]

    return dense, torque_at
