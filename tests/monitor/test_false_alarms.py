"""Calibrated thresholds on fault-free runs: no false alarm in 60 s, through a saved set."""

from __future__ import annotations

import dataclasses

import pytest

import fdi
from fdi.detect import CalibrationSet
from fdi.sim.fit import calibrate_scenario


@pytest.mark.slow  # 4 x 60 s of calibration runs and one 60 s run
def test_no_false_alarm_in_60_s_with_saved_thresholds(tmp_path) -> None:
    base = fdi.Scenario.load("arm2dof-nominal").replace(duration=60.0)
    fitted = calibrate_scenario(base)
    path = fitted.save(tmp_path / "arm2dof-60s.toml")
    loaded = CalibrationSet.load(path)
    assert loaded.to_dict() == fitted.to_dict()

    # another seed than the calibration runs' (derived from the scenario's seed)
    scenario = base.replace(
        name="fault-free-60s",
        seed=base.seed + 1000,
        diagnosis=dataclasses.replace(base.diagnosis, calibration=str(path)),
    )
    run = fdi.simulate(scenario)
    assert run.status == "ok"
    assert run.nis is not None and run.residual is not None  # the diagnosis ran
    assert run.metadata["diagnosis"]["calibration"] == fitted.fingerprint
    for name, cal in fitted.detectors.items():
        det = cal.make_detector(name=name)
        det.reset(1, cal.nv)
        reported = run.metadata["diagnosis"]["detectors"][name]
        assert reported["threshold"] == [float(x) for x in det.threshold]
        assert reported["scale"] == list(cal.noise.scale)
    assert run.metrics["false_alarms"]["count"] == 0, run.metrics["false_alarms"]
    for name, det in run.metrics["detectors"].items():
        assert det["false_alarms"] == 0, name
    assert not [e for e in run.events if e.kind in ("detection", "isolation")]
