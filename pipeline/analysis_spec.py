"""Schema of the ``stages.analysis`` items (validated at load time, run by stages/analysis.py)."""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Field, TypeAdapter, ValidationError

from pipeline.problem import Quantity, Strict


class SecondOrderItem(Strict):
    """m x'' + c x' + k x = 0 from x(0)=x0, x'(0)=v0: roots, omega_n, xi, class, x(t_eval)."""
    kind: Literal["second_order"]
    label: str = ""
    m: float = 1.0
    c: float
    k: float
    x0: float = 1.0
    v0: float = 0.0
    t_eval: float = 1.0


class SteadyStateItem(Strict):
    """Step response of m x''+c x'+k x = f, f = -kP e - kD x' (exercise 2)."""
    kind: Literal["steady_state"]
    m: float
    c: float
    k: float
    kP: float
    kD: float
    xd: float = 1.0
    t_sim: float = Field(30.0, gt=0)


class PidPolesItem(Strict):
    """PID gains matching (l^2 + 2 xi w l + w^2)(l + beta) (exercise 3)."""
    kind: Literal["pid_pole_placement"]
    m: float
    c: float
    k: float
    xi: float
    omega: float = Field(gt=0)
    beta: float = Field(gt=0)


class LinearizeItem(Strict):
    """Jacobian of a named system at an operating point (exercise 4, Example 395)."""
    kind: Literal["linearize"]
    system: Literal["exercise_04", "pendulum"]
    x0: list[Quantity] = [0.0, 0.0]
    u0: list[Quantity] | None = None
    params: dict[str, float] = {}


class ErrorDynamicsItem(Strict):
    """Eigenvalues of (15.36) for gains kP, kD (or omega, xi)."""
    kind: Literal["error_dynamics"]
    kP: list[float]
    kD: list[float]
    label: str = ""


AnalysisItem = Annotated[Union[SecondOrderItem, SteadyStateItem, PidPolesItem, LinearizeItem, ErrorDynamicsItem],
                         Field(discriminator="kind")]
_ADAPTER = TypeAdapter(list[AnalysisItem])
KINDS = ("second_order", "steady_state", "pid_pole_placement", "linearize", "error_dynamics")


def parse_items(items: list[dict]) -> list:
    return _ADAPTER.validate_python(items)


def validate_items(items: list[dict]) -> list[tuple[str, str]]:
    """Faults as (key, message), keys prefixed with ``stages.analysis``."""
    from pipeline.problem import _pydantic_faults

    try:
        parse_items(items)
        return []
    except ValidationError as exc:
        out = []
        for k, m in _pydantic_faults(exc, None):
            out.append(("stages.analysis" + ("" if k.startswith("[") else ".") + k, m))
        return out
