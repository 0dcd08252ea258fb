"""Loading a problem: safe YAML, the schema, the config merged under it, the robots built, and
every fault reported at once as ``FILE: dotted.key: message (got VALUE)``.

It sits above spec, robots and chapter, which it ties together (the schema alone cannot know a
robot's parameter names or the chapter's checks).

A problem comes from a file path, the name of a shipped problem (``exercise_06``) or a dict.
Nothing in a file is executed (spec.yaml_io); unknown keys are errors with a "did you mean".
"""

from __future__ import annotations

import difflib
import hashlib
import json
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
from pydantic import BaseModel, ValidationError

from pipeline.spec.config import Config, deep_merge
from pipeline.spec.faults import InfeasibleError, InputError, ModelError, validation_faults
from pipeline.spec.resources import default_config, shipped_problem
from pipeline.spec.schema import Problem, RobotSpec, StagesSpec, SweepSpec, TaskSpec
from pipeline.spec.text import control_character_faults
from pipeline.spec.yaml_io import read_yaml

if TYPE_CHECKING:
    from pipeline.robots.robot import Robot


class LoadedProblem:
    """A validated problem with its resolved config and built robots.

    Attributes
    ----------
    id : str            names the results folder (the file stem, or the dict's ``id``)
    path : str          where it came from (a file, or ``<dict>``), used in messages
    spec : Problem      the validated file
    config : Config     configs/default.yaml merged under spec.config
    robot, plant        nominal model and perturbed plant (None for pure analysis problems)
    q0, qd0, qf, qdf    task boundary states, shape (n,)
    limits              torque limits, shape (n,) or None
    input_hash          sha256 of the problem and config texts
    """

    def __init__(self, path: Path | str, spec: Problem, config: Config, robot, plant, input_hash: str,
                 resolved: dict, id: str | None = None):
        self.path, self.spec, self.config = path, spec, config
        self.id = id if id is not None else Path(str(path)).stem
        self.robot, self.plant, self.input_hash, self.resolved = robot, plant, input_hash, resolved
        self.limits, self.limit_sources = torque_limits(spec, robot)
        (self.velocity_limits, self.velocity_limit_sources, self.position_limits,
         self.position_limit_sources) = state_limits(spec, robot)
        if spec.task is not None and robot is not None:
            n = robot.nq
            self.q0 = np.asarray(spec.task.start.q, float)
            self.qf = np.asarray(spec.task.goal.q, float)
            self.qd0 = np.asarray(spec.task.start.qd or [0.0] * n, float)
            self.qdf = np.asarray(spec.task.goal.qd or [0.0] * n, float)

    @property
    def x0(self) -> np.ndarray:
        return np.concatenate([self.q0, self.qd0])

    @property
    def xf(self) -> np.ndarray:
        return np.concatenate([self.qf, self.qdf])

    def __repr__(self) -> str:
        return f"<problem {self.id}: {self.spec.title[:60]!r}>"


# the track stage's summary.json keeps these beside the controllers' entries (pipeline.stages.track)
RESERVED_RUN_NAMES = frozenset({"plant", "x0", "settle", "timing", "margin_tradeoff", "open_loop"})


def torque_limits(spec: Problem, robot) -> tuple[np.ndarray | None, list[str]]:
    """Torque limits per joint, and where each comes from: the problem file, else the URDF's
    ``<limit effort>`` (a value of 0 there means "not given")."""
    if spec.robot is None or robot is None:
        return None, []
    given = spec.robot.torque_limits
    if given is not None:
        return np.asarray(given, float), ["problem file"] * len(given)
    urdf = getattr(robot, "urdf_limits", None) if spec.robot.model == "urdf" else None
    if urdf is not None and np.all(urdf["torque"] > 0):
        return np.asarray(urdf["torque"], float), ["URDF <limit effort>"] * robot.nq
    return None, []


