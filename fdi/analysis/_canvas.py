"""The drawing plumbing every figure of :mod:`fdi.analysis` shares.

A figure is a :class:`matplotlib.figure.Figure` on its own
:class:`~matplotlib.backends.backend_agg.FigureCanvasAgg`; :mod:`matplotlib.pyplot`
is never imported, so plotting leaves the caller's backend and open figures alone.
Long series are decimated to at most ``max_points`` samples per line, keeping each
bucket's minimum and maximum so that peaks survive.

Every time plot shades the same windows (:func:`shade_windows`): each ground-truth
fault in its joint's colour (gid ``fault_<joint>``) and each disturbance in the
colour of its injection point (gid ``disturbance_<point>``); runs keep one line
style each (:func:`run_style`), fixed-gain PIDs dashed, so that a fixed and a
fuzzy PID stay apart where their lines coincide; legends sit outside the axes
(:func:`outside_legend`), where they cover no data.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from fdi._output import replacing
from fdi.analysis.metrics import disturbance_windows
from fdi.analysis.residual_series import fault_windows
from fdi.records import Run

__all__ = [
    "DPI",
    "LEGEND_MARGIN",
    "MAX_POINTS",
    "ShadedWindow",
    "decimate",
    "figure_grid",
    "is_fixed",
    "outside_legend",
    "run_style",
    "save_png",
    "shade_windows",
    "shaded_windows",
]

#: Resolution of every figure, dots per inch.
DPI = 100
#: Default upper bound on plotted samples per line.
MAX_POINTS = 4000
#: Right margin that leaves room for a legend outside the axes, inches.
LEGEND_MARGIN = 2.3

_POINT_COLOURS = {"reference": "tab:green", "actuator": "tab:red", "sensor": "tab:purple"}
_FAULT_ALPHA = 0.13
_DISTURBANCE_ALPHA = 0.15
_STYLES = ("-", "-.", ":")


@dataclass(frozen=True)
class ShadedWindow:
    """A stretch of time shaded on every time plot.

    Attributes:
        kind: ``"fault"`` or ``"disturbance"``.
        onset: Start, s.
        end: End, s (the run's end when it lasts).
        key: The fault's joint from 1 (0: every joint) or the disturbance's
            injection point.
    """

    kind: str
    onset: float
    end: float
    key: int | str

    @property
    def gid(self) -> str:
        """The shaded patch's gid: ``fault_<joint>`` or ``disturbance_<point>``."""
        return f"{self.kind}_{self.key}"

    @property
    def colour(self) -> str:
        """A fault in its joint's colour (grey for all joints), a disturbance in its point's."""
        if self.kind == "fault":
            return f"C{int(self.key) - 1}" if int(self.key) > 0 else "0.5"
        return _POINT_COLOURS.get(str(self.key), "tab:gray")

    @property
    def label(self) -> str:
        """Legend entry."""
        if self.kind == "fault":
            return "fault, all joints" if self.key == 0 else f"fault on joint {self.key}"
        return f"{self.key} disturbance"


def figure_grid(
    width: float,
    height: float,
    nrows: int,
    ncols: int,
    *,
    sharex: bool | Literal["none", "all", "row", "col"] = False,
    top: float = 0.45,
    hgap: float = 0.35,
    right: float = 0.25,
) -> tuple[Figure, np.ndarray]:
    """A ``width x height`` inch figure on its own Agg canvas with a grid of axes.

    Margins and gaps are fixed in inches (a layout engine would double the
    drawing time); ``top`` is the top margin, ``right`` the right one (room for an
    :func:`outside_legend` with :data:`LEGEND_MARGIN`) and ``hgap`` the gap
    between rows.
    """
    left, bottom, wgap = 0.9, 0.6, 0.95
    aw = (width - left - right - (ncols - 1) * wgap) / ncols
    ah = (height - top - bottom - (nrows - 1) * hgap) / nrows
    return inch_grid(
        width,
        height,
        nrows,
        ncols,
        aw,
        ah,
        left=left,
        bottom=bottom,
        top=top,
        right=right,
        wgap=wgap,
        hgap=hgap,
        sharex=sharex,
    )


def inch_grid(
    width: float,
    height: float,
    nrows: int,
    ncols: int,
    aw: float,
    ah: float,
    *,
    left: float,
    bottom: float,
    top: float,
    right: float,
    wgap: float,
    hgap: float,
    sharex: bool | Literal["none", "all", "row", "col"] = False,
) -> tuple[Figure, np.ndarray]:
    """A ``width x height`` inch figure on its own Agg canvas, axes of ``aw x ah`` inches.

    Every margin and gap is in inches: ``width = left + right + ncols aw + (ncols - 1)
    wgap``, and the same for the height.
    """
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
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


def shaded_windows(run: Run) -> list[ShadedWindow]:
    """The fault and disturbance windows of ``run``, faults first, each by onset.

    Faults come from ``run.labels`` when the run has them (the steps labelled),
    else from its ``fault_onset`` / ``fault_end`` events; disturbances from its
    ``disturbance_onset`` / ``disturbance_end`` events. A window without an end
    lasts to ``t[-1]``; a labelled window inside a disturbance (the label a
    disturbance leaves on the joints it acts on) is shaded as that disturbance alone.
    """
    if run.n_steps == 0:
        return []
    t_end = float(run.t[-1])
    dist = [
        ShadedWindow("disturbance", w.onset, t_end if w.end is None else w.end, w.point)
        for w in disturbance_windows(run.events, t_end)
    ]
    faults: list[ShadedWindow] = []
    if run.labels is not None:
        faults += [ShadedWindow("fault", w.onset, w.end, w.joint) for w in fault_windows(run)]
    else:
        kinds = ("fault_onset", "fault_end")
        for w in disturbance_windows(run.events, t_end, kinds=kinds):
            end = t_end if w.end is None else w.end
            faults.append(ShadedWindow("fault", w.onset, end, run.joint_number(w.joint)))
    # a labelled window that a disturbance covers is that disturbance's label: shade it once
    tol = float(run.t[1] - run.t[0]) if run.n_steps > 1 else 0.0
    faults = [
        f
        for f in faults
        if not any(d.onset - tol <= f.onset and f.end <= d.end + tol for d in dist)
    ]
    return faults + dist


def shade_windows(ax: Axes, windows: list[ShadedWindow], *, legend: bool = True) -> None:
    """Shade each window on the time axis ``ax``, one legend entry per joint or point.

    With ``legend=False`` the patches carry no legend entry (a figure whose panels
    share one time axis names the windows once).
    """
    seen: set[str] = set()
    for w in windows:
        label = None if w.gid in seen or not legend else w.label
        seen.add(w.gid)
        ax.axvspan(
            w.onset,
            max(w.end, w.onset + 1e-4),
            color=w.colour,
            alpha=_FAULT_ALPHA if w.kind == "fault" else _DISTURBANCE_ALPHA,
            lw=0,
            label=label,
            gid=w.gid,
            zorder=0.5,
        )


def is_fixed(run: Run) -> bool:
    """A fixed PID (its scenario says so), or a run whose gains never move."""
    scenario = run.metadata.get("scenario")
    if isinstance(scenario, dict) and isinstance(scenario.get("controller"), dict):
        return bool(scenario["controller"].get("kind") == "pid")
    g = np.asarray(run.gains)
    return bool(g.size) and bool(np.all(g == g[:1]))


def run_style(index: int, run: Run) -> dict[str, Any]:
    """Line keywords of the ``index``-th run: its colour, a style and a drawing order.

    A fixed-gain PID is dashed; other runs take solid, dash-dot and dotted lines
    in turn. Broken lines draw above solid ones, so where a fixed-gain twin
    coincides with the run it is compared with, both show (the solid line through
    the gaps of the dashed one); among lines of one kind, earlier runs are on top.
    """
    ls = "--" if is_fixed(run) else _STYLES[index % len(_STYLES)]
    zorder = 3.0 + (ls != "-") - index / 100.0
    return {"color": f"C{index}", "ls": ls, "lw": 1.0, "zorder": zorder}


def outside_legend(ax: Axes, **kwargs: Any) -> None:
    """A legend right of ``ax``, outside it (the figure needs a :data:`LEGEND_MARGIN`)."""
    opts: dict[str, Any] = {"fontsize": "small", "frameon": False}
    opts.update(kwargs)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, **opts)


def save_png(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG at :data:`DPI` (size = figsize x DPI pixels)."""
    out = Path(path)
    with replacing(out) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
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
