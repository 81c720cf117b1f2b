"""Exact centroid of a Mamdani max-min aggregate, compiled to arrays.

For clipping levels ``alpha_k`` of the output sets ``mu_k`` (piecewise linear),
the aggregated membership is

    mu(y) = max_k min(alpha_k, mu_k(y))

and the centroid is ``y* = int y mu(y) dy / int mu(y) dy`` over the output universe.

At compile time the universe is cut into *cells* at every break point of the
sets and every crossing of two sets, so that inside a cell each set is one line
``l(y) = s y + t >= 0`` and no two sets cross. The integrals are then sums over
cells of closed forms, exact up to rounding, with no sampling of the universe:

- Two lines per cell at most (the usual case: neighbouring sets overlap
  pairwise), upper line ``a`` and lower line ``b``:
  ``max(min(alpha_a, l_a), min(alpha_b, l_b)) = clamp(l_a, 0, alpha_a)
  + clamp(l_b - alpha_a, 0, max(alpha_b - alpha_a, 0))``, and
  ``int clamp(s y + t, 0, H) dy`` and ``int y clamp(...) dy`` are closed forms
  in the points where the line meets 0 and ``H``.
- More lines per cell: ``mu`` is linear between the cell ends and the points
  where a line meets a clipping level (``s y + t = alpha_i``); these points are
  sorted and each linear piece is integrated exactly:
  ``int_a^b mu = (b - a)(mu_a + mu_b)/2``,
  ``int_a^b y mu = (b - a)[mu_a (2a + b) + mu_b (a + 2b)]/6``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fdi.control.membership import MembershipBank, MembershipFunction

__all__ = ["CentroidKernel"]


def _cells(functions: tuple[MembershipFunction, ...], lo: float, hi: float) -> NDArray[np.float64]:
    """Cell edges: the universe ends, set break points and pairwise crossings, sorted."""
    bank = MembershipBank(functions)
    knots = {lo, hi}
    for f in functions:
        knots.update(p for p in f.trapezoid if lo < p < hi)
    ks = np.array(sorted(knots))
    cuts = set(ks.tolist())
    for y0, y1 in zip(ks[:-1], ks[1:], strict=True):
        v0, v1 = bank(np.array([y0, y1]))
        d0, d1 = v0[:, None] - v0[None, :], v1[:, None] - v1[None, :]
        for i, j in zip(*np.nonzero(np.triu(d0 * d1 < 0)), strict=True):
            frac = d0[i, j] / (d0[i, j] - d1[i, j])
            cuts.add(float(y0 + frac * (y1 - y0)))
    return np.array(sorted(cuts))


class CentroidKernel:
    """Exact max-min area, moment and centroid for one family of output sets.

    Args:
        functions: The output sets, in label order.
        universe: ``(low, high)`` of the output universe.

    The output sets must be continuous inside the universe (vertical edges only
    on its boundary); the rule-base loader checks this.
    """

    def __init__(
        self, functions: tuple[MembershipFunction, ...], universe: tuple[float, float]
    ) -> None:
        lo, hi = float(universe[0]), float(universe[1])
        edges = _cells(functions, lo, hi)
        y0, y1 = edges[:-1], edges[1:]
        bank = MembershipBank(functions)
        v0, v1, vm = bank(y0), bank(y1), bank((y0 + y1) / 2)  # (C, K)
        slope = (v1 - v0) / (y1 - y0)[:, None]
        icpt = v0 - slope * y0[:, None]
        active = (v0 > 0) | (v1 > 0)
        n_j = max(int(active.sum(axis=1).max()), 2)
        n_c = len(y0)
        # Active lines of each cell, highest first (padding: the zero line).
        idx = np.zeros((n_c, n_j), dtype=np.int64)
        s = np.zeros((n_c, n_j))
        t = np.zeros((n_c, n_j))
        for c in range(n_c):
            ks = np.nonzero(active[c])[0]
            ks = ks[np.argsort(-vm[c, ks], kind="stable")]
            idx[c, : len(ks)] = ks
            s[c, : len(ks)] = slope[c, ks]
            t[c, : len(ks)] = icpt[c, ks]
        self.n_sets = bank.n_sets
        self.universe = (lo, hi)
        self.n_cells = n_c
        self.lines_per_cell = n_j
        self._y0, self._y1 = y0, y1
        self._idx, self._s, self._t = idx, s, t

    def moments(
        self, alpha: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Area ``int mu dy`` and moment ``int y mu dy`` for levels ``(..., n_sets)``."""
        a = np.asarray(alpha, dtype=float)
        lead = a.shape[:-1]
        a = a.reshape(-1, self.n_sets)
        if self.lines_per_cell == 2:
            area, moment = self._two_lines(a)
        else:
            area, moment = self._sorted(a)
        return area.reshape(lead), moment.reshape(lead)

    def __call__(self, alpha: NDArray[np.float64]) -> NDArray[np.float64]:
        """Centroids for levels ``(..., n_sets)``; 0 where no level is positive."""
        area, moment = self.moments(alpha)
        return np.divide(moment, area, out=np.zeros_like(area), where=area > 0)

    def _clamp_integrals(
        self, s: NDArray[np.float64], t: NDArray[np.float64], h: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``int clamp(s y + t, 0, h) dy`` and ``int y clamp(...) dy`` over every cell."""
        y0, y1 = self._y0, self._y1
        flat = s == 0
        inv = np.divide(1.0, s, out=np.zeros_like(s), where=~flat)
        # The line meets 0 at -t/s and h at (h - t)/s; between them it is itself.
        yz = -t * inv
        yh = (h - t) * inv
        p = np.clip(np.minimum(yz, yh), y0, y1)
        q = np.clip(np.maximum(yz, yh), y0, y1)
        p2, q2 = p * p, q * q
        i0 = s * (q2 - p2) / 2 + t * (q - p)
        i1 = s * (q2 * q - p2 * p) / 3 + t * (q2 - p2) / 2
        # Beyond the h-crossing (above q for a rising line, below p for a falling one) it is h.
        rising = s > 0
        i0 += h * np.where(rising, y1 - q, p - y0)
        i1 += h * np.where(rising, (y1 * y1 - q2) / 2, (p2 - y0 * y0) / 2)
        v = np.clip(t, 0.0, h)
        i0 = np.where(flat, v * (y1 - y0), i0)
        i1 = np.where(flat, v * (y1 * y1 - y0 * y0) / 2, i1)
        return i0, i1

    def _two_lines(self, a: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        la = a[:, self._idx[:, 0]]  # (M, C) level of the upper line's set
        lb = a[:, self._idx[:, 1]]
        s, t = self._s, self._t
        # mu = clamp(l_a, 0, alpha_a) + clamp(l_b - alpha_a, 0, max(alpha_b - alpha_a, 0))
        a0, a1 = self._clamp_integrals(s[:, 0], t[:, 0], la)
        b0, b1 = self._clamp_integrals(s[:, 1], t[:, 1] - la, np.maximum(lb - la, 0.0))
        return (a0 + b0).sum(axis=1), (a1 + b1).sum(axis=1)

    def _sorted(self, a: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        m, n_c, n_j = a.shape[0], self.n_cells, self.lines_per_cell
        lev = a[:, self._idx]  # (M, C, J)
        y0 = self._y0[None, :, None, None]
        y1 = self._y1[None, :, None, None]
        s = self._s[None, :, :, None]
        t = self._t[None, :, :, None]
        inv = np.divide(1.0, s, out=np.zeros_like(s), where=s != 0)
        # Points where line j meets the level of set i: y = (alpha_i - t_j) / s_j.
        pts = np.where(s != 0, (lev[:, :, None, :] - t) * inv, y0)
        pts = np.clip(pts, y0, y1).reshape(m, n_c, n_j * n_j)
        ends = np.broadcast_to(np.stack([self._y0, self._y1], axis=1)[None], (m, n_c, 2))
        y = np.sort(np.concatenate([ends, pts], axis=2), axis=2)
        # mu(y) = max(0, max_j min(level_j, s_j y + t_j))
        mu = np.zeros_like(y)
        for j in range(n_j):
            line = y * self._s[None, :, j, None] + self._t[None, :, j, None]
            np.maximum(mu, np.minimum(line, lev[:, :, j, None]), out=mu)
        ya, yb, ma, mb = y[..., :-1], y[..., 1:], mu[..., :-1], mu[..., 1:]
        w = yb - ya
        area = (w * (ma + mb)).sum(axis=(1, 2)) / 2.0
        moment = (w * (ma * (2 * ya + yb) + mb * (ya + 2 * yb))).sum(axis=(1, 2)) / 6.0
        return area, moment
