"""Every listed misprint of the chapter is detected numerically, and the corrected closed forms
agree with Pinocchio (an independent rigid-body derivation)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.chapter import misprints as mp
from pipeline.robots.pin_equivalents import pinocchio_equivalent
from pipeline.robots.textbook import InvertedPendulum, Planar2R

EXPECTED = {
    "example_387": ["eq15_8_feedback_sign"],
    "example_392": ["eq15_48_roots", "eq15_49_monic"],
    "example_394": ["ex394_D11", "ex394_D22", "ex394_C12_C21", "eq15_41_critical_xi"],
    "exercise_05": ["ex394_D11", "ex394_D22", "ex394_C12_C21"],
    "example_395": ["ex395_A21", "ex395_A22", "eq15_91_integral_sign"],
    "example_396": ["eq15_96_kP_sign"],
    "exercise_06": ["eq15_100_damping_sign", "eq15_41_critical_xi"],
    "exercise_07": ["eq15_41_critical_xi"],
    "exercise_08": ["eq15_41_critical_xi"],
    "exercise_09": ["eq15_41_critical_xi"],
    "exercise_10": ["eq15_100_damping_sign"],
    "exercise_02": ["ex02_rhs_sign"],
    "exercise_03": ["ex03_closed_loop"],
}


def _declared(problem_id):
    from pipeline.chapter.registry import misprints_for
    from pipeline.loading import load_problem

    return misprints_for(load_problem(problem_id))


@pytest.mark.parametrize("problem", list(EXPECTED))
def test_problem_misprints_detected(problem):
    found = _declared(problem)
    assert [m.id for m in found] == EXPECTED[problem]
    for m in found:
        assert m.detected, m
        assert m.printed != m.correct and m.reference
        json.dumps(m.to_dict())  # JSON-ready for summary.json


def test_every_check_is_declared_by_some_problem():
    from pipeline.loading import load_problem
    from pipeline.spec.resources import shipped_problems

    declared = {m.check for name in shipped_problems() for m in load_problem(name).spec.chapter.misprints}
    assert declared == set(mp.CHECKS)
    assert len({m.id for m in mp.all_misprints()}) == len(mp.all_misprints())  # ids unique


def test_checks_use_the_problems_own_data(tmp_path):
    """Example 394 runs omega = 10: its (15.41) check must be computed at omega = 10 (the chapter
    default is 20), and a copy of the file without a chapter section meets no misprints, whatever
    its name."""
    import yaml

    (m,) = [m for m in _declared("example_394") if m.id == "eq15_41_critical_xi"]
    ev = json.dumps(m.to_dict()["evidence"])
    assert "10.0" in ev and "20.0" not in ev, ev
    from pipeline.loading import load_problem
    from pipeline.spec.resources import shipped_problem

    doc = yaml.safe_load(shipped_problem("example_394").read_text())
    doc.pop("chapter")
    f = tmp_path / "example_394.yaml"
    f.write_text(yaml.safe_dump(doc))
    from pipeline.chapter.registry import misprints_for

    assert misprints_for(load_problem(f)) == []


def test_unlisted_problem_has_none():
    assert _declared("example_393") == []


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


# ---- the stability / sign misprints --------------------------------------------------------------
def _srt(z):
    return np.sort_complex(np.asarray(z, complex))


def test_eq15_8_feedback_sign():
    # Example 387 data m = 1, c = 1, k = 4, kP = 100, kD = 20. By hand: printed law ->
    # e'' - 19 e' - 96 e = 0, roots (19 +- sqrt(745)) / 2; corrected -> e'' + 21 e' + 104 e = 0,
    # roots -8, -13.
    m = _one("eq15_8_feedback_sign")
    np.testing.assert_allclose(_srt(m.printed_value), _srt([(19 - np.sqrt(745)) / 2,
                                                            (19 + np.sqrt(745)) / 2]), rtol=1e-12)
    np.testing.assert_allclose(_srt(m.correct_value), [-13.0, -8.0], rtol=1e-12)
    assert max(np.real(m.printed_value)) > 0 > max(np.real(m.correct_value))
    assert m.evidence["df_dx"] == pytest.approx({"printed": 100.0, "correct": -100.0}, rel=1e-12)
    e_end = m.evidence["e_simulated_at_t_end"]  # from e(0) = 0.01: grows ~exp(23 t) / decays
    assert abs(e_end["printed"]) > 1e6 and abs(e_end["correct"]) < 1e-4


def test_eq15_91_integral_sign():
    # Example 395: gains from pole placement with I = 0.07, c = 0.01, k = 0 (hand: 26.6, 2.37, 140);
    # corrected cubic 0.07 s^3 + 2.38 s^2 + 26.6 s + 140 = 0.07 (s + 20)(s^2 + 14 s + 100).
    m = _one("eq15_91_integral_sign")
    assert (m.evidence["kP"], m.evidence["kD"], m.evidence["kI"]) == pytest.approx((26.6, 2.37, 140.0),
                                                                                   rel=1e-12)
    np.testing.assert_allclose(_srt(m.correct_value),
                               _srt([-20, -7 - 1j * np.sqrt(51), -7 + 1j * np.sqrt(51)]), atol=1e-9)
    # printed: p(s) = 0.07 s^3 + 2.38 s^2 + 26.6 s - 140 has p(0) = -140 < 0 < p(oo): a real root > 0
    r = [z for z in np.asarray(m.printed_value, complex) if z.real > 0]
    assert len(r) == 1 and abs(r[0].imag) < 1e-12
    assert np.polyval([0.07, 2.38, 26.6, -140.0], r[0].real) == pytest.approx(0.0, abs=1e-9)
    e_end = m.evidence["e_simulated_at_t_end"]  # nonlinear pendulum from 0.1 rad below pi/2, 3 s
    assert abs(e_end["printed"]) > 1.0 and abs(e_end["correct"]) < 1e-6


def test_eq15_96_kP_sign():
    # unit mass, kP = 100, kD = 20: printed s^2 + 20 s - 100 -> -10 +- sqrt(200); corrected and
    # reference (the simulated loop) s^2 + 20 s + 100 -> -10 (double).
    m = _one("eq15_96_kP_sign")
    np.testing.assert_allclose(_srt(m.printed_value), [-10 - np.sqrt(200), -10 + np.sqrt(200)], rtol=1e-12)
    np.testing.assert_allclose(m.correct_value, (-10.0, -10.0), rtol=1e-12)
    np.testing.assert_allclose(m.reference_value, (-10.0, -10.0), rtol=1e-12)
    # 2R arm of Example 396: the printed form's residual is -2 kP (q - q_d) (hand algebra), the
    # corrected one vanishes
    ev = m.evidence
    e = np.subtract(ev["2r_q"], ev["2r_q_d"])
    np.testing.assert_allclose(ev["2r_residual"]["printed"], -200.0 * e, rtol=1e-10)
    np.testing.assert_allclose(ev["2r_residual"]["correct"], 0.0, atol=1e-10)


def test_eq15_41_critical_xi():
    # omega = 20: xi = 0 -> s^2 + 400 = 0 (+-20 i, undamped); xi = 1 -> (s + 20)^2 (critical)
    m = _one("eq15_41_critical_xi")
    assert m.reference_value == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(_srt(m.evidence["eigenvalues_xi_0"][0]), [-20j, 20j], atol=1e-12)
    np.testing.assert_allclose(m.evidence["eigenvalues_xi_1"][0], (-20.0, -20.0), rtol=1e-12)
    assert m.evidence["xi_0_error_amplitude_last_period_over_e0"] == pytest.approx(1.0, abs=1e-3)
    # the brent reference does not depend on omega or the number of joints
    (m2,) = mp.check_eq15_41_xi(omega=(10.0, 3.3, 7.1))
    assert m2.detected and m2.reference_value == pytest.approx((1.0, 1.0, 1.0), abs=1e-12)


def test_eq15_49_monic():
    # m = 2, kD = 4, kP = 3: printed 2 l^2 + 4 l + 3 -> -1 +- i / sqrt(2); (15.46) -> -1, -3
    m = _one("eq15_49_monic")
    np.testing.assert_allclose(_srt(m.printed_value), [-1 - 1j / np.sqrt(2), -1 + 1j / np.sqrt(2)],
                               rtol=1e-12)
    np.testing.assert_allclose(_srt(m.correct_value), [-3.0, -1.0], rtol=1e-12)
    np.testing.assert_allclose(_srt(m.reference_value), [-3.0, -1.0], rtol=1e-12)
    at1 = m.evidence["roots_at_m_1"]  # m = 1: the two forms coincide
    np.testing.assert_allclose(_srt(at1["printed"]), _srt(at1["correct"]), rtol=1e-12)


@pytest.mark.parametrize("check, kwargs", [
    (mp.check_eq15_49, dict(m_probe=1.0)),           # m = 1: (15.49) equals (15.46)
    (mp.check_eq15_8, dict(kP=0.0, kD=0.0)),         # no feedback: the sign is immaterial
    (mp.check_eq15_96, dict(kP=0.0)),                # no P term: the sign is immaterial
    (mp.check_eq15_91, dict(beta=0.0)),              # kI = I w^2 beta = 0: no integral term
], ids=["eq15_49_m1", "eq15_8_no_gains", "eq15_96_no_kP", "eq15_91_no_kI"])
def test_new_checks_not_detected_when_forms_coincide(check, kwargs):
    # the verdict is computed: where printed and corrected forms agree, nothing is flagged
    (m,) = check(**kwargs)
    assert not m.detected
