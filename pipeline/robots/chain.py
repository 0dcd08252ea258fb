"""Serial/tree robots backed by a ``pinocchio.Model``: from a YAML chain spec or from a URDF.

Numeric dynamics come from Pinocchio (crba, nonLinearEffects, computeGeneralizedGravity, aba,
rnea); the CasADi expressions for the optimiser come from a recursive Newton-Euler algorithm
transcribed from the same ``pinocchio.Model`` tree (:func:`rnea_sx`), tested against pin.rnea.
Model equation (15.33):  Q = D(q) qdd + H(q, qd) + G(q),  H = C(q, qd) qd + damping * qd.

A perturbed plant is the same model with changed parameters (link masses, gravity), see
:meth:`ChainRobot.with_params`; the kinematics never change.

Chain spec
----------
``chain`` is either a list of link dicts, or a mapping ``{links: [...], gravity: [gx, gy, gz],
ee: [x, y, z], name: str}``. Each link dict describes one joint and the rigid link it moves:

=========  ==============================================================  ==================
key        meaning                                                         default
=========  ==============================================================  ==================
type       ``revolute`` or ``prismatic`` (required)
axis       ``x``, ``y``, ``z``, ``-x``, ``-y``, ``-z`` or a 3-vector, in the  ``z``
           joint frame (normalised)
origin     joint frame origin in the previous joint frame [m]               ``[0, 0, 0]``
rpy        joint frame orientation in the previous joint frame, roll-pitch-  ``[0, 0, 0]``
           yaw [rad]
mass       link mass [kg]                                                   ``0``
com        link centre of mass in the joint frame [m]                       ``[0, 0, 0]``
inertia    central inertia [kg m^2]: scalar s (= diag(s, s, s)), principal  ``0``
           moments ``[Ixx, Iyy, Izz]`` or a 3x3 matrix, axes of the joint
           frame
damping    viscous joint damping c (adds ``c qd`` to H) [N m s or N s/m]    ``0``
name       joint name                                                       ``q1``, ``q2``, ...
=========  ==============================================================  ==================

The first joint frame is placed in the world by its ``origin``/``rpy``. ``gravity`` defaults to
``[0, -9.81, 0]`` (the chapter's planar arms move in the x-y plane). ``ee`` is the tip offset in
the last joint frame (an operational frame named ``ee``); without it the last joint origin.

Parameters (``params``) of a chain, all floats: ``m1 .. mN`` the link masses (defaults from the
spec), ``mass_scale`` (default 1, multiplies every mass), ``g`` the gravity magnitude (default
the spec's; the direction stays the spec's), ``payload`` (default 0: a point mass in kg held at the
end-effector frame, the perturbation of a gripped part). A link whose mass changes keeps its centre of mass
and has its rotational inertia scaled by the same ratio (same shape, denser material). As a
convenience ``params`` may also hold ``gravity: [gx, gy, gz]``, which replaces the direction and
sets ``g``.

End-effector
------------
:meth:`ChainRobot.ee` returns ``[x, y]`` when the chain is planar in the x-y plane (gravity,
no z component, revolute axes along +-z, prismatic axes in the x-y plane, joint frames
rotated about z only; constant z offsets are allowed), else ``[x, y, z]`` (see :attr:`ChainRobot.planar`).
"""

from __future__ import annotations

import difflib
import os
from dataclasses import dataclass, replace
from typing import Mapping, Sequence

import casadi as ca
import numpy as np
import pinocchio as pin

from pipeline.robots.robot import Robot
from pipeline.spec.base import short
from pipeline.spec.faults import ModelError

DEFAULT_GRAVITY = (0.0, -9.81, 0.0)
MAX_MASS, MAX_INERTIA, MAX_LENGTH, MAX_GRAVITY = 1e5, 1e5, 1e3, 1e3  # kg, kg m^2, m, m/s^2: physical bounds
LINK_KEYS = ("type", "axis", "origin", "rpy", "mass", "com", "inertia", "damping", "name")
SPEC_KEYS = ("links", "gravity", "ee", "name")
_AXES = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1),
         "-x": (-1, 0, 0), "-y": (0, -1, 0), "-z": (0, 0, -1)}
