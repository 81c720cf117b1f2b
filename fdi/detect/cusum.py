"""Two-sided CUSUM (Page) for a mean shift of stated size on a normalised residual.

With ``z_k = (r_k - offset) / scale`` (``N(0, 1)`` when healthy), a shift of
``±δ`` standard deviations to detect, and the reference value (drift)
``k = δ / 2`` by default:

    S⁺_k = max(0, S⁺_{k-1} + z_k - k)
    S⁻_k = max(0, S⁻_{k-1} - z_k - k)
    s_k  = max(S⁺_k, S⁻_k),   alarm when s_k > h

and, with ``reset`` (the default), both sums restart from 0 after an alarm, so
alarms form a renewal process with mean spacing ARL₀ (see :mod:`fdi.detect.arl`).
A missing (NaN) sample leaves the sums unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from fdi._fields import ALLOW_INF, validated
from fdi.detect._levels import Levels, check_levels
from fdi.detect.base import BatchDetector, LevelDetector
from fdi.detect.native import NativeDetector
from fdi.errors import ConfigError

__all__ = ["Cusum", "CusumDetector"]

# Offline passes over at most this many channels, each at least this many times
# longer than the channel count, run as scalar loops.
_SCALAR_LOOP_CHANNELS = 64
_SCALAR_LOOP_FACTOR = 64


class CusumDetector(LevelDetector):
    """Two-sided CUSUM per channel.

    Attributes:
        upper: ``S⁺`` after the last update, ``(B, nv)``.
        lower: ``S⁻`` after the last update, ``(B, nv)``.
    """

    kind = "cusum"

    def _reset_state(self) -> None:
        self._reset_levels()
        self.upper = np.zeros((self.batch, self.nv))
        self.lower = np.zeros((self.batch, self.nv))
        self._tmp = np.zeros((self.batch, self.nv))

    def _step(self, z: NDArray[np.float64]) -> NDArray[np.bool_]:
        k = self.config.k
        held = math.isnan(np.add.reduce(z, axis=None))
        if held:
            missing = np.isnan(z)
            old_upper, old_lower = self.upper.copy(), self.lower.copy()
        # S+ = max(0, S+ + z - k)
        np.subtract(z, k, out=self._tmp)
        np.add(self.upper, self._tmp, out=self.upper)
        np.maximum(self.upper, 0.0, out=self.upper)
        # S- = max(0, S- - z - k)
        np.add(z, k, out=self._tmp)
        np.subtract(self.lower, self._tmp, out=self.lower)
        np.maximum(self.lower, 0.0, out=self.lower)
        if held:
            np.copyto(self.upper, old_upper, where=missing)
            np.copyto(self.lower, old_lower, where=missing)
        # s = max(S+, S-)
        np.maximum(self.upper, self.lower, out=self._stat)
        alarms = self._stat > self._h_full
        if self.config.reset and alarms.any():
            self.upper[alarms] = 0.0
            self.lower[alarms] = 0.0
        return alarms

    has_kernel = True

    def _step_compiled(self, x: NDArray[np.float64]) -> NDArray[np.bool_]:
        alarms = np.empty(x.shape, dtype=bool)
        self._kernels.cusum_step(
            x,
            self._offset,
            self._inv_scale,
            self._z,
            self.config.k,
            self._h,
            self.config.reset,
            self.upper,
            self.lower,
            self._stat,
            alarms,
        )
        return alarms

    def _run(
        self, x: NDArray[np.float64], t: NDArray[np.float64]
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        n, batch, nv = x.shape
        if batch * nv * _SCALAR_LOOP_FACTOR > max(n, 1) or batch * nv > _SCALAR_LOOP_CHANNELS:
            return super()._run(x, t)
        # Few channels: a scalar loop per channel is faster than numpy calls per step and
        # performs the same floating-point operations as _step, in the same order.
        z = (x - self._offset) * self._inv_scale
        k, reset = self.config.k, self.config.reset
        stat = np.empty(x.shape)
        for b in range(batch):
            for j in range(nv):
                h = float(self._h[j])
                sp, sm = float(self.upper[b, j]), float(self.lower[b, j])
                out = []
                for zk in z[:, b, j].tolist():
                    if zk == zk:  # not NaN; a missing sample holds the sums
                        sp = sp + (zk - k)  # S+ = max(0, S+ + z - k)
                        sp = sp if sp >= 0.0 else 0.0
                        sm = sm - (zk + k)  # S- = max(0, S- - z - k)
                        sm = sm if sm >= 0.0 else 0.0
                    g = sp if sp >= sm else sm
                    out.append(g)
                    if reset and g > h:
                        sp = sm = 0.0
                stat[:, b, j] = out
                self.upper[b, j], self.lower[b, j] = sp, sm
        self._stat[...] = stat[-1]
        self.time = float(t[-1])
        return stat > self._h, stat


@validated
@dataclass(eq=False)
class Cusum(NativeDetector):
    """CUSUM settings, in standard deviations of the normalised residual.

    Attributes:
        shift: Size ``δ`` of the mean shift the test is tuned for, > 0.
        drift: Reference value ``k``, >= 0; ``None`` means ``δ / 2`` (optimal for ``δ``).
        threshold: Decision threshold ``h``, > 0; one value for every channel or one per channel
            (a calibration fits one per channel).
        reset: Restart both sums from 0 after an alarm.
    """

    name: ClassVar[str] = "cusum"
    watches: ClassVar[tuple[str, ...]] = ("residual", "consistency")
    statistic_name: ClassVar[str] = "CUSUM g"
    unit: ClassVar[str] = "σ"
    description: ClassVar[str] = "two-sided CUSUM for a mean shift of the normalised residual"
    engine: ClassVar[type[BatchDetector]] = CusumDetector

    shift: float = 1.0
    drift: float | None = None
    threshold: Levels = field(default=5.0, metadata=ALLOW_INF)
    reset: bool = True  # type: ignore[assignment]  # a parameter: restarts via the engine

    @classmethod
    def defaults(cls, ctx: Any) -> dict[str, Any]:
        """Its parameters in a diagnosis: a shift of 4 standard deviations."""
        return {"shift": 4.0}

    def __post_init__(self) -> None:
        if math.isnan(self.shift) or self.shift <= 0:
            raise ConfigError(f"must be > 0 standard deviations, got {self.shift}", key="shift")
        if self.drift is not None and not self.drift >= 0:
            raise ConfigError(f"must be >= 0 standard deviations, got {self.drift}", key="drift")
        check_levels(self.threshold)

    @property
    def k(self) -> float:
        """The reference value in use, ``drift`` or ``shift / 2``."""
        return self.shift / 2.0 if self.drift is None else self.drift
