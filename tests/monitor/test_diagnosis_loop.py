"""The diagnosis inside the loop: bad faults, divergence, calibration reuse, logs."""

import dataclasses
import json
import re
import subprocess
import sys

import numpy as np
import pytest

import fdi
from fdi.detect import CalibrationSet
from fdi.errors import ConfigError, FdiError
from fdi.faults import FaultType, fault_kind, parse_fault
from fdi.faults.spec import fault_types
from fdi.sim.fit import calibrate_scenario

BASE = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=1.0)
# 1 s runs, faults from 0.5 s: the plain residual (the shipped adaptation's detectors
# watch from 1 s on)
BASE = BASE.replace(diagnosis=BASE.diagnosis.plain())


def _with(*faults: str, **changes):
    return BASE.replace(faults=tuple(parse_fault(f) for f in faults), **changes)


@pytest.mark.parametrize(
    ("table", "key", "words"),
    [
        ({"type": "nosuch", "t": 0.5}, "faults[0].type", ["actuator_bias", "friction"]),
        ({"type": "actuator_bias", "t": 0.5, "joint": 3, "size": 1.0}, "faults[0].joint", ["2"]),
        (
            {"type": "actuator_bias", "t": 0.5, "joint": "wrist", "size": 1.0},
            "faults[0].joint",
            ["shoulder"],
        ),
        ({"type": "actuator_bias", "t": 1.5, "joint": 1, "size": 1.0}, "faults[0].t", ["[0, 1"]),
        (
            {"type": "actuator_bias", "t": 0.5, "joint": 1, "size": 1.0, "duration": -0.1},
            "faults[0].duration",
            ["> 0"],
        ),
        (
            {"type": "loss_of_effectiveness", "t": 0.5, "joint": 1, "size": 1.5},
            "faults[0].size",
            ["(0, 1]"],
        ),
        ({"type": "payload", "t": 0.5, "size": -2.0}, "faults[0].size", ["> 0"]),
        ({"type": "sensor_noise", "t": 0.5, "joint": 1, "size": -0.1}, "faults[0].size", ["> 0"]),
    ],
)
def test_bad_fault_names_its_key_before_any_run(tmp_path, table, key, words):
    data = BASE.to_dict()
    data.pop("faults")
    data["fault"] = [table]
    with pytest.raises(FdiError) as err:
        fdi.simulate(fdi.Scenario.from_dict(data, source="s.toml"), log_dir=tmp_path / "out")
    text = str(err.value)
    assert key in text, text
    for w in words:
        assert w in text, text
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())


