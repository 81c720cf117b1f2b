"""Campaign specs, plans and the runner on a local process pool (real processes)."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import fdi
import fdi.analysis
import fdi.datasets
from fdi.campaign import load_campaign, make_plan, run_campaign
from fdi.campaign.progress import Progress
from fdi.cli import main
from fdi.errors import ConfigError
from fdi.faults import FaultType, fault_kind
from fdi.faults.sizing import fault_size
from fdi.faults.spec import fault_types

FDI = [sys.executable, "-m", "fdi.cli"]

SPEC = """
name = "tiny"
scenario = "arm2dof-ideal"
duration = 0.3
seed = 5

[diagnosis]
enabled = false

[faults]
types = ["actuator_bias", "sensor_bias", "payload"]
joints = [1, 2]
sizes = [0.02, 0.2]
sensor_sizes = [2.0, 20.0]
onset = [0.1, 0.2]
onsets = 2
duration = 0.1

[nominal]
runs = 2

[split]
test_fraction = 0.25
seed = 3
"""


def _spec(tmp_path: Path, text: str = SPEC, name: str = "tiny.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# -- spec and plan ---------------------------------------------------------------------------


def test_grid_plan_counts_ids_seeds_and_sizes(tmp_path):
    plan = make_plan(load_campaign(_spec(tmp_path)))
    # 2 nominal + (bias: 2 types x 2 joints x 2 sizes + payload: 1 x 2 sizes) x 2 onsets
    assert len(plan) == 2 + (2 * 2 * 2 + 2) * 2
    assert plan.counts() == {"healthy": 2, "actuator_bias": 8, "sensor_bias": 8, "payload": 4}
    assert plan.run_steps == len(plan) * 300 and plan.simulated_seconds == pytest.approx(0.3 * 22)
    ids = [r.run_id for r in plan]
    assert len(set(ids)) == len(ids) and ids[0] == "00000-nominal"
    assert ids[2] == "00002-actuator_bias-j1-2pct"
    assert [r.scenario.name for r in plan] == ids
    robot = fdi.Robot.load("arm2dof")
    first = plan.runs[2].scenario.faults[0]
    assert first.type == FaultType.ACTUATOR_BIAS and first.joint == 1
    assert first.size == pytest.approx(0.02 * 286.2)
    assert first.t == pytest.approx(0.1) and plan.runs[3].scenario.faults[0].t == pytest.approx(0.2)
    # a sensor bias in σ of the measurement noise: σ_q = √((2e-5)² + (2π / 2^17)² / 12)
    bias = [r for r in plan if r.facts["label"] == "sensor_bias"][0]
    sigma_q = ((2e-5) ** 2 + (2 * np.pi / 2**17) ** 2 / 12) ** 0.5
    assert bias.run_id.endswith("sensor_bias-j1-2sd")
    assert bias.scenario.faults[0].size == pytest.approx(2 * sigma_q, rel=1e-9)
    payload = [r for r in plan if r.facts["label"] == "payload"][0].scenario.faults[0]
    assert payload.size == pytest.approx(fault_size("payload", 0.02, robot))
    seeds = [r.scenario.seed for r in plan]
    assert len(set(seeds)) == len(seeds)  # every run its own noise draw
    again = make_plan(load_campaign(_spec(tmp_path)))
    assert [r.facts for r in again] == [r.facts for r in plan]
    assert again.spec_hash == plan.spec_hash
    splits = [r.facts["split"] for r in plan]
    assert set(splits) == {"train", "test"}
    assert len(plan.limited(5)) == 5 and plan.limited(None) is plan


def test_random_plan_is_seeded_and_counts(tmp_path):
    text = (
        SPEC.replace("onsets = 2\n", "") + '\n[sampling]\nmode = "random"\ncount = 12\nseed = 9\n'
    )
    a = make_plan(load_campaign(_spec(tmp_path, text)))
    b = make_plan(load_campaign(_spec(tmp_path, text.replace("seed = 9", "seed = 10"))))
    assert len(a) == 2 + 12
    onsets = [r.scenario.faults[0].t for r in a if r.scenario.faults]
    assert all(0.1 <= t <= 0.2 for t in onsets)
    assert [r.run_id for r in a] != [r.run_id for r in b] or onsets != [
        r.scenario.faults[0].t for r in b if r.scenario.faults
    ]
    assert [r.facts for r in make_plan(load_campaign(_spec(tmp_path, text)))] == [
        r.facts for r in a
    ]


@pytest.mark.parametrize(
    "change, key, words",
    [
        (("seed = 5", "seed = 5\nsed = 1"), "sed", "valid keys"),
        (("duration = 0.1\n", "duration = 0.1\nsizez = [1]\n"), "faults.sizez", "valid keys"),
        (("seed = 5", 'seed = "five"'), "seed", "expected an integer"),
        (("sizes = [0.02, 0.2]", "sizes = []"), "faults.sizes", "empty"),
        (
            ('types = ["actuator_bias", "sensor_bias", "payload"]', "types = []"),
            "faults.types",
            "empty",
        ),
        (('"payload"]', '"payload", "shock"]'), "faults.types[3]", "unknown fault type"),
        (("sizes = [0.02, 0.2]", "sizes = [0.02, 1.5]"), "faults.sizes[1]", "(0, 1]"),
        (("joints = [1, 2]", "joints = [1, 3]"), "faults.joints[1]", "does not exist"),
        (("[split]", "[split]\nby = 1"), "split.by", "valid keys"),
        (
            ("[nominal]", "[faults.options.sensor_bias]\nsize = 2\n[nominal]"),
            "faults.options.sensor_bias.size",
            "come from the grid",
        ),
        (
            ("seed = 5", 'seed = 5\ncontrollers = ["pid", "mpc"]'),
            "controllers[1]",
            "unknown controller",
        ),
        (
            ("[diagnosis]\nenabled = false", "[trajectory]\nomegaa = 1.0"),
            "trajectory.omegaa",
            "unknown key",
        ),
    ],
)
def test_bad_specs_name_their_key(tmp_path, change, key, words):
    path = _spec(tmp_path, SPEC.replace(*change))
    with pytest.raises(ConfigError) as info:
        make_plan(load_campaign(path))
    assert info.value.key == key
    assert str(path) in str(info.value) and words in str(info.value)


def test_a_campaign_without_runs_is_an_error(tmp_path):
    text = SPEC[: SPEC.index("[faults]")] + "[nominal]\nruns = 0\n"
    with pytest.raises(ConfigError, match="holds no run") as info:
        load_campaign(_spec(tmp_path, text))
    assert info.value.key == "faults"


def test_shipped_campaigns_plan():
    from fdi.campaign import available_campaigns

    names = available_campaigns()
    assert {"paper", "arm2dof-faults", "ur5-faults", "small"} <= set(names)
    # the UR5, Panda and sigma-sized campaigns solve references or calibrate when planned
    # cold (tens of seconds each): the slow plan-estimate tests plan and count them
    slow = {"arm2dof-mdf", "arm2dof-operation", "panda-faults", "ur5-faults", "ur5-operation"}
    plans = {name: make_plan(load_campaign(name)) for name in names if name not in slow}
    assert all(len(plan) > 0 for plan in plans.values())
    labels = {r.facts["label"] for r in plans["arm2dof-faults"]}
    assert labels == {"healthy", *(t for t in fault_types())}


# -- running ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A campaign of 22 runs of 0.3 s on two worker processes, batches of 4."""
    tmp = tmp_path_factory.mktemp("campaign")
    spec = _spec(tmp)
    out = tmp / "ds"
    result = run_campaign(spec, out, workers=2, batch_size=4, progress=False)
    return spec, out, result


