"""Rest-to-rest velocity profiles on the path parameter ``s`` (m), and the time grid.

A profile moves ``s`` from 0 to ``distance`` and holds it there: ``s(t) = 0`` for
``t < 0`` and ``s(t) = distance`` for ``t > duration``. Durations are closed form.
The interpolation count of the seed's eq. 13 is ``n = T / dt``
(:func:`interpolation_count`), sampled at ``t_k = k dt``, ``k = 0..n``
(:func:`sample_times`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.errors import ConfigError

__all__ = ["Profile", "SCurve", "Trapezoidal", "interpolation_count", "sample_times"]

FloatArray = NDArray[np.float64]


def interpolation_count(duration: float, dt: float) -> int:
    """Number of control steps ``n = T / dt`` (eq. 13), rounded up unless ``T/dt`` is whole."""
    if not (math.isfinite(duration) and duration >= 0.0):
        raise ConfigError(f"duration must be finite and >= 0 s, got {duration}", key="duration")
    if not (math.isfinite(dt) and dt > 0.0):
        raise ConfigError(f"dt must be positive, got {dt} s", key="dt")
    return max(math.ceil(duration / dt - 1e-9), 0)


def sample_times(duration: float, dt: float) -> FloatArray:
    """The grid ``t_k = k dt``, ``k = 0..n`` with ``n = interpolation_count(T, dt)``, s."""
    return np.arange(interpolation_count(duration, dt) + 1, dtype=np.float64) * float(dt)


def _check(cls: str, **values: float) -> None:
    for key, value in values.items():
        low_ok = value >= 0.0 if key == "distance" else value > 0.0
        if not (math.isfinite(value) and low_ok):
            bound = ">= 0" if key == "distance" else "> 0"
            raise ConfigError(f"{cls}: {key} must be finite and {bound}, got {value}", key=key)


class Profile(ABC):
    """A rest-to-rest motion law ``s(t)`` from 0 to :attr:`distance`."""

    distance: float

    @property
    @abstractmethod
    def duration(self) -> float:
        """Time to cover the distance, s."""

    @abstractmethod
    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``s`` (m), ``sd`` (m/s) and ``sdd`` (m/s^2) at times ``t`` (s), vectorised."""

    def s(self, t: ArrayLike) -> FloatArray:
        """Path parameter, m."""
        return self.evaluate(t)[0]

    def sd(self, t: ArrayLike) -> FloatArray:
        """Path speed ``ds/dt``, m/s."""
        return self.evaluate(t)[1]

    def sdd(self, t: ArrayLike) -> FloatArray:
        """Path acceleration ``d2s/dt2``, m/s^2."""
        return self.evaluate(t)[2]


@dataclass(frozen=True)
class Trapezoidal(Profile):
    """Trapezoidal speed: accelerate at ``a_max``, cruise at ``v_max``, decelerate.

    With ``ta = v / a`` and ``T = D / v + v / a`` (corrected eq. 14, ``tau = t - (T - ta)``)::

        s1 = 1/2 a t^2                                   0 <= t < ta
        s2 = 1/2 a ta^2 + v (t - ta)                     ta <= t < T - ta
        s3 = 1/2 a ta^2 + v (T - 2 ta) + v tau - 1/2 a tau^2   T - ta <= t <= T

    When ``D < v_max^2 / a_max`` the cruise speed is never reached (triangular case):
    ``ta = sqrt(D / a)``, ``v = a ta`` and ``T = 2 ta``.

    Attributes:
        distance: ``D``, m (>= 0).
        v_max: Speed limit, m/s.
        a_max: Acceleration limit, m/s^2.
    """

    distance: float
    v_max: float
    a_max: float
    t_acc: float = field(init=False)
    v_peak: float = field(init=False)

    def __post_init__(self) -> None:
        _check("Trapezoidal", distance=self.distance, v_max=self.v_max, a_max=self.a_max)
        d, v, a = self.distance, self.v_max, self.a_max
        if d < v * v / a:  # triangular: v_max not reached
            ta = math.sqrt(d / a)
            v = a * ta
        else:
            ta = v / a
        object.__setattr__(self, "t_acc", ta)
        object.__setattr__(self, "v_peak", v)

    @property
    def triangular(self) -> bool:
        """True when the profile never reaches ``v_max`` (no cruise)."""
        return self.v_peak < self.v_max

    @property
    def duration(self) -> float:
        """``T = D / v + v / a`` (trapezoid) or ``2 sqrt(D / a)`` (triangle), s."""
        if self.v_peak == 0.0:
            return 0.0
        return self.distance / self.v_peak + self.t_acc

    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """See :meth:`Profile.evaluate`."""
        tt: FloatArray = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        a, v, ta, T = self.a_max, self.v_peak, self.t_acc, self.duration
        tau = tt - (T - ta)
        acc, dec = tt < ta, tt >= T - ta
        # s1 = 1/2 a t^2; s2 = 1/2 a ta^2 + v (t - ta)
        s = np.where(acc, 0.5 * a * tt**2, 0.5 * a * ta**2 + v * (tt - ta))
        # s3 = 1/2 a ta^2 + v (T - 2 ta) + v tau - 1/2 a tau^2
        s = np.where(dec, 0.5 * a * ta**2 + v * (T - 2 * ta) + v * tau - 0.5 * a * tau**2, s)
        sd = np.where(acc, a * tt, np.where(dec, v - a * tau, v))
        sdd = np.where(acc, a, np.where(dec, -a, 0.0))
        held = np.asarray(tt) >= T
        return np.where(held, self.distance, s), np.where(held, 0.0, sd), np.where(held, 0.0, sdd)


