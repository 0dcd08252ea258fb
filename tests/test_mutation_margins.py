"""Which solver re-plans a margin (optimal/margins.py), by hand (written from mutation survivors)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.optimal import margins


class _Recorder:
    calls: list = []

    def __init__(self, *args, **kwargs):
        _Recorder.calls.append((type(self).__name__, args, kwargs))

    def solve(self, *args):
        return self

    def plan(self):
        return "state-limited plan"


class _SL(_Recorder):
    pass


class _TO(_Recorder):
    pass


@pytest.mark.parametrize("state_limits, vel, pos, solver", [
    (True, [1.0], None, "_SL"),
    (True, None, [[-1.0, 1.0]], "_SL"),
    (True, [1.0], [[-1.0, 1.0]], "_SL"),
    (True, None, None, "_TO"),       # no state limits to respect
    (False, [1.0], [[-1.0, 1.0]], "_TO"),  # the stage plans within torque limits only
])
def test_plan_uses_the_state_limited_solver_only_with_state_limits(monkeypatch, state_limits, vel, pos, solver):
    monkeypatch.setattr(margins, "StateLimitedOptimal", _SL)
    monkeypatch.setattr(margins, "TimeOptimal", _TO)
    monkeypatch.setattr(margins, "plan_of", lambda sol: "torque-limited plan")
    _Recorder.calls = []
    problem = SimpleNamespace(spec=SimpleNamespace(stages=SimpleNamespace(optimal=SimpleNamespace(
        state_limits=state_limits))), velocity_limits=vel, position_limits=pos, robot="robot",
        x0=np.zeros(2), xf=np.ones(2), q0=np.zeros(1), qf=np.ones(1))
    config = SimpleNamespace(optimal="optimal config", simulate="simulate config")
    plan = margins._plan(problem, config, np.array([5.0]))
    (name, args, kwargs), = _Recorder.calls
    assert name == solver
    if solver == "_SL":
        assert plan == "state-limited plan" and args[4] is vel and args[5] is pos
    else:
        assert plan == "torque-limited plan" and kwargs == {"cubic": False}  # no cubic for a margin's re-plan
    assert args[1].tolist() == [5.0]
