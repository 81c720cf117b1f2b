"""Compiled step of the momentum observer for B rows (:mod:`fdi.observers.momentum`).

The ``step`` form, per row and joint, in place on the observer's residual::

    r_k = r_{k-1} + K dt (raw_k - r_{k-1})

the numpy path's floating-point operations in its order: the residual equals the
reference bit for bit (tested). Compiled with numba on first use and cached on
disk (next to this file, or in the user's cache directory when the package folder
is not writable, or in ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["momentum_step"]

_F1, _F2 = "float64[::1]", "float64[:, ::1]"


@numba.njit(f"void({_F2}, {_F2}, {_F1})", cache=True)
def momentum_step(r: np.ndarray, raw: np.ndarray, kdt: np.ndarray) -> None:
    """``r = r + K dt (raw - r)`` ``(B, nv)`` in place; ``kdt`` ``(nv,)``."""
    batch, nv = r.shape
    for b in range(batch):
        for j in range(nv):
            r[b, j] += kdt[j] * (raw[b, j] - r[b, j])


def _warm() -> None:
    """Call the kernel once at import (numba sets up its dispatch on the first call)."""
    momentum_step(np.zeros((1, 1)), np.zeros((1, 1)), np.ones(1))


_warm()
