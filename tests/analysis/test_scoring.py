from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pytest

from fdi.analysis.pooling import aggregate
from fdi.analysis.scoring import detector_metrics, diagnosis_metrics
from fdi.detect.base import DetectionEvent
from fdi.errors import ConfigError, LogFormatError
from fdi.faults import FaultClass, FaultSpec, validate_faults
from fdi.robot import Robot

DT = 1e-3
DURATION = 10.0
T = np.arange(int(round(DURATION / DT))) * DT


def faults(arm: Robot, *specs: str, duration: float = DURATION):
    return validate_faults(list(specs), arm, duration=duration, dt=DT)


def det(time: float, joint: int = 1, detector: str = "cusum") -> DetectionEvent:
    return DetectionEvent(time=time, joint=joint, statistic=9.0, threshold=5.0, detector=detector)


def metrics(fs, dets, isos=(), **kw):
    kw.setdefault("t", T)
    kw.setdefault("dt", DT)
    kw.setdefault("duration", DURATION)
    kw.setdefault("joint_names", ("shoulder", "elbow"))  # arm2dof's URDF
    out = diagnosis_metrics(fs, dets, isos, **kw)
    json.dumps(out, allow_nan=False)  # strict JSON: no NaN or inf anywhere
    return out


@dataclass(frozen=True)
class Iso:
    time: float
    joint: int | None
    fault_class: FaultClass
    confidence: float = 0.9


def test_delays_false_alarms_and_rate(arm2dof):
    fs = faults(
        arm2dof,
        "actuator_bias:joint=2,t=1.0,duration=0.5,size=5",
        "sensor_bias:joint=1,t=4.0,duration=1.0,size=0.01",
    )
    dets = [det(0.3), det(1.0123, 2), det(1.2), det(1.65), det(1.75), det(4.5, 1, "glr"), det(9)]
    out = metrics(fs, dets, grace=0.2)
    a, b = out["diagnosis"]
    assert (a["type"], a["fault_class"], a["joint"], a["onset"], a["end"]) == (
        "actuator_bias",
        "actuator",
        "elbow",
        1.0,
        1.5,
    )
    assert a["detected"] and abs(a["delay"] - 0.0123) < 1e-12
    assert (a["detector"], a["detection_joint"], a["n_detections"]) == ("cusum", "elbow", 2)
    assert (a["n_late"], a["late_time"], a["active_end"]) == (1, 1.65, 1.5)
    assert b["detected"] and abs(b["delay"] - 0.5) < 1e-12 and b["detector"] == "glr"
    assert (b["joint"], b["fault_class"], b["end"]) == ("shoulder", "sensor", 5.0)
    fa = out["false_alarms"]
    # 1.65 lies in A's settling margin [1.5, 1.7): a late alarm; 1.75 is past it
    assert fa["count"] == 3 and fa["times"] == [0.3, 1.75, 9.0]
    assert out["late_alarms"] == {"count": 1, "times": [1.65]}
    assert fa["joints"] == ["shoulder"] * 3 and fa["detectors"] == ["cusum"] * 3
    # fault-free: 10 s less [1, 1.7) and [4, 5.2), 8.1 s; 3 / 8.1 s = 1333 per hour
    assert abs(fa["fault_free_s"] - 8.1) < 1e-12
    assert abs(fa["rate_per_hour"] - 3 / 8.1 * 3600) < 1e-9
    assert out["detector"] == "any" and out["duration"] == DURATION
    assert a["isolated_joint"] == "none" and a["joint_correct"] is None
    assert a["class_correct"] is None and "rmse_before_m" not in a


