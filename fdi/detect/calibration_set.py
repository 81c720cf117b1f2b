"""The detector calibrations of one scenario family as one saved set.

A :class:`CalibrationSet` holds every detector's :class:`~fdi.detect.record.Calibration`
with the fingerprint of the scenario parts it depends on;
:meth:`CalibrationSet.save` writes one TOML file in the calibration format
(:data:`~fdi.detect.record.FORMAT`, ``scope = "set"``)::

    format = "pin-fdi-calibration"
    version = 2
    scope = "set"
    robot = "arm2dof"
    dt = 0.001
    fingerprint = "3f9a..."

    [detectors.cusum]          # one detector calibration table (scope "detector") each
    ...

Fitting a set on a diagnosis's observer series is
:func:`fdi.monitor.wiring.calibrate_series`; fitting it on fault-free copies of
a scenario is :func:`fdi.sim.fit.calibrate_scenario`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fdi import _toml
from fdi._config import read_toml
from fdi._output import write_text
from fdi.detect.record import FORMAT, VERSION, Calibration, check_format
from fdi.errors import ConfigError

__all__ = ["LEGACY_FORMAT", "CalibrationSet", "first_difference"]

#: The ``format`` entry sets were written with before the calibration files shared
#: one format name (read, never written).
LEGACY_FORMAT = ("pin-fdi-calibration-set", 1)


@dataclass(frozen=True)
class CalibrationSet:
    """Calibrated detectors of one scenario family.

    Attributes:
        robot: Robot name.
        dt: Control period, s.
        nv: Joints.
        fingerprint: Fingerprint of the scenario family it was fitted for
            (:func:`fdi.sim.calibration.fingerprint`).
        detectors: Detector name -> its calibration.
        sensors: The sensor model of the fault-free runs it was fitted on (the
            ``[sensors]`` table: noise standard deviations, encoder counts); empty
            in sets saved before it was recorded.
        context: The rest of the scenario its thresholds hold for, as plain
            values by name (``plant``: the simulated arm's table; ``diagnosis``:
            the observers' model and settings and each detector's settings; see
            :func:`fdi.sim.calibration.calibration_context`); empty in sets saved
            before it was recorded.
    """

    robot: str
    dt: float
    nv: int
    fingerprint: str
    detectors: Mapping[str, Calibration]
    sensors: Mapping[str, float] = field(default_factory=dict)
    context: Mapping[str, Any] = field(default_factory=dict)

    def run_settings(self, names: Sequence[str]) -> dict[str, dict[str, Any]]:
        """What a run log records of each named detector, as calibrated.

        Per detector: what it watches, its statistic's name and unit (the detector
        table), the threshold, input offset and scale per channel (it alarms when its
        statistic on ``z = (x - offset) / scale`` exceeds the threshold), the target
        false alarms per hour, and the calibration that replays it
        (:mod:`fdi.analysis.replay`).
        """
        from fdi.detect.registry import DETECTORS

        out = {}
        for name in names:
            cal = self.detectors[name]
            det = cal.make_detector(name=name)
            det.reset(1, cal.nv)
            entry = DETECTORS.get(name)
            out[name] = {
                "watches": list(entry.watches),
                "statistic": entry.statistic,
                "unit": entry.unit,
                "threshold": [float(x) for x in det.threshold],
                "offset": list(cal.noise.offset),
                "scale": list(cal.noise.scale),
                "false_alarms_per_hour": cal.false_alarms_per_hour,
                "calibration": cal.to_dict(),
            }
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain TOML/JSON values (see :meth:`from_dict`)."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "scope": "set",
            "robot": self.robot,
            "dt": self.dt,
            "nv": self.nv,
            "fingerprint": self.fingerprint,
            "sensors": dict(self.sensors),
            "context": dict(self.context),
            "detectors": {name: c.to_dict() for name, c in self.detectors.items()},
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "<dict>") -> CalibrationSet:
        """Rebuild a set from :meth:`to_dict` values (or a set of the legacy format).

        Raises:
            ConfigError: On another format, version or scope, or a bad detector table.
        """
        check_format(data, "set", "a calibration set", source, legacy=LEGACY_FORMAT)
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
            sensors=_sensors(data.get("sensors", {}), source),
            context=_context(data.get("context", {}), source),
        )

    def save(self, path: str | Path) -> Path:
        """Write the set to a TOML file, atomically (a reader never sees half a file).

        Returns:
            The path.
        """
        return write_text(path, _toml.dumps(skip_none=True, table=self.to_dict()))

    @classmethod
    def load(cls, path: str | Path) -> CalibrationSet:
        """Read a set written by :meth:`save`.

        Raises:
            ConfigError: On a missing or unreadable file or a bad entry, naming the file.
        """
        return cls.from_dict(read_toml(Path(path)), source=str(path))

    def check(
        self,
        detectors: Sequence[str],
        *,
        robot: str | None = None,
        nv: int,
        dt: float,
        sensors: Mapping[str, float] | None = None,
        context: Mapping[str, Any] | None = None,
        key: str = "diagnosis.calibration",
        source: str = "",
    ) -> None:
        """Check that the set covers ``detectors`` on a robot of ``nv`` joints at ``dt``.

        With ``sensors`` (the scenario's ``[sensors]`` table as plain values), also that
        the set was fitted under that sensor model: thresholds fitted on other noise
        levels or another encoder do not hold their false-alarm rate. With ``context``
        (the scenario's :attr:`context`), also that every entry the set recorded has
        the scenario's value (another arm, model or detector setting changes the
        fault-free residuals). A set saved without them passes those parts.

        Raises:
            ConfigError: Naming the key, the set's robot, period and detectors, or the
                entry that differs with both values.
        """
        other_robot = bool(self.robot and robot and self.robot != robot)
        if other_robot or self.nv != nv or not math.isclose(self.dt, dt, rel_tol=1e-9):
            raise ConfigError(
                f"calibration set for {self.robot!r} ({self.nv} joints, dt = {self.dt} s) does "
                f"not fit robot {robot!r} with {nv} joints at dt = {dt} s",
                key=key,
                source=source,
            )
        for name, want in (sensors or {}).items():
            have = self.sensors.get(name)
            if have is not None and not math.isclose(have, float(want), rel_tol=1e-9):
                raise ConfigError(
                    f"calibration set was fitted with sensors.{name} = {have:g}, the scenario "
                    f"has {float(want):g}; its thresholds do not hold on another sensor model "
                    "(fit a set for this one: fdi calibrate SCENARIO --out FILE)",
                    key=key,
                    source=source,
                )
        if context and self.context:
            diff = first_difference(self.context, context)
            if diff is not None:
                where, have, want = diff
                raise ConfigError(
                    f"calibration set was fitted with {where} = {have!r}, the scenario has "
                    f"{want!r}; its thresholds do not hold there (fit a set for this "
                    "scenario: fdi calibrate SCENARIO --out FILE, or use it anyway: "
                    "fdi run --calibration-any, diagnosis.calibration_check = false)",
                    key=key,
                    source=source,
                )
        missing = [d for d in detectors if d not in self.detectors]
        if missing:
            raise ConfigError(
                f"calibration set has no detector {missing[0]!r}; it has "
                f"{', '.join(sorted(self.detectors))}",
                key=key,
                source=source,
            )


def _sensors(table: Any, source: str) -> dict[str, float]:
    """The ``sensors`` table of a saved set: names -> numbers."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"must be a table, got {table!r}", key="sensors", source=source)
    out = {}
    for name, value in table.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(
                f"must be a number, got {value!r}", key=f"sensors.{name}", source=source
            )
        out[str(name)] = float(value)
    return out


def _context(table: Any, source: str) -> dict[str, Any]:
    """The ``context`` table of a saved set."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"must be a table, got {table!r}", key="context", source=source)
    return dict(table)


def first_difference(
    have: Mapping[str, Any], want: Mapping[str, Any], prefix: str = ""
) -> tuple[str, Any, Any] | None:
    """The first entry of ``have`` whose value in ``want`` differs: its dotted path and both.

    Tables compare entry by entry (an entry one side lacks counts as ``None``, which a
    saved file leaves out), numbers to a relative 1e-9, arrays element-wise.
    """
    for name in sorted(set(have) | set(want)):
        a, b = have.get(name), want.get(name)
        path = f"{prefix}{name}"
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            inner = first_difference(a, b, f"{path}.")
            if inner is not None:
                return inner
        elif not _same(a, b):
            return path, a, b
    return None


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b or a == b
    if isinstance(a, int | float) and isinstance(b, int | float):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=0.0) or (
            math.isnan(float(a)) and math.isnan(float(b))
        )
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, Mapping) or isinstance(b, Mapping):
        return first_difference(dict(a or {}), dict(b or {})) is None
    return bool(a == b)