def test_campaign_writes_every_run_and_a_manifest(small):
    spec, out, result = small
    plan = make_plan(load_campaign(spec))
    assert (result.ok, result.failed, result.skipped) == (len(plan), 0, 0)
    assert result.exit_code == 0 and result.run_steps == plan.run_steps
    files = sorted(p.name for p in (out / "runs").iterdir())
    assert files == sorted(f"{r.run_id}.mcap" for r in plan)
    m = fdi.datasets.open(out).manifest
    assert list(m["run_id"]) == [r.run_id for r in plan]
    assert list(m["split"]) == [r.facts["split"] for r in plan]
    assert (m["status"] == "ok").all() and (m["spec_hash"] == plan.spec_hash).all()
    for row in m.itertuples():
        assert row.message_count == fdi.inspect_log(out / row.file)["messages"]
    bias = m[m["fault_type"] == "actuator_bias"].iloc[0]
    assert (
        bias["fault_class"] == "actuator"
        and bias["fault_code"] == fault_kind(FaultType.ACTUATOR_BIAS).code
    )
    assert bias["fault_size_fraction"] == pytest.approx(0.02)
    assert bias["fault_size"] == pytest.approx(0.02 * 286.2)
    sensor = m[m["fault_type"] == "sensor_bias"].iloc[0]
    assert pd.isna(sensor["fault_size_fraction"])  # sized in σ of the measurement noise
    sigma_q = ((2e-5) ** 2 + (2 * np.pi / 2**17) ** 2 / 12) ** 0.5
    assert sensor["fault_size"] == pytest.approx(2 * sigma_q, rel=1e-9)
    assert m["size_bytes"].sum() == sum(p.stat().st_size for p in (out / "runs").iterdir())
    assert (m["n_steps"] == 300).all() and (m["duration_s"] == 0.3).all()
    assert (m["end_time"] >= m["start_time"]).all()
    assert m["package_version"].eq(fdi.__version__).all()
    assert "metric_rmse_m" in m.columns and m["metric_rmse_m"].notna().all()
    card = (out / "README.md").read_text()
    assert "Dataset tiny" in card and "| sensor |" in card and "fdi.datasets.open" in card
    info = json.loads((out / "campaign.json").read_text())
    assert info["spec_hash"] == plan.spec_hash
    assert "label" in result.summary() and "healthy" in result.summary()


