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
``1e-16 |C_k|`` (negligible until ``|C_k|`` reaches ~1e10). With
:meth:`~fdi.detect.BatchDetector.use_compiled` the offline pass (:meth:`run`) is
one numba kernel (:func:`fdi.detect._glr_run.glr_run`) doing the online
operations sample by sample on groups of channels; it equals the numpy pass bit
for bit. :meth:`GlrDetector.onsets_compiled` returns only the alarm onsets of
many runs (what :func:`fdi.analysis.replay.replay` asks for), in one kernel that
reads the runs' raw samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from fdi import _interrupt
from fdi._fields import ALLOW_INF, validated
from fdi.detect._levels import Levels, check_levels
from fdi.detect.base import BatchDetector, LevelDetector, Onsets
from fdi.detect.native import NativeDetector
from fdi.errors import ConfigError

__all__ = ["Glr", "GlrDetector"]

_CHUNK_ELEMENTS = 1 << 16  # samples times channels per chunk of the offline pass (fits in cache)
#: Channels stepped together by :meth:`GlrDetector.onsets_compiled` (its window ring in cache).
ONSET_LANES = 64
# room for max(_ONSETS, _ONSETS_PER_CHANNEL · channels) onsets before the pass runs again with more
_ONSETS, _ONSETS_PER_CHANNEL = 1024, 8


