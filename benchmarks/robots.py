"""Robots of the joint-count scaling benchmark that the chapter does not have: a 3R planar arm and
a 6R spatial arm, both as chain specs for ``pipeline.robots.chain.ChainRobot.from_spec`` (the
YAML ``robot: {model: chain, chain: [...]}`` of a problem file), with a rest-to-rest task each.

Conventions of the chain spec (see the ChainRobot module docstring): every link dict is one
joint and the rigid body it moves; ``origin`` is the joint frame's origin in the previous joint
frame at q = 0, ``axis`` the joint axis in its own frame, ``com`` / ``inertia`` the link's centre
of mass and central inertia in the joint frame. A problem file's ``chain`` is a plain list of
links, so gravity is the spec default [0, -9.81, 0]: **y is up** for both arms.

3R planar (``PLANAR_3R``)
    Three revolute joints about +z in the x-y plane, point masses at the link ends (like the 2R
    of exercise 8, one link more):

    ======  ==========  ==========  ===============
    joint   length [m]  mass [kg]   |Q| limit [N m]
    ======  ==========  ==========  ===============
    q1      1.0         2.0         150
    q2      0.8         1.5         80
    q3      0.5         0.5         20
    ======  ==========  ==========  ===============

    Holding torques at the stretched start (0, 0, 0): G = (57.4, 18.1, 2.45) N m, well inside
    the limits. Task: rest to rest (0, 0, 0) -> (pi/2, -pi/4, pi/4) rad.

6R spatial (``SPATIAL_6R``)
    A UR5-like arm: link lengths, offsets, masses and joint torque ratings from Universal
    Robots' published UR5 data (a2 = 0.425 m, a3 = 0.39225 m, d1 = 0.089159 m, shoulder
    offset 0.13585 m, elbow offset 0.1197 m, d4 = 0.093 m, d5 = 0.09465 m, d6 = 0.0823 m;
    masses 3.7, 8.393, 2.275, 1.219, 1.219, 0.1879 kg; 150 N m on the three large joints, 28 N m
    on the wrist), with a 1 kg payload lumped into the last link 0.0823 m along the tool axis.
    Link inertias are the uniform-rod values m L^2 / 12 about the axes across each arm link,
    small spheres for the wrist bodies (the published UR5 URDF uses the same kind of estimate).
    At q = 0 the arm is stretched horizontally along +x; joint 1 (base) turns about the vertical
    +y, joints 2-4 (shoulder, elbow, wrist 1) about the horizontal +z, joint 5 (wrist 2) about
    +y in its frame, joint 6 (wrist 3) about +z in its frame.
    Holding torque at the start: |G| < 60 N m on the shoulder, i.e. < 40 % of its limit.
    Task: rest to rest q0 = (0, 0.6, -1.2, 0.6, 0, 0) -> qf = (1.2, 0.3, -0.8, 0.5, 0.8, 1.0) rad:
    every joint moves, the base by 69 deg.
"""

from __future__ import annotations

import math
from pathlib import Path

import yaml


def _rod(m: float, L: float, thin: float = 0.05) -> list[float]:
    """Central inertia [Ixx, Iyy, Izz] of a rod of mass m, length L along x, radius ~thin."""
    across = m * L**2 / 12 + m * thin**2 / 4
    return [m * thin**2 / 2, across, across]


def _sphere(m: float, r: float) -> list[float]:
    s = 0.4 * m * r**2
    return [s, s, s]


ARMATURE = 0.1  # kg m^2, reflected rotor inertia per joint (MuJoCo Menagerie's UR5e uses 0.1)


def _with_armature(inertia: list[float], axis: str) -> list[float]:
    """Lump the joint's armature into its link's inertia about the joint axis (the chain spec has
    no armature key; see the module docstring for what this approximation changes)."""
    out = list(inertia)
    out["xyz".index(axis)] += ARMATURE
    return out


