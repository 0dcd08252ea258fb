"""The stacked (batch) integrator on masses whose motion is known in closed form, and its peak
refinement against a brute-force scan of single runs (pipeline.sim.batch).

Plant m_s x'' = Q (textbook (15.6) with c = k = 0). Open loop, Q = P_k on piece k, so sample s
moves as x = x_a + v_a (t - a) + P_k (t - a)^2 / (2 m_s): the batch must give that for every
sample, whatever its companions, its padding or the number of samples in the stack.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.control.settings import Gains, Law
from pipeline.robots import build_robot
from pipeline.sim import batch
from pipeline.sim import casadi_backend as cb
from pipeline.sim.settings import Integration
from pipeline.sim.trajectory import TorqueSchedule, sample_times

BREAKS, P, Y0 = np.array([0.0, 0.4, 1.0]), [1.0, -3.0], [0.1, -0.3]
MASSES = (1.0, 2.0, 4.0)
SAMPLES = 12
TIGHT = dict(rtol=1e-9, atol=1e-10)  # CVODES at rtol = atol = 1e-12 (shared steps: within tolerance)


def _exact(t, m, piece):
    x, v = Y0
    for k, (a, b) in enumerate(zip(BREAKS[:-1], BREAKS[1:])):
        if k == piece:
            s = t - a
            return x + v * s + P[k] * s * s / (2 * m), v + P[k] * s / m
        x, v = x + v * (b - a) + P[k] * (b - a) ** 2 / (2 * m), v + P[k] * (b - a) / m
    raise AssertionError


@pytest.fixture(scope="module")
def setup():
    model = build_robot("mass_spring_damper", {"m": 2.0})
    ref = cb.reference_from_schedule(model, TorqueSchedule(BREAKS, np.array([[p] for p in P])), Y0)
    cl = cb.closed_loop(model, model, ref, "open_loop")
    assert cl.n_theta == 3  # a parametric loop: (m, c, k) of each plant enters as theta
    thetas = np.array([model.with_params(m=m).theta() for m in MASSES])
    return model, ref, cl, thetas


def _run(setup, **kw):
    model, ref, cl, thetas = setup
    return batch.integrate_batch(cl, Y0 * 2, BREAKS, ref.params, kw.pop("thetas", thetas), Integration(1e-12, 1e-12, SAMPLES), **kw)


@pytest.mark.parametrize("pad_to", [1, 5])
def test_every_sample_follows_its_own_closed_form(setup, pad_to):
    run = _run(setup, pad_to=pad_to)
    tts = sample_times(BREAKS, SAMPLES)
    lengths = [len(tt) for tt in tts]
    assert run.pieces == [(0, 0, lengths[0]), (1, lengths[0], sum(lengths))]
    np.testing.assert_array_equal(run.t, np.concatenate(tts))
    assert run.Y.shape == (3, 4, len(run.t)) and run.Q.shape == (3, 1, len(run.t))
    assert run.P.shape == (3, len(run.t), 1 + 3)
    for s, m in enumerate(MASSES):
        for k, lo, hi in run.pieces:
            for c in range(lo, hi):
                np.testing.assert_allclose(run.Y[s, :2, c], _exact(run.t[c], m, k), **TIGHT)
                assert run.Q[s, 0, c] == P[k] and run.P[s, c, 0] == P[k]
                assert run.P[s, c, 1] == m
        q, qd = run.final()
        np.testing.assert_allclose([q[s, 0], qd[s, 0]], _exact(1.0, m, 1), **TIGHT)


def test_without_torques_the_states_are_the_same(setup):
    full, bare = _run(setup), _run(setup, torques=False)
    assert bare.Q.shape == (3, 1, 0)
    np.testing.assert_allclose(bare.Y, full.Y, rtol=0, atol=1e-13)


def test_a_batch_of_one_is_the_single_run_to_the_bit(setup):
    model, ref, cl, thetas = setup
    one = _run(setup, thetas=thetas[1:2], pad_to=4)   # a single sample is never padded
    traj, yT = cb.integrate(cl, Y0 * 2, BREAKS, ref.params, Integration(1e-12, 1e-12, SAMPLES),
                            theta=thetas[1])
    np.testing.assert_array_equal(one.Y[0, :2].T, np.hstack([traj.q, traj.qd]))
    np.testing.assert_array_equal(one.Q[0].T, traj.Q)
    np.testing.assert_array_equal(one.Y[0, :, -1], yT)


def test_one_parameter_row_serves_every_piece(setup):
    model, ref, cl, thetas = setup
    run = batch.integrate_batch(cl, Y0 * 2, BREAKS, ref.params[:1], thetas, Integration(1e-12, 1e-12, SAMPLES))
    for s, m in enumerate(MASSES):   # P[0] throughout: one parabola over [0, 1]
        x = Y0[0] + Y0[1] + P[0] / (2 * m)
        np.testing.assert_allclose(run.final()[0][s, 0], x, **TIGHT)


@pytest.fixture(scope="module")
def tracking(setup):
    """A PD law on masses other than the model's, from the plan's start: the torque peaks
    inside a piece (the error grows from zero)."""
    model, ref, _, thetas = setup
    cl = cb.closed_loop(model, model, ref, Law("pd", Gains([60.0], [4.0])))
    run = batch.integrate_batch(cl, [0.1, -0.3, 0.1, -0.3], BREAKS, ref.params, thetas, Integration(1e-12, 1e-12, SAMPLES))
    return cl, ref, thetas, run


def _scanned_peak(cl, ref, theta, points=4001):
    """Brute force: the single run's exact torque evaluator on a fine grid of every piece."""
    traj, _ = cb.integrate(cl, [0.1, -0.3, 0.1, -0.3], BREAKS, ref.params, Integration(1e-12, 1e-12, SAMPLES), theta=theta)
    best = 0.0
    for k, (a, b) in enumerate(zip(BREAKS[:-1], BREAKS[1:])):
        best = max(best, float(np.max(np.abs(traj.torque_span(a, b, points, k)))))
    return best


