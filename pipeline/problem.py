"""Problem files: pydantic schema, safe loading, and every fault reported at once with its key path.

Loading is ``yaml.safe_load`` (tags such as ``!!python/object`` are refused, never executed) into
models that forbid unknown keys. Faults come back as ``FILE: dotted.key: message (got VALUE)``.
"""

from __future__ import annotations

import difflib
import hashlib
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import (BaseModel, BeforeValidator, ConfigDict, Field, ValidationError,
                      model_validator)

from pipeline.config import DEFAULT_CONFIG, Config, deep_merge
from pipeline.errors import InfeasibleError, InputError, ModelError
from pipeline.units import parse_quantity

Quantity = Annotated[float, BeforeValidator(parse_quantity)]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# ---- robot, task, perturbation -------------------------------------------------------------------
class RobotSpec(Strict):
    model: str = Field(description="textbook model name, 'chain' or 'urdf'")
    params: dict[str, Quantity] = {}
    torque_limits: list[Annotated[Quantity, Field(gt=0)]] | None = None
    chain: list[dict[str, Any]] | dict[str, Any] | None = None  # links, or {links, gravity, ee, name}
    urdf: str | None = None


class StateSpec(Strict):
    q: list[Quantity]
    qd: list[Quantity] | None = None


class TaskSpec(Strict):
    start: StateSpec
    goal: StateSpec


class PerturbationSpec(Strict):
    params: dict[str, Quantity] = {}
    description: str = ""


# ---- stages ---------------------------------------------------------------------------------------
class OptimalSpec(Strict):
    cubic: bool = True
    baselines: list[Literal["toppra", "ruckig"]] = []


class SetpointSpec(Strict):
    q: list[Quantity]
    until: Annotated[float, Field(gt=0)]


class ReferenceSpec(Strict):
    """A given (not optimised) desired motion: a rest-to-rest cubic of the task, or a sequence
    of constant set points (regulation)."""

    kind: Literal["cubic", "setpoints"]
    duration: Annotated[float, Field(gt=0)] | None = None
    setpoints: list[SetpointSpec] | None = None

    @model_validator(mode="after")
    def _fields(self):
        if self.kind == "cubic" and self.duration is None:
            raise ValueError("kind 'cubic' needs a duration")
        if self.kind == "setpoints":
            if not self.setpoints:
                raise ValueError("kind 'setpoints' needs a list of setpoints")
            t = [sp.until for sp in self.setpoints]
            if any(b <= a for a, b in zip(t, t[1:])):
                raise ValueError(f"setpoints must have increasing 'until' times, got {t}")
        return self


class ReplaySpec(Strict):
    plant: Literal["perturbed", "nominal"] = "perturbed"


class ControllerSpec(Strict):
    name: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    law: Literal["ctc", "pd", "ff_pd", "modified_pd", "pid"]
    omega: Annotated[float, Field(gt=0)] | list[Annotated[float, Field(gt=0)]] | None = None
    xi: Annotated[float, Field(ge=0)] | list[Annotated[float, Field(ge=0)]] | None = None
    kP: Annotated[float, Field(ge=0)] | list[Annotated[float, Field(ge=0)]] | None = None
    kD: Annotated[float, Field(ge=0)] | list[Annotated[float, Field(ge=0)]] | None = None
    kI: Annotated[float, Field(ge=0)] | list[Annotated[float, Field(ge=0)]] | None = None
    saturate: bool = False

    @model_validator(mode="after")
    def _gains(self):
        by_freq = self.omega is not None or self.xi is not None
        by_gain = self.kP is not None or self.kD is not None
        if by_freq and by_gain:
            raise ValueError("give either omega/xi or kP/kD, not both")
        if not by_freq and not by_gain:
            raise ValueError("give omega and xi (15.40)-(15.41), or kP and kD")
        if by_freq and (self.omega is None or self.xi is None):
            raise ValueError("omega and xi go together")
        if self.law == "pid" and self.kI is None:
            raise ValueError("law 'pid' needs kI")
        return self


class TrackSpec(Strict):
    controllers: list[ControllerSpec] = Field(min_length=1)
    plant: Literal["perturbed", "nominal"] = "perturbed"
    initial_error: list[Quantity] | None = None
    initial_error_qd: list[Quantity] | None = None


class StagesSpec(Strict):
    optimal: OptimalSpec | None = None
    reference: ReferenceSpec | None = None
    replay: ReplaySpec | None = None
    track: TrackSpec | None = None
    analysis: list[dict[str, Any]] | None = None


