"""The detector table: one entry per detector kind, the only place a kind is declared.

An entry says what the rest of the toolkit needs to know about a detector: its
configuration class and detector class, the diagnosis outputs it watches, how it
is calibrated, and the name and unit of its decision statistic. Validation of a
scenario's ``diagnosis.detectors``, the calibration, the diagnosis's channel
wiring, the CLI listings and the log all read the table::

    entry = detector_entry("cusum")
    entry.watches                      # ("residual", "consistency"): 2 nv channels
    config = entry.make_config(DetectorContext(nv=2), {"shift": 2.0})

A new detector is one module (a config dataclass and a :class:`Detector`
subclass) and one :func:`register_detector` call (the shipped ones are in
:mod:`fdi.detect.kinds`). :func:`register_detector` returns a handle that
undoes the registration, for plugins that live only as long as a test.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

from fdi._config import from_dict
from fdi._entry_points import load_group
from fdi.detect.base import Detector
from fdi.detect.noise import NoiseModel
from fdi.errors import ConfigError

if TYPE_CHECKING:
    from fdi.detect.record import Calibration, CalibrationTarget

__all__ = [
    "DetectorContext",
    "DetectorEntry",
    "FitFunction",
    "Registration",
    "detector_entries",
    "detector_entry",
    "detector_kinds",
    "entry_for_config",
    "kind_name",
    "make_detector",
    "register_detector",
]


class FitFunction(Protocol):
    """How a detector kind is calibrated (the signature of :func:`fdi.detect.calibrate`)."""

    def __call__(
        self,
        residuals: Any,
        detector: Any,
        *,
        dt: float,
        target: CalibrationTarget | None,
        robot: str,
        joint_names: tuple[str, ...],
        source: str,
    ) -> Calibration:
        """Fit ``detector``'s threshold on the fault-free series ``residuals (n, B, c)``."""
        ...


@dataclass(frozen=True)
class DetectorContext:
    """What a detector's default settings may depend on.

    Attributes:
        nv: Joints of the robot.
        window: The diagnosis's window for windowed tests, samples (``chi2_window``).
    """

    nv: int
    window: int = 20


def _no_defaults(ctx: DetectorContext) -> dict[str, Any]:
    return {}


@dataclass(frozen=True)
class DetectorEntry:
    """One detector kind of the table.

    Attributes:
        kind: Its name in scenario files, calibration files and events (e.g. ``"cusum"``).
        config: The frozen configuration dataclass (its ``threshold`` is calibrated).
        detector: The :class:`Detector` subclass, built as ``detector(config, noise=,
            dt=, name=)``.
        watches: Diagnosis outputs it watches, concatenated channel-wise: per-joint
            outputs give ``nv`` channels each (``("residual", "consistency")``: the
            momentum and consistency residuals, ``2 nv`` channels), a scalar output
            one channel reported as joint 0 (``("nis",)``).
        statistic: Name of its decision statistic.
        unit: Unit of the statistic.
        defaults: The default settings in a diagnosis (as a table), from the context.
        fit: Its calibration; ``None`` is :func:`fdi.detect.calibrate`, the
            theory-or-tail fit of the shipped detectors.
        description: One line for listings.
    """

    kind: str
    config: type
    detector: type[Detector]
    watches: tuple[str, ...]
    statistic: str
    unit: str
    defaults: Callable[[DetectorContext], dict[str, Any]] = _no_defaults
    fit: FitFunction | None = None
    description: str = ""

    def __post_init__(self) -> None:
        if not self.kind or not isinstance(self.kind, str):
            raise ConfigError(f"must be a non-empty name, got {self.kind!r}", key="kind")
        if not self.watches:
            raise ConfigError("must name at least one diagnosis output", key="watches")

    def make_config(
        self, ctx: DetectorContext, options: Mapping[str, Any] | None = None, *, key: str = ""
    ) -> Any:
        """The configuration: the defaults for ``ctx`` overridden by ``options``.

        Raises:
            ConfigError: On an unknown or bad option, naming its key path.
        """
        table = {**self.defaults(ctx), **dict(options or {})}
        return from_dict(self.config, table, key=key)


