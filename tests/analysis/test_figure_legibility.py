"""Figures a reader can use: shaded windows, units, distinct runs, lanes, no overlapping labels."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from factories import make_run
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from fdi.analysis import (
    diagnosis_figure,
    gains_figure,
    paths_figure,
    torques_figure,
    tracking_error_figure,
)
from fdi.analysis._canvas import shaded_windows
from fdi.analysis.adaptation_figures import adaptation_figure
from fdi.analysis.event_raster import RASTER_LABEL_GID
from fdi.faults import FaultType, fault_kind
from fdi.records import Event, Run

DT, N = 1e-3, 3000
FAULTS = ((1, 1000, 1500, FaultType.ACTUATOR_BIAS), (2, 2000, 2400, FaultType.SENSOR_BIAS))
DISTURBANCES = (("actuator", 0.3, 0.35), ("sensor", 0.6, 0.65))
DETECTORS = ("threshold", "cusum", "glr", "chi2")
UNIT = re.compile(r"\((.+)\)\s*$")  # "quantity (unit)", the unit may nest


def _run(name: str, controller: str, scale: float) -> Run:
    t = np.arange(N) * DT
    rng = np.random.default_rng(len(name))
    labels = np.zeros((N, 2), dtype=np.int8)
    events = []
    for joint, a, b, kind in FAULTS:
        labels[a:b, joint - 1] = fault_kind(kind).code
        spec = f"{kind}:joint={joint},t={a * DT},size=1"
        events += [
            Event(a * DT, "fault_onset", f"joint{joint}", 1.0, spec, channel=kind),
            Event(b * DT, "fault_end", f"joint{joint}", 0.0, spec, channel=kind),
        ]
    for point, on, off in DISTURBANCES:
        events += [
            Event(on, "disturbance_onset", "joint1", 0.01, point, channel=point),
            Event(off, "disturbance_end", "joint1", 0.0, point, channel=point),
        ]
    for k, det in enumerate(DETECTORS):
        events.append(
            Event(1.002 + 0.001 * k, "detection", "joint1", 9.0, f"{det}: 9 > 1", detector=det)
        )
    # a burst of isolations 5 ms apart: their labels would sit on top of each other
    for k in range(12):
        cls, joint = ("actuator", 1) if k % 3 else ("sensor", 2)
        events.append(
            Event(
                1.03 + 0.005 * k,
                "isolation",
                f"joint{joint}",
                0.5 + 0.01 * k,
                f"{cls} on joint {joint}",
                channel=cls,
            )
        )
    events.sort(key=lambda e: e.time)
    err = scale * 1e-3 * np.stack([np.sin(t), np.cos(t)], axis=1)
    ee = np.stack([0.3 * np.cos(t), np.zeros(N), 0.7 * np.sin(t)], axis=1)
    gains = np.ones((N, 2, 3)) * np.array([300.0, 50.0, 20.0])
    if controller != "pid":
        gains = gains + 1e3 * np.abs(err)[:, :, None]
    metadata = {
        "dt": DT,
        "scenario": {"controller": {"kind": controller}},
        "diagnosis": {
            "primary": "cusum",
            "momentum_gain": 100.0,
            "chi2_window": 10,
            "detectors": {
                d: {"threshold": [5.0] * 4, "offset": [0.0] * 4, "scale": [1.0] * 4}
                for d in DETECTORS
            },
        },
    }
    return make_run(
        t,
        name=name,
        ee_pos=ee + np.pad(err, ((0, 0), (0, 1))),
        ee_ref=ee,
        tau_cmd=10.0 * err,
        gains=gains,
        events=events,
        metadata=metadata,
        metrics={"false_alarms": {"count": 0, "times": [], "joints": [], "detectors": []}},
        labels=labels,
        residual=rng.normal(0.0, 0.1, (N, 2)),
        d_hat=rng.normal(0.0, 0.1, (N, 2)),
        d_std=np.full((N, 2), 0.01),
        nis=rng.chisquare(2, N),
    )


@pytest.fixture(scope="module")
def runs() -> dict[str, Run]:
    return {
        "fuzzy": _run("paper-fuzzy", "fuzzy_pid", 1.0),
        "fixed": _run("paper-fixed", "pid", 1.0),
    }


@pytest.fixture(scope="module")
def figures(runs) -> dict[str, Figure]:
    return {
        "tracking_error": tracking_error_figure(runs),
        "torques": torques_figure(runs),
        "gains": gains_figure(runs),
        "adaptation": adaptation_figure(runs),
        "diagnosis": diagnosis_figure(runs["fuzzy"]),
        "diagnosis_zoom": diagnosis_figure(runs["fuzzy"], span=(0.9, 1.6)),
    }


def _span_count(ax: Axes, prefix: str) -> int:
    return sum(
        1
        for p in ax.patches
        if isinstance(p, Rectangle) and str(p.get_gid() or "").startswith(prefix)
    )


def test_the_windows_to_shade_are_the_labels_and_the_disturbances(runs) -> None:
    w = shaded_windows(runs["fuzzy"])
    faults = [(x.key, x.onset, x.end) for x in w if x.kind == "fault"]
    assert faults == [(j, a * DT, b * DT) for j, a, b, _ in FAULTS]
    assert [(x.key, x.onset, x.end) for x in w if x.kind == "disturbance"] == list(DISTURBANCES)


def test_a_run_without_labels_shades_its_fault_events(runs) -> None:
    import dataclasses

    bare = dataclasses.replace(runs["fuzzy"], labels=None)
    faults = [(x.key, x.onset, x.end) for x in shaded_windows(bare) if x.kind == "fault"]
    assert faults == [(j, a * DT, b * DT) for j, a, b, _ in FAULTS]


@pytest.mark.parametrize("name", ["tracking_error", "torques", "gains", "adaptation", "diagnosis"])
def test_every_time_axis_shades_every_fault_and_disturbance(figures, name) -> None:
    for ax in figures[name].axes:
        assert _span_count(ax, "fault_") == len(FAULTS), (name, ax.get_title())
        assert _span_count(ax, "disturbance_") == len(DISTURBANCES), (name, ax.get_title())


def test_a_zoom_shades_only_what_it_shows(figures) -> None:
    for ax in figures["diagnosis_zoom"].axes:
        assert _span_count(ax, "fault_") == 1  # the first fault; the second starts at 2 s
        assert _span_count(ax, "disturbance_") == 0


@pytest.mark.parametrize(
    "name", ["tracking_error", "torques", "gains", "adaptation", "diagnosis", "paths"]
)
def test_every_axis_has_a_unit(runs, figures, name) -> None:
    fig = paths_figure(runs) if name == "paths" else figures[name]
    for ax in fig.axes:
        categorical = all(t.get_text() for t in ax.get_yticklabels()) and ax.get_yticks().size > 0
        if not (categorical and ax.get_ylabel() == ""):  # the raster's lanes are named rows
            assert UNIT.search(ax.get_ylabel()), (name, ax.get_ylabel())
        shown = any(t.get_visible() and t.get_text() for t in ax.get_xticklabels())
        if ax.get_xlabel() or shown:
            assert UNIT.search(ax.get_xlabel()), (name, ax.get_xlabel())
    assert any(ax.get_xlabel() for ax in fig.axes)


@pytest.mark.parametrize("build", [tracking_error_figure, torques_figure, gains_figure])
def test_the_fixed_pid_is_dashed_over_the_solid_fuzzy_one(runs, build) -> None:
    fig = build(runs)
    ax = fig.axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    fuzzy, fixed = lines["fuzzy"], lines["fixed"]
    assert fixed.get_linestyle() == "--"
    assert fuzzy.get_linestyle() == "-"
    # dashes on top: where the two coincide the solid line shows through the gaps
    assert fixed.get_zorder() > fuzzy.get_zorder()
    assert fuzzy.get_color() != fixed.get_color()


def test_the_raster_has_one_lane_per_joint_detector_and_isolation(figures, runs) -> None:
    raster = figures["diagnosis"].axes[-1]
    lanes = [t.get_text() for t in raster.get_yticklabels()]
    assert lanes == [
        "fault joint1",  # the runs name no joints: Run.joint_names numbers them
        "fault joint2",
        *[f"{d} (primary)" if d == "cusum" else d for d in DETECTORS],
        "isolation",
    ]
    for k, det in enumerate(DETECTORS):  # each detection in its detector's lane
        (line,) = [ln for ln in raster.get_lines() if ln.get_gid() == f"detection_{det}"]
        assert float(line.get_ydata()[0]) == len(lanes) - 3 - k


def test_a_run_without_labels_has_no_fault_lanes(runs) -> None:
    """A recording knows no ground truth: the raster grades nothing and draws no fault lane."""
    fuzzy = runs["fuzzy"]
    unlabelled = dataclasses.replace(fuzzy, labels=None)
    raster = diagnosis_figure(unlabelled).axes[-1]
    lanes = [t.get_text() for t in raster.get_yticklabels()]
    assert lanes == [*[f"{d} (primary)" if d == "cusum" else d for d in DETECTORS], "isolation"]
    assert "no fault labels" in raster.get_title()
    assert not [p for p in raster.patches if str(p.get_gid()).startswith("truth_")]


@pytest.mark.parametrize("name", ["diagnosis", "diagnosis_zoom"])
def test_no_two_visible_raster_labels_overlap_after_a_draw(figures, name) -> None:
    fig = figures[name]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    raster = fig.axes[-1]
    texts = [t for t in raster.texts if t.get_gid() == RASTER_LABEL_GID]
    shown = [t for t in texts if t.get_visible()]
    assert len(shown) >= 2 and len(shown) < len(texts)  # some kept, the crowded ones hidden
    boxes = [t.get_window_extent(renderer) for t in shown]
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not boxes[i].overlaps(boxes[j]), (shown[i].get_text(), shown[j].get_text())
    # repeated isolations of one class and joint share a label
    assert any("×" in t.get_text() for t in texts)


@pytest.mark.parametrize(
    "name", ["tracking_error", "torques", "gains", "adaptation", "diagnosis", "paths"]
)
def test_legends_sit_outside_every_axis(runs, figures, name) -> None:
    fig = paths_figure(runs) if name == "paths" else figures[name]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert legends
    for legend in legends:
        box = legend.get_window_extent(renderer)
        for ax in fig.axes:
            assert not box.overlaps(ax.get_window_extent(renderer)), (name, ax.get_title())
        fig_box = fig.bbox
        assert box.x1 <= fig_box.x1 + 1 and box.y0 >= fig_box.y0 - 1  # and inside the figure
