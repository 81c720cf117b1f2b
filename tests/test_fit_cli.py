"""``fdi fit``: a scenario fitted, printed and saved; ``fdi run --fitted`` runs on the file."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import pytest

import fdi
from fdi._toml import dumps
from fdi.cli import main
from fdi.errors import ConfigError
from fdi.sim.fitted import fit_fingerprint, fit_record


def _write(tmp_path: Path, *, identified: bool) -> tuple[Path, fdi.Scenario]:
    """A 1 s arm2dof scenario; ``identified``: its model and Kalman intensity fitted too."""
    s = fdi.Scenario.load("arm2dof-nominal").replace(name="fit-cli", duration=1.0)
    spec = dataclasses.replace(
        s.diagnosis.plain(), calibration_runs=1, detectors=("threshold", "cusum")
    )
    if identified:
        spec = dataclasses.replace(
            spec,
            model="identified",
            identification_runs=1,
            identification=dataclasses.replace(
                spec.identification, period=1.0, periods=2, harmonics=3
            ),
            kalman=dataclasses.replace(spec.kalman, disturbance_intensity="calibrated"),
        )
    else:
        spec = dataclasses.replace(spec, model="nominal")
    s = s.replace(diagnosis=spec)
    path = tmp_path / "fit-cli.toml"
    path.write_text(dumps(s.to_dict(), skip_none=True))
    return path, fdi.Scenario.load(str(path))


def _cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    cache = tmp_path / "cache"
    monkeypatch.setenv("FDI_CACHE_DIR", str(cache))
    return cache


def _session_cache() -> Path:
    """The tests' fit cache (tests/conftest.py): the 1 s scenario's fit is made once."""
    return Path(os.environ["FDI_CACHE_DIR"])


def _mtimes(cache: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in (cache / "fits").glob("*.json")}


def test_fit_prints_what_it_fitted_thresholds_included(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, s = _write(tmp_path, identified=False)
    out = tmp_path / "f.json"
    assert main(["fit", str(path), "--out", str(out), "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    fitted = fdi.load_fitted(out)
    assert table["file"] == str(out)
    assert table["fingerprint"] == fitted.fingerprint == fit_fingerprint(fit_record(s))
    assert table["model"] == {"source": "nominal"}
    assert table["intensity"]["source"] == "given"
    assert table["intensity"]["value"] == s.diagnosis.kalman.disturbance_intensity
    assert table["normalisation"]["source"] == "the scenario's [diagnosis.normalisation]"
    assert table["calibration"]["source"] == "fitted" and table["calibration"]["runs"] == 1
    assert fitted.calibration is not None
    rows = table["thresholds"]["detectors"]
    assert sorted(rows) == ["cusum", "threshold"]
    for name, row in rows.items():  # the threshold each detector of the file runs with
        c = fitted.calibration.detectors[name]
        det = c.make_detector()
        det.reset(1, c.nv)
        levels = [float(x) for x in det.threshold]
        assert row["threshold"] == (levels[0] if len(set(levels)) == 1 else levels)
    # the text form names each part and the file
    assert main(["fit", str(path), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"fit {fitted.fingerprint} of scenario 'fit-cli'" in text
    assert "model: nominal (the robot's URDF)" in text
    assert "calibration: fitted on 1 fault-free cop(ies)" in text
    assert f"fitted: {out}" in text and "cusum" in text


@pytest.mark.slow
def test_run_on_a_fit_file_fits_nothing_and_equals_simulate_with_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cache = _session_cache()
    path, s = _write(tmp_path, identified=False)
    out = tmp_path / "f.json"
    assert main(["fit", str(path), "--out", str(out)]) == 0
    fitted = fdi.load_fitted(out)
    # fdi run on the file: the run's log records the fit, and nothing is fitted anew
    before = _mtimes(cache)
    logs = tmp_path / "o"
    code = main(
        ["run", str(path), "--fitted", str(out), "--no-compare", "--no-figures", "--out", str(logs)]
    )
    assert code == 0
    assert _mtimes(cache) == before
    run = fdi.load_run(logs / "fit-cli-fuzzy_pid.mcap")
    assert run.metadata["fit"]["fingerprint"] == fitted.fingerprint
    (direct,) = fdi.simulate([s.replace(name="fit-cli-fuzzy_pid")], fitted=fitted)
    assert run.residual is not None and direct.residual is not None
    np.testing.assert_array_equal(run.residual, direct.residual)


def test_a_fit_of_another_scenario_is_refused_naming_both_fingerprints(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, s = _write(tmp_path, identified=False)
    out = tmp_path / "f.json"
    assert main(["fit", str(path), "--out", str(out), "--json"]) == 0
    capsys.readouterr()
    logs = tmp_path / "o"
    args = ["run", str(path), "--fitted", str(out), "--duration", "0.8", "--no-compare"]
    assert main([*args, "--no-figures", "--out", str(logs)]) == 2
    err = capsys.readouterr().err
    other = fit_fingerprint(fit_record(s.replace(duration=0.8)))
    assert fdi.load_fitted(out).fingerprint in err and other in err
    assert "n_steps is 800 in the scenario, 1000 in the fit" in err
    assert not logs.exists() or not list(logs.glob("*.mcap"))  # nothing ran


def test_fit_refuses_a_bad_out_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, _ = _write(tmp_path, identified=False)
    assert main(["fit", str(path), "--out", str(tmp_path / "f.toml")]) == 2
    assert "the fit file must end in .json, got 'f.toml'" in capsys.readouterr().err


@pytest.mark.slow
def test_fit_prints_the_identified_model_and_the_calibrated_intensity(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _cache(tmp_path, monkeypatch)
    path, _ = _write(tmp_path, identified=True)
    out = tmp_path / "f.json"
    assert main(["fit", str(path), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    fitted = fdi.load_fitted(out)
    assert fitted.model is not None and isinstance(fitted.intensity, float)
    report = fitted.model.report
    assert "model: identified on 1 fault-free run(s) of 2 s" in text
    urdf = ", ".join(f"{x:.4g}" for x in report.holdout_rms_nominal)
    ident = ", ".join(f"{x:.4g}" for x in report.holdout_rms_identified)
    assert f"URDF [{urdf}], identified [{ident}]" in text
    assert f"intensity: q_d = {fitted.intensity:.4g} (N m)^2/s, calibrated on" in text


def test_the_monitor_runs_on_a_fit_file_and_refuses_one_of_another_scenario(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path, s = _write(tmp_path, identified=False)
    out = tmp_path / "f.json"
    assert main(["fit", str(path), "--out", str(out), "--json"]) == 0
    capsys.readouterr()
    fitted = fdi.load_fitted(out)
    monitor = fdi.Monitor.from_scenario(s, fitted=fitted)
    assert monitor.fit.calibration is fitted.calibration  # taken, not refitted
    assert monitor.fit.spec.kalman.disturbance_intensity == fitted.intensity
    shorter = s.replace(duration=0.8)
    with pytest.raises(ConfigError) as info:
        fdi.Monitor.from_scenario(shorter, fitted=fitted)
    assert fitted.fingerprint in str(info.value)
    assert fit_fingerprint(fit_record(shorter)) in str(info.value)