# Joint types with one constant motion subspace S (6,) = [linear; angular] in the joint frame.
_SUPPORTED = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
              "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}

# what a URDF or a person calls the joints that are refused (Pinocchio's class names otherwise)
_KIND_NAMES = {"JointModelFreeFlyer": "floating", "JointModelPlanar": "planar",
               "JointModelSpherical": "spherical", "JointModelSphericalZYX": "spherical",
               "JointModelTranslation": "3-D translation", "JointModelRUBX": "continuous",
               "JointModelRUBY": "continuous", "JointModelRUBZ": "continuous",
               "JointModelRevoluteUnboundedUnaligned": "continuous",
               "JointModelHelicalX": "helical", "JointModelHelicalY": "helical", "JointModelHelicalZ": "helical",
               "JointModelHelicalUnaligned": "helical", "JointModelUniversal": "universal"}


# ---- spec parsing ------------------------------------------------------------------------------
def _unknown(keys, allowed, where, faults):
    for k in keys:
        if k not in allowed:
            hint = difflib.get_close_matches(str(k), allowed, n=1)
            faults.append(f"{where}{k}: unknown key" + (f" (did you mean '{hint[0]}'?)" if hint else ""))


def _vec3(value, where, faults, default=(0.0, 0.0, 0.0), bound: float = MAX_LENGTH):
    if value is None:
        return np.array(default, float)
    try:
        if isinstance(value, str) or (isinstance(value, Sequence) and any(isinstance(x, (str, bool)) for x in value)):
            raise TypeError
        v = np.asarray(value, float).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        v = np.zeros(0)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        faults.append(f"{where}: must be 3 finite numbers (got {short(value)})")
        return np.array(default, float)
    if np.max(np.abs(v)) > bound:
        faults.append(f"{where}: each entry must be within +-{bound:g} (SI) (got {short(value)})")
        return np.array(default, float)
    return v


def _axis(value, where, faults):
    if isinstance(value, str):
        if value.lower() not in _AXES:
            faults.append(f"{where}: must be one of {sorted(_AXES)} or a 3-vector (got {short(value)})")
            return np.array([0.0, 0.0, 1.0])
        return np.array(_AXES[value.lower()], float)
    a = _vec3(value, where, faults, default=(0, 0, 1))
    n = np.linalg.norm(a)
    if n == 0:
        faults.append(f"{where}: must be non-zero (got {short(value)})")
        return np.array([0.0, 0.0, 1.0])
    return a / n


def _inertia(value, where, faults):
    if value is None:
        return np.zeros((3, 3))
    try:
        if isinstance(value, (str, bool)):
            raise TypeError
        a = np.asarray(value, float)
    except (TypeError, ValueError, OverflowError):
        faults.append(f"{where}: must be a number, [Ixx, Iyy, Izz] or a 3x3 matrix (got {short(value)})")
        return np.zeros((3, 3))
    if not np.all(np.isfinite(a)) or np.max(np.abs(a), initial=0) > MAX_INERTIA:
        faults.append(f"{where}: entries must be finite and within +-{MAX_INERTIA:g} kg m^2 (got {short(value)})")
        return np.zeros((3, 3))
    if a.ndim == 0:
        I = float(a) * np.eye(3)
    elif a.shape == (3,):
        I = np.diag(a)
    elif a.shape == (3, 3):
        I = 0.5 * (a + a.T)
    else:
        faults.append(f"{where}: must be a scalar, [Ixx, Iyy, Izz] or a 3x3 matrix (got {short(value)})")
        return np.zeros((3, 3))
    w, V = np.linalg.eigh(I)
    if np.min(w) < -1e-12:
        faults.append(f"{where}: must be positive semi-definite (got {short(value)})")
    elif np.min(w) < 0:  # rounding of a singular inertia: Pinocchio refuses any negative moment
        I = V @ np.diag(np.maximum(w, 0.0)) @ V.T
        I = 0.5 * (I + I.T)
    return I


