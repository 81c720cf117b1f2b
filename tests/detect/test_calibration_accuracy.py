"""Calibration that holds: quantised channels, per-channel thresholds, the data before a
tail fit, and held-out rates against the target with their Poisson interval."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fdi.detect import (
    CalibrationMethod,
    CalibrationTarget,
    Cusum,
    NoiseModel,
    Threshold,
    alarm_onsets,
    calibrate,
)
from fdi.detect.rates import RateEstimate, hours_to_bound, poisson_interval
from fdi.detect.tail import fit_channel
from fdi.detect.white import white_floor

DT = 1e-3
STEP = 2 * math.pi / 131072 / DT  # one encoder count over one period, rad/s (17-bit)


def lattice(seed: int, n: int, runs: int = 1) -> np.ndarray:
    """A consistency residual of a nearly still joint: counts differenced, over dt.

    The position ``q0 + n_q`` (n_q ~ N(0, 0.42 counts)) is rounded to counts, so the
    residual takes the levels 0, ±STEP, ±2 STEP, plus a velocity noise of 1e-3 rad/s.
    """
    rng = np.random.default_rng(seed)
    q = 0.1 + 0.42 * rng.standard_normal((n + 1, runs))
    counts = np.rint(q)
    c = np.diff(counts, axis=0) * STEP - 1e-3 * rng.standard_normal((n, runs))
    return c


def gaussian(seed: int, n: int, runs: int = 1, std: float = 0.3) -> np.ndarray:
    return std * np.random.default_rng(seed).standard_normal((n, runs))


def series(seed: int, n: int, runs: int) -> np.ndarray:
    """Two channels ``(n, runs, 2)``: a momentum-like Gaussian residual and a lattice one."""
    return np.stack([gaussian(seed, n, runs), lattice(seed + 1, n, runs)], axis=2)


def count(cal, x: np.ndarray) -> np.ndarray:
    trace = cal.make_detector().run(x)
    return alarm_onsets(trace.alarms, trace.t).sum(axis=(0, 1))


def test_poisson_interval_is_the_exact_garwood_interval() -> None:
    # k = 0: [0, -ln(0.025)]; k = 10 in 1 h: [4.795, 18.390] (tabulated)
    assert poisson_interval(0, 1.0) == (0.0, pytest.approx(-math.log(0.025)))
    lo, hi = poisson_interval(10, 2.0)
    assert (lo, hi) == (pytest.approx(4.7954 / 2, abs=1e-4), pytest.approx(18.3904 / 2, abs=1e-4))
    r = RateEstimate(alarms=10, hours=2.0)
    assert r.rate == 5.0 and r.interval == (lo, hi)
    # 12 alarms are the fewest whose interval lies within a factor 2 of the count
    assert hours_to_bound(1.0) == 12.0 and hours_to_bound(10.0) == pytest.approx(1.2)
    with pytest.raises(ValueError, match="hours"):
        poisson_interval(1, 0.0)


def test_a_quantised_channel_keeps_a_scale_of_its_rounding_error() -> None:
    c = lattice(0, 100_000)
    robust = NoiseModel.fit(c)
    # Most samples sit on the 0 level: the median-based spread is the velocity noise's,
    # one count is ~20 of it.
    assert robust.scale[0] < 0.003 and STEP / robust.scale[0] > 15
    floored = NoiseModel.fit(c, quantum=STEP)
    # the median spread resolves less than half a step: σ̂ = std; scale² = σ̂² + Δ²/12
    spread = float(np.std(c, ddof=1))
    assert spread == pytest.approx(0.0332, abs=0.001)  # ~0.69 counts of 0.0479 rad/s
    assert floored.scale[0] == pytest.approx(math.hypot(spread, STEP / math.sqrt(12)))
    assert floored.quantum == (STEP,)
    # a 3-count flicker is 4 scales out (10 with the median spread floored by Δ²/12 alone)
    assert 3 * STEP / floored.scale[0] == pytest.approx(4.0, abs=0.1)
    # a channel without a step keeps its scale
    both = NoiseModel.fit(np.stack([gaussian(1, 100_000)[:, 0], c[:, 0]], 1), quantum=[0, STEP])
    assert both.scale[0] == pytest.approx(0.3, rel=0.02) and both.scale[1] > STEP / 2


def test_a_quantised_channel_spread_over_many_steps_keeps_its_median_spread() -> None:
    # 0.3 rad/s (6 steps) of Gaussian noise with 1 % of samples 10x out: the median
    # spread resolves the steps, so it stays robust to the outliers (the std is ~1.0).
    x = gaussian(2, 100_000)[:, 0]
    x[::100] *= 10.0
    fit = NoiseModel.fit(x[:, None], quantum=STEP)
    assert np.std(x) > 0.4
    assert fit.scale[0] == pytest.approx(math.hypot(0.3, STEP / math.sqrt(12)), rel=0.02)


def test_fit_channel_takes_the_data_when_they_hold_the_target() -> None:
    y = np.random.default_rng(0).exponential(size=(4, 250_000))  # 4 runs
    hours = 1.0
    fit = fit_channel(y, hours, 50.0, tail_quantile=0.99, min_count=10)
    # 50 alarms expected: exactly 50 excursion peaks above the level, nothing extrapolated
    assert fit.extrapolation == 0.0 and fit.tail_level is None
    assert fit.rate == pytest.approx(50.0)
    # a target below one alarm in the data: a tail fit, never under the largest peak
    rare = fit_channel(y, hours, 0.05, tail_quantile=0.99, min_count=10)
    assert rare.extrapolation > 2 and rare.level > y.max()
    assert rare.rate <= 0.05


@pytest.mark.parametrize(
    "config",
    [Threshold(debounce=3), pytest.param(Cusum(shift=4.0), marks=pytest.mark.slow)],
    ids=repr,
)
def test_per_channel_thresholds_hold_the_target_on_a_lattice_channel(config) -> None:
    # 0.8 h of calibration data at 100/h: 40 alarms per channel, from the data alone.
    x = series(0, 180_000, 16)
    fresh = series(100, 180_000, 16)
    cal = calibrate(x, config, dt=DT, target=CalibrationTarget(100.0), quantum=[0.0, STEP])
    assert cal.method is CalibrationMethod.EMPIRICAL
    h = np.array(cal.detector.threshold)
    # the lattice channel's levels are discrete: its own threshold, not the Gaussian's
    # (the fixed threshold sees a heavier tail in the channel's scale, the CUSUM's sum
    # of bounded levels a lighter one)
    assert h.shape == (2,)
    assert h[1] > 1.1 * h[0] if isinstance(config, Threshold) else h[1] < h[0] / 1.1
    # the quantised channel has no white-noise floor: a CUSUM's fitted level stands below it
    floor = white_floor(config, DT, 50.0)
    assert floor is not None and (h[1] < floor or isinstance(config, Threshold))
    # Held out: 0.8 h, 80 alarms expected, 40 per channel; each within a factor 2
    held = count(cal, fresh)
    assert (20 <= held).all() and (held <= 80).all() and 56 <= held.sum() <= 114, held
    # One threshold for both (the largest, every channel at or under its share) leaves
    # the other channel far below its share: it is less sensitive than it can be.
    shared = dataclasses.replace(
        cal, detector=dataclasses.replace(cal.detector, threshold=float(h.max()))
    )
    assert count(shared, fresh)[int(np.argmin(h))] < 4


@pytest.mark.slow  # 3.4 h of synthetic fault-free data through the CUSUM
@pytest.mark.parametrize("target", [100.0, 10.0])
def test_calibrated_rate_holds_on_held_out_data_within_a_factor_2(target: float) -> None:
    # Calibration: 0.5 h (supports 100/h from the data, 10/h through a 1-decade tail fit).
    # Held out: enough hours for 24 expected alarms, so that the 95 % interval of the
    # count is within a factor 2 of it.
    config = Cusum(shift=4.0)
    x = series(0, 225_000, 8)
    cal = calibrate(x, config, dt=DT, target=CalibrationTarget(target), quantum=[0.0, STEP])
    hours = 2 * hours_to_bound(target)
    runs = 16
    n = int(hours * 3600 / DT / runs)
    held = int(count(cal, series(200, n, runs)).sum())
    rate = RateEstimate(held, n * runs * DT / 3600)
    lo, hi = rate.interval
    assert target / 2 <= rate.rate <= 2 * target, (rate.rate, lo, hi)
    assert hi / lo < 4  # the interval is tight enough to tell
