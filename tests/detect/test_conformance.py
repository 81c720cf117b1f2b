"""Every registered detector kind passes the family's conformance check; a broken one fails it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from toy_plugins import PEAK

from fdi.detect import (
    DETECTORS,
    SHIPPED,
    Detector,
    DetectorEntry,
    Threshold,
    ThresholdDetector,
    check_detector,
)
from fdi.errors import ConformanceError


class RunningMax(Detector):
    """A protocol detector with state: s_k = max(s_{k-1}, |z_k|) per row and channel."""

    name = "running_max"

    def __init__(self, threshold: float = math.inf, margin: float = 1.1) -> None:
        self.threshold, self.margin = threshold, margin
        self.s = np.zeros((0, 0))

    def fit(self, z, dt, false_alarms_per_hour):
        self.threshold = self.margin * float(np.nanmax(np.abs(z)))
        return self

    def reset(self, rows):
        if self.s.size:
            self.s[rows] = 0.0

    def update(self, z):
        if self.s.shape != z.shape:
            self.s = np.zeros_like(z)
        np.fmax(self.s, np.abs(z), out=self.s)  # a NaN sample keeps the maximum
        return self.s


@pytest.mark.parametrize(
    "entry",
    [*SHIPPED, PEAK, RunningMax],
    ids=lambda e: e.kind if isinstance(e.kind, str) else e.kind(),
)
def test_every_detector_passes_the_conformance_check(entry):
    if entry is PEAK or entry is RunningMax:
        with DETECTORS.registered(entry) as registered:
            check_detector(registered.kind)
    else:
        check_detector(entry.kind)


class _DriftingTwin(ThresholdDetector):
    """A detector whose offline twin is off by one ulp-sized step from its online loop."""

    kind = "drifting"

    def _run(self, x, t):
        alarms, stat = super()._run(x, t)
        return alarms, np.nextafter(stat, np.inf)


class _Coupled(ThresholdDetector):
    """A detector whose rows see each other (the statistic of row 0 leaks into the others)."""

    kind = "coupled"

    def _step(self, z):
        alarms = super()._step(z)
        self._stat += 1e-3 * np.nan_to_num(self._stat[:1])
        return alarms

    def _run(self, x, t):
        return super(ThresholdDetector, self)._run(x, t)  # the online loop


@pytest.mark.parametrize(
    ("cls", "rule"),
    [(_DriftingTwin, "online loop and the offline run"), (_Coupled, "alone differs")],
)
def test_a_detector_that_breaks_a_rule_is_named_with_the_rule(cls, rule):
    entry = DetectorEntry(cls.kind, _Config, cls, ("residual",), "|z|", "σ")
    with pytest.raises(ConformanceError, match=f"detector {cls.kind!r}: .*{rule}"):
        check_detector(entry, calibration=False)


class _Config(Threshold):
    """The threshold test's settings under another class (one config class per kind)."""