def test_window_bounds_are_half_open(arm2dof):
    fs = faults(arm2dof, "external_step:joint=1,t=2.0,duration=1.0,size=3")
    # just before onset: false; at onset: delay 0; at end + grace: outside
    out = metrics(fs, [det(1.999), det(2.0), det(3.1)], grace=0.1)
    (e,) = out["diagnosis"]
    assert e["detected"] and e["delay"] == 0.0 and e["n_detections"] == 1
    assert out["false_alarms"]["times"] == [1.999, 3.1]
    missed = metrics(fs, [det(3.1)], grace=0.1)["diagnosis"][0]
    assert not missed["detected"] and missed["delay"] is None and missed["detector"] is None


def test_each_alarm_is_a_detection_a_late_alarm_or_a_false_alarm(arm2dof):
    fs = faults(arm2dof, "actuator_bias:joint=2,t=2.0,duration=1.0,size=5")  # active [2, 3)
    # before onset; during; at the end (the reading snapping back); in the settling
    # margin [3, 3.2); at the margin's end
    out = metrics(fs, [det(1.999), det(2.5), det(3.0), det(3.15), det(3.2)], grace=0.2)
    (e,) = out["diagnosis"]
    assert e["detected"] and abs(e["delay"] - 0.5) < 1e-12 and e["n_detections"] == 1
    assert (e["n_late"], e["late_time"]) == (2, 3.0)
    assert out["late_alarms"]["times"] == [3.0, 3.15]
    assert out["false_alarms"]["times"] == [1.999, 3.2]
    # an alarm only when the fault ends does not detect it, and is no false alarm
    out = metrics(fs, [det(3.0)], grace=0.2)
    (e,) = out["diagnosis"]
    assert not e["detected"] and e["delay"] is None and e["n_late"] == 1
    assert out["false_alarms"]["count"] == 0 and out["late_alarms"]["count"] == 1
    # with no settling margin, the alarm at the end is a false alarm
    out = metrics(fs, [det(3.0)], grace=0.0)
    assert out["false_alarms"]["times"] == [3.0] and out["late_alarms"]["count"] == 0


def test_a_drift_alarm_at_its_end_is_not_a_detection(arm2dof):
    fs = faults(arm2dof, "sensor_drift:joint=1,t=4.0,duration=1.0,size=0.001")
    (e,) = metrics(fs, [det(5.0)])["diagnosis"]
    assert not e["detected"] and e["late_time"] == 5.0
    (e,) = metrics(fs, [det(4.999)])["diagnosis"]
    assert e["detected"] and abs(e["delay"] - 0.999) < 1e-12


def test_a_short_fault_is_detected_within_the_short_window(arm2dof):
    fs = faults(arm2dof, "external_impulse:joint=1,t=2.0,duration=0.02,size=2")
    out = metrics(fs, [det(2.04), det(2.05), det(2.2), det(2.25)], grace=0.2, short_window=0.05)
    (e,) = out["diagnosis"]
    # active [2, 2.05) although the impulse ends at 2.02; margin [2.05, 2.25)
    assert e["detected"] and abs(e["delay"] - 0.04) < 1e-12 and e["active_end"] == 2.05
    assert e["end"] == 2.02 and e["n_late"] == 2
    assert out["false_alarms"]["times"] == [2.25]
    assert abs(out["false_alarms"]["fault_free_s"] - (10.0 - 0.25)) < 1e-12
    # a longer short window holds the later alarms too; a fault longer than it keeps its own
    (e,) = metrics(fs, [det(2.2)], short_window=0.3)["diagnosis"]
    assert e["detected"] and e["active_end"] == 2.3
    long = faults(arm2dof, "external_step:joint=1,t=2.0,duration=0.5,size=2")
    (e,) = metrics(long, [det(2.5)], short_window=0.05)["diagnosis"]
    assert not e["detected"] and e["active_end"] == 2.5


