"""Chain specs against hand-derived rigid-body values (written from mutation survivors of
robots/chain.py).

The Pinocchio comparisons in test_chain_pinocchio.py check the CasADi RNEA against pin.rnea on
the *same* pinocchio.Model, so a fault in how the spec is read into that model (an axis name, a
default, a bound) is invisible to them. Here the expected values come from the spec by hand:
one link about a fixed axis a through the joint origin, mass m at c, central inertia Ic:

    D = a . Ic a + m |c - (c . a) a|^2          (parallel-axis theorem)
    G(0) = -a . (c x m g)                       (holding torque against gravity g)
    prismatic along a:  D = m,  G = -m a . g
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from pipeline.robots.chain import ChainRobot, build_model, rnea_sx
from pipeline.spec.faults import ModelError

TOL = dict(rtol=1e-12, atol=1e-12)  # closed forms of O(1) quantities: rounding only
MASS, COM, ICOM = 2.0, np.array([0.3, 0.5, 0.7]), np.diag([0.01, 0.02, 0.03])
GRAV = np.array([1.0, -2.0, -9.81])  # no component zero, so every axis sees gravity
NAMED = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1), "-x": (-1, 0, 0), "-y": (0, -1, 0), "-z": (0, 0, -1)}


def _one_link(axis, kind="revolute", inertia=None, gravity=GRAV):
    link = {"type": kind, "axis": axis, "mass": MASS, "com": COM.tolist(),
            "inertia": np.diag(ICOM).tolist() if inertia is None else inertia}
    return ChainRobot.from_spec({"links": [link], "gravity": list(gravity)})


def _hand(a, kind="revolute", Ic=ICOM):
    a = np.asarray(a, float) / np.linalg.norm(a)
    if kind == "prismatic":
        return MASS, -MASS * a @ GRAV
    perp = COM - (COM @ a) * a
    return a @ Ic @ a + MASS * perp @ perp, -a @ np.cross(COM, MASS * GRAV)


def _both_paths(robot, q=(0.0,)):
    """(D, G) from Pinocchio's numeric path and from the CasADi RNEA (Robot.D/G of the base class)."""
    sym_D, sym_G = np.array(robot.fn.D(q)).item(), np.array(robot.fn.G(q)).item()
    return (robot.D(q).item(), robot.G(q).item()), (sym_D, sym_G)


@pytest.mark.parametrize("kind", ["revolute", "prismatic"])
@pytest.mark.parametrize("name", NAMED)
def test_named_axes_give_the_hand_inertia_and_gravity_torque(name, kind):
    expected = _hand(NAMED[name], kind)
    for got in _both_paths(_one_link(name, kind)):
        np.testing.assert_allclose(got, expected, **TOL)


@pytest.mark.parametrize("axis, joint", [([0, 1, 0], "JointModelRY"), ([0, 0, 2], "JointModelRZ"),
                                         ([0, 3, 4], "JointModelRevoluteUnaligned")])
def test_vector_axes_are_normalised_and_unaligned_ones_stay_unaligned(axis, joint):
    robot = _one_link(axis)
    assert robot.model.joints[1].shortname() == joint
    for got in _both_paths(robot):
        np.testing.assert_allclose(got, _hand(axis), **TOL)


def test_full_inertia_matrix_is_used_as_given():
    # a symmetric 3x3 with off-diagonal terms, about the unaligned axis (0, 0.6, 0.8)
    Ic = np.array([[0.05, 0.01, 0.0], [0.01, 0.06, 0.002], [0.0, 0.002, 0.07]])
    robot = _one_link([0, 3, 4], inertia=Ic.tolist())
    np.testing.assert_allclose(robot.model.inertias[1].inertia, Ic, **TOL)
    for got in _both_paths(robot):
        np.testing.assert_allclose(got, _hand([0, 3, 4], Ic=Ic), **TOL)


def test_x_axis_revolute_then_prismatic_rnea_matches_pinocchio_without_optional_arguments():
    # rnea_sx called as a user would (no info, no transforms, gravity by default) vs pin.rnea
    model, _, _, _ = build_model({"links": [
        {"type": "revolute", "axis": "x", "mass": 1.5, "com": [0.1, 0.4, 0.2], "inertia": 0.02},
        {"type": "prismatic", "axis": "y", "origin": [0.0, 0.5, 0.0], "mass": 0.8, "com": [0.0, 0.1, 0.3]}],
        "gravity": list(GRAV)})
    q, qd, qdd = np.array([0.4, 0.2]), np.array([-1.1, 0.7]), np.array([0.3, -2.0])
    ref = pin.rnea(model, model.createData(), q, qd, qdd)
    got = np.array(ca.evalf(rnea_sx(model, ca.DM(q), ca.DM(qd), ca.DM(qdd)))).ravel()
    np.testing.assert_allclose(got, ref, **TOL)
    ref0 = pin.rnea(model, model.createData(), q, qd, qdd) - pin.computeGeneralizedGravity(
        model, model.createData(), q)
    got0 = np.array(ca.evalf(rnea_sx(model, ca.DM(q), ca.DM(qd), ca.DM(qdd), gravity=False))).ravel()
    np.testing.assert_allclose(got0, ref0, **TOL)


