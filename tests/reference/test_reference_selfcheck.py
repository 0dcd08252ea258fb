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
            for a, b, sol, u, md in sim["pieces"] for t in np.linspace(a, b, 5001)]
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


# ----------------------------------------------------------------------------------------
# exercises 8 and 9: model derivations re-checked by a second route
# ----------------------------------------------------------------------------------------
from . import planar_2r, planar_pr  # noqa: E402


def _cstep_jac(fun, q, h=1e-30):
    """Jacobian of fun at q by the complex step (exact to round-off)."""
    cols = []
    for j in range(len(q)):
        qc = np.asarray(q, complex).copy()
        qc[j] += 1j * h
        cols.append(np.asarray(fun(qc)).imag / h)
    return np.array(cols).T


def _lagrange_from_points(points, masses, g, q, qd):
    """D = sum m J^T J, H_i = sum_jk (dD_ij/dq_k - 1/2 dD_jk/dq_i) qd_j qd_k, G = dV/dq."""
    def D_of(qq):
        D = 0
        for pt, m in zip(points, masses):
            J = _cstep_jac(pt, qq) if np.isrealobj(qq) else None
            D = D + m * J.T @ J
        return D

    n = len(q)
    D = D_of(np.asarray(q, float))
    # derivative of D by central differences of the (complex-step-exact) D
    h = 1e-6
    dD = []
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        dD.append((D_of(q + e) - D_of(q - e)) / (2 * h))
    dD = np.array(dD)  # dD[k] = dD/dq_k
    H = np.array([sum((dD[k][i, j] - 0.5 * dD[i][j, k]) * qd[j] * qd[k]
                      for j in range(n) for k in range(n)) for i in range(n)])
    V = lambda qq: sum(m * g * pt(qq)[1] for pt, m in zip(points, masses))
    G = _cstep_jac(lambda qq: np.array([V(qq)]), q)[0]
    return D, H, G


