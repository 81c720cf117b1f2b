"""Fixed threshold on the magnitude of the normalised residual, with debounce and hold.

With ``z_k = (r_k - offset) / scale`` and a debounce of ``n`` samples, the
decision statistic is the smallest magnitude over the last ``n`` samples,

    s_k = min_{0 <= i < n} |z_{k-i}|,

so ``s_k > h`` exactly when ``n`` consecutive samples exceed ``h``. The alarm
then stays on for ``hold`` samples after the last such sample. A missing (NaN)
sample breaks the run of exceedances. Samples before the start count as 0.

For i.i.d. Gaussian ``z`` the per-sample exceedance probability is
``p = 2 Q(h)`` (``Q`` the standard normal tail) and alarm onsets occur at the
rate ``(1 - p) p^n`` per sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

from fdi._fields import ALLOW_INF, validated
from fdi.detect._levels import Levels, check_levels
from fdi.detect.base import BatchDetector, LevelDetector
from fdi.detect.native import NativeDetector
from fdi.errors import ConfigError

__all__ = ["Threshold", "ThresholdDetector"]


class ThresholdDetector(LevelDetector):
    """Alarm when ``debounce`` consecutive ``|z|`` exceed ``threshold``; held ``hold`` samples."""

    kind = "threshold"

    def _reset_state(self) -> None:
        self._reset_levels()
        n = self.config.debounce
        self._abs = np.zeros((n, self.batch, self.nv))  # ring of the last n |z|
        self._pos = 0
        # Samples since the last raw alarm (large: none yet).
        self._since = np.full((self.batch, self.nv), np.iinfo(np.int64).max // 2, dtype=np.int64)

    def _step(self, z: NDArray[np.float64]) -> NDArray[np.bool_]:
        cfg = self.config
        if cfg.debounce == 1:
            np.abs(z, out=self._stat)
        else:
            np.abs(z, out=self._abs[self._pos])
            self._pos = (self._pos + 1) % cfg.debounce
            # s = min over the last n samples of |z| (NaN propagates)
            np.minimum.reduce(self._abs, axis=0, out=self._stat)
        raw = self._stat > self._h_full
        if cfg.hold == 0:
            return raw
        self._since += 1
        self._since[raw] = 0
        return self._since <= cfg.hold

    has_kernel = True

    def _step_compiled(self, x: NDArray[np.float64]) -> NDArray[np.bool_]:
        cfg = self.config
        alarms = np.empty(x.shape, dtype=bool)
        self._kernels.threshold_step(
            x,
            self._offset,
            self._inv_scale,
            self._z,
            self._h,
            cfg.hold,
            self._abs,
            self._pos,
            self._since,
            self._stat,
            alarms,
        )
        if cfg.debounce > 1:
            self._pos = (self._pos + 1) % cfg.debounce
        return alarms

    def _run(
        self, x: NDArray[np.float64], t: NDArray[np.float64]
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        cfg = self.config
        n = x.shape[0]
        z = (x - self._offset) * self._inv_scale
        a = np.abs(z)
        if cfg.debounce == 1:
            stat = a
        else:
            pad = np.zeros((cfg.debounce - 1,) + a.shape[1:])
            windows = sliding_window_view(np.concatenate([pad, a]), cfg.debounce, axis=0)
            stat = np.minimum.reduce(windows, axis=-1)
        raw = stat > self._h
        if cfg.hold == 0:
            alarms = raw
        else:
            # Index of the last raw alarm at or before k; alarm while k - last <= hold.
            k = np.arange(n, dtype=np.int64)[:, None, None]
            last = np.where(raw, k, -(np.iinfo(np.int64).max // 2))
            np.maximum.accumulate(last, axis=0, out=last)
            alarms = (k - last) <= cfg.hold
            # Leave the online state as after the last sample.
            self._since = (n - 1 - last[-1]).astype(np.int64)
        if cfg.debounce > 1:
            m = min(cfg.debounce, n)
            for i in range(m):
                self._abs[(n - m + i) % cfg.debounce] = a[n - m + i]
            self._pos = n % cfg.debounce
        self._stat[...] = stat[-1]
        self.time = float(t[-1])
        return alarms, np.ascontiguousarray(stat)


@validated
@dataclass(eq=False)
class Threshold(NativeDetector):
    """Fixed-threshold detector settings.

    Attributes:
        threshold: ``h`` on ``|z|``: in units of ``scale`` (standard deviations when
            the detector has a fitted noise model, the residual's own unit
            otherwise), > 0; one value for every channel or one per channel
            (a calibration fits one per channel).
        debounce: Consecutive samples above ``h`` needed to raise the alarm, >= 1.
        hold: Samples the alarm stays on after the last exceeding run, >= 0.
    """

    name: ClassVar[str] = "threshold"
    watches: ClassVar[tuple[str, ...]] = ("residual", "consistency")
    statistic_name: ClassVar[str] = "|z|"
    unit: ClassVar[str] = "σ"
    description: ClassVar[str] = (
        "fixed threshold on the normalised residual, with debounce and hold"
    )
    engine: ClassVar[type[BatchDetector]] = ThresholdDetector

    threshold: Levels = field(default=5.0, metadata=ALLOW_INF)
    debounce: int = 1
    hold: int = 0

    @classmethod
    def defaults(cls, ctx: Any) -> dict[str, Any]:
        """Its parameters in a diagnosis: a debounce of 3 samples."""
        return {"debounce": 3}

    def __post_init__(self) -> None:
        check_levels(self.threshold)
        if self.debounce < 1:
            raise ConfigError(f"must be >= 1 sample, got {self.debounce}", key="debounce")
        if self.hold < 0:
            raise ConfigError(f"must be >= 0 samples, got {self.hold}", key="hold")
