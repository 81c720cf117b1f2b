"""Precomputed control surface of a rule base, for the 1 kHz loop.

The exact inference (:mod:`fdi.control._compiled`) costs a few µs per input
pair, too slow for hundreds of joints per millisecond. The surface evaluates it
once, at load time, on a regular grid of ``(E, EC)`` and interpolates in the
loop. Two choices keep the interpolation accurate:

- **Triangles aligned with the kinks.** Max-min inference has kinks along the
  lines where two memberships are equal. For evenly spaced triangular sets
  these are the lines ``E = const`` and ``EC = const`` through the set peaks
  and crossings, and the diagonals ``±(E - E_i)/ΔE = ±(EC - EC_j)/ΔEC``
  through the peaks, in units of the set spacings ``ΔE, ΔEC``. The grid step
  of each axis is its set spacing divided by the same even ``m``, and the
  cells are split into two triangles along alternating diagonals (cell
  ``(i, j)`` along its main diagonal when ``i + j`` is even, its anti-diagonal
  when odd: a union-jack pattern), so every kink lies on a triangle edge and
  the piecewise-linear interpolant is second-order accurate everywhere.
  Bilinear interpolation cannot follow the diagonal kinks: on a 481 × 481 grid
  it still deviates by 2e-3 of the output range.
- **Interpolating area and moment, not their ratio.** The centroid
  ``M / A`` varies steeply where a weakly firing rule adds a small area; the
  area ``A = ∫mu`` and moment ``M = ∫y mu`` are piecewise polynomials of low
  degree in the inputs and interpolate well; the loop divides the interpolated
  ``M`` by the interpolated ``A``. Inside a triangle this ratio is a weighted
  mediant of the node centroids, so it never leaves the output universe.

For the shipped rule bases and the default ``m = 32`` (193 × 193 nodes for
``liu7x7``, 193 × 257 for ``seed7x9``), the largest deviation from the exact
inference is 1.5e-4 and 2.3e-4 of the output range (measured in the tests on
random points and on a grid offset from the nodes); interpolating the centroid
itself on the same grid would give 1.9e-3 and 2.9e-3.

In the loop each cell is read in mirrored coordinates: with ``h = g/2`` (``g``
the grid coordinate), ``r = rint(h)`` and ``d = h - r``, the cell is
``floor(g) = 2r - [d < 0]`` and ``phi = |d|`` in ``[0, 1/2]``, which maps every
cell onto one whose split runs from ``phi = (0, 0)`` to ``(1/2, 1/2)``. The
triangle is ``t = [phi_x < phi_y]`` and the value ``c0 + phi_x cx + phi_y cy``
with ``(c0, cx, cy)`` stored per triangle.

:meth:`ControlSurface.lookup` does this on numpy arrays of points;
:meth:`ControlSurface.point` does the same operations on Python floats for one
point (for the small-batch loop, where a numpy call costs more than the
arithmetic) and gives the same bits.
"""

from __future__ import annotations

