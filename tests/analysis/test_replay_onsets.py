"""The batch onset search of the replay gives the events of alarm_events, run by run."""

from __future__ import annotations

import numpy as np
import pytest

from fdi.analysis.replay import _events_by_run, _trace_onsets
from fdi.detect.base import DetectorTrace
from fdi.detect.events import alarm_events


@pytest.mark.parametrize("sep", [0.0, 0.004, 0.05])
def test_batch_onsets_equal_alarm_events_of_each_run(sep: float) -> None:
    rng = np.random.default_rng(7)
    n, b, c = 400, 9, 3
    t = np.arange(n) * 1e-3
    # sparse and bursty alarms, a run without any, one alarm on the first and last sample
    alarms = rng.random((n, b, c)) < 0.02
    alarms[100:140, 2, 1] = True
    alarms[:, 4] = False
    alarms[0, 0, 0] = alarms[-1, 8, 2] = True
    stat = rng.random((n, b, c)) * 10
    thr = np.array([4.0, 5.0, 6.0])
    trace = DetectorTrace("glr", t, alarms, stat, thr)
    joints = (1, 2, 0)
    found = _events_by_run(_trace_onsets(trace, t, sep), t, thr, "glr", joints=joints)
    for run in range(b):
        expected = alarm_events(
            alarms[:, run], t, stat[:, run], thr, "glr", min_separation=sep, joints=joints
        )
        assert found.get(run, []) == expected
    assert 4 not in found
