"""Gain jitter: how much a scheduled gain moves from one step to the next, away from disturbances.

A gain schedule (the fuzzy PID) adapts ``Kp, Ki, Kd`` at every step. Its
intended, slow adaptation to the tracking error and its step-to-step jitter from
sensor noise are told apart by the standard deviation of the step-to-step change
over the steps *away from the disturbances*::

    ΔK_k = K_k - K_{k-1}                   per joint and gain
    jitter = std(ΔK_k over k in A)         A: both k and k - 1 away

where a step is away when it lies after the first ``transient_s`` of the run and
outside ``[onset, end + settle_s]`` of every disturbance (its end, or the run's
end when it has none). A fixed PID has zero jitter.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from fdi.analysis._runs import RunsLike, named_runs
from fdi.analysis.metrics import disturbance_windows
from fdi.records import Run

__all__ = ["GAIN_NAMES", "away_mask", "format_variants", "gain_jitter", "jitter_rows"]

#: Gain columns of ``Run.gains`` with their units.
GAIN_NAMES = (("Kp", "N·m/rad"), ("Ki", "N·m/(rad·s)"), ("Kd", "N·m·s/rad"))


def away_mask(run: Run, *, transient_s: float = 0.1, settle_s: float = 0.2) -> np.ndarray:
    """``(n,)`` True at the steps away from the transient and the disturbances."""
    t = run.t
    away = t >= transient_s
    if run.n_steps:
        for w in disturbance_windows(run.events, float(t[-1])):
            end = float(t[-1]) if w.end is None else w.end
            away &= ~((t >= w.onset - 1e-9) & (t <= end + settle_s))
    return away


def gain_jitter(run: Run, *, transient_s: float = 0.1, settle_s: float = 0.2) -> np.ndarray:
    """``(nv, 3)`` std of each gain's step-to-step change away from the disturbances.

    NaN when fewer than two such changes exist.
    """
    away = away_mask(run, transient_s=transient_s, settle_s=settle_s)
    both = away[1:] & away[:-1]
    if both.sum() < 2:
        return np.full((run.nv, 3), np.nan)
    step = np.diff(np.asarray(run.gains, dtype=float), axis=0)[both]
    return np.asarray(step.std(axis=0))


def jitter_rows(
    runs: RunsLike, *, transient_s: float = 0.1, settle_s: float = 0.2
) -> list[dict[str, Any]]:
    """Table rows (as :func:`fdi.analysis.report.compare`) of every gain's jitter per joint."""
    named: Mapping[str, Run] = named_runs(runs)
    jit = {k: gain_jitter(r, transient_s=transient_s, settle_s=settle_s) for k, r in named.items()}
    nv = max(j.shape[0] for j in jit.values())
    labels = max((r.joint_names for r in named.values()), key=len)
    rows = []
    for joint in range(nv):
        for g, (name, unit) in enumerate(GAIN_NAMES):
            values = {
                k: (float(j[joint, g]) if joint < j.shape[0] and np.isfinite(j[joint, g]) else None)
                for k, j in jit.items()
            }
            rows.append(
                {
                    "key": f"gain_jitter[{joint}][{name}]",
                    "label": f"{labels[joint]} {name} jitter, undisturbed",
                    "unit": unit,
                    "display": [unit, 1.0, 4],
                    "values": values,
                }
            )
    return rows


#: Metric keys of the variants table (:func:`format_variants`) with their column headers.
_VARIANT_COLUMNS = (
    ("rmse_m", "RMSE"),
    ("rmse_undisturbed_m", "RMSE away"),
    ("peak_error_m", "peak"),
)


def format_variants(rows: list[dict[str, Any]], *, baseline: str | None = None) -> str:
    """One line per run: RMSE over the run and away, peak, recoveries, gain jitter per joint.

    Args:
        rows: Rows of :func:`fdi.analysis.report.compare` followed by :func:`jitter_rows`.
        baseline: A run whose RMSE the others are compared with (``vs`` column, %).

    Returns:
        The table (mm, ms, and the gains' units), ``-`` where a value is missing
        (a recovery: not settled within its window).
    """
    by_key = {r["key"]: r for r in rows}
    names = list(rows[0]["values"]) if rows else []
    cols: list[tuple[str, dict[str, Any], float, int]] = []
    for key, head in _VARIANT_COLUMNS:
        if key in by_key:
            cols.append((f"{head} mm", by_key[key], 1e3, 3))
    d = 0
    while f"disturbances[{d}].recovery_s" in by_key:
        label = by_key[f"disturbances[{d}].recovery_s"]["label"].split(":")[0]
        cols.append(
            (f"rec {label.split(' @')[0]} ms", by_key[f"disturbances[{d}].recovery_s"], 1e3, 1)
        )
        d += 1
    for r in rows:
        if r["key"].startswith("gain_jitter"):
            cols.append((r["label"].split(" jitter")[0] + " jit", r, 1.0, 4))
    header = ["run", *(c[0] for c in cols)]
    if baseline is not None and "rmse_m" in by_key:
        header.append(f"RMSE vs {baseline}")
    body = []
    for n in names:
        cells = [n]
        for _, row, scale, dec in cols:
            v = row["values"].get(n)
            cells.append("-" if v is None else f"{v * scale:.{dec}f}")
        if baseline is not None and "rmse_m" in by_key:
            v, b = by_key["rmse_m"]["values"].get(n), by_key["rmse_m"]["values"].get(baseline)
            cells.append("-" if v is None or not b else f"{100.0 * (v - b) / b:+.1f}%")
        body.append(cells)
    widths = [max(len(r[c]) for r in [header, *body]) for c in range(len(header))]
    lines = []
    for cells in [header, ["-" * w for w in widths], *body]:
        first = cells[0].ljust(widths[0])
        rest = [c.rjust(w) for c, w in zip(cells[1:], widths[1:], strict=True)]
        lines.append("  ".join([first, *rest]).rstrip())
    return "\n".join(lines)
