"""ChainRobot: the CasADi RNEA against Pinocchio, Pinocchio identities, and every textbook model
against its Pinocchio twin (two independent derivations of the same mechanism)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from pipeline.robots import build_robot
from pipeline.robots.chain import ChainRobot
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
