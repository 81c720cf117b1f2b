"""A campaign fits each distinct base scenario once with fdi.fit and hands the fit to its runs."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

import fdi
import fdi.datasets
from fdi.campaign import load_campaign, make_plan, run_campaign
from fdi.campaign.fits import fit_campaign, fit_scenario
from fdi.records import SERIES

SPEC = """
name = "fits"
scenario = "arm2dof-nominal"
duration = 1.0
seed = 7
controllers = ["fuzzy_pid", "pid"]

[nominal]
runs = 1

[faults]
types = ["actuator_bias"]
joints = [2]
sizes = [0.2]
onset = [0.5, 0.5]
onsets = 1

[diagnosis]
model = "identified"
identification_runs = 1
calibration_runs = 1
detectors = ["threshold", "cusum"]

[diagnosis.identification]
periods = 1

[diagnosis.kalman]
disturbance_intensity = "calibrated"

# 1 s runs, a fault at 0.5 s: the plain residual (the shipped adaptation's detectors
# watch from 1 s on)
[diagnosis.adaptation]
enabled = false

[diagnosis.normalisation]
kind = "none"

[diagnosis.rebase]
enabled = false
"""


def _spec(tmp_path: Path) -> Path:
    path = tmp_path / "fits.toml"
    path.write_text(SPEC)
    return path


def _entries(cache: Path) -> dict[str, int]:
    """The fit cache's files and their modification times, ns."""
    folder = cache / "fits"
    return {p.name: p.stat().st_mtime_ns for p in sorted(folder.glob("*.json"))}


@pytest.mark.slow
def test_campaign_runs_equal_simulate_with_their_fit_and_a_second_campaign_refits_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cache = tmp_path / "cache"
    monkeypatch.setenv("FDI_CACHE_DIR", str(cache))  # cold
    spec = _spec(tmp_path)
    out = tmp_path / "ds"
    lines = io.StringIO()
    first = run_campaign(spec, out, workers=2, stream=lines)
    assert first.ok == 4 and first.failed == 0  # 2 runs per controller
    # one fit per controller, made in the parent and cached
    assert (first.fits_made, first.fits_cached) == (2, 0)
    cached = _entries(cache)
    assert len(cached) == 2
    assert sum("fitted on fault-free copies" in x for x in lines.getvalue().splitlines()) == 2
    # the dataset keeps the fits its runs ran on, as files fdi.load_fitted reads
    saved = {p.stem: fdi.load_fitted(p) for p in (out / "fits").glob("*.json")}
    assert len(saved) == 2 and all(f.fingerprint == fp for fp, f in saved.items())

    # every run equals fdi.simulate of its scenario with fdi.fit of its fit scenario
    plan = make_plan(load_campaign(spec))
    ds = fdi.datasets.open(out)
    for planned in plan.runs:
        fitted = fdi.fit(fit_scenario(plan, planned))
        assert fitted.fingerprint in saved
        (direct,) = fdi.simulate([planned.scenario], fitted=fitted)
        logged = ds.load(planned.run_id)
        assert logged.metadata["fit"]["fingerprint"] == fitted.fingerprint
        compared = 0
        for name in ("t", *SERIES):
            a, b = getattr(direct, name, None), getattr(logged, name, None)
            if a is None and b is None:
                continue
            assert a is not None and b is not None, name
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)
            compared += 1
        assert compared >= 5
        assert logged.residual is not None and direct.events == logged.events
    # fdi.fit above read the cache: it wrote nothing
    assert _entries(cache) == cached

    # a second campaign on the same base, into another folder: every fit from the cache
    again = run_campaign(spec, tmp_path / "ds2", workers=1, progress=False)
    assert again.ok == 4 and (again.fits_made, again.fits_cached) == (0, 2)
    assert _entries(cache) == cached  # no file rewritten


@pytest.mark.slow
def test_a_resumed_or_second_campaign_fits_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FDI_CACHE_DIR", str(tmp_path / "cache"))
    text = SPEC.replace('controllers = ["fuzzy_pid", "pid"]', 'controllers = ["pid"]')
    text = text.replace('model = "identified"\n', 'model = "nominal"\n')
    text = text.replace('disturbance_intensity = "calibrated"', "disturbance_intensity = 0.5")
    spec = tmp_path / "one.toml"
    spec.write_text(text)
    out = tmp_path / "ds"
    first = run_campaign(spec, out, workers=1, progress=False)
    assert first.ok == 2 and first.fits_made == 1
    again = run_campaign(spec, out, workers=1, progress=False)
    assert again.skipped == 2 and (again.fits_made, again.fits_cached) == (0, 0)
    # a second campaign on the same base, into another folder: the fit from the cache
    cached = _entries(tmp_path / "cache")
    assert len(cached) == 1
    other = run_campaign(spec, tmp_path / "ds2", workers=1, progress=False)
    assert other.ok == 2 and (other.fits_made, other.fits_cached) == (0, 1)
    assert _entries(tmp_path / "cache") == cached  # read, not rewritten


def test_the_fit_scenario_shares_the_runs_fingerprint_and_the_bases_seed(tmp_path: Path) -> None:
    from fdi.sim.fitted import fit_fingerprint, fit_record

    plan = make_plan(load_campaign(_spec(tmp_path)))
    seeds = {r.scenario.seed for r in plan.runs}
    assert len(seeds) == len(plan.runs)  # every run its own noise draw
    for r in plan.runs:
        on = fit_scenario(plan, r)
        assert on.seed == plan.base.seed and on.faults == () and on.name == "fits-fit"
        assert fit_fingerprint(fit_record(on)) == fit_fingerprint(fit_record(r.scenario))
        assert on.controller == r.scenario.controller
    kinds = {fit_fingerprint(fit_record(fit_scenario(plan, r))) for r in plan.runs}
    assert len(kinds) == 2  # one fit per controller


def test_fit_campaign_without_a_diagnosis_reads_nothing_and_hands_every_run_a_fit(
    tmp_path: Path,
) -> None:
    text = SPEC.replace("[diagnosis]\n", "[diagnosis]\nenabled = false\n")
    spec = tmp_path / "off.toml"
    spec.write_text(text)
    plan = make_plan(load_campaign(spec))
    fits = fit_campaign(plan, tmp_path)
    assert set(fits.fitted) == {r.run_id for r in plan.runs}
    assert all(not f.diagnosed for f in fits.fitted.values())
    assert (fits.made, fits.cached) == (0, 0) and fits.plan.runs == plan.runs
    assert len(fits.files) == 2  # the record of each controller's (empty) fit
