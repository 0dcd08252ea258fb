"""The one robot interface: D(q), H(q, qd), G(q), forward/inverse dynamics, end-effector position,
and the same dynamics as CasADi expressions, all from one symbolic definition.

Model equation (15.33):  Q = D(q) qdd + H(q, qd) + G(q),  with H holding Coriolis, centrifugal
and viscous-damping terms. A perturbed plant is the same class with changed parameters
(:meth:`Robot.with_params`), never a second hand-written model.
"""

from __future__ import annotations

import enum
from functools import cached_property
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from pipeline.spec.faults import ModelError


class Derived(enum.Enum):
    """The PARAMS default of a parameter computed by Robot._derived from the others (I = m l^2)."""

    DERIVED = "derived"


DERIVED = Derived.DERIVED
_PARAMETRIC: dict[type, ca.Function] = {}  # model class -> fd(q, qd, Q, theta)


class Robot:
    """Base class of every model.

    Subclasses define ``PARAMS`` (name -> default, ``None`` meaning required, ``DERIVED`` meaning
    filled by :meth:`_derived` from the others when not given), ``JOINTS`` (tuple of 'revolute' /
    'prismatic'), and implement :meth:`dynamics_sx` and optionally :meth:`ee_sx`.
    Numeric methods take and return numpy arrays of shape ``(n,)`` or ``(n, n)``; SI units,
    radians for revolute joints.
    """

    name: str = "robot"
    PARAMS: Mapping[str, float | Derived | None] = {}
    JOINTS: tuple[str, ...] = ()
    JOINT_NAMES: tuple[str, ...] | None = None
    DESCRIPTION: str = ""

    def __init__(self, params: Mapping[str, float] | None = None):
        given = dict(params or {})
        unknown = sorted(set(given) - set(self.PARAMS))
        if unknown:
            raise ModelError(f"{self.name}: unknown parameter(s) {unknown}; known: {sorted(self.PARAMS)}")
        merged: dict[str, float | None] = {k: v for k, v in self.PARAMS.items() if not isinstance(v, Derived)}
        merged.update(given)
        missing = sorted(k for k, v in merged.items() if v is None)
        if missing:
            raise ModelError(f"{self.name}: missing parameter(s) {missing}")
        self._given = given  # a perturbed plant re-derives what was not given (I = m l^2 follows m)
        values = {k: v for k, v in merged.items() if v is not None}  # all of them: none is missing
        values.update({k: v for k, v in self._derived(values).items() if k not in values})
        self.params = {k: float(values[k]) for k in self.PARAMS}

    # ---- subclass hooks -------------------------------------------------------------------
    def _derived(self, p: dict) -> dict:
        """Values of the ``DERIVED`` parameters from the others (e.g. I = m l^2)."""
        return {}

    def dynamics_sx(self, q: ca.SX, qd: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """Return ``(D, H, G)`` as CasADi expressions: (n,n), (n,1), (n,1)."""
        raise NotImplementedError

    def ee_sx(self, q: ca.SX) -> ca.SX | None:
        """End-effector position [x, y] (or None if the model has none)."""
        return None

    # ---- derived ---------------------------------------------------------------------------
    @property
    def nq(self) -> int:
        return len(self.JOINTS)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.JOINT_NAMES or tuple(f"q{i + 1}" for i in range(self.nq))

    def with_params(self, **changes: float) -> "Robot":
        """The same model with some parameters changed (the perturbed plant)."""
        return type(self)({**self._given, **changes})

    def theta(self) -> np.ndarray:
        """Every parameter's value in PARAMS order (derived ones included): the plant vector of
        :meth:`parametric_fd`."""
        return np.array([self.params[k] for k in self.PARAMS], float)

    def parametric_fd(self) -> ca.Function | None:
        """``fd(q, qd, Q, theta)``: forward dynamics with every parameter symbolic (``theta`` as
        :meth:`theta` orders them), built once per model class, so that plants differing only in
        their parameters share one compiled closed loop and its integrators (sweeps). None for
        models whose dynamics are not written in their parameters (Pinocchio chains)."""
        cls = type(self)
        if cls not in _PARAMETRIC:
            n = self.nq
            theta = ca.SX.sym("theta", len(self.PARAMS))
            sym = object.__new__(cls)
            sym.__dict__.update({k: v for k, v in self.__dict__.items() if k not in ("fn", "_maps")})
            # the symbolic copy holds SX entries where a model holds floats
            sym.params = {k: theta[i] for i, k in enumerate(self.PARAMS)}  # type: ignore[misc]
            q, qd, Q = (ca.SX.sym(s, n) for s in ("q", "qd", "Q"))
            D, H, G = sym.dynamics_sx(q, qd)
            D = ca.SX(D)
            H = ca.reshape(ca.SX(H), n, 1)
            G = ca.reshape(ca.SX(G), n, 1)
            acc = ca.solve(D, Q - H - G) if n > 1 else (Q - H - G) / D
            _PARAMETRIC[cls] = ca.Function("fd_theta", [q, qd, Q, theta], [acc])
        return _PARAMETRIC[cls]

    @cached_property
    def fn(self) -> "_Functions":
        """Compiled CasADi functions, built once per model instance."""
        return _Functions(self)

    @property
    def has_ee(self) -> bool:
        return self.fn.ee is not None

    def mapped(self, name: str, N: int):
        """``fn.<name>.map(N)``, built once per model and N (building a map costs ~0.2 ms)."""
        cache = self.__dict__.setdefault("_maps", {})
        if (name, N) not in cache:
            cache[(name, N)] = getattr(self.fn, name).map(N)
        return cache[(name, N)]

    # ---- numeric API -------------------------------------------------------------------------
    def D(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        return np.array(self.fn.D(q)).reshape(self.nq, self.nq)

    def H(self, q: Sequence[float] | np.ndarray, qd: Sequence[float] | np.ndarray) -> np.ndarray:
        return np.array(self.fn.H(q, qd)).reshape(self.nq)

    def G(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        return np.array(self.fn.G(q)).reshape(self.nq)

    def C(self, q, qd) -> np.ndarray:
        """C(q, qd) with H = C qd (Christoffel form plus viscous damping)."""
        return np.array(self.fn.C(q, qd)).reshape(self.nq, self.nq)

    def forward_dynamics(self, q, qd, Q) -> np.ndarray:
        """qdd = D^-1 (Q - H - G)."""
        return np.array(self.fn.fd(q, qd, Q)).reshape(self.nq)

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """Q = D qdd + H + G  (15.33)."""
        return np.array(self.fn.id(q, qd, qdd)).reshape(self.nq)

    def ee(self, q) -> np.ndarray:
        if self.fn.ee is None:
            raise ModelError(f"{self.name} has no end-effector")
        return np.array(self.fn.ee(q)).reshape(-1)

    def describe(self) -> str:
        ps = ", ".join(f"{k}={v:g}" for k, v in self.params.items())
        return f"{self.name}({ps})"

    def info(self) -> dict:
        """What the report states about the model: joints, their kinds, the end effector."""
        out: dict = {"joints": list(self.joint_names), "kinds": list(self.JOINTS)}
        if self.has_ee:
            dim = self._ee_dim()
            out["ee"] = "end of the last link, " + {2: "x-y plane (2,)", 3: "x, y, z (3,)"}.get(dim, f"({dim},)")
        return out

    def _ee_dim(self) -> int:
        return int(np.asarray(self.ee(np.zeros(self.nq))).size)


class _Functions:
    """CasADi Functions of a model: D, H, G, fd, id, ode (state x = [q; qd]), ee."""

    def __init__(self, robot: Robot):
        n = robot.nq
        q, qd, qdd, Q = (ca.SX.sym(s, n) for s in ("q", "qd", "qdd", "Q"))
        D, H, G = robot.dynamics_sx(q, qd)
        D = ca.SX(D)
        H = ca.reshape(ca.SX(H), n, 1)
        G = ca.reshape(ca.SX(G), n, 1)
        acc = ca.solve(D, Q - H - G) if n > 1 else (Q - H - G) / D
        self.D = ca.Function("D", [q], [D])
        self.H = ca.Function("H", [q, qd], [H])
        self.G = ca.Function("G", [q], [G])
        self.fd = ca.Function("fd", [q, qd, Q], [acc])
        self.id = ca.Function("id", [q, qd, qdd], [ca.mtimes(D, qdd) + H + G])
        x = ca.vertcat(q, qd)
        self.ode = ca.Function("ode", [x, Q], [ca.vertcat(qd, acc)], ["x", "u"], ["xdot"])
        # C(q, qd) of (15.65) from the Christoffel symbols of D, plus the viscous terms of H, so
        # that H = C qd holds exactly (used by the modified PD law (15.97)).
        dD = [ca.jacobian(D, q[k]) if n == 1 else ca.reshape(ca.jacobian(ca.vec(D), q[k]), n, n)
              for k in range(n)]
        C = ca.SX.zeros(n, n)
        for i in range(n):
            for j in range(n):
                C[i, j] = sum(0.5 * (dD[k][i, j] + dD[j][i, k] - dD[i][j, k]) * qd[k] for k in range(n))
        C = C + ca.jacobian(H - ca.mtimes(C, qd), qd)
        self.C = ca.Function("C", [q, qd], [C])
        ee = robot.ee_sx(q)
        self.ee = None if ee is None else ca.Function("ee", [q], [ee])
        self.sym = dict(q=q, qd=qd, Q=Q, D=D, H=H, G=G, acc=acc)
