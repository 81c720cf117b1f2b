"""Precomputed control surface of a rule base, for the 1 kHz loop.

The exact inference (:mod:`fdi.control._compiled`) costs a few µs per input
pair, too slow for hundreds of joints per millisecond. The surface evaluates it
once, at load time, on a regular grid of ``(E, EC)`` and interpolates in the
loop. Two choices keep the interpolation accurate:

- **Criss-cross triangles, aligned with the kinks.** Max-min inference has
  kinks along the lines where two memberships are equal. For evenly spaced
  triangular sets these are the lines ``E = const`` and ``EC = const`` through
  the set peaks and crossings, and the diagonals ``±(E - E_i)/ΔE =
  ±(EC - EC_j)/ΔEC`` in units of the set spacings ``ΔE, ΔEC``. The grid step
  of each axis is its set spacing divided by the same even ``m``, and every
  grid cell is split by both diagonals into four triangles (its centre is a
  grid node too), so every kink lies on a triangle edge and the
  piecewise-linear interpolant is second-order accurate everywhere. Bilinear
  interpolation on the same grid cannot follow the diagonal kinks and is only
  first-order accurate near them.
- **Interpolating area and moment, not their ratio.** The centroid
  ``M / A`` varies steeply where a weakly firing rule adds a small area; the
  area ``A = ∫mu`` and moment ``M = ∫y mu`` are piecewise polynomials of low
  degree in the inputs and interpolate well; the loop divides the interpolated
  ``M`` by the interpolated ``A``.

For the shipped rule bases and the default ``m = 32``, the maximum deviation
from the exact inference is below 1.5e-4 of the output range (measured in the
tests on random points and cell centres of a finer grid).

Inside a cell with lower-left corner ``(i, j)`` and offsets ``(u, w)`` from its
centre (in grid steps, ``|u|, |w| <= 1/2``), the triangle is the one facing the
larger of ``|u|, |w|``; with ``r`` that offset, ``o`` the other, and corner
values ``V1, V2`` of the triangle's edge on the cell boundary (ordered by the
other axis), ``V(u, w) = (1 - 2|r|) Vc + (|r| - o) V1 + (|r| + o) V2``.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import NDArray

from fdi.control._compiled import compile_rules
from fdi.control.rulebase import FuzzyVariable, RuleBase

__all__ = ["DEFAULT_CELLS_PER_SPACING", "ControlSurface", "control_surface"]

#: Default grid cells per set spacing along each input axis (even).
DEFAULT_CELLS_PER_SPACING = 32


def _spacing(var: FuzzyVariable) -> float:
    """Smallest distance between distinct break points of an input's sets inside its universe."""
    lo, hi = var.universe
    pts = {lo, hi}
    for f in var.functions:
        pts.update(p for p in f.trapezoid if lo <= p <= hi)
    gaps = np.diff(np.array(sorted(pts)))
    return float(gaps[gaps > 1e-12 * (hi - lo)].min())


