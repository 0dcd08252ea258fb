"""Issue 14: tests written for mutants that survived benchmarks/mutation.py (results/mutation.md).

Each test pins one small piece of the numerical core whose plausible bugs the end-to-end tests
did not catch, against a value derived by hand in the comment beside it.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.control.laws import gains_for, velocity_rows
from pipeline.spec.schema import ControllerSpec


def _spec(**kw) -> ControllerSpec:
    return ControllerSpec(name="c", **kw)


def test_velocity_rows_kept_only_for_law_qp_with_limits_and_the_setting_on():
    v = [1.0, 2.0]
    # by the definition in velocity_rows' docstring: law qp + velocity_limits: true + limits known
    assert velocity_rows(_spec(law="qp", omega=10, xi=1), v)["velocity_limits"] == v
    assert velocity_rows(_spec(law="qp", omega=10, xi=1, velocity_limits=False), v)["velocity_limits"] is None
    assert velocity_rows(_spec(law="qp", omega=10, xi=1), None)["velocity_limits"] is None
    assert velocity_rows(_spec(law="ctc", omega=10, xi=1), v)["velocity_limits"] is None
    assert velocity_rows(_spec(law="qp", omega=10, xi=1, velocity_horizon=0.01), v)["velocity_horizon"] == 0.01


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
