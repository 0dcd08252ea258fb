"""Optimal-trajectory and tracking-control pipeline for robot manipulators.

The executable companion of the robot-control chapter (cited as (15.N)): a YAML problem file goes
through the stages ``optimal`` -> ``replay`` -> ``track`` (or ``analysis``) into a report.
"""

__version__ = "0.1.0"
