"""Robot models behind one interface (see robot.Robot)."""

from pipeline.robots.registry import MODEL_NAMES, build_robot
from pipeline.robots.robot import Robot

__all__ = ["Robot", "build_robot", "MODEL_NAMES"]
