"""Build a Robot from the ``robot`` section of a problem file."""

from __future__ import annotations

from pipeline.robots.robot import Robot
from pipeline.robots.textbook import TEXTBOOK_MODELS

MODEL_NAMES = tuple(sorted(TEXTBOOK_MODELS)) + ("chain", "urdf")


def build_robot(model: str, params: dict | None = None, chain=None, urdf: str | None = None,
                base_dir=None, locked_joints: dict | None = None) -> Robot:
    """Return the Robot named ``model`` with ``params`` (validated by the problem schema)."""
    if model in TEXTBOOK_MODELS:
        return TEXTBOOK_MODELS[model](params)
    from pipeline.robots import chain as chain_mod  # Pinocchio-backed; imported only when used

    if model == "chain":
        return chain_mod.ChainRobot.from_spec(chain, params)
    if model == "urdf":
        return chain_mod.ChainRobot.from_urdf(urdf, params, base_dir=base_dir, locked_joints=locked_joints)
    raise KeyError(model)
