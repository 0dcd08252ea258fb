"""The problem-file schema: pydantic models that forbid unknown keys (validated by pipeline.loading).

Quantities accept numbers (SI, radians) or strings such as '45 deg'; the ``chapter`` section
declares which of the textbook's misprint checks the problem meets (pipeline.chapter), each
computed from this problem's own data.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from pipeline.spec.base import Finite, Gain, Joint, Param, Strict, Time, Torque


# ---- robot, task, perturbation -------------------------------------------------------------------
class RobotSpec(Strict):
    """The robot. ``params`` holds the model's numeric parameters; a chain or URDF robot may also
    give ``params.gravity`` ([gx, gy, gz], m/s^2) and ``params.ee_frame`` (a frame name), which
    are kept in the fields of those names."""

    model: str = Field(description="textbook model name, 'chain' or 'urdf'")
    params: dict[str, Param] = {}
    gravity: list[Finite] | None = Field(None, min_length=3, max_length=3, description="m/s^2, base frame")
    ee_frame: str | None = Field(None, min_length=1, max_length=200)
    torque_limits: list[Annotated[Torque, Field(gt=0)]] | None = None
    chain: list[dict[str, Any]] | dict[str, Any] | None = None  # links, or {links, gravity, ee, name}
    urdf: str | None = Field(None, description="a URDF path, or example-robot-data:<subpath>")
    locked_joints: dict[str, Joint] = Field({}, description="URDF joints frozen at these values")
    velocity_limits: list[Annotated[Finite, Field(gt=0)]] | None = Field(
        None, description="per joint, rad/s or m/s (URDF robots: default <limit velocity>)")
    position_limits: list[Annotated[list[Joint], Field(min_length=2, max_length=2)]] | None = Field(
        None, description="per joint [lower, upper] (URDF robots: default <limit lower upper>)")

    @model_validator(mode="after")
    def _ordered(self):
        for i, (lo, hi) in enumerate(self.position_limits or []):
            if not lo < hi:
                raise ValueError(f"position_limits[{i}]: lower must be below upper (got [{lo:g}, {hi:g}])")
        return self

    @model_validator(mode="before")
    @classmethod
    def _special_params(cls, data: Any) -> Any:
        """Move params.gravity / params.ee_frame into their own fields (validated there)."""
        if isinstance(data, dict) and isinstance(data.get("params"), dict):
            params = dict(data["params"])
            data = dict(data)
            for key in ("gravity", "ee_frame"):
                if key in params:
                    if key in data:
                        raise ValueError(f"give {key} once: under params or beside it, not both")
                    data[key] = params.pop(key)
            data["params"] = params
        return data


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
class MarginTradeoffSpec(Strict):
    """Re-plan with each torque margin and track with one controller of the track stage."""

    margins: list[Annotated[float, Field(ge=0, lt=1)]] = Field(min_length=1)
    controller: str = Field(description="name of a controller of stages.track")


class OptimalSpec(Strict):
    cubic: bool = True
    baselines: list[Literal["toppra", "ruckig"]] = []
    torque_margin: Annotated[float, Field(ge=0, lt=1)] = Field(
        0.0, description="plan with (1 - margin) x torque limits; the controllers keep the full limits")
    margin_tradeoff: MarginTradeoffSpec | None = None
    state_limits: bool = Field(True, description="plan within robot.velocity_limits / position_limits when the "
                                                 "robot has them (false: torque limits only)")
    secondary: Literal["torque", "acceleration"] = Field(
        "torque", description="within state limits, what picks the free joints' motion among the time-optimal "
                              "ones: the integral of their squared torque (or acceleration), T held at T* (1 + 1e-6)")


class SetpointSpec(Strict):
    q: list[Joint]
    until: Annotated[Time, Field(gt=0)]


MIN_DURATION = 1e-3  # s: the shortest reference duration (the upper bound is spec.units.BOUNDS["time"])


class ReferenceSpec(Strict):
    """A given (not optimised) desired motion: a rest-to-rest cubic of the task, or a sequence
    of constant set points (regulation)."""

    kind: Literal["cubic", "setpoints"]
    # at least 1 ms: a shorter cubic asks for accelerations ~ 1/T^2 that overflow any arm's torques
    duration: Annotated[Time, Field(ge=MIN_DURATION)] | None = None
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


class MujocoEngineSpec(Strict):
    """How MuJoCo integrates (pipeline.sim.mujoco_plant.MujocoSettings): steps no longer than
    ``max_step``, landing on every break of the plan."""

    max_step: Annotated[Time, Field(ge=1e-6, le=1e-2)] = Field(1e-4, description="s, 1e-6..1e-2")
    integrator: Literal["RK4", "Euler", "implicit", "implicitfast"] = "RK4"


MAX_SETTLE = 100.0  # s: the longest settle window


class SimulatedStageSpec(Strict):
    """What replay and track share: the plant, the engine that simulates it, the settle window."""

    plant: Literal["perturbed", "nominal"] = "perturbed"
    engine: Literal["default", "mujoco"] = Field("default", description="default: config.simulate.backend; "
                                                 "mujoco: MuJoCo's model of the plant (URDF and chain robots)")
    mujoco: MujocoEngineSpec | None = Field(None, description="engine mujoco's settings (default RK4, 1e-4 s)")
    settle: Annotated[Time, Field(ge=0, le=MAX_SETTLE)] = Field(
        0.5, description="s after T the run goes on holding the goal (0: off)")
    settle_band: Annotated[Finite, Field(gt=0, le=1e3)] = Field(
        1e-3, description="rad or m: the settling time is when max_i |q_i - q_goal_i| stays below it")

    @model_validator(mode="after")
    def _engine(self):
        if self.mujoco is not None and self.engine != "mujoco":
            raise ValueError("'mujoco' settings need engine: mujoco")
        return self


class ReplaySpec(SimulatedStageSpec):
    pass


class NoiseSpec(Strict):
    """Seeded Gaussian measurement noise on q (rad) and qd (rad/s) at every sample."""

    std: Annotated[float, Field(ge=0)]
    seed: int = 0


class ControllerSpec(Strict):
    name: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    law: Literal["ctc", "pd", "ff_pd", "modified_pd", "pid", "qp"]
    omega: Annotated[Gain, Field(gt=0)] | list[Annotated[Gain, Field(gt=0)]] | None = None
    xi: Annotated[Gain, Field(ge=0)] | list[Annotated[Gain, Field(ge=0)]] | None = None
    kP: Annotated[Gain, Field(ge=0)] | list[Annotated[Gain, Field(ge=0)]] | None = None
    kD: Annotated[Gain, Field(ge=0)] | list[Annotated[Gain, Field(ge=0)]] | None = None
    kI: Annotated[Gain, Field(ge=0)] | list[Annotated[Gain, Field(ge=0)]] | None = None
    saturate: bool = False
    rate: Annotated[float, Field(gt=0)] | None = Field(None, description="Hz: sampled law, zero-order hold")
    noise: NoiseSpec | None = None
    delay: Annotated[int, Field(ge=0)] = Field(0, description="whole samples between measurement and output")
    velocity_limits: bool = Field(True, description="law qp: keep each joint within robot.velocity_limits (rows of "
                                  "the QP that bind near them); ignored without velocity limits")
    velocity_horizon: Annotated[Finite, Field(ge=1e-6, le=10.0)] | None = Field(
        None, description="s, 1e-6..10: law qp's velocity rows allow |qd + h qdd| <= v; default the sample period, "
                          "else 0.005")

    @model_validator(mode="after")
    def _gains(self):
        if self.rate is None and (self.noise is not None or self.delay):
            raise ValueError("'noise' and 'delay' need a sampling 'rate'")
        by_freq = self.omega is not None or self.xi is not None
        by_gain = self.kP is not None or self.kD is not None
        if by_freq and by_gain:
            raise ValueError("give either omega/xi or kP/kD, not both")
        if not by_freq and not by_gain:
            raise ValueError("give omega and xi (15.40)-(15.41), or kP and kD")
        if by_freq and (self.omega is None or self.xi is None):
            raise ValueError("omega and xi go together")
        if self.law == "qp" and self.saturate:
            raise ValueError("law 'qp' meets the torque limits by construction; drop 'saturate'")
        if self.law != "qp" and (self.velocity_horizon is not None or not self.velocity_limits):
            raise ValueError("'velocity_limits' and 'velocity_horizon' are settings of law 'qp'")
        if self.law == "pid" and self.kI is None:
            raise ValueError("law 'pid' needs kI")
        return self


class TrackSpec(SimulatedStageSpec):
    controllers: list[ControllerSpec] = Field(min_length=1)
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


# ---- sweep (pipeline sweep: Monte-Carlo over the plant's parameters) -------------------------------
class DistributionSpec(Strict):
    """Exactly one distribution of a plant parameter, drawn with numpy's Generator(PCG64(seed))."""

    uniform: Annotated[list[float], Field(min_length=2, max_length=2)] | None = None   # [low, high]
    normal: Annotated[list[float], Field(min_length=2, max_length=2)] | None = None    # [mean, std]
    lognormal: Annotated[list[float], Field(min_length=2, max_length=2)] | None = None  # [mu, sigma] of log
    choice: Annotated[list[float], Field(min_length=1)] | None = None                 # equally likely values

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in ("uniform", "normal", "lognormal", "choice") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of uniform, normal, lognormal, choice" +
                             (f" (got {', '.join(given)})" if given else ""))
        if self.uniform is not None and not self.uniform[0] <= self.uniform[1]:
            raise ValueError(f"uniform needs [low, high] with low <= high, got {self.uniform}")
        for k in ("normal", "lognormal"):
            v = getattr(self, k)
            if v is not None and not v[1] >= 0:
                raise ValueError(f"{k} needs [mean, sigma] with sigma >= 0, got {v}")
        return self


