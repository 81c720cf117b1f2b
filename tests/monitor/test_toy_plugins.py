"""A detector and an observer registered from outside the package: calibrated, run, logged, read."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from toy_plugins import registered

import fdi
from fdi.detect import DETECTORS
from fdi.errors import ConfigError
from fdi.io.runlog import diagnosis_channels
from fdi.observers import OBSERVERS
from fdi.records import DIAGNOSIS_SERIES


def _scenario() -> fdi.Scenario:
    base = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=1.0)
    # a fault at 0.5 s of a 1 s run: the plain residual (the shipped adaptation's
    # detectors watch from 1 s on)
    diag = dataclasses.replace(
        base.diagnosis.plain(),
        observers=(*base.diagnosis.observers, "lowpass"),
        detectors=("cusum", {"kind": "peak", "quantile": 0.999}),
        calibration_runs=2,
    )
    fault = fdi.parse_fault("actuator_bias:joint=2,t=0.5,size=10")
    return base.replace(diagnosis=diag, faults=(fault,))


def test_a_toy_detector_and_observer_are_calibrated_run_logged_and_read_back(tmp_path):
    with registered():
        assert "peak" in DETECTORS.names() and "lowpass" in OBSERVERS.names()
        assert DIAGNOSIS_SERIES["lowpass"] == ("nv",)
        run = fdi.simulate(_scenario(), log_dir=tmp_path)
        # the observer's declared output is a Run series ...
        assert run.lowpass.shape == run.residual.shape == (1000, 2)
        # ... that low-passes the momentum residual: y_k = y_{k-1} + 0.05 (r_k - y_{k-1})
        y = np.zeros(2)
        for r in run.residual[:50]:
            y = y + 0.05 * (r - y)
        np.testing.assert_allclose(run.lowpass[49], y, rtol=1e-12, atol=1e-15)
        # the detector was calibrated on it (a quantile of |z|) and alarmed on the fault
        peak = run.metadata["diagnosis"]["detectors"]["peak"]
        assert len(peak["threshold"]) == 2 and 2.0 < peak["threshold"][0] < 10.0
        assert (peak["watches"], peak["statistic"], peak["unit"]) == (["lowpass"], "|z|", "σ")
        onsets = [e for e in run.events if e.kind == "detection" and e.detector == "peak"]
        assert onsets and onsets[0].joint == run.joint_names[1] and 0.5 < onsets[0].time < 0.7
        # a plugin observer's output labels the plugin detector's channels and alarms
        assert onsets[0].channel == f"lowpass:{run.joint_names[1]}"
        assert tuple(run.alarms["peak"].columns) == run.channels("peak")
        assert run.metrics["detectors"]["peak"]["detected"] == [True]
        # logged on its declared channel and read back bit for bit
        assert "/observer/lowpass" in [c.topic for c in diagnosis_channels()]
        back = fdi.load_run(run.path)
        np.testing.assert_array_equal(back.lowpass, run.lowpass)
        assert back.events == run.events
        assert "/observer/lowpass" in [c["topic"] for c in fdi.inspect_log(run.path)["channels"]]
    # unregistered again: nothing of them is left for other tests
    assert "peak" not in DETECTORS.names() and "lowpass" not in OBSERVERS.names()
    assert "lowpass" not in DIAGNOSIS_SERIES
    with pytest.raises(ConfigError, match="unknown observer 'lowpass'"):
        _scenario()


def test_the_observer_registry_refuses_a_taken_name_and_names_the_valid_ones() -> None:
    from toy_plugins import LOWPASS

    from fdi.observers import OBSERVERS

    with registered():
        with pytest.raises(ConfigError, match="observer 'lowpass': name: is registered already"):
            OBSERVERS.register(LOWPASS)
    with pytest.raises(ConfigError, match="unknown observer 'lowpass'; valid: 'momentum'"):
        OBSERVERS.get("lowpass")
