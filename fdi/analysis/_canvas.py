"""The drawing plumbing every figure of :mod:`fdi.analysis` shares.

A figure is a :class:`matplotlib.figure.Figure` on its own
:class:`~matplotlib.backends.backend_agg.FigureCanvasAgg`; :mod:`matplotlib.pyplot`
is never imported, so plotting leaves the caller's backend and open figures alone.
Long series are decimated to at most ``max_points`` samples per line, keeping each
bucket's minimum and maximum so that peaks survive.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["DPI", "MAX_POINTS", "decimate", "figure_grid", "save_png"]

#: Resolution of every figure, dots per inch.
DPI = 100
#: Default upper bound on plotted samples per line.
MAX_POINTS = 4000


def figure_grid(
    width: float,
    height: float,
    nrows: int,
    ncols: int,
    *,
    sharex: bool | Literal["none", "all", "row", "col"] = False,
    top: float = 0.45,
    hgap: float = 0.35,
) -> tuple[Figure, np.ndarray]:
    """A ``width x height`` inch figure on its own Agg canvas with a grid of axes.

    Margins and gaps are fixed in inches (a layout engine would double the
    drawing time); ``top`` is the top margin and ``hgap`` the gap between rows.
    """
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    left, right, bottom, wgap = 0.9, 0.25, 0.6, 0.95
    aw = (width - left - right - (ncols - 1) * wgap) / ncols
    ah = (height - top - bottom - (nrows - 1) * hgap) / nrows
    grid = fig.subplots(
        nrows,
        ncols,
        squeeze=False,
        sharex=sharex,
        gridspec_kw={
            "left": left / width,
            "right": 1.0 - right / width,
            "bottom": bottom / height,
            "top": 1.0 - top / height,
            "wspace": wgap / aw,
            "hspace": hgap / ah,
        },
    )
    return fig, grid


def save_png(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG at :data:`DPI` (size = figsize x DPI pixels)."""
    out = Path(path)
    fig.savefig(out, format="png", dpi=DPI)
    return out


def decimate(
    y: np.ndarray,
    max_points: int,
    t: np.ndarray | None = None,
    span: tuple[float, float] | None = None,
) -> np.ndarray:
    """Indices of at most about ``max_points`` samples of ``y`` ``(n, k)``.

    Samples are split into buckets; each bucket keeps its first sample and, per
    column, its minimum and maximum, so extremes survive. When ``span`` is
    given, only samples with ``t`` inside it are considered (plus one on each side).
    """
    y2 = np.asarray(y, dtype=float).reshape(len(y), -1)
    base = np.arange(y2.shape[0])
    if span is not None and t is not None:
        lo = max(int(np.searchsorted(t, span[0])) - 1, 0)
        hi = min(int(np.searchsorted(t, span[1], side="right")) + 1, y2.shape[0])
        base = base[lo:hi]
    n = base.size
    if n <= max(max_points, 2):
        return base
    per = 1 + 2 * y2.shape[1]
    buckets = max(1, max_points // per)
    size = -(-n // buckets)  # ceil
    pad = buckets * size - n
    block = np.pad(y2[base], ((0, pad), (0, 0)), mode="edge").reshape(buckets, size, -1)
    offsets = (np.arange(buckets) * size)[:, None]
    filled = np.where(np.isfinite(block), block, 0.0)
    picks = [offsets[:, 0]]
    picks += list((np.argmin(filled, axis=1) + offsets).T)
    picks += list((np.argmax(filled, axis=1) + offsets).T)
    idx = np.unique(np.clip(np.concatenate(picks), 0, n - 1))
    idx = np.union1d(idx, [n - 1])
    return base[idx]
