"""A detector's restart of rows: each restarted row steps as a fresh detector does.

:meth:`fdi.detect.BatchDetector.restart` returns rows to a fresh :meth:`reset`'s
state and leaves the others as they were; on one row (a monitor's batch) it copies
the whole state arrays. Both ways, over a series whose alarms begin before the
restart, the restarted row's statistic and alarms after it equal a fresh
detector's on the same samples bit for bit, and an untouched row's equal a detector
never restarted.
"""

from __future__ import annotations

import numpy as np
import pytest

from fdi.detect import (
    BatchDetector,
    Chi2,
    Chi2Detector,
    Cusum,
    CusumDetector,
    Glr,
    GlrDetector,
    Threshold,
    ThresholdDetector,
)

DT = 1e-3
NV, STEPS, AT = 5, 120, 60

KINDS = {
    "cusum": lambda: CusumDetector(Cusum(shift=1.0, threshold=4.0)),
    "glr": lambda: GlrDetector(Glr(window=20, threshold=8.0)),
    "chi2": lambda: Chi2Detector(Chi2(window=10, threshold=20.0)),
    "threshold": lambda: ThresholdDetector(Threshold(threshold=1.0, debounce=3, hold=5)),
}


def _series(batch: int) -> np.ndarray:
    """``|noise|``, and a step of 3 on every channel from step 40 (alarms before the restart)."""
    rng = np.random.default_rng(7)
    x = rng.normal(0.0, 1.0, (STEPS, batch, NV))
    x[40:] += 3.0
    return np.abs(x)


def _stepped(det: BatchDetector, x: np.ndarray, k0: int = 0) -> tuple[np.ndarray, np.ndarray]:
    alarms, stat = [], []
    for k in range(k0, len(x)):
        alarms.append(det.update(x[k], k * DT).copy())
        stat.append(det.statistic.copy())
    return np.array(alarms), np.array(stat)


@pytest.mark.parametrize("kind", sorted(KINDS))
@pytest.mark.parametrize(("batch", "row"), [(1, 0), (2, 1)])
def test_a_restarted_row_steps_as_a_fresh_detector(kind: str, batch: int, row: int) -> None:
    x = _series(batch)
    det, fresh, never = KINDS[kind](), KINDS[kind](), KINDS[kind]()
    det.reset(batch, NV)
    never.reset(batch, NV)
    before, _ = _stepped(det, x[:AT])
    assert before[:, row].any(), "no alarm before the restart: nothing to forget"
    det.restart([row])
    alarms, stat = _stepped(det, x, AT)
    fresh.reset(1, NV)
    want_alarms, want_stat = _stepped(fresh, x[:, row : row + 1], AT)
    np.testing.assert_array_equal(alarms[:, row], want_alarms[:, 0])
    np.testing.assert_array_equal(stat[:, row], want_stat[:, 0])
    if batch > 1:  # the other row as if nothing happened
        all_alarms, all_stat = _stepped(never, x)
        np.testing.assert_array_equal(alarms[:, 0], all_alarms[AT:, 0])
        np.testing.assert_array_equal(stat[:, 0], all_stat[AT:, 0])
