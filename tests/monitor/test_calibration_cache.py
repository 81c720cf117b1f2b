"""The fit's disk cache: reused by a second run of a family, keyed, bypassed, repaired."""

from __future__ import annotations

import dataclasses

import pytest

import fdi
from fdi import _toml
from fdi._source_digest import source_digest
from fdi.cli import main
from fdi.detect import CalibrationSet
from fdi.sim.disk_cache import default_cache_dir
from fdi.sim.fit import Fitter
from fdi.sim.fitted import fit_fingerprint, fit_record, load_fitted
from fdi.sim.prepare import RobotCache

BASE = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=1.0)
# 1 s runs: the plain residual (the shipped adaptation's detectors watch from 1 s on)
BASE = BASE.replace(diagnosis=dataclasses.replace(BASE.diagnosis.plain(), calibration_runs=2))
#: A CUSUM threshold no fit gives: it shows a run took its calibration from the cache.
MARK = 123.25


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("FDI_CACHE_DIR", str(folder))
    return folder


def _key(scenario):
    """The file name of ``scenario``'s fit in the cache's ``fits`` folder."""
    return f"{fit_fingerprint(fit_record(scenario))}-{scenario.seed:x}-{source_digest()}.json"


def _mark(path):
    """Overwrite the CUSUM threshold of the cached fit at ``path`` with :data:`MARK`."""
    fitted = load_fitted(path)
    cal = fitted.calibration
    cusum = cal.detectors["cusum"]
    marked = dataclasses.replace(
        cusum, detector=dataclasses.replace(cusum.detector, threshold=MARK)
    )
    cal = dataclasses.replace(cal, detectors={**cal.detectors, "cusum": marked})
    dataclasses.replace(fitted, calibration=cal).save(path)


def _cusum_threshold(run):
    return run.metadata["diagnosis"]["detectors"]["cusum"]["threshold"]


def test_the_cache_folder_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("FDI_CACHE_DIR", str(tmp_path / "x"))
    assert default_cache_dir() == tmp_path / "x"
    monkeypatch.delenv("FDI_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "pin-fdi" / "calibrations"


def test_a_second_simulation_of_a_family_takes_the_cached_fit(cache_dir):
    first = fdi.simulate(BASE)
    files = list((cache_dir / "fits").glob("*.json"))
    assert [f.name for f in files] == [_key(BASE)]
    assert load_fitted(files[0]).fingerprint == first.metadata["fit"]["fingerprint"]
    assert list(cache_dir.glob("*.toml")) == []  # one cache: nothing beside the fits
    _mark(files[0])
    mtime = files[0].stat().st_mtime_ns
    faulty = BASE.replace(faults=(fdi.parse_fault("actuator_bias:joint=2,t=0.5,size=5"),))
    again = fdi.simulate(faulty)  # same family: no refit, the (marked) cached fit is used
    assert _cusum_threshold(again) == [MARK] * 4 != _cusum_threshold(first)
    assert files[0].stat().st_mtime_ns == mtime
    fresh = fdi.simulate(faulty, cache=False)  # bypassed: refitted, the cache left alone
    assert _cusum_threshold(fresh) == _cusum_threshold(first)
    assert files[0].stat().st_mtime_ns == mtime
    # another fingerprint is another entry
    other = BASE.replace(diagnosis=dataclasses.replace(BASE.diagnosis, false_alarms_per_hour=2.0))
    assert _key(other) != _key(BASE)
    fdi.simulate(other)
    assert len(list((cache_dir / "fits").glob("*.json"))) == 2


def test_the_fitter_counts_its_fits_and_the_cache_its_hits(cache_dir):
    robots = RobotCache()
    one = Fitter(robots)
    fitted = one(BASE)
    assert one(BASE.replace(seed=5)) is fitted  # a family shares the fit of its first scenario
    assert one.cache is not None and (one.fits, one.cache.writes, one.cache.hits) == (1, 1, 0)
    two = Fitter(robots)
    assert two(BASE).to_dict() == fitted.to_dict()
    assert two.cache is not None and (two.fits, two.cache.hits) == (0, 1)
    fresh = Fitter(robots, cache=False)
    assert fresh(BASE).to_dict() == fitted.to_dict()  # the fit is deterministic
    assert fresh.cache is None
    # a file under the key that records another fingerprint is refitted and overwritten
    other = BASE.replace(diagnosis=dataclasses.replace(BASE.diagnosis, false_alarms_per_hour=2.0))
    path = cache_dir / "fits" / _key(BASE)
    Fitter(robots, cache=False)(other).save(path)
    three = Fitter(robots)
    with pytest.warns(RuntimeWarning, match="records fingerprint"):
        assert three(BASE).to_dict() == fitted.to_dict()
    assert three.fits == 1 and load_fitted(path).fingerprint == fitted.fingerprint


def test_a_corrupt_cache_file_is_ignored_with_a_warning_and_refitted(cache_dir):
    path = cache_dir / "fits" / _key(BASE)
    path.parent.mkdir(parents=True)
    path.write_text("{broken\n")
    with pytest.warns(RuntimeWarning, match="unreadable cached fit"):
        run = fdi.simulate(BASE)
    assert load_fitted(path).fingerprint == run.metadata["fit"]["fingerprint"]  # rewritten
    assert _cusum_threshold(run) != [MARK] * 4


def test_cli_run_and_calibrate_use_the_cache_unless_told_not_to(cache_dir, tmp_path, capsys):
    data = BASE.to_dict()
    data.pop("faults", None)
    spec = tmp_path / "short.toml"
    spec.write_text(_toml.dumps(data))
    scenario = fdi.Scenario.load(spec)
    out = tmp_path / "set.toml"
    assert main(["calibrate", str(spec), "--out", str(out)]) == 0
    cached = cache_dir / "fits" / _key(scenario)
    saved = CalibrationSet.load(out)
    # the saved set is the cached fit plus the held-out check `fdi calibrate` ran on it
    assert all(c.data.holdout_hours for c in saved.detectors.values())
    fit = {
        name: dataclasses.replace(
            c, data=dataclasses.replace(c.data, holdout_alarms=None, holdout_hours=None)
        )
        for name, c in saved.detectors.items()
    }
    assert load_fitted(cached).calibration == dataclasses.replace(saved, detectors=fit)
    _mark(cached)
    assert main(["calibrate", str(spec), "--out", str(out)]) == 0
    assert CalibrationSet.load(out).detectors["cusum"].detector.threshold == MARK
    assert main(["calibrate", str(spec), "--out", str(out), "--no-cache"]) == 0
    assert CalibrationSet.load(out).detectors["cusum"].detector.threshold != MARK
    capsys.readouterr()
    args = ["run", str(spec), "--no-compare", "--no-figures", "--json", "--out"]
    assert main([*args, str(tmp_path / "a")]) == 0
    assert main([*args, str(tmp_path / "b"), "--no-cache"]) == 0
    a, b = (fdi.load_run(next((tmp_path / d).glob("*.mcap"))) for d in "ab")
    assert _cusum_threshold(a) == [MARK] * 4 != _cusum_threshold(b)