def test_false_alarm_rate_counts_fault_free_time_only(arm2dof):
    fs = faults(arm2dof, "payload:t=6.0,size=1")  # permanent: nothing fault-free after 6 s
    out = metrics(fs, [det(1.0), det(3.0), det(7.0)])
    fa = out["false_alarms"]
    assert fa["count"] == 2 and abs(fa["fault_free_s"] - 6.0) < 1e-12
    assert abs(fa["rate_per_hour"] - 2 / 6.0 * 3600) < 1e-9
    # overlapping windows are counted once: [1, 3.2) and [2, 2.7)
    two = faults(
        arm2dof,
        "external_step:joint=1,t=1.0,duration=2.0,size=2",
        "sensor_bias:joint=2,t=2.0,duration=0.5,size=0.01",
    )
    assert abs(metrics(two, [])["false_alarms"]["fault_free_s"] - 7.8) < 1e-12
    always = faults(arm2dof, "payload:t=0.0,size=1")
    fa = metrics(always, [det(1.0)])["false_alarms"]
    assert fa["fault_free_s"] == 0.0 and fa["rate_per_hour"] is None and fa["count"] == 0


def test_overlapping_faults_one_detection_confirms_one(arm2dof):
    fs = faults(
        arm2dof,
        "external_step:joint=1,t=2.0,size=3",  # permanent
        "actuator_bias:joint=2,t=5.0,duration=1.0,size=5",
    )
    # one alarm after both onsets: the latest onset (B) takes it, A stays undetected
    out = metrics(fs, [det(5.02, 2)])
    a, b = out["diagnosis"]
    assert not a["detected"] and b["detected"] and abs(b["delay"] - 0.02) < 1e-12
    assert out["false_alarms"]["count"] == 0
    # an alarm before B's onset goes to A, the next to B
    out = metrics(fs, [det(2.5), det(5.01), det(5.5)])
    a, b = out["diagnosis"]
    assert abs(a["delay"] - 0.5) < 1e-12 and abs(b["delay"] - 0.01) < 1e-12
    assert (a["n_detections"], b["n_detections"]) == (3, 2)
    assert out["false_alarms"]["count"] == 0


def test_late_alarm_of_an_earlier_undetected_fault(arm2dof):
    fs = faults(
        arm2dof,
        "external_step:joint=1,t=2.0,size=3",
        "actuator_bias:joint=2,t=5.0,duration=1.0,size=5",
    )
    out = metrics(fs, [det(5.02, 2), det(8.0)])
    a, b = out["diagnosis"]
    assert b["detection_time"] == 5.02
    assert a["detected"] and abs(a["delay"] - 6.0) < 1e-12  # the permanent fault's window
    assert out["false_alarms"]["count"] == 0


def test_simultaneous_onsets_tie_by_index(arm2dof):
    fs = faults(
        arm2dof,
        "actuator_bias:joint=1,t=3.0,duration=0.5,size=5",
        "sensor_bias:joint=2,t=3.0,duration=0.5,size=0.01",
    )
    one = metrics(fs, [det(3.1)])["diagnosis"]
    assert one[0]["detected"] and not one[1]["detected"]
    two = metrics(fs, [det(3.2), det(3.1)])["diagnosis"]  # given out of order
    assert abs(two[0]["delay"] - 0.1) < 1e-12 and abs(two[1]["delay"] - 0.2) < 1e-12


def test_permanent_fault(arm2dof):
    fs = faults(arm2dof, "sensor_drift:joint=1,t=6.0,size=0.001")
    out = metrics(fs, [det(5.0), det(9.999)], grace=0.0)
    (e,) = out["diagnosis"]
    assert e["end"] is None and e["detected"] and abs(e["delay"] - 3.999) < 1e-12
    assert out["false_alarms"]["times"] == [5.0]


