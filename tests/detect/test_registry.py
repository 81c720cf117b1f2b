"""The detector table: one entry per kind, read by configuration tables, scenarios and files."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import fdi
from fdi.detect import (
    DETECTORS,
    SHIPPED,
    Calibration,
    CalibrationSet,
    Cusum,
    DetectorContext,
    Glr,
    Threshold,
    ThresholdDetector,
    calibrate,
    detector_config_from_dict,
    detector_config_to_dict,
    make_detector,
)
from fdi.detect.registry import DetectorEntry
from fdi.errors import ConfigError
from fdi.monitor import DETECTOR_KINDS, DetectorTable, DiagnosisSpec, detector_slots


def test_the_shipped_kinds_are_the_table_and_the_default_diagnosis():
    assert DETECTORS.names()[: len(SHIPPED)] == ("threshold", "cusum", "glr", "chi2")
    assert DETECTOR_KINDS == ("threshold", "cusum", "glr", "chi2")
    assert DiagnosisSpec().detector_names == DETECTOR_KINDS
    assert DETECTORS.get("chi2").watches == ("nis",)
    assert DETECTORS.get("glr").watches == ("residual", "consistency")
    ctx = DetectorContext(nv=6, window=25)
    chi2 = DETECTORS.get("chi2").make_config(ctx)
    assert (chi2.dof, chi2.window) == (6, 25)
    assert DETECTORS.get("cusum").make_config(ctx, {"shift": 2.0}) == Cusum(shift=2.0)


def test_an_unknown_kind_lists_the_table():
    with pytest.raises(ConfigError, match=r"detector\.kind.*'nosuch'.*'threshold', 'cusum'"):
        detector_config_from_dict({"kind": "nosuch"}, key="detector")


def test_a_diagnosis_lists_detector_tables_beside_bare_names():
    spec = DiagnosisSpec(detectors=("cusum", {"kind": "glr", "window": 50}), primary="glr")
    assert spec.detector_names == ("cusum", "glr")
    assert isinstance(spec.detectors[1], DetectorTable) and spec.detectors[0] == "cusum"
    assert spec.detector_options("glr") == {"window": 50} and spec.detector_options("cusum") == {}
    slots = detector_slots(spec, 2, ("shoulder", "elbow"))
    assert slots[1].config == Glr(window=50)
    assert slots[0].joints == (1, 2, 1, 2)
    assert slots[0].channel_names == (
        "shoulder",
        "elbow",
        "shoulder/consistency",
        "elbow/consistency",
    )
    # a configuration object is a table too; a table without options is its bare name
    same = DiagnosisSpec(detectors=(Cusum(shift=2.0), {"kind": "chi2"}), primary="chi2")
    assert same.detectors[0] == {"kind": "cusum", "shift": 2.0, "reset": True, "threshold": 5.0}
    assert same.detectors[1] == "chi2"
    assert hash(spec) == hash(dataclasses.replace(spec))


@pytest.mark.parametrize(
    ("detectors", "key", "words"),
    [
        (({"kind": "glr", "windw": 5},), "detectors[0].windw", "valid keys"),
        (({"window": 5},), "detectors[0].kind", "missing"),
        (("cusum", {"kind": "cusum", "shift": 2.0}), "detectors", "twice"),
        ((3,), "detectors[0]", "detector kind"),
        ("cusum", "detectors", "array"),
    ],
)
def test_bad_detector_lists_name_the_key(detectors, key, words):
    with pytest.raises(ConfigError, match=words) as info:
        DiagnosisSpec(detectors=detectors, primary="cusum")
    assert info.value.key == key


def test_a_scenario_file_takes_detector_tables_and_runs_them():
    base = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=1.0)
    data = base.to_dict()
    data["diagnosis"]["detectors"] = ["cusum", {"kind": "glr", "window": 40}]
    data["diagnosis"]["calibration_runs"] = 2
    data.pop("faults", None)
    scenario = fdi.Scenario.from_dict(data)
    assert scenario.to_dict()["diagnosis"]["detectors"] == ["cusum", {"kind": "glr", "window": 40}]
    run = fdi.simulate(scenario)
    assert set(run.metadata["diagnosis"]["detectors"]) == {"cusum", "glr"}
    assert set(run.metrics["detectors"]) == {"cusum", "glr", "validity"}


def test_calibration_files_share_one_format_and_read_the_legacy_names(tmp_path):
    rng = np.random.default_rng(0)
    cal = calibrate(rng.standard_normal((20_000, 2)), Threshold(debounce=2), robot="arm")
    one = cal.to_dict()
    assert (one["format"], one["version"], one["scope"]) == ("pin-fdi-calibration", 2, "detector")
    the_set = CalibrationSet(robot="arm", dt=1e-3, nv=2, fingerprint="f", detectors={"t": cal})
    many = the_set.to_dict()
    assert (many["format"], many["scope"]) == ("pin-fdi-calibration", "set")
    legacy = {k: v for k, v in one.items() if k != "scope"}
    legacy.update(format="pin-fdi detector calibration", version=1)
    assert Calibration.from_dict(legacy) == cal
    old_set = {k: v for k, v in many.items() if k != "scope"}
    old_set.update(format="pin-fdi-calibration-set", version=1)
    assert CalibrationSet.from_dict(old_set) == the_set
    with pytest.raises(ConfigError, match="scope 'detector', expected 'set'") as info:
        CalibrationSet.from_dict({**one, "detectors": {}})
    assert info.value.key == "scope"


@dataclasses.dataclass(frozen=True)
class _Halved:
    """A toy configuration: the threshold test at half its threshold."""

    threshold: float = 5.0


class _HalvedDetector(ThresholdDetector):
    kind = "halved"

    def __init__(self, config, **kw):
        super().__init__(Threshold(threshold=config.threshold / 2), **kw)


def test_registration_is_undone_and_kinds_are_unique():
    entry = DetectorEntry("halved", _Halved, _HalvedDetector, ("residual",), "|z|", "σ")
    with DETECTORS.registered(entry):
        assert "halved" in DETECTORS.names()
        config = detector_config_from_dict({"kind": "halved", "threshold": 4.0})
        assert detector_config_to_dict(config) == {"kind": "halved", "threshold": 4.0}
        det = make_detector(config)
        assert det.name == "halved"
        det.reset(1, 1)
        assert det.threshold.tolist() == [2.0]
        with pytest.raises(ConfigError, match="registered already"):
            DETECTORS.register(entry)
        with pytest.raises(ConfigError, match="configuration of 'cusum'"):
            DETECTORS.register(dataclasses.replace(entry, kind="other", config=Cusum))
    assert "halved" not in DETECTORS.names()
    with pytest.raises(ConfigError, match="unknown detector 'halved'"):
        DiagnosisSpec(detectors=("halved",), primary="halved")
