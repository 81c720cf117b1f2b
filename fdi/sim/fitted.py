"""What a scenario's diagnosis needs before it runs, as one object and one file.

A :class:`Fitted` holds the observers' model (an identified model, or ``None``
for the robot's URDF), the Kalman disturbance intensity the observers run with,
the motion normalisation's fitted coefficients (when the scenario leaves them to
the fit), and the detector calibration, with the :func:`fit_record` of the scenario they
were fitted for (every setting the fit depends on, as plain values), its hash
(:attr:`Fitted.fingerprint`) and the fit's provenance. :func:`fdi.sim.fit.fit`
makes one; :meth:`Fitted.save` writes it as one JSON file, :func:`load_fitted`
reads it back, and :meth:`Fitted.check` refuses it for a scenario it was not
fitted for, naming the first setting that differs.

File layout (JSON, written atomically)::

    {"format": "fdi.fitted", "version": 1, "fingerprint": "<16 hex digits>",
     "record": {...}, "provenance": {...}, "diagnosed": true,
     "intensity": 0.00154 | [q_1, ..., q_nv] | null,
     "model": {<IdentifiedModel.to_dict()>} | null,
     "normalisation": {"kind": "motion", "velocity": [...], "acceleration": [...]} | null,
     "calibration": {<CalibrationSet.to_dict()>} | null}

A file without ``normalisation`` reads as ``null``.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fdi._config import drop_none
from fdi._output import write_text
from fdi.detect.calibration_set import CalibrationSet, first_difference
from fdi.errors import ConfigError
from fdi.monitor.normalise import NormalisationSpec
from fdi.scenario import Scenario
from fdi.sim.calibration import fingerprint_parts
from fdi.sim.identification import model_digest
from fdi.sim.prepare import diagnosis_enabled

if TYPE_CHECKING:  # fdi.identify loads scipy: only where a model is read
    from fdi.identify.model import IdentifiedModel

__all__ = [
    "FORMAT",
    "SERVING_KEYS",
    "VERSION",
    "Fitted",
    "fit_fingerprint",
    "fit_record",
    "load_fitted",
]

#: Value of a fitted file's ``format`` key.
FORMAT = "fdi.fitted"
#: Version of the file layout (and of the record's keys) this package writes and reads.
VERSION = 1
#: The record's entries a fit taken on purpose for another scenario must share with it
#: (:meth:`Fitted.check` with ``diagnosis.calibration_check = false``).
SERVING_KEYS = ("robot", "robot_options", "dt", "diagnosed", "detector_classes")


def fit_record(scenario: Scenario) -> dict[str, Any]:
    """Everything a scenario's fit depends on, as plain JSON values.

    The detector calibration's :func:`~fdi.sim.calibration.fingerprint_parts` (the
    package version, robot, trajectory, controller, sensors, plant, time grid and the
    diagnosis table, which holds the identification's and the Kalman intensity's
    settings; a model file by its content), whether the diagnosis runs, and a named
    calibration file by its content. Not the seed, the name or the faults: scenarios
    that differ only in those share a fit.
    """
    parts = fingerprint_parts(scenario)
    parts["fit_format"] = VERSION
    parts["diagnosed"] = diagnosis_enabled(scenario)
    path = scenario.diagnosis.calibration
    if path:  # a saved set by its content, not its path
        parts["calibration_file"] = f"sha256:{model_digest(path)}"
    return _plain(parts)


def fit_fingerprint(record: Mapping[str, Any]) -> str:
    """The hash of a :func:`fit_record` (16 hex digits)."""
    text = json.dumps(record, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True, eq=False)
class Fitted:
    """A scenario's fitted diagnosis: model, Kalman intensity and calibration.

    Attributes:
        fingerprint: Hash of :attr:`record` (:func:`fit_fingerprint`).
        record: What the fit depends on (:func:`fit_record` of its scenario).
        diagnosed: Whether the scenario runs a diagnosis; when not, the three
            fitted values are ``None``.
        model: The observers' identified model; ``None``: the robot's URDF model.
        intensity: The Kalman observer's disturbance intensity ``q_d``, (N m)²/s,
            one value or one per joint (the fitted one for ``"calibrated"``, else the
            scenario's number); ``None`` when not diagnosed.
        calibration: The detector calibration; ``None`` when not diagnosed.
        normalisation: The motion normalisation with its coefficients fitted on the
            training motions (:mod:`fdi.sim.training`) when the scenario's
            ``[diagnosis.normalisation]`` leaves them to the fit; else ``None`` (the
            scenario's own is used).
        provenance: How it was fitted: the scenario's name and seed, the package
            version, and per part its source, the fault-free copies' seeds and
            lengths, and the held-out figures.
        source: The file it was read from (:func:`load_fitted`), ``""`` if none;
            not saved.
    """

    fingerprint: str
    record: Mapping[str, Any]
    diagnosed: bool
    model: IdentifiedModel | None = None
    intensity: float | tuple[float, ...] | None = None
    calibration: CalibrationSet | None = None
    normalisation: NormalisationSpec | None = None
    provenance: Mapping[str, Any] = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        # the provenance as a saved fit reads it back (plain JSON values, tuples as lists,
        # keys in the order the stages wrote them), so a fresh fit and the same fit from
        # the cache log the same bytes
        plain = json.loads(json.dumps(dict(self.provenance), default=str))
        object.__setattr__(self, "provenance", plain)

    def check(self, scenario: Scenario) -> None:
        """Refuse this fit for ``scenario`` unless it was fitted for the same settings.

        With ``diagnosis.calibration_check = false`` the scenario takes a fit of another
        scenario on purpose (a campaign's motion families take the fit of its fitting
        scenario): then only what the fit cannot serve without is compared, the robot
        (and its options), the control period, whether the diagnosis runs and the
        detector classes (:data:`SERVING_KEYS`).

        Args:
            scenario: The scenario it is to serve.

        Raises:
            ConfigError: The fingerprints differ; names both fingerprints, the first
                setting that differs, its value in the scenario and in the fit.
        """
        record = fit_record(scenario)
        fp = fit_fingerprint(record)
        if fp == self.fingerprint:
            return
        mine = dict(self.record)
        if not scenario.diagnosis.calibration_check:
            record = {k: record.get(k) for k in SERVING_KEYS}
            mine = {k: mine.get(k) for k in SERVING_KEYS}
        diff = first_difference(record, mine)
        if diff is None and not scenario.diagnosis.calibration_check:
            return
        where = f"fitted file {self.source}" if self.source else "the fit"
        of = self.provenance.get("scenario", "?")
        if diff is None:  # same settings, another hash: a record of another layout
            what = "its record is of another layout"
        else:
            key, here, there = diff
            what = f"{key} is {here!r} in the scenario, {there!r} in the fit"
        raise ConfigError(
            f"{where} (fingerprint {self.fingerprint}, fitted for scenario {of!r}) is not "
            f"the fit of this scenario (fingerprint {fp}): {what}; fit it with "
            "fdi.fit(scenario) or `fdi fit`",
            key="fitted",
            source=scenario.name,
        )

    def to_dict(self) -> dict[str, Any]:
        """The file's table (see the module docstring)."""
        intensity, cal = self.intensity, self.calibration
        return {
            "format": FORMAT,
            "version": VERSION,
            "fingerprint": self.fingerprint,
            "diagnosed": self.diagnosed,
            "record": dict(self.record),
            "provenance": dict(self.provenance),
            "intensity": list(intensity) if isinstance(intensity, tuple) else intensity,
            "model": None if self.model is None else self.model.to_dict(),
            "normalisation": _normalisation_table(self.normalisation),
            "calibration": None if cal is None else drop_none(cal.to_dict()),
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the fit as one JSON file, whole or not at all.

        Returns:
            The path.

        Raises:
            OutputError: The file cannot be written.
        """
        return write_text(path, json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "") -> Fitted:
        """The fit of :meth:`to_dict`'s table.

        Args:
            data: The table.
            source: The file it was read from (named in errors, kept as :attr:`source`).

        Raises:
            ConfigError: Another format or version, or a missing or bad entry (named).
        """
        where = source or "<dict>"
        if not isinstance(data, Mapping) or data.get("format") != FORMAT:
            got = data.get("format") if isinstance(data, Mapping) else type(data).__name__
            raise ConfigError(
                f"not a fitted diagnosis (format {got!r}; a file fdi.fit wrote has {FORMAT!r})",
                key="format",
                source=where,
            )
        if data.get("version") != VERSION:
            raise ConfigError(
                f"version {data.get('version')!r} is not the {VERSION} this package reads; "
                "fit the scenario again with fdi.fit",
                key="version",
                source=where,
            )
        for key, kind in (("fingerprint", str), ("record", Mapping), ("diagnosed", bool)):
            if not isinstance(data.get(key), kind):
                raise ConfigError(
                    f"must be a {kind.__name__}, got {data.get(key)!r}", key=key, source=where
                )
        model = None
        if data.get("model") is not None:
            from fdi.identify.model import IdentifiedModel

            try:
                model = IdentifiedModel.from_dict(dict(data["model"]))
            except ConfigError as e:
                raise ConfigError(e.detail, key=f"model.{e.key}", source=where) from e
        calibration = None
        if data.get("calibration") is not None:
            try:
                calibration = CalibrationSet.from_dict(data["calibration"], source=where)
            except ConfigError as e:
                raise ConfigError(e.detail, key=f"calibration.{e.key}", source=where) from e
        return cls(
            fingerprint=data["fingerprint"],
            record=dict(data["record"]),
            diagnosed=data["diagnosed"],
            model=model,
            intensity=_intensity(data.get("intensity"), where),
            calibration=calibration,
            normalisation=_normalisation(data.get("normalisation"), where),
            provenance=dict(data.get("provenance") or {}),
            source=source,
        )


def load_fitted(path: str | os.PathLike[str]) -> Fitted:
    """Read a fit written by :meth:`Fitted.save`.

    Raises:
        ConfigError: A missing or unreadable file, not JSON, another format or version,
            or a bad entry, naming the file.
    """
    source = os.fspath(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read it ({e})", source=source) from e
    try:
        data = json.loads(text)
    except ValueError as e:
        raise ConfigError(
            f"not a fitted diagnosis: not JSON ({e}); a file fdi.fit wrote is",
            source=source,
        ) from e
    return Fitted.from_dict(data, source=source)


def _intensity(value: Any, source: str) -> float | tuple[float, ...] | None:
    """A file's ``intensity``: ``None``, a number, or a list of numbers."""
    if value is None:
        return None
    if isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, list) and all(
        isinstance(x, int | float) and not isinstance(x, bool) for x in value
    ):
        return tuple(float(x) for x in value)
    raise ConfigError(
        f"must be a number or a list of numbers, got {value!r}", key="intensity", source=source
    )


def _normalisation_table(spec: NormalisationSpec | None) -> dict[str, Any] | None:
    """A normalisation as the file's ``normalisation`` table."""
    if spec is None:
        return None
    return {
        "kind": spec.kind.value,
        "velocity": list(spec.velocity),
        "acceleration": list(spec.acceleration),
    }


def _normalisation(value: Any, source: str) -> NormalisationSpec | None:
    """A file's ``normalisation``: ``None``, or a table of kind, velocity and acceleration."""
    if value is None:
        return None
    keys = {"kind", "velocity", "acceleration"}
    if not isinstance(value, Mapping) or not set(value) <= keys:
        raise ConfigError(
            f"must be a table of {', '.join(sorted(keys))}, got {value!r}",
            key="normalisation",
            source=source,
        )
    try:
        return NormalisationSpec(**value)
    except ConfigError as e:
        raise ConfigError(e.detail, key=f"normalisation.{e.key}", source=source) from e


def _plain(value: Any) -> Any:
    """Plain JSON values (what a file's record reads back as)."""
    return json.loads(json.dumps(value, sort_keys=True, default=str))