def _joint_model(kind: str, axis: np.ndarray):
    """RX/RY/RZ (PX/PY/PZ) for +basis axes, the Unaligned joint otherwise."""
    for name, a in zip("XYZ", np.eye(3)):
        if np.allclose(axis, a, atol=0, rtol=0):
            return getattr(pin, f"JointModel{'R' if kind == 'revolute' else 'P'}{name}")()
    return (pin.JointModelRevoluteUnaligned(axis) if kind == "revolute"
            else pin.JointModelPrismaticUnaligned(axis))


def build_model(chain) -> tuple[pin.Model, int | None, np.ndarray, str]:
    """Build the ``pinocchio.Model`` of a chain spec (see the module docstring).

    Returns
    -------
    model, ee_frame_id (None if the spec has no ``ee``: use the last joint frame),
    damping (nq,), name
    """
    faults: list[str] = []
    if isinstance(chain, Mapping):
        _unknown(chain, SPEC_KEYS, "chain.", faults)
        links, gravity, ee, name = (chain.get("links"), chain.get("gravity"), chain.get("ee"),
                                    chain.get("name", "chain"))
        prefix = "chain.links"
    else:
        links, gravity, ee, name, prefix = chain, None, None, "chain", "chain"
    if not isinstance(links, Sequence) or isinstance(links, str) or len(links) == 0:
        raise ModelError(f"{prefix}: must be a non-empty list of links (got {short(links)})")

    model = pin.Model()
    model.name = str(name)
    damping, parent = [], 0
    named: dict[str, int] = {}  # joint name -> first link index (names address joints: locked_joints, reports)
    for i, link in enumerate(links):
        where = f"{prefix}[{i}]"
        if not isinstance(link, Mapping):
            faults.append(f"{where}: must be a mapping (got {short(link)})")
            continue
        _unknown(link, LINK_KEYS, where + ".", faults)
        kind = link.get("type")
        if kind not in ("revolute", "prismatic"):
            faults.append(f"{where}.type: must be 'revolute' or 'prismatic' (got {short(kind)})")
            kind = "revolute"
        axis = _axis(link.get("axis", "z"), where + ".axis", faults)
        origin = _vec3(link.get("origin"), where + ".origin", faults)
        rpy = _vec3(link.get("rpy"), where + ".rpy", faults)
        com = _vec3(link.get("com"), where + ".com", faults)
        I = _inertia(link.get("inertia"), where + ".inertia", faults)
        mass, c = link.get("mass", 0.0), link.get("damping", 0.0)
        for key, val, top in (("mass", mass, MAX_MASS), ("damping", c, 1e6)):
            if not isinstance(val, (int, float)) or isinstance(val, bool) or not val >= 0:
                faults.append(f"{where}.{key}: must be a number >= 0 (got {short(val)})")
            elif not val <= top:
                faults.append(f"{where}.{key}: must be <= {top:g} (SI) for a physical arm (got {short(val)})")
        jname = str(link.get("name", f"q{i + 1}"))
        if jname in named:
            faults.append(f"{where}.name: duplicate of {prefix}[{named[jname]}] (got {short(jname)})")
        named.setdefault(jname, i)
        if faults:
            continue
        placement = pin.SE3(pin.rpy.rpyToMatrix(*rpy), origin)
        jid = model.addJoint(parent, _joint_model(kind, axis), placement, jname)
        model.inertias[jid] = pin.Inertia(float(mass), com, I)
        model.addJointFrame(jid)
        damping.append(float(c))
        parent = jid
    ee_vec = None if ee is None else _vec3(ee, "chain.ee", faults)
    gvec = _vec3(gravity, "chain.gravity", faults, default=DEFAULT_GRAVITY, bound=MAX_GRAVITY)
    if faults:
        raise ModelError("\n".join(faults))
    model.gravity.linear = gvec
    ee_id = None
    if ee_vec is not None:
        ee_id = model.addFrame(pin.Frame("ee", parent, model.getFrameId(model.names[parent]),
                                         pin.SE3(np.eye(3), ee_vec), pin.FrameType.OP_FRAME))
    return model, ee_id, np.array(damping), str(name)


