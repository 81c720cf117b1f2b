"""The gain adaptation around each disturbance: gains and error rate, zoomed beside the whole run.

:func:`adaptation_figure` draws, for one joint, a row per signal (``Kp``,
``Ki``, ``Kd``, then the error rate) and a column per window: the whole run
first, then each disturbance from ``before_s`` before its onset to ``after_s``
after its end. Every run is one colour in every panel; fixed-gain runs are
dashed (a PID whose gains the diagnosis boosts too), so the fuzzy and the fixed
PID stay apart where their gains coincide. Fault and disturbance windows are
shaded in every panel (:func:`~fdi.analysis._canvas.shade_windows`).
The error-rate row shows ``v_ref - v_meas`` of the first run thin and grey and
each run's ``v_ref - v_hat`` (its estimated rate, when given) in its colour.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from fdi.analysis._canvas import (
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
from fdi.analysis.gain_jitter import GAIN_NAMES
from fdi.analysis.metrics import disturbance_windows

__all__ = ["adaptation_figure", "plot_adaptation"]


def adaptation_figure(
    runs: RunsLike,
    *,
    joint: int = 1,
    v_hat: Mapping[str, np.ndarray] | None = None,
    before_s: float = 0.02,
    after_s: float = 0.1,
    max_points: int = MAX_POINTS,
) -> Figure:
    """Gains and error rate of ``joint`` (from 1): the whole run, then each disturbance window.

    Args:
        runs: Runs to compare, labelled.
        joint: Joint index from 1.
        v_hat: Label -> the velocity estimate its controller read ``(n, nv)``, rad/s.
        before_s: Time shown before each disturbance's onset, s.
        after_s: Time shown after each disturbance's end, s.
        max_points: Upper bound on plotted samples per line in the whole-run column.
    """
    named = named_runs(runs)
    first = next(iter(named.values()))
    j = joint - 1
    t_end = float(first.t[-1])
    windows = disturbance_windows(first.events, t_end) if first.n_steps else []
    spans = [(float(first.t[0]), t_end)]
    titles = ["whole run"]
    for w in windows:
        end = t_end if w.end is None else w.end
        spans.append((max(0.0, w.onset - before_s), min(t_end, end + after_s)))
        titles.append(f"D{w.index} {w.point} @ {1e3 * w.onset:.0f} ms")
    rows = len(GAIN_NAMES) + 1
    fig, grid = figure_grid(
        3.4 * len(spans) + 1.0 + LEGEND_MARGIN,
        1.2 + 2.0 * rows,
        rows,
        len(spans),
        sharex="col",
        top=0.8,
        right=LEGEND_MARGIN,
    )
    shaded = shaded_windows(first)
    estimates = dict(v_hat or {})
    for c, (lo, hi) in enumerate(spans):
        for i, (label, run) in enumerate(named.items()):
            sel = (run.t >= lo) & (run.t <= hi)
            t = run.t[sel]
            idx = decimate(t[:, None], max_points) if c == 0 else np.arange(t.size)
            style = run_style(i, run)
            for g in range(len(GAIN_NAMES)):
                y = np.asarray(run.gains)[sel, j, g]
                grid[g, c].plot(t[idx], y[idx], label=label, **style)
            est = estimates.get(label)
            if est is not None:
                rate = (run.v_ref - est)[sel, j]
                grid[-1, c].plot(t[idx], rate[idx], label=label, **style)
            if i == 0:
                measured = (run.v_ref - run.v_meas)[sel, j]
                grid[-1, c].plot(
                    t[idx], measured[idx], color="0.6", lw=0.6, label="v_ref - v_meas", zorder=0
                )
        for r in range(rows):
            shade_windows(grid[r, c], shaded, legend=r == 0)
        grid[0, c].set_title(titles[c])
        grid[-1, c].set_xlabel("time (s)")
        if c > 0:
            grid[0, c].set_xlim(lo, hi)
    for g, (name, unit) in enumerate(GAIN_NAMES):
        grid[g, 0].set_ylabel(f"{name} ({unit})")
    grid[-1, 0].set_ylabel("error rate (rad/s)")
    for ax in grid.ravel():
        ax.grid(True, alpha=0.3)
    outside_legend(grid[0, -1], fontsize="x-small")
    outside_legend(
        grid[-1, -1], fontsize="x-small", title="v_ref - v_hat", title_fontsize="x-small"
    )
    name = first.joint_names[joint - 1]
    fig.suptitle(f"Gain adaptation and error rate, joint {name} (dashed: fixed gains)")
    return fig


def plot_adaptation(
    runs: RunsLike,
    path: str | Path,
    *,
    joint: int = 1,
    v_hat: Mapping[str, np.ndarray] | None = None,
    max_points: int = MAX_POINTS,
) -> Path:
    """Write :func:`adaptation_figure` as a PNG and return its path."""
    fig = adaptation_figure(runs, joint=joint, v_hat=v_hat, max_points=max_points)
    return save_png(fig, path)
