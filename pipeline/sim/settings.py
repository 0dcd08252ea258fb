"""How a plant is integrated: tolerances, output samples and a wall-time bound, as one frozen record."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Integration:
    """Integrator settings shared by the CVODES, stacked-CVODES and scipy paths.

    Attributes
    ----------
    rtol, atol : float        relative and absolute tolerances
    samples : int             output samples per run (spread over the pieces by their length)
    max_wall_time : float     s of computing after which a run stops with OutOfWallTime
    method : str              scipy's solve_ivp method (the scipy path only)
    """

    rtol: float
    atol: float
    samples: int = 400
    max_wall_time: float = 300.0
    method: str = "DOP853"

    @classmethod
    def of(cls, sim, rtol: float | None = None) -> Integration:
        """The settings of ``config.simulate`` (pipeline.spec.config.SimulateConfig); ``rtol`` overrides its rtol."""
        return cls(sim.rtol if rtol is None else rtol, sim.atol, sim.samples, sim.max_wall_time, sim.method)


@dataclass(frozen=True, eq=False)
class OnMujoco:
    """A plant to be simulated on MuJoCo (the stages' ``engine: mujoco``): ``robot`` (a
    ChainRobot, perturbed or not) compiled by pipeline.sim.mujoco_plant, integrated with
    ``settings`` (a MujocoSettings). Passed where a plant goes (pipeline.sim.runs.simulate_law),
    so the controllers and their kernel are the same on either engine."""

    robot: object
    settings: object

    @property
    def nq(self) -> int:
        return int(self.robot.nq)  # type: ignore[attr-defined]
