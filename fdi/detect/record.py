"""A calibrated detector and its file: configuration, noise model, and the data it came from.

A :class:`Calibration` is what :func:`fdi.detect.fitting.calibrate` returns;
:meth:`Calibration.save` writes it as TOML or JSON and :meth:`Calibration.load`
reads it back for a later run, refusing a calibration made for another robot,
joint count or sampling period. The file holds::

    format = "pin-fdi-calibration"         # the one format of calibration files
    version = 2
    scope = "detector"                     # one detector ("set": fdi.detect.calibration_set)
    robot = "arm2dof"
    nv = 2
    joint_names = ["shoulder", "elbow"]
    method = "theory"
    false_alarms_per_hour = 1.0

    [detector]      # kind and settings, with the calibrated threshold
    [noise]         # offset and scale per channel
    [target]        # what the calibration aimed for
    [data]          # the fault-free data and what the detector did on it
    [sensors]       # the sensor model of the runs (optional)
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fdi import _toml
from fdi._config import drop_none, from_dict, read_toml, to_dict
from fdi._output import write_text
from fdi.detect.arl import ArlMethod
from fdi.detect.base import BatchDetector
from fdi.detect.factory import (
    DetectorConfig,
    detector_config_from_dict,
    detector_config_to_dict,
)
from fdi.detect.noise import NoiseModel
from fdi.detect.registry import make_detector
from fdi.detect.tail import TailSpec
from fdi.errors import ConfigError
from fdi.sensors import SensorSpec

__all__ = [
    "FORMAT",
    "LEGACY_FORMAT",
    "VERSION",
    "Calibration",
    "CalibrationData",
    "CalibrationMethod",
    "CalibrationTarget",
]

#: The ``format`` entry of every calibration file (one detector, or a set of them).
FORMAT = "pin-fdi-calibration"
#: The file version this toolkit writes and reads.
VERSION = 2
#: The ``format`` and ``version`` single-detector files were written with before the
#: calibration files shared one format name (read, never written).
LEGACY_FORMAT = ("pin-fdi detector calibration", 1)


class CalibrationMethod(enum.Enum):
    """How the threshold is chosen."""

    #: Theory when it exists and the data agree with it, empirical otherwise.
    AUTO = "auto"
    #: The closed form or numerical false-alarm rate of i.i.d. Gaussian (or χ²) input.
    THEORY = "theory"
    #: From the fault-free data: each channel's threshold where the data hold the
    #: target's alarms (a target method; as a result, no channel was extrapolated).
    EMPIRICAL = "empirical"
    #: A result only: the data held too few alarms at the target on some channel, whose
    #: threshold comes from an exponential tail fit extrapolated beyond the data.
    TAIL = "tail"


@dataclass(frozen=True)
class CalibrationTarget:
    """What the calibration aims for.

    Attributes:
        false_alarms_per_hour: Target ``λ``: expected false alarms per hour of
            operation of one run, summed over its channels, > 0.
        method: Theory, empirical, or automatic choice.
        safety_factor: An explicit margin on an empirical threshold, >= 1: the
            threshold is this times the fitted one (its predicted rate is the raised
            threshold's). 1, the default, sets the threshold for the target itself.
        robust: Fit the noise with the median and MAD rather than mean and std.
        max_autocorrelation: Largest ``|ρ₁|`` of the normalised series for which
            ``auto`` trusts the theory (which assumes white input), in [0, 1).
        tail_quantile: Quantile of the statistic above which excursions are
            counted for the empirical fit, in (0, 1).
        min_count: Alarms per channel the data must hold at the target for a
            threshold set from the data alone, without a tail fit, >= 1.
        arl_method: How the CUSUM's in-control ARL is computed for the theory
            threshold (Siegmund's approximation or the integral equation).
        tail: The tail fit's fewest peaks and margin (:class:`~fdi.detect.tail.TailSpec`).
    """

    false_alarms_per_hour: float = 1.0
    method: CalibrationMethod = CalibrationMethod.AUTO
    safety_factor: float = 1.0
    robust: bool = True
    max_autocorrelation: float = 0.1
    tail_quantile: float = 0.99
    arl_method: ArlMethod = ArlMethod.INTEGRAL
    min_count: int = 10
    tail: TailSpec = dataclasses.field(default_factory=TailSpec)

    def __post_init__(self) -> None:
        lam = self.false_alarms_per_hour
        if not (math.isfinite(lam) and lam > 0):
            raise ConfigError(
                f"must be finite and > 0 per hour, got {lam}", key="false_alarms_per_hour"
            )
        if not (math.isfinite(self.safety_factor) and self.safety_factor >= 1):
            raise ConfigError(f"must be >= 1, got {self.safety_factor}", key="safety_factor")
        if not 0 <= self.max_autocorrelation < 1:
            raise ConfigError(
                f"must be in [0, 1), got {self.max_autocorrelation}", key="max_autocorrelation"
            )
        if not 0 < self.tail_quantile < 1:
            raise ConfigError(f"must be in (0, 1), got {self.tail_quantile}", key="tail_quantile")
        if self.min_count < 1:
            raise ConfigError(f"must be >= 1, got {self.min_count}", key="min_count")


@dataclass(frozen=True)
class CalibrationData:
    """The fault-free data a calibration came from, and what the detector did on it.

    Attributes:
        source: Free description of the data (files, scenario, seeds).
        dt: Sampling period, s.
        n_samples: Samples per run.
        n_runs: Runs in the batch.
        hours: Total fault-free operation, ``n_samples · n_runs · dt / 3600``, h.
        autocorrelation: Lag-1 autocorrelation ``ρ₁`` of each normalised channel.
        max_statistic: Largest decision statistic over the data (infinite threshold).
        alarms: Alarm onsets of the calibrated detector on the data itself.
        tail_level: Tail fit: the largest level ``u₂`` of an exponential tail over
            the channels (log-likelihood scale), or ``None``.
        tail_scale: Tail fit: the largest mean excess ``β`` over the channels, or ``None``.
        excursions: Empirical fit: excursions above the ``tail_quantile`` level,
            summed over the channels, or ``None``.
        channel_rates: Empirical fit: predicted alarms per hour of each channel.
        extrapolation: Empirical fit: decades of rate each channel's tail fit
            extrapolates beyond the data (0: its threshold comes from the data).
        hours_needed: Empirical fit: fault-free hours that would hold ``min_count``
            alarms per channel at the target, so that no channel extrapolates.
        holdout_alarms: Alarm onsets on held-out fault-free runs (other noise
            seeds than the data), or ``None`` if not checked.
        holdout_hours: Fault-free operation of the held-out runs, h, or ``None``.
    """

    dt: float
    n_samples: int
    n_runs: int
    hours: float
    autocorrelation: tuple[float, ...]
    max_statistic: float
    alarms: int
    source: str = ""
    tail_level: float | None = None
    tail_scale: float | None = None
    excursions: int | None = None
    channel_rates: tuple[float, ...] | None = None
    extrapolation: tuple[float, ...] | None = None
    hours_needed: float | None = None
    holdout_alarms: int | None = None
    holdout_hours: float | None = None


@dataclass(frozen=True)
class Calibration:
    """A calibrated detector: configuration, noise model, and where they came from.

    Attributes:
        detector: The detector configuration with its calibrated threshold.
        noise: The input normalisation fitted on the data.
        method: ``theory`` or ``empirical``: the method that set the threshold.
        false_alarms_per_hour: Predicted false alarms per run-hour at this threshold.
        target: The calibration target.
        data: The data it came from.
        robot: Robot name the data came from (checked by :meth:`load`).
        joint_names: Name of each channel's joint (may be empty).
        sensors: Sensor model of the runs the data came from.
    """

    detector: DetectorConfig
    noise: NoiseModel
    method: CalibrationMethod
    false_alarms_per_hour: float
    target: CalibrationTarget
    data: CalibrationData
    robot: str = ""
    joint_names: tuple[str, ...] = ()
    sensors: SensorSpec | None = None

    @property
    def nv(self) -> int:
        """Number of channels."""
        return self.noise.nv

    def make_detector(self, *, name: str | None = None) -> BatchDetector:
        """The calibrated detector, ready for :meth:`~fdi.detect.base.BatchDetector.reset`."""
        return make_detector(self.detector, noise=self.noise, dt=self.data.dt, name=name)

    def check(
        self,
        *,
        robot: str | None = None,
        nv: int | None = None,
        dt: float | None = None,
        source: str = "",
    ) -> None:
        """Check that the calibration fits a run of ``robot`` with ``nv`` channels at ``dt``.

        Raises:
            ConfigError: Naming both robots and channel counts, or both periods.
        """
        if (robot is not None and robot != self.robot) or (nv is not None and nv != self.nv):
            raise ConfigError(
                f"calibration made for robot {self.robot!r} with {self.nv} joints cannot be "
                f"used for robot {robot if robot is not None else self.robot!r} with "
                f"{nv if nv is not None else self.nv} joints; calibrate on fault-free runs of "
                "that robot",
                source=source,
            )
        if dt is not None and not math.isclose(dt, self.data.dt, rel_tol=1e-9):
            raise ConfigError(
                f"calibration made at dt = {self.data.dt} s cannot be used at dt = {dt} s",
                source=source,
            )

    def to_dict(self) -> dict[str, Any]:
        """The calibration as plain TOML/JSON values (see :meth:`from_dict`)."""
        out: dict[str, Any] = {
            "format": FORMAT,
            "version": VERSION,
            "scope": "detector",
            "robot": self.robot,
            "nv": self.nv,
            "joint_names": list(self.joint_names),
            "method": self.method.value,
            "false_alarms_per_hour": self.false_alarms_per_hour,
            "detector": detector_config_to_dict(self.detector),
            "noise": to_dict(self.noise),
            "target": to_dict(self.target),
            "data": drop_none(to_dict(self.data)),
        }
        if self.sensors is not None:
            out["sensors"] = to_dict(self.sensors)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "<dict>") -> Calibration:
        """Rebuild a calibration from :meth:`to_dict` values.

        Raises:
            ConfigError: On a file of another format or version, or a bad entry.
        """
        check_format(data, "detector", "a detector calibration", source, legacy=LEGACY_FORMAT)
        for key in ("detector", "noise", "target", "data"):
            if not isinstance(data.get(key), dict):
                raise ConfigError("required table is missing", key=key, source=source)
        unknown = sorted(
            set(data)
            - {*(f.name for f in dataclasses.fields(cls)), "format", "version", "scope", "nv"}
        )
        if unknown:
            raise ConfigError(f"unknown key {unknown[0]!r}", key=unknown[0], source=source)
        cal = cls(
            detector=detector_config_from_dict(data["detector"], key="detector", source=source),
            noise=from_dict(NoiseModel, data["noise"], key="noise", source=source),
            method=_method(data.get("method"), source),
            false_alarms_per_hour=float(data.get("false_alarms_per_hour", math.nan)),
            target=from_dict(CalibrationTarget, data["target"], key="target", source=source),
            data=from_dict(CalibrationData, data["data"], key="data", source=source),
            robot=str(data.get("robot", "")),
            joint_names=tuple(data.get("joint_names", ())),
            sensors=_sensors(data, source),
        )
        if data.get("nv", cal.nv) != cal.nv:
            raise ConfigError(
                f"says {data['nv']} joints but its noise model has {cal.nv}",
                key="nv",
                source=source,
            )
        return cal

    def save(self, path: str | Path) -> Path:
        """Write the calibration to ``path``: TOML for ``.toml``, JSON for ``.json``.

        Raises:
            ValueError: For another file extension.
        """
        p = Path(path)
        if p.suffix == ".toml":
            text = _toml.dumps(skip_none=True, table=self.to_dict())
        elif p.suffix == ".json":
            text = json.dumps(self.to_dict(), indent=2) + "\n"
        else:
            raise ValueError(f"calibration file must end in .toml or .json, got {p.name!r}")
        return write_text(p, text)

    @classmethod
    def load(
        cls,
        path: str | Path,
        *,
        robot: str | None = None,
        nv: int | None = None,
        dt: float | None = None,
    ) -> Calibration:
        """Read a calibration file and check it fits the run (see :meth:`check`).

        Raises:
            ConfigError: On a missing or unreadable file, a bad entry, or a
                calibration made for another robot, joint count or period.
        """
        p = Path(path)
        if p.suffix == ".json":
            try:
                data = json.loads(p.read_text(encoding="utf-8"))
            except FileNotFoundError as e:
                raise ConfigError("file not found", source=str(p)) from e
            except json.JSONDecodeError as e:
                raise ConfigError(f"invalid JSON: {e}", source=str(p)) from e
        else:
            data = read_toml(p)
        cal = cls.from_dict(data, source=str(p))
        cal.check(robot=robot, nv=nv, dt=dt, source=str(p))
        return cal


def check_format(
    data: Mapping[str, Any],
    scope: str,
    what: str,
    source: str,
    *,
    legacy: tuple[str, int] | None = None,
) -> None:
    """Check a saved table's ``format``, ``version`` and ``scope`` entries.

    Args:
        data: The table.
        scope: The content expected: ``"detector"`` or ``"set"``.
        what: What the file should be, for the message.
        source: File name, for the message.
        legacy: The ``(format, version)`` this content had before, also accepted.

    Raises:
        ConfigError: Naming the key, what the file is not, and the expected value.
    """
    if legacy is not None and (data.get("format"), data.get("version")) == legacy:
        return
    if data.get("format") != FORMAT:
        raise ConfigError(
            f"not {what} (format {data.get('format')!r}, expected {FORMAT!r})",
            key="format",
            source=source,
        )
    if data.get("version") != VERSION:
        raise ConfigError(
            f"unsupported version {data.get('version')!r}; this toolkit reads {VERSION}",
            key="version",
            source=source,
        )
    if data.get("scope") != scope:
        raise ConfigError(
            f"not {what} (scope {data.get('scope')!r}, expected {scope!r})",
            key="scope",
            source=source,
        )


def _method(value: Any, source: str) -> CalibrationMethod:
    valid = (CalibrationMethod.THEORY, CalibrationMethod.EMPIRICAL, CalibrationMethod.TAIL)
    for m in valid:
        if value == m.value:
            return m
    raise ConfigError(
        f"unknown value {value!r}; valid: {', '.join(repr(m.value) for m in valid)}",
        key="method",
        source=source,
    )


def _sensors(data: Mapping[str, Any], source: str) -> SensorSpec | None:
    if "sensors" not in data:
        return None
    return from_dict(SensorSpec, data["sensors"], key="sensors", source=source)
