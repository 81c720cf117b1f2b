"""What the isolator reads back: a ring buffer of the last steps, and lost samples bridged."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ISOLATION_HISTORY", "History", "bridge_lost"]

#: Healthy history before a detection that the isolator compares against, s.
ISOLATION_HISTORY = 0.2


class History:
    """The last ``size`` steps of what the isolator reads, per row: a ring buffer.

    Holds the measured ``q``, ``v``, the commanded torque, the momentum residual
    (each ``(B, nv)`` per step) and the NIS ``(B,)``; step ``k`` is in slot ``k mod size``.
    """

    def __init__(self, size: int, batch: int, nv: int) -> None:
        self.size = size
        self._arrays = [np.zeros((size, batch, nv)) for _ in range(4)] + [np.zeros((size, batch))]

    def write(self, k: int, *values: np.ndarray) -> None:
        """Record step ``k``'s ``q``, ``v``, ``tau``, ``residual`` and ``nis``."""
        j = k % self.size
        for a, x in zip(self._arrays, values, strict=True):
            a[j] = x

    def bridge(
        self, k0: int, k1: int, q0: np.ndarray, v0: np.ndarray, q1: np.ndarray, v1: np.ndarray
    ) -> None:
        """Steps ``k0 < k < k1`` (those still held): ``q``, ``v`` linear between ``k0`` and ``k1``.

        ``q0``, ``v0`` and ``q1``, ``v1`` are the samples ``(B, nv)`` of steps ``k0`` and
        ``k1``; the interpolation is :func:`bridge_lost`'s (and ``numpy.interp``'s),
        ``x = slope (k - k0) + x0`` with ``slope = (x1 - x0) / (k1 - k0)``.
        """
        span = float(k1 - k0)
        for a, x0, x1 in ((self._arrays[0], q0, q1), (self._arrays[1], v0, v1)):
            slope = (x1 - x0) / span
            for k in range(max(k0 + 1, k1 - self.size + 1), k1):
                a[k % self.size] = slope * float(k - k0) + x0

    def read(self, start: int, stop: int, row: int) -> list[np.ndarray]:
        """Steps ``start <= k < stop`` of ``row``: ``q``, ``v``, ``tau``, ``residual``, ``nis``."""
        if not 0 < stop - start <= self.size:
            raise ValueError(f"the history holds {self.size} steps, not {start}..{stop}")
        slots = np.arange(start, stop) % self.size
        return [a[slots, row] for a in self._arrays]


def bridge_lost(x: np.ndarray) -> np.ndarray:
    """``x (n, nv)``, each non-finite value interpolated linearly from the finite ones.

    Held at the ends; a column without any finite value is left as it is.
    """
    out = np.array(x, dtype=float)
    if math.isfinite(np.add.reduce(out, axis=None)):  # every value finite: nothing lost
        return out
    k = np.arange(len(out))
    for j in range(out.shape[1]):
        ok = np.isfinite(out[:, j])
        if ok.any() and not ok.all():
            out[~ok, j] = np.interp(k[~ok], k[ok], out[ok, j])
    return out
