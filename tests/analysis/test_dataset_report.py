"""The dataset report: its tables equal the evaluation functions', its summary, its HTML."""

from __future__ import annotations

import io
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import fdi
from fdi.analysis import evaluation as ev
from fdi.analysis.confusion import sort_confusion
from fdi.analysis.dataset_report import write_report
from fdi.analysis.diagnosis_log import read_diagnosis
from fdi.analysis.report_tables import CSV_TABLES, Accumulator
from fdi.campaign import run_campaign
from fdi.errors import ConfigError, LogFormatError

SPEC = """
name = "report-tiny"
scenario = "arm2dof-ideal"
duration = 1.0
seed = 3

[faults]
types = ["actuator_bias", "sensor_bias", "actuator_stuck"]
joints = [1, 2]
sizes = [0.02, 0.2]
sensor_sizes = [20.0, 200.0]
onset = [0.5, 0.5]
duration = 0.3

[nominal]
runs = 2

[diagnosis]
calibration_runs = 1
"""
FACTORS = (0.5, 1.0, 2.0)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("report")
    spec = root / "tiny.toml"
    spec.write_text(SPEC)
    result = run_campaign(spec, root / "ds", workers=1, progress=False)
    assert result.ok == 12
    return root / "ds"


@pytest.fixture(scope="module")
def runs(dataset: Path) -> list[fdi.Run]:
    return [fdi.load_run(p) for p in sorted((dataset / "runs").glob("*.mcap"))]