@dataclass(frozen=True)
class SCurve(Profile):
    """Jerk-limited (7-segment, double-S) profile.

    Segments of durations ``Tj, Tc, Tj, Tv, Tj, Tc, Tj`` with jerk ``+j, 0, -j, 0, -j, 0, +j``;
    the acceleration phase lasts ``Ta = 2 Tj + Tc`` and covers ``v Ta / 2``. With ``v``
    and ``a`` both reached, ``Tj = a / j``, ``Ta = v / a + a / j``, ``Tv = D / v - Ta`` and
    ``T = 2 Ta + Tv`` (D=1, v=1, a=2, j=10 gives ``T = 1.7`` s). Other cases:

    - ``v j < a^2`` (``a_max`` not reached before ``v_max``): ``Tj = sqrt(v / j)``, ``Tc = 0``;
    - ``D < v Ta`` (``v_max`` not reached): the peak speed ``vp`` solves ``vp Ta(vp) = D``:
      ``vp = a/2 (sqrt(a^2/j^2 + 4 D/a) - a/j)`` if ``vp >= a^2 / j``, else
      ``Tj = (D / (2 j))^(1/3)``, ``vp = j Tj^2``.

    Attributes:
        distance: ``D``, m (>= 0).
        v_max: Speed limit, m/s.
        a_max: Acceleration limit, m/s^2.
        j_max: Jerk limit, m/s^3.
        v_peak: Speed actually reached, m/s.
        a_peak: Acceleration actually reached, m/s^2.
    """

    distance: float
    v_max: float
    a_max: float
    j_max: float
    v_peak: float = field(init=False)
    a_peak: float = field(init=False)
    _bounds: FloatArray = field(init=False, repr=False, compare=False)
    _states: FloatArray = field(init=False, repr=False, compare=False)
    _jerks: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check(
            "SCurve", distance=self.distance, v_max=self.v_max, a_max=self.a_max, j_max=self.j_max
        )
        d, v, a, j = self.distance, self.v_max, self.a_max, self.j_max
        tj = a / j if v * j >= a * a else math.sqrt(v / j)
        ta = v / a + a / j if v * j >= a * a else 2.0 * tj
        tv = d / v - ta
        if tv < 0.0:  # v_max not reached
            tv = 0.0
            # vp^2 / a + vp a / j = D (a_max reached)
            v = 0.5 * a * (math.sqrt((a / j) ** 2 + 4.0 * d / a) - a / j)
            if v >= a * a / j:
                tj, ta = a / j, v / a + a / j
            else:  # 2 j Tj^3 = D
                tj = (d / (2.0 * j)) ** (1.0 / 3.0)
                ta, v = 2.0 * tj, j * tj * tj
        tc = ta - 2.0 * tj
        durations = np.array([tj, tc, tj, tv, tj, tc, tj])
        jerks = np.array([j, 0.0, -j, 0.0, -j, 0.0, j])
        # exact integration of (s, sd, sdd) through the segments
        states = np.zeros((8, 3))
        for k, (h, jk) in enumerate(zip(durations, jerks, strict=True)):
            s0, v0, a0 = states[k]
            states[k + 1] = (
                s0 + v0 * h + a0 * h**2 / 2 + jk * h**3 / 6,
                v0 + a0 * h + jk * h**2 / 2,
                a0 + jk * h,
            )
        object.__setattr__(self, "v_peak", v)
        object.__setattr__(self, "a_peak", j * tj)
        object.__setattr__(self, "_bounds", np.concatenate([[0.0], np.cumsum(durations)]))
        object.__setattr__(self, "_states", states)
        object.__setattr__(self, "_jerks", jerks)

    @property
    def duration(self) -> float:
        """``T = 2 Ta + Tv``, s."""
        return float(self._bounds[-1])

    @property
    def segment_times(self) -> FloatArray:
        """Start times of the 7 segments and the end time ``T``, s (8 values)."""
        return self._bounds.copy()

    def evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """See :meth:`Profile.evaluate`."""
        return self._evaluate(t)[:3]

    def sddd(self, t: ArrayLike) -> FloatArray:
        """Jerk ``d3s/dt3``, m/s^3 (``+-j_max`` or 0)."""
        return self._evaluate(t)[3]

    def _evaluate(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, 0.0, self.duration)
        k = np.clip(np.searchsorted(self._bounds, tc, side="right") - 1, 0, 6)
        tau = tc - self._bounds[k]
        s0, v0, a0 = self._states[k, 0], self._states[k, 1], self._states[k, 2]
        jk = self._jerks[k]
        # s = s0 + v0 tau + a0 tau^2 / 2 + j tau^3 / 6
        s = s0 + v0 * tau + a0 * tau**2 / 2 + jk * tau**3 / 6
        sd = v0 + a0 * tau + jk * tau**2 / 2
        sdd = a0 + jk * tau
        held = (t >= self.duration) | (t < 0.0)
        end = t >= self.duration
        # clip the rounding of the integrated states so s never passes D
        s = np.clip(s, 0.0, self.distance)
        return (
            np.where(end, self.distance, np.where(t < 0.0, 0.0, s)),
            np.where(held, 0.0, sd),
            np.where(held, 0.0, sdd),
            np.where(held, 0.0, jk),
        )
