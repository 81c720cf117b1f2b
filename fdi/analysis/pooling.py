"""Pooling the scores of many runs into the figures of a detection benchmark.

:func:`aggregate` groups the fault entries scored by
:func:`fdi.analysis.scoring.diagnosis_metrics` (per detector, fault class and
size, say) and gives per group the detection rate, the delays, the isolation
accuracies and the false-alarm rate of the matching fault-free runs.
:func:`size_at` (:func:`fdi.analysis.intervals.size_at`, the one MDF definition)
reads the size at a detection probability off a size grid; the exact interval of a
false-alarm rate is :func:`fdi.detect.rates.poisson_interval`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from fdi.analysis.intervals import size_at
from fdi.errors import ConfigError
from fdi.records import NO_JOINT

__all__ = ["aggregate", "size_at"]

_HOUR = 3600.0


def aggregate(
    per_run: Sequence[Mapping[str, Any]],
    *,
    by: Sequence[str] = ("detector", "fault_class", "size"),
) -> list[dict[str, Any]]:
    """Pool per-run diagnosis metrics into campaign figures, one row per group.

    Each fault entry of each run falls into the group of its values of ``by``,
    looked up in the run's top-level dict first, then in the entry (so
    ``detector`` is the run's scored detector, not the entry's first to fire, and
    ``fault_class`` comes from the entry; a caller may add keys, e.g. a relative
    ``size`` level to the entries or a ``scenario`` to the run). Per group:

    * ``detection_rate = n_detected / n_faults``;
    * ``median_delay`` and ``p95_delay``: ``np.median`` and ``np.percentile(.., 95)``
      (linear interpolation) of the detected faults' delays, s;
    * ``joint_accuracy``: joint-correct faults over the detected faults that have
      a single joint; ``class_accuracy``: class-correct over detected faults (a
      detected fault left unisolated counts as wrong);
    * ``false_alarms_per_hour``: the false alarms of the fault-free runs (runs
      with no fault) that agree with the group on every key of ``by`` they have
      at top level, over their total duration: ``sum count / sum duration * 3600``
      (a run's ``duration``, s, or for the metrics a run stores, ``run.metrics``,
      its ``duration_s``).

    Fault-free runs also give rows of their own (their keys not found at top
    level are ``None``, their fault figures ``None``).

    Args:
        per_run: Results of :func:`~fdi.analysis.scoring.diagnosis_metrics`, or the
            ``metrics`` of simulated runs (:attr:`fdi.records.Run.metrics`), which
            hold the same keys.
        by: Keys to group by.

    Returns:
        Rows with the ``by`` keys and ``n_faults``, ``n_detected``,
        ``detection_rate``, ``median_delay``, ``p95_delay``, ``n_isolated``,
        ``joint_accuracy``, ``class_accuracy``, ``n_fault_free_runs``,
        ``fault_free_hours``, ``false_alarms``, ``false_alarms_per_hour``;
        sorted by their keys; ``None`` wherever a figure has no data.
    """
    keys = tuple(by)
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    free_runs: list[tuple[dict[str, Any], Mapping[str, Any]]] = []
    for run in per_run:
        entries = run.get("diagnosis", [])
        if not entries:
            top = {k: run[k] for k in keys if k in run}
            free_runs.append((top, run))
            groups.setdefault(tuple(top.get(k) for k in keys), [])
        for e in entries:
            value = tuple(run[k] if k in run else e.get(k) for k in keys)
            groups.setdefault(value, []).append(e)

    rows = []
    for value, entries in groups.items():
        row: dict[str, Any] = dict(zip(keys, value, strict=True))
        row.update(_fault_figures(entries))
        match = [r for top, r in free_runs if all(row[k] == v for k, v in top.items())]
        count = sum(int(r["false_alarms"]["count"]) for r in match)
        seconds = sum(_duration(r) for r in match)
        row["n_fault_free_runs"] = len(match)
        row["fault_free_hours"] = seconds / _HOUR if match else None
        row["false_alarms"] = count if match else None
        row["false_alarms_per_hour"] = count / seconds * _HOUR if seconds > 0 else None
        rows.append(row)
    rows.sort(key=lambda r: tuple(_order(r[k]) for k in keys))
    return rows


def _duration(run: Mapping[str, Any]) -> float:
    """Length of a scored run, s: ``duration`` of a score, ``duration_s`` of a run's metrics."""
    for key in ("duration", "duration_s"):
        if key in run:
            return float(run[key])
    raise ConfigError(
        "a fault-free run needs its length in s for the false-alarm rate; its keys are "
        f"{sorted(run)}, expected 'duration' (a diagnosis_metrics score) or 'duration_s' "
        "(a Run's metrics)",
        key="per_run",
    )


def _order(x: Any) -> tuple[int, float, str]:
    """Sort key of a group value: ``None`` first, then numbers by value, then strings."""
    if x is None:
        return (0, 0.0, "")
    if isinstance(x, int | float) and not isinstance(x, bool):
        return (1, float(x), "")
    return (2, 0.0, str(x))


def _fault_figures(entries: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Detection, delay and isolation figures of a group of fault entries."""
    n = len(entries)
    found = [e for e in entries if e["detected"]]
    delays = np.array([e["delay"] for e in found], dtype=np.float64)
    single = [e for e in found if e["joint"] not in (None, NO_JOINT)]
    return {
        "n_faults": n,
        "n_detected": len(found),
        "detection_rate": len(found) / n if n else None,
        "median_delay": float(np.median(delays)) if delays.size else None,
        "p95_delay": float(np.percentile(delays, 95)) if delays.size else None,
        "n_isolated": sum(e["isolated_class"] is not None for e in found),
        "joint_accuracy": (
            sum(e["joint_correct"] is True for e in single) / len(single) if single else None
        ),
        "class_accuracy": (
            sum(e["class_correct"] is True for e in found) / len(found) if found else None
        ),
    }
