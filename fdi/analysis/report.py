"""Comparison tables and the report of ``fdi run paper``: runs side by side.

A table is a list of rows, each a JSON-compatible dict::

    {"key": "rmse_m", "label": "Cartesian RMSE, whole run", "unit": "m",
     "values": {"paper-fuzzy": 0.0012, "paper-fixed": 0.0021}}

``key`` is the metric's path in :func:`~fdi.analysis.metrics.tracking_metrics`
(``"disturbances[0].recovery_s"``, ``"joint_rmse_rad[1]"``), values are in SI
units (``unit``) and ``None`` where a metric is not available. The terminal form
(:func:`format_table`) shows the same numbers in display units: mm, ms, mrad, N·m,
or the row's optional ``"display": [unit, scale, decimals]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from fdi.analysis._runs import RunsLike, named_runs
from fdi.analysis.metrics import MetricSettings, tracking_metrics
from fdi.errors import ConfigError
from fdi.records import Run

__all__ = [
    "build_report",
    "compare",
    "compare_metrics",
    "format_report",
    "format_table",
    "write_report",
]

#: SI unit -> (display unit, scale, decimals) for the terminal table.
_DISPLAY = {
    "m": ("mm", 1e3, 3),
    "s": ("ms", 1e3, 1),
    "rad": ("mrad", 1e3, 3),
    "N·m": ("N·m", 1.0, 2),
}
_MISSING = "-"


def compare(runs: RunsLike, *, settings: MetricSettings | None = None) -> list[dict[str, Any]]:
    """Tabulate the tracking metrics of several runs side by side.

    Args:
        runs: Label -> run (or a sequence of runs, labelled by ``Run.name``);
            the labels become the table's columns, in order.
        settings: Metric parameters, shared by every run.

    Returns:
        The rows of :func:`compare_metrics`.
    """
    named = named_runs(runs)
    metrics = {k: _metrics(r, settings) for k, r in named.items()}
    return compare_metrics(metrics, joint_names=_joint_names(named))


def compare_metrics(
    metrics: Mapping[str, Mapping[str, Any]], *, joint_names: Sequence[str] | None = None
) -> list[dict[str, Any]]:
    """Rows comparing precomputed :func:`~fdi.analysis.metrics.tracking_metrics` dicts.

    Rows, in order: simulated time (shorter for a diverged run); Cartesian RMSE
    over the whole run, after the transient and outside the disturbances; peak
    Cartesian error; joint RMSE per joint; for each disturbance (matched by
    position), its peak error and recovery time; RMS controller output per
    joint; for runs with an ``effort`` table (:mod:`fdi.analysis.effort`), the
    share of steps at the effort limit and the sign changes per second there,
    per joint. A run lacking a metric shows ``None``.

    Args:
        metrics: Label -> the run's metrics.
        joint_names: The URDF joint names, in joint-space order: the per-joint rows'
            labels (``"elbow RMSE"``); without them, ``"Joint 2 RMSE"``.

    Raises:
        ConfigError: When ``metrics`` is empty.
    """
    if not metrics:
        raise ConfigError("no runs to compare; pass at least one", key="runs")
    names = list(metrics)
    first = metrics[names[0]]
    joint = _joint_labeller(joint_names)
    transient = first.get("settings", {}).get("transient_s", MetricSettings().transient_s)
    duration = _row(metrics, "duration_s", "Simulated time", "s")
    duration["display"] = ["s", 1.0, 3]  # a run cut short (diverged) shows here
    rows = [
        duration,
        _row(metrics, "rmse_m", "Cartesian RMSE, whole run", "m"),
        _row(metrics, "rmse_after_transient_m", f"Cartesian RMSE, t >= {transient:g} s", "m"),
        _row(metrics, "rmse_undisturbed_m", "Cartesian RMSE, undisturbed", "m"),
        _row(metrics, "peak_error_m", "Peak Cartesian error", "m"),
    ]
    nv = max(len(m.get("joint_rmse_rad", [])) for m in metrics.values())
    rows += [_row(metrics, f"joint_rmse_rad[{j}]", f"{joint(j)} RMSE", "rad") for j in range(nv)]
    n_dist = max(len(m.get("disturbances", [])) for m in metrics.values())
    for d in range(n_dist):
        info = next(
            m["disturbances"][d] for m in metrics.values() if len(m.get("disturbances", [])) > d
        )
        name = f"D{d + 1} {info['point']} @ {info['onset_s']:.3f} s"
        rows.append(_row(metrics, f"disturbances[{d}].peak_error_m", f"{name}: peak error", "m"))
        rows.append(_row(metrics, f"disturbances[{d}].recovery_s", f"{name}: recovery", "s"))
    nt = max(len(m.get("tau_cmd_rms_nm", [])) for m in metrics.values())
    rows += [
        _row(metrics, f"tau_cmd_rms_nm[{j}]", f"{joint(j)} torque RMS", "N·m") for j in range(nt)
    ]
    # the effort guard rails (fdi.analysis.effort), for runs that carry them
    ne = max(len(m.get("effort", {}).get("saturation_share", [])) for m in metrics.values())
    for j in range(ne):
        at = _row(metrics, f"effort.saturation_share[{j}]", f"{joint(j)} at effort limit", "%")
        at["display"] = ["%", 100.0, 1]
        rows.append(at)
    for j in range(ne):
        flips = _row(metrics, f"effort.chatter_hz[{j}]", f"{joint(j)} sign changes at limit", "1/s")
        flips["display"] = ["1/s", 1.0, 0]
        rows.append(flips)
    return rows


def format_table(rows: list[dict[str, Any]], *, baseline: str | None = None) -> str:
    """Render comparison rows as an aligned text table.

    Args:
        rows: Rows from :func:`compare` or :func:`compare_metrics`.
        baseline: Column to compare the others against; adds one column
            ``vs <baseline>`` per other run with ``100 (x - x_base) / |x_base|`` %.

    Returns:
        The table, one line per row after a header, ending without a newline.
        ``-`` marks a missing value (for a recovery: not settled within its window).

    Raises:
        ConfigError: When ``baseline`` is not one of the columns.
    """
    if not rows:
        return ""
    names = list(rows[0]["values"])
    if baseline is not None and baseline not in names:
        raise ConfigError(f"unknown run {baseline!r}; valid: {', '.join(names)}", key="baseline")
    others = [n for n in names if n != baseline] if baseline is not None else []
    header = ["metric", *names, *(f"vs {baseline}" for _ in others)]
    if len(others) > 1:
        header[1 + len(names) :] = [f"{o} vs {baseline}" for o in others]
    body = []
    for row in rows:
        unit, scale, decimals = row.get("display") or _DISPLAY.get(row["unit"], (row["unit"], 1, 3))
        values = [row["values"].get(n) for n in names]
        cells = [f"{row['label']} ({unit})"]
        cells += [_MISSING if v is None else f"{v * scale:.{decimals}f}" for v in values]
        if baseline is not None:
            base = row["values"].get(baseline)
            cells += [_change(row["values"].get(o), base) for o in others]
        body.append(cells)
    widths = [max(len(r[c]) for r in [header, *body]) for c in range(len(header))]
    lines = [_line(header, widths), _line(["-" * w for w in widths], widths)]
    lines += [_line(cells, widths) for cells in body]
    return "\n".join(lines)


def build_report(
    runs: RunsLike, *, settings: MetricSettings | None = None, baseline: str | None = None
) -> dict[str, Any]:
    """Metrics and comparison table of several runs as one JSON-compatible dict.

    Returns:
        ``{"runs": [labels], "baseline": baseline, "settings": {...},
        "metrics": {label: tracking_metrics}, "table": rows, "notes": [str]}``;
        ``notes`` collects each run's ``metadata["notes"]`` (when a list of
        strings) and any status other than ``"ok"``.

    Raises:
        ConfigError: When ``runs`` is empty or ``baseline`` is not one of them.
    """
    named = named_runs(runs)
    if baseline is not None and baseline not in named:
        raise ConfigError(f"unknown run {baseline!r}; valid: {', '.join(named)}", key="baseline")
    s = settings if settings is not None else MetricSettings()
    metrics = {k: _metrics(r, s) for k, r in named.items()}
    notes: list[str] = []
    for label, run in named.items():
        extra = run.metadata.get("notes", [])
        if isinstance(extra, list):
            notes += [f"{label}: {note}" for note in extra if isinstance(note, str)]
        if run.status != "ok":
            notes.append(f"{label}: status {run.status}")
    return {
        "runs": list(named),
        "baseline": baseline,
        "settings": asdict(s),
        "metrics": metrics,
        "table": compare_metrics(metrics, joint_names=_joint_names(named)),
        "notes": notes,
    }


def format_report(report: Mapping[str, Any]) -> str:
    """Render a :func:`build_report` dict for the terminal: notes, then the table."""
    lines = [f"note: {n}" for n in report.get("notes", [])]
    if lines:
        lines.append("")
    lines.append(format_table(list(report["table"]), baseline=report.get("baseline")))
    return "\n".join(lines)


def write_report(
    runs: RunsLike,
    out_dir: str | Path,
    *,
    settings: MetricSettings | None = None,
    baseline: str | None = None,
) -> dict[str, Any]:
    """Build the report and write the figures of :func:`~fdi.analysis.figures.write_figures`.

    Returns:
        The :func:`build_report` dict with ``"figures"``: the written PNG paths as strings.
    """
    named = named_runs(runs)
    report = build_report(named, settings=settings, baseline=baseline)
    from fdi.analysis.figures import write_figures  # matplotlib, only when writing

    report["figures"] = [str(p) for p in write_figures(named, out_dir)]
    return report


def _joint_names(runs: Mapping[str, Run]) -> tuple[str, ...] | None:
    """The runs' joint names, when they all name the same joints (else ``None``)."""
    names = {run.joint_names for run in runs.values()}
    return names.pop() if len(names) == 1 else None


