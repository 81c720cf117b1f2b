from __future__ import annotations

import dataclasses
import warnings

import matplotlib.image as mpimg
import numpy as np
import pytest
from factories import make_run
from matplotlib.collections import FillBetweenPolyCollection, PolyCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle

import fdi
from fdi.analysis import FIGURE_FILES, write_figures
from fdi.analysis.residual_figures import diagnosis_figure, write_diagnosis_figures, zoom_span
from fdi.analysis.residual_series import chi2_statistic, fault_windows, has_diagnosis
from fdi.errors import ConfigError
from fdi.faults import FaultType, fault_kind
from fdi.records import Event, Run

DT = 1e-3
N = 3000
ON, OFF = 1000, 1500  # actuator bias on joint 2 over steps [1000, 1500)
H_CHI2 = 101.7
OFFSET, SCALE = 0.2, 0.9  # chi2 NIS offset and scale
WINDOW = 20
BAND = ([4.0, 4.0], [0.01, -0.02], [0.1, 0.02])  # threshold detector h, offset, scale


def synthetic_run(name: str = "synthetic") -> Run:
    """3 s, 2 joints; a 0.5 s actuator bias on joint 2, its detections and isolation."""
    rng = np.random.default_rng(3)
    t = np.arange(N) * DT
    labels = np.zeros((N, 2), dtype=np.int8)
    labels[ON:OFF, 1] = fault_kind(FaultType.ACTUATOR_BIAS).code
    residual = rng.normal(0.0, [0.1, 0.02], (N, 2))
    residual[ON:OFF, 1] += 5.0
    d_hat = residual * 0.5
    d_std = np.full((N, 2), [0.01, 0.004])
    d_std[0] = [300.0, 90.0]  # the prior
    nis = rng.chisquare(2, N)
    nis[ON:OFF] += 400.0
    nis[7] = np.nan
    fault = "actuator_bias:joint=2,t=1.0,duration=0.5,size=5.0"
    events = [
        Event(1.0, "fault_onset", "joint2", 5.0, fault, channel="actuator_bias"),
        Event(1.002, "detection", "joint2", 40.0, "cusum: 40 > 6.3", detector="cusum"),
        Event(1.003, "detection", None, 900.0, "chi2: 900 > 101.7", detector="chi2"),
        Event(1.052, "isolation", "joint2", 0.47, "actuator on joint 2", channel="actuator"),
        Event(1.5, "fault_end", "joint2", 0.0, fault, channel="actuator_bias"),
        Event(2.5, "detection", "joint1", 30.0, "glr: 30 > 24", detector="glr"),
    ]
    h, off, sc = BAND
    metadata = {
        "dt": DT,
        "joint_names": ["shoulder", "elbow"],
        "diagnosis": {
            "primary": "cusum",
            "momentum_gain": 100.0,
            "chi2_window": WINDOW,
            "detectors": {
                "threshold": {"threshold": h + h, "offset": off + off, "scale": sc + sc},
                "cusum": {"threshold": [6.3] * 4, "offset": [0.0] * 4, "scale": [1.0] * 4},
                "glr": {"threshold": [24.0] * 4, "offset": [0.0] * 4, "scale": [1.0] * 4},
                "chi2": {"threshold": [H_CHI2], "offset": [OFFSET], "scale": [SCALE]},
            },
        },
    }
    metrics = {
        "diagnosis": [
            {
                "type": "actuator_bias",
                "joint": "elbow",
                "onset": 1.0,
                "detected": True,
                "delay": 0.002,
                "detector": "cusum",
                "isolated_class": "actuator",
                "isolated_joint": "elbow",
            }
        ],
        "false_alarms": {"count": 1, "times": [2.5], "joints": ["shoulder"], "detectors": ["glr"]},
        "detectors": {"validity": {"detected": [False], "delay": [None], "false_alarms": 0}},
    }
    ee = np.stack([0.3 * np.cos(t), np.zeros(N), 0.7 * np.sin(t)], axis=1)
    return make_run(
        t,
        name=name,
        ee_pos=ee,
        ee_ref=ee.copy(),
        events=events,
        metadata=metadata,
        metrics=metrics,
        labels=labels,
        residual=residual,
        d_hat=d_hat,
        d_std=d_std,
        nis=nis,
    )


