"""A simulated run exported as a bag and diagnosed finds what the loop's diagnosis found."""

from __future__ import annotations

import csv
import dataclasses
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import fdi
from fdi.analysis.replay import online_detections, replay
from fdi.errors import ConfigError, RecordingError, RobotLoadError
from fdi.io import load_run
from fdi.ros2.diagnose import DiagnoseSettings, diagnose, fit_nominal
from fdi.ros2.diagnosis_log import write_outputs
from fdi.ros2.export import export_run
from fdi.ros2.nominal import estimate_noise
from fdi.ros2.observe import Segments, hold_finite, observe

FAULTS = (
    "actuator_bias:t=1.0,size=2.0,joint=2,duration=0.5",
    "external_step:t=2.2,size=6.0,joint=1,duration=0.5",
)
#: The simulated plant integrates with semi-implicit Euler: w = 1 in the consistency residual.
SIM = DiagnoseSettings(effort_topic="/joint_commands", velocity_weight=1.0)


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, fdi.Run]:
    base = fdi.Scenario.load("arm2dof-nominal").ideal()
    # a bag diagnosed from a nominal recording runs the diagnosis's defaults, the plain
    # residual evaluation: the loop it is compared with runs it too
    base = base.replace(diagnosis=base.diagnosis.plain())
    healthy = fdi.simulate(base.replace(name="healthy", duration=8.0, seed=3))
    faulty = fdi.simulate(
        base.replace(name="faulty", duration=3.2, faults=tuple(map(fdi.parse_fault, FAULTS)))
    )
    folder = tmp_path_factory.mktemp("diagnose")
    return export_run(healthy, folder / "healthy"), export_run(faulty, folder / "faulty"), faulty


@pytest.fixture(scope="module")
def result(bags):
    healthy, faulty, _ = bags
    return diagnose(faulty, "arm2dof", nominal=healthy, settings=SIM)


def _isolated(isolations) -> set[tuple[int, str]]:
    return {(i.joint, i.fault_class.value) for i in isolations if i.fault_class is not None}


def _primary_joints(events, t0: float, t1: float, primary: str = "cusum") -> set[int]:
    return {e.joint for e in events if e.detector == primary and t0 <= e.time < t1}


def test_exported_bag_finds_the_loops_faults_on_the_same_joints(bags, result):
    _, _, run = bags
    loop_iso = {(run.joint_number(e.joint), e.channel) for e in run.events if e.kind == "isolation"}
    # a constant one-joint torque is the configured class (actuator) in both: an actuator
    # bias and an external step are indistinguishable (fdi.isolate.IsolatorConfig)
    assert _isolated(result.isolations) == loop_iso == {(2, "actuator"), (1, "actuator")}
    loop_events = [e for e in run.events if e.kind == "detection"]
    for fault in run.metadata["faults"]:
        spec = fdi.parse_fault(fault)
        assert spec.duration is not None
        window = (spec.t, spec.t + spec.duration)
        ours = _primary_joints(result.detections.events, *window)
        theirs = {run.joint_number(e.joint) for e in loop_events if e.detector == "cusum"}
        theirs &= {
            run.joint_number(e.joint) for e in loop_events if window[0] <= e.time < window[1]
        }
        assert ours == theirs == {spec.joint}
        first = min(e.time for e in result.detections.events if e.time >= spec.t)
        assert first - spec.t < 0.01
    # nothing outside the fault windows (after a 0.2 s settling margin)
    quiet = [
        e
        for e in result.detections.events
        if not any(fdi.parse_fault(f).t <= e.time < fdi.parse_fault(f).t + 0.7 for f in FAULTS)
    ]
    assert quiet == []


def test_noise_estimate_recovers_the_simulated_sensors(result):
    # sensors: s_q = 2e-5 rad and a 17-bit encoder (h^2/12), s_v = 1e-3 rad/s
    h = 2 * np.pi / 131072
    s_q = np.sqrt(2e-5**2 + h**2 / 12)
    noise = result.noise
    assert np.allclose(noise.velocity_std, 1e-3, rtol=0.15)
    assert np.allclose(noise.position_std, s_q, rtol=0.35)
    assert estimate_noise(result.recording).velocity_std == pytest.approx(noise.velocity_std, 0.2)


def test_outputs_are_a_run_log_the_analysis_replays(result, tmp_path):
    files = write_outputs(result, tmp_path / "out")
    run = load_run(files["log"])
    assert set(run.detectors) == {"threshold", "cusum", "glr", "chi2"}
    assert run.residual is not None
    assert np.array_equal(run.residual, result.series["residual"])
    assert np.isnan(run.statistic("cusum")[: result.watch_from]).all()
    # the logged calibration replays the logged residuals to the same events
    replayed = replay([run], "cusum").run_events(0, 0)
    assert [(e.time, e.joint, e.channel) for e in replayed] == [
        (e.time, e.joint, e.channel) for e in online_detections(run, "cusum")
    ]
    with files["events"].open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(result.detections.events) + len(result.isolations)
    assert {r["joint"] for r in rows if r["kind"] == "isolation"} == {"shoulder", "elbow"}
    lines = result.summary_lines()
    assert len(lines) == len(result.detections.events)
    assert any("actuator on elbow" in line for line in lines)


