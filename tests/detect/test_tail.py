"""The tail fit of a threshold against a closed form: exponential excursion peaks of known rate.

Each run is uniform noise on [0, 1) with isolated spikes of height ``BASE + Exp(BETA)``
(single samples, so each is one excursion with its own peak; 10 % of the samples, so
the 0.99 quantile lies among them, whose excesses above any level are again
``Exp(BETA)``): the rate of peaks above ``y >= BASE`` is ``N / T · exp(-(y - BASE) / BETA)``
per hour, so the level for ``λ`` per hour is ``BASE + BETA ln(N / (T λ))``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fdi.detect import CalibrationMethod, CalibrationTarget, Cusum, calibrate
from fdi.detect.tail import TailSpec, fit_channel
from fdi.errors import ConfigError
from fdi.monitor.spec import DiagnosisSpec

BASE, BETA = 5.0, 2.0
RUNS, SAMPLES, SPIKES = 4, 5_000, 500  # per run
HOURS, RATE = 1.0, 0.01  # 1 h of data, a target 2 decades below one alarm in it
N = RUNS * SPIKES
LEVEL = BASE + BETA * math.log(N / (HOURS * RATE))  # 29.41


def spikes(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``(RUNS, SAMPLES)`` and the spike heights, sorted from the largest."""
    rng = np.random.default_rng(seed)
    rows = rng.uniform(0.0, 1.0, (RUNS, SAMPLES))
    heights = []
    for r in range(RUNS):
        at = rng.choice(SAMPLES // 2, SPIKES, replace=False) * 2  # never adjacent
        h = BASE + rng.exponential(BETA, SPIKES)
        rows[r, at] = h
        heights.append(h)
    return rows, np.sort(np.concatenate(heights))[::-1]


def fit(rows: np.ndarray, tail: TailSpec | None = None):
    return fit_channel(rows, HOURS, RATE, tail_quantile=0.99, min_count=10, tail=tail)


def test_point_estimate_is_the_exponential_level_and_its_mean_excess() -> None:
    rows, heights = spikes(0)
    f = fit(rows)
    # u₂ the 21st largest peak, β the mean excess of the 20 above it, level by the closed form
    assert f.tail_level == heights[20]
    assert f.tail_scale == pytest.approx(np.mean(heights[:20] - heights[20]), rel=1e-12)
    assert f.level == pytest.approx(
        heights[20] + f.tail_scale * math.log(20 / HOURS / RATE), rel=1e-12
    )
    assert f.rate == pytest.approx(RATE, rel=1e-9)


def test_tail_fit_recovers_the_level_of_a_known_exponential_tail() -> None:
    levels = np.array([fit(spikes(s)[0]).level for s in range(200)])
    # The median of 200 fits within 3 % of the closed form (the MLE's median is
    # 1.7 % of β·ln(r/λ) low: Gamma(20) has its median at 0.983 of its mean).
    assert np.median(levels) == pytest.approx(LEVEL, rel=0.03)
    # About half the draws above it: binomial(200, ~0.47) within ±4 standard deviations
    assert 0.33 <= np.mean(levels >= LEVEL) <= 0.61


def test_margin_raises_the_level_by_its_standard_errors() -> None:
    rows, _ = spikes(1)
    point, raised = fit(rows), fit(rows, TailSpec(margin=1.0))
    assert raised.tail_level == point.tail_level and raised.tail_scale == point.tail_scale
    u2 = point.tail_level
    assert raised.level - u2 == pytest.approx((1 + 1 / math.sqrt(20)) * (point.level - u2))
    # the rate recorded is the point estimate's tail at the raised level
    beta = point.tail_scale
    assert raised.rate == pytest.approx(RATE * math.exp(-(raised.level - point.level) / beta))
    # One standard error: about 84 % one-sided; over 200 draws 0.76 with the spread of u₂
    # (±4 binomial standard deviations around 0.77)
    levels = np.array([fit(spikes(s)[0], TailSpec(margin=1.0)).level for s in range(200)])
    assert 0.65 <= np.mean(levels >= LEVEL) <= 0.89


@pytest.mark.parametrize("peaks", [20, 60])
def test_more_peaks_narrow_the_scale_by_root_m(peaks: int) -> None:
    rows, heights = spikes(2)
    f = fit(rows, TailSpec(peaks=peaks))
    assert f.tail_level == heights[peaks]
    # β̂ of m exponential excesses: relative standard deviation 1 / √m (±20 % on 200 draws)
    betas = np.array([fit(spikes(s)[0], TailSpec(peaks=peaks)).tail_scale for s in range(200)])
    assert np.std(betas) / BETA == pytest.approx(1 / math.sqrt(peaks), rel=0.2)
    assert np.mean(betas) == pytest.approx(BETA, rel=0.05)


def test_peaks_are_capped_at_thirty_percent_of_the_excursions() -> None:
    rows, heights = spikes(3)
    f = fit(rows, TailSpec(peaks=500))
    assert f.excursions == 200  # the top 1 % of 20,000 samples, all spikes
    assert f.tail_level == heights[60]


def test_calibrate_takes_the_tail_from_its_target() -> None:
    # one channel of white noise, 0.1 h at 1/h: a tail fit of the CUSUM statistic
    x = np.random.default_rng(4).standard_normal((360_000, 1, 1))
    target = CalibrationTarget(1.0, method=CalibrationMethod.EMPIRICAL)
    point = calibrate(x, Cusum(), target=target)
    raised = calibrate(x, Cusum(), target=dataclasses.replace(target, tail=TailSpec(margin=2.0)))
    assert point.method is CalibrationMethod.TAIL and point.data.tail_level is not None
    u2 = point.data.tail_level
    assert float(raised.detector.threshold) - u2 == pytest.approx(
        (1 + 2 / math.sqrt(20)) * (float(point.detector.threshold) - u2), rel=1e-9
    )
    assert raised.target.tail == TailSpec(margin=2.0)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"peaks": 5}, "peaks: must be >= 10"),
        ({"margin": -1.0}, "margin: must be a finite number >= 0 standard errors"),
        ({"margin": math.inf}, "margin"),
    ],
)
def test_bad_tail_options_are_refused_with_their_key(table: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        TailSpec(**table)
    with pytest.raises(ConfigError, match="tail"):
        DiagnosisSpec(tail=table)  # type: ignore[arg-type]