@pytest.fixture(scope="module")
def run() -> Run:
    return synthetic_run()


def _spans(ax, gid: str) -> list[tuple[float, float]]:
    return [
        (p.get_x(), p.get_x() + p.get_width())
        for p in ax.patches
        if isinstance(p, Rectangle) and p.get_gid() == gid
    ]


def _markers(ax, gid: str) -> list[tuple[float, str]]:
    return [
        (float(ln.get_xdata()[0]), str(ln.get_marker()))
        for ln in ax.get_lines()
        if ln.get_gid() == gid
    ]


def test_fault_windows_follow_the_labels(run):
    (w,) = fault_windows(run)
    assert (w.joint, w.fault_type, w.start_step, w.stop_step) == (
        2,
        FaultType.ACTUATOR_BIAS,
        ON,
        OFF,
    )
    assert (w.onset, w.end) == pytest.approx((ON * DT, OFF * DT))
    # labels read back from a log are float64; a label lasting to the end ends at t[-1] + dt
    labels = run.labels.astype(np.float64)
    labels[2500:, 0] = fault_kind(FaultType.SENSOR_BIAS).code
    w1, w2 = fault_windows(dataclasses.replace(run, labels=labels))
    assert (w2.joint, w2.fault_type, w2.start_step, w2.stop_step) == (
        1,
        FaultType.SENSOR_BIAS,
        2500,
        N,
    )
    assert w2.end == pytest.approx(N * DT)
    assert w1 == fault_windows(run)[0]


def test_fault_windows_split_where_the_label_changes(run):
    labels = run.labels.copy()
    labels[1200:OFF, 1] = fault_kind(FaultType.FRICTION).code
    a, b = fault_windows(dataclasses.replace(run, labels=labels))
    assert (a.fault_type, a.start_step, a.stop_step) == (FaultType.ACTUATOR_BIAS, ON, 1200)
    assert (b.fault_type, b.start_step, b.stop_step) == (FaultType.FRICTION, 1200, OFF)


def test_fault_windows_reject_unknown_codes(run):
    labels = run.labels.copy()
    labels[5, 0] = 99
    with pytest.raises(
        ConfigError,
        match=r"labels\[5, 0\]: run 'synthetic': label code 99 names no fault type; valid: 1\.\.16",
    ):
        fault_windows(dataclasses.replace(run, labels=labels))


def test_chi2_statistic_is_the_windowed_nis_after_the_warm_up(run):
    stat, h = chi2_statistic(run)
    assert h == H_CHI2
    k0 = 50  # ceil(5 / (K dt)) with K = 100 1/s
    z = np.nan_to_num((run.nis - OFFSET) / SCALE)
    expected = np.array([z[max(k0, k - WINDOW + 1) : k + 1].sum() for k in range(N)])
    expected[:k0] = 0.0
    np.testing.assert_allclose(stat, expected, rtol=1e-12, atol=1e-9)


def test_chi2_statistic_without_a_chi2_detector_has_no_threshold(run):
    meta = {**run.metadata, "diagnosis": {"chi2_window": 1}}
    stat, h = chi2_statistic(dataclasses.replace(run, metadata=meta))
    assert h is None
    np.testing.assert_array_equal(stat, np.nan_to_num(run.nis))