def state_limits(spec: Problem, robot):
    """(velocity limits (n,) or None, their sources, position limits (n, 2) or None, sources):
    the problem file's, else a URDF's ``<limit velocity lower upper>``."""
    if spec.robot is None or robot is None:
        return None, [], None, []
    urdf = getattr(robot, "urdf_limits", None) if spec.robot.model == "urdf" else None
    vel, vsrc = None, []
    if spec.robot.velocity_limits is not None:
        vel, vsrc = np.asarray(spec.robot.velocity_limits, float), ["problem file"] * robot.nq
    elif urdf is not None and np.all(urdf["velocity"] > 0):
        vel, vsrc = np.asarray(urdf["velocity"], float), ["URDF <limit velocity>"] * robot.nq
    pos, psrc = None, []
    if spec.robot.position_limits is not None:
        pos, psrc = np.asarray(spec.robot.position_limits, float), ["problem file"] * robot.nq
    elif urdf is not None and np.all(urdf["lower"] < urdf["upper"]) and np.all(np.abs(urdf["upper"]) < 1e10):
        pos, psrc = np.column_stack([urdf["lower"], urdf["upper"]]), ["URDF <limit lower upper>"] * robot.nq
    return vel, vsrc, pos, psrc


def fields_at(model: type[BaseModel], loc) -> list[str]:
    """Field names of the sub-model addressed by ``loc`` (for "did you mean")."""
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


def resolve_source(source: str | Path | Traversable) -> Path | Traversable:
    """A path that exists, or the shipped problem of that name (KeyError with did-you-mean)."""
    if isinstance(source, Path) or not isinstance(source, str):
        return source
    p = Path(source)
    if p.exists() or p.suffix in (".yaml", ".yml") or "/" in source or "\\" in source:
        return p
    return shipped_problem(source)


def load_problem(source: str | Path | Traversable | Mapping, config_path: str | Path | None = None, *,
                 id: str | None = None) -> LoadedProblem:
    """Load, validate and resolve a problem. Raises InputError listing every fault.

    Parameters
    ----------
    source : path, shipped problem name, or mapping
        A problem file, the name of a shipped problem (``'exercise_06'``), or the document itself.
    config_path : path, optional
        Numerical settings replacing configs/default.yaml (the problem's ``config:`` still wins).
    id : str, optional
        Names the results folder; default the file stem (``'problem'`` for a mapping).
    """
    if isinstance(source, Mapping):
        data, where = dict(source), "<dict>"
        text = json.dumps(data, sort_keys=True, default=str)
        id = id or "problem"
    else:
        try:
            path = resolve_source(source)
        except KeyError as exc:
            raise InputError(str(source), [("", exc.args[0])]) from None
        data, text = read_yaml(path)
        where = str(path)
    if data is None:
        raise InputError(where, [("", "file is empty (expected a mapping with title, source, stages ...)")])
    if not isinstance(data, dict):
        raise InputError(where, [("", f"top level must be a mapping of keys, got a YAML {type(data).__name__}")])
    text_faults = control_character_faults(data)  # reported with the schema's faults, all at once
    try:
        spec = Problem.model_validate(data)
    except ValidationError as exc:
        raise InputError(where, text_faults + validation_faults(exc, lambda loc: fields_at(Problem, loc))) from None
    if text_faults:
        raise InputError(where, text_faults)
    config, cfg_text = _config(spec, config_path, where)
    problem_id = id or Path(where).stem
    robot, plant = _validate(spec, where, data)
    digest = hashlib.sha256(text.encode() + b"\0" + cfg_text.encode()).hexdigest()
    resolved = {"problem": spec.model_dump(mode="json"), "config": config.model_dump(mode="json")}
    return LoadedProblem(where, spec, config, robot, plant, digest, resolved, id=problem_id)


def _config(spec: Problem, config_path, where: str) -> tuple[Config, str]:
    """configs/default.yaml (or ``config_path``) with the problem's ``config:`` merged over it."""
    cfg_file = Path(config_path) if config_path else default_config()
    cfg_data, cfg_text = read_yaml(cfg_file)
    if not isinstance(cfg_data, dict):
        raise InputError(str(cfg_file), [("", "a config file is a mapping of sections (optimal, simulate, report)")])
    if control_character_faults(cfg_data):
        raise InputError(str(cfg_file), control_character_faults(cfg_data))
    try:
        return Config.model_validate(deep_merge(cfg_data, spec.config)), cfg_text
    except ValidationError as exc:
        faults = validation_faults(exc, lambda loc: fields_at(Config, loc), prefix="config")
        raise InputError(where, faults) from None