@pytest.fixture(scope="module")
def report(dataset: Path, tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    return write_report(dataset, tmp_path_factory.mktemp("out") / "report", factors=FACTORS)


def _csv(report, name: str) -> pd.DataFrame:  # noqa: ANN001
    return pd.read_csv(report.out / f"{name}.csv")


def _same(got: pd.DataFrame, want: pd.DataFrame) -> None:
    """Equal columns and values, as the CSV round trip keeps them (floats to 1e-12)."""
    assert list(got.columns) == list(want.columns)
    assert len(got) == len(want)
    for col in want.columns:
        a, b = got[col].to_numpy(), want[col].to_numpy()
        if pd.api.types.is_numeric_dtype(want[col]) and not pd.api.types.is_bool_dtype(want[col]):
            np.testing.assert_allclose(a.astype(float), b.astype(float), rtol=1e-12, err_msg=col)
        else:
            assert [str(x) for x in a] == [str(x) for x in b], col


def test_the_report_writes_every_file(report) -> None:
    names = {p.name for p in report.files}
    assert {f"{t}.csv" for t in CSV_TABLES} | {"index.html", "summary.json"} <= names
    for fig in ("detection", "delay_cdf", "roc", "mdf", "confusion", "false_alarms"):
        assert {f"{fig}.png", f"{fig}.svg"} <= names
    assert report.files[0] == report.index == report.out / "index.html"
    assert all(p.is_file() and p.stat().st_size > 0 for p in report.files)
    assert set(report.timings) == {"read", "score", "tables", "figures", "html"}


def test_the_csv_tables_are_the_evaluation_functions(report, runs) -> None:
    scores = ev.score_runs(runs, factors=FACTORS)
    assert scores.joint_names == ("shoulder", "elbow")
    at1 = scores.faults[scores.faults["factor"] == 1.0]
    names = scores.joint_names
    _same(_csv(report, "detection"), ev.detection_probability(at1, joint_names=names))
    _same(_csv(report, "delays"), ev.delays(at1))
    _same(_csv(report, "false_alarms"), ev.false_alarm_rate(scores.runs))
    _same(_csv(report, "roc"), ev.roc(scores))
    _same(_csv(report, "auroc"), ev.auroc(scores.runs))
    _same(_csv(report, "confusion_class"), ev.confusion(runs, "class"))
    _same(_csv(report, "confusion_joint"), ev.confusion(runs, "joint"))
    det = ev.detection_probability(at1, joint_names=names)
    mdf = _csv(report, "mdf")
    want = ev.minimum_detectable_fault(det[det["size"].notna()], joint_names=names)
    _same(mdf[list(want.columns)], want)  # plus sizes in σ and the unit
    assert set(mdf["type"]) == {"actuator_bias", "sensor_bias"}  # a stuck joint has no size
    assert set(mdf["unit"]) == {"N·m", "rad"}


def test_the_csv_tables_list_joints_in_the_robots_order(report) -> None:
    # arm2dof: shoulder, elbow (alphabetically the other way round); "none" last
    order = ["shoulder", "elbow", "none"]
    for name in ("detection", "mdf"):
        table = _csv(report, name)
        for _, g in table.groupby(["detector", "type"], sort=False):
            assert list(dict.fromkeys(g["joint"])) == ["shoulder", "elbow"], name
    conf = _csv(report, "confusion_joint")
    assert list(dict.fromkeys(conf["true"])) == ["shoulder", "elbow"]
    for _, g in conf.groupby("true", sort=False):
        iso = g["isolated"].tolist()
        assert iso == sorted(iso, key=order.index)
    # every fault of this campaign is isolated (the stuck elbow by the second attempt):
    # "none" last is pinned on rows made here, in the order the report sorts them
    made = pd.DataFrame(
        {
            "true": ["elbow", "shoulder", "elbow", "shoulder", "shoulder"],
            "isolated": ["none", "elbow", "elbow", "none", "shoulder"],
            "count": 1,
            "non_isolable": False,
        }
    )
    got = sort_confusion(made, "joint", ("shoulder", "elbow"))
    assert list(zip(got["true"], got["isolated"], strict=True)) == [
        ("shoulder", "shoulder"),
        ("shoulder", "elbow"),
        ("shoulder", "none"),
        ("elbow", "elbow"),
        ("elbow", "none"),
    ]
    for table in report.summary["sigma"].values():
        assert list(table) == ["shoulder", "elbow"]


def test_sizes_in_sigma_use_the_fault_free_residuals_spread(report, runs) -> None:
    sr, sc = ev.residual_sigma(runs), ev.residual_sigma(runs, "consistency")
    got = report.summary["sigma"]
    assert got["residual_nm"] == pytest.approx({str(k): v for k, v in sr.items()}, rel=1e-12)
    assert got["consistency_rad_s"] == pytest.approx({str(k): v for k, v in sc.items()})
    mdf = _csv(report, "mdf")
    bias = mdf[mdf["type"] == "actuator_bias"]
    # one σ of an actuator bias is σ_r of its joint (fdi.faults.sizing.sigma_unit)
    for r in bias.itertuples():
        if np.isfinite(r.size_50):
            assert r.size_50_sigma == pytest.approx(r.size_50 / sr[r.joint])


def test_the_summary_holds_the_headline_figures(report, runs) -> None:
    s = json.loads((report.out / "summary.json").read_text())
    assert s == report.summary
    free = [r for r in runs if not r.metrics["diagnosis"]]
    assert (s["runs"], s["fault_free_runs"], s["faulty_runs"]) == (12, 2, 10)
    assert s["fault_free_hours"] == pytest.approx(sum(r.metrics["duration_s"] for r in free) / 3600)
    assert s["faults"] == 10 and s["factors"] == list(FACTORS) and s["not_computed"] == []
    assert s["primary_detector"] == runs[0].metadata["diagnosis"]["primary"]
    fa = _csv(report, "false_alarms").query("factor == 1.0").set_index("detector")
    au = _csv(report, "auroc").query("category == 'mean'").set_index("detector")
    assert s["deadline_s"] == 0.2 and s["decision"] == "decision"
    for det, d in s["per_detector"].items():
        if det == "decision":  # the runs' own scores: primary and validity check
            online = [e["detected"] for r in runs for e in r.metrics["diagnosis"]]
            in_time = [
                e["detected"] and e["delay"] <= 0.2 for r in runs for e in r.metrics["diagnosis"]
            ]
            assert d["in_time"] == sum(in_time)
        else:
            online = [x for r in runs for x in r.metrics["detectors"][det]["detected"]]
        assert d["detected"] == sum(online) and d["faults"] == len(online) == 10
        assert d["false_alarms"] == fa.loc[det, "false_alarms"]
        assert d["false_alarms_upper"] == pytest.approx(fa.loc[det, "upper"])
        assert d["detection_lower"] <= d["detection_probability"] <= d["detection_upper"] + 1e-12
        want = au.loc[det, "auroc"]
        assert d["auroc_mean"] == (None if np.isnan(want) else pytest.approx(want))
    assert {m["detector"] for m in s["mdf"]} == {"decision"}


def test_the_html_is_one_self_contained_file(report) -> None:
    text = report.index.read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", text)
    assert "<script" not in text and "@import" not in text
    imgs = re.findall(r"<img [^>]*src=\"([^\"]*)\"", text)
    assert len(imgs) == 6 and all(s.startswith("data:image/png;base64,") for s in imgs)
    assert "Not computed" not in text


def test_streamed_batches_add_up_to_one(runs) -> None:
    whole, parts = Accumulator(FACTORS), Accumulator(FACTORS)
    whole.add(runs)
    for i in range(0, len(runs), 5):
        parts.add(runs[i : i + 5])
    a, b = whole.tables(), parts.tables()
    for name in CSV_TABLES:
        pd.testing.assert_frame_equal(a[name], b[name], check_dtype=False)
    assert parts.sigma("residual") == pytest.approx(whole.sigma("residual"), rel=1e-12)


def test_the_diagnosis_channels_read_alone_score_as_the_whole_log(runs) -> None:
    light = [read_diagnosis(r.path) for r in runs]
    for full, part in zip(runs, light, strict=True):
        assert part.name == full.name and part.metrics == full.metrics
        assert np.array_equal(part.residual, full.residual)
        assert np.array_equal(part.consistency, full.consistency)
        for det in full.detectors:
            assert np.array_equal(part.statistic(det), full.statistic(det), equal_nan=True)
            assert np.array_equal(part.threshold(det), full.threshold(det))
        np.testing.assert_allclose(part.t, full.t, atol=1e-9, rtol=0)
        assert part.q.shape == full.q.shape and part.q.strides == (0, 0)  # not read
    a, b = ev.score_runs(runs, factors=FACTORS), ev.score_runs(light, factors=FACTORS)
    pd.testing.assert_frame_equal(a.faults, b.faults)
    pd.testing.assert_frame_equal(a.runs, b.runs)


def test_one_run_log_without_a_fault_free_sibling_says_what_it_cannot_compute(
    dataset: Path, tmp_path: Path
) -> None:
    log = sorted((dataset / "runs").glob("*actuator_bias*.mcap"))[0]
    r = write_report([log], tmp_path / "one")
    s = r.summary
    assert (s["runs"], s["faulty_runs"], s["fault_free_runs"]) == (1, 1, 0)
    assert len(s["not_computed"]) == 1 and "false alarms per hour" in s["not_computed"][0]
    assert all("false_alarms_per_hour" not in d for d in s["per_detector"].values())
    assert len(_csv(r, "false_alarms")) == 0 and len(_csv(r, "auroc")) == 0
    assert len(_csv(r, "detection")) > 0
    assert not (r.out / "false_alarms.png").exists() and (r.out / "detection.png").is_file()
    assert "Not computed: false alarms per hour" in r.index.read_text()
    assert write_report(log, tmp_path / "same").summary["runs"] == 1  # one path, not a list


def test_fault_free_runs_only_report_false_alarms(dataset: Path, tmp_path: Path) -> None:
    logs = sorted((dataset / "runs").glob("*nominal*.mcap"))
    r = write_report(logs, tmp_path / "free")
    s = r.summary
    assert (s["faulty_runs"], s["fault_free_runs"], s["faults"]) == (0, 2, 0)
    assert len(s["not_computed"]) == 1 and "inject no fault" in s["not_computed"][0]
    assert len(_csv(r, "false_alarms")) > 0 and len(_csv(r, "detection")) == 0
    assert {p.name for p in r.files if p.suffix == ".png"} == {"false_alarms.png"}
    assert "Not computed: detection probability" in r.index.read_text()


def test_bad_sources_are_refused_naming_the_path(tmp_path: Path) -> None:
    with pytest.raises(LogFormatError, match=r"nosuch: no such dataset folder"):
        write_report(tmp_path / "nosuch")
    with pytest.raises(LogFormatError, match=r"not a dataset folder \(no runs/ inside\)"):
        write_report(tmp_path)
    (tmp_path / "runs").mkdir()
    with pytest.raises(LogFormatError, match=r"has no run logs \(runs/\*\.mcap\)"):
        write_report(tmp_path)
    with pytest.raises(ConfigError, match="no run logs given"):
        write_report([])
    (tmp_path / "a.txt").write_text("x")
    with pytest.raises(LogFormatError, match=r"a\.txt: not a run log"):
        write_report([tmp_path / "a.txt"])
    (tmp_path / "runs" / "bad.mcap").write_text("not mcap")
    with pytest.raises(LogFormatError, match="bad.mcap"):
        write_report(tmp_path)
    assert not (tmp_path / "report").exists()  # refused before any file is made


def test_interval_bars_stay_drawable_when_a_bound_rounds_past_the_estimate() -> None:
    from fdi.analysis.report_figures import draw

    det = pd.DataFrame(
        dict(
            detector="cusum", type="actuator_bias", joint=1, size=[1.0, 2.0], n=10,
            detected=[5, 10], probability=[0.5, 1.0], lower=[0.2, 0.7], upper=[0.8, 1 - 1e-16],
        )
    )  # fmt: skip
    fig = draw("detection", {"detection": det})
    assert fig is not None
    fig.savefig(io.BytesIO(), format="png")


def test_unlabelled_alarms_are_counted_per_detector_and_joint(runs):
    import dataclasses

    from fdi.analysis import report_unlabelled as unl
    from fdi.records import Event

    diag = {**runs[0].metadata["diagnosis"], "nominal_until_s": 0.4, "primary": "cusum"}
    meta = {k: v for k, v in runs[0].metadata.items() if k != "scenario"}
    j2 = run_joint = runs[0].joint_names[1]
    events = [
        Event(0.30, "detection", j2, 9.0, "cusum: 9 > 4", detector="cusum", channel="residual"),
        Event(0.55, "detection", j2, 9.0, "cusum: 9 > 4", detector="cusum", channel="residual"),
        Event(0.70, "detection", None, 99.0, "chi2: 99 > 50", detector="chi2", channel="nis"),
        Event(0.60, "isolation", j2, 0.5, "actuator on joint 2", channel="actuator"),
        Event(0.50, "fault_onset", runs[0].joint_names[0], 0.0, "not an alarm"),
    ]
    run = dataclasses.replace(
        runs[0], metadata={**meta, "diagnosis": diag}, labels=None, events=events
    )
    assert unl.is_labelled(runs[0]) and not unl.is_labelled(run)
    rows = {(r["kind"], r["detector"], r["joint"]): r for r in unl.alarm_rows(run)}
    assert set(rows) == {("detection", "cusum", run_joint), ("detection", "chi2", "none"),
                         ("isolation", "cusum", run_joint)}  # fmt: skip
    cusum = rows[("detection", "cusum", run_joint)]
    assert (cusum["count"], cusum["first_s"], cusum["last_s"], cusum["in_sample"]) == (
        2, 0.30, 0.55, 1,
    )  # fmt: skip
    assert rows[("isolation", "cusum", run_joint)]["fault_class"] == "actuator"
    assert rows[("detection", "chi2", "none")]["in_sample"] == 0
    # one detector's joints in the robot's order (shoulder, elbow), "none" last
    j1 = runs[0].joint_names[0]
    glr = [
        Event(t, "detection", j, 9.0, "glr", detector="glr", channel="residual")
        for t, j in ((0.3, None), (0.4, j2), (0.5, j1))
    ]
    per_joint = dataclasses.replace(run, events=glr)
    assert [r["joint"] for r in unl.alarm_rows(per_joint)] == ["shoulder", "elbow", "none"]


def test_the_deadline_is_a_report_option_and_the_campaigns_by_default(dataset, tmp_path) -> None:
    from fdi.analysis.dataset_report import _campaign

    # 1 ms: no fault of the dataset is detected that fast; detected at all is unchanged
    quick = write_report(dataset, tmp_path / "quick", factors=(1.0,), deadline=0.001)
    assert quick.summary["deadline_s"] == 0.001
    full = quick.summary["per_detector"]["decision"]
    assert full["in_time"] < full["detected"]  # some detections take longer than 1 ms
    for d in quick.summary["per_detector"].values():
        assert d["in_time"] <= d["detected"] and d["detection_probability"] == d["in_time"] / 10
    assert _campaign(dataset).deadline == 0.2  # the campaign's own (its spec's default)
    folder = tmp_path / "ds"
    folder.mkdir()
    (folder / "campaign.json").write_text('{"spec": {"deadline": 0.5}}')
    assert _campaign(folder).deadline == 0.5 and _campaign(tmp_path / "nothing").deadline is None
    with pytest.raises(ConfigError, match="deadline"):
        write_report(dataset, tmp_path / "bad", deadline=0.0)


def _copy(dataset: Path, tmp_path: Path) -> Path:
    import shutil

    shutil.copytree(dataset, tmp_path / "ds", ignore=shutil.ignore_patterns("report"))
    return tmp_path / "ds"


def test_an_interrupted_rerun_never_shows_an_index_beside_another_generation(
    dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from fdi.analysis import dataset_report, report_figures

    ds = _copy(dataset, tmp_path)
    rep = ds / "report"
    write_report(ds, factors=FACTORS)
    old = {p.name: p.read_bytes() for p in rep.iterdir()}
    for log in sorted((ds / "runs").glob("*nominal*.mcap")):
        log.unlink()  # the next generation has 10 runs, not 12

    def stop(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise KeyboardInterrupt  # Ctrl-C

    monkeypatch.setattr(report_figures, "write_figures", stop)  # while the figures are drawn
    with pytest.raises(KeyboardInterrupt):
        write_report(ds, factors=FACTORS)
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in rep.iterdir()} == old  # the last report, whole

    moved: list[str] = []
    real = dataset_report.move_into_place

    def some_then_stop(src: Path, dst: Path) -> Path:
        if len(moved) == 3:
            raise KeyboardInterrupt  # Ctrl-C while the new files are renamed into place
        moved.append(dst.name)
        return real(src, dst)

    monkeypatch.setattr(dataset_report, "move_into_place", some_then_stop)
    with pytest.raises(KeyboardInterrupt):
        write_report(ds, factors=FACTORS)
    monkeypatch.undo()
    assert "index.html" not in moved and not (rep / "index.html").exists()
    assert sorted(p.name for p in rep.iterdir() if p.name.startswith(".")) == []
    again = write_report(ds, factors=FACTORS)
    assert json.loads((rep / "summary.json").read_text())["runs"] == 10 == again.summary["runs"]
    assert "<p>10 runs: " in again.index.read_text()


def test_runs_the_campaign_did_not_plan_are_left_out_loudly(dataset: Path, tmp_path: Path) -> None:
    import shutil

    ds = _copy(dataset, tmp_path)
    logs = sorted((ds / "runs").glob("*.mcap"))
    shutil.copyfile(logs[0], ds / "runs" / "00099-foreign.mcap")  # another campaign's run
    with pytest.warns(UserWarning, match=r"1 run log\(s\) in runs/ left out .*00099-foreign"):
        r = write_report(ds, factors=FACTORS)
    assert r.summary["runs"] == 12 and r.summary["left_out"] == ["00099-foreign.mcap"]
    assert r.summary["campaign"] == {"planned_runs": 12, "reported_runs": 12, "complete": True}
    assert "Left out: 1 run log(s)" in r.index.read_text()


def test_a_run_of_another_spec_under_a_planned_name_is_left_out(
    dataset: Path, tmp_path: Path
) -> None:
    ds = _copy(dataset, tmp_path)
    log = sorted((ds / "runs").glob("*.mcap"))[0]
    run = fdi.load_run(log)
    run.metadata["campaign"] = {**run.metadata["campaign"], "spec_hash": "another-campaign"}
    fdi.write_run(run, log)  # same name, another campaign's spec hash
    with pytest.warns(UserWarning, match="another campaign's"):
        r = write_report(ds, factors=FACTORS)
    assert r.summary["runs"] == 11 and r.summary["left_out"] == [log.name]
    assert r.summary["campaign"]["reported_runs"] == 11


def test_an_incomplete_campaign_says_so(dataset: Path, tmp_path: Path) -> None:
    ds = _copy(dataset, tmp_path)
    for log in sorted((ds / "runs").glob("*.mcap"))[4:]:
        log.unlink()  # as a campaign stopped after 4 of its 12 runs leaves it
    r = write_report(ds, factors=FACTORS)
    assert r.summary["runs"] == 4
    assert r.summary["campaign"] == {"planned_runs": 12, "reported_runs": 4, "complete": False}
    assert "Incomplete campaign: 4 of 12 planned runs" in r.index.read_text()


def test_a_report_on_a_full_disk_is_one_line_and_leaves_no_file(
    dataset: Path, tmp_path: Path, capsys
) -> None:
    from factories import tmpfs

    from fdi.cli import main

    with tmpfs(tmp_path / "disk", "48k") as disk:
        code = main(["dataset", "report", str(dataset), "--out", str(disk / "rep"), "--quiet"])
        err = capsys.readouterr().err.strip()
        left = sorted(p.name for p in disk.rglob("*"))
    assert code == 2 and err.count("\n") == 0, err
    assert re.fullmatch(
        rf"fdi: error: {disk}/rep/\w+\.(png|svg|csv|json|html): "
        "cannot write: no space left on the device",
        err,
    )
    assert left == ["rep"]  # the folder it was asked for, empty: no table, figure or index


def test_the_command_warns_in_one_line_and_says_the_campaign_is_incomplete(
    dataset: Path, tmp_path: Path
) -> None:
    import shutil
    import subprocess
    import sys

    ds = _copy(dataset, tmp_path)
    logs = sorted((ds / "runs").glob("*.mcap"))
    shutil.copyfile(logs[0], ds / "runs" / "00099-foreign.mcap")
    for log in logs[4:]:
        log.unlink()
    done = subprocess.run(
        [sys.executable, "-m", "fdi.cli", "dataset", "report", str(ds), "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        cwd=Path(fdi.__file__).parents[1],
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr == (
        f"fdi: warning: {ds}: 1 run log(s) in runs/ left out of the report, its campaign did "
        "not plan them: 00099-foreign.mcap\n"
    )
    assert done.stdout.splitlines()[1] == (
        "the campaign is incomplete: 4 of 12 planned runs have a log (run `fdi campaign run` "
        "again to resume it)"
    )