@pytest.mark.parametrize("pad_to", [1, 4])
def test_refined_peaks_match_a_fine_scan(tracking, pad_to):
    cl, ref, thetas, run = tracking
    peaks = batch.peaks_batch(cl, run, BREAKS, None, Integration(1e-12, 1e-12), pad_to=pad_to)
    sampled = np.max(np.abs(run.Q), axis=2)
    assert np.any(peaks[:, 0] > sampled[:, 0] + 1e-6)   # some peak lay between samples: refined
    for s in range(len(thetas)):
        ref_peak = _scanned_peak(cl, ref, thetas[s])
        # the scan's grid (1e-4 s) misses the peak by ~h^2 |Q''| / 8 < 1e-6; the zoom does better
        assert peaks[s, 0] >= ref_peak - 1e-9
        np.testing.assert_allclose(peaks[s, 0], ref_peak, rtol=1e-6)


def test_a_peak_at_the_bound_is_not_refined(tracking):
    cl, ref, thetas, run = tracking
    sampled = np.max(np.abs(run.Q), axis=2)
    top = int(np.argmax(sampled[:, 0]))
    bound = np.array([sampled[top, 0]])      # one sample reaches it; the others are refined
    peaks = batch.peaks_batch(cl, run, BREAKS, bound, Integration(1e-12, 1e-12))
    free = batch.peaks_batch(cl, run, BREAKS, None, Integration(1e-12, 1e-12))
    assert peaks[top, 0] == sampled[top, 0]
    others = np.arange(len(thetas)) != top
    # a stack of two instead of three shares other steps: equal within the tolerances (module doc)
    np.testing.assert_allclose(peaks[others], free[others], rtol=1e-9)


