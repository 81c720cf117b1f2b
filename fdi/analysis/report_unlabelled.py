"""The report of runs without fault labels: their alarms counted, their diagnosis drawn.

A run log whose metadata has no ``scenario`` (a recording diagnosed by
``fdi diagnose``: nobody knows its ground truth) is *unlabelled*. Scoring it
as fault-free would count a real fault's alarms as false alarms, and as faulty
would invent a fault, so the report does neither. What can be known without
labels:

- ``alarms.csv``: per run, per detector and joint, the number of detections and
  the times of the first and last; per isolated class and joint, the number of
  isolations (``detector`` is the primary detector that triggered them); the
  run's duration, and how many alarms fall in its declared fault-free part;
- the run's diagnosis figure (:func:`~fdi.analysis.residual_figures.diagnosis_figure`:
  residuals against thresholds, and the events), as PNG and SVG;
- what cannot be computed (:data:`NOT_SCORED`) and why, in ``summary.json``.

A recording diagnosed with ``--nominal-until T`` records ``nominal_until_s = T``
in ``metadata["diagnosis"]``: ``[0, T)`` was declared fault-free and calibrated
on, so its alarms (``in_sample``; none when the detectors watch from ``T``) are
in-sample and give no held-out false-alarm rate.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from fdi.analysis.joint_order import joint_order
from fdi.records import NO_JOINT, Run

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["ALARM_COLUMNS", "MAX_FIGURES", "NOT_SCORED", "alarm_rows", "is_labelled", "run_info"]

#: Columns of ``alarms.csv``.
ALARM_COLUMNS = [
    "run", "log", "kind", "detector", "fault_class", "joint", "count", "first_s", "last_s",
    "in_sample", "duration_s",
]  # fmt: skip
#: Unlabelled runs drawn (one diagnosis figure each); the others are listed only.
MAX_FIGURES = 12
#: What a run without fault labels cannot give.
NOT_SCORED = (
    "detection probability",
    "detection delays",
    "false alarms per hour",
    "ROC",
    "AUROC",
    "minimum detectable faults",
    "isolation confusion",
)


def is_labelled(run: Run) -> bool:
    """Whether the run knows its faults (a simulated run: its scenario is in the metadata)."""
    return "scenario" in run.metadata


def not_computed(n_runs: int) -> str:
    """The ``summary["not_computed"]`` entry for ``n_runs`` unlabelled runs."""
    return (
        f"{', '.join(NOT_SCORED)} of the {n_runs} run(s) without fault labels (e.g. a "
        "diagnosed recording, whose ground truth is unknown): their alarms are counted in "
        "alarms.csv, not scored as detections or false alarms"
    )


def run_info(run: Run) -> dict[str, Any]:
    """A line of ``summary["unlabelled"]``: name, file, duration and calibration of the run."""
    diag = run.metadata.get("diagnosis") or {}
    dt = float(run.metrics.get("dt_s", run.metadata.get("dt", 0.0)) or 0.0)
    until = diag.get("nominal_until_s")
    return {
        "run": run.name,
        "log": str(run.path) if run.path is not None else "",
        "duration_s": _duration(run),
        "detections": sum(e.kind == "detection" for e in run.events),
        "isolations": sum(e.kind == "isolation" for e in run.events),
        "nominal": diag.get("nominal"),
        "nominal_until_s": None if until is None else float(until),
        "watched_from_s": float(diag.get("warmup_steps", 0)) * dt,
    }


def alarm_rows(run: Run) -> list[dict[str, Any]]:
    """The rows of ``alarms.csv`` for one run (its events, see the module docstring)."""
    diag = run.metadata.get("diagnosis") or {}
    until = diag.get("nominal_until_s")
    groups: dict[tuple[str, str, str, str], list[float]] = {}
    for e in run.events:
        joint = e.joint or NO_JOINT
        if e.kind == "detection":
            key = ("detection", e.detector or "", "", joint)
        elif e.kind == "isolation":
            key = ("isolation", str(diag.get("primary", "")), e.channel or NO_JOINT, joint)
        else:
            continue
        groups.setdefault(key, []).append(float(e.time))
    rows = []
    rank = {j: i for i, j in enumerate(joint_order(run.joint_names, (k[3] for k in groups)))}
    # by kind, detector, class, then the joint in the robot's order ("none" last)
    for (kind, det, cls, joint), times in sorted(
        groups.items(), key=lambda kv: (*kv[0][:3], rank[kv[0][3]])
    ):
        rows.append(
            dict(
                run=run.name, log=str(run.path or ""), kind=kind, detector=det,
                fault_class=cls, joint=joint, count=len(times), first_s=min(times),
                last_s=max(times),
                in_sample=sum(t < until for t in times) if until is not None else 0,
                duration_s=_duration(run),
            )
        )  # fmt: skip
    return rows


def alarms_table(rows: list[dict[str, Any]]) -> pd.DataFrame:
    """``alarms.csv`` of every unlabelled run (joint ``"none"``: no single joint)."""
    import pandas as pd

    return pd.DataFrame(rows, columns=ALARM_COLUMNS)


def write_figure(run: Run, stem: Path) -> tuple[Path, Path]:
    """The run's diagnosis figure as ``<stem>.png`` and ``<stem>.svg``."""
    from fdi.analysis.report_figures import save_figure
    from fdi.analysis.residual_figures import diagnosis_figure

    return save_figure(diagnosis_figure(run, label=f"{run.name} (no fault labels)"), stem)


def _duration(run: Run) -> float:
    d = run.metrics.get("duration_s")
    if d is not None:
        return float(d)
    return float(run.t[-1] - run.t[0]) if run.n_steps > 1 else 0.0
