"""PNG figures comparing runs: paths, tracking error, controller output, gains.

Figures are built on :class:`matplotlib.figure.Figure` with an explicit
:class:`~matplotlib.backends.backend_agg.FigureCanvasAgg`; :mod:`matplotlib.pyplot`
is never imported, so using this module leaves the caller's backend and open
figures alone. Each ``*_figure`` builder returns the figure (for notebooks or
further edits); each ``plot_*`` builds and writes one PNG; :func:`write_figures`
writes all four, then the diagnosis figures of :mod:`fdi.analysis.residual_figures`
for the runs that carry the diagnosis series. Long series are decimated to at most
``max_points`` samples per line, keeping each bucket's minimum and maximum so that
peaks survive.

``runs`` is a mapping from legend label to :class:`~fdi.records.Run`, or a
sequence of runs (labelled by ``Run.name``). Every time plot shades the first
run's fault windows (by joint) and disturbance windows (by injection point);
each run keeps its colour and line style in every panel, a fixed-gain PID
dashed (:func:`~fdi.analysis._canvas.run_style`); legends sit right of the axes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from fdi.analysis._canvas import (
    DPI,
    LEGEND_MARGIN,
    MAX_POINTS,
    decimate,
    figure_grid,
    outside_legend,
    run_style,
    save_png,
    shade_windows,
    shaded_windows,
)
from fdi.analysis._runs import RunsLike, named_runs
from fdi.analysis.figures_pool import FigureJob, run_jobs
from fdi.analysis.metrics import DisturbanceWindow, disturbance_windows
from fdi.analysis.residual_figures import diagnosis_jobs
from fdi.errors import ConfigError
from fdi.records import Run

__all__ = [
    "DPI",
    "FIGURE_FILES",
    "MAX_POINTS",
    "gains_figure",
    "path_plane",
    "paths_figure",
    "plot_gains",
    "plot_paths",
    "plot_torques",
    "plot_tracking_error",
    "torques_figure",
    "tracking_error_figure",
    "write_figures",
]

#: File names written by :func:`write_figures`, by figure.
FIGURE_FILES = {
    "paths": "paths.png",
    "tracking_error": "tracking_error.png",
    "controller_output": "controller_output.png",
    "gains": "gains.png",
}

_AXES = ("x", "y", "z")
_SHADE = {"reference": "tab:green", "actuator": "tab:red", "sensor": "tab:purple"}
_TIME_LABEL = "time (s)"
_GAINS = (("K_p", "N·m/rad"), ("K_i", "N·m/(rad·s)"), ("K_d", "N·m·s/rad"))


def path_plane(points: np.ndarray) -> tuple[int, int]:
    """Choose the two world axes that show a path best.

    Args:
        points: Positions ``(n, 3)``, m.

    Returns:
        Indices ``(i, j)``, ``i < j``, of the two axes with the largest spread
        (peak to peak, ignoring non-finite samples); ties go to the lower index.
        For the seed's arm, moving in the world x-z plane, this is ``(0, 2)``.

    Raises:
        ConfigError: When ``points`` is not ``(n, 3)`` with at least one finite row.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ConfigError(f"expected positions of shape (n, 3), got {p.shape}", key="points")
    finite = p[np.all(np.isfinite(p), axis=1)]
    if finite.shape[0] == 0:
        raise ConfigError("no finite position to choose a plane from", key="points")
    spread = np.ptp(finite, axis=0)
    i, j = np.argsort(-spread, kind="stable")[:2]
    return (int(min(i, j)), int(max(i, j)))