@pytest.mark.parametrize("which", ["2r", "pr"])
def test_models_against_point_mass_lagrangian(which):
    rng = np.random.default_rng(7)
    if which == "2r":
        m1, m2, l1, l2, g = 1.3, 0.7, 1.1, 0.9, 9.81
        model = planar_2r.make_model(m1, m2, l1, l2, g)
        pts = [lambda q: np.array([l1 * np.cos(q[0]), l1 * np.sin(q[0])]),
               lambda q: np.array([l1 * np.cos(q[0]) + l2 * np.cos(q[0] + q[1]),
                                   l1 * np.sin(q[0]) + l2 * np.sin(q[0] + q[1])])]
    else:
        m1, m2, l2, g = 1.3, 0.7, 0.9, 9.81
        model = planar_pr.make_model(m1, m2, l2, g)
        pts = [lambda q: np.array([q[0], 0 * q[0]]),
               lambda q: np.array([q[0] + l2 * np.cos(q[1]), l2 * np.sin(q[1])])]
    for _ in range(3):
        q, qd = rng.normal(size=2), rng.normal(size=2)
        D, H, G = _lagrange_from_points(pts, (m1, m2), g, q, qd)
        np.testing.assert_allclose(model.D(q), D, rtol=0, atol=1e-12)  # complex step: exact
        np.testing.assert_allclose(model.H(q, qd), H, rtol=0, atol=1e-8)  # central diff h=1e-6
        np.testing.assert_allclose(model.G(q), G, rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------------------
# exercise 8: 2R time-optimal
# ----------------------------------------------------------------------------------------
def test_2r_time_optimal_boundary_and_cross_check():
    r = planar_2r.time_optimal()
    assert r["structure"] == "Q1: +-, Q2: +-+"
    assert r["bc_residual"] < 1e-11  # fsolve with DOP853 1e-12
    s = planar_2r.slsqp_cross_check()
    assert s["valid"] and s["bc_residual"] < 1e-10
    # square system (4 unknowns, 4 conditions): both solvers find the same point;
    # accuracy limited by the 1e-12 integrator -> 1e-9 relative
    p = r["switch_times_q1"] + r["switch_times_q2"] + [r["T_star"]]
    np.testing.assert_allclose(s["p"], p, rtol=1e-9, atol=0)


def test_2r_pmp():
    v = planar_2r.pmp_verification()
    assert v["linear_residual"] < 1e-12  # 4x4 system solved exactly (round-off)
    assert v["H_max"] < 1e-9  # H = 0 along the whole arc; observed ~4e-12
    assert v["sign_violation"] == [0.0, 0.0]  # u_i = -limit sign(phi_i) everywhere
    assert min(v["min_margin"]) > 1e-4  # no extra zeros of phi_i away from the switches
    assert min(abs(s) for s in v["switch_slopes"]) > 1e-3  # transversal switches


# ----------------------------------------------------------------------------------------
# exercise 9: PR time-optimal
# ----------------------------------------------------------------------------------------
def test_pr_time_optimal_three_ways():
    r = planar_pr.time_optimal()
    assert r["structure"] == "Q1: +-+-, Q2: +-"
    assert r["bc_residual"] < 1e-11
    s = planar_pr.slsqp_cross_check()
    n = planar_pr.nested_cross_check()
    # T is stationary at the optimum, so all methods agree on it to round-off level
    assert s["T_star"] == pytest.approx(r["T_star"], rel=1e-12)
    assert n["T_star"] == pytest.approx(r["T_star"], rel=1e-12)
    # ...but a minimiser locates the flat direction only to ~sqrt(eps/T'') ~ 1e-7 relative
    p = r["switch_times_q1"] + r["switch_times_q2"] + [r["T_star"]]
    np.testing.assert_allclose(s["p"], p, rtol=1e-5, atol=0)
    # the polynomial-fit stationary point of T(t_a) matches the PMP switch to ~1e-10
    assert n["t_a"] == pytest.approx(r["switch_times_q1"][0], rel=1e-8)
    assert n["curvature"] > 0  # a minimum, not a maximum, of T along the family


def test_pr_pmp():
    v = planar_pr.pmp_verification()
    assert v["linear_residual"] < 1e-10  # 5 conditions, 4 unknowns: consistency imposed
    assert v["H_max"] < 1e-9
    assert v["sign_violation"] == [0.0, 0.0]
    # the short slider pulse is weak: phi_1 only dips to ~1e-5 of its max -> looser margin
    assert v["min_margin"][0] > 1e-6 and v["min_margin"][1] > 1e-4
    assert min(abs(s) for s in v["switch_slopes"]) > 1e-5


# ----------------------------------------------------------------------------------------
# exercises 8 and 9: open loop / CTC re-integrated in absolute coordinates
# ----------------------------------------------------------------------------------------
def _ctc_absolute(mod, nominal, plant, omega=20.0, xi=1.0):
    """CTC re-integrated in absolute coordinates [q_d, qd_d, q, qd] (DOP853, 1e-13/1e-14)."""
    from scipy.integrate import solve_ivp
    kP, kD = omega ** 2, 2 * xi * omega
    z = np.r_[mod.X0, mod.X0]
    for a, b, u in mod.nominal_segments():
        def rhs(t, z, u=u):
            xd, x = z[:4], z[4:]
            ad = nominal.qdd(xd[:2], xd[2:], u)
            Q = nominal.torque(x[:2], x[2:], ad - kD * (x[2:] - xd[2:]) - kP * (x[:2] - xd[:2]))
            return np.r_[xd[2:], ad, x[2:], plant.qdd(x[:2], x[2:], Q)]
        z = solve_ivp(rhs, (a, b), z, method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
    return z[4:6] - z[:2], z[6:] - z[2:4], z


@pytest.mark.parametrize("which", ["2r", "pr"])
def test_ctc_and_open_loop_second_integration(which):
    if which == "2r":
        mod, plant = planar_2r, planar_2r.make_model(1.1, 1.1)
    else:
        mod, plant = planar_pr, planar_pr.make_model(g=planar_pr.G_PLANT)
    e, ed, z = _ctc_absolute(mod, mod.make_model(), plant)
    c = mod.ctc_final_errors()
    # error-coordinate integration (atol 1e-15 on errors) vs absolute coordinates
    # (atol 1e-14 on states ~1): errors >= 4e-4 -> 1e-8 relative (observed ~1e-10)
    np.testing.assert_allclose(c["q"], e, rtol=1e-8, atol=0)
    np.testing.assert_allclose(c["qd"], ed, rtol=1e-8, atol=0)
    # desired trajectory ends at the goal
    np.testing.assert_allclose(z[:4], np.r_[mod.QF, 0, 0], rtol=0, atol=1e-10)
    # the xy error is consistent with the joint errors
    xy = mod.end_effector(z[:2] + e) - mod.end_effector(z[:2])
    np.testing.assert_allclose(c["xy"], xy, rtol=1e-7, atol=1e-14)
    ol = mod.open_loop_final_errors()
    x = mod.simulate_open_loop(plant, mod.nominal_segments(), mod.X0)
    np.testing.assert_allclose(ol["q"], x[:2] - mod.QF, rtol=1e-12, atol=0)
    np.testing.assert_allclose(
        ol["xy"], mod.end_effector(x[:2]) - mod.end_effector(mod.QF), rtol=1e-12, atol=0)
