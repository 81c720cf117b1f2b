"""Compiled per-step updates of the shipped detectors for B rows (:mod:`fdi.detect`).

Each kernel takes the raw sample ``x (B, nv)``, normalises it as
:meth:`fdi.detect.BatchDetector.update` does, ``z = (x - offset) · (1 / scale)``
(into the detector's ``z`` buffer), and performs its detector's ``_step`` on
the detector's own state arrays, in place, element by element in the numpy
path's operation order: the statistics, the state and the alarms equal the
numpy reference bit for bit. Compiled with numba on first use and cached on
disk (next to this file, or in the user's cache directory when the package
folder is not writable, or in ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["chi2_step", "cusum_step", "glr_step", "threshold_step"]

# Signatures given, so that importing this module compiles (or loads from the cache) every
# kernel, before the first step: C-contiguous arrays, samples (B, nv), rings (W, B, nv).
_F1, _F2, _F3 = "float64[::1]", "float64[:, ::1]", "float64[:, :, ::1]"
_B2 = "boolean[:, ::1]"


@numba.njit(
    f"void({_F2}, {_F1}, {_F1}, {_F2}, float64, {_F1}, boolean, {_F2}, {_F2}, {_F2}, {_B2})",
    cache=True,
)
def cusum_step(
    x: np.ndarray,
    offset: np.ndarray,
    inv_scale: np.ndarray,
    z: np.ndarray,
    k: float,
    h: np.ndarray,
    reset: bool,
    upper: np.ndarray,
    lower: np.ndarray,
    stat: np.ndarray,
    alarms: np.ndarray,
) -> None:
    """Two-sided CUSUM (:class:`fdi.detect.CusumDetector`); fills the alarms ``(B, nv)``."""
    batch, nv = x.shape
    for b in range(batch):
        for j in range(nv):
            zj = (x[b, j] - offset[j]) * inv_scale[j]
            z[b, j] = zj
            sp, sm = upper[b, j], lower[b, j]
            if zj == zj:  # not NaN: a missing sample holds the sums
                # S+ = max(0, S+ + z - k) ; S- = max(0, S- - z - k)  (NaN propagates)
                sp = sp + (zj - k)
                sp = sp if (sp >= 0.0 or sp != sp) else 0.0
                sm = sm - (zj + k)
                sm = sm if (sm >= 0.0 or sm != sm) else 0.0
            # s = max(S+, S-)
            s = sp if (sp >= sm or sp != sp) else sm
            stat[b, j] = s
            hit = s > h[j]
            alarms[b, j] = hit
            if reset and hit:
                sp = sm = 0.0
            upper[b, j], lower[b, j] = sp, sm


@numba.njit(
    f"int64({_F2}, {_F1}, {_F1}, {_F2}, {_F1}, boolean, {_F2}, {_F3}, int64, {_F3}, {_F3}, "
    f"{_F1}, {_F2}, {_B2})",
    cache=True,
)
def glr_step(
    x: np.ndarray,
    offset: np.ndarray,
    inv_scale: np.ndarray,
    z: np.ndarray,
    h: np.ndarray,
    reset: bool,
    csum: np.ndarray,
    ring: np.ndarray,
    p: int,
    sums: np.ndarray,
    llr: np.ndarray,
    inv2n: np.ndarray,
    stat: np.ndarray,
    alarms: np.ndarray,
) -> int:
    """Windowed GLR (:class:`fdi.detect.GlrDetector`); fills ``alarms``, returns the ring position.

    ``ring (2L, B, nv)`` holds ``C_{k-1}, ..., C_{k-L}`` from ``p`` on, stored twice.
    """
    batch, nv = x.shape
    window = inv2n.shape[0]
    q = (p - 1) % window
    for b in range(batch):
        for j in range(nv):
            zj = (x[b, j] - offset[j]) * inv_scale[j]
            if not np.isfinite(zj):  # a missing sample counts as 0
                zj = 0.0
            z[b, j] = zj
            # C_k = C_{k-1} + z_k ;  S_n = C_k - C_{k-n} ;  g_n = S_n² / (2 n) ;  s = max_n g_n
            c = csum[b, j] + zj
            s = -np.inf
            for n in range(window):
                sn = c - ring[p + n, b, j]
                sums[n, b, j] = sn
                g = (sn * sn) * inv2n[n]
                llr[n, b, j] = g
                if g > s or g != g:
                    s = g
            stat[b, j] = s
            hit = s > h[j]
            alarms[b, j] = hit
            if reset and hit:
                c = 0.0
                for n in range(2 * window):
                    ring[n, b, j] = 0.0
            csum[b, j] = c
            ring[q, b, j] = c
            ring[q + window, b, j] = c
    return q


@numba.njit(
    f"void({_F2}, {_F1}, {_F1}, {_F2}, float64, {_F2}, {_F3}, int64, {_F2}, {_B2})", cache=True
)
def chi2_step(
    x: np.ndarray,
    offset: np.ndarray,
    inv_scale: np.ndarray,
    z: np.ndarray,
    h: float,
    csum: np.ndarray,
    ring: np.ndarray,
    pos: int,
    stat: np.ndarray,
    alarms: np.ndarray,
) -> None:
    """Windowed sum of the NIS (:class:`fdi.detect.Chi2Detector`); fills the alarms."""
    batch, nv = x.shape
    window = ring.shape[0]
    for b in range(batch):
        for j in range(nv):
            zj = (x[b, j] - offset[j]) * inv_scale[j]
            if zj != zj:  # a missing sample counts as 0
                zj = 0.0
            z[b, j] = zj
            if window == 1:
                s = zj
            else:
                # C_k = C_{k-1} + z_k ;  s = C_k - C_{k-W}
                c = csum[b, j] + zj
                csum[b, j] = c
                s = c - ring[pos, b, j]
                ring[pos, b, j] = c
            stat[b, j] = s
            alarms[b, j] = s > h


@numba.njit(
    f"void({_F2}, {_F1}, {_F1}, {_F2}, {_F1}, int64, {_F3}, int64, int64[:, ::1], {_F2}, {_B2})",
    cache=True,
)
def threshold_step(
    x: np.ndarray,
    offset: np.ndarray,
    inv_scale: np.ndarray,
    z: np.ndarray,
    h: np.ndarray,
    hold: int,
    ring: np.ndarray,
    pos: int,
    since: np.ndarray,
    stat: np.ndarray,
    alarms: np.ndarray,
) -> None:
    """``|z|`` over ``debounce`` samples (:class:`fdi.detect.ThresholdDetector`); fills the alarms.

    ``ring (n, B, nv)`` holds the last ``n = debounce`` values of ``|z|``; ``pos`` is
    where this sample goes (the caller advances it).
    """
    batch, nv = x.shape
    n = ring.shape[0]
    for b in range(batch):
        for j in range(nv):
            zj = (x[b, j] - offset[j]) * inv_scale[j]
            z[b, j] = zj
            a = abs(zj)
            if n == 1:
                s = a
            else:
                ring[pos, b, j] = a
                # s = min over the last n samples of |z| (NaN propagates)
                s = ring[0, b, j]
                for i in range(1, n):
                    r = ring[i, b, j]
                    if r < s or r != r:
                        s = r
            stat[b, j] = s
            raw = s > h[j]
            if hold == 0:
                alarms[b, j] = raw
            else:
                since[b, j] = 0 if raw else since[b, j] + 1
                alarms[b, j] = since[b, j] <= hold


def _warm() -> None:
    """Call each kernel once on one sample, at import.

    numba's first call of a kernel with an argument type sets up its dispatch
    (milliseconds in a large process): paid here, not by the first step.
    """
    x, one, z, stat = np.zeros((1, 1)), np.ones(1), np.zeros((1, 1)), np.zeros((1, 1))
    a, b = np.zeros((1, 1)), np.zeros((1, 1))
    ring, ring2 = np.zeros((1, 1, 1)), np.zeros((2, 1, 1))
    alarms = np.zeros((1, 1), dtype=np.bool_)
    cusum_step(x, one, one, z, 0.5, one, True, a, b, stat, alarms)
    glr_step(x, one, one, z, one, True, a, ring2, 0, ring, np.zeros((1, 1, 1)), one, stat, alarms)
    chi2_step(x, one, one, z, 1.0, a, ring, 0, stat, alarms)
    threshold_step(x, one, one, z, one, 0, ring, 0, np.zeros((1, 1), dtype=np.int64), stat, alarms)


_warm()