def _validate(spec: Problem, where: str, data: dict | None = None):
    """Cross-field checks that need the built robot; InputError (or InfeasibleError) with all faults."""
    faults: list[tuple[str, str]] = []
    robot = plant = None
    if data is not None:
        _param_unit_faults(data, faults)
    if spec.robot is not None and not faults:
        robot, plant = _build_robots(spec, spec.robot, Path(where), faults)
    if robot is not None and data is not None:
        _joint_unit_faults(data, robot, faults)
    if spec.task is not None and spec.robot is None:
        faults.append(("task", "a task needs a robot"))
    if robot is not None and spec.task is not None:
        opt = spec.stages.optimal
        if _check_task(spec.task, robot, faults) and opt is not None and opt.margin_tradeoff is not None:
            faults.append(("stages.optimal.margin_tradeoff", "the goal is the start: T* = 0 with every margin, "
                           "there is nothing to trade off (remove margin_tradeoff)"))
        _check_inertia(spec, robot, plant, faults)
        if not faults:
            _check_task_within_limits(spec, robot, faults)
    _check_stages(spec, robot, faults)
    if spec.sweep is not None:
        _check_sweep(spec, spec.sweep, robot, faults)
    if faults:
        infeasible = all(m.startswith("infeasible") for _, m in faults)
        raise (InfeasibleError if infeasible else InputError)(where, faults)
    if robot is not None and spec.task is not None and torque_limits(spec, robot)[0] is not None:
        _check_holding(spec, robot, where)
    return robot, plant


def _check_stages(spec: Problem, robot, faults) -> None:
    st = spec.stages
    if any(getattr(st, k) is not None for k in ("optimal", "reference", "replay", "track")):
        for need in ("robot", "task"):
            if getattr(spec, need) is None:
                faults.append((need, "required by the stages optimal/reference/replay/track"))
    if (st.replay is not None or st.track is not None) and (st.optimal is None) == (st.reference is None):
        faults.append(("stages", "replay/track need exactly one plan: stages.optimal or stages.reference"))
    for name in ("replay", "track"):
        if robot is not None and getattr(getattr(st, name), "engine", None) == "mujoco":
            from pipeline.sim.mujoco_plant import refusal  # imports mujoco: only when asked for

            why = refusal(robot)
            if why:
                faults.append((f"stages.{name}.engine", why))
    if st.track is not None and robot is not None:
        for k in ("initial_error", "initial_error_qd"):
            v = getattr(st.track, k)
            if v is not None and len(v) != robot.nq:
                faults.append((f"stages.track.{k}", f"needs {robot.nq} value(s), one per joint (got {len(v)})"))
        first: dict[str, int] = {}
        for i, c in enumerate(st.track.controllers):
            if c.name in first:
                faults.append((f"stages.track.controllers[{i}].name",
                               f"duplicate of controllers[{first[c.name]}] (got {c.name!r})"))
            first.setdefault(c.name, i)
            if c.name in RESERVED_RUN_NAMES:
                faults.append((f"stages.track.controllers[{i}].name",
                               f"{c.name!r} names a figure of the track stage's summary; choose another name"))
            for g in ("omega", "xi", "kP", "kD", "kI"):
                v = getattr(c, g)
                if isinstance(v, list) and len(v) != robot.nq:
                    faults.append((f"stages.track.controllers[{i}].{g}", f"needs {robot.nq} value(s) (got {len(v)})"))
            if c.saturate and torque_limits(spec, robot)[0] is None:
                faults.append((f"stages.track.controllers[{i}].saturate", "needs robot.torque_limits"))
    if st.reference is not None and st.reference.setpoints and robot is not None:
        for i, sp in enumerate(st.reference.setpoints):
            if len(sp.q) != robot.nq:
                faults.append((f"stages.reference.setpoints[{i}].q", f"needs {robot.nq} value(s) (got {len(sp.q)})"))
    if spec.robot is not None and robot is not None and torque_limits(spec, robot)[0] is None and st.optimal is not None:
        faults.append(("robot.torque_limits", "required by the optimal stage" +
                       (" (the URDF gives no <limit effort> for every joint)" if spec.robot.model == "urdf" else "")))
    if st.analysis is not None:
        from pipeline.spec.analysis_items import validate_items

        bad = validate_items(st.analysis)
        faults += bad
        if not bad:
            faults += _item_size_faults(st.analysis, robot)
    if spec.chapter.misprints:
        from pipeline.chapter.registry import argument_faults, check_names, resolved_faults

        known = check_names()
        for i, m in enumerate(spec.chapter.misprints):
            if m.check not in known:
                hint = difflib.get_close_matches(m.check, known, n=1)
                faults.append((f"chapter.misprints[{i}].check", f"unknown check {m.check!r}" +
                               (f", did you mean '{hint[0]}'?" if hint else f" (known: {', '.join(known)})")))
            else:
                bad = [(f"chapter.misprints[{i}].args", msg) for msg in argument_faults(m.check, dict(m.args))]
                if not bad and not faults:  # the data the check takes from the problem must fit it too
                    from types import SimpleNamespace

                    bad = [(f"chapter.misprints[{i}]", msg) for msg in
                           resolved_faults(SimpleNamespace(spec=spec, robot=robot), m.check, dict(m.args))]
                faults += bad
    if not any(getattr(st, s) is not None for s in StagesSpec.model_fields):
        faults.append(("stages", "no stage to run (give optimal, reference, replay, track or analysis)"))


