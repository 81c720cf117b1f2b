"""Compiled offline pass of the GLR (:meth:`fdi.detect.GlrDetector.run` with compiled kernels).

Apart from :mod:`fdi.detect._kernels` (the per-step kernels) so that a process which
never replays a GLR offline does not compile it: imported, and compiled or loaded
from numba's disk cache, on the first compiled :meth:`~fdi.detect.GlrDetector.run`.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["glr_run"]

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
