"""A threshold for a target alarm rate on one channel of a fault-free decision statistic.

The statistic ``y`` of one channel (on the log-likelihood scale, see
:mod:`fdi.detect.fitting`) over ``B`` runs of ``T / B`` hours each is cut into
excursions above its ``tail_quantile`` level ``u`` (a lower quantile for a series
of fewer than 20 samples per needed excursion): one per run of consecutive
samples above ``u``, with its peak. A detector that resets raises one alarm per
excursion whose peak exceeds its threshold, so the peaks give the alarm rate
``r(y) = #{peaks > y} / T`` per hour. For a target ``λ_c`` per hour:

* **from the data** when ``T`` holds at least ``min_count`` alarms at the target
  (``λ_c T >= min_count``): ``y`` is placed between the ``K``-th and
  ``(K + 1)``-th largest peaks, ``K = ⌊λ_c T⌋``, and the predicted rate is the
  data's own, ``r(y)``. Nothing is extrapolated.
* **by a tail fit** otherwise: above ``u₂``, the smallest of the ``m`` largest
  peaks (``m = 10 λ_c T``, so that the fit starts about a decade above the
  target, but at least ``peaks`` (:class:`TailSpec`, 20) and at most 30 % of the
  peaks), the excesses
  ``peak - u₂`` are fitted with an exponential of mean ``β`` (its
  maximum-likelihood estimate), and
  ``r(y) = r(u₂) exp(-(y - u₂) / β)`` is solved for ``r(y) = λ_c``. The fit
  extrapolates ``log10(r(u₂) / λ_c)`` decades beyond the data, which is
  recorded; the time the data would need not to is ``min_count / λ_c``. The
  level is never one the data reject: at most as many peaks lie above it as a
  Poisson count of mean ``λ_c T`` reaches with 99 % probability (for a target
  below one alarm in the data, it is above the largest peak), and the rate
  predicted is the tail fit's at that level.

  ``margin`` (:class:`TailSpec`: ``z`` standard errors, default 0) raises the level by
  ``z`` standard errors of the fitted extrapolation: the maximum-likelihood ``β̂`` of ``m``
  exponential excesses has standard error ``β̂ / √m``, so the level uses
  ``β̂ (1 + z / √m)`` and is ``z β̂ ln(r(u₂) / λ_c) / √m`` above the point estimate's:
  one-sided about 84 % confidence (``z = 1``) that the draw's ``β̂`` did not
  understate the tail. The rate recorded is the point estimate's at that level.

The standard error ``β̂ / √m`` is also what makes a threshold move between draws of
the fault-free data: ``h - u₂ = β̂ ln(r(u₂) / λ_c)``, so its relative spread is about
``1 / √m``. ``peaks`` proportional to the data (``peaks = 20 T / T₀`` for ``T`` hours of
data where ``T₀`` gave 20) keeps ``u₂`` at the same rate ``r(u₂)``, hence the same
extrapolation, and narrows the spread by ``√(T / T₀)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fdi._fields import validated
from fdi.errors import ConfigError

__all__ = ["ChannelFit", "MIN_EXCURSIONS", "TailSpec", "fit_channel"]

#: Fewest excursions above ``u`` a tail fit needs.
MIN_EXCURSIONS = 10
#: Fewest samples a tail fit is made on.
_MIN_SAMPLES = 2000
#: Share of the largest excursion peaks the exponential tail is fitted to.
_TAIL_FRACTION = 0.3


@validated
@dataclass(frozen=True)
class TailSpec:
    """``[diagnosis.tail]``: how a threshold is extrapolated beyond the data (module docstring).

    Attributes:
        peaks: Fewest of the largest excursion peaks the exponential tail is fitted
            to (when 30 % of the peaks hold that many), >= 10 (:data:`MIN_EXCURSIONS`).
            More peaks give a ``β̂`` of smaller standard error ``β̂ / √m`` from a lower
            ``u₂``; scale it with the data's length to keep ``u₂`` where it was.
        margin: Standard errors ``z >= 0`` of ``β̂`` the extrapolated level is raised
            by: the level uses ``β̂ (1 + z / √m)``. 0 is the point estimate.
    """

    peaks: int = 20
    margin: float = 0.0

    def __post_init__(self) -> None:
        if self.peaks < MIN_EXCURSIONS:
            raise ConfigError(
                f"must be >= {MIN_EXCURSIONS} (the fewest excursions a tail fit needs), "
                f"got {self.peaks}",
                key="peaks",
            )
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise ConfigError(
                f"must be a finite number >= 0 standard errors, got {self.margin}", key="margin"
            )


@dataclass(frozen=True)
class ChannelFit:
    """The threshold of one channel and what it rests on.

    Attributes:
        level: The threshold on the log-likelihood scale ``y``.
        rate: Predicted alarms per hour at ``level``.
        extrapolation: Decades of rate the tail fit extrapolates below the data (0:
            the threshold comes from the data).
        excursions: Excursions of ``y`` above its ``tail_quantile`` level.
        tail_level: Tail fit: ``u₂`` (``None`` when the data sufficed).
        tail_scale: Tail fit: ``β`` (``None`` when the data sufficed).
    """

    level: float
    rate: float
    extrapolation: float
    excursions: int
    tail_level: float | None = None
    tail_scale: float | None = None


def excursion_peaks(rows: NDArray[np.float64], u: float) -> NDArray[np.float64]:
    """Peak of each run of consecutive samples above ``u`` in each row ``(runs, n)``."""
    above = rows > u
    prev = np.zeros_like(above)
    prev[:, 1:] = above[:, :-1]
    start = (above & ~prev)[above]  # in the compressed array of samples above u
    if not start.any():
        return np.zeros(0)
    return np.maximum.reduceat(rows[above], np.flatnonzero(start))


def fit_channel(
    rows: NDArray[np.float64],
    hours: float,
    rate: float,
    *,
    tail_quantile: float,
    min_count: int,
    tail: TailSpec | None = None,
) -> ChannelFit:
    """Threshold on ``y`` for ``rate`` alarms per hour on one channel (module docstring).

    Args:
        rows: The channel's statistic on the log-likelihood scale, one row per run
            ``(runs, n)``; NaN samples count as below every level.
        hours: Fault-free operation the rows cover, h.
        rate: Target alarms per hour on this channel, > 0.
        tail_quantile: Quantile of ``y`` above which excursions are counted.
        min_count: Alarms the data must hold at the target to set the threshold
            from the data alone.
        tail: Fewest peaks of the tail fit and its margin (default :class:`TailSpec`).

    Raises:
        ValueError: If the statistic has fewer than :data:`MIN_EXCURSIONS` excursions.
    """
    from scipy import stats

    tail = tail if tail is not None else TailSpec()
    y = np.where(np.isnan(rows), -np.inf, rows)
    # A short series counts from a lower quantile: 20 samples per excursion needed.
    valid = max(1, int(np.count_nonzero(~np.isnan(rows))))
    share = max(1.0 - tail_quantile, min(0.1, 20.0 * MIN_EXCURSIONS / valid))
    u = float(np.nanquantile(rows, 1.0 - share))
    peaks = np.sort(excursion_peaks(y, u))[::-1]
    count = int(peaks.size)
    expected = rate * hours
    if expected >= min_count and count > math.floor(expected):
        k = math.floor(expected)
        # Between the K-th and (K+1)-th largest peaks: K alarms on the data (fewer on ties).
        hi, lo = float(peaks[k - 1]), float(peaks[k])
        level = 0.5 * (hi + lo) if hi > lo else lo
        seen = int(np.count_nonzero(peaks > level))
        return ChannelFit(level, seen / hours, 0.0, count)
    if count < MIN_EXCURSIONS or valid < _MIN_SAMPLES:
        raise ValueError(
            f"{count} excursions of the statistic above its {1 - share:.4g} quantile in "
            f"{valid} samples ({hours * 3600:.4g} s of data); the tail fit needs "
            f"{MIN_EXCURSIONS} in at least {_MIN_SAMPLES}: give a longer fault-free series "
            "or a lower tail_quantile"
        )
    # The exponential regime: the largest peaks, above u₂: ten times the target's count
    # (so that the fit starts about a decade above the target), at least tail.peaks, at
    # most 30 % of all.
    m = min(math.ceil(_TAIL_FRACTION * count), max(tail.peaks, math.ceil(10 * expected)))
    m = min(count, max(MIN_EXCURSIONS, m))
    u2 = float(peaks[m]) if m < count else u
    # β: the mean excess (floored: a lattice-valued statistic can give equal peaks).
    beta = max(float(np.mean(peaks[:m] - u2)), 1e-9 * max(1.0, abs(u2)))
    rate_u2 = m / hours
    # r(y) = r(u₂) exp(-(y - u₂) / β) = λ_c, with β raised by z of its standard errors β / √m
    upper = beta * (1.0 + tail.margin / math.sqrt(m))
    level = u2 + upper * math.log(rate_u2 / rate) if rate_u2 > rate else u2
    # Never a level the data reject: at most the count a Poisson of mean λ_c T reaches
    # with 99 % probability may lie above it (none for a target below one in the data).
    allowed = int(stats.poisson.ppf(0.99, expected))
    if allowed < count and level < peaks[allowed]:
        level = float(peaks[allowed]) * (1.0 + 1e-9) + 1e-12
    predicted = rate_u2 * math.exp(-(level - u2) / beta)
    decades = max(0.0, math.log10(rate_u2 / predicted))
    return ChannelFit(level, predicted, decades, count, u2, beta)