def _did_you_mean(name: str, known: list[str]) -> str:
    hint = difflib.get_close_matches(name, known, n=1)
    return f", did you mean '{hint[0]}'?" if hint else f" (known: {', '.join(known) or 'none'})"


def _check_sweep(spec: Problem, sw: SweepSpec, robot: Robot | None, faults: list[tuple[str, str]]) -> None:
    """The sweep's parameters are the model's, its gain grid names the track controllers' settings."""
    st = spec.stages
    if robot is None or spec.robot is None or spec.task is None or (st.optimal is None) == (st.reference is None):
        faults.append(("sweep", "needs a robot, a task and exactly one plan (stages.optimal or stages.reference)"))
        return
    if st.replay is None and st.track is None:
        faults.append(("sweep", "needs stages.replay or stages.track to simulate the sampled plants"))
    for k in sw.params:
        if k not in robot.params:
            faults.append((f"sweep.params.{k}", "not a parameter of the model" + _did_you_mean(k, list(robot.params))))
    ctrls = {c.name: c for c in (st.track.controllers if st.track is not None else [])}
    for name, settings in sw.gains.items():
        if name not in ctrls:
            faults.append((f"sweep.gains.{name}", "not a controller of stages.track" + _did_you_mean(name, list(ctrls))))
            continue
        used = [g for g in ("omega", "xi", "kP", "kD", "kI") if getattr(ctrls[name], g) is not None]
        for g in settings:
            if g not in used:
                faults.append((f"sweep.gains.{name}.{g}", f"not a setting controller {name!r} gives" +
                               _did_you_mean(g, used)))
            elif g in ("omega", "kP") and 0 in settings[g]:
                faults.append((f"sweep.gains.{name}.{g}", f"must be > 0 (got {settings[g]})"))
    for name in sw.success.controllers or []:
        if name not in ctrls:
            faults.append(("sweep.success.controllers", f"unknown controller {name!r}" + _did_you_mean(name, list(ctrls))))
    if sw.success.peak_torque_ratio is not None and spec.robot.torque_limits is None:
        faults.append(("sweep.success.peak_torque_ratio", "needs robot.torque_limits"))


def _item_size_faults(items: list[dict], robot) -> list[tuple[str, str]]:
    """Analysis items on the problem's robot: per-joint vectors of its size, x0 of twice it."""
    from pipeline.spec.analysis_items import parse_items

    out = []
    for i, it in enumerate(parse_items(items)):
        on_robot = it.kind == "control_law" or (it.kind == "linearize" and it.system == "robot")
        if not on_robot:
            continue
        if robot is None:
            out.append((f"stages.analysis[{i}]", f"kind {it.kind!r} on the robot needs a robot section"))
            continue
        n = robot.nq
        sizes = {"control_law": {"q": n, "qd": n, "qdd_d": n, "e": n, "ed": n},
                 "linearize": {"x0": 2 * n, "u0": n}}[it.kind]
        for k, size in sizes.items():
            v = getattr(it, k)
            if v is not None and len(v) != size:
                out.append((f"stages.analysis[{i}].{k}", f"needs {size} value(s) for the robot's {n} joint(s) "
                                                         f"(got {len(v)})"))
    return out


