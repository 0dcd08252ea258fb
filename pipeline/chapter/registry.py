"""Which misprint checks a problem meets, computed from that problem's own data.

A problem file declares its checks under ``chapter.misprints`` (``{check: name, args: {...}}``);
nothing is chosen by the file's name. Each check's keywords are filled, in this order, from the
chapter's defaults (the check's signature), from the problem (its robot parameters, its
controllers' gains, its analysis items: ``_DERIVE`` below), and from the file's ``args`` (probe
data the problem does not hold, such as a sample state).
"""

from __future__ import annotations

import inspect
from typing import Any, Callable

from pipeline.chapter.misprints import CHECKS, Misprint


def check_names() -> list[str]:
    return list(CHECKS)


def _item(problem, kind: str) -> dict:
    """The first analysis item of ``kind`` in the problem (its fields), or {}."""
    for it in problem.spec.stages.analysis or []:
        if it.get("kind") == kind:
            return {k: v for k, v in it.items() if k != "kind"}
    return {}


def _controllers(problem) -> list:
    tr = problem.spec.stages.track
    return list(tr.controllers) if tr is not None else []


def _robot(problem) -> dict:
    return dict(problem.robot.params) if problem.robot is not None else {}


def _ctc_omegas(problem) -> dict:
    om = [c.omega for c in _controllers(problem) if c.law == "ctc" and c.omega is not None]
    flat = sorted({float(w) for o in om for w in (o if isinstance(o, list) else [o])})
    return {"omega": tuple(flat)} if flat else {}


def _pd_gains(problem) -> dict:
    c = next((c for c in _controllers(problem) if c.kP is not None and c.kD is not None), None)
    return {} if c is None else {"kP": float(c.kP if not isinstance(c.kP, list) else c.kP[0]),
                                 "kD": float(c.kD if not isinstance(c.kD, list) else c.kD[0])}


def _pick(d: dict, *keys: str, rename: dict | None = None) -> dict:
    rename = rename or {}
    return {rename.get(k, k): d[k] for k in keys if k in d}


def _error_dynamics(problem) -> dict:
    it = _item(problem, "error_dynamics")
    return {"kP": float(it["kP"][0]), "kD": float(it["kD"][0])} if it else {}


_DERIVE: dict[str, Callable[[Any], dict]] = {
    "ex394_D11": lambda p: {"params": _robot(p)},
    "ex394_D22": lambda p: {"params": _robot(p)},
    "ex394_C12_C21": lambda p: {"params": _robot(p)},
    "ex395_jacobian": lambda p: {"params": _robot(p)},
    "eq15_48_roots": _error_dynamics,
    "eq15_49_monic": lambda p: {**_pick(_robot(p), "c", "k"), **_error_dynamics(p)},
    "eq15_100_damping_sign": lambda p: _pick(_robot(p), "m", "l", "c", "g"),
    "ex02_rhs_sign": lambda p: _pick(_item(p, "steady_state"), "m", "c", "k", "kP", "kD", "xd", "t_sim",
                                     rename={"t_sim": "t_end"}),
    "ex03_closed_loop": lambda p: _pick(_item(p, "pid_pole_placement"), "m", "c", "k", "xi", "omega", "beta"),
    "eq15_8_feedback_sign": lambda p: {**_pick(_robot(p), "m", "c", "k"), **_pd_gains(p)},
    "eq15_91_integral_sign": lambda p: {"params": _robot(p),
                                        **_pick(_item(p, "pid_pole_placement"), "xi", "omega", "beta")},
    "eq15_96_kP_sign": lambda p: {**_pd_gains(p), "params": _robot(p)},
    "eq15_41_critical_xi": _ctc_omegas,
}


