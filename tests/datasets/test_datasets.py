"""Dataset manifest, index rebuild and loader on a real small campaign."""

import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import fdi
import fdi.datasets
from fdi.campaign import run_campaign
from fdi.errors import ConfigError, LogFormatError
from fdi.faults.sizing import fault_size, tool_distance
from fdi.records import SERIES

SPEC = """
name = "ds"
scenario = "arm2dof-nominal"
duration = 0.3
seed = 2
controllers = ["fuzzy_pid", "pid"]

[diagnosis]
enabled = false

[faults]
types = ["actuator_bias", "sensor_gain", "payload"]
joints = [2]
sizes = [0.05, 0.2]
onset = [0.1, 0.1]
duration = 0.1

[nominal]
runs = 2

[split]
test_fraction = 0.5
seed = 4
"""


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ds")
    (tmp / "ds.toml").write_text(SPEC)
    out = tmp / "out"
    result = run_campaign(tmp / "ds.toml", out, workers=2, batch_size=4, progress=False)
    assert result.ok == 2 * (2 + 3 * 2)
    return out


def test_loader_returns_what_load_run_returns(dataset):
    ds = fdi.datasets.open(dataset)
    assert len(ds) == 16 and ds.run_ids == sorted(ds.run_ids)
    runs = list(ds)
    assert len(runs) == 16
    for run_id, run in zip(ds.run_ids, runs, strict=True):
        ref = fdi.load_run(dataset / "runs" / f"{run_id}.mcap")
        assert run.name == ref.name == run_id
        for name in ("t", *SERIES):
            assert np.array_equal(getattr(run, name), getattr(ref, name))
        assert run.metadata == ref.metadata and run.metrics == ref.metrics
        assert run.events == ref.events
        assert run.metadata["campaign"]["run_id"] == run_id
    for name in ("tau_cmd", "q_meas", "gains", "t", "ee_pos"):
        bulk = ds.series(name)
        assert list(bulk) == ds.run_ids
        for run_id, run in zip(ds.run_ids, runs, strict=True):
            assert np.array_equal(bulk[run_id], getattr(run, name)), (run_id, name)


def test_filter_by_manifest_columns(dataset):
    ds = fdi.datasets.open(dataset)
    pid = ds.filter(controller="pid")
    assert len(pid) == 8 and set(pid.manifest["controller"]) == {"pid"}
    big = ds.filter(lambda m: m["fault_size_fraction"] > 0.1, label=["actuator_bias", "payload"])
    assert len(big) == 4
    assert set(big.manifest["fault_size_fraction"]) == {0.2}
    assert len(fdi.datasets.open(dataset, split="test")) == (ds.manifest["split"] == "test").sum()
    assert set(ds.counts("label").index) == {"healthy", "actuator_bias", "sensor_gain", "payload"}
    run = big.load(big.run_ids[0])
    assert run.metadata["campaign"]["fault"]["size_fraction"] == 0.2
    with pytest.raises(ConfigError, match="no manifest column 'colour'; columns: run_id"):
        ds.filter(colour="red")
    with pytest.raises(ConfigError, match="unknown series 'torque'; valid: .*tau_cmd"):
        ds.series("torque")
    with pytest.raises(LogFormatError, match="no run 'nope'"):
        ds.load("nope")


def test_deleted_or_stale_manifest_is_rebuilt_identical(dataset):
    before = pd.read_parquet(dataset / "manifest.parquet")
    (dataset / "manifest.parquet").unlink()
    with pytest.raises(LogFormatError, match="no manifest; rebuild it with `fdi dataset index`"):
        fdi.datasets.open(dataset)
    rebuilt = fdi.datasets.index_dataset(dataset)
    pd.testing.assert_frame_equal(rebuilt, before)
    pd.testing.assert_frame_equal(pd.read_parquet(dataset / "manifest.parquet"), before)
    stale = before.iloc[:3]
    fdi.datasets.write_manifest(stale, dataset / "manifest.parquet")
    pd.testing.assert_frame_equal(fdi.datasets.index_dataset(dataset), before)


def test_manifest_columns_and_types(dataset):
    m = fdi.datasets.open(dataset).manifest
    assert list(m.columns[: len(fdi.datasets.COLUMNS)]) == list(fdi.datasets.COLUMNS)
    assert str(m["start_time"].dtype) == "datetime64[ns, UTC]"
    assert m["index"].tolist() == list(range(16))
    bias = m[m["label"] == "actuator_bias"]
    assert (
        bias["fault_size"].round(9) == [round(0.05 * 90.59, 9), round(0.2 * 90.59, 9)] * 2
    ).all()
    assert bias["fault_spec"].iloc[0] == "actuator_bias:joint=2,t=0.1,duration=0.1,size=4.5295"
    healthy = m[m["label"] == "healthy"]
    assert healthy["fault_type"].isna().all() and (healthy["kind"] == "nominal").all()
    # joints by URDF name: joint 2 is the elbow; a payload's facts name its sizing joint, 1
    assert str(m["fault_joint"].dtype) == "string" and healthy["fault_joint"].isna().all()
    faulty = m[m["kind"] == "fault"].drop_duplicates("label").set_index("label")["fault_joint"]
    assert faulty.to_dict() == {
        "actuator_bias": "elbow", "sensor_gain": "elbow", "payload": "shoulder",
    }  # fmt: skip
    run = fdi.datasets.open(dataset).load(m["run_id"].iloc[0])
    for j, name in enumerate(("shoulder", "elbow")):
        col = m[f"metric_joint_rmse_rad_{name}"]
        assert col.iloc[0] == run.metrics["joint_rmse_rad"][j]
    assert not [c for c in m.columns if c.endswith("_1") or c.endswith("_2")]
    # per-joint columns in joint order (shoulder first), not alphabetical
    cols = list(m.columns)
    for key in ("metric_joint_rmse_rad", "metric_tau_cmd_rms_nm"):
        assert cols.index(f"{key}_shoulder") + 1 == cols.index(f"{key}_elbow"), key