def test_defaults_of_a_bare_link():
    # module docstring: gravity [0, -9.81, 0], mass 0, damping 0, axis z
    model, ee, damping, name = build_model([{"type": "revolute"}])
    assert model.gravity.linear.tolist() == [0.0, -9.81, 0.0]
    assert model.inertias[1].mass == 0.0 and damping.tolist() == [0.0]
    assert model.joints[1].shortname() == "JointModelRZ" and ee is None and name == "chain"


@pytest.mark.parametrize("key, at_bound, beyond", [
    ("mass", 1e5, 1.5e5), ("damping", 1e6, 1.5e6), ("inertia", 1e5, 1.5e5),
    ("origin", [1e3, 0, 0], [1.5e3, 0, 0]), ("com", [0, -1e3, 0], [0, -1.5e3, 0])])
def test_physical_bounds_are_inclusive_and_exact(key, at_bound, beyond):
    # the documented bounds (MAX_MASS 1e5 kg, damping 1e6, MAX_INERTIA 1e5, MAX_LENGTH 1e3 m)
    build_model([{"type": "revolute", key: at_bound}])
    with pytest.raises(ModelError, match=rf"chain\[0\]\.{key}: .*(<=|within)"):
        build_model([{"type": "revolute", key: beyond}])


def test_gravity_bound_is_inclusive_and_exact():
    build_model({"links": [{"type": "revolute"}], "gravity": [0, -1e3, 0]})
    with pytest.raises(ModelError, match=r"chain\.gravity: each entry must be within \+-1000"):
        build_model({"links": [{"type": "revolute"}], "gravity": [0, -1.5e3, 0]})


def test_inertia_rounding_allowance_is_one_picounit():
    # eigenvalue exactly -1e-12 is rounding (accepted, clipped to the singular inertia it stands
    # for, which Pinocchio accepts); -1.5e-12 is a negative moment (refused)
    model, *_ = build_model([{"type": "revolute", "inertia": [1.0, 1.0, -1e-12]}])
    np.testing.assert_allclose(model.inertias[1].inertia, np.diag([1.0, 1.0, 0.0]), rtol=0, atol=1e-15)
    rot = pin.rpy.rpyToMatrix(0.3, -0.7, 1.1)   # the same, not diagonal: clipped in its eigenbasis
    model, *_ = build_model([{"type": "revolute", "inertia": (rot @ np.diag([2.0, 1.0, -1e-13]) @ rot.T).tolist()}])
    np.testing.assert_allclose(model.inertias[1].inertia, rot @ np.diag([2.0, 1.0, 0.0]) @ rot.T, rtol=0, atol=1e-14)
    with pytest.raises(ModelError, match="positive semi-definite"):
        build_model([{"type": "revolute", "inertia": [1.0, 1.0, -1.5e-12]}])


@pytest.mark.parametrize("spec, message", [
    ([{"type": "revolute", "origin": [True, 0, 0]}], r"chain\[0\]\.origin: must be 3 finite numbers"),
    ([{"type": "revolute", "axis": [0, 0, 0]}], r"chain\[0\]\.axis: must be non-zero"),
    ("links", "chain: must be a non-empty list of links"),
    ([], "chain: must be a non-empty list of links")])
def test_malformed_specs_are_named(spec, message):
    with pytest.raises(ModelError, match=message):
        build_model(spec)


def test_template_is_immutable():
    robot = _one_link("z")
    with pytest.raises(dataclasses.FrozenInstanceError):
        robot._template.name = "other"  # type: ignore[misc]


PLANAR = [{"type": "revolute", "mass": 1.0, "com": [0.5, 0, 0]},
          {"type": "revolute", "origin": [1.0, 0, 0.2], "mass": 1.0, "com": [0.5, 0, 0]}]


@pytest.mark.parametrize("change, planar", [
    ({}, True),
    ({"gravity": [0.0, -9.81, 0.5]}, False),                  # gravity leaves the plane
    ({0: {"rpy": [0.0, 0.3, 0.0]}}, False),                   # first joint frame tilted
    ({1: {"rpy": [np.pi, 0.0, 0.0]}}, False),                 # flipped about x, not about z
    ({1: {"rpy": [0.0, 0.0, 0.7]}}, True),                    # about z only: still planar
    ({1: {"axis": [0, 1e-3, 1]}}, False),                     # revolute axis off z
    ({1: {"type": "prismatic", "axis": "x"}}, True),
    ({1: {"type": "prismatic", "axis": [1, 0, 1e-3]}}, False)])  # prismatic axis leaves the plane
def test_planar_classification_follows_the_docstring(change, planar):
    links = [dict(link) for link in PLANAR]
    for i, upd in change.items():
        if isinstance(i, int):
            links[i].update(upd)
    spec = {"links": links, "gravity": change.get("gravity", [0.0, -9.81, 0.0])}
    robot = ChainRobot.from_spec(spec)
    assert robot.planar is planar
    assert robot.ee(np.zeros(2)).shape == ((2,) if planar else (3,))