def argument_faults(check: str, args: dict) -> list[str]:
    """Why ``args`` cannot go to ``check`` (unknown keywords), checked when the file is loaded."""
    params = inspect.signature(CHECKS[check]).parameters
    accepted = set(params)
    unknown = sorted(set(args) - accepted)
    out = [f"check {check!r} takes no argument(s) {', '.join(unknown)} (it takes: {', '.join(sorted(accepted))})"] \
        if unknown else []
    for k, v in args.items():
        if k in params and params[k].default is not inspect.Parameter.empty:
            msg = _argument_fault(k, v, params[k].default)
            if msg:
                out.append(f"{k}: {msg}")
    return out


def resolved_faults(problem, check: str, args: dict) -> list[str]:
    """Why ``check`` cannot run on ``problem`` (spec and built robot) with ``args``: the data it takes
    from the problem (robot parameters, gains, analysis items) must fit its signature too."""
    params = inspect.signature(CHECKS[check]).parameters
    out = []
    for k, v in check_arguments(problem, check, args).items():
        default = params[k].default if k in params else inspect.Parameter.empty
        if isinstance(default, dict) and isinstance(v, dict):
            missing = sorted(set(default) - set(v))
            if missing:
                out.append(f"check {check!r} needs the robot parameter(s) {', '.join(missing)} "
                           f"(a robot like the chapter's, with {', '.join(default)})")
                continue
            msg = next((f"{a}: {m}" for a, x in v.items() if (m := _number_fault(str(a), x))), None)
        elif default is not inspect.Parameter.empty:
            msg = _argument_fault(k, v, default)
        else:
            msg = None
        if msg:
            out.append(f"{k}: {msg}")
    return out


_POSITIVE_ARGS = ("m", "m_probe", "m2_probe", "l", "t_end", "duration", "omega", "beta")


def _number_fault(name: str, v) -> str | None:
    import math

    from pipeline.spec.base import short

    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return f"must be a number (got {short(v)})"
    if not math.isfinite(v) or abs(v) > 1e12:
        return f"must be finite, magnitude <= 1e+12 (got {short(v)})"
    if name in _POSITIVE_ARGS and not 0 < v <= (1e3 if name in ("t_end", "duration") else 1e12):
        return f"must be > 0{' and <= 1000 s' if name in ('t_end', 'duration') else ''} (got {short(v)})"
    return None


def _argument_fault(name: str, v, default) -> str | None:
    """Why ``v`` cannot stand where the check's default is ``default`` (shape and finiteness)."""
    from pipeline.spec.base import short

    if isinstance(default, (tuple, list)):
        if not isinstance(v, (list, tuple)) or len(v) != len(default):
            return f"must be a list of {len(default)} number(s) (got {short(v)})"
        return next((f"[{i}] {m}" for i, x in enumerate(v) if (m := _number_fault(name, x))), None)
    if isinstance(default, dict):
        if not isinstance(v, dict):
            return f"must be a mapping of parameters (got {short(v)})"
        extra = sorted(str(x) for x in set(v) - set(default))
        if extra:
            return f"unknown parameter(s) {', '.join(extra)} (known: {', '.join(default)})"
        return next((f"{k}: {m}" for k, x in v.items() if (m := _number_fault(str(k), x))), None)
    if isinstance(default, (int, float)) and not isinstance(default, bool):
        return _number_fault(name, v)
    return None


def check_arguments(problem, check: str, args: dict) -> dict:
    """The keywords ``check`` runs with for ``problem``: derived data, then the file's args."""
    accepted = set(inspect.signature(CHECKS[check]).parameters)
    derived = {k: v for k, v in _DERIVE.get(check, lambda p: {})(problem).items() if k in accepted}
    return {**derived, **args}


def misprints_for(problem) -> list[Misprint]:
    """The misprints ``problem`` declares, each checked numerically with its own data."""
    out: list[Misprint] = []
    for spec in problem.spec.chapter.misprints:
        kwargs = check_arguments(problem, spec.check, dict(spec.args))
        out.extend(CHECKS[spec.check](**{k: tuple(v) if isinstance(v, list) else v for k, v in kwargs.items()}))
    return out
