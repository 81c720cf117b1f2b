"""PNG figures of what a run's diagnosis saw: residuals, disturbance estimate, NIS, events.

One figure per run, four panels sharing the time axis:

1. the momentum-observer residual ``r`` per joint (N·m), with the band
   ``offset ± h·scale`` outside which the threshold detector fires;
2. the Kalman disturbance estimate ``d_hat`` per joint with its ``±3 d_std`` band (N·m);
3. the χ² detector's statistic, the NIS summed over ``chi2_window`` samples
   (see :func:`~fdi.analysis.residual_series.chi2_statistic`), on a log scale
   against its calibrated threshold;
4. an event raster (:mod:`fdi.analysis.event_raster`): one row per joint with its
   ground-truth fault windows (from ``run.labels``), one row per detector with its
   detections (coloured by joint, black for "all joints", a cross for a false alarm)
   and one row of isolations annotated with class, joint and confidence.

Fault windows are shaded in every panel in the colour of their joint, and
disturbance windows in the colour of their injection point. A second
figure zooms on ``[onset - 0.2 s, onset + 0.5 s]`` around the first fault, drawn
from the full-rate samples. Built like :mod:`fdi.analysis.figures`: explicit Agg
canvas, no :mod:`matplotlib.pyplot`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from fdi.analysis._canvas import (
    DPI,
    MAX_POINTS,
    decimate,
    outside_legend,
    save_png,
    shade_windows,
    shaded_windows,
)
from fdi.analysis._runs import RunsLike, named_runs
from fdi.analysis.event_raster import declutter, event_raster
from fdi.analysis.figures_pool import FigureJob
from fdi.analysis.residual_series import (
    _detector_rows,
    _diagnosis_meta,
    _dt,
    _threshold_band,
    _warmup_steps,
    chi2_statistic,
    fault_windows,
    has_diagnosis,
)
from fdi.errors import ConfigError
from fdi.records import NO_JOINT, Run, joint_label

__all__ = [
    "DIAGNOSIS_FILE",
    "DIAGNOSIS_ZOOM_FILE",
    "ZOOM_AFTER",
    "ZOOM_BEFORE",
    "diagnosis_figure",
    "diagnosis_jobs",
    "plot_diagnosis",
    "write_diagnosis_figures",
    "zoom_span",
]

#: File name of a run's diagnosis figure; ``{name}`` is the run label made file-safe.
DIAGNOSIS_FILE = "diagnosis_{name}.png"
#: File name of its zoom on the first fault.
DIAGNOSIS_ZOOM_FILE = "diagnosis_{name}_zoom.png"
#: Zoom window around the first fault's onset: ``[onset - ZOOM_BEFORE, onset + ZOOM_AFTER]``, s.
ZOOM_BEFORE = 0.2
ZOOM_AFTER = 0.5

_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


def zoom_span(
    run: Run, *, before: float = ZOOM_BEFORE, after: float = ZOOM_AFTER
) -> tuple[float, float] | None:
    """``[onset - before, onset + after]`` around the first fault, clipped to the run.

    The first fault's onset is the earliest labelled step or ``fault_onset``
    event; ``None`` when the run has neither.
    """
    onsets = [w.onset for w in fault_windows(run)] if run.labels is not None else []
    onsets += [e.time for e in run.events if e.kind == "fault_onset"]
    if not onsets or run.n_steps == 0:
        return None
    onset = min(onsets)
    return (max(float(run.t[0]), onset - before), min(float(run.t[-1]), onset + after))


def diagnosis_figure(
    run: Run,
    *,
    span: tuple[float, float] | None = None,
    label: str | None = None,
    max_points: int = MAX_POINTS,
) -> Figure:
    """The four-panel diagnosis figure of one run (see the module docstring).

    Args:
        run: A run with the diagnosis series (see :func:`has_diagnosis`).
        span: Time span ``(t0, t1)`` to draw, s; ``None`` draws the whole run.
        label: Name in the title (default ``run.name``).
        max_points: Upper bound on plotted samples per line.

    Raises:
        ConfigError: When the run has no diagnosis series or ``span`` is empty.
    """
    # a run without fault labels (a diagnosed recording) is drawn without fault windows
    series = (run.residual, run.d_hat, run.d_std, run.nis)
    if run.n_steps == 0 or any(s is None for s in series):
        raise ConfigError(
            f"run {run.name!r} carries no diagnosis series (residual, d_hat, d_std, nis, labels)",
            key="runs",
        )
    if span is not None and not span[1] > span[0]:
        raise ConfigError(f"empty time span {span}; need t0 < t1", key="span")
    label = run.name if label is None else label
    t = np.asarray(run.t, dtype=float)
    nv = run.nv
    windows = [] if run.labels is None else fault_windows(run)  # no ground truth: none drawn
    detectors = _detector_rows(run)
    n_rows = nv + len(detectors) + 1
    fig, (ax_r, ax_d, ax_n, ax_e) = _layout(12.5, n_rows, top=0.75 if span is None else 1.0)
    shaded = shaded_windows(run)
    if span is not None:  # legend entries only for what the span shows
        windows = [w for w in windows if w.end > span[0] and w.onset < span[1]]
        shaded = [w for w in shaded if w.end > span[0] and w.onset < span[1]]
    names = run.joint_names

    def sel(y: np.ndarray) -> np.ndarray:
        return decimate(y, max_points, t, span)

    # (1) momentum residual r per joint, with the threshold detector's band
    res = np.asarray(run.residual, dtype=float)
    idx = sel(res)
    noise = np.std(np.nan_to_num(res), axis=0)
    for j in range(nv):  # the quieter joints on top
        z = 2.0 + float(np.sum(noise > noise[j])) / nv
        ax_r.plot(t[idx], res[idx, j], color=f"C{j}", lw=0.9, label=names[j], zorder=z)
    band = _threshold_band(run)
    limits = _band_limits(t, res, res, _warmup_steps(run), span)
    if band is not None and limits is not None:
        y0, y1 = limits
        reach = (y0 - 0.5 * (y1 - y0), y1 + 0.5 * (y1 - y0))  # a band this close widens the axis
        far = []
        for j in range(nv):
            for y in (band[0][j], band[1][j]):
                ax_r.axhline(y, color=f"C{j}", lw=0.8, ls=":", gid=f"threshold_band_{j + 1}")
            if reach[0] <= band[0][j] and band[1][j] <= reach[1]:
                y0, y1 = min(y0, band[0][j]), max(y1, band[1][j])
            else:
                far.append(names[j])
        ax_r.set_ylim(y0, y1)
        off = f"\n(off scale: {', '.join(far)})" if far else ""
        ax_r.plot([], [], color="0.3", lw=0.8, ls=":", label=f"threshold test band{off}")
    ax_r.set_ylabel("residual r (N·m)")
    ax_r.set_title("Momentum-observer residual")

    # (2) d_hat with its ±3σ band
    d_hat = np.asarray(run.d_hat, dtype=float)
    d_std = np.asarray(run.d_std, dtype=float)
    lo3, hi3 = d_hat - 3.0 * d_std, d_hat + 3.0 * d_std
    for j in range(nv):
        idx = sel(np.stack([lo3[:, j], hi3[:, j], d_hat[:, j]], axis=1))
        ax_d.fill_between(
            t[idx], lo3[idx, j], hi3[idx, j], color=f"C{j}", alpha=0.25, lw=0, gid=f"band_{j + 1}"
        )
        col = d_std[_warmup_steps(run) :, j]
        col = col[np.isfinite(col)]
        sigma3 = 3.0 * float(np.median(col)) if col.size else math.nan
        name = f"{names[j]} (3σ {sigma3:.2g})"
        ax_d.plot(t[idx], d_hat[idx, j], color=f"C{j}", lw=0.9, label=name)
    ax_d.fill_between([], [], [], color="0.5", alpha=0.25, lw=0, label="±3σ")
    limits = _band_limits(t, lo3, hi3, _warmup_steps(run), span)
    if limits is not None:
        ax_d.set_ylim(*limits)  # the prior's σ at t = 0 would flatten the rest
    ax_d.set_ylabel("d_hat (N·m)")
    ax_d.set_title("Kalman disturbance estimate d_hat ± 3 d_std")

    # (3) windowed NIS against the χ² threshold
    stat, h = chi2_statistic(run)
    positive = np.where(stat > 0, stat, np.nan)
    idx = sel(positive[:, None])
    window = int(_diagnosis_meta(run).get("chi2_window", 1) or 1)
    ax_n.plot(t[idx], positive[idx], color="k", lw=0.9, label=f"Σ NIS over {window} samples")
    if h is not None:
        ax_n.axhline(h, color="tab:red", lw=1.2, ls="--", label=f"threshold {h:.4g}", gid="chi2")
    k0 = _warmup_steps(run)
    if 0 < k0 and (span is None or span[0] < t[min(k0, t.size - 1)]):
        ax_n.axvspan(
            float(t[0]),
            float(t[min(k0, t.size - 1)]),
            color="0.6",
            alpha=0.3,
            lw=0,
            label="warm-up (detectors off)",
        )
    ax_n.set_yscale("log")
    ax_n.set_ylabel("windowed NIS (dimensionless)")
    ax_n.set_title("χ² test on the Kalman NIS" + ("" if h is not None else " (no χ² detector)"))

    # (4) event raster
    event_raster(ax_e, run, windows, detectors)

    for ax in (ax_r, ax_d, ax_n, ax_e):
        shade_windows(ax, shaded, legend=ax is ax_r)  # named once, in the top legend
        ax.grid(True, alpha=0.3)
    for ax in (ax_r, ax_d, ax_n):
        ax.tick_params(labelbottom=False)
        outside_legend(ax)
    ax_e.set_xlabel("time (s)")
    if span is None:
        ax_e.set_xlim(float(t[0]), float(t[-1]) + _dt(run))
        fig.suptitle(f"{label}: diagnosis", fontsize="large")
    else:
        ax_e.set_xlim(*span)
        fig.suptitle(f"{label}: {_zoom_title(run, span)}", fontsize="large")
    declutter(ax_e)  # after the limits are final: labels that would overlap are hidden
    return fig


def plot_diagnosis(
    run: Run,
    path: str | Path,
    *,
    span: tuple[float, float] | None = None,
    label: str | None = None,
    max_points: int = MAX_POINTS,
) -> Path:
    """Write :func:`diagnosis_figure` as a PNG and return its path."""
    return save_png(diagnosis_figure(run, span=span, label=label, max_points=max_points), path)


def write_diagnosis_figures(
    runs: RunsLike, out_dir: str | Path, *, zoom: bool = True, max_points: int = MAX_POINTS
) -> list[Path]:
    """Write the diagnosis figure of every run that has one, and its zoom on the first fault.

    Files are :data:`DIAGNOSIS_FILE` and :data:`DIAGNOSIS_ZOOM_FILE` with the run's
    label made file-safe (characters other than letters, digits, ``.``, ``_``
    and ``-`` become ``_``; a clash gets a numeric suffix). Runs without the
    diagnosis series are skipped; the zoom is written only when the run has a fault.

    Returns:
        The written files, per run in order: the figure, then its zoom.
    """
    return [
        f(*args, **kwargs)
        for f, args, kwargs in diagnosis_jobs(runs, out_dir, zoom=zoom, max_points=max_points)
    ]


def diagnosis_jobs(
    runs: RunsLike, out_dir: str | Path, *, zoom: bool = True, max_points: int = MAX_POINTS
) -> list[FigureJob]:
    """The :func:`plot_diagnosis` calls of :func:`write_diagnosis_figures`, in its order.

    Each is ``(function, args, kwargs)``; the output folder is created here.
    """
    named = named_runs(runs)
    out = Path(out_dir)
    jobs: list[FigureJob] = []
    used: set[str] = set()
    for label, run in named.items():
        if not has_diagnosis(run):
            continue
        out.mkdir(parents=True, exist_ok=True)
        name = _unique(_SAFE.sub("_", label).strip("_") or "run", used)
        options = {"label": label, "max_points": max_points}
        jobs.append((plot_diagnosis, (run, out / DIAGNOSIS_FILE.format(name=name)), options))
        span = zoom_span(run) if zoom else None
        if span is not None and span[1] > span[0]:
            path = out / DIAGNOSIS_ZOOM_FILE.format(name=name)
            jobs.append((plot_diagnosis, (run, path), {**options, "span": span}))
    return jobs


# -- layout and panels ---------------------------------------------------------------------------


def _layout(width: float, n_rows: int, *, top: float) -> tuple[Figure, Sequence[Axes]]:
    """Four stacked axes sharing x; the raster's height grows with its rows (inches fixed)."""
    heights = [2.0, 2.0, 1.7, 0.6 + 0.28 * n_rows]
    bottom, gap = 0.6, 0.45
    height = top + bottom + sum(heights) + 3 * gap
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    left, right = 1.5, 2.2
    axes = fig.subplots(
        4,
        1,
        sharex=True,
        gridspec_kw={
            "left": left / width,
            "right": 1.0 - right / width,
            "bottom": bottom / height,
            "top": 1.0 - top / height,
            "hspace": gap / (sum(heights) / 4),
            "height_ratios": heights,
        },
    )
    return fig, list(axes)