class SuccessSpec(Strict):
    """What a sample must meet, per controller: max |e_i(T)| and max_i peak |Q_i| / limit_i."""

    final_error_q: Annotated[float, Field(gt=0)] | None = None
    final_error_qd: Annotated[float, Field(gt=0)] | None = None
    peak_torque_ratio: Annotated[float, Field(gt=0)] | None = None
    controllers: list[str] | None = None   # default: every controller of stages.track (else the replay)


class SweepSpec(Strict):
    """``pipeline sweep``: the plan computed once, replay and track run on sampled plants."""

    samples: Annotated[int, Field(ge=1, le=10_000_000)] = 100
    seed: Annotated[int, Field(ge=0)] = 0
    params: dict[str, DistributionSpec] = Field(min_length=1)
    gains: dict[str, dict[str, Annotated[list[Annotated[float, Field(ge=0)]], Field(min_length=1)]]] = {}
    success: SuccessSpec = SuccessSpec()
    worst: Annotated[int, Field(ge=0, le=100)] = 5
    # samples integrated together as one stacked ODE (pipeline.sim.batch): each sample's error
    # control is that of a run of its own, its values equal `pipeline run` to the tolerances;
    # 1 integrates every sample alone (equal to `pipeline run` to the bit)
    stack: Annotated[int, Field(ge=1, le=1024)] = 32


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
    sweep: SweepSpec | None = None