def test_figure_has_four_panels_with_the_series(run):
    fig = diagnosis_figure(run)
    ax_r, ax_d, ax_n, ax_e = fig.axes
    assert len(fig.axes) == 4
    assert all(ax.get_shared_x_axes().joined(ax_r, ax) for ax in fig.axes)
    assert ax_r.get_ylabel() == "residual r (N·m)" and ax_d.get_ylabel() == "d_hat (N·m)"
    # (1) one line per joint holding the residual (no decimation below MAX_POINTS samples)
    lines = [ln for ln in ax_r.get_lines() if ln.get_label() in ("shoulder", "elbow")]
    assert [ln.get_label() for ln in lines] == ["shoulder", "elbow"]
    for j, ln in enumerate(lines):
        np.testing.assert_array_equal(ln.get_ydata(), run.residual[:, j])
    # the threshold detector's band offset ± h·scale per joint
    h, off, sc = BAND
    for j in range(2):
        ys = sorted(
            ln.get_ydata()[0]
            for ln in ax_r.get_lines()
            if ln.get_gid() == f"threshold_band_{j + 1}"
        )
        assert ys == pytest.approx([off[j] - h[j] * sc[j], off[j] + h[j] * sc[j]])
    # (2) ±3σ bands around d_hat; the prior's σ at t = 0 does not set the y range
    bands = [c for c in ax_d.collections if str(c.get_gid()).startswith("band_")]
    assert len(bands) == 2 and all(isinstance(c, FillBetweenPolyCollection) for c in bands)
    top = np.max(run.d_hat[50:] + 3 * run.d_std[50:])
    assert top < ax_d.get_ylim()[1] < top + 0.1 * np.ptp(run.d_hat[50:])
    # (3) windowed NIS on a log scale against the metadata threshold
    assert ax_n.get_yscale() == "log"
    (thr,) = [ln for ln in ax_n.get_lines() if ln.get_gid() == "chi2"]
    assert list(thr.get_ydata()) == [H_CHI2, H_CHI2]
    stat, _ = chi2_statistic(run)
    nis_line = ax_n.get_lines()[0]
    np.testing.assert_array_equal(nis_line.get_ydata()[60:], stat[60:])


def test_shaded_fault_window_matches_the_labels_in_every_panel(run):
    fig = diagnosis_figure(run)
    for ax in fig.axes:
        ((lo, hi),) = _spans(ax, "fault_2")
        assert abs(lo - 1.0) <= DT and abs(hi - 1.5) <= DT
        assert _spans(ax, "fault_1") == []
    (bar,) = [c for c in fig.axes[3].collections if c.get_gid() == "truth_2"]
    assert isinstance(bar, PolyCollection)
    x = bar.get_paths()[0].vertices[:, 0]
    assert (x.min(), x.max()) == pytest.approx((1.0, 1.5), abs=DT)


def test_event_raster_marks_detections_false_alarms_and_isolations(run):
    ax = diagnosis_figure(run).axes[3]
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels == [
        "fault shoulder",
        "fault elbow",
        "threshold",
        "cusum (primary)",
        "glr",
        "chi2",
        "validity",
        "isolation",
    ]
    assert _markers(ax, "detection_cusum") == [(1.002, "|")]
    assert _markers(ax, "detection_chi2") == [(1.003, "|")]
    assert _markers(ax, "detection_glr") == [(2.5, "x")]  # the listed false alarm
    assert _markers(ax, "isolation") == [(1.052, "D")]
    notes = [t.get_text() for t in ax.texts]
    assert "actuator joint2 (0.47)" in notes and "actuator_bias" in notes


def test_zoom_spans_the_first_fault(run):
    span = zoom_span(run)
    assert span == pytest.approx((0.8, 1.5))
    fig = diagnosis_figure(run, span=span)
    assert fig.axes[0].get_xlim() == pytest.approx(span)
    title = fig.get_suptitle()
    assert "actuator_bias on joint elbow at 1.000 s" in title
    assert "detected by cusum after 2 ms" in title and "isolated actuator on joint elbow" in title
    # drawn at full rate inside the span (one sample either side)
    line = fig.axes[0].get_lines()[0]
    assert line.get_xdata()[[0, -1]] == pytest.approx([0.799, 1.501])
    assert line.get_xdata().size == 703
    assert zoom_span(dataclasses.replace(run, labels=np.zeros((N, 2)), events=[])) is None