class ControlSurface:
    """Area and moment of the three gain outputs on a kink-aligned triangulated grid.

    Args:
        rule_base: The rule base.
        cells_per_spacing: Grid cells per set spacing along each axis (even, >= 2).

    Calling the surface with scaled inputs ``(E, EC)`` of a common shape returns
    the normalised increments ``(dKp, dKi, dKd)``, shape ``E.shape + (3,)``.
    Inputs are clipped to the universes.
    """

    def __init__(self, rule_base: RuleBase, cells_per_spacing: int = DEFAULT_CELLS_PER_SPACING):
        m = int(cells_per_spacing)
        if m < 2 or m % 2:
            raise ValueError(f"cells_per_spacing must be even and >= 2, got {cells_per_spacing}")
        rules = compile_rules(rule_base)
        (e_lo, e_hi), (c_lo, c_hi) = rule_base.e.universe, rule_base.ec.universe
        ne = int(round((e_hi - e_lo) / _spacing(rule_base.e) * m)) + 1
        nc = int(round((c_hi - c_lo) / _spacing(rule_base.ec) * m)) + 1
        ge, gc = np.linspace(e_lo, e_hi, ne), np.linspace(c_lo, c_hi, nc)
        ee, cc = np.meshgrid(ge, gc, indexing="ij")
        v = rules.moments(ee.reshape(-1), cc.reshape(-1)).reshape(ne, nc, 6)
        # Where no rule fires the exact output is 0: a tiny area with zero moment gives that.
        empty = v[..., :3] <= 0
        v[..., :3][empty] = 1e-12
        v[..., 3:][empty] = 0.0
        v00, v10, v01, v11 = v[:-1, :-1], v[1:, :-1], v[:-1, 1:], v[1:, 1:]
        # Affine pieces V = c0 + fx cx + fy cy of the two triangles of every cell, for
        # a cell split along its main diagonal (t = 0: fx >= fy, t = 1: fx < fy) and
        # along its anti-diagonal (t = 0: fx + fy <= 1, t = 1: fx + fy > 1).
        main = np.stack(
            [np.stack([v00, v10 - v00, v11 - v10], -2), np.stack([v00, v11 - v01, v01 - v00], -2)],
            axis=2,
        )
        anti = np.stack(
            [
                np.stack([v00, v10 - v00, v01 - v00], -2),
                np.stack([v10 + v01 - v11, v11 - v01, v11 - v10], -2),
            ],
            axis=2,
        )
        # Kinks run along the main diagonal in the lower-left and upper-right quarters
        # of each set-spacing square, along the anti-diagonal in the other two.
        half = m // 2
        qi = (np.arange(ne - 1) // half)[:, None]
        qj = (np.arange(nc - 1) // half)[None, :]
        self.anti = ((qi + qj) % 2).astype(bool)  # (ne - 1, nc - 1)
        coef = np.where(self.anti[:, :, None, None, None], anti, main)  # (ne-1, nc-1, 2, 3, 6)
        # float32 halves the table; its rounding (1e-7 relative) is far below the
        # interpolation error.
        self.table = np.ascontiguousarray(coef.reshape(-1, 18), dtype=np.float32)
        self.table.setflags(write=False)
        self._anti_flat = self.anti.reshape(-1).copy()
        self.rule_base = rule_base
        self.cells_per_spacing = m
        self.shape = (ne, nc)
        #: Grid coordinates of the scaled inputs: ``g = (E, EC) * grid_scale + grid_offset``.
        self.grid_scale = np.array([(ne - 1) / (e_hi - e_lo), (nc - 1) / (c_hi - c_lo)])
        self.grid_offset = -np.array([e_lo, c_lo]) * self.grid_scale
        self._top = np.array([[ne - 1.0], [nc - 1.0]])
        self._last = np.array([[ne - 2], [nc - 2]], dtype=np.intp)

    @property
    def nbytes(self) -> int:
        """Memory held by the coefficient table, bytes."""
        return int(self.table.nbytes)

    def __call__(self, e: NDArray[np.float64], ec: NDArray[np.float64]) -> NDArray[np.float64]:
        """Normalised increments ``(..., 3)`` at scaled inputs ``e, ec`` (clipped here)."""
        e_a, ec_a = np.broadcast_arrays(np.asarray(e, dtype=float), np.asarray(ec, dtype=float))
        g = np.stack([e_a.reshape(-1), ec_a.reshape(-1)])
        g *= self.grid_scale[:, None]
        g += self.grid_offset[:, None]
        return np.moveaxis(self.lookup(g), 0, -1).reshape(e_a.shape + (3,))

    def lookup(self, g: NDArray[np.float64]) -> NDArray[np.float64]:
        """Increments at grid coordinates, the loop's entry point.

        Args:
            g: Grid coordinates ``(2, M)`` of ``(E, EC)`` (see :attr:`grid_scale`);
                clipped to the grid in place.

        Returns:
            ``(3, M)``: rows ``dKp, dKi, dKd`` in output-universe units.
        """
        np.maximum(g, 0.0, out=g)
        np.minimum(g, self._top, out=g)
        ij = g.astype(np.intp)
        np.minimum(ij, self._last, out=ij)
        f = g - ij
        fx, fy = f[0], f[1]
        cell = ij[0] * (self.shape[1] - 1)
        cell += ij[1]
        # Triangle t of the cell: which side of its split diagonal the point is on.
        t = np.where(self._anti_flat.take(cell), fx + fy > 1.0, fx < fy)
        cell *= 2
        cell += t
        c = self.table.take(cell, axis=0).T  # (18, M)
        # A, M = c0 + fx cx + fy cy for (A_kp, A_ki, A_kd, M_kp, M_ki, M_kd)
        am = fx * c[6:12]
        am += c[0:6]
        am += fy * c[12:18]
        return am[3:] / am[:3]


@functools.lru_cache(maxsize=16)
def control_surface(
    rule_base: RuleBase, cells_per_spacing: int = DEFAULT_CELLS_PER_SPACING
) -> ControlSurface:
    """The control surface of a rule base (cached per rule base and resolution)."""
    return ControlSurface(rule_base, cells_per_spacing)
