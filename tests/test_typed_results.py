"""Typed results: events with fields, labelled alarms, frames, one joint convention."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest

import fdi
from fdi.analysis.confusion import confusion
from fdi.analysis.diagnosis_log import read_events
from fdi.detect.events import alarm_onsets
from fdi.errors import FdiError
from fdi.records import Event, Run, channel_label

JOINTS = ("shoulder", "elbow")


@pytest.fixture(scope="module")
def faulty(tmp_path_factory: pytest.TempPathFactory) -> tuple[Run, Run]:
    """A diagnosed arm2dof run with an actuator bias on joint 2, and its log read back."""
    base = fdi.Scenario.load("arm2dof-nominal").replace(duration=2.0)
    # a bias from 0.8 s: the plain residual (the shipped adaptation's detectors watch
    # from 1 s on)
    base = base.replace(diagnosis=base.diagnosis.plain())
    fault = fdi.parse_fault("actuator_bias:joint=2,t=0.8,size=5")
    run = fdi.simulate(base.replace(name="typed", faults=(fault,)))
    path = fdi.write_run(run, tmp_path_factory.mktemp("logs"))
    return run, fdi.load_run(path)


def _detections(run: Run, detector: str) -> list[Event]:
    return [e for e in run.events if e.kind == "detection" and e.detector == detector]


def test_events_carry_their_detector_joint_and_channel(faulty) -> None:
    run, _ = faulty
    assert run.joint_names == JOINTS
    (onset,) = [e for e in run.events if e.kind == "fault_onset"]
    # joint=2 on the command line (from 1) is the URDF's second joint
    assert (onset.joint, onset.channel, onset.value) == ("elbow", "actuator_bias", 5.0)
    cusum = _detections(run, "cusum")
    assert cusum and cusum[0].joint == "elbow" and cusum[0].time > 0.8
    assert cusum[0].channel == channel_label("residual", "elbow") == "residual:elbow"
    for e in run.events:
        assert e.joint is None or e.joint in JOINTS
        if e.kind == "detection":
            assert e.detector in (*run.detectors, "validity")
            # a scalar channel (the NIS) concerns no single joint
            assert (e.joint is None) == (e.channel == "nis")
    (iso, *_) = [e for e in run.events if e.kind == "isolation"]
    assert iso.joint == "elbow" and iso.channel in ("actuator", "external")


def test_the_alarms_are_labelled_and_their_onsets_are_the_events(faulty) -> None:
    run, _ = faulty
    sep = run.metadata["diagnosis"]["min_separation"]
    assert set(run.alarms) == set(run.detectors)
    for det in run.detectors:
        frame = run.alarms[det]
        assert frame.dtypes.eq(bool).all() and frame.index.name == "t"
        np.testing.assert_array_equal(frame.index.to_numpy(), run.t)
        assert tuple(frame.columns) == run.channels(det)
        assert frame.shape == run.statistic(det).shape
        onsets = alarm_onsets(frame.to_numpy(), run.t, min_separation=sep)
        ks, js = np.nonzero(onsets)
        got = sorted((float(run.t[k]), frame.columns[j]) for k, j in zip(ks, js, strict=True))
        want = sorted((e.time, e.channel) for e in _detections(run, det))
        assert got == want, det
    # the CUSUM resets at each alarm: an alarm is exactly statistic > threshold
    stat, thr = run.statistic("cusum"), run.threshold("cusum")
    np.testing.assert_array_equal(run.alarms["cusum"].to_numpy(), np.nan_to_num(stat) > thr)
    assert run.channels("cusum") == (
        "residual:shoulder",
        "residual:elbow",
        "consistency:shoulder",
        "consistency:elbow",
    )
    assert run.channels("chi2") == ("nis",)


def test_an_unknown_detectors_alarms_say_which_the_run_has(faulty) -> None:
    run, back = faulty
    with pytest.raises(KeyError, match="no alarms of detector 'peak'; it has threshold, cusum"):
        run.alarms["peak"]
    with pytest.raises(KeyError, match="a run read from its log has none"):
        back.alarms["cusum"]


def test_events_round_trip_through_the_log_with_their_fields(faulty) -> None:
    run, back = faulty
    assert back.events == sorted(run.events, key=lambda e: e.time)
    assert read_events(back.path) == back.events
    assert any(e.detector == "cusum" and e.channel == "residual:elbow" for e in back.events)


def test_an_event_on_a_joint_the_robot_lacks_is_refused_before_writing(faulty, tmp_path) -> None:
    run, _ = faulty
    bad = Run(**{**run.__dict__, "events": [Event(0.1, "detection", "wrist", detector="x")]})
    with pytest.raises(FdiError, match="names joint 'wrist'; the robot has shoulder, elbow"):
        fdi.write_run(bad, tmp_path)
    assert not list(tmp_path.iterdir())


def test_the_run_frame_round_trips(faulty) -> None:
    run, _ = faulty
    frame = run.to_dataframe()
    assert frame.index.name == "t" and len(frame) == run.n_steps
    assert list(frame.columns.names) == ["series", "channel"]
    assert tuple(frame["q"].columns) == JOINTS
    assert frame["gains"].columns[0] == "shoulder/Kp"
    assert tuple(frame["alarm:cusum"].columns) == run.channels("cusum")
    np.testing.assert_array_equal(frame[("tau_cmd", "elbow")].to_numpy(), run.tau_cmd[:, 1])
    back = Run.from_dataframe(frame)
    for name in ("t", *fdi.records.SERIES, "labels", "residual", "d_hat", "nis", "consistency"):
        np.testing.assert_array_equal(getattr(back, name), getattr(run, name), err_msg=name)
        assert getattr(back, name).shape == getattr(run, name).shape, name
    assert back.observed.keys() == run.observed.keys()
    for name, a in run.observed.items():
        np.testing.assert_array_equal(back.observed[name], a, err_msg=name)
    assert back.alarm_flags.keys() == run.alarm_flags.keys()
    for det, a in run.alarm_flags.items():
        np.testing.assert_array_equal(back.alarm_flags[det], a)
    assert back.events == run.events and back.name == run.name
    assert back.metadata == run.metadata and back.status == run.status


def test_a_frame_that_is_no_run_frame_is_refused() -> None:
    with pytest.raises(FdiError, match=r"column levels \['series', 'channel'\]"):
        Run.from_dataframe(pd.DataFrame({"q": [0.0]}))


def test_the_events_frame_is_one_row_per_event(faulty) -> None:
    run, back = faulty
    frame = fdi.events_frame([run, back])
    assert list(frame.columns) == [
        "run", "time", "kind", "detector", "joint", "channel", "value", "message",
    ]  # fmt: skip
    assert len(frame) == 2 * len(run.events)
    chi2 = frame[(frame["kind"] == "detection") & (frame["detector"] == "chi2")]
    assert len(chi2) and set(chi2["joint"]) == {"none"} and set(chi2["channel"]) == {"nis"}
    assert frame["time"].is_monotonic_increasing is False  # two runs, each in time order
    one = fdi.events_frame(run)
    assert one["time"].is_monotonic_increasing and len(one) == len(run.events)


def test_one_joint_appears_the_same_in_an_event_a_csv_row_and_an_array_label(faulty) -> None:
    run, _ = faulty
    event = _detections(run, "cusum")[0]
    # the array label
    assert event.channel in run.alarms["cusum"].columns
    assert run.to_dataframe()[("q", event.joint)].shape == (run.n_steps,)
    # the CSV rows: the confusion table by joint and the events table
    table = pd.read_csv(io.StringIO(confusion([run], "joint").to_csv(index=False)))
    assert event.joint in set(table["true"])
    events = pd.read_csv(io.StringIO(fdi.events_frame(run).to_csv(index=False)))
    assert event.joint in set(events.loc[events["detector"] == "cusum", "joint"])


def test_not_isolated_and_no_single_joint_read_none_in_both_confusion_tables() -> None:
    t = np.arange(3) * 1e-3
    z = np.zeros((3, 2))
    run = Run(
        name="r", t=t, q=z, v=z, q_meas=z, v_meas=z, q_ref=z, v_ref=z, a_ref=z, tau_cmd=z,
        tau_applied=z, gains=np.zeros((3, 2, 3)), ee_pos=np.zeros((3, 3)),
        ee_ref=np.zeros((3, 3)), metadata={"joint_names": list(JOINTS)},
        metrics={"diagnosis": [
            {"fault_class": "actuator", "joint": 2, "isolated_class": None, "isolated_joint": None},
            {"fault_class": "model_change", "joint": None, "isolated_class": "model_change",
             "isolated_joint": 0},
            {"fault_class": "sensor", "joint": 1, "isolated_class": "sensor", "isolated_joint": 1},
        ]},
    )  # fmt: skip
    by_joint = confusion([run], "joint")
    assert sorted(zip(by_joint["true"], by_joint["isolated"], strict=True)) == [
        ("elbow", "none"),
        ("none", "none"),
        ("shoulder", "shoulder"),
    ]
    assert by_joint.loc[by_joint["true"] == "none", "non_isolable"].all()
    by_class = confusion([run], "class")
    assert ("actuator", "none") in set(zip(by_class["true"], by_class["isolated"], strict=True))


def test_a_log_written_before_the_typed_fields_reads_with_the_joint_named(tmp_path) -> None:
    from fdi.errors import LogFormatError
    from fdi.io.reader import McapLog
    from fdi.io.runlog import EVENTS_TOPIC, log_events
    from fdi.io.schema import EVENT
    from fdi.io.writer import McapWriter

    # an older log's events: time, kind, joint (from 1), value and message only
    cls = EVENT.message_class()
    old = [
        cls(time=0.5, kind="detection", joint=2, value=9.0, message="cusum: 9 > 4 on joint 2"),
        cls(time=0.6, kind="fault_onset", joint=0, value=1.0, message="payload:t=0.6,size=1"),
    ]
    path = tmp_path / "old.mcap"
    with McapWriter(path) as w:
        w.write_messages(
            EVENTS_TOPIC, EVENT, [500_000_000, 600_000_000], [m.SerializeToString() for m in old]
        )
    log = McapLog(path)
    assert log_events(log, JOINTS) == [
        Event(0.5, "detection", "elbow", 9.0, "cusum: 9 > 4 on joint 2"),
        Event(0.6, "fault_onset", None, 1.0, "payload:t=0.6,size=1"),
    ]
    with pytest.raises(LogFormatError, match="names joint 2; the run has 1 named joints"):
        log_events(log, ("shoulder",))
