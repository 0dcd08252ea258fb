"""Robot models behind one interface (see robot.Robot)."""

from pipeline.robots.robot import Robot
from pipeline.robots.registry import build_robot, MODEL_NAMES

__all__ = ["Robot", "build_robot", "MODEL_NAMES"]