def paths_figure(runs: RunsLike, *, max_points: int = MAX_POINTS) -> Figure:
    """Reference and tracked end-effector paths in the plane of the reference.

    The left panel shows the whole path to scale; when the run has disturbances,
    the right panel zooms on the stretch of path they affect (axes not to scale,
    so that millimetre deviations show).
    """
    named = named_runs(runs)
    first = next(iter(named.values()))
    i, j = path_plane(first.ee_ref)
    windows = _windows(first)
    span = _zoom_span(first, windows)
    spans: list[tuple[float, float] | None] = [None] if span is None else [None, span]
    fig, grid = figure_grid(11.0 + LEGEND_MARGIN, 5.5, 1, len(spans), right=LEGEND_MARGIN)
    axes = grid[0]
    for ax, sp in zip(axes, spans, strict=True):
        ref = _clip(first, first.ee_ref, sp)
        idx = decimate(ref, max_points)
        ax.plot(ref[idx, i], ref[idx, j], color="k", ls=(0, (1, 1)), lw=1.2, label="reference")
        for c, (label, run) in enumerate(named.items()):
            pos = _clip(run, run.ee_pos, sp)
            idx = decimate(pos, max_points)
            ax.plot(pos[idx, i], pos[idx, j], label=label, **run_style(c, run))
        for w in windows:
            at = min(int(np.searchsorted(first.t, w.onset)), first.n_steps - 1)
            ax.plot(
                first.ee_ref[at, i],
                first.ee_ref[at, j],
                "o",
                color=_SHADE.get(w.point, "tab:gray"),
                ms=6,
                label=f"D{w.index} {w.point} onset",
            )
        ax.set_xlabel(f"{_AXES[i]} (m)")
        ax.set_ylabel(f"{_AXES[j]} (m)")
        ax.grid(True, alpha=0.3)
        if sp is None:
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title("End-effector path")
        else:
            ax.set_title(f"Zoom, t in [{sp[0]:.2f}, {sp[1]:.2f}] s (not to scale)")
    outside_legend(axes[-1])
    return fig


def tracking_error_figure(runs: RunsLike, *, max_points: int = MAX_POINTS) -> Figure:
    """Cartesian tracking error ``||ee_ref - ee_pos||`` in mm against time.

    The top panel covers the whole run; when the run has disturbances, the
    bottom panel zooms on them.
    """
    named = named_runs(runs)
    first = next(iter(named.values()))
    windows = _windows(first)
    span = _zoom_span(first, windows)
    shaded = shaded_windows(first)
    fig, grid = figure_grid(
        10.0 + LEGEND_MARGIN,
        7.0 if span else 4.5,
        2 if span else 1,
        1,
        hgap=0.8,
        right=LEGEND_MARGIN,
    )
    axes = grid[:, 0]
    for k, ax in enumerate(axes):
        for c, (label, run) in enumerate(named.items()):
            e = np.linalg.norm(run.ee_error, axis=1) * 1e3  # m -> mm
            idx = decimate(e[:, None], max_points, run.t, None if k == 0 else span)
            ax.plot(run.t[idx], e[idx], label=label, **run_style(c, run))
        shade_windows(ax, shaded)
        ax.set_xlabel(_TIME_LABEL)
        ax.set_ylabel("error (mm)")
        ax.grid(True, alpha=0.3)
        if k == 1:
            ax.set_xlim(*span)  # type: ignore[misc]
            ax.set_title("Zoom on the disturbances")
        else:
            ax.set_title("Cartesian tracking error ||ee_ref - ee_pos||")
            outside_legend(ax)
    return fig


def torques_figure(runs: RunsLike, *, max_points: int = MAX_POINTS) -> Figure:
    """Controller output ``tau_cmd`` per joint (rows) in N·m against time.

    A second column zooms on the disturbances when the run has any.
    """
    named = named_runs(runs)
    first = next(iter(named.values()))
    windows = _windows(first)
    span = _zoom_span(first, windows)
    shaded = shaded_windows(first)
    nv = first.nv
    fig, grid = figure_grid(
        (12.0 if span else 9.0) + LEGEND_MARGIN,
        1.1 + 2.4 * nv,
        nv,
        2 if span else 1,
        sharex="col",
        right=LEGEND_MARGIN,
    )
    for r in range(nv):
        for k, ax in enumerate(grid[r]):
            for c, (label, run) in enumerate(named.items()):
                y = run.tau_cmd[:, r]
                idx = decimate(y[:, None], max_points, run.t, None if k == 0 else span)
                ax.plot(run.t[idx], y[idx], label=label, **run_style(c, run))
            shade_windows(ax, shaded)
            ax.set_ylabel(f"{first.joint_names[r]} torque (N·m)")
            ax.grid(True, alpha=0.3)
            if k == 1:
                ax.set_xlim(*span)  # type: ignore[misc]
            if r == nv - 1:
                ax.set_xlabel(_TIME_LABEL)
    grid[0, 0].set_title("Controller output tau_cmd")
    if span:
        grid[0, 1].set_title("Zoom on the disturbances")
    outside_legend(grid[0, -1])
    return fig


