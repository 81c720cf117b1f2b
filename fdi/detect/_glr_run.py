"""Compiled offline pass of the GLR (:meth:`fdi.detect.GlrDetector.run` with compiled kernels).

:func:`glr_run` is the whole trace of :meth:`~fdi.detect.GlrDetector.run`,
:func:`glr_onsets` only the alarm onsets of runs
(:meth:`~fdi.detect.GlrDetector.onsets_compiled`, what :func:`fdi.analysis.replay.replay`
runs). Both step a group of channels together, a channel per lane, the lanes
innermost, so that the window maximum of every lane is one vector loop per lag.
Apart from :mod:`fdi.detect._kernels` (the per-step kernels) so that a process which
never replays a GLR offline does not compile it: imported, and compiled or loaded
from numba's disk cache, on the first compiled :meth:`~fdi.detect.GlrDetector.run`
or :meth:`~fdi.detect.GlrDetector.onsets_compiled`.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["glr_onsets", "glr_run"]

_F1, _F2, _B2 = "float64[::1]", "float64[:, ::1]", "boolean[:, ::1]"
#: Channels stepped together (the window ring of a group, ``2 L`` rows, stays in cache).
LANES = 64


@numba.njit(
    "float64[::1](float64[::1], float64[:, ::1], int64, float64[::1], float64[:, ::1], boolean)",
    cache=True,
)
def _window_max(
    csum: np.ndarray,
    ring: np.ndarray,
    p: int,
    inv2n: np.ndarray,
    tops: np.ndarray,
    nan_aware: bool,
) -> np.ndarray:
    """``s = max_n g_n`` of each lane, ``n = 1..L``, in lag order; a row of ``tops (2, w)``.

    ``S_n = C_k - C_{k-n}`` with ``C_{k-n} = ring[p + n - 1]`` and ``g_n = S_n² / (2 n)``
    (``inv2n[n - 1]``). With ``nan_aware`` a NaN ``g_n`` makes ``s`` NaN (as
    :func:`fdi.detect._kernels.glr_step`); without, NaNs are left out (the same
    maximum where there are none). The running maximum passes from one row of
    ``tops`` to the other at each lag: a store of a plain maximum (``vmaxpd``), where
    an update in place compiles to a masked store.
    """
    window, w = inv2n.shape[0], csum.shape[0]
    for lane in range(w):
        tops[0, lane] = -np.inf
    for i in range(window):
        c2n = inv2n[i]
        row, src, dst = ring[p + i], tops[i % 2], tops[(i + 1) % 2]
        if nan_aware:
            for lane in range(w):
                sn = csum[lane] - row[lane]
                g = (sn * sn) * c2n
                cur = src[lane]
                dst[lane] = g if (g > cur) | (g != g) else cur
        else:
            for lane in range(w):
                sn = csum[lane] - row[lane]
                g = (sn * sn) * c2n
                cur = src[lane]
                dst[lane] = g if g > cur else cur
    return tops[window % 2]


@numba.njit(
    f"void({_F2}, {_F1}, boolean, {_F1}, {_F1}, {_F2}, {_F2}, {_B2}, {_F2})",
    cache=True,
)
def glr_run(
    z: np.ndarray,
    h: np.ndarray,
    reset: bool,
    inv2n: np.ndarray,
    csum: np.ndarray,
    hist: np.ndarray,
    stat: np.ndarray,
    alarms: np.ndarray,
    last: np.ndarray,
) -> None:
    """Offline GLR pass (:meth:`fdi.detect.GlrDetector.run`) over ``z (m, K)``, resets included.

    ``z`` is normalised with missing samples set to 0; its ``K`` columns are
    independent channels with thresholds ``h (K,)``, stepped through in groups of
    :data:`LANES` columns, a channel per lane, the lanes innermost. Each sample
    performs the arithmetic of :func:`fdi.detect._kernels.glr_step` (the maximum is
    exact in any order; a NaN-propagating one where a window holds a non-finite
    ``C``), so the statistic and the alarms equal the online update's bit for bit.
    ``csum (K,)`` and ``hist (L, K)`` (``C_{a-L}, ..., C_{a-1}``, oldest first) are
    the state before the first sample and are overwritten with the state after the
    last one; ``last (L + 1, K)`` receives ``C_{b-L}, ..., C_b`` at the last sample
    ``b`` before its reset.
    """
    m, k_all = z.shape
    window = inv2n.shape[0]
    for c0 in range(0, k_all, LANES):
        w = min(LANES, k_all - c0)
        # C_{k-1}, ..., C_{k-L} newest first, stored twice so ring[p:p + L] is the window
        ring = np.empty((2 * window, w))
        for i in range(window):
            for lane in range(w):
                ring[i, lane] = hist[window - 1 - i, c0 + lane]
                ring[i + window, lane] = hist[window - 1 - i, c0 + lane]
        cs = csum[c0 : c0 + w].copy()
        tops = np.empty((2, w))
        p = 0
        # a window holding a non-finite C (an overflow) up to this sample: NaN-aware maximum
        odd_until = -1
        for i in range(window):
            for lane in range(w):
                if not np.isfinite(hist[i, c0 + lane]):
                    odd_until = max(odd_until, i)
        for j in range(m):
            zrow = z[j, c0 : c0 + w]
            odd = False
            for lane in range(w):  # C_k = C_{k-1} + z_k
                cs[lane] = cs[lane] + zrow[lane]
                odd |= not np.isfinite(cs[lane])
            top = _window_max(cs, ring, p, inv2n, tops, odd or j <= odd_until)
            if j == m - 1:  # C_{b-L}, ..., C_b before a reset at b
                for i in range(window):
                    for lane in range(w):
                        last[window - 1 - i, c0 + lane] = ring[p + i, lane]
                for lane in range(w):
                    last[window, c0 + lane] = cs[lane]
            p = (p - 1) % window
            for lane in range(w):
                ring[p, lane] = cs[lane]
                ring[p + window, lane] = cs[lane]
            if odd:
                odd_until = j + window
            srow, arow, hrow = stat[j, c0 : c0 + w], alarms[j, c0 : c0 + w], h[c0 : c0 + w]
            for lane in range(w):
                s = top[lane]
                srow[lane] = s
                hit = s > hrow[lane]
                arow[lane] = hit
                if reset and hit:
                    cs[lane] = 0.0
                    for i in range(2 * window):
                        ring[i, lane] = 0.0
        for lane in range(w):
            csum[c0 + lane] = cs[lane]
        for i in range(window):
            for lane in range(w):
                hist[i, c0 + lane] = ring[p + window - 1 - i, lane]


_RUNS = numba.types.ListType(numba.types.float64[:, ::1])
#: Samples normalised at a time into a group's block (a block of ``(rows, lanes)`` in cache).
_ROWS = 256


@numba.njit(
    numba.int64(
        _RUNS, numba.int64, numba.int64[::1], numba.float64[::1], numba.float64[::1],
        numba.float64[::1], numba.boolean, numba.float64[::1], numba.float64[::1],
        numba.float64, numba.int64, numba.int64[::1], numba.int64[::1], numba.int64[::1],
        numba.float64[::1],
    ),
    cache=True,
)  # fmt: skip
def glr_onsets(
    runs: list[np.ndarray],
    start: int,
    ends: np.ndarray,
    offset: np.ndarray,
    inv_scale: np.ndarray,
    h: np.ndarray,
    reset: bool,
    inv2n: np.ndarray,
    t: np.ndarray,
    min_separation: float,
    lanes: int,
    out_run: np.ndarray,
    out_k: np.ndarray,
    out_j: np.ndarray,
    out_stat: np.ndarray,
) -> int:
    """Alarm onsets of the GLR over runs of raw samples, from a fresh state.

    Run ``b`` is ``runs[b] (n_b, c)``, watched from sample ``start`` for ``ends[b]``
    samples; sample ``k`` of the pass (row ``start + k``) is at time ``t[k]``. Each
    sample performs the arithmetic of :func:`fdi.detect._kernels.glr_step` in its
    order: ``z = (x - offset) · inv_scale`` (0 where not finite), ``C_k = C_{k-1} + z``,
    ``S_n = C_k - C_{k-n}``, ``g_n = S_n² / (2 n)``, ``s = max_n g_n`` over ``n = 1..L``
    as a NaN-propagating maximum, alarm ``s > h``, a reset after an alarm; so the
    statistic equals the online update's bit for bit. Runs are stepped together in
    groups of about ``lanes`` channels, a channel per lane, the lanes innermost.

    An onset is an alarm at ``k`` whose channel did not alarm at ``k - 1`` and whose
    previous alarm ``k'`` (if any) lies ``t[k] - t[k'] >= min_separation`` before it
    (:func:`fdi.detect.events.alarm_onsets`). The first ``len(out_k)`` onsets, in
    order of group, sample, then lane, go to ``out_run``, ``out_k``, ``out_j`` (the
    channel) and ``out_stat``.

    Returns:
        The number of onsets found (more than were stored when it exceeds ``len(out_k)``).
    """
    c = offset.shape[0]
    window = inv2n.shape[0]
    cap = out_k.shape[0]
    n_runs = len(runs)
    per_group = max(1, lanes // c)
    found = 0
    for g0 in range(0, n_runs, per_group):
        g1 = min(n_runs, g0 + per_group)
        w = (g1 - g0) * c
        m = 0
        for b in range(g0, g1):
            m = max(m, ends[b])
        csum = np.zeros(w)
        # C_{k-1}, ..., C_{k-L} newest first, stored twice so ring[p:p + L] is the window
        ring = np.zeros((2 * window, w))
        p = 0
        tops = np.empty((2, w))
        hl = np.empty(w)
        for lane in range(w):
            hl[lane] = h[lane % c]
        was = np.zeros(w, dtype=np.bool_)  # in alarm at the previous sample
        t_last = np.full(w, -np.inf)  # time of the channel's latest alarm
        z = np.empty((_ROWS, w))
        for k0 in range(0, m, _ROWS):
            rows = min(_ROWS, m - k0)
            for b in range(g0, g1):  # z = (x - offset) / scale, 0 where missing or past the end
                x = runs[b]
                lane0 = (b - g0) * c
                stop = min(rows, ends[b] - k0)
                for r in range(rows):
                    if r < stop:
                        for j in range(c):
                            v = (x[start + k0 + r, j] - offset[j]) * inv_scale[j]
                            z[r, lane0 + j] = v if np.isfinite(v) else 0.0
                    else:
                        for j in range(c):
                            z[r, lane0 + j] = 0.0
            for r in range(rows):
                k = k0 + r
                # C_k = C_{k-1} + z_k ;  S_n = C_k - C_{k-n} ;  g_n = S_n² / (2 n)
                for lane in range(w):
                    csum[lane] = csum[lane] + z[r, lane]
                top = _window_max(csum, ring, p, inv2n, tops, False)  # NaN g_n left out
                for lane in range(w):  # s = max_n g_n exceeds h only if top does
                    if not top[lane] > hl[lane]:
                        continue
                    s = -np.inf  # NaN-propagating: a NaN g_n raises no alarm
                    for i in range(window):
                        sn = csum[lane] - ring[p + i, lane]
                        g = (sn * sn) * inv2n[i]
                        s = g if (g > s) | (g != g) else s
                    top[lane] = s
                p = (p - 1) % window
                for lane in range(w):
                    ring[p, lane] = csum[lane]
                    ring[p + window, lane] = csum[lane]
                for lane in range(w):
                    if not top[lane] > hl[lane]:
                        was[lane] = False
                        continue
                    b = g0 + lane // c
                    if not was[lane] and t[k] - t_last[lane] >= min_separation and k < ends[b]:
                        if found < cap:
                            out_run[found] = b
                            out_k[found] = k
                            out_j[found] = lane % c
                            out_stat[found] = top[lane]
                        found += 1
                    was[lane] = True
                    t_last[lane] = t[k]
                    if reset:
                        csum[lane] = 0.0
                        for i in range(2 * window):
                            ring[i, lane] = 0.0
    return found
