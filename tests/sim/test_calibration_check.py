"""A saved calibration is checked against the scenario it is used on; `fdi calibrate`'s
report, printed and as JSON."""

from __future__ import annotations

import dataclasses
import json
import re

import pytest

import fdi
from fdi import _toml
from fdi.cli import main
from fdi.detect import CalibrationSet
from fdi.detect.calibration_set import first_difference
from fdi.errors import ConfigError
from fdi.sim.calibration import calibration_context
from fdi.sim.fit import calibrate_scenario

BASE = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=1.0)
# 1 s runs: the plain residual (the shipped adaptation's detectors watch from 1 s on)
BASE = BASE.replace(diagnosis=BASE.diagnosis.plain())


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FDI_CACHE_DIR", str(tmp_path / "cache"))


def _using(scenario: fdi.Scenario, path, **diag) -> fdi.Scenario:
    return scenario.replace(
        diagnosis=dataclasses.replace(scenario.diagnosis, calibration=str(path), **diag)
    )


def test_first_difference_names_the_path_and_both_values() -> None:
    a = {"plant": {"payload_kg": 0.0, "mismatch": {"mass": 0.05}}, "x": [1.0, 2.0]}
    assert first_difference(a, a) is None
    b = {"plant": {"payload_kg": 0.0, "mismatch": {"mass": 0.1}}, "x": [1.0, 2.0]}
    assert first_difference(a, b) == ("plant.mismatch.mass", 0.05, 0.1)
    assert first_difference(a, {**a, "x": [1.0]}) == ("x", [1.0, 2.0], [1.0])
    # an entry a saved file leaves out (None) matches None; an added field does not
    assert first_difference({"p": {"a": 1}}, {"p": {"a": 1, "b": None}}) is None
    assert first_difference({"p": {"a": 1}}, {"p": {"a": 1, "b": 2}}) == ("p.b", None, 2)


def test_a_saved_set_is_refused_on_another_plant_model_or_detector_setting(tmp_path) -> None:
    cal = calibrate_scenario(BASE, runs=1)
    context = calibration_context(BASE, 2)
    assert cal.context == context
    # every field of the plant table (a mismatch table too, where there is one)
    assert {"payload_kg": 0.0, "integrator": "semi_implicit_euler"}.items() <= context[
        "plant"
    ].items()
    assert context["diagnosis"]["detectors"]["cusum"] == {
        "kind": "cusum",
        "shift": 4.0,
        "reset": True,
    }
    path = cal.save(tmp_path / "cal.toml")
    assert CalibrationSet.load(path) == cal
    cases = [
        (
            BASE.replace(plant=dataclasses.replace(BASE.plant, payload_kg=0.05)),
            "plant.payload_kg = 0.0, the scenario has 0.05",
        ),
        (
            BASE.replace(diagnosis=dataclasses.replace(BASE.diagnosis, momentum_gain=50.0)),
            "diagnosis.momentum_gain = 100.0, the scenario has 50.0",
        ),
        (
            BASE.replace(
                diagnosis=dataclasses.replace(
                    BASE.diagnosis,
                    detectors=("threshold", {"kind": "cusum", "shift": 2.0}, "glr", "chi2"),
                )
            ),
            "diagnosis.detectors.cusum.shift = 4.0, the scenario has 2.0",
        ),
    ]
    for scenario, words in cases:
        with pytest.raises(ConfigError, match=re.escape(words)) as info:
            fdi.simulate(_using(scenario, path))
        assert info.value.key == "diagnosis.calibration"
        assert "calibration_check = false" in str(info.value)
        # said so: used as it is
        assert fdi.simulate(_using(scenario, path, calibration_check=False)).status == "ok"
    # a set saved before the context was recorded is used unchecked
    old = dataclasses.replace(cal, context={})
    old.save(tmp_path / "old.toml")
    assert fdi.simulate(_using(cases[0][0], tmp_path / "old.toml")).status == "ok"


