"""A campaign fits the Kalman intensity once per controller, in the parent, for its runs."""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import Executor, Future
from pathlib import Path
from typing import Any

import pytest

import fdi.datasets
from fdi.campaign import load_campaign, local_executor, make_plan, run_campaign
from fdi.campaign.fits import fit_campaign
from fdi.sim.fitted import load_fitted
from fdi.sim.identification import fingerprint

SPEC = """
name = "intensity"
scenario = "arm2dof-nominal"
duration = 1.0
seed = 3
controllers = ["fuzzy_pid", "pid"]

[nominal]
runs = 2

[faults]
types = ["actuator_bias"]
joints = [2]
sizes = [0.2]
onset = [0.5, 0.5]
onsets = 1

[diagnosis]
model = "nominal"
calibration_runs = 1
detectors = ["threshold", "cusum"]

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


def _with_cache(folder: str, fn: Callable[..., Any], *args: Any) -> Any:
    os.environ["FDI_CACHE_DIR"] = folder
    return fn(*args)


class _OwnCacheWorkers(Executor):
    """Two local worker processes whose disk cache is a folder of their own.

    As a cluster's workers on other machines: nothing the parent cached reaches them.
    """

    def __init__(self, folder: Path) -> None:
        self._pool = local_executor(2)
        self._folder = str(folder)

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        return self._pool.submit(_with_cache, self._folder, fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)


def _entries(cache: Path) -> list[str]:
    folder = cache / "fits"
    return sorted(p.name for p in folder.iterdir()) if folder.is_dir() else []


def test_the_parent_fits_the_intensity_once_per_controller_and_the_workers_never(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = tmp_path / "intensity.toml"
    spec.write_text(SPEC)
    parent, workers = tmp_path / "parent-cache", tmp_path / "worker-cache"
    monkeypatch.setenv("FDI_CACHE_DIR", str(parent))  # cold
    out = tmp_path / "ds"
    pool = _OwnCacheWorkers(workers)
    try:
        result = run_campaign(spec, out, executor=pool, batch_size=1, progress=False)
    finally:
        pool.shutdown()
    assert result.ok == 6 and result.failed == 0  # 3 runs per controller, one run per task
    # one fit per controller kind, in the parent (its calibration's, on the fitted number);
    # none in the workers, whose cache stays cold (they would each fit, and cache, on a miss)
    assert len(_entries(parent)) == 2
    assert _entries(workers) == []
    intensity: dict[str, set[float]] = {}
    for run in fdi.datasets.open(out):
        scenario = run.metadata["scenario"]
        assert scenario["diagnosis"]["kalman"]["disturbance_intensity"] == "calibrated"
        q_d = run.metadata["fit"]["intensity"]
        intensity.setdefault(scenario["controller"]["kind"], set()).add(q_d)
    # the same number in every run of a controller: the model misses the arm's friction,
    # and the fit moves the intensity well off the exact model's 1e-3 (N m)^2/s
    assert sorted(intensity) == ["fuzzy_pid", "pid"]
    for values in intensity.values():
        assert len(values) == 1
        (q_d,) = values
        assert isinstance(q_d, float) and q_d > 0.01
    # ... and the parent's fits are those numbers
    fits = [load_fitted(parent / "fits" / e) for e in _entries(parent)]
    assert sorted(f.intensity for f in fits) == sorted(v for s in intensity.values() for v in s)


def test_each_controllers_runs_get_the_fit_of_their_controller(tmp_path: Path) -> None:
    spec = tmp_path / "intensity.toml"
    spec.write_text(SPEC)
    plan = make_plan(load_campaign(spec))
    fits = fit_campaign(plan)
    assert fits.plan.runs == plan.runs  # the scenarios keep "calibrated"
    by_fit: dict[str, set[float | tuple[float, ...] | None]] = {}
    for r in plan.runs:
        assert r.scenario.diagnosis.kalman.disturbance_intensity == "calibrated"
        q_d = fits.fitted[r.run_id].intensity
        assert isinstance(q_d, float) and q_d > 0
        by_fit.setdefault(fingerprint(r.scenario), set()).add(q_d)
    assert len(by_fit) == 2 and all(len(v) == 1 for v in by_fit.values())
    # a number is kept as it is
    numeric = make_plan(
        load_campaign(_write(tmp_path, SPEC.replace('"calibrated"', "0.5"), "numeric.toml"))
    )
    assert {f.intensity for f in fit_campaign(numeric).fitted.values()} == {0.5}


def _write(folder: Path, text: str, name: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path