import functools
import math
import struct
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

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
        # Union-jack triangulation: cell (i, j) is split along its main diagonal when
        # i + j is even and along its anti-diagonal when odd. Every kink line of the
        # inference (through the set peaks, slope +-1 in set-spacing units) then runs
        # along triangle edges, because m is even. In the loop each cell is read in
        # mirrored coordinates phi = (distance of the grid coordinate to the nearest
        # even integer) / 2, in [0, 1/2], which turns every split into the main one.
        ii = np.arange(ne - 1)[:, None]
        jj = np.arange(nc - 1)[None, :]
        px, py = ii % 2, jj % 2
        v00 = v[ii + px, jj + py]  # corner at phi = (0, 0)
        v10 = v[ii + 1 - px, jj + py]  # phi = (1/2, 0)
        v01 = v[ii + px, jj + 1 - py]  # phi = (0, 1/2)
        v11 = v[ii + 1 - px, jj + 1 - py]  # phi = (1/2, 1/2)
        # V = c0 + phi_x cx + phi_y cy on triangle t = 0 (phi_x >= phi_y) and t = 1.
        tri0 = np.stack([v00, 2 * (v10 - v00), 2 * (v11 - v10)], axis=-2)
        tri1 = np.stack([v00, 2 * (v11 - v01), 2 * (v01 - v00)], axis=-2)
        coef = np.stack([tri0, tri1], axis=2)  # (ne - 1, nc - 1, 2, 3, 6)
        # float32 halves the table; its rounding (1e-7 relative) is far below the
        # interpolation error. Adding 0 turns any -0.0 into +0.0, so that c0 + ... sums
        # identically whether or not they start from an explicit zero.
        self.table = np.ascontiguousarray(coef.reshape(-1, 18), dtype=np.float32)
        self.table += np.float32(0.0)
        self.table.setflags(write=False)
        self.rule_base = rule_base
        self.cells_per_spacing = m
        self.shape = (ne, nc)
        #: Half grid coordinates of the scaled inputs (the loop works on them):
        #: ``h = (E, EC) * half_scale + half_offset``, in units of two grid steps.
        self.half_scale = np.array([(ne - 1) / (e_hi - e_lo), (nc - 1) / (c_hi - c_lo)]) / 2
        self.half_offset = -np.array([e_lo, c_lo]) * self.half_scale
        # Upper clip a hair below the last node, so that the cell stays valid.
        self._top = np.array([[(ne - 1) / 2], [(nc - 1) / 2]]) * (1.0 - 1e-13)
        # With r = rint(h) and f = floor(h), the cell is 2 r - [h < r] = r + f and the
        # table row 2 ((nc - 1) cell_x + cell_y) + t is a dot product with (r, f, t).
        self._row = np.array([2.0 * (nc - 1), 2.0, 2.0 * (nc - 1), 2.0, 1.0])
        self._point = _point_reader(self.table, nc - 1, self._top)

    def __getstate__(self) -> dict[str, object]:
        state = self.__dict__.copy()
        del state["_point"]
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self.table.setflags(write=False)
        self._point = _point_reader(self.table, self.shape[1] - 1, self._top)

    @property
    def nbytes(self) -> int:
        """Memory held by the coefficient table, bytes."""
        return int(self.table.nbytes)

    def __call__(self, e: ArrayLike, ec: ArrayLike) -> NDArray[np.float64]:
        """Normalised increments ``(..., 3)`` at scaled inputs ``e, ec`` (clipped here)."""
        e_a, ec_a = np.broadcast_arrays(np.asarray(e, dtype=float), np.asarray(ec, dtype=float))
        h = np.stack([e_a.reshape(-1), ec_a.reshape(-1)])
        h *= self.half_scale[:, None]
        h += self.half_offset[:, None]
        return np.moveaxis(self.lookup(h), 0, -1).reshape(e_a.shape + (3,))

    def workspace(self, m: int) -> _Work:
        """Scratch buffers for :meth:`lookup` on ``m`` points."""
        return _Work(m)

    def lookup(self, h: NDArray[np.float64], work: _Work | None = None) -> NDArray[np.float64]:
        """Increments at half grid coordinates, the loop's entry point.

        Args:
            h: Half grid coordinates ``(2, M)`` of ``(E, EC)`` (see
                :attr:`half_scale`); clipped to the grid in place.
            work: Scratch buffers from :meth:`workspace` (allocated if omitted).

        Returns:
            ``(3, M)``: rows ``dKp, dKi, dKd`` in output-universe units (a view of
            ``work``, overwritten by the next call with the same buffers). NaN
            inputs give NaN.
        """
        w = self.workspace(h.shape[1]) if work is None else work
        top = w.top
        if top is None:
            top = w.top = np.ascontiguousarray(np.broadcast_to(self._top, h.shape))
        _max(h, w.zero, out=h)
        _min(h, top, out=h)
        # Nearest even grid node 2 r and offset d = h - r in [-1/2, 1/2]: the cell is
        # floor(2 h) = 2 r - [d < 0] = r + floor(h), the mirrored coordinates phi = |d|
        # and the triangle t = [phi_x < phi_y] = ceil(phi_y - phi_x).
        r = _rint(h, w.r)
        _floor(h, w.f)
        phi = _abs(_sub(h, r, w.d), w.phi)
        _ceil(_sub(phi[1], phi[0], w.t), w.t)
        _copyto(w.row, _dot(self._row, w.idx, w.rowf), casting="unsafe")
        # Coefficients (M, 18) gathered, then laid out (18, M) for the arithmetic (numpy
        # is fastest on operands of one shape: phi is repeated for the six rows too).
        c = w.coef
        _copyto(c, self.table.take(w.row, axis=0, out=w.gather, mode="clip").T)
        _copyto(w.weights, phi[:, None, :])
        # A, M = c0 + phi_x cx + phi_y cy for (A_kp, A_ki, A_kd, M_kp, M_ki, M_kd)
        p = _mul(c[6:18], w.weights12, w.p)
        am = _add(c[0:6], p[0:6], w.am)
        _add(am, p[6:12], am)
        return _div(am[3:], am[:3], w.out)

    def point(self, hx: float, hy: float) -> tuple[float, float, float]:
        """:meth:`lookup` of one point on Python floats: the same operations, bit for bit.

        Args:
            hx: Half grid coordinate of ``E`` (not yet clipped).
            hy: Half grid coordinate of ``EC``.

        Returns:
            ``(dKp, dKi, dKd)`` in output-universe units (NaN for a NaN input).
        """
        return self._point(hx, hy)

    def point_reader(self) -> Callable[[float, float], tuple[float, float, float]]:
        """:meth:`point` as a plain function (for loops that call it at every step)."""
        return self._point


