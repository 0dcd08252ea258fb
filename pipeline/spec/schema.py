"""The problem-file schema: pydantic models that forbid unknown keys (validated by spec.loader).

Quantities accept numbers (SI, radians) or strings such as '45 deg'; the ``chapter`` section
declares which of the textbook's misprint checks the problem meets (pipeline.chapter), each
computed from this problem's own data.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from pipeline.spec.base import Gain, Joint, Param, Strict, Time, Torque


# ---- robot, task, perturbation -------------------------------------------------------------------
class RobotSpec(Strict):
    model: str = Field(description="textbook model name, 'chain' or 'urdf'")
    params: dict[str, Param] = {}
    torque_limits: list[Annotated[Torque, Field(gt=0)]] | None = None
    chain: list[dict[str, Any]] | dict[str, Any] | None = None  # links, or {links, gravity, ee, name}
    urdf: str | None = None


class StateSpec(Strict):
    """Joint coordinates: angles (revolute) or lengths (prismatic), checked per joint at load time;
    ``qd`` in the same units per second."""

    q: list[Joint]
    qd: list[Joint] | None = None


class TaskSpec(Strict):
    start: StateSpec
    goal: StateSpec


class PerturbationSpec(Strict):
    params: dict[str, Param] = {}
    description: str = ""


# ---- stages ---------------------------------------------------------------------------------------
class OptimalSpec(Strict):
    cubic: bool = True
    baselines: list[Literal["toppra", "ruckig"]] = []


class SetpointSpec(Strict):
    q: list[Joint]
    until: Annotated[Time, Field(gt=0)]


class ReferenceSpec(Strict):
    """A given (not optimised) desired motion: a rest-to-rest cubic of the task, or a sequence
    of constant set points (regulation)."""

    kind: Literal["cubic", "setpoints"]
    duration: Annotated[Time, Field(gt=0)] | None = None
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
    omega: Annotated[Gain, Field(gt=0)] | list[Annotated[Gain, Field(gt=0)]] | None = None
    xi: Annotated[Gain, Field(ge=0)] | list[Annotated[Gain, Field(ge=0)]] | None = None
    kP: Annotated[Gain, Field(ge=0)] | list[Annotated[Gain, Field(ge=0)]] | None = None
    kD: Annotated[Gain, Field(ge=0)] | list[Annotated[Gain, Field(ge=0)]] | None = None
    kI: Annotated[Gain, Field(ge=0)] | list[Annotated[Gain, Field(ge=0)]] | None = None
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
    initial_error: list[Joint] | None = None
    initial_error_qd: list[Joint] | None = None


class StagesSpec(Strict):
    optimal: OptimalSpec | None = None
    reference: ReferenceSpec | None = None
    replay: ReplaySpec | None = None
    track: TrackSpec | None = None
    analysis: list[dict[str, Any]] | None = None


class MisprintCheckSpec(Strict):
    """One misprint check of pipeline.chapter.misprints, with the probe data it needs beyond the
    problem's own parameters (a sample state, a probe mass ...)."""

    check: str
    args: dict[str, Any] = {}


class ChapterSpec(Strict):
    """What ties the problem to the textbook: the misprints its formulas meet."""

    misprints: list[MisprintCheckSpec] = []


class Problem(Strict):
    title: str
    source: str
    notes: list[str] = []
    assumptions: list[str] = []
    robot: RobotSpec | None = None
    task: TaskSpec | None = None
    perturbation: PerturbationSpec = PerturbationSpec()
    stages: StagesSpec
    chapter: ChapterSpec = ChapterSpec()
    config: dict[str, Any] = {}
