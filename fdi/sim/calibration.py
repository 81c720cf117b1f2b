"""A scenario's detector calibration: a saved set, or a fit on fault-free copies.

:class:`Calibrator` finds the calibration of each diagnosed scenario that
:func:`fdi.sim.fit.fit` hands it (with its model a file and its Kalman intensity
a number):

1. the set the scenario names (``diagnosis.calibration``), read once per file
   and checked against the scenario;
2. otherwise one fitted earlier in this call for the same :func:`fingerprint`
   (the scenarios of a family share the fit of the first of them);
3. otherwise a fit (:func:`fit_calibration`) on ``diagnosis.calibration_runs``
   fault-free copies of the scenario, simulated here in one batch. The copies take
   the length the fit needs (:func:`fitting_durations`): the scenario's, or longer
   when a detector finds too little fault-free data in them.

Fits are cached on disk as part of the scenario's whole fit (:class:`fdi.sim.fit.FitCache`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from fdi._config import to_dict
from fdi._version import __version__
from fdi.detect.calibration_set import CalibrationSet
from fdi.detect.registry import DETECTORS
from fdi.errors import ConfigError, ShortDataError
from fdi.monitor.spec import MODEL_IDENTIFIED, MODEL_NOMINAL
from fdi.monitor.wiring import calibrate_series
from fdi.robot import Robot
from fdi.scenario import Scenario
from fdi.sim.calibration_context import calibration_context
from fdi.sim.holdout import fault_free_outputs
from fdi.sim.identification import model_digest
from fdi.sim.prepare import RobotCache
from fdi.sim.true_arm import plant_record

__all__ = [
    "Calibrator",
    "calibration_context",
    "fault_free_outputs",
    "fingerprint",
    "fingerprint_parts",
    "fit_calibration",
    "fitting_durations",
    "sensor_model",
]


#: Length of the longer fault-free copies a detector fit retries on, s (the shipped
#: scenarios' 10 s, on which their ``calibration_runs`` copies hold enough data).
FIT_COPY_S = 10.0
#: Longest fault-free copy a fit tries, s.
FIT_COPY_MAX_S = 80.0
#: Diagnosis sections a fingerprint includes only when they differ from their defaults.
_OPTIONAL_SECTIONS = ("adaptation", "normalisation", "rebase", "tail", "training")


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
    diag_table.pop("compiled", None)  # the same numbers up to rounding: one calibration
    for name in _OPTIONAL_SECTIONS:  # left out at their defaults: older keys still hold
        if getattr(diag, name) == type(getattr(diag, name))():
            diag_table.pop(name, None)
    if diag.calibration_motions == "auto":
        diag_table.pop("calibration_motions", None)
    kinds = [DETECTORS.get(name) for name in diag.detector_names]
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


class Calibrator:
    """The calibration of each diagnosed scenario (see the module docstring).

    Args:
        robots: Robot cache to load through.

    Attributes:
        fits: Calibrations fitted (not read from a file) so far.
    """

    def __init__(self, robots: RobotCache) -> None:
        self.robots = robots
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
            self._fitted[fp] = fit_calibration(scenario, self.robots)
            self.fits += 1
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


def sensor_model(scenario: Scenario) -> dict[str, float]:
    """The noise and encoder numbers of the scenario's ``[sensors]``, as a calibration set records.

    Those the observers' noise model reads; the velocity source and the torque
    measurement are in the fit's fingerprint (the whole table).
    """
    spec = scenario.sensors
    return {
        name: float(getattr(spec, name))
        for name in ("position_noise_std", "velocity_noise_std", "encoder_counts_per_rev")
    }


def calibrate_copies(
    scenario: Scenario, nominal: Robot, series: Mapping[str, np.ndarray], source: str
) -> CalibrationSet:
    """Fit ``scenario``'s detectors on the outputs of its fault-free copies, with its context.

    Args:
        scenario: The scenario whose ``[diagnosis]`` is calibrated.
        nominal: Its nominal robot (name, joint names, nv).
        series: The copies' outputs, as :func:`fdi.monitor.wiring.calibrate_series` takes.
        source: What the copies were, recorded in the set.

    Raises:
        ShortDataError: If a detector finds too little data in ``series``.
    """
    cal = calibrate_series(
        scenario.diagnosis,
        series,
        dt=scenario.dt,
        robot=nominal.name,
        joint_names=tuple(nominal.joint_names),
        fingerprint=fingerprint(scenario),
        source=source,
        sensors=sensor_model(scenario),
    )
    return dataclasses.replace(cal, context=calibration_context(scenario, nominal.nv))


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
            return calibrate_copies(scenario, nominal, series, source)
        except ShortDataError as e:
            error = e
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
