"""fdi.fit: one fitted object, its file, and simulate(s, fitted=...)."""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import fdi
from fdi._source_digest import source_digest
from fdi.errors import ConfigError
from fdi.sim.fit import Fitter
from fdi.sim.fitted import FORMAT, VERSION, Fitted, fit_fingerprint, fit_record, load_fitted
from fdi.sim.prepare import RobotCache

#: Every array a run holds (the fingerprint test's list) and the observed series.
ARRAYS = (
    "t", "q", "v", "q_meas", "v_meas", "q_ref", "v_ref", "a_ref", "tau_cmd", "tau_applied",
    "gains", "ee_pos", "ee_ref", "labels", "residual", "d_hat", "d_std", "nis",
)  # fmt: skip


def _scenario() -> fdi.Scenario:
    """arm2dof on its model plus 0.5 kg, shortened: all three parts of the fit are fitted.

    ``"identified"`` on short excitation runs (the payload is what the model
    learns), ``"calibrated"`` for the Kalman intensity, and the detectors fitted.
    """
    s = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=1.0)
    # 1 s runs: the plain residual (the shipped adaptation watches only after 1 s)
    spec = s.diagnosis.plain()
    return s.replace(
        name="fit-test",
        plant=dataclasses.replace(s.plant, payload_kg=0.5),
        faults=(fdi.parse_fault("actuator_bias:joint=2,t=0.6,size=5"),),
        diagnosis=dataclasses.replace(
            spec,
            model="identified",
            identification_runs=1,
            identification=dataclasses.replace(
                spec.identification, period=1.0, periods=2, harmonics=3
            ),
            kalman=dataclasses.replace(spec.kalman, disturbance_intensity="calibrated"),
        ),
    )


def _same_run(a: fdi.Run, b: fdi.Run) -> None:
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=name)
    assert sorted(a.observed) == sorted(b.observed)
    for name, x in a.observed.items():  # the detectors' statistics among them
        np.testing.assert_array_equal(x, b.observed[name], err_msg=name)
    assert [(e.time, e.kind, e.joint, e.value, e.message) for e in a.events] == [
        (e.time, e.kind, e.joint, e.value, e.message) for e in b.events
    ]


@pytest.mark.slow
def test_fit_save_load_simulate_is_simulate_bit_for_bit(tmp_path: Path) -> None:
    s = _scenario()
    before = copy.deepcopy(s)
    fitted = fdi.fit(s, cache=False)
    assert fitted.diagnosed and fitted.model is not None and fitted.calibration is not None
    assert isinstance(fitted.intensity, float) and fitted.intensity > 0
    # the payload the URDF lacks is in the model: held out, it predicts better than the URDF
    held = fitted.provenance["model"]
    rms = zip(held["holdout_rms_identified"], held["holdout_rms_nominal"], strict=True)
    assert all(i < n for i, n in rms), held
    path = fitted.save(tmp_path / "fit.json")
    loaded = load_fitted(path)
    assert loaded.fingerprint == fitted.fingerprint and loaded.intensity == fitted.intensity
    assert loaded.model == fitted.model and loaded.source == str(path)

    implicit = fdi.simulate(s, cache=False)
    given = fdi.simulate(s, fitted=loaded)
    assert implicit.events and any(e.kind == "detection" for e in implicit.events)
    _same_run(implicit, given)
    # another seed of the same scenario is served by the same fit
    fdi.simulate(s.replace(seed=s.seed + 1), fitted=loaded)

    # the user's scenario is unchanged, and the runs record it as given, with the fit beside
    assert s == before
    assert s.diagnosis.model == "identified"
    assert s.diagnosis.kalman.disturbance_intensity == "calibrated"
    for run in (implicit, given):
        assert run.metadata["scenario"] == s.to_dict()
        assert run.metadata["fit"]["fingerprint"] == fitted.fingerprint
        assert run.metadata["fit"]["intensity"] == fitted.intensity


