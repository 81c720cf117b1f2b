"""Compiled observer filter of :func:`fdi.isolate.signatures.observer_filter`.

Per column ``j`` of a series ``x`` ``(n, m)``, from ``y_0 = 0``::

    y_k = z + 0 x_k ,   z <- K dt x_k - (K dt - 1) y_k

(``y_k = y_{k-1} + K dt (x_{k-1} - y_{k-1})`` in ``scipy.signal.lfilter``'s transposed
direct form): the numpy path's floating-point operations in its order, so the output
equals it bit for bit (tested), a non-finite sample included. Compiled with numba on
first use and cached on disk (next to this file, or in the user's cache directory when
the package folder is not writable, or in ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["filter_columns"]


@numba.njit("void(float64[:, ::1], float64, float64[:, ::1])", cache=True)
def filter_columns(x: np.ndarray, kdt: float, y: np.ndarray) -> None:
    """``y`` ``(n, m)`` <- the observer filter of ``x`` ``(n, m)`` along its first axis."""
    n, m = x.shape
    a1 = kdt - 1.0
    for j in range(m):
        z = 0.0
        for k in range(n):
            y[k, j] = z + 0.0 * x[k, j]
            z = kdt * x[k, j] - a1 * y[k, j]


# numba sets up a kernel's dispatch on its first call: pay it at import, not in a step
filter_columns(np.zeros((1, 1)), 0.5, np.empty((1, 1)))
