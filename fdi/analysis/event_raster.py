"""The event panel of a run's residual figure: what happened, and what the diagnosis saw.

Rows, top to bottom: one per joint with its ground-truth fault windows (from
``run.labels``, annotated with the fault type), one per detector with its
detections (coloured by joint, black for "all joints", a cross for a false alarm)
and one of isolations annotated with class, joint and confidence. Consecutive
isolations of the same class and joint share one label (``×N``); once the axis
limits are final, :func:`declutter` hides the labels outside them and any label
that would overlap one drawn before it (the markers stay).
"""

from __future__ import annotations

from matplotlib.axes import Axes
from matplotlib.text import Annotation

from fdi.analysis.residual_series import (
    FaultWindow,
    _diagnosis_meta,
    _false_alarms,
)
from fdi.records import NO_JOINT, Run

__all__ = ["RASTER_LABEL_GID", "declutter", "event_raster"]

#: gid of the raster's text labels (fault types and isolations).
RASTER_LABEL_GID = "raster_label"


def event_raster(ax: Axes, run: Run, windows: list[FaultWindow], detectors: list[str]) -> None:
    """Draw the raster on ``ax``: rows, top to bottom, as in the module docstring."""
    truth = run.labels is not None or bool(windows)  # a recording has none: no fault lanes
    faults = [f"fault {name}" for name in run.joint_names] if truth else []
    rows = faults + detectors + ["isolation"]
    ys = {row: float(len(rows) - 1 - i) for i, row in enumerate(rows)}
    note = {
        "textcoords": "offset points",
        "va": "center",
        "fontsize": "x-small",
        "clip_on": True,
        "gid": RASTER_LABEL_GID,
    }
    for w in windows:
        y, color = ys[f"fault {run.joint_names[w.joint - 1]}"], f"C{w.joint - 1}"
        ax.broken_barh(
            [(w.onset, w.end - w.onset)],
            (y - 0.35, 0.7),
            facecolors=color,
            edgecolors=color,
            lw=0.8,
            gid=f"truth_{w.joint}",
        )
        ax.annotate(w.fault_type, (w.onset, y), xytext=(3, 0), **note)  # type: ignore[arg-type]
    false = _false_alarms(run)
    isolations: list[tuple[float, str, int]] = []  # (time, label, count)
    index = {name: j for j, name in enumerate(run.joint_names)}
    for e in run.events:
        color = "k" if e.joint is None else f"C{index.get(e.joint, 0)}"
        if e.kind == "detection" and e.detector is not None and e.detector in ys:
            name = e.detector
            miss = (round(e.time, 6), name) in false
            ax.plot(
                [e.time],
                [ys[name]],
                marker="x" if miss else "|",
                ms=8 if miss else 13,
                mew=2.0,
                color=color,
                ls="none",
                gid=f"detection_{name}",
            )
        elif e.kind == "isolation":
            y = ys["isolation"]
            ax.plot([e.time], [y], marker="D", ms=6, color=color, ls="none", gid="isolation")
            key = f"{e.channel or NO_JOINT} {e.joint or NO_JOINT}"
            if isolations and isolations[-1][1].startswith(f"{key} ("):
                isolations[-1] = (*isolations[-1][:2], isolations[-1][2] + 1)
            else:
                isolations.append((e.time, f"{key} ({e.value:.2f})", 1))
    for time, text, count in isolations:
        label = text if count == 1 else f"{text} ×{count}"
        ax.annotate(label, (time, ys["isolation"]), xytext=(5, 0), **note)  # type: ignore[arg-type]
    primary = str(_diagnosis_meta(run).get("primary", ""))
    ax.set_yticks([ys[row] for row in rows])
    ax.set_yticklabels([f"{row} (primary)" if row == primary else row for row in rows])
    ax.set_ylim(-0.7, len(rows) - 0.3)
    if truth:
        ax.set_title("Events: ground truth, detections (| on a fault, x false alarm), isolations")
    else:
        ax.set_title("Events: detections and isolations (no fault labels: none is graded)")


def declutter(ax: Axes) -> int:
    """Hide the raster labels of ``ax`` outside its x limits or overlapping an earlier one.

    Labels are taken in time order; one is kept when its box, as drawn, overlaps
    no label kept before it. Call it once the figure's layout and limits are final.

    Returns:
        The number of labels hidden.
    """
    fig = ax.get_figure()
    if fig is None:
        return 0
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    lo, hi = sorted(ax.get_xlim())
    labels = [
        c
        for c in ax.get_children()
        if isinstance(c, Annotation) and c.get_gid() == RASTER_LABEL_GID
    ]
    labels.sort(key=lambda a: float(a.xy[0]))
    kept: list = []
    hidden = 0
    for a in labels:
        box = a.get_window_extent(renderer)
        inside = lo <= float(a.xy[0]) <= hi
        if not inside or any(box.overlaps(k) for k in kept):
            a.set_visible(False)
            hidden += 1
        else:
            kept.append(box)
    return hidden