def _pid_cubic_reference_solution(m_s, t_end, kP, kD, kI, M_model=2.0, T=1.0, y0=(0.2, 0.0, 0.0)):
    """The PID loop (15.91) on the mass m_s tracking the cubic q_d = 3 s^2 - 2 s^3 (s = t / T) with
    the model's feedforward M_model q_d'', written out by hand and integrated by scipy's DOP853."""
    from scipy.integrate import solve_ivp

    def rhs(t, y):
        s = t / T
        qd_, vd, ad = 3 * s**2 - 2 * s**3, (6 * s - 6 * s**2) / T, (6 - 12 * s) / T**2
        q, v, xi = y
        Q = -kD * (v - vd) - kP * (q - qd_) + M_model * ad - kI * xi
        return [v, Q / m_s, q - qd_]
    return solve_ivp(rhs, (0.0, t_end), y0, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]


def test_time_dependent_reference_with_an_integral_state_against_a_hand_ode(setup):
    # the cubic reference reads t explicitly, and breaks at 0.4 make the pieces start later than 0:
    # the stacked right-hand side must map tau to a + h tau; the PID state makes ny (3) differ from
    # the parameter count (0 + 3)
    model = setup[0]
    ref = cb.reference_from_cubic(model, [0.0], [1.0], 1.0)
    cl = cb.closed_loop(model, model, ref, Law("pid", Gains([40.0], [6.0], [20.0])))
    assert cl.n_int == 1 and cl.rhs.size1_in(1) == 3
    thetas = np.array([model.with_params(m=m).theta() for m in MASSES])
    run = batch.integrate_batch(cl, [0.2, 0.0, 0.0], [0.0, 0.4, 1.0], ref.params, thetas, Integration(1e-12, 1e-12, SAMPLES))
    for s, m in enumerate(MASSES):
        np.testing.assert_allclose(run.Y[s, :, -1], _pid_cubic_reference_solution(m, 1.0, 40.0, 6.0, 20.0),
                                   rtol=1e-9, atol=1e-10)


def test_a_stack_of_identical_samples_is_at_least_as_accurate_as_one_run():
    # x'' + 4 x = 0 from (1, 0): x = cos 2t. CVODES's WRMS error test over K stacked copies equals that
    # of one copy, and the stack divides its tolerances by sqrt(K) (each sample's share as in a run of
    # its own), so identical samples come out at least as accurate as the single run at the same
    # (loose) tolerance, never looser
    breaks = np.array([0.0, 10.0])
    model = build_robot("mass_spring_damper", {"m": 1.0, "k": 4.0})
    ref = cb.reference_from_schedule(model, TorqueSchedule(breaks, np.array([[0.0]])), [1.0, 0.0])
    cl = cb.closed_loop(model, model, ref, "open_loop")
    theta = np.array([model.theta()])

    def worst(K):
        run = batch.integrate_batch(cl, [1.0, 0.0, 1.0, 0.0], breaks, ref.params, np.repeat(theta, K, 0),
                                    Integration(1e-6, 1e-6, 50))
        return np.max(np.abs(run.Y[:, 0, :] - np.cos(2 * run.t)[None, :]))

    single = worst(1)
    assert 1e-7 < single < 1e-3  # loose enough for the tolerance to show
    assert worst(4) <= single and worst(9) <= single


def test_a_pid_stack_has_more_states_than_parameters_and_matches_single_runs():
    # PID adds the integral state: 5 states against 4 parameters per sample, so the stack's reshapes
    # must use each size where it belongs; every stacked sample equals its own single run
    breaks = np.array([0.0, 2.0])
    model = build_robot("mass_spring_damper", {"m": 1.0, "k": 4.0})
    ref = cb.reference_from_schedule(model, TorqueSchedule(breaks, np.array([[1.0]])), [0.0, 0.0])
    cl = cb.closed_loop(model.with_params(m=1.3), model, ref,
                        Law("pid", Gains(np.array([9.0]), np.array([6.0]), np.array([2.0]))))
    assert cl.rhs.size1_in(1) == 5 and cl.rhs.size1_in(2) == 4
    y0 = [0.1, 0.0, 0.0, 0.0, 0.0]
    thetas = np.array([model.with_params(m=m).theta() for m in (1.0, 1.6)])
    both = batch.integrate_batch(cl, y0, breaks, ref.params, thetas, Integration(1e-11, 1e-12, 20))
    for k in range(2):
        one = batch.integrate_batch(cl, y0, breaks, ref.params, thetas[k:k + 1], Integration(1e-11, 1e-12, 20))
        np.testing.assert_allclose(both.Y[k], one.Y[0], rtol=1e-8, atol=1e-9)


