"""Pinocchio twins of the closed-form textbook models, for cross-checks.

Each function maps a textbook model (with its parameters) to the chain spec of the same
mechanism (see :mod:`pipeline.robots.chain` for the format); :func:`pinocchio_equivalent` builds
the ChainRobot. All planar models move in the x-y plane with gravity along -y, so the joint
coordinates mean the same as in :mod:`pipeline.robots.textbook`:

- pendulum (15.80): revolute +z, th from the downward vertical, C at (0, -l) for th = 0;
- inverted_pendulum (15.50)/(15.100): revolute about -z, th from the upward vertical, C at
  (0, l) for th = 0, so that th > 0 moves the tip towards +x as in the closed form;
- planar_2r (15.55)-(15.64): revolute +z twice, th1 from +x, th2 relative, link i a rod along
  its x axis with centre at r_i and central inertia I_i (Izz = Iyy = I_i);
- planar_pr: prismatic along +x carrying m1, then revolute +z with m2 at l2.

The mass-spring-damper (15.6) has no equivalent: a spring is not a rigid-body element.
"""

from __future__ import annotations

from pipeline.robots.chain import ChainRobot
from pipeline.robots.robot import Robot
from pipeline.spec.faults import ModelError


def _gravity(p):
    return [0.0, -p["g"], 0.0]


def pendulum_spec(p: dict) -> dict:
    """Pendulum about the downward vertical; central inertia I - m l^2 (parallel axes)."""
    Ic = p["I"] - p["m"] * p["l"] ** 2
    if Ic < -1e-12:
        raise ModelError(f"pendulum: I = {p['I']:g} < m l^2 = {p['m'] * p['l'] ** 2:g}: no rigid "
                         "body has its centre at l with that pivot inertia")
    return {"name": "pendulum_pin", "gravity": _gravity(p), "ee": [0.0, -p["l"], 0.0],
            "links": [{"type": "revolute", "axis": "z", "mass": p["m"], "com": [0.0, -p["l"], 0.0],
                       "inertia": [0.0, 0.0, max(Ic, 0.0)], "damping": p["c"]}]}


def inverted_pendulum_spec(p: dict) -> dict:
    """Point mass m at l above the pivot for th = 0; axis -z so th > 0 tips towards +x."""
    return {"name": "inverted_pendulum_pin", "gravity": _gravity(p), "ee": [0.0, p["l"], 0.0],
            "links": [{"type": "revolute", "axis": "-z", "mass": p["m"], "com": [0.0, p["l"], 0.0],
                       "damping": p["c"]}]}


def planar_2r_spec(p: dict) -> dict:
    """Two rods along their joint x axes: centre at r_i, central Iyy = Izz = I_i."""
    return {"name": "planar_2r_pin", "gravity": _gravity(p), "ee": [p["l2"], 0.0, 0.0],
            "links": [{"type": "revolute", "axis": "z", "mass": p["m1"], "com": [p["r1"], 0.0, 0.0],
                       "inertia": [0.0, p["I1"], p["I1"]]},
                      {"type": "revolute", "axis": "z", "origin": [p["l1"], 0.0, 0.0],
                       "mass": p["m2"], "com": [p["r2"], 0.0, 0.0],
                       "inertia": [0.0, p["I2"], p["I2"]]}]}


def planar_pr_spec(p: dict) -> dict:
    """Slider (point mass m1) along +x, then a revolute joint with point mass m2 at l2."""
    return {"name": "planar_pr_pin", "gravity": _gravity(p), "ee": [p["l2"], 0.0, 0.0],
            "links": [{"type": "prismatic", "axis": "x", "mass": p["m1"]},
                      {"type": "revolute", "axis": "z", "mass": p["m2"],
                       "com": [p["l2"], 0.0, 0.0]}]}


SPECS = {"pendulum": pendulum_spec, "inverted_pendulum": inverted_pendulum_spec,
         "planar_2r": planar_2r_spec, "planar_pr": planar_pr_spec}
"""Textbook model name -> function(params) -> chain spec."""


def equivalent_spec(robot: Robot) -> dict:
    """The chain spec of the mechanism that ``robot`` (a textbook model) describes."""
    if robot.name not in SPECS:
        raise ModelError(f"{robot.name}: no Pinocchio equivalent (have: {sorted(SPECS)})")
    return SPECS[robot.name](robot.params)


def pinocchio_equivalent(robot: Robot) -> ChainRobot:
    """The ChainRobot twin of a textbook model, with the same parameters."""
    return ChainRobot.from_spec(equivalent_spec(robot))
