"""Compiled offline pass of the GLR (:meth:`fdi.detect.GlrDetector.run` with compiled kernels).

Apart from :mod:`fdi.detect._kernels` (the per-step kernels) so that a process which
never replays a GLR offline does not compile it: imported, and compiled or loaded
from numba's disk cache, on the first compiled :meth:`~fdi.detect.GlrDetector.run`.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["glr_onsets", "glr_run"]

_F1, _F2, _B2 = "float64[::1]", "float64[:, ::1]", "boolean[:, ::1]"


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
    independent channels with thresholds ``h (K,)``, stepped through one column
    at a time. Each sample performs the arithmetic of :func:`fdi.detect._kernels.glr_step` (the
    maximum is exact in any order), so the statistic and the alarms equal the
    online update's bit for bit. ``csum (K,)`` and ``hist (L, K)`` (``C_{a-L},
    ..., C_{a-1}``, oldest first) are the state before the first sample and are
    overwritten with the state after the last one; ``last (L + 1, K)`` receives
    ``C_{b-L}, ..., C_b`` at the last sample ``b`` before its reset.
    """
    m, k_all = z.shape
    window = inv2n.shape[0]
    # buf[j:j + L] holds C_{k-L}, ..., C_{k-1} (oldest first) at sample j: lag n = L - i
    buf = np.empty(m + window)
    rev = inv2n[::-1].copy()
    big = np.finfo(np.float64).max
    for col in range(k_all):
        for i in range(window):
            buf[i] = hist[i, col]
        c = csum[col]
        # the window holds a non-finite C (an overflow) up to this sample: NaN-aware maximum
        odd_until = -1
        for i in range(window):
            if not abs(buf[i]) <= big:
                odd_until = i
        for j in range(m):
            # C_k = C_{k-1} + z_k ;  S_n = C_k - C_{k-n} ;  g_n = S_n² / (2 n) ;  s = max_n g_n
            c = c + z[j, col]
            s = -np.inf
            if abs(c) <= big and j > odd_until:
                for i in range(window):
                    sn = c - buf[j + i]
                    g = (sn * sn) * rev[i]
                    s = g if g > s else s
            else:  # as glr_step: a NaN propagates
                for i in range(window):
                    sn = c - buf[j + i]
                    g = (sn * sn) * rev[i]
                    if g > s or g != g:
                        s = g
            buf[j + window] = c
            if not abs(c) <= big:
                odd_until = j + window
            stat[j, col] = s
            hit = s > h[col]
            alarms[j, col] = hit
            if j == m - 1:
                for i in range(window + 1):
                    last[i, col] = buf[j + i]
            if reset and hit:
                c = 0.0
                for i in range(j + 1, j + window + 1):
                    buf[i] = 0.0
                odd_until = -1
        csum[col] = c
        for i in range(window):
            hist[i, col] = buf[m + i]


_RUNS = numba.types.ListType(numba.types.float64[:, ::1])
_I1 = "int64[::1]"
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
                    tops[0, lane] = -np.inf
                for i in range(window):  # the largest g_n that is not NaN, in tops[L % 2]
                    c2n = inv2n[i]
                    row, src, dst = ring[p + i], tops[i % 2], tops[(i + 1) % 2]
                    for lane in range(w):  # src to dst: a store a plain maximum, not masked
                        sn = csum[lane] - row[lane]
                        g = (sn * sn) * c2n
                        cur = src[lane]
                        dst[lane] = g if g > cur else cur
                top = tops[window % 2]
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