def _build_robots(spec: Problem, r: RobotSpec, path: Path,
                  faults: list[tuple[str, str]]) -> tuple[Robot | None, Robot | None]:
    """(model, perturbed plant) built from ``r`` (spec.robot), or Nones with the faults appended."""
    from pipeline.robots import MODEL_NAMES, build_robot

    if r.model not in MODEL_NAMES:
        hint = difflib.get_close_matches(r.model, MODEL_NAMES, n=1)
        faults.append(("robot.model", f"unknown model {r.model!r}" + (f", did you mean '{hint[0]}'?" if hint
                                                                      else f" (known: {', '.join(MODEL_NAMES)})")))
        return None, None
    key = {"urdf": "robot.urdf", "chain": "robot.chain"}.get(r.model, "robot.params")
    bad = physical_faults(r.params, "robot.params")
    if bad:  # no robot to build; the plant's own physical faults are still reported (all at once)
        faults.extend(bad + physical_faults(spec.perturbation.params, "perturbation.params"))
        return None, None
    try:
        params: dict[str, Any] = dict(r.params)
        if r.gravity is not None:
            params["gravity"] = list(r.gravity)
        if r.ee_frame is not None:
            params["ee_frame"] = r.ee_frame
        robot = build_robot(r.model, params, chain=r.chain, urdf=r.urdf, base_dir=path.parent,
                            locked_joints=dict(r.locked_joints) or None)
    except ModelError as exc:
        faults.extend((key, line) for line in str(exc).splitlines() if line.strip())
        return None, None
    for k in spec.perturbation.params:
        if k not in robot.params:
            hint = difflib.get_close_matches(k, list(robot.params), n=1)
            faults.append((f"perturbation.params.{k}", "not a parameter of the model" +
                           (f", did you mean '{hint[0]}'?" if hint else f" (known: {', '.join(robot.params)})")))
    bad = physical_faults(spec.perturbation.params, "perturbation.params")
    faults.extend(bad)
    try:
        plant = None if bad else robot.with_params(
            **{k: v for k, v in spec.perturbation.params.items() if k in robot.params})
    except ModelError as exc:
        faults.extend(("perturbation.params", line) for line in str(exc).splitlines() if line.strip())
        plant = None
    n = robot.nq
    for key in ("torque_limits", "velocity_limits", "position_limits"):
        v = getattr(r, key)
        if v is not None and len(v) != n:
            faults.append((f"robot.{key}", f"needs {n} value(s), one per joint (got {len(v)})"))
    return robot, plant


# masses, lengths and inertias must be physical; springs and dampers must not feed energy in
_POSITIVE = ("m", "l")          # names starting with these (m, m1, l2, ...) must be > 0
_NONNEGATIVE = ("I", "r", "c", "k", "g", "mass_scale")  # g: a gravity magnitude (its direction is the model's)
# the kind of a parameter by its name (m1 a mass, l2 and r2 lengths), its units checked against it
_PARAM_KIND = {"m": "mass", "l": "length", "r": "length", "I": "number", "c": "number", "k": "number",
               "g": "number", "mass_scale": "number"}
# physical upper bounds (SI) by name: beyond them the dynamics overflow or stiffen long before any arm
_UPPER = {"m": 1e5, "l": 1e3, "r": 1e3, "I": 1e5, "c": 1e6, "k": 1e8, "g": 1e3, "mass_scale": 1e3}


def physical_faults(params: Mapping[str, Any], prefix: str) -> list[tuple[str, str]]:
    """(``prefix.name``, message) for each scalar parameter that no physical arm has: masses and
    lengths (m, m1, l2 ...) <= 0, inertias, radii, dampers and springs < 0, magnitudes beyond
    ``_UPPER``. Non-scalar entries (gravity vectors, frame names) are left to the model."""
    out = []
    for k, v in params.items():
        if not isinstance(v, (int, float)):
            continue  # gravity (a vector), ee_frame (a name): checked by the model
        base = k.rstrip("0123456789")
        if base in _POSITIVE and not v > 0:
            out.append((f"{prefix}.{k}", f"must be > 0 (got {v:g})"))
        elif base in _NONNEGATIVE and not v >= 0:
            out.append((f"{prefix}.{k}", f"must be >= 0 (got {v:g})"))
        elif abs(v) > _UPPER.get(base, _UPPER.get(k, 1e12)):
            out.append((f"{prefix}.{k}", f"magnitude must be <= {_UPPER.get(base, _UPPER.get(k, 1e12)):g} (SI) "
                                         f"for a physical arm (got {v:g})"))
    return out


def _raw(data: Any, *path) -> Any:
    """``data[path...]`` of the raw document, or None where it is missing or of another shape."""
    for p in path:
        if isinstance(p, int):
            if not isinstance(data, list) or not -len(data) <= p < len(data):
                return None
        elif not isinstance(data, dict) or p not in data:
            return None
        data = data[p]
    return data


def _unit_fault(value, kind: str, key: str, faults) -> None:
    from pipeline.spec.base import short
    from pipeline.spec.units import parse_quantity

    if isinstance(value, str):
        try:
            parse_quantity(value, kind)
        except ValueError as exc:
            faults.append((key, f"{exc} (got {short(value)})"))


