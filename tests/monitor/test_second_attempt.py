"""The second isolation attempt in the loop, and the replay, a recording and the monitor agree.

A 0.58 N m actuator bias on joint 1 of arm2dof at 0.8 s sits at the edge of what
the plain residual evaluation isolates: its first window (to ``isolation_delay``
= 50 ms after the detection) names no class, the second (to 100 ms,
:mod:`fdi.isolate.retry`) names an actuator fault on the shoulder. A 0.3 N m bias
raises several detections, each first window naming nothing: a second attempt
follows each one, unless another detection opened an isolation before it fell due
or the run ended first. A 2 N m bias is isolated at once: no second attempt. The
log's replay, a bag of the run diagnosed with the scenario's fit and a
:class:`fdi.Monitor` fed its samples give the loop's events bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import fdi
from fdi.analysis.replay import diagnosis_events, replay_diagnosis
from fdi.faults import parse_fault
from fdi.monitor.fitted import FittedDiagnosis, fit_scenario

_BASE = fdi.Scenario.load("arm2dof-nominal").ideal()
PLAIN = _BASE.replace(diagnosis=_BASE.diagnosis.plain()).replace(duration=1.5)
DELAY = PLAIN.diagnosis.isolation_delay
EDGE, SMALL, CLEAR = 0.58, 0.3, 2.0  # N m


def _scenario(size: float) -> fdi.Scenario:
    return PLAIN.replace(faults=(parse_fault(f"actuator_bias:joint=1,t=0.8,size={size}"),))


def _isolations(run: fdi.Run) -> list[fdi.Event]:
    return [e for e in run.events if e.kind == "isolation"]


def _diagnosis_events(run: fdi.Run) -> list[fdi.Event]:
    return [e for e in run.events if e.kind in ("detection", "isolation")]


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("logs")


@pytest.fixture(scope="module")
def runs(logs: Path) -> dict[float, fdi.Run]:
    return {s: fdi.simulate(_scenario(s), log_dir=logs / f"s{s}") for s in (EDGE, SMALL, CLEAR)}


@pytest.fixture(scope="module")
def fit() -> FittedDiagnosis:
    return fit_scenario(_scenario(EDGE))


def test_the_second_attempt_decides_with_its_own_time_confidence_and_attempt(runs):
    run = runs[EDGE]
    (det,) = [e for e in run.events if e.kind == "detection" and e.detector == "cusum"][:1]
    first, second = _isolations(run)
    assert (first.channel, first.attempt, first.joint) == ("none", 1, None)
    assert (second.channel, second.attempt, second.joint) == ("actuator", 2, "shoulder")
    assert first.time == pytest.approx(det.time + DELAY, abs=1e-9)
    assert second.time == pytest.approx(det.time + 2 * DELAY, abs=1e-9)
    assert "attempt 2 on 0.100 s" in second.message and "attempt" not in first.message
    assert second.value != first.value  # its own confidence
    # scored: the second attempt is the run's isolation, its time and attempt kept
    (entry,) = run.metrics["diagnosis"]
    assert entry["isolated_class"] == "actuator" and entry["class_correct"]
    assert entry["isolation_attempt"] == 2
    assert entry["isolation_time"] == pytest.approx(second.time, abs=1e-12)
    assert entry["confidence"] == pytest.approx(second.value, abs=1e-12)


def test_the_attempt_is_a_typed_field_of_the_logged_event(runs):
    read = fdi.load_run(runs[EDGE].path)
    assert [e.attempt for e in _isolations(read)] == [1, 2]
    assert _isolations(read) == _isolations(runs[EDGE])
    assert {e.attempt for e in read.events if e.kind != "isolation"} == {None}


def test_no_second_attempt_after_a_first_that_isolated(runs):
    isolations = _isolations(runs[CLEAR])
    assert [(e.channel, e.attempt) for e in isolations] == [("actuator", 1)]


def test_a_second_attempt_follows_each_unnamed_first_unless_superseded(runs):
    run = runs[SMALL]
    isolations = _isolations(run)
    firsts = [e for e in isolations if e.attempt == 1]
    seconds = [e for e in isolations if e.attempt == 2]
    assert len(firsts) >= 3 and seconds  # the run the rule is tested on
    t_end = run.t[-1]
    opened = sorted(e.time - DELAY for e in firsts)  # each first's detection
    followed = 0
    for t_det in opened:
        later = [s for s in seconds if s.time == pytest.approx(t_det + 2 * DELAY, abs=1e-9)]
        superseded = any(t_det < t <= t_det + 2 * DELAY + 1e-9 for t in opened)
        ended = t_det + DELAY >= t_end - 1e-9
        assert len(later) == (0 if superseded or ended else 1), t_det
        followed += len(later)
    assert followed == len(seconds)
    assert any(t_det + DELAY >= t_end - 1e-9 for t_det in opened)  # one the run ended


@pytest.mark.parametrize("size", [EDGE, SMALL])
def test_replay_of_the_log_equals_the_loop(runs, size):
    read = fdi.load_run(runs[size].path)
    detections, isolations = replay_diagnosis(read)
    events = diagnosis_events(detections.events, isolations, read.joint_names)
    assert events == _diagnosis_events(runs[size])
    assert 2 in {i.attempt for i in isolations}


@pytest.mark.parametrize("size", [EDGE, SMALL])
def test_monitor_equals_the_loop_sample_for_sample(runs, fit, size):
    run = runs[size]
    monitor = fdi.Monitor(fit)
    events = []
    for k in range(len(run.t)):
        events += monitor.step(run.t[k], run.q_meas[k], run.v_meas[k], run.tau_cmd[k])
    events += monitor.finish()
    assert [e.to_event(monitor.joint_names) for e in events] == _diagnosis_events(run)


def test_a_bag_of_the_run_diagnosed_with_its_fit_equals_the_loop(runs, fit, tmp_path):
    from fdi.ros2.diagnose import DiagnoseSettings, diagnose
    from fdi.ros2.export import export_run

    run = runs[EDGE]
    export_run(run, tmp_path / "bag")
    settings = DiagnoseSettings(effort_topic="/joint_commands", segments=1)
    res = diagnose(tmp_path / "bag", fit.robot, fit=fit, settings=settings)
    events = diagnosis_events(res.detections.events, res.isolations, run.joint_names)
    assert events == _diagnosis_events(run)
    # the event line of the detection names the last attempt's class
    (line,) = [x for x in res.summary_lines() if "->" in x]
    assert line.endswith(
        "-> actuator on shoulder (" + f"{_isolations(run)[1].value:.2f}, attempt 2)"
    )