def _row(line: str) -> dict[str, object]:
    """One detector row of the printed table, parsed."""
    m = re.fullmatch(
        r"(\w+)\s+(theory|empirical|tail)\s+([\d.e+-]+(?:-[\d.e+-]+)?)\s+([\d.e+-]+)"
        r"\s+(\d+)\s+([\d.e+-]+)\s+([\d.e+-]+)\s+\[([\d.e+-]+), ([\d.e+-]+)\]",
        line.strip(),
    )
    assert m is not None, line
    keys = ("name", "method", "threshold", "predicted", "alarms", "hours", "rate", "lo", "hi")
    return dict(zip(keys, m.groups(), strict=True))


def test_cli_calibrate_prints_the_table_it_saves(tmp_path, capsys) -> None:
    data = BASE.to_dict()
    data.pop("faults", None)
    spec = tmp_path / "short.toml"
    spec.write_text(_toml.dumps(data))
    out = tmp_path / "cal.toml"
    args = ["calibrate", str(spec), "--out", str(out), "--runs", "2", "--holdout-runs", "3"]
    assert main(args) == 0  # text mode: the table, then the file, exit 0
    text = capsys.readouterr().out.splitlines()
    assert text[0] == "target: 1 false alarms per hour"
    assert text[1].split()[:4] == ["detector", "method", "threshold", "predicted/h"]
    rows = [_row(line) for line in text[2:6]]
    assert [r["name"] for r in rows] == ["threshold", "cusum", "glr", "chi2"]
    assert text[-1] == f"calibration: {out}"
    warnings = [line for line in text if line.startswith("warning: ")]
    # 2 runs of 0.95 s cannot hold 1/h: every tail fit says what it would need, and
    # 3 held-out runs cannot check it
    assert any("held-out: 0.000792 h" in w and "needs 12 h" in w for w in warnings), warnings
    assert any(w.startswith("warning: glr: ") and "needs 40 h" in w for w in warnings)
    # the same numbers as the JSON report and the saved file
    assert main([*args, "--json"]) == 0  # the fit is cached: the same set
    report = json.loads(capsys.readouterr().out)
    saved = CalibrationSet.load(out)
    for r in rows:
        name = str(r["name"])
        det = report["detectors"][name]
        assert r["method"] == det["method"] == saved.detectors[name].method.value
        assert r["predicted"] == f"{det['predicted_per_hour']:.3g}"  # as printed: 3 digits
        hold = det["holdout"]
        assert int(str(r["alarms"])) == hold["alarms"] == saved.detectors[name].data.holdout_alarms
        hours = 3 * (1.0 - 0.05) / 3600  # three runs after the 50 ms observer warm-up
        assert hold["hours"] == pytest.approx(hours) and float(str(r["hours"])) == pytest.approx(
            hours, rel=1e-3
        )
        lo, hi = hold["interval_95"]
        assert (float(str(r["lo"])), float(str(r["hi"]))) == (
            pytest.approx(lo, rel=1e-3, abs=1e-9),
            pytest.approx(hi, rel=1e-3),
        )
        if hold["alarms"] == 0:  # exact Poisson: [0, -ln(0.025) / T]
            assert hi == pytest.approx(3.6889 / hours, rel=1e-4)
    assert main(["calibrate", str(spec), "--out", str(out), "--holdout-runs", "-1"]) == 2
    assert "--holdout-runs" in capsys.readouterr().err


def test_fdi_run_refuses_a_set_of_another_sensor_model_unless_told(tmp_path, capsys) -> None:
    path = calibrate_scenario(BASE, runs=1).save(tmp_path / "cal.toml")
    data = BASE.to_dict()
    data.pop("faults", None)
    data["sensors"]["velocity_noise_std"] = 1.5 * BASE.sensors.velocity_noise_std
    spec = tmp_path / "noisier.toml"
    spec.write_text(_toml.dumps(data))
    args = ["run", str(spec), "--calibration", str(path), "--no-compare", "--no-figures"]
    assert main([*args, "--json", "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "sensors.velocity_noise_std = 0.001, the scenario has 0.0015" in err
    assert main([*args, "--calibration-any", "--json", "--out", str(tmp_path / "b")]) == 0
