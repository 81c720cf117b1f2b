"""A scenario's detector calibrations as one set: fitted on fault-free runs, saved, reused.

:func:`calibrate_series` fits every detector of a :class:`DiagnosisSpec` on the
observer series of fault-free runs (the momentum residual for the residual
detectors, the Kalman NIS for the χ² test) to the spec's false-alarm target.
A :class:`CalibrationSet` holds the result with the fingerprint of the scenario
parts it depends on; :meth:`CalibrationSet.save` writes one TOML file::

    format = "pin-fdi-calibration-set"
    version = 1
    robot = "arm2dof"
    dt = 0.001
    fingerprint = "3f9a..."

    [detectors.cusum]          # one fdi.detect.Calibration table per detector
    ...

The residual detectors are fitted on ``2 nv`` channels: the momentum residual
(N·m) and the kinematic consistency residual (rad/s) of each joint (see
:mod:`fdi.monitor.pipeline`). The first ``warmup`` seconds of each run (five
observer time constants, while the observers converge from their initial state)
are left out of the fit, and the loop's detectors watch only from then on.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fdi._config import read_toml, to_dict
from fdi.detect import _toml
from fdi.detect.calibrate import calibrate
from fdi.detect.calibration import Calibration, CalibrationTarget, check_format
from fdi.detect.chi2 import Chi2Config
from fdi.detect.cusum import CusumConfig
from fdi.detect.factory import DetectorConfig
from fdi.detect.glr import GlrConfig
from fdi.detect.threshold import ThresholdConfig
from fdi.errors import ConfigError
from fdi.monitor.spec import DiagnosisSpec

if TYPE_CHECKING:
    from fdi.scenario import Scenario

__all__ = [
    "FORMAT",
    "CalibrationSet",
    "calibrate_series",
    "detector_config",
    "fingerprint",
    "warmup_steps",
]

FORMAT = "pin-fdi-calibration-set"
VERSION = 1


def warmup_steps(spec: DiagnosisSpec, dt: float) -> int:
    """Steps before the detectors watch: five momentum-observer time constants ``5 / K``."""
    return int(math.ceil(5.0 / spec.momentum_gain / dt))


def detector_config(name: str, spec: DiagnosisSpec, nv: int) -> DetectorConfig:
    """The uncalibrated configuration of detector ``name`` (its threshold is fitted later).

    The residual detectors work on the residual normalised to its fault-free
    standard deviation: the threshold test on ``|z|``, CUSUM tuned for a shift of
    4 standard deviations, GLR over 30 samples; the χ² test sums ``chi2_window``
    NIS samples of ``nv`` degrees of freedom each.
    """
    if name == "threshold":
        return ThresholdConfig(debounce=3)
    if name == "cusum":
        return CusumConfig(shift=4.0)
    if name == "glr":
        return GlrConfig(window=30)
    if name == "chi2":
        return Chi2Config(dof=nv, window=spec.chi2_window)
    raise ConfigError(f"unknown detector {name!r}", key="detectors")


def fingerprint(scenario: Scenario) -> str:
    """Hash of what a calibration depends on.

    That is the robot, trajectory (with its reference steps), controller, sensors,
    plant, time grid and the diagnosis settings other than the calibration file and the tolerance.
    """
    diag = replace(
        scenario.diagnosis,
        calibration="",
        tolerance=type(scenario.diagnosis.tolerance)(),
    )
    parts = {
        "robot": scenario.robot,
        "trajectory": to_dict(scenario.trajectory),
        "controller": to_dict(scenario.controller),
        "sensors": to_dict(scenario.sensors),
        "plant": to_dict(scenario.plant),
        "dt": scenario.dt,
        "n_steps": scenario.n_steps,
        "relax_limits": scenario.relax_limits,
        "reference_steps": [
            to_dict(d) for d in scenario.disturbances if d.point.value == "reference"
        ],
        "diagnosis": to_dict(diag),
    }
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class CalibrationSet:
    """Calibrated detectors of one scenario family.

    Attributes:
        robot: Robot name.
        dt: Control period, s.
        nv: Joints.
        fingerprint: :func:`fingerprint` of the scenario it was fitted for.
        detectors: Detector name -> its calibration.
    """

    robot: str
    dt: float
    nv: int
    fingerprint: str
    detectors: Mapping[str, Calibration]

    def to_dict(self) -> dict[str, Any]:
        """Plain TOML/JSON values (see :meth:`from_dict`)."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "robot": self.robot,
            "dt": self.dt,
            "nv": self.nv,
            "fingerprint": self.fingerprint,
            "detectors": {name: c.to_dict() for name, c in self.detectors.items()},
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "<dict>") -> CalibrationSet:
        """Rebuild a set from :meth:`to_dict` values.

        Raises:
            ConfigError: On another format or version, or a bad detector table.
        """
        check_format(data, FORMAT, VERSION, "a calibration set", source)
        tables = data.get("detectors")
        if not isinstance(tables, Mapping) or not tables:
            raise ConfigError("required table is missing or empty", key="detectors", source=source)
        detectors = {}
        for name, table in tables.items():
            try:
                detectors[name] = Calibration.from_dict(dict(table), source=source)
            except ConfigError as e:
                raise ConfigError(e.detail, key=f"detectors.{name}.{e.key}", source=source) from e
        return cls(
            robot=str(data.get("robot", "")),
            dt=float(data.get("dt", math.nan)),
            nv=int(data.get("nv", 0)),
            fingerprint=str(data.get("fingerprint", "")),
            detectors=detectors,
        )

    def save(self, path: str | Path) -> Path:
        """Write the set to a TOML file; returns the path."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(_toml.dumps(self.to_dict()), encoding="utf-8")
        return p

    @classmethod
    def load(cls, path: str | Path) -> CalibrationSet:
        """Read a set written by :meth:`save`.

        Raises:
            ConfigError: On a missing or unreadable file or a bad entry, naming the file.
        """
        return cls.from_dict(read_toml(Path(path)), source=str(path))

    def check(self, scenario: Scenario, nv: int, *, key: str = "diagnosis.calibration") -> None:
        """Check that the set covers ``scenario``'s detectors on its robot and period.

        Raises:
            ConfigError: Naming the scenario key, the set's robot, period and detectors.
        """
        source = scenario.name
        if self.nv != nv or not math.isclose(self.dt, scenario.dt, rel_tol=1e-9):
            raise ConfigError(
                f"calibration set for {self.robot!r} ({self.nv} joints, dt = {self.dt} s) does "
                f"not fit robot {scenario.robot!r} with {nv} joints at dt = {scenario.dt} s",
                key=key,
                source=source,
            )
        missing = [d for d in scenario.diagnosis.detectors if d not in self.detectors]
        if missing:
            raise ConfigError(
                f"calibration set has no detector {missing[0]!r}; it has "
                f"{', '.join(sorted(self.detectors))}",
                key=key,
                source=source,
            )


def calibrate_series(
    spec: DiagnosisSpec,
    residual: np.ndarray,
    consistency: np.ndarray,
    nis: np.ndarray,
    *,
    dt: float,
    robot: str,
    joint_names: tuple[str, ...],
    fingerprint: str,
    source: str = "",
) -> CalibrationSet:
    """Fit every detector of ``spec`` on fault-free observer series.

    Args:
        spec: The diagnosis settings.
        residual: Momentum residual ``(n, B, nv)``, N·m, from fault-free runs.
        consistency: Kinematic consistency residual ``(n, B, nv)``, rad/s.
        nis: Kalman NIS ``(n, B)``.
        dt: Control period, s.
        robot: Robot name.
        joint_names: Name of each joint.
        fingerprint: The scenario family's :func:`fingerprint`.
        source: Description of the runs, recorded.
    """
    k0 = warmup_steps(spec, dt)
    if residual.shape[0] <= k0 + 10:
        raise ConfigError(
            f"runs of {residual.shape[0]} steps are too short to calibrate after the "
            f"{k0}-step observer warm-up",
            key="duration",
        )
    nv = residual.shape[2]
    stacked = np.concatenate([residual[k0:], consistency[k0:]], axis=2)
    names = (*joint_names, *(f"{j}/consistency" for j in joint_names))
    target = CalibrationTarget(false_alarms_per_hour=spec.false_alarms_per_hour)
    detectors = {}
    for name in spec.detectors:
        config = detector_config(name, spec, nv)
        series = nis[k0:, :, None] if name == "chi2" else stacked
        detectors[name] = calibrate(
            series,
            config,
            dt=dt,
            target=target,
            robot=robot,
            joint_names=("all",) if name == "chi2" else names,
            source=source,
        )
    return CalibrationSet(robot=robot, dt=dt, nv=nv, fingerprint=fingerprint, detectors=detectors)
