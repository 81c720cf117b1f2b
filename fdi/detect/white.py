"""Thresholds and alarm rates of a detector on white (i.i.d. ``N(0, 1)``) input.

With ``c = λ dt / 3600`` alarms per sample and channel for ``λ`` alarms per hour:

* fixed threshold ``h`` with a debounce of ``n`` samples: an onset is ``n``
  consecutive samples with ``|z| > h`` after one without, of probability
  ``(1 - p) pⁿ`` per sample with ``p = 2 Q(h)``; ``h = Q⁻¹(p / 2)`` for the ``p``
  solving ``(1 - p) pⁿ = c``;
* CUSUM (two-sided, reset after an alarm): the alarms are a renewal process of
  mean spacing ARL₀, so ``h`` solves ``ARL₀(k, h) = 1 / c``
  (:func:`fdi.detect.arl.cusum_threshold_for_arl`);
* χ² test on a window of ``W`` NIS samples of ``m`` degrees of freedom: the
  per-sample exceedance probability ``p = c`` bounds the onset rate, and
  ``h = chi2.isf(c, m W)``.

**The white-noise floor** (:func:`white_floor`) is the least threshold a channel's
statistic needs for ``λ`` per hour when its normalised input is white: a
residual no less variable than white noise, as a fitted model's residual is, needs
at least that level, and a tail fit extrapolated below it has understated the
tail. It exists where the rate above is the onset rate itself, or a lower bound
on it:

* the fixed threshold (exact);
* the CUSUM, with or without reset: without one, the statistic restarts from
  just below ``h`` after an alarm instead of from 0, so onsets come at least as
  often as the renewal rate ``1 / ARL₀`` and the ARL level is still a lower bound;
* the χ² test on a window of one sample (``W = 1``): onsets are exceedances not
  preceded by one, of probability ``p (1 - p)``, whose level is below
  ``chi2.isf(c, m)`` by a relative ``O(c)``; ``chi2.isf(c / (1 - c), m)``
  is the level used.

The GLR and the χ² test over a longer window have no closed-form onset rate here
(the exceedance probability of a window statistic bounds the onset rate from above,
not below): no floor.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

from fdi.detect.arl import ArlMethod, cusum_arl, cusum_threshold_for_arl
from fdi.detect.registry import entry_for_config
from fdi.errors import ConfigError

if TYPE_CHECKING:
    from fdi.detect.factory import DetectorConfig

__all__ = ["white_floor", "white_rate", "white_threshold"]

_SECONDS_PER_HOUR = 3600.0


def _with_threshold(config: Any, h: float) -> DetectorConfig:
    return dataclasses.replace(config, threshold=h)


def white_threshold(
    config: Any, dt: float, per_channel: float, arl_method: ArlMethod = ArlMethod.INTEGRAL
) -> tuple[DetectorConfig, float]:
    """``config`` with the threshold for ``per_channel`` alarms per hour on white input.

    Args:
        config: A fixed-threshold, CUSUM or χ² configuration.
        dt: Sampling period, s.
        per_channel: Target alarms per hour on one channel, > 0.
        arl_method: How the CUSUM's ARL is computed.

    Returns:
        The configuration with its threshold, and the rate it gives per channel, 1/h.

    Raises:
        ConfigError: For a detector without a closed-form rate (the GLR, a plugin).
    """
    from scipy import optimize, stats

    c = per_channel * dt / _SECONDS_PER_HOUR  # alarms per sample
    kind = entry_for_config(config).kind
    if kind == "threshold":
        n = config.debounce
        # (1 - p) p^n = c on p in (0, n / (n + 1)], where the left side increases.
        top = n / (n + 1.0)
        if (1.0 - top) * top**n <= c:
            p = top
        else:
            p = optimize.brentq(
                lambda q: n * math.log(q) + math.log1p(-q) - math.log(c), 1e-300, top, xtol=1e-300
            )
        h = float(stats.norm.isf(p / 2.0))
        return _with_threshold(config, h), (1.0 - p) * p**n / dt * _SECONDS_PER_HOUR
    if kind == "cusum":
        h = cusum_threshold_for_arl(1.0 / c, config.k, method=arl_method)
        arl0 = cusum_arl(config.k, h, method=arl_method)
        return _with_threshold(config, h), _SECONDS_PER_HOUR / (dt * arl0)
    if kind == "chi2":
        return dataclasses.replace(config, false_alarm_probability=c, threshold=None), per_channel
    raise ConfigError(f"no theory for {kind}", key="method")


def white_floor(
    config: Any, dt: float, per_channel: float, arl_method: ArlMethod = ArlMethod.INTEGRAL
) -> float | None:
    """The white-noise floor of one channel's threshold (module docstring), ``None`` if none.

    Args:
        config: The detector's configuration.
        dt: Sampling period, s.
        per_channel: Alarms per hour the channel is calibrated for, > 0.
        arl_method: How the CUSUM's ARL is computed.

    Returns:
        The threshold, in the detector's statistic unit (``|z|`` for the fixed
        threshold, the CUSUM's ``g``, the windowed NIS), or ``None`` for a detector
        with no floor.
    """
    kind = entry_for_config(config).kind
    if kind in ("threshold", "cusum"):
        fitted: Any = white_threshold(config, dt, per_channel, arl_method)[0]
        return float(fitted.threshold)
    if kind == "chi2" and config.window == 1:
        from scipy import stats

        c = per_channel * dt / _SECONDS_PER_HOUR
        # onsets p (1 - p) = c: p = c / (1 - p) ≈ c / (1 - c)
        return float(stats.chi2.isf(c / (1.0 - c), config.dof))
    return None


def white_rate(
    config: Any, dt: float, h: float, arl_method: ArlMethod = ArlMethod.INTEGRAL
) -> float | None:
    """Alarms per hour of one channel at threshold ``h`` on white input (``None``: no floor).

    The inverse of :func:`white_floor`: ``white_rate(config, dt, white_floor(config, dt,
    λ)) = λ`` (to the relative ``O(c)`` of the fixed threshold's debounce).
    """
    kind = entry_for_config(config).kind
    if kind == "threshold":
        from scipy import stats

        p = 2.0 * float(stats.norm.sf(h))
        return (1.0 - p) * p**config.debounce / dt * _SECONDS_PER_HOUR
    if kind == "cusum":
        return _SECONDS_PER_HOUR / (dt * cusum_arl(config.k, h, method=arl_method))
    if kind == "chi2" and config.window == 1:
        from scipy import stats

        p = float(stats.chi2.sf(h, config.dof))
        return p * (1.0 - p) / dt * _SECONDS_PER_HOUR
    return None