class Problem(Strict):
    title: str
    source: str
    notes: list[str] = []
    assumptions: list[str] = []
    robot: RobotSpec | None = None
    task: TaskSpec | None = None
    perturbation: PerturbationSpec = PerturbationSpec()
    stages: StagesSpec
    config: dict[str, Any] = {}


# ---- loading ---------------------------------------------------------------------------------------
class LoadedProblem:
    """A validated problem with its resolved config and built robots.

    Attributes
    ----------
    id : str            file stem, names the results folder
    spec : Problem      the validated file
    config : Config     configs/default.yaml merged under spec.config
    robot, plant        nominal model and perturbed plant (None for pure analysis problems)
    q0, qd0, qf, qdf    task boundary states, shape (n,)
    limits              torque limits, shape (n,) or None
    input_hash          sha256 of the problem and config texts
    """

    def __init__(self, path: Path, spec: Problem, config: Config, robot, plant, input_hash: str,
                 resolved: dict):
        self.path, self.id, self.spec, self.config = path, path.stem, spec, config
        self.robot, self.plant, self.input_hash, self.resolved = robot, plant, input_hash, resolved
        self.limits = None if spec.robot is None or spec.robot.torque_limits is None else \
            np.asarray(spec.robot.torque_limits, float)
        if spec.task is not None and robot is not None:
            n = robot.nq
            self.q0 = np.asarray(spec.task.start.q, float)
            self.qf = np.asarray(spec.task.goal.q, float)
            self.qd0 = np.asarray(spec.task.start.qd or [0.0] * n, float)
            self.qdf = np.asarray(spec.task.goal.qd or [0.0] * n, float)

    @property
    def x0(self):
        return np.concatenate([self.q0, self.qd0])

    @property
    def xf(self):
        return np.concatenate([self.qf, self.qdf])


def _key(loc) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _fields_at(model: type[BaseModel], loc) -> list[str]:
    """Field names of the sub-model addressed by ``loc`` (for 'did you mean')."""
    cur: Any = model
    for part in loc:
        if isinstance(part, int) or not (isinstance(cur, type) and issubclass(cur, BaseModel)):
            continue
        f = cur.model_fields.get(part)
        if f is None:
            return []
        ann = f.annotation
        for cand in (ann, *getattr(ann, "__args__", ())):
            for c in (cand, *getattr(cand, "__args__", ())):
                if isinstance(c, type) and issubclass(c, BaseModel):
                    cur = c
                    break
    return list(cur.model_fields) if isinstance(cur, type) and issubclass(cur, BaseModel) else []


def _short(v) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _pydantic_faults(err: ValidationError, model=Problem) -> list[tuple[str, str]]:
    faults = []
    for e in err.errors():
        loc = tuple(p for p in e["loc"] if not (isinstance(p, str) and (
            p.startswith("function-") or p in ("float", "int", "str", "list[...]", "constrained-float")
            or "[" in p and p.endswith("]") and not p.startswith("["))))
        key, typ, ctx = _key(loc), e["type"], e.get("ctx", {})
        if typ == "extra_forbidden":
            hint = difflib.get_close_matches(str(loc[-1]), _fields_at(model, loc[:-1]), n=1)
            msg = "unknown key" + (f", did you mean '{hint[0]}'?" if hint else "")
            allowed = _fields_at(model, loc[:-1])
            if not hint and allowed:
                msg += f" (allowed: {', '.join(allowed)})"
        elif typ == "missing":
            msg = "required key is missing"
        elif typ == "greater_than":
            msg = f"must be > {ctx.get('gt')} (got {_short(e.get('input'))})"
        elif typ == "greater_than_equal":
            msg = f"must be >= {ctx.get('ge')} (got {_short(e.get('input'))})"
        elif typ in ("value_error",):
            msg = f"{str(ctx.get('error', e['msg']))} (got {_short(e.get('input'))})" \
                if loc and not isinstance(e.get("input"), dict) else str(ctx.get("error", e["msg"]))
        else:
            msg = f"{e['msg'][0].lower()}{e['msg'][1:]} (got {_short(e.get('input'))})"
        faults.append((key, msg))
    # one union field can fail in several branches: keep the first message per key
    seen, out = set(), []
    for k, m in faults:
        if k not in seen:
            seen.add(k)
            out.append((k, m))
    return out