def test_a_peak_inside_the_first_sample_interval_of_the_first_piece(setup):
    # a stiff PD (kP 2000, kD 20: omega ~ 32 rad/s on m = 2) from a state off the plan: the torque
    # starts at kP 0.01 + kD 0.5 = 30, rises for ~10 ms and is back below 30 by the next sample
    # (80 ms), so the largest sample is the first one (t = 0) for two of the masses and the true
    # peak lies between it and the next. Reference: the single runs' exact torque on a 1e-4 s scan.
    model, ref, _, thetas = setup
    cl = cb.closed_loop(model, model, ref, Law("pd", Gains([2000.0], [20.0])))
    y0 = [0.09, -0.8, 0.1, -0.3]
    run = batch.integrate_batch(cl, y0, BREAKS, ref.params, thetas, Integration(1e-12, 1e-12, SAMPLES))
    first = np.argmax(np.abs(run.Q[:, 0, :]), axis=1)
    assert first.tolist()[:2] == [0, 0]
    np.testing.assert_allclose(np.abs(run.Q[:, 0, 0]), 30.0, rtol=1e-12)
    peaks = batch.peaks_batch(cl, run, BREAKS, None, Integration(1e-12, 1e-12))
    for s in range(len(thetas)):
        traj, _ = cb.integrate(cl, y0, BREAKS, ref.params, Integration(1e-12, 1e-12, SAMPLES), theta=thetas[s])
        scan = max(float(np.max(np.abs(traj.torque_span(a, b, 4001, k))))
                   for k, (a, b) in enumerate(zip(BREAKS[:-1], BREAKS[1:])))
        # the scan misses the peak by ~h^2 |Q''| / 8 ~ 1e-6 (|Q''| ~ omega^2 x 40); the zoom does better
        assert scan - 1e-9 <= peaks[s, 0] <= scan * (1 + 1e-5) and peaks[s, 0] > 30.5


@pytest.mark.parametrize("torques", [True, False])
def test_a_step_with_two_instants_is_its_start_and_its_end(setup, torques):
    # m = 2 instants on [a, a + h]: tau = 0 (the start itself) and tau = 1, for each mass the
    # parabola of piece 0 (Q = P[0] = 1) from its own start; with t the torque at both instants
    model, ref, cl, thetas = setup
    Y0s = np.array([[0.1, -0.3, 0.1, -0.3], [0.2, 0.5, 0.2, 0.5], [0.0, 0.0, 0.0, 0.0]])
    a, h = np.array([0.0, 0.1, 0.2]), np.array([0.3, 0.2, 0.1])
    Pm = np.c_[np.full(3, P[0]), thetas]
    t = np.c_[a, a + h] if torques else None
    Y, Q = batch._step(cl, Y0s, (a, h), Pm, 2, Integration(1e-12, 1e-12), t=t)
    assert Y.shape == (3, 4, 2)
    np.testing.assert_array_equal(Y[:, :, 0], Y0s)
    for s, m in enumerate(MASSES):
        x, v = Y0s[s, :2]
        np.testing.assert_allclose(Y[s, :2, 1], [x + v * h[s] + P[0] * h[s] ** 2 / (2 * m), v + P[0] * h[s] / m],
                                   **TIGHT)
    if torques:
        assert Q.shape == (3, 1, 2)
        np.testing.assert_array_equal(Q, P[0])
    else:
        assert Q is None