@pytest.mark.slow
def test_the_fit_cache_serves_the_second_call(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("FDI_CACHE_DIR", str(tmp_path))
    s = _scenario()
    first = Fitter(RobotCache())
    a = first(s)
    assert (first.fits, first.cache is not None) == (1, True)
    assert first.cache is not None and first.cache.writes == 1
    (entry,) = (tmp_path / "fits").iterdir()
    assert entry.name == f"{a.fingerprint}-{s.seed:x}-{source_digest()}.json"
    again = Fitter(RobotCache())
    b = again(s.replace(name="renamed", faults=()))  # name and faults: the same fit
    assert again.fits == 0 and again.cache is not None and again.cache.hits == 1
    assert b.fingerprint == a.fingerprint and b.to_dict() == a.to_dict()
    # in the same key order too: the runs' logs of a fresh and a cached fit are the same bytes
    assert json.dumps(b.provenance) == json.dumps(a.provenance)
    # a build of other code does not read this build's entry: it fits and adds its own
    monkeypatch.setattr("fdi.sim.fit.source_digest", lambda: "0" * 12)
    other = Fitter(RobotCache())
    other(s)
    assert other.fits == 1 and other.cache is not None and other.cache.hits == 0
    assert sorted(p.name for p in (tmp_path / "fits").iterdir()) == sorted(
        [entry.name, f"{a.fingerprint}-{s.seed:x}-{'0' * 12}.json"]
    )


def _off(s: fdi.Scenario) -> fdi.Scenario:
    """``s`` without its diagnosis: a fit that fits nothing (instant)."""
    return s.replace(diagnosis=dataclasses.replace(s.diagnosis, enabled=False))


def test_a_fit_of_another_scenario_is_refused_naming_what_differs(tmp_path: Path) -> None:
    s = _off(_scenario())
    fitted = fdi.fit(s, cache=False)
    assert not fitted.diagnosed and fitted.model is None and fitted.calibration is None
    path = fitted.save(tmp_path / "other.json")
    other = s.replace(sensors=dataclasses.replace(s.sensors, velocity_noise_std=0.02))
    with pytest.raises(ConfigError) as info:
        fdi.simulate(other, fitted=load_fitted(path))
    text = str(info.value)
    assert str(path) in text and fitted.fingerprint in text
    # both fingerprints: the fit's and the scenario's
    assert fit_fingerprint(fit_record(other)) in text
    assert fit_fingerprint(fit_record(other)) != fitted.fingerprint
    assert "sensors.velocity_noise_std is 0.02 in the scenario" in text
    assert f"{s.sensors.velocity_noise_std!r} in the fit" in text
    assert info.value.key == "fitted"
    # the seed, name and faults are not what a fit depends on
    fdi.simulate(s.replace(name="x", seed=3, faults=()), fitted=fitted)


def test_a_fit_taken_on_purpose_serves_the_same_robot_period_and_detectors() -> None:
    s = _off(_scenario())
    fitted = fdi.fit(s, cache=False)
    other = s.replace(sensors=dataclasses.replace(s.sensors, velocity_noise_std=0.02))
    taken = other.replace(diagnosis=dataclasses.replace(other.diagnosis, calibration_check=False))
    fitted.check(taken)  # another sensor model: taken on purpose
    (run,) = fdi.simulate([taken], fitted=fitted)
    assert run.status == "ok"
    # ... but not another control period: the fit cannot serve it
    with pytest.raises(ConfigError, match=r"dt is 0\.002 in the scenario, 0\.001 in the fit"):
        fitted.check(taken.replace(dt=0.002))


def test_simulate_takes_one_fit_per_scenario_or_refuses_the_count() -> None:
    s = _off(_scenario())
    fitted = fdi.fit(s, cache=False)
    runs = fdi.simulate([s, s.replace(name="b", seed=5)], fitted=[fitted, fitted])
    assert [r.name for r in runs] == ["fit-test", "b"]
    with pytest.raises(ConfigError, match=r"one per scenario \(2\), got 1 item"):
        fdi.simulate([s, s.replace(name="b")], fitted=[fitted])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"format": "fdi.calibration", "version": 1}', "not a fitted diagnosis"),
        (json.dumps({"format": FORMAT, "version": VERSION + 1}), f"version {VERSION + 1}"),
        ("[calibration]\nrobot = 'arm2dof'\n", "not JSON"),
        (json.dumps({"format": FORMAT, "version": VERSION, "fingerprint": 3}), "fingerprint"),
    ],
)
def test_load_fitted_refuses_another_format_or_version(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "fit.json"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        load_fitted(path)
    assert str(path) in str(info.value)
    with pytest.raises(ConfigError, match="cannot read it"):
        load_fitted(tmp_path / "missing.json")


def test_a_fit_round_trips_through_its_table() -> None:
    s = _off(_scenario())
    fitted = fdi.fit(s, cache=False)
    again = Fitted.from_dict(json.loads(json.dumps(fitted.to_dict())))
    assert again.to_dict() == fitted.to_dict()
    assert again.provenance["scenario"] == "fit-test" and again.provenance["seed"] == s.seed


def test_a_fits_provenance_is_held_as_a_saved_fit_reads_it_back() -> None:
    fitted = Fitted("f", {}, False, provenance={"b": (1, 2.5), "a": {"d": 1, "c": "x"}})
    assert json.dumps(fitted.provenance) == '{"b": [1, 2.5], "a": {"d": 1, "c": "x"}}'
