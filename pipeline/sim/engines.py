"""Which engine simulates a stage's runs (``stages.replay.engine`` / ``stages.track.engine``),
and the record of it that summary.json and the report show for every run."""

from __future__ import annotations

from pipeline.sim.settings import OnMujoco


def mujoco_settings(spec, *, half_step: bool = False):
    """The MujocoSettings of a replay/track spec with ``engine: mujoco`` (its ``mujoco`` block, or
    the defaults), or None for the default engine; ``half_step`` halves the step (the check run)."""
    if spec.engine != "mujoco":
        return None
    from pipeline.sim.mujoco_plant import MujocoSettings  # imports mujoco: only when asked for

    m = spec.mujoco
    step, integrator = (1e-4, "RK4") if m is None else (m.max_step, m.integrator)
    return MujocoSettings(max_step=step / 2 if half_step else step, integrator=integrator)


def plant_on(robot, spec, *, half_step: bool = False):
    """``robot`` as the plant of the spec's engine: itself (default engine) or OnMujoco."""
    settings = mujoco_settings(spec, half_step=half_step)
    return robot if settings is None else OnMujoco(robot, settings)


def engine_record(spec, sim, law=None) -> dict:
    """How one run of a replay/track spec is integrated: ``engine`` ('mujoco', or the default
    engine's backend), ``integrator`` and ``timestep`` (s, or 'adaptive'), with ``description``
    in words. ``law`` (a Law; None: the open-loop replay) picks the default engine's path: law qp
    always runs on scipy, a sampled law on scipy or on fixed DOP853 steps (``simulate.sampled``)."""
    settings = mujoco_settings(spec)
    if settings is not None:
        return {"engine": "mujoco", "integrator": settings.integrator, "timestep": settings.max_step,
                "description": settings.describe()}
    compiled = sim.backend == "casadi" and (law is None or (law.kind != "qp" and law.sampling is None))
    if law is not None and law.sampling is not None and sim.sampled == "fixed":
        return {"engine": "scipy", "integrator": "DOP853", "timestep": "<= 1 ms fixed steps per held interval",
                "description": "scipy DOP853 in fixed steps <= 1 ms on each held-torque interval"}
    name, method = ("casadi", "CVODES Adams") if compiled else ("scipy", sim.method)
    return {"engine": name, "integrator": method, "timestep": "adaptive",
            "description": f"{name} ({method}) rtol={sim.rtol:g} atol={sim.atol:g}, restarted at every break"}
