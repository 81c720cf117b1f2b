"""The adaptation holds through a detected fault's re-alarms, in the diagnosis step itself.

``arm2dof-nominal`` on the exact model (``ideal``) with the friction adaptation on,
calibrated on 4 fault-free runs; an actuator bias on the elbow sized from the
calibration so that the CUSUM re-alarms every few samples. A :class:`fdi.Monitor`
steps the run's samples and reads the estimate ``theta`` after every step: it keeps
moving while nothing is under test, and from the primary detector's first alarm it does
not move, although the CUSUM restarts after each alarm and alarms again only every few
samples.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import fdi
from fdi.detect.events import DetectionEvent
from fdi.faults import parse_fault
from fdi.monitor.adaptation import AdaptationSpec
from fdi.monitor.fitted import fit_scenario

pytestmark = pytest.mark.slow

ONSET = 2.0


def test_the_estimate_does_not_move_from_the_first_alarm_while_it_re_alarms():
    base = fdi.Scenario.load("arm2dof-nominal").ideal()
    diag = dataclasses.replace(
        base.diagnosis,
        calibration_runs=4,
        calibration_motions="task",  # 4 task copies: the test is the hold, not the calibration
        adaptation=AdaptationSpec(enabled=True),
    )
    healthy = base.replace(duration=2.4, diagnosis=diag)
    fit = fit_scenario(healthy)
    cusum = fit.calibration.to_dict()["detectors"][fit.spec.primary]
    h, scale = cusum["detector"]["threshold"][1], cusum["noise"]["scale"][1]
    # an elbow bias of k + h / 10 σ: the CUSUM crosses h about every 10 samples
    size = scale * (2.0 + h / 10.0)
    fault = parse_fault(f"actuator_bias:joint=2,t={ONSET},size={size}")
    run = fdi.simulate(healthy.replace(faults=(fault,)))
    monitor = fdi.Monitor(fit)
    thetas, first = [], None
    for k in range(len(run.t)):
        events = monitor.step(run.t[k], run.q_meas[k], run.v_meas[k], run.tau_cmd[k])
        thetas.append(monitor.diagnosis.adaptation.theta[0].copy())
        found = [
            e
            for e in events
            if isinstance(e, DetectionEvent) and e.detector == fit.spec.primary and e.time >= ONSET
        ]
        if first is None and found:
            first = k
    assert first is not None and run.t[first] - ONSET < 0.1
    theta = np.asarray(thetas)
    alarms = np.flatnonzero(run.alarm_flags[fit.spec.primary].any(axis=1))
    window = 40  # samples: the isolation, 50 ms after the detection, then freezes it anyway
    again = alarms[(alarms > first) & (alarms <= first + window)]
    # the CUSUM restarts after each alarm: it alarms again, with samples between
    assert again.size >= 2 and np.any(np.diff(again) > 1), again
    # the estimate moved on the 50 samples before the onset (nothing under test) ...
    k0 = int(round(ONSET / healthy.dt))
    assert np.abs(theta[k0] - theta[k0 - 50]).max() > 0.0
    # ... and holds from the first alarm through the re-alarms
    held = theta[first : first + window]
    np.testing.assert_array_equal(held, np.broadcast_to(theta[first], held.shape))
