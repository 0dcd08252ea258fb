"""The control laws' settings (pipeline.control.laws): the gains a controller spec gives, the Law
record built from it (law qp's velocity rows, its sampling), and the settings the schema refuses.
Every expected value is derived by hand in the comment beside it.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.control.laws import gains_for, law_of
from pipeline.control.settings import Sampling
from pipeline.spec.faults import SolverError
from pipeline.spec.schema import ControllerSpec


def _spec(**kw) -> ControllerSpec:
    return ControllerSpec(name="c", **kw)


def test_velocity_rows_kept_only_for_law_qp_with_limits_and_the_setting_on():
    v, lim = [1.0, 2.0], [10.0, 10.0]
    # by the definition in law_of's docstring: law qp + velocity_limits: true + limits known
    assert law_of(_spec(law="qp", omega=10, xi=1), 2, lim, v).velocity_limits.tolist() == v
    assert law_of(_spec(law="qp", omega=10, xi=1, velocity_limits=False), 2, lim, v).velocity_limits is None
    assert law_of(_spec(law="qp", omega=10, xi=1), 2, lim, None).velocity_limits is None
    assert law_of(_spec(law="ctc", omega=10, xi=1), 2, lim, v).velocity_limits is None
    assert law_of(_spec(law="qp", omega=10, xi=1, velocity_horizon=0.01), 2, lim, v).velocity_horizon == 0.01


def test_velocity_horizon_defaults_to_the_sample_period_else_5_ms():
    # Law.horizon: the given horizon, else 1 / rate for a sampled law (100 Hz -> 0.01 s), else 0.005 s
    lim = [10.0]
    assert law_of(_spec(law="qp", omega=10, xi=1), 1, lim).horizon == 0.005
    assert law_of(_spec(law="qp", omega=10, xi=1, rate=100.0), 1, lim).horizon == 0.01
    assert law_of(_spec(law="qp", omega=10, xi=1, rate=100.0, velocity_horizon=0.2), 1, lim).horizon == 0.2


def test_law_qp_needs_torque_limits():
    with pytest.raises(SolverError, match="law 'qp' needs robot.torque_limits"):
        law_of(_spec(law="qp", omega=10, xi=1), 2, None)
    assert law_of(_spec(law="ctc", omega=10, xi=1), 2, None).limits is None  # the other laws do not


def test_sampling_of_a_spec_spells_out_its_defaults():
    # continuous: no sampling; sampled without noise: std 0, seed 0; noise with its own seed
    assert Sampling.of(_spec(law="pd", kP=1, kD=1)) is None
    assert Sampling.of(_spec(law="pd", kP=1, kD=1, rate=50.0)) == Sampling(50.0, 0, 0.0, 0)
    got = Sampling.of(_spec(law="pd", kP=1, kD=1, rate=50.0, delay=2, noise={"std": 1e-3, "seed": 7}))
    assert got == Sampling(50.0, 2, 1e-3, 7)
    assert got.as_dict() == {"rate": 50.0, "delay": 2, "noise_std": 1e-3, "seed": 7}  # summary.json's sampling


def test_gains_from_omega_xi_and_given_directly():
    # (15.40)-(15.41): kP = omega^2, kD = 2 xi omega; omega 3, xi 0.5 -> 9, 3
    kP, kD, kI = gains_for(_spec(law="ctc", omega=3, xi=0.5), 2)
    np.testing.assert_array_equal(kP, [9.0, 9.0])
    np.testing.assert_array_equal(kD, [3.0, 3.0])
    np.testing.assert_array_equal(kI, [0.0, 0.0])
    # per-joint lists, and kD absent -> 0 (a pure P law)
    kP, kD, kI = gains_for(_spec(law="pid", kP=[4, 5], kI=[1, 2]), 2)
    np.testing.assert_array_equal(kP, [4.0, 5.0])
    np.testing.assert_array_equal(kD, [0.0, 0.0])
    np.testing.assert_array_equal(kI, [1.0, 2.0])


@pytest.mark.parametrize("bad", [dict(law="qp", omega=10, xi=1, saturate=True),
                                 dict(law="ctc", omega=10, xi=1, velocity_horizon=0.01),
                                 dict(law="ctc", omega=10, xi=1, velocity_limits=False)])
def test_qp_only_settings_refused_elsewhere(bad):
    with pytest.raises(ValueError):
        _spec(**bad)