PLANAR_3R = {
    "name": "planar_3r",
    "chain": [
        {"name": "q1", "type": "revolute", "axis": "z", "origin": [0.0, 0.0, 0.0],
         "mass": 2.0, "com": [1.0, 0.0, 0.0]},
        {"name": "q2", "type": "revolute", "axis": "z", "origin": [1.0, 0.0, 0.0],
         "mass": 1.5, "com": [0.8, 0.0, 0.0]},
        {"name": "q3", "type": "revolute", "axis": "z", "origin": [0.8, 0.0, 0.0],
         "mass": 0.5, "com": [0.5, 0.0, 0.0]},
    ],
    "torque_limits": [150.0, 80.0, 20.0],
    "q0": [0.0, 0.0, 0.0],
    "qf": [math.pi / 2, -math.pi / 4, math.pi / 4],
}

_PAYLOAD = 1.0
SPATIAL_6R = {
    "name": "ur5_like_6r",
    "chain": [
        {"name": "base", "type": "revolute", "axis": "y", "origin": [0.0, 0.0, 0.0],
         "mass": 3.7, "com": [0.0, 0.0445, 0.0], "inertia": _with_armature([0.0103, 0.00666, 0.0103], "y")},
        {"name": "shoulder", "type": "revolute", "axis": "z", "origin": [0.0, 0.089159, 0.13585],
         "mass": 8.393, "com": [0.2125, 0.0, 0.0], "inertia": _with_armature(_rod(8.393, 0.425, 0.06), "z")},
        {"name": "elbow", "type": "revolute", "axis": "z", "origin": [0.425, 0.0, -0.1197],
         "mass": 2.275, "com": [0.196, 0.0, 0.0], "inertia": _with_armature(_rod(2.275, 0.39225, 0.04), "z")},
        {"name": "wrist1", "type": "revolute", "axis": "z", "origin": [0.39225, 0.0, 0.0],
         "mass": 1.219, "com": [0.0, 0.0, 0.0465], "inertia": _with_armature(_sphere(1.219, 0.045), "z")},
        {"name": "wrist2", "type": "revolute", "axis": "y", "origin": [0.0, 0.0, 0.093],
         "mass": 1.219, "com": [0.0, -0.0473, 0.0], "inertia": _with_armature(_sphere(1.219, 0.045), "y")},
        {"name": "wrist3", "type": "revolute", "axis": "z", "origin": [0.0, -0.09465, 0.0],
         "mass": 0.1879 + _PAYLOAD, "com": [0.0, 0.0, 0.0823 * _PAYLOAD / (0.1879 + _PAYLOAD)],
         "inertia": _with_armature(_sphere(0.1879 + _PAYLOAD, 0.04), "z")},
    ],
    "torque_limits": [150.0, 150.0, 150.0, 28.0, 28.0, 28.0],
    "q0": [0.0, 0.6, -1.2, 0.6, 0.0, 0.0],
    "qf": [1.2, 0.3, -0.8, 0.5, 0.8, 1.0],
}

ARMS = {"planar_3r": PLANAR_3R, "ur5_like_6r": SPATIAL_6R}


def problem_dict(arm: dict, *, cubic: bool = True) -> dict:
    """A problem file (as a dict) that runs only the optimal stage on ``arm``."""
    n = len(arm["chain"])
    return {
        "title": f"benchmark: time-optimal rest-to-rest motion of {arm['name']}",
        "source": "benchmarks/robots.py (benchmark only, not a chapter problem)",
        "robot": {"model": "chain", "chain": arm["chain"], "torque_limits": arm["torque_limits"]},
        "task": {"start": {"q": arm["q0"], "qd": [0.0] * n},
                 "goal": {"q": arm["qf"], "qd": [0.0] * n}},
        "stages": {"optimal": {"cubic": cubic}},
    }


def write_problem(arm: dict, folder: Path, **kw) -> Path:
    """Write the problem YAML of ``arm`` into ``folder`` (a temporary directory) and return it."""
    path = Path(folder) / f"bench_{arm['name']}.yaml"
    path.write_text(yaml.safe_dump(problem_dict(arm, **kw), sort_keys=False))
    return path