def test_detector_filter(arm2dof):
    fs = faults(arm2dof, "actuator_bias:joint=1,t=1.0,duration=1.0,size=5")
    dets = [det(0.5, 1, "chi2"), det(1.01, 1, "cusum"), det(1.04, 1, "chi2"), det(7, 1, "cusum")]
    chi2 = metrics(fs, dets, detector="chi2")
    assert chi2["detector"] == "chi2"
    assert abs(chi2["diagnosis"][0]["delay"] - 0.04) < 1e-12
    assert chi2["false_alarms"]["times"] == [0.5]
    pooled = metrics(fs, dets)
    assert abs(pooled["diagnosis"][0]["delay"] - 0.01) < 1e-12
    assert pooled["diagnosis"][0]["detector"] == "cusum"
    assert pooled["false_alarms"]["times"] == [0.5, 7.0]


def test_detector_metrics_equal_one_call_per_detector(arm2dof):
    fs = faults(
        arm2dof,
        "actuator_bias:joint=1,t=1.0,duration=1.0,size=5",
        "payload:t=3.0,duration=3.0,size=1.5",  # re-based at 4 s, released at 6 s
        "sensor_bias:joint=2,t=8.0,duration=0.02,size=0.01",
    )
    rng = np.random.default_rng(3)
    z = rng.normal(size=(T.size, 4))
    z[(T >= 2.0) & (T < 2.4)] += 6.0  # out of band after the first fault's end
    names = ("chi2", "cusum", "glr", "absent")
    at, joints, which = rng.uniform(0, DURATION, 40), rng.integers(0, 3, 40), rng.integers(0, 3, 40)
    dets = [det(float(x), int(j), names[k]) for x, j, k in zip(at, joints, which, strict=True)]
    kw = dict(t=T, dt=DT, duration=DURATION, rebases=[4.0, 6.5], settle_z=z, grace=0.1)
    kw["joint_names"] = ("shoulder", "elbow")
    got = detector_metrics(fs, dets, names, **kw)
    assert list(got) == list(names)
    for name in names:
        assert got[name] == diagnosis_metrics(fs, dets, detector=name, **kw)
    assert got["absent"]["false_alarms"]["count"] == 0
    assert sum(m["false_alarms"]["count"] for m in got.values()) > 0
    # the margin after the first fault follows the residuals back into their band
    assert abs(got["cusum"]["diagnosis"][0]["settle_end"] - 2.4) < 1e-9
    with pytest.raises(ConfigError, match="deadline"):
        detector_metrics(fs, dets, names, deadline=0.0, **kw)


def test_isolation_matching_and_correctness(arm2dof):
    fs = faults(
        arm2dof,
        "actuator_bias:joint=2,t=1.0,duration=1.0,size=5",
        "payload:t=4.0,size=1",
        "sensor_bias:joint=1,t=2.5,duration=0.5,size=0.01",
    )
    isos = [
        Iso(0.9, 2, FaultClass.ACTUATOR),  # before A's detection: not A's
        Iso(1.05, 1, FaultClass.ACTUATOR),  # A: wrong joint, right class
        {"time": 4.3, "joint": 0, "fault_class": "model_change", "confidence": 0.7},
    ]
    out = metrics(fs, [det(1.02, 2), det(4.2)], isos)
    a, p, s = out["diagnosis"]
    assert (a["isolated_joint"], a["isolated_class"], a["confidence"]) == (
        "shoulder",
        "actuator",
        0.9,
    )
    assert a["joint_correct"] is False and a["class_correct"] is True
    assert (
        p["joint"] == "none"
        and p["isolated_joint"] == "none"
        and p["isolated_class"] == "model_change"
    )
    assert p["joint_correct"] is None and p["class_correct"] is True and p["confidence"] == 0.7
    assert not s["detected"] and s["isolated_class"] is None and s["class_correct"] is None
    # an isolation after the window's end + grace is not the fault's
    late = metrics(fs[:1], [det(1.02, 2)], [Iso(2.5, 2, FaultClass.ACTUATOR)], grace=0.2)
    assert late["diagnosis"][0]["isolated_class"] is None
    ok = metrics(fs[:1], [det(1.02, 2)], [Iso(2.1, 2, FaultClass.ACTUATOR)], grace=0.2)
    assert ok["diagnosis"][0]["joint_correct"] is True


