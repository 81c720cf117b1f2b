"""The white-noise floor of a fitted threshold: closed forms, white noise simulated, the fit."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fdi.detect import (
    CalibrationMethod,
    CalibrationTarget,
    Chi2,
    Cusum,
    DetectorConfig,
    Glr,
    Threshold,
    alarm_onsets,
    calibrate,
    cusum_arl,
)
from fdi.detect.registry import make_detector
from fdi.detect.tail import fit_channel
from fdi.detect.white import white_floor, white_rate
from fdi.monitor.threshold_sanity import at_white_floor

DT = 1e-3


def floor_of(config: DetectorConfig, per_channel: float) -> float:
    h = white_floor(config, DT, per_channel)
    assert h is not None
    return h


def rate_of(config: DetectorConfig, h: float) -> float:
    rate = white_rate(config, DT, h)
    assert rate is not None
    return rate


def test_floors_are_the_closed_forms() -> None:
    # The xArm 7's case: 0.1/h over 14 channels, CUSUM k = 2: ARL0 = 1 / c samples.
    c = 0.1 / 14 * DT / 3600
    h = floor_of(Cusum(shift=4.0), 0.1 / 14)
    assert h == pytest.approx(4.6388, abs=1e-4)
    assert cusum_arl(2.0, h) == pytest.approx(1 / c, rel=1e-6)
    # Fixed threshold at 0.5/h per channel: p (1 - p) = c, h = Q⁻¹(p / 2) = 5.2667.
    assert white_floor(Threshold(), DT, 0.5) == pytest.approx(5.2667, abs=1e-4)
    # χ² on one sample of 3 degrees of freedom: its sf there is c / (1 - c).
    from scipy import stats

    c = 2.0 * DT / 3600
    h = floor_of(Chi2(dof=3), 2.0)
    assert stats.chi2.sf(h, 3) == pytest.approx(c / (1 - c), rel=1e-9)
    # No closed-form onset rate: no floor.
    assert white_floor(Glr(), DT, 1.0) is None
    assert white_floor(Chi2(window=10), DT, 1.0) is None
    assert white_rate(Glr(), DT, 5.0) is None


@pytest.mark.parametrize(
    ("config", "h"),
    [
        (Cusum(shift=1.0), 3.0),  # k = 0.5
        (Cusum(shift=4.0), 1.0),  # k = 2
        (Threshold(debounce=2), 2.5),
        (Chi2(dof=2), 12.0),
    ],
    ids=repr,
)
def test_white_rate_matches_white_noise_simulated(config: DetectorConfig, h: float) -> None:
    # 10 runs of 60 s on 2 channels of white N(0, 1) (χ²(2) for the χ² test): 1/3 h.
    rng = np.random.default_rng(7)
    shape = (60_000, 10, 2)
    if isinstance(config, Chi2):
        x = rng.chisquare(2, shape)
    else:
        x = rng.standard_normal(shape)
    trace = make_detector(dataclasses.replace(config, threshold=h), dt=DT).run(x)
    count = int(np.count_nonzero(alarm_onsets(trace.alarms, trace.t)))
    expected = rate_of(config, h) * 2 * 600 / 3600
    assert expected > 150
    # Poisson spread, and 3 % for the two-sided CUSUM's Lucas-Crosier combination
    assert abs(count - expected) <= 4 * math.sqrt(expected) + 0.03 * expected


@pytest.mark.parametrize("per_channel", [0.05, 1.0, 100.0])
def test_white_rate_inverts_the_floor(per_channel: float) -> None:
    for config in (Cusum(), Cusum(shift=4.0), Threshold(debounce=3), Chi2(dof=2)):
        h = floor_of(config, per_channel)
        assert rate_of(config, h) == pytest.approx(per_channel, rel=1e-6)


def test_a_tail_fit_below_white_noise_is_raised_to_the_floor() -> None:
    # Uniform residual: lighter tails than Gaussian, so the CUSUM's exponential tail
    # fit extrapolates to about half the level white noise needs at 0.5/h per channel.
    x = np.random.default_rng(0).uniform(-1.0, 1.0, (10_000, 20, 2))
    config = Cusum(shift=1.0)
    target = CalibrationTarget(1.0, CalibrationMethod.EMPIRICAL)
    cal = calibrate(x, config, dt=DT, target=target, joint_names=("a", "b"))
    floor = floor_of(config, 0.5)
    assert floor == pytest.approx(14.631, abs=1e-3)
    # the tail fit alone, on the same statistic
    stat = make_detector(Cusum(shift=1.0, threshold=math.inf), noise=cal.noise, dt=DT).run(x)
    hours = 20 * 10.0 / 3600
    fits = [
        fit_channel(
            stat.statistic[:, :, j].T,
            hours,
            0.5,
            tail_quantile=target.tail_quantile,
            min_count=target.min_count,
            tail=target.tail,
        )
        for j in range(2)
    ]
    assert all(f.extrapolation > 1 and f.level < 0.6 * floor for f in fits)
    assert cal.method is CalibrationMethod.TAIL
    assert cal.detector.threshold == pytest.approx(floor, rel=1e-12)
    # the rate predicted at the floor is white noise's there: the target
    assert cal.false_alarms_per_hour == pytest.approx(1.0, rel=1e-6)
    assert at_white_floor({"cusum": cal}) == {"cusum": ("a", "b")}
    # a safety factor multiplies the floored level
    safe = calibrate(
        x,
        config,
        dt=DT,
        target=CalibrationTarget(1.0, CalibrationMethod.EMPIRICAL, safety_factor=1.2),
    )
    assert safe.detector.threshold == pytest.approx(1.2 * floor, rel=1e-12)
    assert safe.false_alarms_per_hour == pytest.approx(2 * rate_of(config, 1.2 * floor), rel=1e-9)


def test_a_fit_above_the_floor_is_kept() -> None:
    # A low-passed residual has heavier CUSUM tails than white noise: no floor binds.
    from scipy.signal import lfilter

    w = np.random.default_rng(3).standard_normal((62_000, 2))
    x = lfilter([1.0], [1.0, -0.95], w, axis=0)[2000:]
    cal = calibrate(x, Cusum(), dt=DT, target=CalibrationTarget(1.0, CalibrationMethod.EMPIRICAL))
    floor = floor_of(Cusum(), 0.5)
    h = np.atleast_1d(np.asarray(cal.detector.threshold, dtype=float))
    assert (h > 2 * floor).all()
    assert at_white_floor({"cusum": cal}) == {}
