"""The table of scores ``fdi run`` prints: per run, each injected fault and what was found."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from fdi.records import NO_JOINT, joint_label

__all__ = ["diagnosis_rows", "format_diagnosis"]

_COLUMNS = (
    ("run", "run"),
    ("fault", "fault"),
    ("joint", "joint"),
    ("onset_s", "onset s"),
    ("detected", "detected"),
    ("in_time", "in time"),
    ("delay_ms", "delay ms"),
    ("detector", "by"),
    ("isolated", "isolated as"),
    ("confidence", "confidence"),
    ("right", "right"),
    ("late", "late alarms"),
    ("blind_s", "blind s"),
)


def _yes(x: Any) -> str:
    return "-" if x is None else ("yes" if x else "no")


def _joint(run: Any, j: str | int | None) -> str:
    """A diagnosis entry's joint by its URDF name (``"none"`` for no single joint)."""
    return joint_label(run.joint_names, j)


def diagnosis_rows(runs: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One row per injected fault of each run (name -> :class:`~fdi.records.Run`).

    Each row: ``run``, ``fault`` (type), ``joint`` (URDF name, ``"none"`` for a fault
    of no single joint), ``onset_s``, ``detected``, ``delay_ms``, ``detector``,
    ``isolated`` (``"<class> <joint>"``, ``"<class>"`` for no single joint; ``"not
    isolated"`` for a detected fault the isolator named nothing for, ``"n/a"`` for
    an undetected one), ``confidence`` (the class's score, ``"low 0.31"`` when the
    isolation was low confidence, :mod:`fdi.isolate.confidence`; ``"-"`` when not
    isolated), ``right`` (joint and class right, ``"n/a"`` when not
    isolated), ``late`` (alarms after the fault's end, not detections), ``in_time``
    (detected within the deadline, :data:`~fdi.analysis.scoring.DEADLINE_S`),
    ``blind_s`` (time in alarm from its onset to the re-base after it, s), and
    the run's ``false_alarms`` count and rate.
    """
    rows = []
    for name, run in runs.items():
        entries: Sequence[dict[str, Any]] = run.metrics.get("diagnosis", [])
        fa = run.metrics.get("false_alarms", {})
        for e in entries:
            iso = "not isolated" if e.get("detected") else "n/a"
            if e.get("isolated_class") is not None:
                j = _joint(run, e.get("isolated_joint"))
                iso = f"{e['isolated_class']} {j}" if j != NO_JOINT else str(e["isolated_class"])
            conf = "-"
            if e.get("isolated_class") is not None and e.get("confidence") is not None:
                conf = ("low " if e.get("low_confidence") else "") + f"{e['confidence']:.2f}"
            right = "n/a"
            if e.get("class_correct") is not None:
                jc = e.get("joint_correct")
                right = f"class {_yes(e['class_correct'])}, joint {_yes(jc)}"
            delay = e.get("delay")
            rows.append(
                {
                    "run": name,
                    "fault": e["type"],
                    "joint": _joint(run, e.get("joint")),
                    "onset_s": f"{e['onset']:.3f}",
                    "detected": _yes(e["detected"]),
                    "in_time": _yes(e.get("in_time")) if e.get("detected") else "-",
                    "delay_ms": "-" if delay is None else f"{1000.0 * delay:.0f}",
                    "detector": e.get("detector") or "-",
                    "isolated": iso,
                    "confidence": conf,
                    "right": right,
                    "late": e.get("n_late", 0),
                    "blind_s": "-" if e.get("blind_s") is None else f"{e['blind_s']:.3g}",
                    "false_alarms": fa.get("count", 0),
                    "false_alarms_per_hour": fa.get("rate_per_hour", 0.0),
                }
            )
    return rows


def format_diagnosis(runs: Mapping[str, Any]) -> str:
    """The diagnosis table as aligned text, then one false-alarm line per run.

    Returns ``""`` when no run was diagnosed.
    """
    diagnosed = {n: r for n, r in runs.items() if "false_alarms" in r.metrics}
    if not diagnosed:
        return ""
    rows = diagnosis_rows(diagnosed)
    lines = []
    if rows:
        cells = [[str(r[k]) for k, _ in _COLUMNS] for r in rows]
        heads = [h for _, h in _COLUMNS]
        widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(heads)]
        lines.append("  ".join(h.ljust(w) for h, w in zip(heads, widths, strict=True)))
        lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in cells]
    else:
        lines.append("no faults injected")
    for name, run in diagnosed.items():
        fa = run.metrics["false_alarms"]
        primary = run.metrics.get("detector", "?")
        rate = fa.get("rate_per_hour")
        per_hour = "no fault-free time" if rate is None else f"{rate:.3g} per hour"
        lines.append(
            f"{name}: {fa['count']} false alarm(s) by {primary} or the validity check "
            f"({per_hour} of fault-free operation)"
        )
    return "\n".join(line.rstrip() for line in lines)
