"""The detector registry: one entry per detector kind, the only place a kind is declared.

An entry says what the rest of the toolkit needs to know about a detector: its
configuration (a frozen dataclass, or a class of the detector protocol, see
:mod:`fdi.detect.protocol`) and batched detector class, the diagnosis outputs it
watches, how it is calibrated, and the name and unit of its decision statistic.
Validation of a scenario's ``diagnosis.detectors``, the calibration, the
diagnosis's channel wiring, the CLI listings and the log all read the registry
(:data:`DETECTORS`, also ``fdi.DETECTORS``, with the API of every plugin
family, :class:`fdi.plugins.Registry`)::

    entry = DETECTORS.get("cusum")
    entry.watches                      # ("residual", "consistency"): 2 nv channels
    config = entry.make_config(DetectorContext(nv=2), {"shift": 2.0})

A detector of your own is one class (:class:`fdi.Detector`), registered as it is
(``DETECTORS.register(MyDetector)``); the shipped kinds are the entries of
:mod:`fdi.detect.kinds`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from fdi._config import from_dict
from fdi.detect.base import BatchDetector
from fdi.detect.noise import NoiseModel
from fdi.detect.protocol import Detector, entry_of, make_instance
from fdi.errors import ConfigError, PluginError
from fdi.plugins import Registry

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from fdi.detect.record import Calibration, CalibrationTarget

__all__ = [
    "DETECTORS",
    "DetectorContext",
    "DetectorEntry",
    "FitFunction",
    "entry_for_config",
    "make_detector",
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
        quantum: ArrayLike | None = None,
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
        config: The frozen configuration dataclass (its ``threshold`` is calibrated),
            or a class of the detector protocol (:class:`fdi.Detector`), whose
            instances are the configuration.
        detector: The :class:`BatchDetector` subclass, built as ``detector(config, noise=,
            dt=, name=)`` (:class:`~fdi.detect.protocol.ProtocolDetector` for the protocol).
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
    detector: type[BatchDetector]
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
        if isinstance(self.config, type) and issubclass(self.config, Detector):
            return make_instance(self.config, table, key=key)
        return from_dict(self.config, table, key=key)


def _admit(item: Any, registry: Registry[DetectorEntry]) -> DetectorEntry:
    """A :class:`DetectorEntry`, or the entry of a class of the detector protocol, checked."""
    entry = item if isinstance(item, DetectorEntry) else entry_of(item)
    for other in registry.entries():
        if other.config is entry.config and other.kind != entry.kind:
            raise PluginError(
                f"detector {entry.kind!r}: {entry.config.__name__} is the configuration of "
                f"{other.kind!r} already"
            )
    return entry


#: The detector kinds, by name, in registration order (the shipped ones first).
DETECTORS: Registry[DetectorEntry] = Registry(
    "detector", "fdi.detectors", name_of=lambda e: e.kind, admit=_admit
)


def entry_for_config(config: object) -> DetectorEntry:
    """The entry whose configuration class ``config`` is an instance of.

    Raises:
        TypeError: If no registered kind has this configuration class.
    """
    for entry in DETECTORS.entries():
        if type(config) is entry.config:
            return entry
    raise TypeError(f"not a detector configuration: {config!r}")


def make_detector(
    config: Any,
    *,
    noise: NoiseModel | None = None,
    dt: float = 1e-3,
    name: str | None = None,
) -> BatchDetector:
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


# the shipped kinds, registered with the registry (they import it: last)
from fdi.detect import kinds as _kinds  # noqa: E402, F401
