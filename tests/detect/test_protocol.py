"""The detector protocol: a detector of your own as one class, run, fitted and stored."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

import fdi
from fdi.detect import DETECTORS, Calibration, CalibrationTarget, calibrate, make_detector
from fdi.detect.protocol import ProtocolDetector
from fdi.errors import ConfigError, ConfigTypeError
from fdi.monitor import DiagnosisSpec


class AbsAbove(fdi.Detector):
    """|z| above h; fit: h = margin · max |z| over the fault-free data."""

    name = "abs_above"
    statistic_name, unit = "|z|", "σ"

    def __init__(self, threshold: float = math.inf, margin: float = 1.2) -> None:
        self.threshold = threshold
        self.margin = margin

    def fit(self, z, dt, false_alarms_per_hour):
        self.threshold = self.margin * float(np.nanmax(np.abs(z)))
        return self

    def update(self, z):
        return np.abs(z)


class RunningSum(fdi.Detector):
    """s_k = s_{k-1} + |z_k| per row and channel; ``reset(rows)`` sets s = 0 there."""

    def __init__(self, threshold: float = math.inf) -> None:
        self.threshold = threshold
        self.s = np.zeros((0, 0))

    def fit(self, z, dt, false_alarms_per_hour):
        return self

    def reset(self, rows):
        if self.s.size:
            self.s[rows] = 0.0

    def update(self, z):
        if self.s.shape != z.shape:
            self.s = np.zeros_like(z)
        self.s += np.abs(z)
        return self.s


def test_an_object_alarms_exactly_from_the_first_sample_above_h():
    z = np.array([0.5, -1.0, 1.99, -2.01, 3.0, 2.0, 0.2, 2.5])[:, None]  # (n, 1)
    trace = ProtocolDetector(AbsAbove(threshold=2.0), dt=0.01, name="abs_above").run(z)
    assert trace.alarms[:, 0].tolist() == [False, False, False, True, True, False, False, True]
    np.testing.assert_array_equal(trace.statistic[:, 0], np.abs(z[:, 0]))
    assert trace.threshold.tolist() == [2.0]
    assert [e.time for e in trace.events()] == [0.03, 0.07]  # onsets at samples 3 and 7


def test_the_registry_builds_the_runner_of_a_registered_class_and_copies_the_object():
    det = AbsAbove(threshold=2.0)
    with DETECTORS.registered(AbsAbove) as entry:
        assert (entry.kind, entry.watches, entry.statistic, entry.unit) == (
            "abs_above",
            ("residual",),
            "|z|",
            "σ",
        )
        assert (
            entry.description == "|z| above h; fit: h = margin · max |z| over the fault-free data."
        )
        runner = make_detector(det, dt=1e-3)
    assert isinstance(runner, ProtocolDetector) and runner.name == "abs_above"
    assert runner.detector is not det and runner.detector == det  # a copy runs


def test_reset_rows_restarts_those_rows_only():
    det = ProtocolDetector(RunningSum(threshold=2.5), dt=1.0)
    det.reset(batch=2, nv=1)
    ones = np.ones((2, 1))
    for _ in range(2):
        det.update(ones, 0.0)
    det.restart([0])
    alarms = det.update(ones, 2.0)
    assert det.statistic[:, 0].tolist() == [1.0, 3.0]  # row 0 from 0 again, row 1 kept
    assert alarms[:, 0].tolist() == [False, True]


def test_fit_sets_h_from_the_normalised_fault_free_data_as_documented():
    rng = np.random.default_rng(3)
    x = rng.normal(0.4, 2.0, size=(4000, 3, 2))  # (n, runs, channels)
    x[1000, 2, 1] = 50.0  # one outlier: the MAD ignores it, the maximum is it
    cal = calibrate(x, AbsAbove(margin=1.5), dt=1e-3)
    flat = x.reshape(-1, 2)
    offset = np.median(flat, axis=0)
    mad_to_std = 1.0 / stats.norm.ppf(0.75)  # 1.4826: the MAD of a unit Gaussian is Φ⁻¹(3/4)
    scale = mad_to_std * np.median(np.abs(flat - offset), axis=0)
    h = 1.5 * np.max(np.abs((x - offset) / scale))  # h = margin · max |z|
    assert cal.detector.threshold == pytest.approx(h, rel=1e-12)
    np.testing.assert_allclose(cal.noise.offset, offset, rtol=1e-12)
    np.testing.assert_allclose(cal.noise.scale, scale, rtol=1e-12)
    assert cal.data.alarms == 0 and cal.false_alarms_per_hour == 0.0  # h above every sample
    assert cal.method.value == "empirical" and cal.data.hours == pytest.approx(4000 * 3e-3 / 3600)


def test_the_rate_recorded_is_the_onsets_of_the_fitted_threshold_on_the_data():
    rng = np.random.default_rng(4)
    x = rng.normal(size=(3000, 2, 1))
    cal = calibrate(x, AbsAbove(margin=0.5), dt=1e-3)
    z = np.abs(cal.noise.normalise(x))
    a = z > cal.detector.threshold
    onsets = int((a[1:] & ~a[:-1]).sum() + a[0].sum())
    assert onsets > 100 and cal.data.alarms == onsets
    assert cal.false_alarms_per_hour == pytest.approx(onsets / (3000 * 2 * 1e-3 / 3600))


def test_a_fitted_object_round_trips_through_its_calibration_file(tmp_path):
    x = np.random.default_rng(5).normal(size=(2000, 1, 2))
    with DETECTORS.registered(AbsAbove):
        cal = calibrate(x, AbsAbove(margin=2.0), dt=1e-3, target=CalibrationTarget())
        path = cal.save(tmp_path / "abs.toml")
        text = path.read_text()
        back = Calibration.load(path)
    assert 'kind = "abs_above"' in text and "margin = 2.0" in text
    assert back.detector == cal.detector and back.detector.threshold == cal.detector.threshold
    assert back.noise == cal.noise


def test_a_registered_class_is_named_in_a_diagnosis_with_its_parameters():
    with DETECTORS.registered(AbsAbove):
        spec = DiagnosisSpec(detectors=("cusum", {"kind": "abs_above", "margin": 1.5}))
        assert spec.detector_names == ("cusum", "abs_above")
        assert spec.detector_options("abs_above") == {"margin": 1.5}
        same = DiagnosisSpec(detectors=("cusum", AbsAbove(margin=1.5)))  # an object
        assert same.detectors == spec.detectors
        with pytest.raises(ConfigError) as err:
            DiagnosisSpec(detectors=("cusum", {"kind": "abs_above", "h": 1.0}))
    assert str(err.value) == "detectors[1].h: unknown key 'h'; valid: threshold, margin"
    with pytest.raises(
        ConfigError,
        match=r"detectors\[0\]: detector AbsAbove\(threshold=inf, "
        r"margin=1.2\): its class is not registered; register it",
    ):
        DiagnosisSpec(detectors=(AbsAbove(),))


def test_simulate_refuses_a_detector_that_is_not_an_object_of_the_protocol():
    with pytest.raises(ConfigTypeError, match=r"detectors\[0\]: expected an instance of an "):
        fdi.simulate("arm2dof-nominal", detectors=[AbsAbove])
    assert "abs_above" not in DETECTORS


@pytest.mark.slow
def test_an_object_passed_to_simulate_is_fitted_logged_and_alarms_at_its_first_crossing():
    base = fdi.Scenario.load("arm2dof-nominal").replace(duration=3.0)
    faulty = base.replace(faults=(fdi.parse_fault("actuator_bias:joint=2,t=1.5,size=5"),))
    run = fdi.simulate(faulty, detectors=[AbsAbove(margin=1.1)], cache=False)
    assert "abs_above" not in DETECTORS  # registered for the call only
    assert run.detectors[-1] == "abs_above"
    stat, h = run.statistic("abs_above"), run.threshold("abs_above")
    assert np.all(np.isfinite(h)) and np.all(h > 0)
    above = np.nan_to_num(stat, nan=-np.inf) > h
    first = int(np.argmax(above.any(axis=1)))
    events = [e for e in run.events if e.kind == "detection" and e.detector == "abs_above"]
    assert events and events[0].time == pytest.approx(run.t[first])
    assert events[0].time >= 1.5  # no alarm on the fault-free part: h is 1.1 x its peak
    np.testing.assert_array_equal(run.alarms["abs_above"].to_numpy(), above)
