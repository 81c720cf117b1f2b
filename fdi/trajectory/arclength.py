"""Arc-length parameterisation of a smooth parametric curve (the seed's eq. 12).

``s(u) = integral_0^u |p'(v)| dv`` is tabulated on a dense grid of cells with
Gauss-Legendre quadrature in each cell, and inverted by interpolating the table
and refining with Newton's method, ``u <- u - (s(u) - s*) / |p'(u)|``, where each
``s(u)`` is the table value at the cell start plus a Gauss-Legendre integral over
the rest of the cell: both directions are accurate to about machine precision
for a curve whose speed is smooth and bounded away from 0.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ArcLengthTable"]

FloatArray = NDArray[np.float64]

_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(10)


class ArcLengthTable:
    """Cumulative arc length of a curve ``p(u)``, ``u`` in ``[0, u_max]``, and its inverse.

    Args:
        speed: ``|p'(u)|`` in m per unit of ``u``, vectorised over any array shape;
            must be positive on ``[0, u_max]``.
        u_max: End of the parameter range.
        cells: Number of table cells (each integrated with 10-point Gauss-Legendre).
        newton_steps: Newton refinements in :meth:`parameter`.
    """

    def __init__(
        self,
        speed: Callable[[FloatArray], FloatArray],
        u_max: float,
        *,
        cells: int = 512,
        newton_steps: int = 3,
    ) -> None:
        if not u_max > 0.0:
            raise ValueError(f"ArcLengthTable: u_max must be positive, got {u_max}")
        self._speed = speed
        self._u_max = float(u_max)
        self._h = self._u_max / cells
        self._grid = np.linspace(0.0, self._u_max, cells + 1)
        # s_k = s_{k-1} + integral over cell k (Gauss-Legendre)
        self._table = np.concatenate([[0.0], np.cumsum(self._cell_integral(self._grid[:-1]))])
        self._newton_steps = newton_steps

    def _cell_integral(
        self, start: FloatArray, width: FloatArray | float | None = None
    ) -> FloatArray:
        """``integral_start^{start + width} |p'(u)| du`` (width defaults to the cell size)."""
        w = self._h if width is None else np.asarray(width)
        nodes = np.asarray(start)[..., None] + (np.asarray(w)[..., None] / 2.0) * (_NODES + 1.0)
        return (np.asarray(w) / 2.0) * (self._speed(nodes) @ _WEIGHTS)

    @property
    def length(self) -> float:
        """Total arc length ``s(u_max)``, m."""
        return float(self._table[-1])

    @property
    def u_max(self) -> float:
        """End of the parameter range."""
        return self._u_max

    def arc_length(self, u: ArrayLike) -> FloatArray:
        """``s(u)`` for ``u`` in ``[0, u_max]`` (clipped), m."""
        uu: FloatArray = np.clip(np.asarray(u, dtype=float), 0.0, self._u_max)
        k = np.minimum((uu / self._h).astype(int), len(self._table) - 2)
        start = self._grid[k]
        return self._table[k] + self._cell_integral(start, uu - start)

    def parameter(self, s: ArrayLike) -> FloatArray:
        """The inverse ``u(s)`` for ``s`` in ``[0, length]`` (clipped)."""
        ss: FloatArray = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        # linear interpolation of the table, then Newton on s(u) - s = 0
        u: FloatArray = np.interp(ss, self._table, self._grid)
        for _ in range(self._newton_steps):
            u = np.clip(u - (self.arc_length(u) - ss) / self._speed(u), 0.0, self._u_max)
        return u
