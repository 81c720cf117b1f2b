"""False-alarm rates from counts: the exact Poisson interval and the time a rate needs.

An alarm count ``k`` in ``T`` hours of fault-free operation estimates the rate
``λ̂ = k / T``; its exact (Garwood) two-sided ``1 - α`` interval is

    λ_lo = χ²(α/2; 2k) / (2T),   λ_hi = χ²(1 - α/2; 2k + 2) / (2T)

with ``χ²(p; ν)`` the ``p`` quantile of the χ² distribution with ``ν`` degrees of
freedom (``λ_lo = 0`` for ``k = 0``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["RateEstimate", "budget_warning", "hours_to_bound", "hours_to_show", "poisson_interval"]


def poisson_interval(count: int, hours: float, *, level: float = 0.95) -> tuple[float, float]:
    """Exact two-sided interval of a Poisson rate, per hour (see the module docstring).

    Args:
        count: Events seen, >= 0.
        hours: Observation time, h, > 0.
        level: Confidence level ``1 - α``, in (0, 1).

    Raises:
        ValueError: On a negative count, a non-positive time or a level outside (0, 1).
    """
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    if not (math.isfinite(hours) and hours > 0):
        raise ValueError(f"hours must be finite and > 0, got {hours}")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    alpha = 1.0 - level
    # chi2(p; 2k) / 2 = P^-1(k, p), P the regularised lower incomplete gamma function
    lo = 0.0 if count == 0 else _gamma_quantile(count, alpha / 2) / hours
    hi = _gamma_quantile(count + 1, 1 - alpha / 2) / hours
    return lo, hi


#: Largest shape the series of :func:`_gamma_quantile` is used for (``e^-y`` stays a
#: normal float at its quantiles); above it, ``scipy.special.gammaincinv``.
_SERIES_SHAPE = 200


def _gamma_quantile(k: int, p: float) -> float:
    """``P^-1(k, p)`` for an integer shape ``k >= 1``: the ``y`` with ``P(k, y) = p``.

    For an integer shape the upper function is a Poisson sum,
    ``Q(k, y) = 1 - P(k, y) = e^-y sum_{i<k} y^i / i!``, decreasing in ``y``: bisected
    to the float's resolution (no import of ``scipy.special``, about 0.2 s of a
    command's start). Above :data:`_SERIES_SHAPE`, ``scipy.special.gammaincinv``.
    """
    if k > _SERIES_SHAPE:
        from scipy.special import gammaincinv

        return float(gammaincinv(k, p))

    def upper(y: float) -> float:
        # Q(k, y) = e^-y sum_{i<k} y^i / i!, term_i = term_{i-1} y / i
        term = total = math.exp(-y)
        for i in range(1, k):
            term *= y / i
            total += term
        return total

    lo, hi = 0.0, k + 20.0 * math.sqrt(k) + 50.0  # Q(k, hi) < 1e-20 for k <= 200
    target = 1.0 - p
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if upper(mid) > target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def hours_to_bound(rate: float, *, factor: float = 2.0, level: float = 0.95) -> float:
    """Fault-free hours whose expected count at ``rate`` bounds it within ``factor``.

    The smallest ``T`` such that a count equal to its mean ``rate · T`` has its
    ``level`` interval inside ``[rate / factor, rate · factor]``.

    Raises:
        ValueError: On a non-positive rate or a factor <= 1.
    """
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be finite and > 0 per hour, got {rate}")
    if not factor > 1:
        raise ValueError(f"factor must be > 1, got {factor}")
    k = 1
    while True:
        lo, hi = poisson_interval(k, 1.0, level=level)
        if lo >= k / factor and hi <= k * factor:
            return k / rate
        k += 1


def hours_to_show(rate: float, *, level: float = 0.95) -> float:
    """Fault-free hours in which no alarm shows the rate is at most ``rate``.

    ``T = λ_hi(0 alarms in 1 h) / rate``: with no alarm in ``T`` hours the upper end
    of the ``level`` interval is ``rate`` (3.69 h at 1/h and 95 %); with less time,
    even a run without any alarm cannot show the target.

    Raises:
        ValueError: On a non-positive rate or a level outside (0, 1).
    """
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be finite and > 0 per hour, got {rate}")
    return poisson_interval(0, 1.0, level=level)[1] / rate


def budget_warning(
    target_per_hour: float, runs: int, run_s: float, *, what: str, key: str = "[nominal] runs"
) -> str | None:
    """A warning when ``runs`` fault-free runs of ``run_s`` seconds cannot show the target.

    ``None`` when ``runs · run_s`` reaches :func:`hours_to_show`; otherwise one
    line: the time there is, what one alarm and no alarm would read as there,
    and how many runs of that length would show the target (and measure it
    within a factor 2, :func:`hours_to_bound`).

    Args:
        target_per_hour: The false-alarm target, 1/h, > 0.
        runs: Fault-free runs.
        run_s: Length of each, s, > 0.
        what: Names them, e.g. ``"campaign ur5-faults: its healthy runs"``.
        key: The setting that sets their number.
    """
    need_h = hours_to_show(target_per_hour)
    hours = runs * run_s / 3600.0
    if hours >= need_h:
        return None
    one = 1.0 / hours if hours > 0 else math.inf
    none_hi = poisson_interval(0, hours)[1] if hours > 0 else math.inf
    need_runs = math.ceil(need_h * 3600.0 / run_s - 1e-9)
    bound_runs = math.ceil(hours_to_bound(target_per_hour) * 3600.0 / run_s - 1e-9)
    return (
        f"{what} ({runs} x {run_s:g} s = {runs * run_s:g} s of fault-free time) cannot support "
        f"the target of {target_per_hour:g} false alarm(s)/h: one alarm there reads as "
        f"{one:.3g}/h and none bounds the rate only below {none_hi:.3g}/h (95 %); showing "
        f"<= {target_per_hour:g}/h needs {need_h:.3g} h ({key} >= {need_runs} of "
        f"{run_s:g} s), measuring it within a factor 2 about {hours_to_bound(target_per_hour):g} h "
        f"({bound_runs} runs)"
    )


@dataclass(frozen=True)
class RateEstimate:
    """An alarm count on fault-free data and the rate it gives.

    Attributes:
        alarms: Alarm onsets counted.
        hours: Fault-free operation they were counted on, h.
        level: Confidence level of :attr:`interval`.
    """

    alarms: int
    hours: float
    level: float = 0.95

    @property
    def rate(self) -> float:
        """``alarms / hours``, per hour."""
        return self.alarms / self.hours

    @property
    def interval(self) -> tuple[float, float]:
        """Exact Poisson interval of the rate, per hour (:func:`poisson_interval`)."""
        return poisson_interval(self.alarms, self.hours, level=self.level)
