"""diagnosis.calibration_margin: thresholds fitted for the target over the margin."""

from __future__ import annotations

import numpy as np
import pytest

from fdi.monitor.spec import DiagnosisSpec
from fdi.monitor.wiring import calibrate_series

DT = 1e-3


def _thresholds(spec: DiagnosisSpec) -> dict[str, np.ndarray]:
    """Each detector's thresholds fitted on 2 runs of 2 s of white unit noise on 2 joints."""
    rng = np.random.default_rng(7)
    n, batch = 2000, 2
    series = {
        "residual": rng.standard_normal((n, batch, 2)),
        "consistency": rng.standard_normal((n, batch, 2)),
        "v_meas": np.zeros((n, batch, 2)),
    }
    cal = calibrate_series(
        spec, series, dt=DT, robot="arm2dof", joint_names=("s", "e"), fingerprint="0"
    )
    for c in cal.detectors.values():  # the rate each was fitted for
        assert c.target.false_alarms_per_hour == spec.calibration_rate
    return {k: np.asarray(c.detector.threshold, float) for k, c in cal.detectors.items()}


@pytest.mark.slow
def test_a_margin_fits_the_thresholds_for_the_target_over_it() -> None:
    detectors = ("threshold", "cusum")
    margin = DiagnosisSpec(detectors=detectors, false_alarms_per_hour=1.0, calibration_margin=10)
    assert margin.calibration_rate == 0.1
    tenth = DiagnosisSpec(detectors=detectors, false_alarms_per_hour=0.1)
    plain = DiagnosisSpec(detectors=detectors, false_alarms_per_hour=1.0)
    with_margin, at_tenth, at_one = _thresholds(margin), _thresholds(tenth), _thresholds(plain)
    for name in detectors:
        np.testing.assert_array_equal(with_margin[name], at_tenth[name])
        # fewer alarms allowed: every level higher than for 1/h
        assert np.all(with_margin[name] > at_one[name])
