"""ChainRobot: the CasADi RNEA against Pinocchio, Pinocchio identities, every textbook model
against its Pinocchio twin (two independent derivations of the same mechanism), and chain specs
against hand-derived rigid-body values.

The Pinocchio comparisons check the CasADi RNEA against pin.rnea on the *same* pinocchio.Model,
so a fault in how the spec is read into that model (an axis name, a default, a bound) is invisible
to them. The hand values come from the spec: one link about a fixed axis a through the joint
origin, mass m at c, central inertia Ic:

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

from pipeline.robots import build_robot
from pipeline.robots.chain import ChainRobot, build_model, rnea_sx
from pipeline.robots.pin_equivalents import pinocchio_equivalent
from pipeline.robots.textbook import InvertedPendulum, MassSpringDamper, Pendulum, Planar2R, PlanarPR
from pipeline.spec.faults import ModelError

RTOL, ATOL = 1e-10, 1e-10  # both sides are exact up to rounding of O(1) quantities

# A 3-D chain that exercises every transcribed case: unaligned axes, rotated joint frames, a
# prismatic joint, an offset centre of mass, full inertia, gravity not along a frame axis.
SPATIAL = {
    "name": "spatial3",
    "gravity": [0.3, -9.81, 1.0],
    "ee": [0.5, 0.0, 0.1],
    "links": [
        {"type": "revolute", "axis": "z", "mass": 1.3, "com": [0.4, 0.1, 0.05], "inertia": [0.1, 0.2, 0.3]},
        {"type": "prismatic", "axis": [1, 1, 0.3], "origin": [1, 0.2, 0.1], "rpy": [0.3, -0.2, 0.5],
         "mass": 0.7, "com": [0.1, 0.2, 0.3],
         "inertia": [[0.05, 0.01, 0], [0.01, 0.06, 0.002], [0, 0.002, 0.07]]},
        {"type": "revolute", "axis": [0.2, -0.5, 1], "origin": [0.3, 0, 0.2], "mass": 0.5,
         "com": [0.3, 0, 0], "inertia": 0.01, "damping": 0.2},
    ],
}

EX394 = dict(m1=1, m2=1, l1=1, l2=1, r1=0.5, r2=0.5, I1=1 / 12, I2=1 / 12)
TEXTBOOK = {
    "pendulum_point": Pendulum(dict(m=1.0, l=1.0)),
    "pendulum_body": Pendulum(dict(m=1.2, l=0.7, I=0.8, c=0.1)),
    "inverted_pendulum": InvertedPendulum(dict(m=1.0, l=1.0, c=0.2)),
    "planar_2r_point": Planar2R(dict(m1=1, m2=1, l1=1, l2=1)),
    "planar_2r_massive_ex394": Planar2R(EX394),
    "planar_pr": PlanarPR(dict(m1=1, m2=1, l2=1)),
}


def _states(n, count=20, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.uniform(-np.pi, np.pi, size=(3, n)) for _ in range(count)]


def _sym_values(robot, q, qd):
    D = np.array(robot.fn.D(q))
    H = np.array(robot.fn.H(q, qd)).ravel()
    G = np.array(robot.fn.G(q)).ravel()
    return D, H, G


@pytest.fixture(scope="module")
def spatial():
    return ChainRobot.from_spec(SPATIAL)


def test_casadi_rnea_matches_pinocchio(spatial):
    # reference: pin.rnea / pin.crba / pin.computeGeneralizedGravity on the same pinocchio.Model
    m, d = spatial.model, spatial.model.createData()
    for q, qd, qdd in _states(spatial.nq):
        D, H, G = _sym_values(spatial, q, qd)
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(D, M, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(G, pin.computeGeneralizedGravity(m, d, q), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(H, pin.nonLinearEffects(m, d, q, qd) - G + spatial.damping * qd,
                                   rtol=RTOL, atol=ATOL)
        tau = np.array(spatial.fn.id(q, qd, qdd)).ravel()
        np.testing.assert_allclose(tau, pin.rnea(m, d, q, qd, qdd) + spatial.damping * qd,
                                   rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(np.array(spatial.fn.ee(q)).ravel(), spatial.ee(q), rtol=RTOL, atol=ATOL)


def test_aba_inverts_rnea(spatial):
    # identity: forward_dynamics(inverse_dynamics(qdd)) == qdd, Pinocchio and CasADi paths
    for q, qd, qdd in _states(spatial.nq, seed=1):
        tau = spatial.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(spatial.forward_dynamics(q, qd, tau), qdd, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(np.array(spatial.fn.fd(q, qd, tau)).ravel(), qdd, rtol=1e-9, atol=1e-9)


def test_spatial_chain_is_not_planar(spatial):
    assert not spatial.planar and spatial.ee(np.zeros(3)).shape == (3,)


@pytest.mark.parametrize("key", list(TEXTBOOK))
def test_textbook_model_matches_pinocchio_twin(key):
    # reference: the closed forms of textbook.py (Lagrange by hand) vs Pinocchio on the chain
    # built from the same kinematic description (pin_equivalents.py)
    tb = TEXTBOOK[key]
    twin = pinocchio_equivalent(tb)
    assert twin.planar and twin.JOINTS == tb.JOINTS
    for q, qd, qdd in _states(tb.nq, seed=2):
        np.testing.assert_allclose(twin.D(q), tb.D(q), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(twin.H(q, qd), tb.H(q, qd), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(twin.G(q), tb.G(q), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(twin.ee(q), tb.ee(q), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(twin.forward_dynamics(q, qd, qdd), tb.forward_dynamics(q, qd, qdd),
                                   rtol=1e-9, atol=1e-9)
        # the CasADi RNEA of the twin is a third derivation
        D, H, G = _sym_values(twin, q, qd)
        np.testing.assert_allclose(D, tb.D(q), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(H, tb.H(q, qd), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(G, tb.G(q), rtol=RTOL, atol=ATOL)


def test_mass_spring_damper_has_no_twin():
    with pytest.raises(ModelError, match="no Pinocchio equivalent"):
        pinocchio_equivalent(MassSpringDamper(dict(m=1, k=1)))


def test_perturbed_plant_is_same_model_with_new_parameters():
    # exercise 8's perturbation (masses +10%) and exercise 9's (g +10%), on chain and closed form
    tb = Planar2R(dict(m1=1, m2=1, l1=1, l2=1))
    twin = pinocchio_equivalent(tb)
    q, qd = np.array([0.4, -0.7]), np.array([0.3, 0.5])
    pert = tb.with_params(m1=1.1, m2=1.1)
    for chain in (twin.with_params(mass_scale=1.1), twin.with_params(m1=1.1, m2=1.1)):
        np.testing.assert_allclose(chain.D(q), pert.D(q), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(chain.H(q, qd), pert.H(q, qd), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(chain.G(q), pert.G(q), rtol=RTOL, atol=ATOL)
    pr = PlanarPR(dict(m1=1, m2=1, l2=1))
    pr_twin = pinocchio_equivalent(pr).with_params(g=10.791)
    np.testing.assert_allclose(pr_twin.G(q), pr.with_params(g=10.791).G(q), rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(np.array(pr_twin.fn.G(q)).ravel(), pr_twin.G(q), rtol=RTOL, atol=ATOL)
    flipped = pinocchio_equivalent(pr).with_params(gravity=[0, 10.791, 0])
    np.testing.assert_allclose(flipped.G(q), -pr_twin.G(q), rtol=RTOL, atol=ATOL)
    assert twin.params["m1"] == 1.0  # the nominal model is untouched


def test_registry_builds_chain():
    spec = {"links": [{"type": "revolute", "axis": "z", "mass": 2.0, "com": [0.5, 0, 0]}], "ee": [1, 0, 0]}
    r = build_robot("chain", {"mass_scale": 1.5}, chain=spec)
    np.testing.assert_allclose(r.G([0.0]), [1.5 * 2.0 * 9.81 * 0.5], rtol=RTOL)
    np.testing.assert_allclose(r.ee([np.pi / 2]), [0.0, 1.0], atol=1e-12)


def test_spec_errors_are_all_reported():
    bad = {"links": [{"type": "revolut", "axis": "w", "mas": 1}, {"type": "prismatic", "mass": -1}]}
    with pytest.raises(ModelError) as info:
        ChainRobot.from_spec(bad)
    msg = str(info.value)
    for part in ("chain.links[0].type", "chain.links[0].axis", "did you mean 'mass'",
                 "chain.links[1].mass"):
        assert part in msg


URDF = """<?xml version="1.0"?>
<robot name="two_link">
  <link name="base"/>
  <link name="link1">
    <inertial><origin xyz="0.5 0 0"/><mass value="1"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.0833333333333" iyz="0" izz="0.0833333333333"/></inertial>
  </link>
  <link name="link2">
    <inertial><origin xyz="0.5 0 0"/><mass value="1"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.0833333333333" iyz="0" izz="0.0833333333333"/></inertial>
  </link>
  <link name="tip"/>
  <joint name="theta1" type="revolute"><parent link="base"/><child link="link1"/>
    <axis xyz="0 0 1"/><limit lower="-10" upper="10" effort="100" velocity="10"/></joint>
  <joint name="theta2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/><limit lower="-10" upper="10" effort="100" velocity="10"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="link2"/><child link="tip"/><origin xyz="1 0 0"/></joint>