# ---- symbolic RNEA ---------------------------------------------------------------------------
def _reduced(model: pin.Model, locked: Mapping[str, float]) -> pin.Model:
    """``model`` with the joints in ``locked`` frozen at the given values (pin.buildReducedModel)."""
    unknown = [j for j in locked if not model.existJointName(j)]
    if unknown:
        names = list(model.names[1:])
        hints = [difflib.get_close_matches(j, names, n=1) for j in unknown]
        raise ModelError("\n".join(f"locked_joints: no joint named {j!r}" + (f", did you mean '{h[0]}'?" if h else
                                    f" (joints: {', '.join(names)})") for j, h in zip(unknown, hints)))
    q_ref = pin.neutral(model)
    ids = []
    for name, value in locked.items():
        jid = model.getJointId(name)
        if model.joints[jid].nq != 1:
            raise ModelError(f"locked_joints: {name!r} has {model.joints[jid].nq} coordinates; only 1-DOF joints")
        q_ref[model.joints[jid].idx_q] = float(value)
        ids.append(jid)
    return pin.buildReducedModel(model, sorted(ids), q_ref)


def _joint_info(model: pin.Model):
    """Per joint: (kind, axis (3,)) read from the constant motion subspace S = [lin; ang]."""
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    out = []
    for i in range(1, model.njoints):
        short = model.joints[i].shortname()
        if short not in _SUPPORTED:
            raise ModelError(f"{model.name}: joint {i} '{model.names[i]}' is a {_KIND_NAMES.get(short, short)} "
                             "joint; only revolute (or continuous), prismatic and fixed joints are supported")
        S = np.asarray(data.joints[i].S).reshape(6)
        out.append(("revolute", S[3:]) if np.linalg.norm(S[3:]) > 0 else ("prismatic", S[:3]))
    return out


