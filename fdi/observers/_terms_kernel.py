"""Compiled intake of one step's measurements for B rows (:class:`fdi.observers.DynamicsTerms`).

The same as :meth:`fdi.observers.DynamicsTerms.measure` before its RNEA call, per
row and joint, in place::

    q_k, v_k = the measured samples, each non-finite one held at step k-1's value
    measured = every sample of the row finite
    a_{k-1}  = (v_k - v_{k-1}) (1 / dt)

the numpy path's floating-point operations (one subtraction and one product per
element), so the terms equal the reference bit for bit (tested). Compiled with
numba on first use and cached on disk (next to this file, or in the user's cache
directory when the package folder is not writable, or in ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["measure_step"]

_F2 = "float64[:, ::1]"


@numba.njit(
    f"boolean({_F2}, {_F2}, {_F2}, {_F2}, {_F2}, {_F2}, boolean[::1], {_F2}, float64, boolean)",
    cache=True,
)
def measure_step(
    q_meas: np.ndarray,
    v_meas: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    q0: np.ndarray,
    v0: np.ndarray,
    measured: np.ndarray,
    acc: np.ndarray,
    inv_dt: float,
    first: bool,
) -> bool:
    """Fill ``q``, ``v``, ``measured`` and (after the first step) ``acc``; return all finite."""
    batch, nv = q.shape
    every = True
    for b in range(batch):
        row = True
        for j in range(nv):
            x, y = q_meas[b, j], v_meas[b, j]
            if math.isfinite(x):
                q[b, j] = x
            else:
                q[b, j] = q0[b, j]
                row = False
            if math.isfinite(y):
                v[b, j] = y
            else:
                v[b, j] = v0[b, j]
                row = False
            if not first:
                # a_{k-1} = (v_k - v_{k-1}) / dt
                acc[b, j] = (v[b, j] - v0[b, j]) * inv_dt
        measured[b] = row
        every = every and row
    return every


def _warm() -> None:
    """Call the kernel once at import (numba sets up its dispatch on the first call)."""
    z = np.zeros((1, 1))
    measure_step(z, z, z.copy(), z.copy(), z, z, np.ones(1, dtype=np.bool_), z.copy(), 1e3, False)


_warm()