def test_rmse_before_and_after(arm2dof):
    fs = faults(arm2dof, "actuator_bias:joint=1,t=4.0,duration=3.0,size=5")
    err = np.zeros((T.size, 3))
    err[:, 0] = 7.0  # long before onset: outside the baseline
    err[(T >= 3.0 - 1e-9) & (T < 4.0 - 1e-9), 0] = 0.01
    err[T >= 4.0 - 1e-9] = [0.5, 0.0, 0.0]  # settling, excluded
    after = (T >= 4.5 - 1e-9) & (T < 7.0 - 1e-9)
    err[after] = [0.03, 0.0, 0.04]  # norm 0.05
    out = metrics(fs, [det(4.1)], ee_error=err, baseline=1.0, settle=0.5)
    (e,) = out["diagnosis"]
    assert abs(e["rmse_before_m"] - 0.01) < 1e-12
    assert abs(e["rmse_after_m"] - 0.05) < 1e-12


def test_rmse_after_permanent_fault_is_a_sine_rms(arm2dof):
    fs = faults(arm2dof, "payload:t=5.0,size=1")
    err = np.zeros((T.size, 3))
    err[:, 1] = 0.02 * np.sin(2 * np.pi * 2.0 * T)  # 2 Hz: whole periods in [5.5, 10)
    err[T < 4.0, 1] = np.nan  # outside the 1 s baseline: ignored
    out = metrics(fs, [], ee_error=err, baseline=1.0, settle=0.5)
    (e,) = out["diagnosis"]
    assert abs(e["rmse_after_m"] - 0.02 / np.sqrt(2)) < 1e-12
    assert abs(e["rmse_before_m"] - 0.02 / np.sqrt(2)) < 1e-12
    # a non-finite sample in a window gives None, never NaN
    err[5200, 1] = np.nan
    e = metrics(fs, [], ee_error=err)["diagnosis"][0]
    assert e["rmse_after_m"] is not None and e["rmse_before_m"] is not None
    err[6000, 1] = np.nan
    assert metrics(fs, [], ee_error=err)["diagnosis"][0]["rmse_after_m"] is None
    short = faults(arm2dof, "external_impulse:joint=1,t=5.0,duration=0.03,size=2")
    assert metrics(short, [], ee_error=err, settle=0.5)["diagnosis"][0]["rmse_after_m"] is None


def test_fault_free_run(arm2dof):
    out = metrics((), [det(1.0), det(2.0, 2)], duration=60.0, t=np.arange(60000) * DT)
    assert out["diagnosis"] == [] and out["false_alarms"]["count"] == 2
    assert abs(out["false_alarms"]["rate_per_hour"] - 120.0) < 1e-9


def test_bad_inputs(arm2dof):
    (f,) = faults(arm2dof, "actuator_bias:joint=1,t=1.0,size=5")
    with pytest.raises(ConfigError, match="grace") as ex:
        metrics([f], [], grace=-0.1)
    assert ex.value.key == "grace"
    with pytest.raises(ConfigError, match="ResolvedFault") as ex:
        metrics([FaultSpec("actuator_bias", t=1.0, joint=1, size=5.0)], [])
    assert ex.value.key == "faults[0]"
    with pytest.raises(ConfigError, match="another time grid"):
        metrics([f], [], dt=2e-3)
    with pytest.raises(ConfigError, match="valid: actuator, sensor") as ex:
        metrics([f], [det(1.1)], [{"time": 1.2, "joint": 1, "fault_class": "gremlin"}])
    assert ex.value.key == "isolations[0].fault_class"
    with pytest.raises(LogFormatError, match=r"expected \(10000, 3\)"):
        metrics([f], [], ee_error=np.zeros((10, 3)))
    with pytest.raises(ConfigError) as ex:
        metrics([f], [], duration=0.0)
    assert ex.value.key == "duration"