def _rot(axis: np.ndarray, angle):
    """Rodrigues: exp([axis]x angle) = cos I + sin [axis]x + (1 - cos) axis axis^T."""
    K = ca.DM([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    c, s = ca.cos(angle), ca.sin(angle)
    return c * ca.DM.eye(3) + s * K + (1 - c) * ca.DM(np.outer(axis, axis))


def _joint_transforms(model: pin.Model, info, q):
    """liMi (R, p) of every joint: parent-joint frame <- joint frame, at configuration q."""
    out = []
    for i in range(1, model.njoints):
        kind, axis = info[i - 1]
        qi = q[model.idx_qs[i]]
        M = model.jointPlacements[i]
        Rpl, ppl = ca.DM(M.rotation), ca.DM(M.translation)
        if kind == "revolute":
            out.append((ca.mtimes(Rpl, _rot(axis, qi)), ppl))
        else:
            out.append((Rpl, ppl + ca.mtimes(Rpl, ca.DM(axis)) * qi))
    return out


def rnea_sx(model: pin.Model, q, qd, qdd, gravity=True, info=None, transforms=None):
    """Recursive Newton-Euler tau = RNEA(q, qd, qdd) as CasADi SX, from a pinocchio.Model tree.

    Spatial vectors as in Pinocchio: motion (v, w), force (f, n), each expressed in its joint
    frame. Forward pass  v_i = iXp v_p + S qd_i,  a_i = iXp a_p + S qdd_i + v_i x S qd_i,
    f_i = I_i a_i + v_i x* I_i v_i  (gravity enters as a_0 = -g); backward  tau_i = S^T f_i,
    f_p += pXi f_i.

    Parameters
    ----------
    model : pinocchio.Model with revolute/prismatic 1-DOF joints (nq == nv).
    q, qd, qdd : SX or DM, shape (nv, 1).
    gravity : bool, include ``model.gravity``.

    Returns
    -------
    tau : SX, shape (nv, 1).
    """
    info = info or _joint_info(model)
    X = transforms or _joint_transforms(model, info, q)
    nj = model.njoints
    z3 = ca.SX.zeros(3, 1)
    g = ca.DM(model.gravity.linear) if gravity else ca.DM.zeros(3, 1)
    v, w = [z3] * nj, [z3] * nj
    a, al = [-g] + [z3] * (nj - 1), [z3] * nj  # base acceleration -g: gravity as a fictitious lift
    f, n = [z3] * nj, [z3] * nj  # link i's force and moment, all set in the forward pass
    for i in range(1, nj):
        p_ = model.parents[i]
        R, p = X[i - 1]
        kind, axis = info[i - 1]
        k = model.idx_vs[i]
        s = ca.DM(axis)
        # parent motion expressed in joint i: w_c = R^T w, v_c = R^T (v - p x w)
        wi = ca.mtimes(R.T, w[p_])
        vi = ca.mtimes(R.T, v[p_] - ca.cross(p, w[p_]))
        ali = ca.mtimes(R.T, al[p_])
        ai = ca.mtimes(R.T, a[p_] - ca.cross(p, al[p_]))
        # joint motion S qd and the bias v_i x (S qd) (S is constant in the joint frame)
        if kind == "revolute":
            wj, vj, alj, aj = s * qd[k], z3, s * qdd[k], z3
        else:
            wj, vj, alj, aj = z3, s * qd[k], z3, s * qdd[k]
        wi, vi = wi + wj, vi + vj
        ali = ali + alj + ca.cross(wi, wj)
        ai = ai + aj + ca.cross(wi, vj) + ca.cross(vi, wj)
        v[i], w[i], a[i], al[i] = vi, wi, ai, ali
        # body force: I a + v x* (I v), with I v = (m (v - c x w), Ic w + c x m(v - c x w))
        Y = model.inertias[i]
        m, c, Ic = Y.mass, ca.DM(Y.lever), ca.DM(Y.inertia)
        h_lin = m * (vi - ca.cross(c, wi))
        h_ang = ca.mtimes(Ic, wi) + ca.cross(c, h_lin)
        fa_lin = m * (ai - ca.cross(c, ali))
        fa_ang = ca.mtimes(Ic, ali) + ca.cross(c, fa_lin)
        f[i] = fa_lin + ca.cross(wi, h_lin)
        n[i] = fa_ang + ca.cross(wi, h_ang) + ca.cross(vi, h_lin)
    tau = [ca.SX.zeros(1, 1)] * model.nv  # each entry set in the backward pass (1-DOF joints)
    for i in range(nj - 1, 0, -1):
        kind, axis = info[i - 1]
        s = ca.DM(axis)
        tau[model.idx_vs[i]] = ca.dot(s, n[i] if kind == "revolute" else f[i])
        p_ = model.parents[i]
        if p_ > 0:  # force to the parent frame: f_p = R f, n_p = R n + p x R f
            R, p = X[i - 1]
            fp = ca.mtimes(R, f[i])
            f[p_] = f[p_] + fp
            n[p_] = n[p_] + ca.mtimes(R, n[i]) + ca.cross(p, fp)
    return ca.vertcat(*tau)


# ---- the robot -------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Template:
    """The nominal description a ChainRobot is built from (never mutated)."""

    model: pin.Model
    ee_frame: int | None
    damping: np.ndarray
    name: str
    gdir: np.ndarray  # unit gravity direction (or zeros)


def _is_planar(model: pin.Model, info) -> bool:
    """Motion confined to x-y: see the module docstring."""
    if abs(model.gravity.linear[2]) > 0:
        return False
    for i in range(1, model.njoints):
        R = model.jointPlacements[i].rotation
        if abs(R[2, 2] - 1) > 1e-12 or np.linalg.norm(R[2, :2]) > 1e-12:
            return False
        kind, axis = info[i - 1]
        if (kind == "revolute" and abs(abs(axis[2]) - 1) > 1e-12) or \
           (kind == "prismatic" and abs(axis[2]) > 1e-12):
            return False
    return True


class ChainRobot(Robot):
    """A Robot whose dynamics come from a ``pinocchio.Model`` (spec format: module docstring).

    Build with :meth:`from_spec` or :meth:`from_urdf`. Attributes: ``model`` (the pinocchio.Model
    with this instance's parameters), ``planar`` (ee gives [x, y] if True, else [x, y, z]),
    ``ee_frame`` (frame id). Numeric methods use Pinocchio; :meth:`dynamics_sx` the CasADi RNEA.
    """

    def __init__(self, params: Mapping[str, float] | None = None, *, template: _Template):
        t = template
        self._template = t
        nominal = [t.model.inertias[i].mass for i in range(1, t.model.njoints)]
        self.name = t.name
        self.PARAMS = {"mass_scale": 1.0, "g": float(np.linalg.norm(t.model.gravity.linear)), "payload": 0.0,
                       **{f"m{i + 1}": m for i, m in enumerate(nominal)}}
        self._info = _joint_info(t.model)
        self.JOINTS = tuple(kind for kind, _ in self._info)
        self.JOINT_NAMES = tuple(t.model.names[1:])
        super().__init__(params)
        for k, v in self.params.items():
            if v < 0 or (k == "mass_scale" and v == 0):
                raise ModelError(f"{self.name}: parameter {k} must be {'> 0' if k == 'mass_scale' else '>= 0'}, got {v}")
        # the same model, with this instance's masses and gravity
        model = t.model.copy()
        for i in range(1, model.njoints):
            Y = t.model.inertias[i]
            m = self.params["mass_scale"] * self.params[f"m{i}"]
            ratio = m / Y.mass if Y.mass > 0 else 1.0
            model.inertias[i] = pin.Inertia(m, Y.lever, Y.inertia * ratio)
        model.gravity.linear = self.params["g"] * t.gdir
        self.ee_frame = t.ee_frame if t.ee_frame is not None else model.getFrameId(model.names[-1])
        if self.params["payload"] > 0:  # a point mass held at the end-effector frame
            frame = model.frames[self.ee_frame]
            model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + pin.Inertia(
                self.params["payload"], np.array(frame.placement.translation), np.zeros((3, 3)))
        self.model, self.data = model, model.createData()
        self.damping = np.array(t.damping, float)
        self.planar = _is_planar(model, self._info)

    # ---- construction ------------------------------------------------------------------------
    @staticmethod
    def _split(params: Mapping | None) -> tuple[dict, object]:
        params = dict(params or {})
        gravity = params.pop("gravity", None)
        return params, gravity

    @classmethod
    def _make(cls, model, ee_frame, damping, name, params, gravity) -> "ChainRobot":
        if gravity is not None:
            faults: list[str] = []
            model.gravity.linear = _vec3(gravity, "params.gravity", faults)
            if faults:
                raise ModelError("\n".join(faults))
        g = model.gravity.linear
        gdir = g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.zeros(3)
        return cls(params, template=_Template(model, ee_frame, damping, name, gdir))

    @classmethod
    def from_spec(cls, chain, params: Mapping | None = None) -> "ChainRobot":
        """Build from a chain spec (list of link dicts or ``{links, gravity, ee, name}``).

        ``params``: ``m1..mN``, ``mass_scale``, ``g`` (floats) and optionally ``gravity`` (3,).
        Raises ModelError listing every fault of the spec.
        """
        params, gravity = cls._split(params)
        model, ee_id, damping, name = build_model(chain)
        return cls._make(model, ee_id, damping, name, params, gravity)

    @classmethod
    def from_urdf(cls, path, params: Mapping | None = None, base_dir=None,
                  ee_frame: str | None = None, locked_joints: Mapping[str, float] | None = None) -> "ChainRobot":
        """Build from a URDF file via ``pin.buildModelFromUrdf`` (fixed joints merge into links;
        no meshes are read; a ``continuous`` joint is a revolute joint without position limits,
        one angle coordinate: robots.urdf_source.urdf_model).

        ``path`` is a file (relative to ``base_dir``) or ``example-robot-data:<subpath>``
        (robots.urdf_source). ``ee_frame`` (or ``params['ee_frame']``) names the end-effector
        frame; default the model's last frame. Gravity is Pinocchio's default ``[0, 0, -9.81]``
        unless ``params['gravity']`` is given. ``locked_joints`` {joint name: value} are frozen
        at that value through ``pin.buildReducedModel`` (e.g. a Panda's fingers). The file's
        ``<limit effort velocity lower upper>`` are kept in :attr:`urdf_limits`.
        """
        from pipeline.robots.urdf_source import resolve_urdf, urdf_model

        params, gravity = cls._split(params)
        ee_frame = params.pop("ee_frame", ee_frame)
        file = resolve_urdf(os.fspath(path), base_dir)
        path = os.fspath(file)
        model = urdf_model(file)  # a 'continuous' joint comes back revolute, without position limits
        if locked_joints:
            model = _reduced(model, locked_joints)
        if ee_frame is None:
            fid = len(model.frames) - 1
        elif model.existFrame(ee_frame):
            fid = model.getFrameId(ee_frame)
        else:
            names = [f.name for f in model.frames]
            hint = difflib.get_close_matches(ee_frame, names, n=1)
            raise ModelError(f"urdf: ee_frame '{ee_frame}' not in {path}"
                             + (f" (did you mean '{hint[0]}'?)" if hint else ""))
        name = model.name or os.path.splitext(os.path.basename(path))[0]
        return cls._make(model, fid, np.zeros(model.nv), name, params, gravity)

    @property
    def urdf_limits(self) -> dict[str, np.ndarray]:
        """The model's own limits per joint (from a URDF's ``<limit>``; Pinocchio's defaults,
        which are huge or zero, for a YAML chain): ``torque``, ``velocity``, ``lower``, ``upper``."""
        m = self._template.model
        return {"torque": np.array(m.effortLimit, float), "velocity": np.array(m.velocityLimit, float),
                "lower": np.array(m.lowerPositionLimit, float), "upper": np.array(m.upperPositionLimit, float)}

    def info(self) -> dict:
        out = super().info()
        out.update(gravity=[float(v) for v in self.gravity], ee=f"origin of frame '{self.ee_frame_name}', "
                   + ("x-y plane (2,)" if self.planar else "x, y, z in the base frame (3,), metres"))
        if self.gravity_free():
            out["warnings"] = ["every joint axis is parallel to gravity (or gravity is zero): G(q) = 0, the "
                               "arm moves as if weightless; check params.gravity if that is not intended"]
        return out

    @property
    def gravity(self) -> np.ndarray:
        """Gravity vector (3,) in the world frame, m/s^2."""
        return np.array(self.model.gravity.linear, float)

    @property
    def ee_frame_name(self) -> str:
        return str(self.model.frames[self.ee_frame].name)

    def gravity_free(self) -> bool:
        """True if every joint moves orthogonally to gravity at every configuration: revolute
        axes parallel to gravity (in the neutral pose, with all axes parallel) and no prismatic
        joint along it; then G(q) = 0 and gravity plays no part."""
        g = self.gravity
        if np.linalg.norm(g) == 0:
            return True
        data = self.model.createData()
        pin.forwardKinematics(self.model, data, pin.neutral(self.model))
        gdir = g / np.linalg.norm(g)
        for j in range(1, self.model.njoints):
            kind, axis = self._info[j - 1]
            world_axis = data.oMi[j].rotation @ axis
            along = abs(float(world_axis @ gdir))
            if (kind == "revolute" and along < 1 - 1e-9) or (kind == "prismatic" and along > 1e-9):
                return False
        return True

    def with_params(self, **changes) -> "ChainRobot":
        """The same model with changed masses/gravity (the perturbed plant)."""
        changes, gravity = self._split(changes)
        p = dict(self.params)
        p.update(changes)
        t = self._template
        if gravity is not None:
            faults: list[str] = []
            gv = _vec3(gravity, "params.gravity", faults)
            if faults:
                raise ModelError("\n".join(faults))
            norm = float(np.linalg.norm(gv))
            t = replace(t, gdir=gv / norm if norm > 0 else np.zeros(3))
            p["g"] = norm
        return ChainRobot(p, template=t)

    def parametric_fd(self):
        """Not available: a chain's masses live in the pinocchio.Model its RNEA is transcribed
        from, so each plant compiles its own dynamics."""
        return None

    # ---- symbolic (CasADi) ---------------------------------------------------------------------
    def dynamics_sx(self, q, qd):
        """(D, H, G) as SX from the CasADi RNEA: D by unit-acceleration columns (gravity off)."""
        n, model = self.nq, self.model
        X = _joint_transforms(model, self._info, q)
        zero = ca.DM.zeros(n, 1)
        kw = dict(info=self._info, transforms=X)
        D = ca.horzcat(*[rnea_sx(model, q, zero, ca.DM.eye(n)[:, j], gravity=False, **kw)
                         for j in range(n)])
        H = rnea_sx(model, q, qd, zero, gravity=False, **kw) + ca.DM(self.damping) * qd
        G = rnea_sx(model, q, zero, zero, gravity=True, **kw)
        return D, H, G

    def inverse_dynamics_sx(self, q, qd, qdd):
        """Q = RNEA(q, qd, qdd) + damping qd as one SX pass (half the instructions of D qdd + H + G
        assembled from n + 2 passes; what the collocation transcription differentiates)."""
        X = _joint_transforms(self.model, self._info, q)
        return rnea_sx(self.model, q, qd, qdd, gravity=True, info=self._info, transforms=X) + ca.DM(self.damping) * qd

    def ee_sx(self, q):
        """End-effector position from the transcribed forward kinematics: (2,) or (3,)."""
        model = self.model
        X = _joint_transforms(model, self._info, q)
        frame = model.frames[self.ee_frame]
        chain, j = [], frame.parentJoint
        while j > 0:
            chain.append(j)
            j = model.parents[j]
        R, p = ca.DM.eye(3), ca.DM.zeros(3, 1)
        for j in reversed(chain):  # oMj = oMp * pMj
            Rj, pj = X[j - 1]
            R, p = ca.mtimes(R, Rj), p + ca.mtimes(R, pj)
        x = p + ca.mtimes(R, ca.DM(frame.placement.translation))
        return x[:2] if self.planar else x

    # ---- numeric (Pinocchio) -------------------------------------------------------------------
    def _q(self, x) -> np.ndarray:
        return np.asarray(x, float).reshape(self.nq)

    def D(self, q):
        """Mass matrix (n, n) from pin.crba (upper triangle, symmetrised here)."""
        M = pin.crba(self.model, self.data, self._q(q))
        return np.triu(M) + np.triu(M, 1).T

    def G(self, q):
        """Gravity vector (n,) from pin.computeGeneralizedGravity."""
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, self._q(q)))

    def H(self, q, qd):
        """C(q, qd) qd + damping qd  (n,) = pin.nonLinearEffects - G + damping qd."""
        q, qd = self._q(q), self._q(qd)
        nle = pin.nonLinearEffects(self.model, self.data, q, qd)
        return np.array(nle) - self.G(q) + self.damping * qd

    def forward_dynamics(self, q, qd, Q):
        """qdd (n,) = pin.aba(q, qd, Q - damping qd)."""
        q, qd = self._q(q), self._q(qd)
        return np.array(pin.aba(self.model, self.data, q, qd, self._q(Q) - self.damping * qd))

    def inverse_dynamics(self, q, qd, qdd):
        """Q (n,) = pin.rnea(q, qd, qdd) + damping qd  (15.33)."""
        q, qd = self._q(q), self._q(qd)
        return np.array(pin.rnea(self.model, self.data, q, qd, self._q(qdd))) + self.damping * qd

    def ee(self, q):
        """End-effector position [x, y] (planar chains) or [x, y, z], in metres."""
        pin.forwardKinematics(self.model, self.data, self._q(q))
        pin.updateFramePlacements(self.model, self.data)
        x = np.array(self.data.oMf[self.ee_frame].translation)
        return x[:2] if self.planar else x