#: The table, by kind, in registration order.
_TABLE: dict[str, DetectorEntry] = {}


@dataclass
class Registration:
    """A registered entry; :meth:`undo` (or leaving its ``with`` block) removes it again."""

    entry: DetectorEntry
    _previous: DetectorEntry | None = field(default=None, repr=False)

    def undo(self) -> None:
        """Remove the entry (restoring the one it replaced, if any)."""
        if _TABLE.get(self.entry.kind) is self.entry:
            del _TABLE[self.entry.kind]
            if self._previous is not None:
                _TABLE[self.entry.kind] = self._previous

    def __enter__(self) -> DetectorEntry:
        return self.entry

    def __exit__(self, *exc: object) -> None:
        self.undo()


def register_detector(entry: DetectorEntry, *, replace: bool = False) -> Registration:
    """Add ``entry`` to the table.

    Args:
        entry: The detector kind.
        replace: Allow replacing an entry of the same kind.

    Raises:
        ConfigError: If the kind, or its configuration class, is registered already.
    """
    previous = _TABLE.get(entry.kind)
    if previous is not None and not replace:
        raise ConfigError(f"detector {entry.kind!r} is registered already", key="kind")
    for other in _TABLE.values():
        if other.config is entry.config and other.kind != entry.kind:
            raise ConfigError(
                f"{entry.config.__name__} is the configuration of {other.kind!r} already",
                key="config",
            )
    _TABLE[entry.kind] = entry
    return Registration(entry, previous)


def detector_kinds() -> tuple[str, ...]:
    """The registered kinds, in registration order."""
    return tuple(_TABLE)


def detector_entries() -> tuple[DetectorEntry, ...]:
    """The registered entries, in registration order."""
    return tuple(_TABLE.values())


def detector_entry(kind: str, *, key: str = "kind", source: str = "") -> DetectorEntry:
    """The entry of ``kind``.

    Raises:
        ConfigError: On an unknown kind, listing the registered ones.
    """
    entry = _TABLE.get(kind) if isinstance(kind, str) else None
    if entry is None and isinstance(kind, str) and load_detector_plugins():
        entry = _TABLE.get(kind)
    if entry is None:
        raise ConfigError(
            f"unknown detector {kind!r}; valid: {', '.join(map(repr, _TABLE))}",
            key=key,
            source=source,
        )
    return entry


def load_detector_plugins() -> tuple[str, ...]:
    """Register the detectors of the ``fdi.detectors`` entry points (the first call only).

    Returns:
        The names of the entry points registered by this call.

    Raises:
        PluginError: An entry point that does not import or register.
    """
    return load_group("fdi.detectors", register_detector, DetectorEntry)


def entry_for_config(config: object) -> DetectorEntry:
    """The entry whose configuration class ``config`` is an instance of.

    Raises:
        TypeError: If no registered kind has this configuration class.
    """
    for entry in _TABLE.values():
        if type(config) is entry.config:
            return entry
    raise TypeError(f"not a detector configuration: {config!r}")


def kind_name(kind: object) -> str:
    """The name of a kind given as an enum member (``DetectorKind.CUSUM``) or a string."""
    return str(kind.value) if isinstance(kind, enum.Enum) else str(kind)


def make_detector(
    config: Any,
    *,
    noise: NoiseModel | None = None,
    dt: float = 1e-3,
    name: str | None = None,
) -> Detector:
    """The detector for ``config`` (its kind is the one whose config class it is).

    Args:
        config: A registered kind's configuration.
        noise: Input normalisation (identity when ``None``).
        dt: Sampling period, s.
        name: Name reported in events (default: the kind, e.g. ``"cusum"``).
    """
    entry = entry_for_config(config)
    cls: Any = entry.detector
    return cls(config, noise=noise, dt=dt, name=name if name is not None else entry.kind)