def _joint_labeller(names: Sequence[str] | None) -> Callable[[int], str]:
    """``j`` (from 0) -> the joint's label in a row: its URDF name, else ``"Joint j+1"``."""

    def label(j: int) -> str:
        return str(names[j]) if names is not None and j < len(names) else f"Joint {j + 1}"

    return label


def _metrics(run: Run, settings: MetricSettings | None) -> dict[str, Any]:
    """Tracking metrics, or only the status for a run without samples."""
    if run.n_steps == 0:
        return {"status": str(run.status)}
    m = tracking_metrics(run, settings=settings)
    if "effort" in run.metrics:  # judged where the run was made, with its effort limits
        m["effort"] = run.metrics["effort"]
    return m


def _row(metrics: Mapping[str, Mapping[str, Any]], key: str, label: str, unit: str) -> dict:
    """One table row: ``key`` looked up in every run's metrics."""
    return {
        "key": key,
        "label": label,
        "unit": unit,
        "values": {name: _lookup(m, key) for name, m in metrics.items()},
    }


def _lookup(metrics: Mapping[str, Any], key: str) -> float | None:
    """Value at a path like ``"disturbances[0].recovery_s"``, ``None`` if absent."""
    node: Any = metrics
    for part in key.split("."):
        name, _, index = part.partition("[")
        if not isinstance(node, Mapping) or name not in node:
            return None
        node = node[name]
        if index:
            i = int(index.rstrip("]"))
            if not isinstance(node, list) or i >= len(node):
                return None
            node = node[i]
    if node is None or isinstance(node, bool) or not isinstance(node, int | float):
        return None
    return float(node) if math.isfinite(node) else None


def _change(value: float | None, base: float | None) -> str:
    """Relative change in percent, or ``-`` when undefined."""
    if value is None or base is None or base == 0.0:
        return _MISSING
    return f"{100.0 * (value - base) / abs(base):+.1f}%"


def _line(cells: list[str], widths: list[int]) -> str:
    """Label left-aligned, numbers right-aligned."""
    first = cells[0].ljust(widths[0])
    rest = [c.rjust(w) for c, w in zip(cells[1:], widths[1:], strict=True)]
    return "  ".join([first, *rest]).rstrip()
