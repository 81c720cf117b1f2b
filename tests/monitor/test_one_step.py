"""One diagnosis step: the loop, the replay of its log, a recording of it and the monitor agree.

One faulty run (an actuator bias on joint 1 at 0.8 s, a dropout of joint 2's
sensors at 1.1 s) is diagnosed in the loop; its log replayed, a bag exported from
it diagnosed with the scenario's fit, and a :class:`fdi.Monitor` fed its samples
give the same events and statistics bit for bit. The plain residual evaluation: the
faults fall in the shipped adaptation's 1 s settle, and the re-basing corrects the
observers as they run, so series computed beforehand are watched without it.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import fdi
from fdi.analysis.replay import diagnosis_events, replay_diagnosis
from fdi.errors import ConfigError, LogFormatError
from fdi.faults import parse_fault
from fdi.monitor.fitted import FittedDiagnosis, fit_scenario
from fdi.monitor.pipeline import BatchDiagnosis
from fdi.monitor.rebase import RebaseSpec
from fdi.monitor.watch import watch_series
from fdi.ros2.observe import hold_finite, observe

_BASE = fdi.Scenario.load("arm2dof-nominal").ideal()
SCENARIO = _BASE.replace(diagnosis=_BASE.diagnosis.plain()).replace(
    duration=1.5,
    faults=(
        parse_fault("actuator_bias:joint=1,t=0.8,size=5"),
        parse_fault("sensor_dropout:joint=2,t=1.1,duration=0.02"),
    ),
)
DIAGNOSIS_KINDS = ("detection", "isolation")
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "ros2_monitor_node.py"


@pytest.fixture(scope="module")
def loop(tmp_path_factory: pytest.TempPathFactory) -> fdi.Run:
    run = fdi.simulate(SCENARIO, log_dir=tmp_path_factory.mktemp("logs"))
    kinds = [e.kind for e in run.events if e.kind in DIAGNOSIS_KINDS]
    # the run the agreement is tested on: detections and isolations of both faults
    assert kinds.count("isolation") == 2 and "validity" in str(run.events)
    return run


@pytest.fixture(scope="module")
def fit() -> FittedDiagnosis:
    return fit_scenario(SCENARIO)


def _loop_events(run: fdi.Run) -> list[fdi.Event]:
    return [e for e in run.events if e.kind in DIAGNOSIS_KINDS]


def _feed(monitor: fdi.Monitor, run: fdi.Run, skip: frozenset[int] = frozenset(), n=None) -> list:
    out = []
    for k in range(len(run.t) if n is None else n):
        if k not in skip:
            out += monitor.step(run.t[k], run.q_meas[k], run.v_meas[k], run.tau_cmd[k])
    return out + monitor.finish()


def test_replay_of_the_log_equals_the_loop(loop):
    read = fdi.load_run(loop.path)
    detections, isolations = replay_diagnosis(read)
    assert diagnosis_events(detections.events, isolations, read.joint_names) == _loop_events(loop)
    for name, stat in detections.statistics.items():
        np.testing.assert_array_equal(stat, loop.statistic(name))


def test_alarms_fed_from_the_log_equal_the_loops_as_raised(loop, fit):
    # feed() logs each detector's alarms as step() does: the loop's run.alarms, and
    # the detection events name the joints of their columns
    diag = BatchDiagnosis(
        fit.spec, fit.diagnosis_model, fit.noise, dt=fit.dt, n_steps=len(loop.t), batch=1,
        calibration=fit.calibration, velocity_weight=fit.velocity_weight, bridge=False,
    )  # fmt: skip
    names = ("residual", "nis", "consistency")
    given = {name: np.asarray(getattr(loop, name))[:, None] for name in names}
    y_q, y_v = loop.q_meas[:, None], loop.v_meas[:, None]
    diag.feed(given, y_q, y_v, loop.tau_cmd[:, None], np.isfinite(y_q) & np.isfinite(y_v))
    diag.finish(len(loop.t))
    assert set(diag.alarms) == set(loop.alarms) == set(fit.spec.detector_names)
    for name, flags in diag.alarms.items():
        assert flags[:, 0].any()  # the bias raises every detector
        np.testing.assert_array_equal(flags[:, 0], loop.alarm_flags[name])
    events = [d.to_event(loop.joint_names) for d in diag.detections(0)]
    assert events == [e for e in loop.events if e.kind == "detection"]
    assert {e.joint for e in events} <= {"shoulder", "elbow", None}


def test_a_bag_of_the_run_diagnosed_with_its_fit_equals_the_loop(loop, fit, tmp_path):
    from fdi.ros2.diagnose import DiagnoseSettings, diagnose
    from fdi.ros2.export import export_run

    export_run(loop, tmp_path / "bag")
    settings = DiagnoseSettings(effort_topic="/joint_commands", segments=1)
    res = diagnose(tmp_path / "bag", fit.robot, fit=fit, settings=settings)
    np.testing.assert_array_equal(res.recording.q, loop.q_meas)  # the same samples
    # a recording's lost points are dropped messages, not a sensor fault: the validity
    # check's event and the isolation it opened are the loop's only ones it lacks
    validity = [e.time for e in loop.events if e.message.startswith("validity")]
    expected = [
        e
        for e in _loop_events(loop)
        if e.time not in validity and f"detection at {validity[0]:.3f} s" not in e.message
    ]
    assert len(expected) == len(_loop_events(loop)) - 2
    assert diagnosis_events(res.detections.events, res.isolations, loop.joint_names) == expected
    for name in ("residual", "nis", "consistency"):
        np.testing.assert_array_equal(res.series[name], getattr(loop, name))
    for name, stat in res.detections.statistics.items():
        np.testing.assert_array_equal(stat, loop.statistic(name))


def test_series_of_a_re_basing_diagnosis_are_watched_and_replayed_without_it(loop, fit):
    # a fit or a log whose diagnosis re-bases: the series are watched as without it
    rebasing = dataclasses.replace(fit.spec, rebase=RebaseSpec(enabled=True))
    series = {name: getattr(loop, name) for name in ("residual", "nis", "consistency")}
    common = dict(
        q=loop.q_meas, v=loop.v_meas, tau=loop.tau_cmd, calibration=fit.calibration,
        model=fit.diagnosis_model, noise=fit.noise, dt=fit.dt,
        velocity_weight=fit.velocity_weight, bridge=False, validity=True,
    )  # fmt: skip
    plain = watch_series(series, spec=fit.spec, **common)
    got = watch_series(series, spec=rebasing, **common)
    assert got[0].events == plain[0].events and got[1] == plain[1]
    assert diagnosis_events(got[0].events, got[1], loop.joint_names) == _loop_events(loop)
    # the log of a run with re-basing on that never re-based replays; one that did is refused
    read = fdi.load_run(loop.path)
    meta = copy.deepcopy(read.metadata)
    meta["scenario"]["diagnosis"]["rebase"] = {"enabled": True, "delay": 0.2}
    on = dataclasses.replace(read, metadata=meta)
    detections, isolations = replay_diagnosis(on)
    assert diagnosis_events(detections.events, isolations, read.joint_names) == _loop_events(loop)
    events = [*on.events, fdi.Event(1.25, "rebase", "shoulder", 5.0, "re-based")]
    with pytest.raises(LogFormatError, match=r"re-based its observers online at 1\.250 s"):
        replay_diagnosis(dataclasses.replace(on, events=events))


def test_monitor_equals_the_loop_sample_for_sample(loop, fit):
    monitor = fdi.Monitor(fit)
    stats = {name: loop.statistic(name) for name in fit.spec.detector_names}
    events = []
    for k in range(len(loop.t)):
        events += monitor.step(loop.t[k], loop.q_meas[k], loop.v_meas[k], loop.tau_cmd[k])
        np.testing.assert_array_equal(monitor.diagnosis.residual[0, 0], loop.residual[k])
        for name, s in monitor.diagnosis.statistics.items():
            np.testing.assert_array_equal(s[0, 0], stats[name][k])
    events += monitor.finish()
    assert [e.to_event(monitor.joint_names) for e in events] == _loop_events(loop)
    assert (monitor.missed, monitor.late, monitor.restarts) == (0, 0, 0)


def test_missed_samples_are_stepped_as_the_recording_diagnosis_steps_lost_points(loop, fit):
    # one missed sample before the bias, one inside its isolation window; the first
    # second only (the dropout after it is a sensor fault, which a recording's lost
    # points are not)
    skip, n = frozenset({600, 820}), 1000
    monitor = fdi.Monitor(fit)
    events = [e.to_event(monitor.joint_names) for e in _feed(monitor, loop, skip, n)]
    assert monitor.missed == 2 and monitor.late == 0

    lost = np.array(sorted(skip))
    q, v = loop.q_meas[:n].copy(), loop.v_meas[:n].copy()
    q[lost] = v[lost] = np.nan
    tau = loop.tau_cmd[:n].copy()
    tau[lost] = np.nan
    tau = hold_finite(tau)
    model = fit.diagnosis_model
    series = observe(
        q, v, tau, spec=fit.spec, model=model, noise=fit.noise, dt=fit.dt, batch=1,
        friction=fit.friction, velocity_weight=fit.velocity_weight,
    )  # fmt: skip
    detections, isolations = watch_series(
        series, q=q, v=v, tau=tau, calibration=fit.calibration, spec=fit.spec, model=model,
        noise=fit.noise, dt=fit.dt, velocity_weight=fit.velocity_weight,
    )  # fmt: skip
    assert events == diagnosis_events(detections.events, isolations, loop.joint_names)
    # the gap changes the residual but not what is found: the same faults, same joints
    found = [(e.kind, e.joint) for e in _loop_events(loop) if e.time < n * fit.dt]
    assert [(e.kind, e.joint) for e in events] == found


def test_late_samples_are_dropped_and_counted(loop, fit):
    monitor = fdi.Monitor(fit)
    events = []
    for k in range(len(loop.t)):
        step = (loop.t[k], loop.q_meas[k], loop.v_meas[k], loop.tau_cmd[k])
        events += monitor.step(*step)
        if k in (300, 900):
            # the same sample again, an older one, and one within half a period
            assert monitor.step(*step) == []
            assert monitor.step(loop.t[k - 5], *step[1:]) == []
            assert monitor.step(loop.t[k] + 0.4 * fit.dt, *step[1:]) == []
    events += monitor.finish()
    assert monitor.late == 6 and monitor.missed == 0
    assert [e.to_event(monitor.joint_names) for e in events] == _loop_events(loop)


def test_a_gap_longer_than_max_gap_restarts_with_a_warm_up(loop, fit):
    monitor = fdi.Monitor(fit, max_gap=0.05)
    for k in range(100):
        monitor.step(loop.t[k], loop.q_meas[k], loop.v_meas[k], loop.tau_cmd[k])
    assert monitor.k == 99
    monitor.step(loop.t[200], loop.q_meas[200], loop.v_meas[200], loop.tau_cmd[200])
    assert monitor.restarts == 1 and monitor.k == 0 and monitor.missed == 0
    # the detectors wait for the observers again: NaN statistics in the new warm-up
    assert all(np.isnan(s).all() for s in monitor.diagnosis.statistics.values())


def test_a_sample_of_the_wrong_shape_or_time_is_refused(fit):
    monitor = fdi.Monitor(fit)
    nv = fit.robot.nv
    with pytest.raises(ConfigError, match=rf"q: must be one sample of the {nv} joints.*\(3,\)"):
        monitor.step(0.0, np.zeros(3), np.zeros(nv), np.zeros(nv))
    with pytest.raises(ConfigError, match="t: must be a finite time"):
        monitor.step(math.nan, np.zeros(nv), np.zeros(nv), np.zeros(nv))
    with pytest.raises(ConfigError, match="max_gap"):
        fdi.Monitor(fit, max_gap=0.0)


def test_feed_refuses_an_output_the_diagnosis_does_not_have(fit):
    diag = BatchDiagnosis(
        fit.spec, fit.robot, fit.noise, dt=fit.dt, n_steps=10, batch=1,
        calibration=fit.calibration,
    )  # fmt: skip
    zeros = np.zeros((10, 1, fit.robot.nv))
    with pytest.raises(ConfigError, match=r"no observer output 'resid'.*'residual'"):
        diag.feed({"resid": zeros}, zeros, zeros, zeros)


def test_the_ros2_node_example_compiles():
    compile(EXAMPLE.read_text(), str(EXAMPLE), "exec")
