"""The gain adaptation around each disturbance: gains and error rate, zoomed beside the whole run.

:func:`adaptation_figure` draws, for one joint, a row per signal (``Kp``,
``Ki``, ``Kd``, then the error rate) and a column per window: the whole run
first, then each disturbance from ``before_s`` before its onset to ``after_s``
after its end. Every run is one colour in every panel; fixed-gain runs are
dashed (a PID whose gains the diagnosis boosts too), so the fuzzy and the fixed
PID stay apart where their gains coincide.
The error-rate row shows ``v_ref - v_meas`` of the first run thin and grey and
each run's ``v_ref - v_hat`` (its estimated rate, when given) in its colour.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from fdi.analysis._canvas import MAX_POINTS, decimate, figure_grid, save_png
from fdi.analysis._runs import RunsLike, named_runs
from fdi.analysis.gain_jitter import GAIN_NAMES
from fdi.analysis.metrics import disturbance_windows
from fdi.records import Run

__all__ = ["adaptation_figure", "plot_adaptation"]


def _is_fixed(run: Run) -> bool:
    """A fixed PID (its scenario says so), or a run whose gains never move."""
    scenario = run.metadata.get("scenario")
    if isinstance(scenario, dict) and isinstance(scenario.get("controller"), dict):
        return bool(scenario["controller"].get("kind") == "pid")
    g = np.asarray(run.gains)
    return bool(g.size) and bool(np.all(g == g[:1]))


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
        3.4 * len(spans) + 1.0, 1.2 + 2.0 * rows, rows, len(spans), sharex="col", top=0.8
    )
    estimates = dict(v_hat or {})
    for c, (lo, hi) in enumerate(spans):
        for i, (label, run) in enumerate(named.items()):
            sel = (run.t >= lo) & (run.t <= hi)
            t = run.t[sel]
            idx = decimate(t[:, None], max_points) if c == 0 else np.arange(t.size)
            style = {"color": f"C{i}", "lw": 1.0, "ls": "--" if _is_fixed(run) else "-"}
            for g in range(len(GAIN_NAMES)):
                y = np.asarray(run.gains)[sel, j, g]
                grid[g, c].plot(t[idx], y[idx], label=label, **style)
            est = estimates.get(label)
            if est is not None:
                rate = (run.v_ref - est)[sel, j]
                grid[-1, c].plot(t[idx], rate[idx], label=f"{label}: v_ref - v_hat", **style)
            if i == 0:
                measured = (run.v_ref - run.v_meas)[sel, j]
                grid[-1, c].plot(
                    t[idx], measured[idx], color="0.6", lw=0.6, label="v_ref - v_meas", zorder=0
                )
        for w in windows:
            end = t_end if w.end is None else w.end
            for r in range(rows):
                grid[r, c].axvspan(w.onset, max(end, w.onset + 1e-4), color="0.85", lw=0)
        grid[0, c].set_title(titles[c])
        grid[-1, c].set_xlabel("time (s)")
        if c > 0:
            grid[0, c].set_xlim(lo, hi)
    for g, (name, unit) in enumerate(GAIN_NAMES):
        grid[g, 0].set_ylabel(f"{name} ({unit})")
    grid[-1, 0].set_ylabel("error rate (rad/s)")
    for ax in grid.ravel():
        ax.grid(True, alpha=0.3)
    grid[0, 0].legend(loc="best", fontsize="x-small")
    grid[-1, 0].legend(loc="best", fontsize="x-small")
    fig.suptitle(f"Gain adaptation and error rate, joint {joint} (dashed: fixed gains)")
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
