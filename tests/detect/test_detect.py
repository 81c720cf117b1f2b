"""Detectors: CUSUM run lengths against theory, χ² false-alarm probability, GLR
estimates, threshold semantics, offline == online, events and bad configurations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from fdi._config import from_dict
from fdi.detect import (
    ArlMethod,
    BatchDetector,
    Chi2,
    Chi2Detector,
    Cusum,
    CusumDetector,
    DetectionEvent,
    Glr,
    GlrDetector,
    NoiseModel,
    OnsetTracker,
    Threshold,
    ThresholdDetector,
    alarm_events,
    alarm_onsets,
    cusum_arl,
    cusum_arl_one_sided,
    cusum_threshold_for_arl,
    detector_config_from_dict,
    detector_config_to_dict,
    make_detector,
)
from fdi.errors import ConfigError

DT = 1e-3


def run_lengths(det: BatchDetector, batch: int, mean: float, cap: int, seed: int) -> np.ndarray:
    """Samples to the first alarm of each of ``batch`` runs on N(mean, 1) input."""
    rng = np.random.default_rng(seed)
    det.reset(batch, 1)
    first = np.zeros(batch, dtype=np.int64)
    waiting = np.ones(batch, dtype=bool)
    for k in range(1, cap + 1):
        alarm = det.update(rng.standard_normal((batch, 1)) + mean, k * DT)[:, 0]
        first[alarm & waiting] = k
        waiting &= ~alarm
        if not waiting.any():
            break
    if waiting.any():
        raise AssertionError(f"{int(waiting.sum())} runs without an alarm in {cap} samples")
    return first


# -- CUSUM against its average run length -------------------------------------------


def test_arl_methods_agree_with_each_other_and_published_values() -> None:
    # Published one-sided ARL0 for k = 0.5: h = 4 -> 336, h = 5 -> 930 (Montgomery, Table 9.4 /
    # Lucas & Crosier 1982, which the integral equation reproduces to 0.5 %).
    assert cusum_arl_one_sided(0.5, 4.0) == pytest.approx(336, rel=5e-3)
    assert cusum_arl_one_sided(0.5, 5.0) == pytest.approx(930, rel=5e-3)
    for k, h, mu in [(0.5, 4.0, 0.0), (0.5, 5.0, 1.0), (0.25, 8.0, 0.0), (0.5, 14.6, 0.0)]:
        integral = cusum_arl_one_sided(k, h, mu, method=ArlMethod.INTEGRAL)
        markov = cusum_arl_one_sided(k, h, mu, method=ArlMethod.MARKOV)
        siegmund = cusum_arl_one_sided(k, h, mu, method=ArlMethod.SIEGMUND)
        assert markov == pytest.approx(integral, rel=2e-3)  # its error falls as 1 / states²
        assert siegmund == pytest.approx(integral, rel=0.01)
        # More quadrature nodes change nothing: the Nyström solution has converged.
        assert cusum_arl_one_sided(k, h, mu, nodes=200) == pytest.approx(integral, rel=1e-6)
    # Siegmund's closed form, by hand: Δ = -0.5, b = 5.166: (e^{5.166} - 5.166 - 1) / 0.5.
    b = 5.0 + 1.166
    expected = (math.exp(b) - b - 1) / 0.5
    assert cusum_arl_one_sided(0.5, 5.0, method=ArlMethod.SIEGMUND) == pytest.approx(expected)
    # Two-sided at μ = 0 is half the one-sided ARL by symmetry.
    assert cusum_arl(0.5, 5.0) == pytest.approx(cusum_arl_one_sided(0.5, 5.0) / 2)


def test_threshold_for_arl_inverts_the_arl() -> None:
    for arl0 in (500.0, 7.2e6):
        h = cusum_threshold_for_arl(arl0, 0.5)
        assert cusum_arl(0.5, h) == pytest.approx(arl0, rel=1e-8)
    assert cusum_threshold_for_arl(7.2e6, 0.5) == pytest.approx(14.63, abs=0.01)


def test_cusum_false_alarm_run_length_matches_theory() -> None:
    # k = 0.5, h = 5: two-sided ARL0 = 465.4 samples (integral equation).
    theory = cusum_arl(0.5, 5.0)
    assert theory == pytest.approx(465.4, abs=0.1)
    rl = run_lengths(CusumDetector(Cusum(shift=1.0, threshold=5.0)), 3000, 0.0, 20000, 1)
    # Standard error of the mean run length ≈ ARL / √3000 ≈ 1.8 %.
    assert rl.mean() == pytest.approx(theory, rel=0.10)
    assert rl.mean() == pytest.approx(cusum_arl(0.5, 5.0, method=ArlMethod.SIEGMUND), rel=0.10)
    # The run length of a renewal with rare alarms is about geometric: std ≈ mean.
    assert rl.std() == pytest.approx(rl.mean(), rel=0.15)


def test_cusum_detection_delay_matches_arl1() -> None:
    # A +2 N·m step on a residual of std 2 N·m and offset 0.3 N·m is a 1σ shift.
    noise = NoiseModel(offset=(0.3,), scale=(2.0,))
    det = CusumDetector(Cusum(shift=1.0, threshold=5.0), noise=noise)
    rng = np.random.default_rng(2)
    batch = 4000
    det.reset(batch, 1)
    first = np.zeros(batch, dtype=np.int64)
    waiting = np.ones(batch, dtype=bool)
    for k in range(1, 200):
        r = 0.3 + 2.0 * rng.standard_normal((batch, 1)) + 2.0
        alarm = det.update(r, k * DT)[:, 0]
        first[alarm & waiting] = k
        waiting &= ~alarm
    assert not waiting.any()
    arl1 = cusum_arl(0.5, 5.0, 1.0)
    assert arl1 == pytest.approx(10.38, abs=0.01)
    # Standard error ≈ 2.8 / √4000 ≈ 0.4 %; tolerance 3 %.
    assert first.mean() == pytest.approx(arl1, rel=0.03)


def test_cusum_sides_and_reset() -> None:
    det = CusumDetector(Cusum(shift=2.0, threshold=3.0))
    det.reset(1, 2)
    # z = +2 on channel 1 and -2 on channel 2: S+ and S- grow by 1 per sample.
    for k in range(3):
        alarms = det.update(np.array([[2.0, -2.0]]), k * DT)
        assert not alarms.any()
        np.testing.assert_allclose(det.upper, [[k + 1, 0.0]])
        np.testing.assert_allclose(det.lower, [[0.0, k + 1]])
    alarms = det.update(np.array([[2.0, -2.0]]), 3 * DT)
    assert alarms.tolist() == [[True, True]]
    np.testing.assert_allclose(det.statistic, [[4.0, 4.0]])
    assert not det.upper.any() and not det.lower.any()  # reset after the alarm
    # A missing sample holds the sums.
    det.update(np.array([[2.0, 2.0]]), 4 * DT)
    det.update(np.array([[np.nan, 2.0]]), 5 * DT)
    np.testing.assert_allclose(det.upper, [[1.0, 2.0]])


# -- χ² test -------------------------------------------------------------------------


@pytest.mark.parametrize(("dof", "p"), [(1, 0.01), (3, 0.001), (6, 0.05)])
def test_chi2_threshold_gives_the_false_alarm_probability(dof: int, p: float) -> None:
    n = 200_000
    samples = np.random.default_rng(dof).chisquare(dof, size=(n, 1))
    det = Chi2Detector(Chi2(false_alarm_probability=p, dof=dof))
    det.reset(1, 1)
    assert det.threshold[0] == pytest.approx(stats.chi2.isf(p, dof))
    count = int(det.run(samples).alarms.sum())
    sd = math.sqrt(n * p * (1 - p))
    assert abs(count - n * p) <= 4 * sd


@pytest.mark.parametrize("p", [1e-9, 1e-6, 0.001, 0.01, 0.05, 0.5])
@pytest.mark.parametrize(("dof", "window"), [(1, 1), (2, 5), (6, 1), (7, 50)])
def test_chi2_threshold_is_scipy_stats_isf_exactly(dof: int, window: int, p: float) -> None:
    # the detector evaluates chi2.isf without scipy.stats: the same float, not a nearby one
    h = Chi2(false_alarm_probability=p, dof=dof, window=window).h
    assert h == float(stats.chi2.isf(p, dof * window))


def test_windowed_chi2_threshold_gives_the_false_alarm_probability() -> None:
    # The sum over a window of W samples of χ²(2) is χ²(2W): per-sample probability p.
    dof, window, p, runs = 2, 5, 0.01, 100_000
    samples = np.random.default_rng(7).chisquare(dof, size=(window, runs, 1))
    det = Chi2Detector(Chi2(false_alarm_probability=p, dof=dof, window=window))
    trace = det.run(samples)
    assert trace.threshold[0] == pytest.approx(stats.chi2.isf(p, dof * window))
    np.testing.assert_allclose(trace.statistic[-1], samples.sum(axis=0), rtol=1e-12)
    count = int(trace.alarms[-1].sum())  # independent windows, one per run
    assert abs(count - runs * p) <= 4 * math.sqrt(runs * p * (1 - p))


# -- GLR -------------------------------------------------------------------------------


def test_glr_detects_a_step_and_estimates_its_size_and_onset() -> None:
    # Residual of std 0.5 N·m, a +1.5 N·m (3σ) step at sample 300 in every run.
    runs, onset, size, window = 200, 300, 1.5, 100
    rng = np.random.default_rng(11)
    r = 0.5 * rng.standard_normal((onset + 2 * window, runs, 1))
    r[onset:] += size
    noise = NoiseModel(offset=(0.0,), scale=(0.5,))
    det = GlrDetector(Glr(window=window, threshold=16.0, reset=False), noise=noise)
    det.reset(runs, 1)
    first = np.full(runs, -1)
    size_at_window = onset_est = None
    for k in range(r.shape[0]):
        alarms = det.update(r[k], k * DT)[:, 0]
        first[(first < 0) & alarms] = k
        if k == onset + window - 1:  # the whole window lies after the step
            size_at_window = det.change_size[:, 0].copy()
            onset_est = det.change_onset[:, 0].copy()
    assert (first >= onset).all()  # no false alarm before the step
    # Alarm once S² / (2n) > 16 for a 3σ step: about 2·16 / 9 ≈ 4 samples, at most ~15.
    delays = first - onset
    assert np.median(delays) <= 5 and delays.max() <= 15
    # At the full window the estimate is the mean over it: error std 0.5 / √100 = 0.05 N·m.
    assert size_at_window is not None and onset_est is not None
    assert np.abs(size_at_window - size).max() < 4 * 0.05
    assert size_at_window.mean() == pytest.approx(size, abs=4 * 0.05 / math.sqrt(runs))
    assert np.median(np.abs(onset_est - onset * DT)) <= 2 * DT


def test_glr_statistic_by_hand() -> None:
    det = GlrDetector(Glr(window=3, threshold=100.0))
    z = [1.0, 2.0, -1.0, 4.0]
    stats_seen = []
    det.reset(1, 1)
    for k, v in enumerate(z):
        det.update(np.array([[v]]), k * DT)
        stats_seen.append(float(det.statistic[0, 0]))

    def glr(last: list[float]) -> float:
        return max(sum(last[-n:]) ** 2 / (2 * n) for n in range(1, len(last) + 1))

    # Before the window fills, older samples count as 0; then only the last 3 count.
    expected = [glr(z[: i + 1][-3:]) for i in range(len(z))]
    np.testing.assert_allclose(stats_seen, expected, rtol=1e-14)
    assert det.change_age[0, 0] == 1 and det.change_size[0, 0] == pytest.approx(4.0)


# -- fixed threshold ---------------------------------------------------------------------


def test_threshold_debounce_and_hold() -> None:
    r = np.array([0, 3, 3, 0, 3, 3, 3, 0, 0, 0, 0, 3, -3, 3, 0, 0], dtype=float)[:, None]
    plain = ThresholdDetector(Threshold(threshold=2.0)).run(r).alarms[:, 0]
    np.testing.assert_array_equal(plain, np.abs(r[:, 0]) > 2)
    debounced = ThresholdDetector(Threshold(threshold=2.0, debounce=3)).run(r).alarms[:, 0]
    expected = np.zeros(len(r), dtype=bool)
    expected[[6, 13]] = True  # third consecutive exceedance (|-3| counts too)
    np.testing.assert_array_equal(debounced, expected)
    held = ThresholdDetector(Threshold(threshold=2.0, debounce=3, hold=2)).run(r)
    expected[[7, 8, 14, 15]] = True
    np.testing.assert_array_equal(held.alarms[:, 0], expected)
    np.testing.assert_array_equal(held.statistic[6], [3.0])  # min |r| over the debounce window


def test_threshold_in_units_of_the_fitted_std() -> None:
    noise = NoiseModel(offset=(1.0, -1.0), scale=(0.1, 10.0))
    det = ThresholdDetector(Threshold(threshold=3.0), noise=noise)
    det.reset(1, 2)
    # 1.35 is 3.5σ from 1.0 on joint 1; 25 is 2.6σ from -1 on joint 2.
    assert det.update(np.array([[1.35, 25.0]]), 0.0).tolist() == [[True, False]]
    np.testing.assert_allclose(det.statistic, [[3.5, 2.6]])


# -- offline == online ---------------------------------------------------------------------

CONFIGS = [
    Threshold(threshold=2.5),
    Threshold(threshold=2.0, debounce=3, hold=4),
    Cusum(threshold=4.0),
    Cusum(shift=0.5, drift=0.1, threshold=4.0, reset=False),
    Glr(window=20, threshold=6.0),
    Glr(window=20, threshold=6.0, reset=False),
    Glr(window=1, threshold=3.0),
    Chi2(false_alarm_probability=1e-3),
    Chi2(false_alarm_probability=1e-2, dof=2, window=7),
]


def _series(shape: tuple[int, ...], seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(shape)
    x[shape[0] // 3 : shape[0] // 2] += 2.0  # a fault in the middle
    x[rng.random(shape) < 0.01] = np.nan  # dropouts
    return x


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: repr(c))
@pytest.mark.parametrize("shape", [(1500, 3, 2), (1500, 2)], ids=["batch", "single"])
def test_offline_run_equals_online_loop(config: object, shape: tuple[int, ...]) -> None:
    x = _series(shape, 5)
    if isinstance(config, Chi2):
        x = x * x  # NIS-like, non-negative
    noise = NoiseModel(offset=(0.1, -0.2), scale=(0.9, 1.3))
    t = np.arange(shape[0]) * DT
    offline = make_detector(config, noise=noise)  # type: ignore[arg-type]
    trace = offline.run(x, t)
    online = make_detector(config, noise=noise)  # type: ignore[arg-type]
    batched = x if x.ndim == 3 else x[:, None, :]
    online.reset(batched.shape[1], batched.shape[2])
    alarms = np.empty(batched.shape, dtype=bool)
    stat = np.empty(batched.shape)
    for k in range(shape[0]):
        alarms[k] = online.update(batched[k], t[k])
        stat[k] = online.statistic
    if x.ndim == 2:
        alarms, stat = alarms[:, 0], stat[:, 0]
    assert alarms.any()
    np.testing.assert_array_equal(trace.alarms, alarms)
    np.testing.assert_array_equal(trace.statistic, stat)
    # Both are left in the same state: the next sample gives the same result.
    nxt = np.random.default_rng(9).standard_normal(batched.shape[1:]) ** 2
    np.testing.assert_array_equal(offline.update(nxt, 2.0), online.update(nxt, 2.0))
    np.testing.assert_array_equal(offline.statistic, online.statistic)


def test_batch_rows_are_independent() -> None:
    x = _series((800, 4, 2), 3)
    det = CusumDetector(Cusum(threshold=3.0))
    whole = det.run(x)
    for b in range(4):
        np.testing.assert_array_equal(det.run(x[:, b]).alarms, whole.alarms[:, b])


# -- events ---------------------------------------------------------------------------------


def test_onsets_merge_alarms_closer_than_the_separation() -> None:
    t = np.arange(12) * 0.1
    a = np.array([0, 1, 1, 0, 1, 0, 0, 0, 0, 1, 0, 1], dtype=bool)[:, None]
    np.testing.assert_array_equal(alarm_onsets(a, t)[:, 0], [0, 1, 0, 0, 1, 0, 0, 0, 0, 1, 0, 1])
    # Separation 0.3 s: the alarm at 0.4 s follows the one at 0.2 s by 0.2 s and merges;
    # 0.9 s is 0.5 s after 0.4 s; 1.1 s is 0.2 s after 0.9 s and merges.
    merged = alarm_onsets(a, t, min_separation=0.3)[:, 0]
    np.testing.assert_array_equal(merged, [0, 1, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0])


def test_events_offline_and_online_agree() -> None:
    x = _series((2000, 3, 2), 8)
    det = CusumDetector(Cusum(threshold=4.0), name="cusum-tau")
    trace = det.run(x)
    by_run = trace.events_by_run(min_separation=0.05, joints=(1, 2))
    tracker = OnsetTracker("cusum-tau", min_separation=0.05)
    tracker.reset(3, 2)
    det.reset(3, 2)
    for k in range(x.shape[0]):
        alarms = det.update(x[k], trace.t[k])
        tracker.update(alarms, trace.t[k], det.statistic, det.threshold)
    assert tracker.events == by_run
    assert sum(len(e) for e in by_run) > 3
    ev = by_run[0][0]
    assert isinstance(ev, DetectionEvent) and ev.detector == "cusum-tau"
    assert ev.statistic > ev.threshold == 4.0 and ev.joint in (1, 2)
    run_event = ev.to_event(("shoulder", "elbow"))
    assert run_event.kind == "detection" and run_event.time == ev.time
    assert run_event.joint == ("shoulder", "elbow")[ev.joint - 1]
    assert run_event.value == ev.statistic and run_event.detector == "cusum-tau"
    single = det.run(x[:, 0]).events(min_separation=0.05)
    assert single == by_run[0]


def test_alarm_events_report_statistic_threshold_and_joint() -> None:
    t = np.arange(4) * DT
    alarms = np.array([[0, 0], [0, 1], [1, 1], [0, 0]], dtype=bool)
    stat = np.array([[0, 0], [0, 7], [5, 8], [0, 0]], dtype=float)
    events = alarm_events(
        alarms, t, stat, [4.0, 6.0], "glr", joints=(0, 3), channels=("nis", "r:c")
    )
    assert events == [
        DetectionEvent(t[1], joint=3, statistic=7.0, threshold=6.0, detector="glr", channel="r:c"),
        DetectionEvent(t[2], joint=0, statistic=5.0, threshold=4.0, detector="glr", channel="nis"),
    ]
    run_events = [e.to_event(("a", "b", "c")) for e in events]
    assert [(e.joint, e.channel, e.detector) for e in run_events] == [
        ("c", "r:c", "glr"),
        (None, "nis", "glr"),
    ]
    with pytest.raises(ValueError, match="channels must name 2 channels"):
        alarm_events(alarms, t, stat, 4.0, "glr", channels=("one",))
    with pytest.raises(ValueError, match=r"joint 3 is not one of 1..2 \(a, b\)"):
        events[0].to_event(("a", "b"))


# -- configuration --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("cls", "kwargs", "key"),
    [
        (Threshold, {"threshold": -1.0}, "threshold"),
        (Threshold, {"threshold": 0.0}, "threshold"),
        (Threshold, {"debounce": 0}, "debounce"),
        (Threshold, {"hold": -1}, "hold"),
        (Cusum, {"threshold": -2.0}, "threshold"),
        (Cusum, {"shift": 0.0}, "shift"),
        (Cusum, {"drift": -0.1}, "drift"),
        (Glr, {"window": 0}, "window"),
        (Glr, {"threshold": -5.0}, "threshold"),
        (Chi2, {"false_alarm_probability": 0.0}, "false_alarm_probability"),
        (Chi2, {"false_alarm_probability": 1.0}, "false_alarm_probability"),
        (Chi2, {"false_alarm_probability": 1.5}, "false_alarm_probability"),
        (Chi2, {"window": 0}, "window"),
        (Chi2, {"dof": 0}, "dof"),
        (Chi2, {"threshold": -1.0}, "threshold"),
    ],
)
def test_bad_config_names_the_key(cls: type, kwargs: dict, key: str) -> None:
    with pytest.raises(ConfigError) as info:
        cls(**kwargs)
    assert info.value.key == key
    # Through the TOML loader the key carries its table path.
    with pytest.raises(ConfigError) as info:
        from_dict(cls, kwargs, key="detector", source="cal.toml")
    assert info.value.key == f"detector.{key}"
    assert str(info.value).startswith(f"cal.toml: detector.{key}: ")


def test_detector_tables_round_trip_and_name_bad_kinds() -> None:
    for config in CONFIGS:
        table = detector_config_to_dict(config)  # type: ignore[arg-type]
        assert detector_config_from_dict(table) == config
    with pytest.raises(ConfigError, match="unknown detector 'ewma'; valid: 'threshold', 'cusum'"):
        detector_config_from_dict({"kind": "ewma"}, key="detector")
    with pytest.raises(ConfigError) as info:
        detector_config_from_dict({"kind": "glr", "window": 0}, key="detector")
    assert info.value.key == "detector.window"
    with pytest.raises(ConfigError, match="unknown key 'h'"):
        detector_config_from_dict({"kind": "cusum", "h": 3.0})


def test_bad_noise_model_and_shapes() -> None:
    with pytest.raises(ConfigError) as info:
        NoiseModel(offset=(0.0, 0.0), scale=(1.0, 0.0))
    assert info.value.key == "scale[1]"
    det = CusumDetector(noise=NoiseModel.identity(2))
    with pytest.raises(ValueError, match="normalised for 2 channels, reset asked for nv = 3"):
        det.reset(1, 3)
    det.reset(4, 2)
    with pytest.raises(ValueError, match=r"reset for shape \(4, 2\), got \(4, 3\)"):
        det.update(np.zeros((4, 3)), 0.0)