def gains_figure(runs: RunsLike, *, max_points: int = MAX_POINTS) -> Figure:
    """Controller gains ``Kp, Ki, Kd`` (columns) per joint (rows) against time."""
    named = named_runs(runs)
    first = next(iter(named.values()))
    shaded = shaded_windows(first)
    nv = first.nv
    fig, grid = figure_grid(
        12.0 + LEGEND_MARGIN, 1.4 + 2.4 * nv, nv, 3, sharex=True, top=0.85, right=LEGEND_MARGIN
    )
    for r in range(nv):
        for g, (name, unit) in enumerate(_GAINS):
            ax = grid[r, g]
            for c, (label, run) in enumerate(named.items()):
                y = run.gains[:, r, g]
                idx = decimate(y[:, None], max_points)
                ax.plot(run.t[idx], y[idx], label=label, **run_style(c, run))
            shade_windows(ax, shaded)
            ax.set_ylabel(f"{first.joint_names[r]} ${name}$ ({unit})")
            ax.grid(True, alpha=0.3)
            if r == 0:
                ax.set_title(f"${name}$")
            if r == nv - 1:
                ax.set_xlabel(_TIME_LABEL)
    outside_legend(grid[0, -1])
    fig.suptitle("Controller gains (dashed: fixed gains)")
    return fig


def plot_paths(runs: RunsLike, path: str | Path, *, max_points: int = MAX_POINTS) -> Path:
    """Write :func:`paths_figure` as a PNG and return its path."""
    return save_png(paths_figure(runs, max_points=max_points), path)


def plot_tracking_error(runs: RunsLike, path: str | Path, *, max_points: int = MAX_POINTS) -> Path:
    """Write :func:`tracking_error_figure` as a PNG and return its path."""
    return save_png(tracking_error_figure(runs, max_points=max_points), path)


def plot_torques(runs: RunsLike, path: str | Path, *, max_points: int = MAX_POINTS) -> Path:
    """Write :func:`torques_figure` as a PNG and return its path."""
    return save_png(torques_figure(runs, max_points=max_points), path)


def plot_gains(runs: RunsLike, path: str | Path, *, max_points: int = MAX_POINTS) -> Path:
    """Write :func:`gains_figure` as a PNG and return its path."""
    return save_png(gains_figure(runs, max_points=max_points), path)


def write_figures(
    runs: RunsLike,
    out_dir: str | Path,
    *,
    max_points: int = MAX_POINTS,
    diagnosis: bool = True,
    workers: int = 1,
) -> list[Path]:
    """Write the four figures of :data:`FIGURE_FILES` into ``out_dir`` (created if needed).

    Args:
        runs: Runs to compare, labelled (see the module docstring).
        out_dir: Output directory.
        max_points: Upper bound on plotted samples per line.
        diagnosis: Also write, per run with the diagnosis series, its diagnosis
            figure and the zoom on its first fault
            (:func:`~fdi.analysis.residual_figures.write_diagnosis_figures`).
        workers: Processes to draw the figures in, side by side (forked from this
            one: :mod:`fdi.analysis.figures_pool`); 1 draws them here, in order.
            The files are the same either way.

    Returns:
        The written files, in the order paths, tracking error, controller output,
        gains, then the diagnosis figures run by run.
    """
    named = named_runs(runs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    writers = {
        "paths": plot_paths,
        "tracking_error": plot_tracking_error,
        "controller_output": plot_torques,
        "gains": plot_gains,
    }
    options = {"max_points": max_points}
    jobs: list[FigureJob] = [
        (writer, (named, out / FIGURE_FILES[key]), options) for key, writer in writers.items()
    ]
    if diagnosis:
        jobs += diagnosis_jobs(named, out, max_points=max_points)
    return run_jobs(jobs, workers)


def _windows(run: Run) -> list[DisturbanceWindow]:
    """The run's disturbance windows (empty for an empty run)."""
    return disturbance_windows(run.events, float(run.t[-1])) if run.n_steps else []


def _zoom_span(run: Run, windows: list[DisturbanceWindow]) -> tuple[float, float] | None:
    """Time span around the disturbances, or ``None`` when no zoom is worth it."""
    if not windows:
        return None
    t0, t1 = float(run.t[0]), float(run.t[-1])
    first = min(w.onset for w in windows)
    last = max(w.onset if w.end is None else w.end for w in windows)
    lo = max(t0, first - 0.05)
    hi = min(t1, last + max(0.2, 0.5 * (last - first)))
    return (lo, hi) if hi - lo < 0.5 * (t1 - t0) else None


def _clip(run: Run, series: np.ndarray, span: tuple[float, float] | None) -> np.ndarray:
    """Rows of ``series`` with ``run.t`` inside ``span`` (all rows when ``None``)."""
    if span is None:
        return np.asarray(series)
    return np.asarray(series)[(run.t >= span[0]) & (run.t <= span[1])]