def test_the_stages_times_add_up_within_the_wall_time(small):
    _, _, result = small
    stages = (result.fit_s, result.runs_s, result.manifest_s)
    assert all(s >= 0.0 for s in stages) and result.runs_s > 0.0 and result.manifest_s > 0.0
    assert sum(stages) <= result.wall_s
    # the batches' CPU, as the two workers measured it, within their share of the batches' time
    assert 0.0 < result.worker_cpu_s <= 2 * result.runs_s


def test_rerun_skips_complete_runs_and_redoes_partial_ones(small, tmp_path):
    spec, out, _ = small
    copy = tmp_path / "ds"
    import shutil

    shutil.copytree(out, copy)
    victim = sorted((copy / "runs").glob("*.mcap"))[3]
    before = fdi.load_run(victim)
    victim.rename(victim.with_name(victim.name + ".partial"))  # as a killed writer leaves it
    again = run_campaign(spec, copy, workers=1, progress=False)
    assert (again.ok, again.skipped) == (1, again.planned - 1)
    assert not list((copy / "runs").glob("*.partial"))
    after = fdi.load_run(victim)
    assert np.array_equal(after.tau_cmd, before.tau_cmd) and np.array_equal(after.q, before.q)
    third = run_campaign(spec, copy, workers=1, progress=False)
    assert third.ok == 0 and third.skipped == third.planned


