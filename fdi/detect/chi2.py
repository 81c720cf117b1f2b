"""χ² test on the normalised innovation squared (NIS) of a Kalman filter.

For a consistent filter the NIS ``ε_k = νₖᵀ S_k⁻¹ νₖ`` of an ``m``-dimensional
innovation is ``χ²(m)`` and independent over time, so the sum over a sliding
window of ``W`` samples (Bar-Shalom, Li & Kirubarajan 2001, §5.4) is

    s_k = Σ_{i=0}^{W-1} ε_{k-i} / scale ~ χ²(m W),

and the test alarms when ``s_k > h`` with ``h = F⁻¹_{χ²(mW)}(1 - p)``
(``scipy.stats.chi2.isf(p, m W)``), which gives a per-sample false-alarm
probability of exactly ``p``. ``scale`` (from the noise model, 1 by default)
divides out a known inflation of the NIS. Samples before the start and missing
(NaN) samples contribute 0. The window sum is ``C_k - C_{k-W}`` of the running
sum ``C_k = C_{k-1} + ε_k / scale`` (rounding error about ``1e-16 C_k``).

Each channel is one NIS: per joint (``m`` innovations of that joint), or one
channel for the whole innovation vector (report it as joint 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from fdi._fields import ALLOW_INF, validated
from fdi.detect.base import BatchDetector, LevelDetector
from fdi.detect.native import NativeDetector
from fdi.errors import ConfigError

__all__ = ["Chi2", "Chi2Detector"]


class Chi2Detector(LevelDetector):
    """Windowed χ² test on NIS channels.

    Args:
        config: False-alarm probability, degrees of freedom and window.
        noise: NIS inflation per channel (identity when ``None``); its offset should be 0.
        dt: Sampling period, s.
        name: Name reported in events (default ``"chi2"``).
    """

    kind = "chi2"

    def __init__(self, config: Chi2 | None = None, **kw: Any) -> None:
        super().__init__(config, **kw)
        self._h = self.config.h

    @property
    def threshold(self) -> NDArray[np.float64]:
        """``h`` on every channel, ``(nv,)``."""
        return np.full(self.nv, self._h)

    def _reset_state(self) -> None:
        self._csum = np.zeros((self.batch, self.nv))  # C_k
        self._ring = np.zeros((self.config.window, self.batch, self.nv))  # C_{k-W..k-1}
        self._pos = 0

    def _step(self, z: NDArray[np.float64]) -> NDArray[np.bool_]:
        if math.isnan(np.add.reduce(z, axis=None)):
            np.copyto(z, 0.0, where=np.isnan(z))
        if self.config.window == 1:
            self._stat[...] = z
        else:
            # C_k = C_{k-1} + ε_k / scale;  s = C_k - C_{k-W}
            np.add(self._csum, z, out=self._csum)
            np.subtract(self._csum, self._ring[self._pos], out=self._stat)
            self._ring[self._pos] = self._csum
            self._pos = (self._pos + 1) % self.config.window
        return self._stat > self._h

    has_kernel = True

    def _step_compiled(self, x: NDArray[np.float64]) -> NDArray[np.bool_]:
        alarms = np.empty(x.shape, dtype=bool)
        self._kernels.chi2_step(
            x,
            self._offset,
            self._inv_scale,
            self._z,
            float(self._h),
            self._csum,
            self._ring,
            self._pos,
            self._stat,
            alarms,
        )
        if self.config.window > 1:
            self._pos = (self._pos + 1) % self.config.window
        return alarms

    def _run(
        self, x: NDArray[np.float64], t: NDArray[np.float64]
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        window = self.config.window
        n = x.shape[0]
        z = (x - self._offset) * self._inv_scale
        np.copyto(z, 0.0, where=np.isnan(z))
        if window == 1:
            stat = z
        else:
            # The online operations over the whole series (cumsum is sequential).
            csum = np.cumsum(z, axis=0)
            cpad = np.concatenate([np.zeros((window,) + z.shape[1:]), csum])
            stat = csum - cpad[:n]
            # Leave the online state as after the last sample.
            for j in range(max(0, n - window), n):
                self._ring[j % window] = csum[j]
            self._csum[...] = csum[-1]
            self._pos = n % window
        self._stat[...] = stat[-1]
        self.time = float(t[-1])
        return stat > self._h, stat


@validated
@dataclass(eq=False)
class Chi2(NativeDetector):
    """χ²-test settings.

    Attributes:
        false_alarm_probability: Per-sample false-alarm probability ``p`` under
            the χ² hypothesis, in (0, 1).
        dof: Degrees of freedom ``m`` of each NIS sample (innovation dimension), >= 1.
        window: Samples ``W`` summed, >= 1.
        threshold: Explicit threshold on the windowed NIS, > 0, replacing the one
            from ``false_alarm_probability`` (set by an empirical calibration).
    """

    name: ClassVar[str] = "chi2"
    watches: ClassVar[tuple[str, ...]] = ("nis",)
    statistic_name: ClassVar[str] = "windowed NIS"
    unit: ClassVar[str] = "1"
    description: ClassVar[str] = "windowed chi-squared test on the Kalman filter's NIS"
    engine: ClassVar[type[BatchDetector]] = Chi2Detector

    false_alarm_probability: float = 1e-6
    dof: int = 1
    window: int = 1
    # None: the threshold from false_alarm_probability
    threshold: float | None = field(default=None, metadata=ALLOW_INF)  # type: ignore[assignment]

    @classmethod
    def defaults(cls, ctx: Any) -> dict[str, Any]:
        """Its parameters in a diagnosis: ``nv`` degrees of freedom, ``chi2_window`` samples."""
        return {"dof": ctx.nv, "window": ctx.window}

    def __post_init__(self) -> None:
        p = self.false_alarm_probability
        if not 0.0 < p < 1.0:
            raise ConfigError(f"must be in (0, 1), got {p}", key="false_alarm_probability")
        if self.dof < 1:
            raise ConfigError(f"must be >= 1, got {self.dof}", key="dof")
        if self.window < 1:
            raise ConfigError(f"must be >= 1 sample, got {self.window}", key="window")
        if self.threshold is not None and (math.isnan(self.threshold) or self.threshold <= 0):
            raise ConfigError(f"must be > 0, got {self.threshold}", key="threshold")

    @property
    def h(self) -> float:
        """Threshold in use: ``threshold`` or ``chi2.isf(p, dof · window)``."""
        if self.threshold is not None:
            return self.threshold
        # chi2.isf(p, k) is chdtri(k, p), the inverse of the upper tail (what
        # scipy.stats.chi2.isf evaluates), without importing scipy.stats (about 1 s)
        from scipy.special import chdtri

        return float(chdtri(self.dof * self.window, self.false_alarm_probability))