def test_segments_stitch_to_the_uncut_pass(bags):
    healthy, _, _ = bags
    rec = SIM.read(healthy, fdi.Robot.load("arm2dof"))
    arm = fdi.Robot.load("arm2dof")
    kwargs: dict[str, Any] = dict(
        spec=SIM.diagnosis,
        model=arm,
        noise=estimate_noise(rec),
        dt=rec.dt,
        velocity_weight=1.0,
    )
    u = rec.effort_cmd
    assert u is not None
    one = observe(rec.q, rec.v, u, batch=1, **kwargs)
    cut = observe(rec.q, rec.v, u, batch=16, **kwargs)
    scale = np.abs(one["residual"]).max()
    # exp(-K W dt) of the initial error at each cut, W = 10 time constants
    assert np.abs(cut["residual"] - one["residual"]).max() < 1e-3 * scale
    assert np.array_equal(cut["residual"][:100], one["residual"][:100])
    seg = Segments(1000, 7, 30)
    grid = np.arange(1000.0)[:, None]
    assert np.array_equal(seg.stitch(seg.gather(grid)), grid)


def test_hold_finite_holds_the_last_value():
    x = np.array([[np.nan, 1.0], [2.0, np.nan], [np.nan, np.nan], [3.0, 4.0]])
    assert np.array_equal(hold_finite(x), [[0.0, 1.0], [2.0, 1.0], [2.0, 1.0], [3.0, 4.0]])


def test_nominal_until_calibrates_on_the_first_part(bags, tmp_path):
    from fdi.analysis.dataset_report import write_report

    healthy, _, _ = bags
    res = diagnose(healthy, "arm2dof", nominal_until=5.0, settings=SIM)
    assert res.watch_from == 5000
    assert res.detections.events == ()
    assert np.isnan(res.detections.statistics["cusum"][:5000]).all()
    # the report says the part is calibration data: no held-out false-alarm rate from it
    rep = write_report([write_outputs(res, tmp_path / "until")["log"]], tmp_path / "report")
    (info,) = rep.summary["unlabelled"]
    assert info["nominal_until_s"] == pytest.approx(5.0) and info["detections"] == 0
    assert info["watched_from_s"] == pytest.approx(5.0)
    assert "in-sample (calibration data)" in rep.index.read_text(encoding="utf-8")


def test_errors_name_what_is_missing(bags, tmp_path):
    healthy, faulty, _ = bags
    with pytest.raises(ConfigError, match="--nominal BAG"):
        diagnose(faulty, "arm2dof", settings=SIM)
    with pytest.raises(ConfigError, match="one of them"):
        diagnose(faulty, "arm2dof", nominal=healthy, nominal_until=1.0, settings=SIM)
    with pytest.raises(ConfigError, match=r"nominal_until.*0 < T < 3\.199"):
        diagnose(faulty, "arm2dof", nominal_until=10.0, settings=SIM)
    with pytest.raises(RobotLoadError, match="no_such_arm"):
        diagnose(faulty, "no_such_arm", nominal=healthy, settings=SIM)
    with pytest.raises(RecordingError, match="joint 'shoulder_pan_joint' is missing"):
        diagnose(faulty, "ur5", nominal=healthy, settings=SIM)
    with pytest.raises(RecordingError, match="'/nope' is not in the bag"):
        diagnose(faulty, "arm2dof", nominal=healthy, settings=DiagnoseSettings(topic="/nope"))


def test_cli_writes_the_outputs_and_one_line_per_event(bags, result, tmp_path, capsys):
    from fdi.cli import main

    healthy, faulty, _ = bags
    out = tmp_path / "cli"
    argv = ["diagnose", str(faulty), "--robot", "arm2dof", "--out", str(out)]
    argv += ["--nominal", str(healthy), "--effort-topic", "/joint_commands"]
    assert main(argv) == 0
    printed = capsys.readouterr().out.splitlines()
    assert (out / "diagnosis.mcap").is_file() and (out / "events.csv").is_file()
    events = [line for line in printed if " s  " in line]
    # w = 0.5 here (the CLI's physical-arm default): the same faults, maybe other side events
    assert any("cusum     elbow" in line and "actuator on elbow" in line for line in events)
    assert any("cusum     shoulder" in line and "actuator on shoulder" in line for line in events)
    assert printed[-1] == f"report: {out / 'report' / 'index.html'}"
    _check_recording_report(out)
    quiet = tmp_path / "quiet"
    argv = ["diagnose", str(faulty), "--robot", "arm2dof", "--out", str(quiet), "--no-report"]
    assert main([*argv, "--nominal-until", "0.9", "--effort-topic", "/joint_commands"]) == 0
    assert not (quiet / "report").exists() and "report:" not in capsys.readouterr().out
    assert main(["diagnose", str(faulty), "--robot", "arm2dof", "--out", str(out)]) == 2
    assert "--nominal-until T" in capsys.readouterr().err
    bad = ["diagnose", str(faulty), "--robot", "arm2dof", "--out", str(out), "--nominal-until"]
    assert main([*bad, "1.0", "--joint-map", "shoulder"]) == 2
    assert "NAME=VALUE" in capsys.readouterr().err