class GlrDetector(LevelDetector):
    """Sliding-window GLR for a mean change of unknown size, per channel."""

    kind = "glr"

    def __init__(self, config: Glr | None = None, **kw: Any) -> None:
        super().__init__(config, **kw)
        window = self.config.window
        # 1 / (2 n) for n = 1..L
        self._inv2n = 1.0 / (2.0 * np.arange(1, window + 1))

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
        self._reset_levels()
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

    has_kernel = True

    def _step_compiled(self, x: NDArray[np.float64]) -> NDArray[np.bool_]:
        alarms = np.empty(x.shape, dtype=bool)
        self._p = self._kernels.glr_step(
            x,
            self._offset,
            self._inv_scale,
            self._z,
            self._h,
            self.config.reset,
            self._csum,
            self._ring,
            self._p,
            self._sums,
            self._llr,
            self._inv2n,
            self._stat,
            alarms,
        )
        return alarms

    has_onset_kernel = True

    def onsets_compiled(
        self,
        runs: Sequence[NDArray[np.float64]],
        t: NDArray[np.float64],
        *,
        start: int = 0,
        min_separation: float = 0.0,
    ) -> Onsets:
        """The alarm onsets of :meth:`run` over each run (:meth:`BatchDetector.onsets_compiled`).

        One kernel (:func:`fdi.detect._glr_run.glr_onsets`) normalises each run's
        samples as it reads them and steps the runs in groups of :data:`ONSET_LANES`
        channels with the online update's arithmetic, so the onsets and their
        statistics equal those of :meth:`run`'s trace bit for bit. The detector is
        left reset for one run of ``nv`` channels, not in the state after the pass.

        Raises:
            ValueError: If the runs' channels differ, ``t`` is shorter than the
                longest run's watched rows, ``start`` is negative or
                ``min_separation`` is negative or NaN.
        """
        from numba.typed import List

        if isinstance(start, bool) or not isinstance(start, int | np.integer) or start < 0:
            raise ValueError(f"start must be a sample index >= 0, got {start!r}")
        if not min_separation >= 0:
            raise ValueError(f"min_separation must be >= 0 s, got {min_separation}")
        kernel = _interrupt.import_module("fdi.detect._glr_run").glr_onsets
        if not runs:
            return Onsets.none()
        nv = int(np.shape(runs[0])[1]) if np.ndim(runs[0]) == 2 else 0
        arrays = List()
        for b, r in enumerate(runs):
            if np.ndim(r) != 2 or np.shape(r)[1] != nv or nv == 0:
                raise ValueError(f"run {b} must be shaped (n, {nv}) like run 0, got {np.shape(r)}")
            arrays.append(np.ascontiguousarray(r, dtype=np.float64))
        ends = np.array([max(0, a.shape[0] - start) for a in arrays], dtype=np.int64)
        times = np.ascontiguousarray(t, dtype=np.float64)
        if times.ndim != 1 or times.shape[0] < int(ends.max()):
            raise ValueError(f"t must have at least {int(ends.max())} samples, got {times.shape}")
        self.reset(1, nv)
        cap = max(_ONSETS, _ONSETS_PER_CHANNEL * len(arrays) * nv)
        while True:
            ks, js, bs = (np.empty(cap, dtype=np.int64) for _ in range(3))
            stat = np.empty(cap)
            found = kernel(
                arrays, start, ends, self._offset, self._inv_scale, self._h,
                bool(self.config.reset), self._inv2n, times, float(min_separation),
                ONSET_LANES, bs, ks, js, stat,
            )  # fmt: skip
            if found <= cap:
                break
            cap = found  # the same pass again, with room for every onset
        order = np.lexsort((js[:found], ks[:found], bs[:found]))  # by run, sample, channel
        return Onsets(bs[order], ks[order], js[order], stat[order])

    def _run(
        self, x: NDArray[np.float64], t: NDArray[np.float64]
    ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        window = self.config.window
        n, batch, nv = x.shape
        k = batch * nv  # the channels are independent: one column each
        z = np.subtract(x, self._offset)
        np.multiply(z, self._inv_scale, out=z)
        z = z.reshape(n, k)
        if not math.isfinite(np.add.reduce(z, axis=None)):  # a missing sample counts as 0
            np.copyto(z, 0.0, where=~np.isfinite(z))
        h = np.tile(self._h, batch)
        stat = np.empty((n, k))
        alarms = np.empty((n, k), dtype=bool)
        # State after sample j: C_j and the last L running sums C_{j-L+1..j}, oldest first.
        csum = np.zeros(k)
        hist = np.zeros((window, k))
        last = np.zeros((window + 1, k))  # C_{j-L}, ..., C_j at the last sample, before a reset
        if self._compiled:  # the online operations per sample, one channel at a time
            _interrupt.import_module("fdi.detect._glr_run").glr_run(
                np.ascontiguousarray(z), h, bool(self.config.reset), self._inv2n,
                csum, hist, stat, alarms, last,
            )  # fmt: skip
        else:  # the numpy reference: passes over chunks, repaired after each alarm
            rows = max(1, _CHUNK_ELEMENTS // k)
            for pos in range(0, n, rows):
                end = min(n, pos + rows)
                g, hit = stat[pos:end], alarms[pos:end]
                cpad = self._pass(z[pos:end], csum, hist, g)
                np.greater(g, h, out=hit)
                csum, hist, last = self._repair(z[pos:end], cpad, g, hit, h)
        # Leave the online state as after the last sample (sums before any reset there).
        shape = (batch, nv)
        sums = last[-1] - last[-2::-1]
        self._sums[...] = sums.reshape(window, *shape)
        np.multiply(self._sums, self._sums, out=self._llr)
        np.multiply(self._llr, self._c, out=self._llr)
        self._csum[...] = csum.reshape(shape)
        self._p = (-n) % window
        idx = (self._p + np.arange(window)) % window
        ring = hist[::-1].reshape(window, *shape)
        self._ring[idx] = ring
        self._ring[idx + window] = ring
        self._stat[...] = stat[-1].reshape(shape)
        self.time = float(t[-1])
        return alarms.reshape(x.shape), stat.reshape(x.shape)

    def _repair(
        self,
        z: NDArray[np.float64],
        cpad: NDArray[np.float64],
        g: NDArray[np.float64],
        hit: NDArray[np.bool_],
        h: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Apply the resets to a chunk's pass without them, in place on ``g`` and ``hit``.

        The pass (:meth:`_pass`, its ``cpad``) is valid up to each channel's first
        alarm; from the first alarm of the chunk on, the channels that alarmed step
        through the rest of it as online (:meth:`_steps`), resets included. The
        others are untouched.

        Returns:
            The state after the chunk, ``C`` and the last ``L`` sums (oldest first),
            and ``C_{b-L}, ..., C_b`` at its last sample ``b`` before a reset there.
        """
        window = self.config.window
        last = cpad[-(window + 1) :]
        csum, hist = last[-1].copy(), last[1:].copy()
        if not (self.config.reset and hit.any()):
            return csum, hist, last
        cols = np.flatnonzero(hit.any(axis=0))
        r0 = int(np.argmax(hit[:, cols].any(axis=1)))
        c0 = cpad[window + r0, cols]
        h0 = cpad[r0 + 1 : window + r0 + 1, cols]
        fired = hit[r0, cols]
        c0[fired] = 0.0
        h0[:, fired] = 0.0
        if r0 + 1 < z.shape[0]:
            g_s, hit_s, c0, h0, last_s = self._steps(z[r0 + 1 :, cols], c0, h0, h[cols])
            g[r0 + 1 :, cols] = g_s
            hit[r0 + 1 :, cols] = hit_s
            last = last.copy()
            last[:, cols] = last_s
        csum[cols] = c0
        hist[:, cols] = h0
        return csum, hist, last

    def _steps(
        self,
        z: NDArray[np.float64],
        csum: NDArray[np.float64],
        hist: NDArray[np.float64],
        h: NDArray[np.float64],
    ) -> tuple[
        NDArray[np.float64],
        NDArray[np.bool_],
        NDArray[np.float64],
        NDArray[np.float64],
        NDArray[np.float64],
    ]:
        """The online update, sample by sample, over ``z (m, K)`` from ``csum``, ``hist``.

        Performs the operations of :meth:`_step` in its order, on the channels
        given. Returns the statistic and alarms ``(m, K)``, the state after the
        last sample (``C`` and the last ``L`` sums, resets applied) and
        ``C_{b-L}, ..., C_b`` at the last sample ``b`` before its reset.
        """
        window = self.config.window
        m, k = z.shape
        c = csum.copy()
        buf = np.empty((window + m, k))  # C_{a-L}, ..., C_{b}: buf[j:j + L] is the window
        buf[:window] = hist
        inv2n = self._inv2n[::-1, None]  # buf[j:j + L] is oldest first: n = L, ..., 1
        g = np.empty((m, k))
        hit = np.empty((m, k), dtype=bool)
        s = np.empty((window, k))
        last = np.empty((window + 1, k))
        for j in range(m):
            # C_k = C_{k-1} + z_k;  S_n = C_k - C_{k-n};  g = max_n S_n² / (2 n)
            np.add(c, z[j], out=c)
            np.subtract(c, buf[j : j + window], out=s)
            np.multiply(s, s, out=s)
            np.multiply(s, inv2n, out=s)
            np.maximum.reduce(s, axis=0, out=g[j])
            buf[window + j] = c
            np.greater(g[j], h, out=hit[j])
            if j == m - 1:
                last[:] = buf[j : j + window + 1]
            if hit[j].any():
                c[hit[j]] = 0.0
                buf[j + 1 : j + window + 1, hit[j]] = 0.0
        return g, hit, c, buf[m:].copy(), last

    def _pass(
        self,
        z: NDArray[np.float64],
        csum: NDArray[np.float64],
        hist: NDArray[np.float64],
        g: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Statistic ``g`` over ``z (m, K)`` without resets, from the state ``csum``, ``hist``.

        Performs the online operations in the same order: ``C_k = C_{k-1} + z_k``
        sample after sample from ``C_{a-1}``, then ``S_n = C_k - C_{k-n}`` and
        ``g = max_n S_n² / (2 n)``. Fills ``g (m, K)``; returns ``C_{a-L}, ..., C_{b-1}``.
        """
        window = self.config.window
        m = z.shape[0]
        cpad = np.empty((window + m, *z.shape[1:]))
        cpad[:window] = hist
        prev = csum
        for j in range(m):  # C_a, ..., C_{b-1}, in the online order
            prev = np.add(prev, z[j], out=cpad[window + j])
        run = cpad[window:]
        g.fill(0.0)
        sums = np.empty_like(g)
        for i in range(1, window + 1):
            np.subtract(run, cpad[window - i : window - i + m], out=sums)
            np.multiply(sums, sums, out=sums)
            np.multiply(sums, self._inv2n[i - 1], out=sums)
            np.maximum(g, sums, out=g)
        return cpad


@validated
@dataclass(eq=False)
class Glr(NativeDetector):
    """GLR settings.

    Attributes:
        window: Longest change age ``L`` considered, samples, >= 1.
        threshold: Decision threshold ``h`` on the log-likelihood ratio, > 0; one value
            for every channel or one per channel (a calibration fits one per channel).
        reset: Clear the window after an alarm.
    """

    name: ClassVar[str] = "glr"
    watches: ClassVar[tuple[str, ...]] = ("residual", "consistency")
    statistic_name: ClassVar[str] = "GLR log-likelihood ratio"
    unit: ClassVar[str] = "1"
    description: ClassVar[str] = "sliding-window GLR for a mean change of unknown size"
    engine: ClassVar[type[BatchDetector]] = GlrDetector

    window: int = 50
    threshold: Levels = field(default=12.0, metadata=ALLOW_INF)
    reset: bool = True  # type: ignore[assignment]  # a parameter: restarts via the engine

    @classmethod
    def defaults(cls, ctx: Any) -> dict[str, Any]:
        """Its parameters in a diagnosis: a window of 30 samples."""
        return {"window": 30}

    def __post_init__(self) -> None:
        if self.window < 1:
            raise ConfigError(f"must be >= 1 sample, got {self.window}", key="window")
        check_levels(self.threshold)