def test_aggregate_figures(arm2dof):
    fs = faults(
        arm2dof,
        "actuator_bias:joint=1,t=1.0,duration=1.0,size=5",
        "sensor_bias:joint=2,t=4.0,duration=1.0,size=0.01",
    )
    rng = np.random.default_rng(3)
    delays = rng.uniform(0.001, 0.08, size=9)
    runs = []
    for k, d in enumerate(delays):
        dets = [det(1.0 + d, 1)]
        isos = [
            Iso(1.0 + d, 1 if k % 3 else 2, FaultClass.ACTUATOR if k % 4 else FaultClass.SENSOR)
        ]
        if k < 6:
            dets.append(det(4.0 + 2 * d, 2))
        runs.append(metrics(fs, dets, isos, detector="cusum"))
    free_t = np.arange(60000) * DT
    for n_false in (1, 2):
        dets = [det(10.0 + i, 1) for i in range(n_false)]
        runs.append(metrics((), dets, detector="cusum", t=free_t, duration=60.0))
    runs.append(metrics((), [det(3.0, 1, "glr")] * 5, detector="glr", t=free_t, duration=60.0))

    rows = aggregate(runs, by=("detector", "fault_class"))
    json.dumps(rows, allow_nan=False)
    by_key = {(r["detector"], r["fault_class"]): r for r in rows}
    assert set(by_key) == {
        ("cusum", "actuator"),
        ("cusum", "sensor"),
        ("cusum", None),
        ("glr", None),
    }
    act, sen = by_key["cusum", "actuator"], by_key["cusum", "sensor"]
    assert (act["n_faults"], act["n_detected"], act["detection_rate"]) == (9, 9, 1.0)
    assert abs(act["median_delay"] - np.median(delays)) < 1e-12
    assert abs(act["p95_delay"] - np.percentile(delays, 95)) < 1e-12
    assert (sen["n_faults"], sen["n_detected"]) == (9, 6)
    assert abs(sen["detection_rate"] - 6 / 9) < 1e-15
    assert abs(sen["median_delay"] - np.median(2 * delays[:6])) < 1e-12
    assert abs(sen["p95_delay"] - np.percentile(2 * delays[:6], 95)) < 1e-12
    # isolation: the one isolation per run goes to the actuator fault (detected first)
    k = np.arange(9)
    assert act["n_isolated"] == 9
    assert act["joint_accuracy"] == np.mean(k % 3 != 0)
    assert act["class_accuracy"] == np.mean(k % 4 != 0)
    assert sen["n_isolated"] == 0 and sen["joint_accuracy"] == 0.0 and sen["class_accuracy"] == 0.0
    # false alarms pooled over the two 60 s fault-free cusum runs: 3 / (2 min) = 90 per hour
    for row in (act, sen, by_key["cusum", None]):
        assert row["false_alarms"] == 3 and row["n_fault_free_runs"] == 2
        assert abs(row["false_alarms_per_hour"] - 90.0) < 1e-9
        assert abs(row["fault_free_hours"] - 120 / 3600) < 1e-15
    glr = by_key["glr", None]
    assert glr["n_faults"] == 0 and glr["detection_rate"] is None and glr["median_delay"] is None
    assert abs(glr["false_alarms_per_hour"] - 300.0) < 1e-9


def test_aggregate_by_size_and_caller_keys(arm2dof):
    fs = faults(
        arm2dof,
        "actuator_bias:joint=1,t=1.0,duration=1.0,size=5",
        "actuator_bias:joint=2,t=4.0,duration=1.0,size=20",
    )
    run = metrics(fs, [det(1.01), det(4.03)])
    rows = aggregate([run])  # default: detector, fault_class, size
    assert [(r["detector"], r["fault_class"], r["size"]) for r in rows] == [
        ("any", "actuator", 5.0),
        ("any", "actuator", 20.0),
    ]
    assert rows[0]["false_alarms_per_hour"] is None and rows[0]["fault_free_hours"] is None
    for e, level in zip(run["diagnosis"], ("5%", "5%"), strict=True):
        e["level"] = level  # a relative size the caller adds
    (row,) = aggregate([run], by=("detector", "level"))
    assert row["n_faults"] == 2 and abs(row["median_delay"] - 0.02) < 1e-12
    assert abs(row["p95_delay"] - np.percentile([0.01, 0.03], 95)) < 1e-12