def test_write_figures_adds_the_diagnosis_figures(run, tmp_path):
    plain = dataclasses.replace(run, labels=None, residual=None, d_hat=None, d_std=None, nis=None)
    paths = write_figures({"with/diag": run, "plain": plain}, tmp_path)
    names = [p.name for p in paths]
    assert names == [
        *FIGURE_FILES.values(),
        "diagnosis_with_diag.png",
        "diagnosis_with_diag_zoom.png",
    ]
    for p in paths[4:]:
        img = mpimg.imread(p)
        assert (img.shape[1], img.shape[0]) == (1250, 1124 if "zoom" not in p.name else 1149)
        assert float(np.std(img[..., :3])) > 0.05
    # runs without the series add nothing (test_figures: the four figures only)
    assert write_diagnosis_figures({"plain": plain}, tmp_path / "plain") == []
    assert write_figures({"d": run}, tmp_path / "off", diagnosis=False)[-1].name == "gains.png"


def test_runs_without_a_fault_get_no_zoom(run, tmp_path):
    healthy = dataclasses.replace(run, labels=np.zeros((N, 2), dtype=np.int8), events=[])
    assert [p.name for p in write_diagnosis_figures([healthy], tmp_path)] == [
        "diagnosis_synthetic.png"
    ]


def test_figure_of_a_run_without_diagnosis_is_an_error(run):
    plain = dataclasses.replace(run, residual=None)
    assert not has_diagnosis(plain)
    with pytest.raises(ConfigError, match="carries no diagnosis series"):
        diagnosis_figure(plain)
    with pytest.raises(ConfigError, match="empty time span"):
        diagnosis_figure(run, span=(1.0, 1.0))


@pytest.fixture(scope="module")
def simulated() -> Run:
    fault = fdi.faults.parse_fault("actuator_bias:joint=2,t=1.5,size=5")
    scenario = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=2.5, faults=(fault,))
    (out,) = fdi.simulate([scenario])
    return out


def test_simulated_run_statistic_matches_the_online_chi2_detector(simulated):
    stat, h = chi2_statistic(simulated)
    assert h == simulated.metadata["diagnosis"]["detectors"]["chi2"]["threshold"][0]
    events = [e for e in simulated.events if e.detector == "chi2"]
    assert events
    for e in events:
        k = int(round(e.time / DT))
        assert stat[k] == pytest.approx(e.value, rel=1e-9)
        assert stat[k - 1] <= h < stat[k]  # the onset is the first step above the threshold


def test_simulated_run_figure_shades_the_fault_and_marks_every_detection(simulated):
    fig = diagnosis_figure(simulated)
    onset = next(e.time for e in simulated.events if e.kind == "fault_onset")
    ((lo, hi),) = _spans(fig.axes[0], "fault_2")
    assert abs(lo - onset) <= DT and abs(hi - 2.5) <= DT  # permanent: to the end of the run
    detections = [e for e in simulated.events if e.kind == "detection"]
    drawn = [ln for ln in fig.axes[3].get_lines() if str(ln.get_gid()).startswith("detection_")]
    assert len(drawn) == len(detections) > 0
    assert isinstance(drawn[0], Line2D)


def test_a_far_threshold_band_does_not_flatten_the_residual(run):
    meta = {**run.metadata, "diagnosis": dict(run.metadata["diagnosis"])}
    meta["diagnosis"]["detectors"] = {
        **meta["diagnosis"]["detectors"],
        "threshold": {"threshold": [4.0] * 4, "offset": [0.0] * 4, "scale": [10.0, 0.02] * 2},
    }
    ax = diagnosis_figure(dataclasses.replace(run, metadata=meta)).axes[0]
    y0, y1 = ax.get_ylim()
    top = np.max(run.residual[50:])
    assert top < y1 < 1.1 * top and y1 < 40.0  # the shoulder band at ±40 N·m stays off the axis
    labels = [h.get_label() for h in ax.get_legend().legend_handles]
    assert "threshold test band\n(off scale: shoulder)" in labels


def test_a_diverged_run_with_nan_series_draws_without_warnings(run, tmp_path):
    cut = {k: getattr(run, k).copy() for k in ("residual", "d_hat", "d_std", "nis")}
    for a in cut.values():
        a[2000:] = np.nan
    nan = {k: np.full_like(v, np.nan) for k, v in cut.items()}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for i, series in enumerate((cut, nan)):
            diverged = dataclasses.replace(run, status="diverged", **series)
            assert len(write_diagnosis_figures([diverged], tmp_path / str(i), zoom=False)) == 1
