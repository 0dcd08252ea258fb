"""Schema of the ``stages.analysis`` items (validated at load time, run by stages/analysis.py)."""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Field, TypeAdapter, ValidationError, model_validator

from pipeline.problem import Quantity, Strict


class SecondOrderItem(Strict):
    """m x'' + (c + kD) x' + (k + kP) x = 0 (15.13) from x(0)=x0, x'(0)=v0: roots, omega_n, xi,
    damping class, x(t_eval)."""
    kind: Literal["second_order"]
    label: str = ""
    m: float = Field(1.0, gt=0)
    c: float
    k: float
    kP: float = 0.0
    kD: float = 0.0
    x0: float = 1.0
    v0: float = 0.0
    t_eval: float = 1.0


class RealFormItem(Strict):
    """Complex-root response written in real form (15.30)-(15.32) (Example 390)."""
    kind: Literal["real_form"]
    m: float = Field(1.0, gt=0)
    c: float
    k: float
    x0: float = 1.0
    v0: float = 0.0
    t_end: float = Field(3.0, gt=0)


class SteadyStateItem(Strict):
    """Step response of m x''+c x'+k x = f, f = -kP e - kD x' (exercise 2)."""
    kind: Literal["steady_state"]
    m: float = Field(gt=0)
    c: float
    k: float
    kP: float
    kD: float
    xd: float = 1.0
    t_sim: float = Field(30.0, gt=0)


class PidPolesItem(Strict):
    """PID gains matching (l^2 + 2 xi w l + w^2)(l + beta) (exercise 3)."""
    kind: Literal["pid_pole_placement"]
    m: float = Field(gt=0)
    c: float
    k: float
    xi: float
    omega: float = Field(gt=0)
    beta: float = Field(gt=0)


class LinearizeItem(Strict):
    """Jacobians by automatic differentiation at an operating point (15.79): exercise 4's system,
    or the problem's own robot (x = [q; qd], u = Q) (Example 395)."""
    kind: Literal["linearize"]
    system: Literal["exercise_04", "robot"]
    x0: list[Quantity] = [0.0, 0.0]
    u0: list[Quantity] | None = None


class ErrorDynamicsItem(Strict):
    """Eigenvalues of (15.36) for diagonal gains kP, kD; for one joint also the roots of
    (15.46) against the printed (15.48)."""
    kind: Literal["error_dynamics"]
    kP: list[float] = Field(min_length=1)
    kD: list[float] = Field(min_length=1)
    label: str = ""

    @model_validator(mode="after")
    def _same_length(self):
        if len(self.kP) != len(self.kD):
            raise ValueError(f"kP and kD need the same length (got {len(self.kP)} and {len(self.kD)})")
        return self


class ControlLawItem(Strict):
    """The problem robot's control law (15.67)-(15.68) expanded symbolically and evaluated at a
    sample state (exercise 5)."""
    kind: Literal["control_law"]
    q: list[Quantity]
    qd: list[Quantity]
    qdd_d: list[Quantity]
    e: list[Quantity]
    ed: list[Quantity]
    k: float = Field(gt=0)


class TorqueQuestionItem(Strict):
    """Exercise 10: do exactly applied torques make the arm follow the plan? Answered from the
    replay stage's evidence (torque error zero, motion error not)."""
    kind: Literal["torque_question"]
    tolerance: float = Field(1e-6, gt=0)


class SurveyItem(Strict):
    """Example 391: the survey of robot control methods, as a table."""
    kind: Literal["method_survey"]


AnalysisItem = Annotated[Union[SecondOrderItem, RealFormItem, SteadyStateItem, PidPolesItem, LinearizeItem,
                               ErrorDynamicsItem, ControlLawItem, TorqueQuestionItem, SurveyItem],
                         Field(discriminator="kind")]
_ADAPTER = TypeAdapter(list[AnalysisItem])


def parse_items(items: list[dict]) -> list:
    return _ADAPTER.validate_python(items)


def validate_items(items: list[dict]) -> list[tuple[str, str]]:
    """Faults as (key, message), keys like ``stages.analysis[1].c``, with "did you mean" hints."""
    import difflib

    from pipeline.problem import _short

    models = {m.model_fields["kind"].annotation.__args__[0]: m for m in AnalysisItem.__origin__.__args__}
    try:
        parse_items(items)
        return []
    except ValidationError as exc:
        out, seen = [], set()
        for e in exc.errors():
            loc = list(e["loc"])
            idx = loc[0] if loc and isinstance(loc[0], int) else None
            kind = loc[1] if len(loc) > 1 and loc[1] in models else None
            rest = loc[2:] if kind else loc[1:]
            key = "stages.analysis" + (f"[{idx}]" if idx is not None else "") + "".join(
                f"[{p}]" if isinstance(p, int) else f".{p}" for p in rest)
            if e["type"] == "union_tag_invalid":
                tag = e.get("ctx", {}).get("tag", "?")
                hint = difflib.get_close_matches(str(tag), list(models), n=1)
                key += ".kind"
                msg = f"unknown kind {tag!r}" + (f", did you mean '{hint[0]}'?" if hint else
                                                 f" (known: {', '.join(models)})")
            elif e["type"] == "union_tag_not_found":
                key += ".kind"
                msg = f"required key is missing (one of: {', '.join(models)})"
            elif e["type"] == "extra_forbidden":
                fields = list(models[kind].model_fields) if kind else []
                hint = difflib.get_close_matches(str(rest[-1]), fields, n=1)
                msg = "unknown key" + (f", did you mean '{hint[0]}'?" if hint else f" (allowed: {', '.join(fields)})")
            elif e["type"] == "missing":
                msg = "required key is missing"
            elif e["type"] == "greater_than":
                msg = f"must be > {e['ctx']['gt']} (got {_short(e.get('input'))})"
            elif e["type"] == "value_error":
                msg = str(e.get("ctx", {}).get("error", e["msg"]))
            else:
                msg = f"{e['msg'][0].lower()}{e['msg'][1:]} (got {_short(e.get('input'))})"
            if key not in seen:
                seen.add(key)
                out.append((key, msg))
        return out