def test_aggregate_reads_the_metrics_simulated_runs_store():
    import fdi

    base = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=1.0)
    faulty = base.replace(faults=(fdi.parse_fault("actuator_bias:joint=2,t=0.5,size=20"),))
    free, hit = fdi.simulate([base, faulty])
    rows = aggregate([free.metrics, hit.metrics], by=("detector",))
    (row,) = rows
    primary = base.diagnosis.primary
    assert row["detector"] == primary
    # the fault-free run's length, as stored in its metrics, sets the false-alarm rate
    hours = free.metrics["duration_s"] / 3600.0
    assert row["n_fault_free_runs"] == 1 and abs(row["fault_free_hours"] - hours) < 1e-15
    count = free.metrics["false_alarms"]["count"]
    assert row["false_alarms"] == count
    assert abs(row["false_alarms_per_hour"] - count / hours) < 1e-9
    detected = hit.metrics["diagnosis"][0]["detected"]
    assert row["n_faults"] == 1 and row["n_detected"] == int(detected)


def test_aggregate_names_the_missing_length_of_a_fault_free_run():
    with pytest.raises(ConfigError, match="duration_s"):
        aggregate([{"detector": "cusum", "false_alarms": {"count": 0}}])


def test_size_at_interpolates_in_log_size():
    from fdi.analysis.pooling import size_at

    sizes = [1.0, 2.0, 4.0, 8.0, 16.0]
    p = [0.0, 0.2, 0.6, 1.0, 1.0]
    # 50 %: between 2 (0.2) and 4 (0.6), 3/4 of the way in log: 2 * 2**0.75
    s50, where = size_at(sizes, p, 0.5)
    assert where == "interpolated" and abs(s50 - 2 * 2**0.75) < 1e-12
    s95, _ = size_at(sizes[::-1], p[::-1], 0.95)  # any order
    assert abs(s95 - 4 * 2 ** (0.35 / 0.4)) < 1e-12
    # a dip below the level after a first crossing: the level holds only from 16 on
    s, where = size_at(sizes, [0.0, 0.6, 0.4, 0.5, 1.0], 0.55)
    assert where == "interpolated" and abs(s - 8 * 2 ** (0.05 / 0.5)) < 1e-12
    assert size_at(sizes, [0.96] * 5, 0.95) == (1.0, "below_grid")
    assert size_at(sizes, [0.0, 0.1, 0.2, 0.5, 0.9], 0.95) == (None, "above_grid")
    with pytest.raises(ConfigError, match="> 0"):
        size_at([0.0, 1.0], [0.0, 1.0], 0.5)


def test_poisson_interval_is_garwoods():
    from scipy.stats import poisson

    from fdi.detect.rates import poisson_interval

    lo, hi = poisson_interval(0, 1.0)
    assert lo == 0.0 and abs(hi - 3.6888794541139363) < 1e-9  # -ln(0.025)
    lo, hi = poisson_interval(5, 10.0)
    # at the bounds, P(X >= 5 | 10 lo) = 2.5 % and P(X <= 5 | 10 hi) = 2.5 %
    assert abs(poisson.sf(4, 10 * lo) - 0.025) < 1e-9
    assert abs(poisson.cdf(5, 10 * hi) - 0.025) < 1e-9
    with pytest.raises(ValueError, match="hours must be finite and > 0, got 0.0"):
        poisson_interval(1, 0.0)
