"""The records the optimal-control modules hand on are immutable.

Stages hand these records to each other and the report reads them after the fact; a stage that
changed one in place would change what every later reader sees. Each is built here from
placeholder values (its fields are never interpreted) and must refuse an assignment.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pipeline.optimal.arcs import ArcRefined, ArcStructure
from pipeline.optimal.baselines import Baseline, Motion
from pipeline.optimal.direct import DirectSettings, DirectSolution
from pipeline.optimal.pmp import PMPCheck
from pipeline.optimal.structure import MotionTask, Refined, RefineSettings, Structure
from pipeline.sim.plan import Plan
from pipeline.sim.trajectory import TorqueSchedule, Trajectory

Z = np.zeros(2)
RECORDS = [
    Structure(np.ones((1, 1)), np.ones(1), True),
    Refined(Structure(np.ones((1, 1)), np.ones(1), True), 1.0, 0.0, 0, "", 0.0, True),
    ArcStructure(np.ones((1, 1)), np.ones(1), True),
    ArcRefined(ArcStructure(np.ones((1, 1)), np.ones(1), True), 1.0, 0.0, 0.0, 0, "", 0.0, True),
    DirectSolution(1.0, Z, Z, Z, 0, "", 0.0, True),
    Baseline("b", 1.0, "ok"),
    PMPCheck(Z, 0.0, 0.0, 1.0),
    TorqueSchedule(Z, np.zeros((1, 1))),
    Trajectory(Z, Z, Z, Z, Z, Z),
    Plan(Trajectory(Z, Z, Z, Z, Z, Z), None, None),
    MotionTask.of(Z, Z, np.ones(1)),
    RefineSettings(steps=1, tol=1.0),
    DirectSettings(N=1, M=1, tol=1.0, max_iter=1),
    Motion(1.0, Z, Z, Z, Z, Z, None, ""),
]


@pytest.mark.parametrize("record", RECORDS, ids=lambda r: type(r).__name__)
def test_records_refuse_assignment(record):
    if isinstance(record, (Plan, Trajectory, TorqueSchedule)):
        assert record.T == 0.0  # a property of the record's own module (the motion's duration)
    name = dataclasses.fields(record)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(record, name, None)