</robot>
"""


def test_urdf_chain_matches_example_394(tmp_path):
    # reference: the corrected closed form of Example 394 (textbook.Planar2R); URDF inertia
    # 1/12 is written to 13 digits, hence atol 1e-11 on D
    (tmp_path / "arm").mkdir()
    (tmp_path / "arm" / "two_link.urdf").write_text(URDF)
    r = build_robot("urdf", {"gravity": [0, -9.81, 0], "ee_frame": "tip"}, urdf="arm/two_link.urdf",
                    base_dir=tmp_path)
    tb = Planar2R(EX394)
    assert r.planar and r.joint_names == ("theta1", "theta2")
    for q, qd, _ in _states(2, count=5, seed=3):
        np.testing.assert_allclose(r.D(q), tb.D(q), rtol=0, atol=1e-11)
        np.testing.assert_allclose(r.H(q, qd), tb.H(q, qd), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(r.G(q), tb.G(q), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(r.ee(q), tb.ee(q), rtol=RTOL, atol=ATOL)
        D, H, G = _sym_values(r, q, qd)
        np.testing.assert_allclose(D, r.D(q), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(np.array(r.fn.ee(q)).ravel(), r.ee(q), rtol=RTOL, atol=ATOL)
    with pytest.raises(ModelError, match="did you mean 'tip'"):
        ChainRobot.from_urdf(tmp_path / "arm" / "two_link.urdf", ee_frame="tipp")
    with pytest.raises(ModelError, match="not found"):
        ChainRobot.from_urdf("missing.urdf", base_dir=tmp_path)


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


def test_axis_null_is_the_default_z():
    model, *_ = build_model([{"type": "revolute", "axis": None}])
    assert model.joints[1].shortname() == "JointModelRZ"


def test_gravity_free_needs_every_axis_along_gravity_in_its_own_frame():
    g = [0.0, -9.81, 0.0]
    vertical = [{"type": "revolute", "axis": "y", "mass": 1.0, "com": [0.5, 0, 0]},
                # joint 2's frame is turned by 90 deg about x: its local z is the world's -y
                {"type": "revolute", "axis": "z", "origin": [1.0, 0, 0], "rpy": [np.pi / 2, 0, 0], "mass": 1.0,
                 "com": [0.5, 0, 0]}]
    robot = ChainRobot.from_spec({"links": vertical, "gravity": g})
    assert robot.gravity_free()
    np.testing.assert_allclose(robot.G([0.4, -0.8]), [0.0, 0.0], atol=1e-12)
    tilted = [dict(vertical[0]), dict(vertical[1], rpy=[np.pi / 4, 0, 0])]
    assert not ChainRobot.from_spec({"links": tilted, "gravity": g}).gravity_free()
    first_off = [dict(vertical[0], axis="z"), dict(vertical[1])]
    assert not ChainRobot.from_spec({"links": first_off, "gravity": g}).gravity_free()
    # unit gravity is gravity too: a horizontal axis then feels it
    weak = ChainRobot.from_spec({"links": [{"type": "revolute", "mass": 1.0, "com": [0.5, 0, 0]}],
                                 "gravity": [0.0, -1.0, 0.0]})
    assert not weak.gravity_free()
    np.testing.assert_allclose(weak.G([0.0]), [0.5], rtol=1e-12)     # m g r cos 0
    assert ChainRobot.from_spec({"links": [{"type": "revolute"}], "gravity": [0, 0, 0]}).gravity_free()


def test_gravity_below_one_and_zero_gravity_keep_their_direction():
    link = [{"type": "revolute", "mass": 2.0, "com": [0.5, 0, 0]}]
    weak = ChainRobot.from_spec({"links": link, "gravity": [0.0, -0.5, 0.0]})
    np.testing.assert_allclose(weak.G([0.0]), [2.0 * 0.5 * 0.5], rtol=1e-12)
    assert weak.params["g"] == 0.5
    zero = ChainRobot.from_spec({"links": link, "gravity": [0.0, 0.0, 0.0]})
    assert zero.params["g"] == 0.0 and zero.G([0.3]).tolist() == [0.0]
    # with_params(gravity=...) sets the direction and the magnitude, zero included
    moved = zero.with_params(gravity=[0.0, -0.5, 0.0])
    np.testing.assert_allclose(moved.G([0.0]), [0.5], rtol=1e-12)
    assert weak.with_params(gravity=[0.0, 0.0, 0.0]).G([0.3]).tolist() == [0.0]


def test_mass_parameters_rescale_inertia_and_refuse_negative_values():
    link = [{"type": "revolute", "mass": 0.8, "com": [0.5, 0, 0], "inertia": [0.0, 0.0, 0.04]},
            {"type": "revolute", "origin": [1.0, 0, 0], "mass": 0.0, "inertia": [0.0, 0.0, 0.1]}]
    robot = ChainRobot.from_spec(link)
    heavier = robot.with_params(mass_scale=1.5, m2=0.5)
    # link 1: mass 1.2, inertia x 1.5; link 2 had no mass: it gets 0.75 and keeps its inertia
    assert heavier.model.inertias[1].mass == pytest.approx(1.2, rel=1e-15)
    np.testing.assert_allclose(heavier.model.inertias[1].inertia[2, 2], 0.06, rtol=1e-14)
    assert heavier.model.inertias[2].mass == pytest.approx(0.75, rel=1e-15)
    np.testing.assert_allclose(heavier.model.inertias[2].inertia[2, 2], 0.1, rtol=1e-14)
    np.testing.assert_allclose(robot.with_params(mass_scale=1.1).model.inertias[2].inertia[2, 2], 0.1, rtol=1e-14)
    for bad in ({"m1": -0.1}, {"mass_scale": 0.0}, {"payload": -1.0}):
        with pytest.raises(ModelError, match="must be"):
            robot.with_params(**bad)


def test_payload_is_a_point_mass_at_the_tip_and_the_tip_defaults_to_the_last_joint():
    links = [{"type": "revolute", "mass": 1.0, "com": [0.5, 0, 0]},
             {"type": "revolute", "origin": [1.0, 0, 0], "mass": 1.0, "com": [0.5, 0, 0], "name": "elbow"}]
    plain = ChainRobot.from_spec(links)
    assert plain.ee_frame_name == "elbow"
    tip = ChainRobot.from_spec({"links": links, "ee": [0.7, 0.0, 0.0]})
    q = np.array([0.3, -0.9])
    # hand: a point mass p at the tip adds p J^T J to D, J the tip's planar Jacobian
    p, l1, l2 = 0.5, 1.0, 0.7
    s1, s12, c1, c12 = np.sin(q[0]), np.sin(q.sum()), np.cos(q[0]), np.cos(q.sum())
    J = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
    np.testing.assert_allclose(tip.with_params(payload=p).D(q) - tip.D(q), p * J.T @ J, rtol=1e-12, atol=1e-12)
    assert tip.with_params(payload=0.0).D(q).tolist() == tip.D(q).tolist()


def test_damping_enters_the_one_pass_inverse_dynamics():
    import casadi as ca

    robot = ChainRobot.from_spec([{"type": "revolute", "mass": 1.0, "com": [0.5, 0, 0], "damping": 0.3},
                                  {"type": "prismatic", "axis": "x", "mass": 0.5, "damping": 2.0}])
    q, qd, qdd = np.array([0.2, 0.1]), np.array([-0.7, 1.5]), np.array([0.4, -0.2])
    got = np.array(ca.evalf(robot.inverse_dynamics_sx(ca.DM(q), ca.DM(qd), ca.DM(qdd)))).ravel()
    ref = pin.rnea(robot.model, robot.model.createData(), q, qd, qdd) + np.array([0.3, 2.0]) * qd
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def _urdf(tmp_path, robot_name, stem):
    text = f"""<robot name="{robot_name}">
  <link name="base"/>
  <link name="arm"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0.01"/></inertial></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit effort="10" velocity="2" lower="-3" upper="3"/></joint>
  <joint name="fix" type="fixed"><parent link="arm"/><child link="tip"/><origin xyz="1 0 0"/></joint>
</robot>"""
    path = tmp_path / f"{stem}.urdf"
    path.write_text(text)
    return path


def test_urdf_name_tip_frame_and_relative_path(tmp_path, monkeypatch):
    named = ChainRobot.from_urdf(_urdf(tmp_path, "two_link", "file_a"))
    assert named.name == "two_link"
    # the default end-effector frame is the model's last frame (the fixed joint's child, 'tip')
    assert named.ee_frame_name == "tip"
    np.testing.assert_allclose(named.ee([0.0]), [1.0, 0.0, 0.0], atol=1e-15)  # gravity -z: spatial
    unnamed = ChainRobot.from_urdf(_urdf(tmp_path, "", "file_b"))
    assert unnamed.name == "file_b"
    monkeypatch.chdir(tmp_path)     # a relative path without base_dir: from the working folder
    assert ChainRobot.from_urdf("file_a.urdf").name == "two_link"