def test_a_run_that_raises_is_recorded_and_the_others_complete(tmp_path):
    spec = _spec(tmp_path)
    plan = make_plan(load_campaign(spec))
    out = tmp_path / "ds"
    bad = plan.runs[5].run_id
    (out / "runs" / f"{bad}.mcap.partial").mkdir(parents=True)  # its log cannot be written
    result = run_campaign(spec, out, workers=2, batch_size=8, progress=False)
    assert (result.failed, result.ok) == (1, len(plan) - 1) and result.exit_code == 1
    m = fdi.datasets.open(out).manifest.set_index("run_id")
    assert m.loc[bad, "status"] == "failed" and pd.isna(m.loc[bad, "file"])
    assert "cannot create" in m.loc[bad, "error"]
    assert (m.drop(index=bad)["status"] == "ok").all()
    record = json.loads((out / "runs" / f"{bad}.failed.json").read_text())
    assert record["facts"]["run_id"] == bad and "OutputError" in record["error"]
    rebuilt = fdi.datasets.index_dataset(out).set_index("run_id")
    assert rebuilt.loc[bad, "error"] == m.loc[bad, "error"]
    (out / "runs" / f"{bad}.mcap.partial").rmdir()
    fixed = run_campaign(spec, out, workers=1, progress=False)  # failed runs are retried
    assert (fixed.ok, fixed.failed) == (1, 0)
    assert not (out / "runs" / f"{bad}.failed.json").exists()
    assert fdi.datasets.open(out).manifest["status"].eq("ok").all()


def test_a_folder_of_another_campaign_is_refused(small, tmp_path):
    _, out, _ = small
    other = _spec(tmp_path, SPEC.replace("seed = 5", "seed = 6"), "other.toml")
    with pytest.raises(ConfigError, match="give another --out") as info:
        run_campaign(other, out, workers=1, progress=False)
    assert info.value.key == "out"


def test_limit_samples_every_label_in_proportion(tmp_path):
    plan = make_plan(load_campaign(_spec(tmp_path)))
    labels = [r.facts["label"] for r in plan.runs]
    assert len(plan) == 22  # 2 healthy, 8 actuator_bias, 8 sensor_bias, 4 payload
    few = plan.limited(4)  # one per label
    assert sorted(r.facts["label"] for r in few.runs) == sorted(set(labels))
    # 11 of 22 runs: half of each label
    half = plan.limited(11)
    count = {lb: sum(r.facts["label"] == lb for r in half.runs) for lb in set(labels)}
    assert count == {"healthy": 1, "actuator_bias": 4, "sensor_bias": 4, "payload": 2}
    # 6: 6 n / 22 = 0.55, 2.18, 2.18, 1.09: 0 + 2 + 2 + 1, one left for the largest
    # remainder (healthy's 0.55)
    six = plan.limited(6)
    count = {lb: sum(r.facts["label"] == lb for r in six.runs) for lb in set(labels)}
    assert count == {"healthy": 1, "actuator_bias": 2, "sensor_bias": 2, "payload": 1}
    # deterministic, in plan order, ids kept, spread over the label's runs
    assert half == plan.limited(11)
    idx = [r.index for r in half.runs]
    assert idx == sorted(idx) and all(
        plan.runs[i].run_id == r.run_id for i, r in zip(idx, half.runs, strict=True)
    )
    bias = [r for r in half.runs if r.facts["label"] == "actuator_bias"]
    assert {r.facts["fault"]["joint"] for r in bias} == {"shoulder", "elbow"}
    assert plan.limited(22) is plan and plan.limited(None) is plan
    with pytest.raises(ConfigError, match="--limit"):
        plan.limited(0)
    # the shipped campaign: every fault type and the fault-free runs in a sample of 20
    full = make_plan(load_campaign("arm2dof-faults"))
    kept = {r.facts["label"] for r in full.limited(20).runs}
    assert kept == {r.facts["label"] for r in full.runs} and "healthy" in kept
    assert kept >= {t for t in fault_types()}


def test_limit_runs_a_sample_of_the_plan(tmp_path):
    spec = _spec(tmp_path)
    result = run_campaign(spec, tmp_path / "ds", workers=1, limit=4, progress=False)
    m = fdi.datasets.open(tmp_path / "ds").manifest
    assert result.planned == 4
    assert sorted(m["label"]) == ["actuator_bias", "healthy", "payload", "sensor_bias"]