def read_yaml(path: Path) -> Any:
    """Safe-load a YAML file; raise InputError with a one-line message for unreadable text."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(str(path), [("", "file not found")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(str(path), [("", f"cannot read file ({exc})")]) from None
    try:
        return yaml.safe_load(text), text
    except yaml.constructor.ConstructorError as exc:
        tag = getattr(exc, "problem", "") or ""
        where = f" at line {exc.problem_mark.line + 1}" if exc.problem_mark else ""
        raise InputError(str(path), [("", f"YAML tag refused{where}: {tag} (only plain data is accepted)")]) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        raise InputError(str(path), [("", f"not valid YAML: {where}{getattr(exc, 'problem', exc)}")]) from None


def load_problem(path: str | Path, config_path: str | Path | None = None) -> LoadedProblem:
    """Load, validate and resolve a problem file. Raises InputError listing every fault."""
    path = Path(path)
    data, text = read_yaml(path)
    if data is None:
        raise InputError(str(path), [("", "file is empty (expected a mapping with title, source, stages ...)")])
    if not isinstance(data, dict):
        raise InputError(str(path), [("", f"top level must be a mapping of keys, got a YAML {type(data).__name__}")])
    try:
        spec = Problem.model_validate(data)
    except ValidationError as exc:
        raise InputError(str(path), _pydantic_faults(exc)) from None

    cfg_path = Path(config_path) if config_path else DEFAULT_CONFIG
    cfg_data, cfg_text = read_yaml(cfg_path)
    merged = deep_merge(cfg_data or {}, spec.config)
    try:
        config = Config.model_validate(merged)
    except ValidationError as exc:
        faults = [("config." + k if k else "config", m) for k, m in _pydantic_faults(exc, Config)]
        raise InputError(str(path), faults) from None

    faults: list[tuple[str, str]] = []
    robot = plant = None
    if spec.robot is not None:
        robot, plant = _build_robots(spec, path, faults)
    if spec.task is not None and spec.robot is None:
        faults.append(("task", "a task needs a robot"))
    if robot is not None and spec.task is not None:
        _check_task(spec, robot, faults)
        _check_inertia(spec, robot, plant, faults)
    st = spec.stages
    if any(getattr(st, k) is not None for k in ("optimal", "reference", "replay", "track")):
        for need in ("robot", "task"):
            if getattr(spec, need) is None:
                faults.append((need, "required by the stages optimal/reference/replay/track"))
    if (st.replay is not None or st.track is not None) and (st.optimal is None) == (st.reference is None):
        faults.append(("stages", "replay/track need exactly one plan: stages.optimal or stages.reference"))
    if st.track is not None and robot is not None:
        for k in ("initial_error", "initial_error_qd"):
            v = getattr(st.track, k)
            if v is not None and len(v) != robot.nq:
                faults.append((f"stages.track.{k}", f"needs {robot.nq} value(s), one per joint (got {len(v)})"))
        for i, c in enumerate(st.track.controllers):
            for g in ("omega", "xi", "kP", "kD", "kI"):
                v = getattr(c, g)
                if isinstance(v, list) and len(v) != robot.nq:
                    faults.append((f"stages.track.controllers[{i}].{g}", f"needs {robot.nq} value(s) (got {len(v)})"))
            if c.saturate and spec.robot.torque_limits is None:
                faults.append((f"stages.track.controllers[{i}].saturate", "needs robot.torque_limits"))
    if st.reference is not None and st.reference.setpoints and robot is not None:
        for i, sp in enumerate(st.reference.setpoints):
            if len(sp.q) != robot.nq:
                faults.append((f"stages.reference.setpoints[{i}].q", f"needs {robot.nq} value(s) (got {len(sp.q)})"))
    if spec.robot is not None and spec.robot.torque_limits is None and spec.stages.optimal is not None:
        faults.append(("robot.torque_limits", "required by the optimal stage"))
    if spec.stages.analysis is not None:
        from pipeline.analysis_spec import validate_items

        faults += validate_items(spec.stages.analysis)
    if not any(getattr(spec.stages, s) is not None for s in StagesSpec.model_fields):
        faults.append(("stages", "no stage to run (give optimal, reference, replay, track or analysis)"))
    if faults:
        infeasible = all(m.startswith("infeasible") for _, m in faults)
        raise (InfeasibleError if infeasible else InputError)(str(path), faults)
    if robot is not None and spec.task is not None and spec.robot.torque_limits is not None:
        _check_holding(spec, robot, path)

    digest = hashlib.sha256(text.encode() + b"\0" + cfg_text.encode()).hexdigest()
    resolved = {"problem": spec.model_dump(mode="json"), "config": config.model_dump(mode="json")}
    return LoadedProblem(path, spec, config, robot, plant, digest, resolved)


def _build_robots(spec: Problem, path: Path, faults):
    from pipeline.robots import MODEL_NAMES, build_robot

    r = spec.robot
    if r.model not in MODEL_NAMES:
        hint = difflib.get_close_matches(r.model, MODEL_NAMES, n=1)
        faults.append(("robot.model", f"unknown model {r.model!r}" + (f", did you mean '{hint[0]}'?" if hint
                                                                      else f" (known: {', '.join(MODEL_NAMES)})")))
        return None, None
    key = {"urdf": "robot.urdf", "chain": "robot.chain"}.get(r.model, "robot.params")
    bad = _physical_faults(r.params, "robot.params")
    if bad:
        faults.extend(bad)
        return None, None
    try:
        robot = build_robot(r.model, r.params, chain=r.chain, urdf=r.urdf, base_dir=path.parent)
    except ModelError as exc:
        faults.extend((key, line) for line in str(exc).splitlines() if line.strip())
        return None, None
    for k in spec.perturbation.params:
        if k not in robot.params:
            hint = difflib.get_close_matches(k, list(robot.params), n=1)
            faults.append((f"perturbation.params.{k}", "not a parameter of the model" +
                           (f", did you mean '{hint[0]}'?" if hint else f" (known: {', '.join(robot.params)})")))
    bad = _physical_faults(spec.perturbation.params, "perturbation.params")
    faults.extend(bad)
    try:
        plant = None if bad else robot.with_params(
            **{k: v for k, v in spec.perturbation.params.items() if k in robot.params})
    except ModelError as exc:
        faults.extend(("perturbation.params", line) for line in str(exc).splitlines() if line.strip())
        plant = None
    n = robot.nq
    if r.torque_limits is not None and len(r.torque_limits) != n:
        faults.append(("robot.torque_limits", f"needs {n} value(s), one per joint (got {len(r.torque_limits)})"))
    return robot, plant


# masses, lengths and inertias must be physical; springs and dampers must not feed energy in
_POSITIVE = ("m", "l")          # names starting with these (m, m1, l2, ...) must be > 0
_NONNEGATIVE = ("I", "r", "c", "k", "mass_scale")


def _physical_faults(params: dict, prefix: str) -> list[tuple[str, str]]:
    out = []
    for k, v in params.items():
        base = k.rstrip("0123456789")
        if base in _POSITIVE and not v > 0:
            out.append((f"{prefix}.{k}", f"must be > 0 (got {v:g})"))
        elif base in _NONNEGATIVE and not v >= 0:
            out.append((f"{prefix}.{k}", f"must be >= 0 (got {v:g})"))
    return out


def _check_inertia(spec: Problem, robot, plant, faults):
    """D(q) must be symmetric positive definite at the start and the goal, for model and plant."""
    for who, r in (("robot.params", robot), ("perturbation.params", plant)):
        if r is None:
            continue
        for side in ("start", "goal"):
            q = getattr(spec.task, side).q
            if len(q) != r.nq:
                continue
            ev = np.linalg.eigvalsh(0.5 * (r.D(q) + r.D(q).T))
            if not np.all(ev > 0):
                faults.append((who, f"inertia matrix D(q) is not positive definite at the {side} "
                                    f"(eigenvalues {np.round(ev, 6).tolist()})"))


def _check_task(spec: Problem, robot, faults):
    n = robot.nq
    for side in ("start", "goal"):
        st = getattr(spec.task, side)
        for name in ("q", "qd"):
            v = getattr(st, name)
            if v is not None and len(v) != n:
                faults.append((f"task.{side}.{name}", f"needs {n} value(s), one per joint (got {len(v)})"))
    s, g = spec.task.start, spec.task.goal
    if len(s.q) == len(g.q) and np.allclose(s.q, g.q, rtol=0, atol=1e-12) and \
            np.allclose(s.qd or [0] * n, g.qd or [0] * n, rtol=0, atol=1e-12):
        faults.append(("task.goal", f"equals the start, nothing to move (got q={list(g.q)})"))


def _check_holding(spec: Problem, robot, path: Path):
    """A rest state needs |G_i(q)| <= limit_i, or the arm cannot even hold it (15.33 with qd=qdd=0)."""
    lim = np.asarray(spec.robot.torque_limits, float)
    faults = []
    for side in ("start", "goal"):
        st = getattr(spec.task, side)
        if st.qd is not None and np.any(np.abs(st.qd) > 0):
            continue
        G = robot.G(st.q)
        for i in range(robot.nq):
            if abs(G[i]) > lim[i]:
                faults.append((f"robot.torque_limits[{i}]",
                               f"infeasible: holding torque at the {side} is |G{i + 1}| = {abs(G[i]):.6g} > limit "
                               f"(got {lim[i]:g})"))
    if faults:
        raise InfeasibleError(str(path), faults)