def test_cli_unknown_fault_type_lists_the_valid_ones(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "fdi.cli", "run", "arm2dof-nominal", "--out", str(tmp_path)]
        + ["--fault", "actuator_bais:joint=1,t=1,size=5"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert line.startswith("fdi: error:") and "\n" not in line
    assert "--fault[0]" in line and "actuator_bias" in line and "sensor_dropout" in line
    assert not list(tmp_path.iterdir())


def test_diagnosis_needs_velocity_noise():
    quiet = BASE.replace(
        sensors=dataclasses.replace(BASE.sensors, velocity_noise_std=0.0),
        diagnosis=dataclasses.replace(BASE.diagnosis, enabled=True),
    )
    with pytest.raises(ConfigError, match=r"diagnosis\.enabled.*velocity_noise_std"):
        fdi.simulate(quiet)
    # unset, it simply does not run
    run = fdi.simulate(quiet.replace(diagnosis=BASE.diagnosis))
    assert run.residual is None and "diagnosis" not in run.metrics


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    out = tmp_path_factory.mktemp("logs")
    healthy = _with("actuator_bias:joint=2,t=0.5,size=5", name="bias")
    wild = _with("external_step:joint=2,t=0.4,size=1e7", name="wild")
    runs = fdi.simulate([healthy, wild], log_dir=out)
    return {r.name: r for r in runs}


def test_a_diverging_fault_ends_its_run_marked_and_kept(batch):
    wild, bias = batch["wild"], batch["bias"]
    assert wild.status == "diverged" and bias.status == "ok"
    assert bias.n_steps == 1000
    t_div = wild.metadata["diverged_at_s"]
    assert 0.4 <= t_div < 0.6 and wild.n_steps == round(t_div / 1e-3) + 1
    assert wild.events[-1].kind == "diverged" or any(e.kind == "diverged" for e in wild.events)
    back = fdi.load_run(wild.path)
    assert back.status == "diverged" and back.n_steps == wild.n_steps
    np.testing.assert_array_equal(back.q, wild.q)
    assert np.all(np.isfinite(back.q))


def test_diagnosis_series_and_metrics_round_trip_through_the_log(batch):
    run = batch["bias"]
    back = fdi.load_run(run.path)
    for name in ("residual", "d_hat", "d_std", "nis"):
        np.testing.assert_array_equal(getattr(back, name), getattr(run, name))
    np.testing.assert_array_equal(back.labels, run.labels.astype(np.float64))
    code = fault_kind(FaultType.ACTUATOR_BIAS).code
    assert np.all(run.labels[500:, 1] == code) and not run.labels[:500].any()
    assert not run.labels[:, 0].any()
    assert back.metrics == json.loads(json.dumps(run.metrics))
    entry = run.metrics["diagnosis"][0]
    assert entry["type"] == "actuator_bias" and entry["joint"] == "elbow" and entry["detected"]
    assert 0.0 <= entry["delay"] <= 0.02
    assert entry["isolated_joint"] == "elbow" and entry["joint_correct"]
    # the momentum residual settles on the 5 N m bias (r -> tau_ext, K = 100 1/s)
    assert run.residual[900:, 1].mean() == pytest.approx(5.0, abs=0.1)
    kinds = [e.kind for e in run.events]
    assert "fault_onset" in kinds and "detection" in kinds and "isolation" in kinds
    assert run.metadata["faults"] == ["actuator_bias:joint=2,t=0.5,size=5.0"]
    assert run.metrics["false_alarms"]["count"] == 0


def test_a_saved_calibration_is_reused_and_checked(tmp_path):
    cal = calibrate_scenario(BASE, runs=2)
    path = cal.save(tmp_path / "cal.toml")
    back = CalibrationSet.load(path)
    assert back == cal
    scenario = _with("actuator_bias:joint=1,t=0.5,size=10")
    fitted = fdi.simulate(
        scenario.replace(diagnosis=dataclasses.replace(scenario.diagnosis, calibration_runs=2))
    )
    reused = fdi.simulate(
        scenario.replace(diagnosis=dataclasses.replace(scenario.diagnosis, calibration=str(path)))
    )
    assert reused.metadata["diagnosis"]["detectors"] == fitted.metadata["diagnosis"]["detectors"]
    assert [e for e in reused.events] == [e for e in fitted.events]
    # a set fitted for another robot is refused, naming the key
    other = dataclasses.replace(back, nv=6, robot="ur5")
    other.save(tmp_path / "ur5.toml")
    bad = scenario.replace(
        diagnosis=dataclasses.replace(scenario.diagnosis, calibration=str(tmp_path / "ur5.toml"))
    )
    with pytest.raises(ConfigError, match=r"diagnosis\.calibration.*ur5.*6 joints"):
        fdi.simulate(bad)
    missing = scenario.replace(
        diagnosis=dataclasses.replace(scenario.diagnosis, calibration=str(tmp_path / "no.toml"))
    )
    with pytest.raises(ConfigError, match=r"diagnosis\.calibration.*not found"):
        fdi.simulate(missing)


def test_a_saved_calibration_is_refused_on_another_sensor_model(tmp_path):
    cal = calibrate_scenario(BASE, runs=2)
    assert cal.sensors == {
        "position_noise_std": BASE.sensors.position_noise_std,
        "velocity_noise_std": BASE.sensors.velocity_noise_std,
        "encoder_counts_per_rev": float(BASE.sensors.encoder_counts_per_rev),
    }
    path = cal.save(tmp_path / "cal.toml")
    assert CalibrationSet.load(path).sensors == cal.sensors
    noisier = dataclasses.replace(
        BASE.sensors, velocity_noise_std=1.5 * BASE.sensors.velocity_noise_std
    )
    bad = BASE.replace(
        sensors=noisier,
        diagnosis=dataclasses.replace(BASE.diagnosis, calibration=str(path)),
    )
    want = (
        f"sensors.velocity_noise_std = {BASE.sensors.velocity_noise_std:g}, the scenario has "
        f"{noisier.velocity_noise_std:g}"
    )
    with pytest.raises(ConfigError, match=re.escape(want)) as info:
        fdi.simulate(bad)
    assert info.value.key == "diagnosis.calibration"
    # a set saved before the sensor model was recorded cannot be checked, and is used
    old = dataclasses.replace(cal, sensors={})
    old.save(tmp_path / "old.toml")
    unchecked = bad.replace(
        diagnosis=dataclasses.replace(BASE.diagnosis, calibration=str(tmp_path / "old.toml"))
    )
    assert fdi.simulate(unchecked).status == "ok"


def test_cli_calibrate_writes_a_set_the_run_reuses(tmp_path, capsys):
    from fdi import _toml
    from fdi.cli import main

    data = BASE.to_dict()
    data.pop("faults")
    spec = tmp_path / "short.toml"
    spec.write_text(_toml.dumps(data))
    out = tmp_path / "cal.toml"
    assert main(["calibrate", str(spec), "--out", str(out), "--runs", "1", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    cal = CalibrationSet.load(out)
    assert info["fingerprint"] == cal.fingerprint and set(info["detectors"]) == set(
        BASE.diagnosis.detectors
    )
    assert main(["calibrate", str(spec), "--out", str(tmp_path / "x.json")]) == 2
    assert "--out" in capsys.readouterr().err
    assert main(["faults", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    assert list(listing) == [t for t in fault_types()]
    assert listing["collision"].startswith("external;")