def _param_unit_faults(data: dict, faults) -> None:
    """Units of robot.params / perturbation.params against the kind their name gives (m1: a mass)."""
    for section in ("robot", "perturbation"):
        params = _raw(data, section, "params")
        for k, v in (params.items() if isinstance(params, dict) else ()):
            base = str(k).rstrip("0123456789")
            kind = _PARAM_KIND.get(base) or _PARAM_KIND.get(str(k))
            if kind is not None:
                _unit_fault(v, kind, f"{section}.params.{k}", faults)


def _joint_unit_faults(data: dict, robot: Robot, faults: list[tuple[str, str]]) -> None:
    """Joint coordinates written with a unit: an angle for a revolute joint, a length for a prismatic one."""
    kinds = ["length" if j == "prismatic" else "angle" for j in robot.JOINTS]
    lists: list[tuple[tuple[str | int, ...], str]]
    lists = [(("task", side, name), f"task.{side}.{name}") for side in ("start", "goal") for name in ("q", "qd")]
    lists += [(("stages", "track", k), f"stages.track.{k}") for k in ("initial_error", "initial_error_qd")]
    sps = _raw(data, "stages", "reference", "setpoints")
    lists += [(("stages", "reference", "setpoints", i, "q"), f"stages.reference.setpoints[{i}].q")
              for i in range(len(sps) if isinstance(sps, list) else 0)]
    for path, key in lists:
        values = _raw(data, *path)
        for i, v in enumerate(values if isinstance(values, list) else ()):
            if i < len(kinds):
                _unit_fault(v, kinds[i], f"{key}[{i}]", faults)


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


def _check_task(task: TaskSpec, robot: Robot, faults: list[tuple[str, str]]) -> bool:
    """Faults of the task's sizes and of a goal equal to the start in motion; True if the goal is
    the start at rest (a task: T* = 0, the plan holds the pose)."""
    n = robot.nq
    for side in ("start", "goal"):
        st = getattr(task, side)
        for name in ("q", "qd"):
            v = getattr(st, name)
            if v is not None and len(v) != n:
                faults.append((f"task.{side}.{name}", f"needs {n} value(s), one per joint (got {len(v)})"))
    s, g = task.start, task.goal
    if len(s.q) == len(g.q) and np.allclose(s.q, g.q, rtol=0, atol=1e-12) and \
            np.allclose(s.qd or [0] * n, g.qd or [0] * n, rtol=0, atol=1e-12):
        if not np.any(np.asarray(s.qd or [0] * n, float)):
            return True
        faults.append(("task.goal", f"equals the start in motion (got q={list(g.q)}, qd={list(g.qd or [])}); "
                                    "a goal equal to the start must be at rest (T* = 0, the plan holds the pose)"))
    return False


def _check_task_within_limits(spec: Problem, robot, faults) -> None:
    """When the optimal stage plans within the state limits, the start and the goal must lie
    within them: a task beyond them has no admissible motion (said before any solve)."""
    opt = spec.stages.optimal
    if opt is None or not opt.state_limits:
        return
    vel, vsrc, pos, psrc = state_limits(spec, robot)
    n = robot.nq
    for side in ("start", "goal"):
        st = getattr(spec.task, side)
        q, qd = np.asarray(st.q, float), np.asarray(st.qd or [0.0] * n, float)
        for i in range(n):
            if pos is not None and not pos[i, 0] <= q[i] <= pos[i, 1]:
                faults.append((f"task.{side}.q[{i}]", f"infeasible: beyond the position limits "
                               f"[{pos[i, 0]:g}, {pos[i, 1]:g}] ({psrc[i]}) (got {q[i]:g}); "
                               "stages.optimal.state_limits: false plans with the torque limits only"))
            if vel is not None and abs(qd[i]) > vel[i]:
                faults.append((f"task.{side}.qd[{i}]", f"infeasible: beyond the velocity limit {vel[i]:g} "
                               f"({vsrc[i]}) (got {qd[i]:g})"))


def _check_holding(spec: Problem, robot: Robot, path: str) -> None:
    """A rest state needs |G_i(q)| <= limit_i, or the arm cannot even hold it (15.33 with qd=qdd=0)."""
    lim = torque_limits(spec, robot)[0]
    if lim is None:  # no limits, nothing to hold against
        return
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