def _point_reader(
    table: NDArray[np.float32], nc1: int, top: NDArray[np.float64]
) -> Callable[[float, float], tuple[float, float, float]]:
    """The lookup of :meth:`ControlSurface.point`, its constants bound as closure variables."""
    unpack = struct.Struct("=18f").unpack_from  # one table row as 18 Python floats
    rows = table.data.cast("B")
    top_x, top_y = float(top[0, 0]), float(top[1, 0])
    nan3 = (math.nan, math.nan, math.nan)
    floor = math.floor

    def point(hx: float, hy: float) -> tuple[float, float, float]:
        # h = clip(h, 0, top), as np.maximum and np.minimum (NaN stays NaN)
        if hx < 0.0:
            hx = 0.0
        elif hx > top_x:
            hx = top_x
        if hy < 0.0:
            hy = 0.0
        elif hy > top_y:
            hy = top_y
        if hx != hx or hy != hy:
            return nan3
        # r = rint(h) (halves to even), d = h - r, cell = 2 r - [d < 0], phi = |d|; from
        # f = floor(h) and a = h - f (exact): r = f + 1 iff a > 1/2 or a = 1/2 with f odd,
        # and then phi = 1 - a (exact) and cell = 2 f + 1.
        fx = floor(hx)
        ax = hx - fx
        if ax > 0.5 or (ax == 0.5 and fx & 1):
            px = 1.0 - ax
            cx = 2 * fx + 1
        else:
            px = ax
            cx = 2 * fx
        fy = floor(hy)
        ay = hy - fy
        if ay > 0.5 or (ay == 0.5 and fy & 1):
            py = 1.0 - ay
            cy = 2 * fy + 1
        else:
            py = ay
            cy = 2 * fy
        # row = 2 ((nc - 1) cell_x + cell_y) + [phi_x < phi_y]
        row = 2 * (nc1 * cx + cy) + (px < py)
        a0, a1, a2, m0, m1, m2, xa0, xa1, xa2, xm0, xm1, xm2, ya0, ya1, ya2, ym0, ym1, ym2 = unpack(
            rows, 72 * row
        )
        # A, M = c0 + phi_x cx + phi_y cy ; out = M / A
        return (
            (m0 + px * xm0 + py * ym0) / (a0 + px * xa0 + py * ya0),
            (m1 + px * xm1 + py * ym1) / (a1 + px * xa1 + py * ya1),
            (m2 + px * xm2 + py * ym2) / (a2 + px * xa2 + py * ya2),
        )

    return point


class _Work:
    """Preallocated buffers of :meth:`ControlSurface.lookup` for ``m`` points."""

    def __init__(self, m: int) -> None:
        self.idx = np.empty((5, m))  # r_x, r_y, f_x, f_y, t
        self.r = self.idx[0:2]
        self.f = self.idx[2:4]
        self.t = self.idx[4]
        # Clip bounds per point (numpy is fastest when no operand broadcasts, scalars neither).
        self.zero = np.zeros((2, m))
        self.top: NDArray[np.float64] | None = None  # set on first use
        self.d = np.empty((2, m))
        self.phi = np.empty((2, m))
        self.rowf = np.empty(m)
        self.row = np.empty(m, dtype=np.intp)
        self.gather = np.empty((m, 18), dtype=np.float32)
        self.coef = np.empty((18, m))
        self.weights = np.empty((2, 6, m))  # phi_x six times, phi_y six times
        self.weights12 = self.weights.reshape(12, m)
        self.p = np.empty((12, m))
        self.am = np.empty((6, m))
        self.out = np.empty((3, m))


_add, _sub, _mul, _div, _abs = np.add, np.subtract, np.multiply, np.divide, np.abs
_min, _max, _rint, _floor, _ceil = np.minimum, np.maximum, np.rint, np.floor, np.ceil
_dot, _copyto = np.dot, np.copyto


@functools.lru_cache(maxsize=16)
def control_surface(
    rule_base: RuleBase, cells_per_spacing: int = DEFAULT_CELLS_PER_SPACING
) -> ControlSurface:
    """The control surface of a rule base (cached per rule base and resolution)."""
    return ControlSurface(rule_base, cells_per_spacing)
