"""Compiled per-step glue of the diagnosis for B rows (:mod:`fdi.monitor.pipeline`).

The kinematic consistency residual and the samples kept for the next step, in one
call (``w`` the velocity weight)::

    c = (y_q[k] - y_q[k-1]) (1 / dt) - (w y_v[k] + (1 - w) y_v[k-1])    (c - y_v[k] when w = 1)
    y_q[k-1] <- y_q[k] ;  y_v[k-1] <- y_v[k]

the numpy path's floating-point operations in its order, so ``c`` equals the
reference bit for bit (tested). Compiled with numba on first use and cached on
disk (next to this file, or in the user's cache directory when the package folder
is not writable, or in ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["consistency_step"]

_F2 = "float64[:, ::1]"


@numba.njit(f"void({_F2}, {_F2}, {_F2}, {_F2}, {_F2}, float64, float64, boolean)", cache=True)
def consistency_step(
    c: np.ndarray,
    y_q: np.ndarray,
    y_v: np.ndarray,
    prev_q: np.ndarray,
    prev_v: np.ndarray,
    inv_dt: float,
    w: float,
    first: bool,
) -> None:
    """``c`` ``(B, nv)`` of step ``k`` (left as it is at the first step); keeps the samples."""
    batch, nv = c.shape
    w_prev = 1.0 - w
    for b in range(batch):
        for j in range(nv):
            if not first:
                x = (y_q[b, j] - prev_q[b, j]) * inv_dt
                if w == 1.0:
                    x -= y_v[b, j]
                else:
                    x -= w * y_v[b, j] + w_prev * prev_v[b, j]
                c[b, j] = x
            prev_q[b, j] = y_q[b, j]
            prev_v[b, j] = y_v[b, j]


def _warm() -> None:
    """Call the kernel once at import (numba sets up its dispatch on the first call)."""
    z = np.zeros((1, 1))
    consistency_step(z, z.copy(), z.copy(), z.copy(), z.copy(), 1e3, 0.5, False)


_warm()