def _zoom_title(run: Run, span: tuple[float, float]) -> str:
    """Describe the first fault in ``span`` and how the diagnosis handled it."""
    text = f"zoom on t in [{span[0]:.3f}, {span[1]:.3f}] s\n"
    entries = [
        d
        for d in run.metrics.get("diagnosis") or []
        if isinstance(d, Mapping) and d.get("onset") is not None
    ]
    if not entries:
        return text
    d = min(entries, key=lambda x: float(x["onset"]))
    names = run.joint_names
    joint = joint_label(names, d.get("joint"))
    joint = "" if joint == NO_JOINT else f" on joint {joint}"
    text += f"{d.get('type')}{joint} at {float(d['onset']):.3f} s"
    if d.get("detected") and d.get("delay") is not None:
        text += f", detected by {d.get('detector')} after {1e3 * float(d['delay']):.0f} ms"
    else:
        text += ", not detected"
    if d.get("isolated_class") is not None:
        iso = joint_label(names, d.get("isolated_joint"))
        where = "" if iso == NO_JOINT else f" on joint {iso}"
        text += f", isolated {d['isolated_class']}{where}"
    return text


def _band_limits(
    t: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    k0: int,
    span: tuple[float, float] | None,
) -> tuple[float, float] | None:
    """Y limits covering ``lo..hi`` after the warm-up (and inside ``span``), 5 % margin."""
    keep = np.arange(t.size) >= k0
    if span is not None:
        keep &= (t >= span[0]) & (t <= span[1])
    a, b = lo[keep], hi[keep]
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size == 0 or b.size == 0:
        return None
    y0, y1 = float(a.min()), float(b.max())
    pad = 0.05 * (y1 - y0) if y1 > y0 else max(abs(y0), 1e-9) * 0.05
    return y0 - pad, y1 + pad


def _unique(name: str, used: set[str]) -> str:
    out, k = name, 2
    while out in used:
        out, k = f"{name}_{k}", k + 1
    used.add(out)
    return out
