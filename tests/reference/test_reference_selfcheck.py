"""Self-checks of the independent reference solutions (not of the pipeline).

Each reference value is obtained by two independent methods, or checked against its own
boundary conditions / optimality conditions.  Tolerances are explicit; the comment next
to each says where it comes from.  The "mpmath" constants were computed once, offline,
with mpmath (25 digits: ``mp.quad`` for the energy integral, ``mp.odefun`` Taylor
integration for the ODEs, ``mp.expm`` for the linear systems); they are independent of
scipy's integrators.
"""
import numpy as np
import pytest

from . import mass_spring, one_link

# ----------------------------------------------------------------------------------------
# exercise 6: one-link arm
# ----------------------------------------------------------------------------------------
MP_ONE_LINK = dict(  # mpmath, 25 digits (see module docstring)
    T_star=0.2346790400383325722373904,
    ol_q=0.01753633791379318895283022, ol_qd=0.01636948050709584884273145,
    ctc_q=-0.001229741716814171466902621, ctc_qd=-0.02448364127833147510124733,
    sat_q=-0.0001992711173783227697145355, sat_qd=-0.1601221310755262912023947,
)


def test_one_link_energy_vs_shooting():
    e = one_link.time_optimal_energy()
    s = one_link.time_optimal_shooting()
    # quadrature (epsrel 1e-14) vs DOP853 shooting (1e-12) + fsolve (xtol 1e-14): brief asks 1e-9
    assert e["T_star"] == pytest.approx(s["T_star"], rel=1e-9, abs=0)
    assert e["switch_times"][0] == pytest.approx(s["switch_times"][0], rel=1e-9, abs=0)
    # by the symmetry th -> -th, t -> T - t, Q -> -Q of the data the switch is at T/2, th = 0
    assert e["switch_times"][0] == pytest.approx(0.5 * e["T_star"], rel=1e-12)
    assert abs(e["theta_switch"]) < 1e-14
    assert e["T_star"] == pytest.approx(MP_ONE_LINK["T_star"], rel=1e-12)  # mpmath


def test_one_link_boundary_conditions():
    x, _ = one_link.integrate_bang(one_link.make_model(), one_link.nominal_segments(),
                                   [one_link.TH0, 0.0])
    # integration error only (DOP853 1e-12 over ~20 steps): 1e-10 absolute on angle/rate
    np.testing.assert_allclose(x, [one_link.THF, 0.0], rtol=0, atol=1e-10)


def test_one_link_open_loop_and_ctc_vs_mpmath():
    ol = one_link.open_loop_final_errors()
    # errors are ~1e-2; DOP853 state accuracy ~1e-13 absolute -> 1e-9 relative is ample
    assert ol["q"][0] == pytest.approx(MP_ONE_LINK["ol_q"], rel=1e-9)
    assert ol["qd"][0] == pytest.approx(MP_ONE_LINK["ol_qd"], rel=1e-9)
    c = one_link.ctc_final_errors()
    # error states are integrated directly with atol 1e-15 -> 1e-9 relative on ~1e-3 values
    assert c["q"][0] == pytest.approx(MP_ONE_LINK["ctc_q"], rel=1e-9)
    assert c["qd"][0] == pytest.approx(MP_ONE_LINK["ctc_qd"], rel=1e-9)
    cs = one_link.ctc_final_errors(saturate=True)
    assert cs["q"][0] == pytest.approx(MP_ONE_LINK["sat_q"], rel=1e-9)
    assert cs["qd"][0] == pytest.approx(MP_ONE_LINK["sat_qd"], rel=1e-9)
    # saturated law never exceeds the limit (round-off only)
    assert cs["peak_torque"] <= one_link.Q_MAX * (1 + 1e-12)
    # the unsaturated law must exceed the limit (the plant is heavier than the model)
    assert c["peak_torque"] > one_link.Q_MAX


def test_one_link_ctc_brute_force_peak():
    """Peak |Q| of the unsaturated CTC vs a brute-force fine time grid."""
    sim = one_link.simulate_ctc(one_link.make_model(), one_link.make_model(m=one_link.M_PLANT),
                                one_link.nominal_segments(), [one_link.TH0, 0.0])
    vals = [abs(sim["q_raw"](sol.sol(t), u)[0])
            for a, b, sol, u, md in sim["pieces"] for t in np.linspace(a, b, 20001)]
    peak = one_link.ctc_final_errors()["peak_torque"]
    # grid max can only be below the refined max; 1e-9 relative covers grid spacing effects
    assert max(vals) <= peak * (1 + 1e-12)
    assert max(vals) == pytest.approx(peak, rel=1e-9)


def test_one_link_cubic():
    T = one_link.cubic_min_time()
    # numeric root-find (brentq xtol 1e-15) vs end-point closed form
    assert T == pytest.approx(one_link.cubic_min_time_closed(), rel=1e-12)
    # at T the torque limit is just reached; at 0.999 T it is violated
    assert one_link.cubic_max_torque(T) == pytest.approx(one_link.Q_MAX, rel=1e-12)
    assert one_link.cubic_max_torque(0.999 * T) > one_link.Q_MAX
    # the cubic is slower than the bang-bang optimum
    assert T > one_link.time_optimal()["T_star"]


# ----------------------------------------------------------------------------------------
# exercise 7: mass-spring
# ----------------------------------------------------------------------------------------
MP_MASS_SPRING = dict(  # mpmath, 25+ digits
    t1=0.812755561368660658774349380658618525342,
    T_star=1.318116071652817965745664254646040469846,
    ol_q=-0.01058698610781496549617331, ol_qd=-0.02745686196107082298523187,
    ctc_q=-0.000122170919107113065449519809306536391621,
    ctc_qd=-0.00003728245979338001948869710287071029642114,
)


def test_mass_spring_closed_form_vs_shooting():
    c = mass_spring.time_optimal_phase_plane()
    s = mass_spring.time_optimal_shooting()
    # closed form (round-off) vs shooting (DOP853 1e-12 + fsolve): 1e-9 relative
    assert c["T_star"] == pytest.approx(s["T_star"], rel=1e-9)
    assert c["switch_times"][0] == pytest.approx(s["switch_times"][0], rel=1e-9)
    assert c["switch_times"][0] == pytest.approx(np.arccos(11 / 16), rel=1e-14)
    assert c["T_star"] == pytest.approx(np.arccos(11 / 16) + np.arccos(7 / 8), rel=1e-14)
    assert c["T_star"] == pytest.approx(MP_MASS_SPRING["T_star"], rel=1e-14)


def test_mass_spring_errors_three_ways():
    ol, ole = mass_spring.open_loop_final_errors(), mass_spring.open_loop_final_errors_expm()
    ct, cte = mass_spring.ctc_final_errors(), mass_spring.ctc_final_errors_expm()
    for key in ("q", "qd"):
        # DOP853 vs expm vs mpmath; errors of size 1e-5..1e-2, required 1e-9 relative
        assert ol[key][0] == pytest.approx(ole[key][0], rel=1e-9)
        assert ol[key][0] == pytest.approx(MP_MASS_SPRING["ol_" + key], rel=1e-9)
        assert ct[key][0] == pytest.approx(cte[key][0], rel=1e-9)
        assert ct[key][0] == pytest.approx(MP_MASS_SPRING["ctc_" + key], rel=1e-9)
