"""The shipped arm2dof diagnosis on a motion its fit never saw, through velocity reversals.

``arm2dof-nominal`` fitted as shipped (identified model, normalisation and thresholds on
the training motions), then run on the ``region`` family of ``arm2dof-operation`` (a
smaller ellipse elsewhere in the workspace, started 90° later), whose shoulder reverses
at 1.37, 5.52 and 9.37 s and elbow at 2.9 and 6.8 s: fault-free runs raise no primary
alarm, and a 3 % actuator step on the shoulder at its reversal is found within 200 ms.
"""

from __future__ import annotations

import numpy as np
import pytest

import fdi
from fdi.campaign import load_campaign
from fdi.campaign.families import merged
from fdi.faults import FaultSpec, FaultType
from fdi.scenario import Scenario

pytestmark = pytest.mark.slow

#: The shoulder's effort limit, N·m (urdf/arm2dof.urdf).
SHOULDER_EFFORT = 286.2


def _region(base: Scenario) -> Scenario:
    family = load_campaign("arm2dof-operation").families["region"]
    table = base.to_dict()
    table["trajectory"] = merged(table["trajectory"], family.overrides()["trajectory"])
    table["diagnosis"] = merged(table["diagnosis"], {"calibration_check": False})
    return Scenario.from_dict(table)


def test_unseen_reversals_stay_quiet_and_a_three_percent_step_there_is_found() -> None:
    base = Scenario.load("arm2dof-nominal")
    fit = fdi.fit(base)
    region = _region(base)
    # the shoulder reverses on the region's reference (sign changes of its velocity)
    run0 = fdi.simulate(region.replace(name="ref", seed=11), fitted=fit)
    v = run0.v_ref[:, 0]
    flips = run0.t[1:][np.sign(v[1:]) != np.sign(v[:-1])]
    assert flips.size >= 2 and np.any(np.abs(flips - 5.52) < 0.1), flips
    step = FaultSpec(type=FaultType.ACTUATOR_BIAS, t=5.5, joint=1, size=0.03 * SHOULDER_EFFORT)
    rows = [region.replace(name=f"q{i}", seed=20 + i) for i in range(3)]
    rows += [region.replace(name=f"f{i}", seed=40 + i, faults=(step,)) for i in range(2)]
    runs = [run0, *fdi.simulate(rows, fitted=[fit] * len(rows))]
    primary = base.diagnosis.primary
    for run in runs[:4]:
        assert run.metrics["false_alarms"]["count"] == 0, run.metrics["false_alarms"]
    for run in runs[4:]:
        (entry,) = run.metrics["diagnosis"]
        assert entry["detected"] and entry["delay"] <= 0.2, entry
        dets = [e.time for e in run.events if e.kind == "detection" and e.detector == primary]
        assert not [t for t in dets if t < 5.5], dets