def _check_recording_report(out: Path) -> None:
    """The report of a diagnosed recording: its alarms counted as in events.csv, not scored."""
    import json

    page = (out / "report" / "index.html").read_text(encoding="utf-8")
    assert "Runs without fault labels" in page and 'src="data:image/png;base64,' in page
    assert "http://" not in page and "https://" not in page and "<script" not in page
    with (out / "events.csv").open(newline="") as f:
        events = list(csv.DictReader(f))
    with (out / "report" / "alarms.csv").open(newline="") as f:
        alarms = list(csv.DictReader(f))
    counted: dict[tuple[str, str, str], int] = {}
    for e in events:
        key = (e["kind"], e["detector"], e["joint"])
        counted[key] = counted.get(key, 0) + 1
    # the same joint names (and "none") in both files
    table = {(a["kind"], a["detector"], a["joint"]): int(a["count"]) for a in alarms}
    assert table == counted and sum(table.values()) == len(events) > 0
    first = min(float(e["time_s"]) for e in events if e["kind"] == "detection")
    assert min(float(a["first_s"]) for a in alarms) == pytest.approx(first, abs=1e-6)
    summary = json.loads((out / "report" / "summary.json").read_text())
    assert (summary["runs"], summary["unlabelled_runs"], summary["faulty_runs"]) == (1, 1, 0)
    assert summary["per_detector"] == {} and summary["fault_free_runs"] == 0
    (why,) = summary["not_computed"]
    for metric in ("detection probability", "false alarms per hour", "AUROC", "ROC", "confusion"):
        assert metric in why
    assert summary["unlabelled"][0]["duration_s"] == pytest.approx(3.2)


def test_report_of_mixed_sources_scores_the_labelled_run_only(bags, result, tmp_path):
    from fdi.analysis.dataset_report import write_report
    from fdi.io import write_run

    _, _, faulty_run = bags
    # a simulated (labelled) run and a recording: the first scored, the second listed apart
    sim = write_run(faulty_run, tmp_path / "sim.mcap")
    rec = write_outputs(result, tmp_path / "rec")["log"]
    s = write_report([sim, rec], tmp_path / "r2").summary
    assert (s["runs"], s["faulty_runs"], s["faults"], s["unlabelled_runs"]) == (2, 1, 2, 1)
    assert s["per_detector"]["cusum"]["detected"] == 2
    alarms = {row.split(",")[0] for row in (tmp_path / "r2" / "alarms.csv").read_text().split()}
    assert alarms == {"run", "diagnosis"}  # the header and the recording only


def test_the_same_bag_as_its_own_nominal_is_warned_about(bags, tmp_path):
    healthy, _, _ = bags
    copy = tmp_path / "copy"
    shutil.copytree(healthy, copy)
    with pytest.warns(RuntimeWarning, match=r"holds the same samples as the diagnosed one"):
        diagnose(copy, "arm2dof", nominal=healthy, settings=SIM)


def test_a_monitor_fitted_on_the_nominal_bag_equals_the_diagnosis_with_its_fit(bags):
    from fdi.analysis.replay import diagnosis_events

    healthy, faulty, _ = bags
    settings = dataclasses.replace(SIM, segments=1)  # the observers uncut, as the monitor's
    monitor = fdi.Monitor.from_recording(healthy, "arm2dof", settings=settings)
    res = diagnose(faulty, "arm2dof", fit=monitor.fit, settings=settings)
    rec = res.recording
    assert np.isfinite(rec.q).all()  # no lost point: the monitor misses no sample
    events = []
    for k in range(rec.n):
        events += monitor.step(rec.t[k], rec.q[k], rec.v[k], res.tau[k])
    events += monitor.finish()
    assert _isolated(res.isolations) == {(2, "actuator"), (1, "actuator")}
    names = monitor.joint_names
    assert [e.to_event(names) for e in events] == diagnosis_events(
        res.detections.events, res.isolations, names
    )


def test_a_nominal_bag_diagnoses_as_its_fit_does(bags, result):
    """Both paths run the isolator with the settings' velocity weight (w = 1 here)."""
    healthy, faulty, _ = bags
    fitted = fit_nominal(healthy, "arm2dof", settings=SIM)
    again = diagnose(faulty, "arm2dof", fit=fitted, settings=SIM)
    assert again.detections.events == result.detections.events
    assert again.isolations == result.isolations and result.isolations
    assert again.settings == result.settings and result.settings.velocity_weight == 1.0