def test_progress_prints_plain_lines_off_a_terminal():
    import io

    stream = io.StringIO()
    p = Progress(4, stream=stream, min_interval=0.0)
    p.update(ok=2)
    p.update(failed=1, diverged=1)
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("campaign: 2/4 runs, 0 failed")
    assert (
        lines[-1].startswith("campaign: 4/4 runs, 1 failed, 1 diverged") and "ETA 0s" in lines[-1]
    )
    tty = io.StringIO()
    bar = Progress(4, stream=tty, tty=True)
    bar.update(ok=1)
    assert tty.getvalue().startswith("\r[######" + "." * 18 + "] 1/4 runs")


# -- command line ------------------------------------------------------------------------------


def test_cli_plan_prints_counts_and_an_estimate(tmp_path, capsys):
    spec = _spec(tmp_path)
    assert main(["campaign", "plan", str(spec), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["runs"] == 22 and out["run_steps"] == 22 * 300
    assert out["simulated_s"] == pytest.approx(6.6)
    assert out["estimate"]["seconds"] > 0 and out["estimate"]["run_steps_per_s_per_worker"] > 0
    assert main(["campaign", "plan", str(spec)]) == 0
    text = capsys.readouterr().out
    assert "runs: 22" in text and "per label: actuator_bias 8, healthy 2" in text


def test_cli_run_index_and_errors(tmp_path):
    spec = _spec(tmp_path)
    out = tmp_path / "ds"
    run = subprocess.run(
        [*FDI, "campaign", "run", str(spec), "--out", str(out), "--limit", "6", "--workers", "2"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert "healthy" in run.stdout and "6 runs made (6 ok" in run.stdout
    assert "campaign: 6/6 runs, 0 failed" in run.stderr  # plain progress lines: not a terminal
    before = pd.read_parquet(out / "manifest.parquet")
    (out / "manifest.parquet").unlink()
    idx = subprocess.run([*FDI, "dataset", "index", str(out)], capture_output=True, text=True)
    assert idx.returncode == 0 and "6 runs (6 ok)" in idx.stdout
    pd.testing.assert_frame_equal(pd.read_parquet(out / "manifest.parquet"), before)
    bad = _spec(tmp_path, SPEC.replace("seed = 5", "seed = 5\nsed = 1"), "bad.toml")
    err = subprocess.run(
        [*FDI, "campaign", "run", str(bad), "--out", str(tmp_path / "x")],
        capture_output=True,
        text=True,
    )
    assert err.returncode == 2 and f"fdi: error: {bad}: sed: unknown key 'sed'" in err.stderr
    assert not (tmp_path / "x").exists()  # nothing started


def test_diagnosed_campaign_fits_once_and_every_run_runs_on_the_fit(tmp_path):
    text = """
name = "diag"
scenario = "arm2dof-ideal"
duration = 1.0
seed = 4

[faults]
types = ["actuator_bias", "sensor_bias"]
joints = [2]
sizes = [0.2]
sensor_sizes = [100.0]
onset = [0.5, 0.5]

[nominal]
runs = 1

[diagnosis]
calibration_runs = 1
"""
    out = tmp_path / "ds"
    result = run_campaign(_spec(tmp_path, text), out, workers=2, progress=False)
    assert result.ok == 3
    (saved,) = (out / "fits").glob("*.json")  # one fit, for the one controller
    fitted = fdi.load_fitted(saved)
    assert fitted.calibration is not None and saved.stem == fitted.fingerprint
    ds = fdi.datasets.open(out)
    for run in ds:
        assert run.metadata["scenario"]["diagnosis"]["calibration"] == ""  # left to the fit
        assert run.metadata["fit"]["fingerprint"] == fitted.fingerprint
        assert run.metadata["diagnosis"]["calibration"] == fitted.calibration.fingerprint
        assert run.residual is not None and run.labels is not None
    m = ds.manifest.set_index("label")
    assert m.loc["actuator_bias", "metric_diagnosis_detected"] == 1.0
    assert m.loc["sensor_bias", "metric_diagnosis_detected"] == 1.0
    assert "detected" in result.summary() and "sensor_bias" in result.diagnosis
    assert "in time" in result.summary()
    # 20 % of the elbow's effort within 200 ms: in time as well as detected at all
    assert result.diagnosis["actuator_bias"].in_time == 1.0
    assert result.diagnosis["actuator_bias"].detected == 1.0
    # what the runs store pools as it is: per-run metrics read back from the logs
    rows = fdi.analysis.aggregate([r.metrics for r in ds], by=("detector", "fault_class"))
    by = {r["fault_class"]: r for r in rows}
    assert by["actuator"]["n_faults"] == 1 and by["actuator"]["n_detected"] == 1
    assert by["sensor"]["detection_rate"] == 1.0
    free = m.loc["healthy"]
    assert by[None]["n_fault_free_runs"] == 1
    assert abs(by[None]["fault_free_hours"] - free["duration_s"] / 3600.0) < 1e-12
    assert by[None]["false_alarms"] == free["metric_false_alarms_count"]
    residual = ds.series("residual")
    for run_id in ds.run_ids:
        assert np.array_equal(residual[run_id], ds.load(run_id).residual)


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["run", "--workers", "0"], "--workers"),
        (["run", "--limit", "0"], "--limit"),
        (["run", "--batch-size", "0"], "--batch-size"),
        (["run", "--batch-steps", "-5"], "--batch-steps"),
        (["plan", "--workers", "-1"], "--workers"),
        (["plan", "--limit", "0"], "--limit"),
    ],
)
def test_an_invalid_option_is_refused_before_any_folder_is_made(tmp_path, capsys, args, option):
    out = tmp_path / "ds"
    command, *rest = args
    argv = ["campaign", command, str(_spec(tmp_path)), *rest]
    if command == "run":
        argv += ["--out", str(out)]
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"fdi: error: command line: {option}: must be a whole number >= 1")
    assert not out.exists()


