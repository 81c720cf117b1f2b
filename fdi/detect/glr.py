"""Generalised likelihood ratio (GLR) test for a mean change of unknown size, sliding window.

With ``z_k = (r_k - offset) / scale`` (``N(0, 1)`` when healthy) and a change
of unknown size ``ν`` starting ``n`` samples ago (``1 <= n <= L``), the
log-likelihood ratio maximised over ``ν`` is

    S_n = Σ_{i=0}^{n-1} z_{k-i},      ν̂_n = S_n / n,      g_n = S_n² / (2 n)

and the decision statistic is ``s_k = max_n g_n``, alarm when ``s_k > h``
(Willsky & Jones 1976; Basseville & Nikiforov 1993, §2.4.3). At the maximising
``n*`` the estimated change size is ``ν̂ · scale`` (in the residual's unit) and
its estimated onset ``n* - 1`` samples ago. Under no change ``2 g_n ~ χ²(1)``
for each ``n``. Samples before the start, after a reset and missing or
infinite samples count as ``z = 0``. With ``reset`` (the default) the window is
cleared after an alarm.

The window sums come from the running sum ``C_k = C_{k-1} + z_k`` (since the
start or the last reset) as ``S_n = C_k - C_{k-n}``: ``O(L)`` per sample and
channel in a few vectorised operations, with a rounding error of about
``1e-16 |C_k|`` (negligible until ``|C_k|`` reaches ~1e10).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from fdi.detect._levels import Levels, check_levels, levels
from fdi.detect.base import Detector, DetectorKind
from fdi.detect.noise import NoiseModel
from fdi.errors import ConfigError

__all__ = ["GlrConfig", "GlrDetector"]

_CHUNK_ELEMENTS = 1 << 16  # samples times channels per chunk of the offline pass (fits in cache)


@dataclass(frozen=True)
class GlrConfig:
    """GLR settings.

    Attributes:
        window: Longest change age ``L`` considered, samples, >= 1.
        threshold: Decision threshold ``h`` on the log-likelihood ratio, > 0; one value
            for every channel or one per channel (a calibration fits one per channel).
        reset: Clear the window after an alarm.
    """

    kind: ClassVar[DetectorKind] = DetectorKind.GLR

    window: int = 50
    threshold: Levels = 12.0
    reset: bool = True

    def __post_init__(self) -> None:
        if self.window < 1:
            raise ConfigError(f"must be >= 1 sample, got {self.window}", key="window")
        check_levels(self.threshold)


class GlrDetector(Detector):
    """Sliding-window GLR for a mean change of unknown size, per channel.

    Args:
        config: Window, threshold and reset.
        noise: Input normalisation (identity when ``None``).
        dt: Sampling period, s.
        name: Name reported in events (default ``"glr"``).
    """

    kind = DetectorKind.GLR

    def __init__(
        self,
        config: GlrConfig | None = None,
        *,
        noise: NoiseModel | None = None,
        dt: float = 1e-3,
        name: str | None = None,
    ) -> None:
        super().__init__(noise=noise, dt=dt, name=name)
        self._h = np.zeros(0)
        self.config = config if config is not None else GlrConfig()
        window = self.config.window
        # 1 / (2 n) for n = 1..L
        self._inv2n = 1.0 / (2.0 * np.arange(1, window + 1))

    @property
    def threshold(self) -> NDArray[np.float64]:
        """``h`` per channel, ``(nv,)``."""
        return self._h.copy()

    @property
    def change_size(self) -> NDArray[np.float64]:
        """Estimated change ``ν̂ · scale`` at the last update, ``(B, nv)``, in the input's unit."""
        n = self.change_age
        s = np.take_along_axis(self._sums, (n - 1)[None], axis=0)[0]
        return s / n * (1.0 / self._inv_scale)

    @property
    def change_age(self) -> NDArray[np.int64]:
        """Samples since the estimated change onset, ``n*``, at the last update, ``(B, nv)``."""
        return np.argmax(self._llr, axis=0) + 1

    @property
    def change_onset(self) -> NDArray[np.float64]:
        """Estimated change onset time ``t - (n* - 1) dt`` at the last update, s, ``(B, nv)``."""
        return np.asarray(self.time - (self.change_age - 1) * self.dt, dtype=np.float64)

    def _reset_state(self) -> None:
        self._h = levels(self.config.threshold, self.nv, self.name)
        self._h_full = np.tile(self._h, (self.batch, 1))  # full operand: no broadcast per step
        window = self.config.window
        self._csum = np.zeros((self.batch, self.nv))  # C_k
        # C_{k-1}, ..., C_{k-L} newest first, stored twice so ring[p:p + L] is the window.
        self._ring = np.zeros((2 * window, self.batch, self.nv))
        self._p = 0
        self._sums = np.zeros((window, self.batch, self.nv))
        self._llr = np.zeros((window, self.batch, self.nv))
        # 1 / (2 n) as a full operand: numpy is slower when an operand broadcasts
        self._c = np.ascontiguousarray(
            np.broadcast_to(self._inv2n[:, None, None], (window, self.batch, self.nv))
        )

    def _step(self, z: NDArray[np.float64]) -> NDArray[np.bool_]:
        window = self.config.window
        if not math.isfinite(np.add.reduce(z, axis=None)):
            np.copyto(z, 0.0, where=~np.isfinite(z))
        p = self._p
        # C_k = C_{k-1} + z_k;  S_n = C_k - C_{k-n}
        np.add(self._csum, z, out=self._csum)
        np.subtract(self._csum, self._ring[p : p + window], out=self._sums)
        # g_n = S_n² / (2 n);  s = max_n g_n
        np.multiply(self._sums, self._sums, out=self._llr)
        np.multiply(self._llr, self._c, out=self._llr)
        np.maximum.reduce(self._llr, axis=0, out=self._stat)
        self._p = p = (p - 1) % window
        self._ring[p] = self._csum
        self._ring[p + window] = self._csum
        alarms = self._stat > self._h_full
        if self.config.reset and alarms.any():
            self._csum[alarms] = 0.0
            self._ring[:, alarms] = 0.0
        return alarms

    def _run(
        self, x: NDArray[np.float64], t: NDArray[np.float64]
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        window, reset = self.config.window, self.config.reset
        n, batch, nv = x.shape
        z = (x - self._offset) * self._inv_scale
        np.copyto(z, 0.0, where=~np.isfinite(z))
        stat = np.empty(x.shape)
        alarms = np.zeros(x.shape, dtype=bool)
        # State after sample k: C_k and the last L running sums C_{k-L+1..k}, oldest first.
        csum = np.zeros((batch, nv))
        hist = np.zeros((window, batch, nv))
        most = max(1, _CHUNK_ELEMENTS // (batch * nv))
        size, pos = most, 0
        while pos < n:
            end = min(n, pos + size)
            cpad, g = self._pass(z[pos:end], csum, hist)
            hit = g > self._h
            keep = end - pos
            if reset and hit.any():
                # Valid up to the first alarm anywhere; the reset changes what follows.
                keep = int(np.argmax(hit.reshape(keep, -1).any(axis=1))) + 1
                size = max(64, 2 * keep)
            else:
                size = min(most, 2 * size)
            stat[pos : pos + keep] = g[:keep]
            alarms[pos : pos + keep] = hit[:keep]
            last = cpad[keep - 1 : keep + window]  # C_{k-L}, ..., C_k at the last kept k
            csum = last[-1].copy()
            hist = last[1:].copy()
            if reset:
                fired = hit[keep - 1]
                csum[fired] = 0.0
                hist[:, fired] = 0.0
            pos += keep
        # Leave the online state as after the last sample (sums before any reset there).
        np.subtract(last[-1], last[-2::-1], out=self._sums)
        np.multiply(self._sums, self._sums, out=self._llr)
        np.multiply(self._llr, self._c, out=self._llr)
        self._csum[...] = csum
        self._p = (-n) % window
        idx = (self._p + np.arange(window)) % window
        self._ring[idx] = hist[::-1]
        self._ring[idx + window] = hist[::-1]
        self._stat[...] = stat[-1]
        self.time = float(t[-1])
        return alarms, stat

    def _pass(
        self, z: NDArray[np.float64], csum: NDArray[np.float64], hist: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Statistic over ``z (m, B, nv)`` without resets, from the state ``csum``, ``hist``.

        Performs the online operations in the same order: ``C`` by a sequential
        cumulative sum from ``C_{a-1}``, then ``S_n = C_k - C_{k-n}`` and
        ``g = max_n S_n² / (2 n)``. Returns ``C_{a-L}, ..., C_{b-1}`` and ``g``.
        """
        window = self.config.window
        m = z.shape[0]
        run = np.cumsum(np.concatenate([csum[None], z]), axis=0)[1:]  # C_a, ..., C_{b-1}
        cpad = np.concatenate([hist, run])
        g = np.zeros(z.shape)
        sums = np.empty_like(g)
        for i in range(1, window + 1):
            np.subtract(run, cpad[window - i : window - i + m], out=sums)
            np.multiply(sums, sums, out=sums)
            np.multiply(sums, self._inv2n[i - 1], out=sums)
            np.maximum(g, sums, out=g)
        return cpad, g