# -- fault sizing: closed forms on arm2dof --------------------------------------------------------

TAU = (286.2, 90.59)  # effort limits in urdf/arm2dof.urdf, N m
V = 0.5235988  # velocity limits (30 deg/s), rad/s
G = 9.81


def test_tool_distances_on_the_stretched_arm(arm2dof):
    assert tool_distance(arm2dof, 0) == pytest.approx(0.8)  # l1 + l2
    assert tool_distance(arm2dof, 1) == pytest.approx(0.3)  # l2


@pytest.mark.parametrize("joint", [1, 2])
@pytest.mark.parametrize("f", [0.02, 0.05, 0.2])
def test_sizes_follow_their_rules(arm2dof, joint, f):
    tau = float(arm2dof.effort_max[joint - 1])
    span = float(arm2dof.q_max[joint - 1] - arm2dof.q_min[joint - 1])
    assert tau == pytest.approx(TAU[joint - 1])
    for t in ("actuator_bias", "external_impulse", "external_step", "external_sine"):
        assert fault_size(t, f, arm2dof, joint) == pytest.approx(f * tau)
    assert fault_size("loss_of_effectiveness", f, arm2dof, joint) == f
    assert fault_size("sensor_gain", f, arm2dof, joint) == f
    assert fault_size("actuator_saturation", f, arm2dof, joint) == pytest.approx((1 - f) * tau)
    for t in ("sensor_bias", "sensor_noise", "sensor_drift"):
        assert fault_size(t, f, arm2dof, joint) == pytest.approx(f * span)
    assert fault_size("friction", f, arm2dof, joint) == pytest.approx(f * tau / V)
    d = (0.8, 0.3)[joint - 1]
    assert fault_size("collision", f, arm2dof, joint) == pytest.approx(f * tau / d)
    # payload: weight at full reach (0.8 m) gives f x the shoulder's effort limit
    m = fault_size("payload", f, arm2dof)
    assert m * G * 0.8 == pytest.approx(f * 286.2, rel=1e-6)
    for t in ("actuator_stuck", "sensor_freeze", "sensor_dropout"):
        assert fault_size(t, f, arm2dof, joint) is None


def test_elbow_range_and_unlimited_joints(arm2dof):
    assert fault_size("sensor_bias", 0.1, arm2dof, 2) == pytest.approx(0.1 * math.radians(180))
    ur5 = fdi.Robot.load("ur5")
    span = float(ur5.q_max[0] - ur5.q_min[0])
    assert fault_size("sensor_bias", 0.1, ur5, 1) == pytest.approx(0.1 * span)


@pytest.mark.parametrize(
    "args, match",
    [
        (("shock", 0.1, 1), "unknown fault type 'shock'"),
        (("actuator_bias", 0.0, 1), r"relative size must be in \(0, 1\]"),
        (("actuator_bias", 1.5, 1), r"relative size must be in \(0, 1\]"),
        (("actuator_bias", 0.1, 3), "joint 3 does not exist on 'arm2dof'; valid: 1..2"),
        (("actuator_bias", 0.1, "wrist"), "joint 'wrist' does not exist"),
        (("actuator_saturation", 1.0, 1), "below 1"),
    ],
)
def test_sizing_errors(arm2dof, args, match):
    t, f, j = args
    with pytest.raises(ConfigError, match=match):
        fault_size(t, f, arm2dof, j)


def test_open_by_name_from_anywhere_with_the_datasets_variable(dataset, tmp_path, monkeypatch):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    monkeypatch.delenv("FDI_DATASETS", raising=False)
    with pytest.raises(LogFormatError, match=r"no dataset folder 'out'.*FDI_DATASETS \(unset"):
        fdi.datasets.open("out")
    # the card's snippet, fdi.datasets.open("<name>"), with the parent on the variable
    monkeypatch.setenv("FDI_DATASETS", os.pathsep.join([str(tmp_path), str(dataset.parent)]))
    ds = fdi.datasets.open(dataset.name)
    assert ds.root == dataset.parent / dataset.name
    assert len(ds) == len(fdi.datasets.open(dataset))
    # a folder relative to the working directory comes first
    monkeypatch.chdir(dataset.parent)
    assert fdi.datasets.open("out").root == Path("out")
    assert 'fdi.datasets.open("out")' in (dataset / "README.md").read_text()