def test_run_campaign_refuses_bad_counts_before_making_the_folder(tmp_path):
    out = tmp_path / "ds"
    for key in ("workers", "limit", "batch_size", "batch_steps"):
        with pytest.raises(ConfigError, match=rf"^{key}: must be a whole number >= 1"):
            run_campaign(_spec(tmp_path), out, progress=False, **{key: 0})
    assert not out.exists()


def test_default_batches_share_the_runs_evenly_within_the_caps():
    from fdi.campaign.estimate import MAX_BATCH_ROWS, MAX_BATCH_STEPS, batch_rows
    from fdi.campaign.runner import _tasks

    # 122 runs of 10 s at 1 kHz on two workers: two batches of 61 (1.22 M run-steps in
    # all, within the memory cap), none idle at the end
    spec = load_campaign("arm2dof-faults")
    plan = make_plan(dataclasses.replace(spec, duration=10.0)).limited(122)
    tasks = _tasks(plan, list(plan.runs), Path("unused"), None, slots=2)
    assert [len(t.items) for t in tasks] == [61, 61]
    # an explicit width or work cap still decides: 300,000 run-steps are 30 rows of
    # 10,000 steps, so 5 batches, rounded up to 6 for two workers, of ceil(122 / 6) = 21
    assert {len(t.items) for t in _tasks(plan, list(plan.runs), Path("u"), 61, slots=2)} == {61}
    narrow = _tasks(plan, list(plan.runs), Path("u"), None, slots=2, batch_steps=300_000)
    assert [len(t.items) for t in narrow] == [21] * 5 + [17]
    # the caps: 512 rows, 5.12 M run-steps (1,100 runs of 10 s: 4 batches of 275)
    assert (MAX_BATCH_ROWS, MAX_BATCH_STEPS) == (512, 5_120_000)
    assert batch_rows(1100, 10_000, 2) == 275
    assert batch_rows(5000, 100, 1) == 500  # 10 batches of 500 rows (cap 512)
    assert batch_rows(200, 5_000, 2) == 100
    assert batch_rows(3, 10_000, 8) == 1  # fewer runs than workers: one each
