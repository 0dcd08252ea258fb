"""Schema of the ``stages.analysis`` items (validated at load time, run by stages/analysis.py)."""

from __future__ import annotations

import typing
from typing import Annotated, Any, Literal, Union

from pydantic import Field, TypeAdapter, ValidationError, model_validator

from pipeline.spec.base import Finite, Quantity, Strict, Time
from pipeline.spec.faults import clean_loc, validation_faults


class SecondOrderItem(Strict):
    """m x'' + (c + kD) x' + (k + kP) x = 0 (15.13) from x(0)=x0, x'(0)=v0: roots, omega_n, xi,
    damping class, x(t_eval)."""
    kind: Literal["second_order"]
    label: str = ""
    m: Finite = Field(1.0, gt=0)
    c: Finite
    k: Finite
    kP: Finite = 0.0
    kD: Finite = 0.0
    x0: Finite = 1.0
    v0: Finite = 0.0
    t_eval: Time = 1.0


class RealFormItem(Strict):
    """Complex-root response written in real form (15.30)-(15.32) (Example 390)."""
    kind: Literal["real_form"]
    m: Finite = Field(1.0, gt=0)
    c: Finite
    k: Finite
    x0: Finite = 1.0
    v0: Finite = 0.0
    t_end: Time = Field(3.0, gt=0)


class SteadyStateItem(Strict):
    """Step response of m x''+c x'+k x = f, f = -kP e - kD x' (exercise 2)."""
    kind: Literal["steady_state"]
    m: Finite = Field(gt=0)
    c: Finite
    k: Finite
    kP: Finite
    kD: Finite
    xd: Finite = 1.0
    t_sim: Time = Field(30.0, gt=0)


class PidPolesItem(Strict):
    """PID gains matching (l^2 + 2 xi w l + w^2)(l + beta) (exercise 3)."""
    kind: Literal["pid_pole_placement"]
    m: Finite = Field(gt=0)
    c: Finite
    k: Finite
    xi: Finite
    omega: Finite = Field(gt=0)
    beta: Finite = Field(gt=0)


class OdeSpec(Strict):
    """An autonomous or forced ODE written in the problem file: ``x' = f(x, u)``.

    ``rhs`` holds one expression per state in the names of ``states`` and ``inputs``, with
    + - * / ^ (or **), parentheses, numbers, pi and the functions sin, cos, tan, exp, log, sqrt,
    abs, tanh, sinh, cosh, atan, asin, acos. They are parsed, never executed (spec.expressions).
    """
    states: list[Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]{0,31}$")]] = Field(min_length=1, max_length=64)
    inputs: list[Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]{0,31}$")]] = Field([], max_length=64)
    rhs: list[Annotated[str, Field(max_length=2000)]] = Field(min_length=1, max_length=64)

    @model_validator(mode="after")
    def _sizes(self):
        if len(self.rhs) != len(self.states):
            raise ValueError(f"needs one rhs expression per state ({len(self.states)}), got {len(self.rhs)}")
        from pipeline.spec.expressions import check_expression

        for i, e in enumerate(self.rhs):
            check_expression(e, list(self.states) + list(self.inputs), where=f"rhs[{i}]")
        return self


class LinearizeItem(Strict):
    """Jacobians by automatic differentiation at an operating point (15.79): an ODE written in the
    file (``system: ode``, exercise 4), or the problem's own robot (x = [q; qd], u = Q) (Example 395)."""
    kind: Literal["linearize"]
    system: Literal["ode", "robot"]
    ode: OdeSpec | None = None
    x0: list[Quantity] = [0.0, 0.0]
    u0: list[Quantity] | None = None

    @model_validator(mode="after")
    def _ode_given(self):
        if (self.system == "ode") != (self.ode is not None):
            raise ValueError("system 'ode' needs an 'ode' section (states, inputs, rhs); system 'robot' takes none")
        return self


class ErrorDynamicsItem(Strict):
    """Eigenvalues of (15.36) for diagonal gains kP, kD; for one joint also the roots of
    (15.46) against the printed (15.48)."""
    kind: Literal["error_dynamics"]
    kP: list[Finite] = Field(min_length=1)
    kD: list[Finite] = Field(min_length=1)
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
    k: Finite = Field(gt=0)


class TorqueQuestionItem(Strict):
    """Exercise 10: do exactly applied torques make the arm follow the plan? Answered from the
    replay stage's evidence (torque error zero, motion error not)."""
    kind: Literal["torque_question"]
    tolerance: Finite = Field(1e-6, gt=0)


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
    try:
        parse_items(items)
        return []
    except ValidationError as exc:
        return validation_faults(exc, _fields_at, _locate, prefix="stages.analysis")


def _models() -> dict[str, Any]:
    """kind -> item model, read off the discriminated union."""
    union = typing.get_args(AnalysisItem)[0]
    return {typing.get_args(m.model_fields["kind"].annotation)[0]: m for m in typing.get_args(union)}


def _locate(loc: tuple) -> tuple:
    """(1, 'second_order', 'c') -> (1, 'c'): the discriminator's tag is not a key of the file;
    an unknown or missing tag is reported at ``.kind``."""
    loc = clean_loc(loc)
    if len(loc) > 1 and loc[1] in _models():
        return (loc[0],) + loc[2:]
    return loc


def _fields_at(loc: tuple) -> list[str]:
    """(1, 'second_order') -> the fields of SecondOrderItem."""
    model = _models().get(loc[1]) if len(loc) > 1 else None
    return list(model.model_fields) if model is not None else []
