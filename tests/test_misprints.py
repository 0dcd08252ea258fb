"""Every listed misprint of the chapter is detected numerically, and the corrected closed forms
agree with Pinocchio (an independent rigid-body derivation)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline import misprints as mp
from pipeline.robots.pin_equivalents import pinocchio_equivalent
from pipeline.robots.textbook import InvertedPendulum, Planar2R

EXPECTED = {
    "example_394": ["ex394_D11", "ex394_D22", "ex394_C12_C21"],
    "exercise_05": ["ex394_D11", "ex394_D22", "ex394_C12_C21"],
    "example_392": ["eq15_48_roots"],
    "example_395": ["ex395_A21", "ex395_A22"],
    "exercise_06": ["eq15_100_damping_sign"],
    "exercise_02": ["ex02_rhs_sign"],
    "exercise_03": ["ex03_closed_loop"],
}


@pytest.mark.parametrize("problem", list(EXPECTED))
def test_problem_misprints_detected(problem):
    found = mp.misprints_for(problem)
    assert [m.id for m in found] == EXPECTED[problem]
    for m in found:
        assert m.detected, m
        assert m.printed != m.correct and m.reference
        json.dumps(m.to_dict())  # JSON-ready for summary.json


def test_unlisted_problem_has_none():
    assert mp.misprints_for("example_393") == [] and mp.misprints_for("nonsense") == []


def _one(check_id):
    (m,) = [m for m in mp.all_misprints() if m.id == check_id]
    return m


def test_values_of_the_2r_misprints():
    # hand values at q = (0.3, -0.5), Example 394 data: the missing term is m2 l1 r2 cos th2
    d11 = _one("ex394_D11")
    assert d11.correct_value - d11.printed_value == pytest.approx(0.5 * np.cos(-0.5), rel=1e-12)
    d22 = _one("ex394_D22")  # probed at m2 = 2: m2^2 r2^2 - m2 r2^2 = 4/4 - 2/4
    assert d22.printed_value - d22.correct_value == pytest.approx(0.5, rel=1e-12)
    c = _one("ex394_C12_C21")
    np.testing.assert_allclose(c.correct_value, c.reference_value, rtol=1e-10, atol=1e-12)


def test_other_values():
    # Example 395: -m g l / I = -49.05 belongs to theta = 0; -c/I = -1/7 (hand values)
    assert _one("ex395_A21").correct_value == pytest.approx(0.0, abs=1e-12)
    assert _one("ex395_A21").evidence["A21_at_theta_0"] == pytest.approx(-49.05, rel=1e-12)
    assert _one("ex395_A22").correct_value == pytest.approx(-1 / 7, rel=1e-12)
    # (15.48) with kD = 4, kP = 3: roots -1, -3 of l^2 + 4 l + 3
    assert _one("eq15_48_roots").correct_value == pytest.approx((-1.0, -3.0), rel=1e-12)
    # (15.100): dE/dt = +-c th'^2 = +-0.1
    e = _one("eq15_100_damping_sign")
    assert (e.printed_value, e.correct_value) == pytest.approx((0.1, -0.1), rel=1e-12)
    assert e.evidence["energy_change_simulated"]["printed"] > 0 > e.evidence["energy_change_simulated"]["correct"]
    # exercise 2: e_ss = -k xd / (k + kP) = -0.25, the simulation agrees
    assert _one("ex02_rhs_sign").reference_value == pytest.approx(-0.25, abs=1e-8)
    # exercise 3: kD = 33, kP = 376, kI = 2000; poles -20, -7 +- j sqrt(51)
    ex3 = _one("ex03_closed_loop")
    assert (ex3.evidence["kP"], ex3.evidence["kD"], ex3.evidence["kI"]) == (376.0, 33.0, 2000.0)
    np.testing.assert_allclose(np.sort_complex(np.array(ex3.reference_value)),
                               np.sort_complex([-20, -7 - 1j * np.sqrt(51), -7 + 1j * np.sqrt(51)]),
                               atol=1e-9)


@pytest.mark.parametrize("params", [mp.EX394, dict(m1=1.3, m2=0.7, l1=0.9, l2=1.1, r1=0.4, r2=0.6,
                                                   I1=0.05, I2=0.08, g=9.81)], ids=["ex394", "generic"])
def test_corrected_2r_closed_form_matches_pinocchio(params):
    # reference: Pinocchio crba / nonLinearEffects / gravity on the chain twin
    tb = Planar2R(dict(params))
    twin = pinocchio_equivalent(tb)
    rng = np.random.default_rng(5)
    for _ in range(20):
        q, qd = rng.uniform(-np.pi, np.pi, size=(2, 2))
        np.testing.assert_allclose(tb.D(q), twin.D(q), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(tb.H(q, qd), twin.H(q, qd), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(tb.G(q), twin.G(q), rtol=1e-10, atol=1e-10)
        Dp, Cp = mp._ex394_printed(tb.params, q, qd)
        assert not np.allclose(Dp, twin.D(q), rtol=1e-6)  # the printed form does not


def test_corrected_one_link_closed_form_matches_pinocchio():
    # (15.100) corrected: m l^2 th'' + c th' - m g l sin th = Q, against Pinocchio + joint damping
    tb = InvertedPendulum(dict(m=1.01, l=1.0, c=0.3))
    twin = pinocchio_equivalent(tb)
    for th, w in [(0.3, 1.0), (-0.8, 2.0), (np.pi / 4, -0.5)]:
        np.testing.assert_allclose(twin.inverse_dynamics([th], [w], [0.7]),
                                   tb.inverse_dynamics([th], [w], [0.7]), rtol=1e-10, atol=1e-10)
