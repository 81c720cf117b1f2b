"""A scenario's detector calibration: a saved set, a cached fit, or a fit on fault-free copies.

:class:`Calibrator` finds the calibration of each diagnosed scenario that
:func:`fdi.sim.prepare.prepare` hands it:

1. the set the scenario names (``diagnosis.calibration``), read once per file;
2. otherwise one fitted earlier in this call for the same :func:`fingerprint`
   (the scenarios of a family share the fit of the first of them), or one in
   the disk cache (:class:`CalibrationCache`) under its :func:`cache_key`;
3. otherwise a fit (:func:`fit_calibration`) on ``diagnosis.calibration_runs``
   fault-free copies of the scenario, simulated here in one batch and then
   written to the cache. The copies take the length the fit needs
   (:func:`fitting_durations`): the scenario's, or longer when a detector finds
   too little fault-free data in them.

The disk cache is a folder of ``<cache key>.toml`` sets: ``$FDI_CACHE_DIR``, else
``$XDG_CACHE_HOME/pin-fdi/calibrations``, else ``~/.cache/pin-fdi/calibrations``.
Files are written atomically; one that does not read is ignored with a warning
and refitted. ``cache=False`` (``--no-cache``) neither reads nor writes it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import warnings
from pathlib import Path
from typing import Any

from fdi._config import to_dict
from fdi._version import __version__
from fdi.detect.calibration_set import CalibrationSet
from fdi.detect.registry import detector_entry
from fdi.errors import ConfigError, FdiError, ShortDataError
from fdi.monitor.spec import MODEL_IDENTIFIED, MODEL_NOMINAL
from fdi.monitor.wiring import calibrate_series
from fdi.scenario import Scenario
from fdi.sim.calibration_context import calibration_context
from fdi.sim.calibration_kalman import IntensityFitter
from fdi.sim.disk_cache import CACHE_ENV, FileCache, default_cache_dir
from fdi.sim.holdout import fault_free_outputs, holdout_rates
from fdi.sim.identification import Identifier, ModelCache, model_digest
from fdi.sim.prepare import RobotCache
from fdi.sim.true_arm import plant_record

__all__ = [
    "CACHE_ENV",
    "CalibrationCache",
    "Calibrator",
    "cache_key",
    "calibrate_scenario",
    "calibration_context",
    "default_cache_dir",
    "fault_free_outputs",
    "fingerprint",
    "fingerprint_parts",
    "fit_calibration",
    "fitting_durations",
    "holdout_rates",
    "sensor_model",
]


#: Length of the longer fault-free copies a detector fit retries on, s (the shipped
#: scenarios' 10 s, on which their ``calibration_runs`` copies hold enough data).
FIT_COPY_S = 10.0
#: Longest fault-free copy a fit tries, s.
FIT_COPY_MAX_S = 80.0
#: Diagnosis sections a fingerprint includes only when they differ from their defaults.
_OPTIONAL_SECTIONS = ("adaptation", "normalisation", "rebase")


def fingerprint(scenario: Scenario) -> str:
    """Hash of everything a fitted calibration depends on (:func:`fingerprint_parts`).

    Not the seed: scenarios that differ only in it (and in their faults) share a
    calibration.
    """
    text = json.dumps(fingerprint_parts(scenario), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def fingerprint_parts(scenario: Scenario) -> dict[str, Any]:
    """Everything a fitted calibration depends on, as plain values :func:`fingerprint` hashes.

    That is the package version, the robot, trajectory (with its reference steps),
    controller, sensors, plant, time grid, the diagnosis settings other than the
    calibration file, the tolerance and the re-basing (with a model file's content hash
    for its path), and the classes of its detectors. The identification and the Kalman
    intensity fit read a subset of these (their settings are in ``diagnosis``).
    """
    model = scenario.diagnosis.model
    if model not in (MODEL_NOMINAL, MODEL_IDENTIFIED):  # a model file: its content, not its path
        model = f"sha256:{model_digest(model)}"
    diag = dataclasses.replace(
        scenario.diagnosis,
        calibration="",
        model=model,
        calibration_check=True,
        holdout_runs=0,
        tolerance=type(scenario.diagnosis.tolerance)(),
        rebase=type(scenario.diagnosis.rebase)(),
    )
    diag_table = to_dict(diag)
    for name in _OPTIONAL_SECTIONS:  # left out at their defaults: older keys still hold
        if getattr(diag, name) == type(getattr(diag, name))():
            diag_table.pop(name, None)
    kinds = [detector_entry(name) for name in diag.detector_names]
    parts = {
        "version": __version__,
        "robot": scenario.robot,
        "trajectory": to_dict(scenario.trajectory),
        "controller": to_dict(scenario.controller),
        "sensors": to_dict(scenario.sensors),
        "plant": plant_record(scenario),
        "dt": scenario.dt,
        "n_steps": scenario.n_steps,
        "relax_limits": scenario.relax_limits,
        "reference_steps": [
            to_dict(d) for d in scenario.disturbances if d.point.value == "reference"
        ],
        "diagnosis": diag_table,
        "detector_classes": [f"{e.detector.__module__}.{e.detector.__qualname__}" for e in kinds],
    }
    if scenario.robot_options != type(scenario.robot_options)():  # tool frame, locked joints
        parts["robot_options"] = to_dict(scenario.robot_options)
    return parts


def cache_key(scenario: Scenario) -> str:
    """Name of the scenario's fit in the disk cache: its :func:`fingerprint` and seed.

    The fault-free copies take seeds derived from the scenario's, so the fit
    depends on it too: a cached fit is exactly the one this scenario would make.
    """
    return f"{fingerprint(scenario)}-{scenario.seed:x}"


class CalibrationCache(FileCache):
    """Fitted calibration sets on disk, one ``<cache key>.toml`` each (:func:`cache_key`).

    Args:
        folder: The folder (default: :func:`default_cache_dir`, read when used).

    Attributes:
        hits: Sets read from the folder so far.
        writes: Sets written so far.
    """

    def __init__(self, folder: str | Path | None = None) -> None:
        super().__init__(folder, default_cache_dir)

    def get(self, key: str, fp: str) -> CalibrationSet | None:
        """The set cached under ``key`` for fingerprint ``fp``, or ``None``.

        ``None`` also for a file that does not read or records another
        fingerprint, with a warning (the caller refits and overwrites it).
        """
        path = self.path(key)
        if not path.is_file():
            return None
        try:
            cal = CalibrationSet.load(path)
        except (FdiError, OSError, ValueError) as e:
            warnings.warn(
                f"ignoring the unreadable cached calibration {path} ({e}); fitting it anew",
                RuntimeWarning,
                stacklevel=2,
            )
            return None
        if cal.fingerprint != fp:
            warnings.warn(
                f"ignoring the cached calibration {path}: it records fingerprint "
                f"{cal.fingerprint!r}; fitting it anew",
                RuntimeWarning,
                stacklevel=2,
            )
            return None
        self.hits += 1
        return cal

    def put(self, key: str, cal: CalibrationSet) -> Path | None:
        """Write ``cal`` under ``key`` (atomically); ``None`` if the folder is not writable."""
        try:
            path = cal.save(self.path(key))
        except OSError as e:
            warnings.warn(
                f"could not write the calibration cache {self.folder} ({e})",
                RuntimeWarning,
                stacklevel=2,
            )
            return None
        self.writes += 1
        return path


class Calibrator:
    """The calibration of each diagnosed scenario (see the module docstring).

    Args:
        robots: Robot cache to load through.
        cache: Disk cache of fitted sets; ``None`` neither reads nor writes one.

    Attributes:
        fits: Calibrations fitted (not found in a file or the cache) so far.
    """

    def __init__(self, robots: RobotCache, cache: CalibrationCache | None = None) -> None:
        self.robots = robots
        self.cache = cache
        self.fits = 0
        self._fitted: dict[str, CalibrationSet] = {}
        self._loaded: dict[tuple[str, int, int], CalibrationSet] = {}

    def __call__(self, scenario: Scenario) -> CalibrationSet:
        """The calibration of ``scenario``.

        Raises:
            ConfigError: A saved set that is missing, unreadable, or made for another
                robot, period or set of detectors.
        """
        nominal = self.robots(scenario.robot, options=scenario.robot_options)
        path = scenario.diagnosis.calibration
        if path:
            try:
                cal = self._load(Path(path))
            except ConfigError as e:
                raise ConfigError(
                    f"{e.detail} ({e.source})", key="diagnosis.calibration", source=scenario.name
                ) from e
            checked = scenario.diagnosis.calibration_check
            cal.check(
                scenario.diagnosis.detector_names,
                robot=nominal.name if checked else None,
                nv=nominal.nv,
                dt=scenario.dt,
                sensors=sensor_model(scenario) if checked else None,
                context=calibration_context(scenario, nominal.nv) if checked else None,
                source=scenario.name,
            )
            return cal
        fp = fingerprint(scenario)
        if fp not in self._fitted:
            key = cache_key(scenario)
            cached = self.cache.get(key, fp) if self.cache is not None else None
            if cached is not None and not _covers(cached, scenario, nominal.nv):
                warnings.warn(
                    f"ignoring the cached calibration {key}: it does not "
                    f"cover {scenario.name!r}; fitting it anew",
                    RuntimeWarning,
                    stacklevel=2,
                )
                cached = None
            if cached is None:
                cached = fit_calibration(scenario, self.robots)
                self.fits += 1
                if self.cache is not None:
                    self.cache.put(key, cached)
            self._fitted[fp] = cached
        return self._fitted[fp]

    def _load(self, path: Path) -> CalibrationSet:
        """A saved calibration set, read once per file version."""
        try:
            stat = path.stat()
        except OSError:
            return CalibrationSet.load(path)  # raises the file's error
        key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
        if key not in self._loaded:
            self._loaded[key] = CalibrationSet.load(path)
        return self._loaded[key]


def _covers(cal: CalibrationSet, scenario: Scenario, nv: int) -> bool:
    """Whether ``cal`` has every detector of ``scenario`` for its robot and period."""
    try:
        cal.check(
            scenario.diagnosis.detector_names,
            nv=nv,
            dt=scenario.dt,
            sensors=sensor_model(scenario),
            context=calibration_context(scenario, nv),
        )
    except ConfigError:
        return False
    return True


def sensor_model(scenario: Scenario) -> dict[str, float]:
    """The noise and encoder numbers of the scenario's ``[sensors]``, as a calibration set records.

    Those the observers' noise model reads; the velocity source and the torque
    measurement are in the calibration cache's key (the whole table).
    """
    spec = scenario.sensors
    return {
        name: float(getattr(spec, name))
        for name in ("position_noise_std", "velocity_noise_std", "encoder_counts_per_rev")
    }


def fit_calibration(scenario: Scenario, robots: RobotCache) -> CalibrationSet:
    """Fit ``scenario``'s detectors on ``diagnosis.calibration_runs`` fault-free copies of it.

    See :func:`fault_free_outputs` for the copies.

    Raises:
        ConfigError: If every copy diverged.
    """
    spec = scenario.diagnosis
    nominal = robots(scenario.robot, options=scenario.robot_options)
    for length in fitting_durations(scenario):
        series, _, source = fault_free_outputs(
            scenario, robots, spec.calibration_runs, duration=length
        )
        try:
            cal = calibrate_series(
                spec,
                series,
                dt=scenario.dt,
                robot=nominal.name,
                joint_names=tuple(nominal.joint_names),
                fingerprint=fingerprint(scenario),
                source=source,
                sensors=sensor_model(scenario),
            )
        except ShortDataError as e:
            error = e
            continue
        return dataclasses.replace(cal, context=calibration_context(scenario, nominal.nv))
    raise ShortDataError(
        f"{error.detail} (on copies of up to {length:g} s each)", key=error.key, source=error.source
    ) from error


def fitting_durations(scenario: Scenario) -> list[float]:
    """Lengths of the fault-free copies a fit tries, s, until one holds enough data.

    The scenario's duration first (the copies are then the runs' fault-free twins);
    when a detector's fit finds too few excursions there, copies of
    ``max(2 d, FIT_COPY_S)``, doubling up to :data:`FIT_COPY_MAX_S`, each a whole
    number of steps. A fit's result depends only on the scenario, so a cached
    one is the same fit.
    """
    dt = scenario.dt
    lengths = [scenario.duration]
    while lengths[-1] < FIT_COPY_MAX_S:
        nxt = min(max(2.0 * lengths[-1], FIT_COPY_S), FIT_COPY_MAX_S)
        lengths.append(round(math.ceil(nxt / dt - 1e-9) * dt, 9))
    return lengths


def calibrate_scenario(
    scenario: Scenario | str, runs: int | None = None, *, cache: bool = True
) -> CalibrationSet:
    """Fit a scenario's detectors on fault-free copies of it (or take the cached fit).

    Args:
        scenario: A :class:`fdi.Scenario`, or a shipped scenario name or path.
        runs: Fault-free runs (default: the scenario's ``diagnosis.calibration_runs``).
        cache: Read and write the disk cache (:class:`CalibrationCache`); ``False`` refits.
    """
    s = scenario if isinstance(scenario, Scenario) else Scenario.load(str(scenario))
    diag = dataclasses.replace(s.diagnosis, calibration="")
    if runs is not None:
        diag = dataclasses.replace(diag, calibration_runs=runs)
    robots = RobotCache()
    # the identifier owns the model's file while the set is fitted (a temporary
    # folder without a cache, removed when the identifier goes)
    identifier = Identifier(robots, ModelCache() if cache else None)
    s = identifier(s.replace(diagnosis=diag))
    s = IntensityFitter(robots, use_cache=cache)(s)
    cal = Calibrator(robots, CalibrationCache() if cache else None)(s)
    del identifier
    return cal
