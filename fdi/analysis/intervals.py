"""The statistics behind the evaluation tables: intervals, AUROC, a level crossing.

- Wilson score interval of a proportion ``k / n`` (Wilson 1927), with ``z`` the
  standard normal quantile of ``1 - α/2``::

      centre = (p̂ + z²/2n) / (1 + z²/n),  half = z √(p̂(1 - p̂)/n + z²/4n²) / (1 + z²/n)

- exact (Garwood 1936) interval of a Poisson rate from ``k`` events in an
  exposure ``T``::

      lower = χ²_{α/2}(2k) / 2T,  upper = χ²_{1-α/2}(2k + 2) / 2T   (lower = 0 when k = 0)

- AUROC as the Mann–Whitney statistic: the probability that a positive's score
  exceeds a negative's, ties counting one half (equal to the area under the
  empirical ROC curve, ``sklearn.metrics.roc_auc_score``).
- :func:`crossing`: where a curve sampled on an increasing grid first reaches a
  level, interpolated linearly between the two grid points around it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.errors import ConfigError

__all__ = ["auroc", "crossing", "poisson_interval", "wilson_interval"]


def _z(confidence: float) -> float:
    if not 0.0 < confidence < 1.0:
        raise ConfigError(f"must be in (0, 1), got {confidence}", key="confidence")
    from scipy import stats

    return float(stats.norm.isf((1.0 - confidence) / 2.0))


def wilson_interval(
    k: ArrayLike, n: ArrayLike, confidence: float = 0.95
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Wilson score interval of the proportions ``k / n`` (NaN where ``n = 0``).

    Raises:
        ConfigError: If ``confidence`` is not in (0, 1), or ``k`` is not in ``[0, n]``.
    """
    z = _z(confidence)
    kk = np.asarray(k, dtype=np.float64)
    nn = np.asarray(n, dtype=np.float64)
    if np.any((kk < 0) | (kk > nn)):
        raise ConfigError(f"successes must be in [0, n], got k={kk.tolist()}, n={nn.tolist()}")
    with np.errstate(divide="ignore", invalid="ignore"):
        p = kk / nn
        denom = 1.0 + z * z / nn
        centre = (p + z * z / (2.0 * nn)) / denom
        half = z * np.sqrt(p * (1.0 - p) / nn + z * z / (4.0 * nn * nn)) / denom
    return np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)


def poisson_interval(
    k: ArrayLike, exposure: ArrayLike, confidence: float = 0.95
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exact (Garwood) interval of the rates ``k / exposure`` (per unit of ``exposure``).

    Raises:
        ConfigError: If ``confidence`` is not in (0, 1), a count is negative, or an
            exposure is not > 0.
    """
    from scipy import stats

    _z(confidence)
    alpha = 1.0 - confidence
    kk = np.asarray(k, dtype=np.float64)
    tt = np.asarray(exposure, dtype=np.float64)
    if np.any(kk < 0) or not np.all(tt > 0):
        raise ConfigError(
            f"needs counts >= 0 and exposures > 0, got {kk.tolist()} and {tt.tolist()}"
        )
    lower = np.where(kk > 0, stats.chi2.ppf(alpha / 2.0, 2.0 * np.maximum(kk, 1)) / 2.0, 0.0)
    upper = stats.chi2.ppf(1.0 - alpha / 2.0, 2.0 * kk + 2.0) / 2.0
    return lower / tt, upper / tt


def auroc(positive: ArrayLike, negative: ArrayLike) -> float:
    """``P(s⁺ > s⁻) + P(s⁺ = s⁻) / 2`` over every pair; NaN when a side is empty.

    Computed from the average ranks of the pooled scores:
    ``(R⁺ - n⁺ (n⁺ + 1) / 2) / (n⁺ n⁻)`` with ``R⁺`` the positives' rank sum.
    """
    from scipy import stats

    pos = np.asarray(positive, dtype=np.float64).ravel()
    neg = np.asarray(negative, dtype=np.float64).ravel()
    if pos.size == 0 or neg.size == 0:
        return math.nan
    ranks = stats.rankdata(np.concatenate([pos, neg]))  # ties: average ranks
    r_pos = float(ranks[: pos.size].sum())
    return (r_pos - pos.size * (pos.size + 1) / 2.0) / (pos.size * neg.size)


def crossing(x: ArrayLike, y: ArrayLike, level: float) -> float:
    """The smallest ``x`` where ``y`` reaches ``level``, linear between grid points.

    Args:
        x: Increasing grid ``(m,)`` (e.g. fault sizes).
        y: Values on it ``(m,)`` (e.g. detection probabilities).
        level: The level to reach.

    Returns:
        ``x[0]`` when ``y[0] >= level`` already; NaN when ``y`` never reaches it.
    """
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    if xs.shape != ys.shape or xs.ndim != 1:
        raise ConfigError(f"x and y must be 1-D of one length, got {xs.shape} and {ys.shape}")
    if xs.size > 1 and not np.all(np.diff(xs) > 0):
        raise ConfigError(f"x must increase, got {xs.tolist()}")
    hit = np.flatnonzero(ys >= level)
    if hit.size == 0:
        return math.nan
    i = int(hit[0])
    if i == 0:
        return float(xs[0])
    # x = x₀ + (level - y₀) (x₁ - x₀) / (y₁ - y₀)
    x0, x1, y0, y1 = xs[i - 1], xs[i], ys[i - 1], ys[i]
    return float(x0 + (level - y0) * (x1 - x0) / (y1 - y0))
